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
Input messages that never arrived, inferred from gaps in a fixed-rate stream's stamps.

DDS drops a message silently when a keep-last history overwrites it before the node
takes it (a burst, a slow callback): Cyclone DDS raises no ``message_lost`` event for
that. The node's inputs are fixed-rate streams stamped at the commanded times, so a gap
between consecutive stamps that is a whole multiple k >= 2 of the stream's period means
k - 1 messages are missing. The period is the shortest interval seen lately; a gap that
is not close to a whole multiple of it (an irregular stream) is not counted.
"""

from __future__ import annotations

from typing import Optional, Sequence

#: How close (in periods) a gap must be to a whole number of periods to count.
WHOLE_TOLERANCE = 0.1
#: Intervals per block of the period's minimum.
WINDOW = 256


class StampGaps:
    """
    Count the messages missing from one stream of increasing stamps.

    The period is the shortest interval of the current and the previous block of
    ``WINDOW`` intervals: O(1) per stamp, and it follows a change of rate within two
    blocks.
    """

    def __init__(self) -> None:
        """Start with no stamp seen."""
        self._last: Optional[int] = None
        self._block_min = self._previous_min = 0  # 0: none yet
        self._period = 0  # the smaller of the two non-zero minima (0: none yet)
        self._block_count = 0
        self.missing = 0

    def _add_interval(self, interval: int) -> None:
        if not self._block_min or interval < self._block_min:
            self._block_min = interval
            if not self._period or interval < self._period:
                self._period = interval
        self._block_count += 1
        if self._block_count == WINDOW:
            self._previous_min, self._block_min, self._block_count = self._block_min, 0, 0
            self._period = self._previous_min

    def observe(self, stamp_ns: int) -> int:
        """Take the next stamp; return how many messages are missing before it."""
        last, self._last = self._last, stamp_ns
        if last is None or stamp_ns <= last:
            return 0
        interval = stamp_ns - last
        period = self._period
        if self._block_min and interval >= self._block_min \
                and self._block_count < WINDOW - 1:  # the usual case of _add_interval
            self._block_count += 1
        else:
            self._add_interval(interval)
        if not period or interval < 1.5 * period:
            return 0
        ratio = interval / period
        whole = round(ratio)
        if abs(ratio - whole) > WHOLE_TOLERANCE:
            return 0
        self.missing += whole - 1
        return whole - 1

    def observe_times(self, times_ns: Sequence[int]) -> int:
        """
        Take a message's first, second (if any) and last point times; return the missing.

        Consecutive points give the period; only the interval from the previous
        message's last point to this one's first can hold a gap.
        """
        if len(times_ns) > 1 and times_ns[1] > times_ns[0]:
            self._add_interval(int(times_ns[1]) - int(times_ns[0]))
        missing = self.observe(int(times_ns[0]))
        self._last = int(times_ns[-1])
        return missing
