# Copyright 2026 pm5dyn_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""
A node logger's warnings and errors, throttled before rclpy is called.

rclpy's own throttle (``logger.warning(text, throttle_duration_sec=1.0)``) costs about
290 µs per call even when it prints nothing (measured under Jazzy's rclpy 7.1; it inspects
the caller's frame on every call). A node that warns about every input (a wrench source
that went silent, a yaw the machine cannot follow, a stream of refused commands) then
spends that per message: at 1 kHz a third of a core, at 3 kHz more than the node has.
``ThrottledLog`` asks a monotonic clock first and calls the rclpy logger only when a line
is due: at most one line per key and period, the first one at once, as rclpy's throttle
does per call site. No rclpy import: the node passes its logger in.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, Hashable


class ThrottledLog:
    """
    ``warning`` and ``error`` of ``logger``, each key at most once per ``period_s``.

    A key stands for what rclpy's throttle keyed on, a call site: one line per key is
    printed, then nothing for that key until ``period_s`` has passed since that line.
    """

    def __init__(self, logger: Any, period_s: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not period_s >= 0.0:
            raise ValueError(f'ThrottledLog: period_s must be >= 0 s, got {period_s!r}')
        self._logger = logger
        self._period_s = period_s
        self._clock = clock
        self._last: Dict[Hashable, float] = {}

    def due(self, key: Hashable) -> bool:
        """Return True, and start the key's period, when a line of ``key`` may be printed."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self._period_s:
            return False
        self._last[key] = now
        return True

    def warning(self, key: Hashable, text: str) -> None:
        """Log ``text`` as a warning unless a line of ``key`` was logged within the period."""
        if self.due(key):
            self._logger.warning(text)

    def error(self, key: Hashable, text: str) -> None:
        """Log ``text`` as an error unless a line of ``key`` was logged within the period."""
        if self.due(key):
            self._logger.error(text)
