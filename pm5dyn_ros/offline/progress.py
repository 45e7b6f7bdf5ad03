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
"""A one-line progress bar on a terminal; silent when the stream is not a TTY."""

from __future__ import annotations

import time
from typing import Callable, TextIO

#: Seconds between redraws.
REDRAW = 0.1
#: Bar width in characters.
WIDTH = 30


class Progress:
    """Draw ``label [####....]  42% done/total`` on ``stream`` if it is a terminal."""

    def __init__(self, stream: TextIO, label: str,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Prepare the bar; it draws only when ``stream.isatty()``."""
        isatty = getattr(stream, 'isatty', None)
        self.enabled = bool(isatty and isatty())
        self.stream = stream
        self.label = label
        self._clock = clock
        self._last = float('-inf')
        self._drawn = False

    def update(self, done: int, total: int) -> None:
        """Redraw for ``done`` of ``total`` units (at most every ``REDRAW`` s)."""
        if not self.enabled:
            return
        now = self._clock()
        if now - self._last < REDRAW and done < total:
            return
        self._last = now
        frac = min(1.0, done / total) if total > 0 else 0.0
        bar = '#' * int(round(frac * WIDTH))
        self.stream.write(f'\r{self.label} [{bar:<{WIDTH}}] {frac:4.0%} {done}/{total}')
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """End the bar's line."""
        if self.enabled and self._drawn:
            self.stream.write('\n')
            self.stream.flush()
            self._drawn = False
