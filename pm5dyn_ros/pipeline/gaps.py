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
that. The node's inputs are fixed-rate streams, so the stamps say how many messages
should have come. Two facts shape the rule (docs/node.md, "Missing inputs"):

- **The period is the median of the last ``WINDOW`` intervals**, not their minimum. A
  sender that stamps at send time catches up after a scheduling delay: two messages leave
  microseconds apart. One such interval made a minimum-based period ~100 times too short,
  so every normal interval looked like a gap (thousands of false alarms in two minutes).
  Losses and catch-ups are a minority of the intervals, so the median is the rate.
- **A delay followed by a catch-up is no loss.** Intervals outside [0.5, 1.5) periods
  form an irregular run; the run's *phase*, sum(interval / period - 1), is how many
  periods the stamps got ahead of the messages that came. A delay of 3 periods and the
  two catch-up messages after it give 2 - 0.99 - 0.99 ≈ 0: nothing missing; a lost
  message gives 1. When ``SETTLED`` regular intervals in a row end the run (a late
  message is often followed by other late ones before the catch-up), round(phase)
  messages are counted as missing if the phase is that close (``WHOLE_TOLERANCE``) to a
  whole number;
  otherwise (an irregular stream) nothing is counted. A run longer than ``MAX_RUN`` is a
  change of rate (or a catch-up too long to judge): it is dropped uncounted, and the
  median follows a new rate within ``WINDOW / 2`` intervals.

**Exact stamps are judged at once.** A stream stamped at the commanded times (a bag, a
planner, ``trajectory_publisher``) has intervals that are whole multiples of its period,
however many messages it loses: when nearly all recent intervals (``EXACT_SHARE``) are
whole multiples of the shortest one (within ``EXACT_TOLERANCE``), that shortest interval
is the period and a gap of k periods counts k - 1 (when a regular interval or another
gap follows). This holds even in a burst that loses most messages, where the median would
be a gap and the runs would never settle. The same gap more than ``MAX_RUN`` times in a
row is a slower rate, not losses: it becomes the period and is not counted. When no
interval of one period arrives at all (a burst into a queue of one, from the first
message), the period is the intervals' common divisor: Euclid's algorithm with the same
tolerance (``common_period``), kept when ``EXACT_SHARE`` of the intervals are its whole
multiples. Either period must be at least ``1 / MAX_DIVISOR`` of the median interval: a
jittered stream's intervals have no such divisor (the algorithm falls below that bound
within a few steps), and neither have send-time stamps from a clock of 1 or 10 us, whose
catch-ups after a stall are whole multiples of the clock's tick. A clock coarser than
``1 / MAX_DIVISOR`` of the period (16 us for 1 kHz) would make jittered stamps look exact
and its late messages count as losses; ROS clocks tick in nanoseconds.

Otherwise a loss is counted ``SETTLED`` messages after it, and
the count is a lower bound: a loss inside a long catch-up, or at the very end of a
stream, is not seen.
"""

from __future__ import annotations

import bisect
from typing import Optional, Sequence

#: How close (in periods) a run's phase must be to a whole number to count.
WHOLE_TOLERANCE = 0.25
#: Intervals of the period's median (a power of two).
WINDOW = 64
#: The median is recomputed every UPDATE intervals (a power of two), and at each of the
#: first UPDATE intervals.
UPDATE = 16
#: Irregular intervals in a row after which the stream is taken to have a new rate.
MAX_RUN = 8
#: Regular intervals in a row that end an irregular run.
SETTLED = 3
#: A stream is exactly stamped when at least EXACT_SHARE of its recent intervals are
#: within EXACT_TOLERANCE of whole multiples of the shortest one.
EXACT_TOLERANCE = 0.01
EXACT_SHARE = 0.9
#: ... and at least EXACT_ONES of them are the shortest (one stray catch-up is no period).
EXACT_ONES = 4
#: Or, from COMMON_INTERVALS intervals on, whole multiples of a common divisor. Either
#: period is at least the median interval / MAX_DIVISOR.
COMMON_INTERVALS = 8
MAX_DIVISOR = 64
#: Intervals before the first count.
MIN_INTERVALS = 2
_MASK = WINDOW - 1


def common_period(intervals: Sequence[int], floor: float) -> float:
    """
    Return the largest common divisor of the intervals, to ``EXACT_TOLERANCE``; 0 if < floor.

    Euclid's algorithm on reals: the remainder of a by b is a - round(a / b) b, and b
    divides a when that is at most ``EXACT_TOLERANCE`` b.
    """
    divisor = float(intervals[0])
    for value in intervals[1:]:
        a, b = float(value), divisor
        while True:
            rest = abs(a - round(a / b) * b)
            if rest <= EXACT_TOLERANCE * b:
                break
            if rest < floor:
                return 0.0
            a, b = b, rest
        divisor = b
    return divisor


def _multiples(recent: Sequence[int], period: float) -> bool:
    """Return whether ``EXACT_SHARE`` of the intervals are whole multiples of the period."""
    return sum(abs(v / period - round(v / period)) <= EXACT_TOLERANCE
               for v in recent) >= EXACT_SHARE * len(recent)


def exact_period(recent: Sequence[int]) -> int:
    """Return the period of exactly stamped intervals (sorted, ns), or 0 (the docstring)."""
    shortest, median = recent[0], recent[len(recent) // 2]
    floor = median / MAX_DIVISOR
    if shortest < floor:
        return 0  # nothing of at least a period / MAX_DIVISOR divides a stray catch-up
    ones = bisect.bisect_right(recent, shortest * (1.0 + EXACT_TOLERANCE))
    if ones >= EXACT_ONES and _multiples(recent, shortest):
        return shortest
    if len(recent) < COMMON_INTERVALS:
        return 0
    period = common_period(recent, floor)
    return int(round(period)) if period and _multiples(recent, period) else 0


class StampGaps:
    """
    Count the messages missing from one stream of increasing stamps.

    O(1) per stamp in the usual case (a regular interval outside a run); the period is
    refreshed from a sort of ``WINDOW`` integers every ``UPDATE`` stamps.
    """

    def __init__(self) -> None:
        """Start with no stamp seen."""
        self._last: Optional[int] = None
        self._ring = [0] * WINDOW   # the latest intervals (ns)
        self._seen = 0              # intervals written into the ring
        self._period = 0            # the period (0: none yet)
        self._low = self._high = 0  # a regular interval is in [low, high)
        self._exact = False         # whole multiples of the shortest interval (docstring)
        self._steady = False        # only regular intervals since the last refresh
        self._run = 0               # irregular intervals in the current run
        self._regular = 0           # regular intervals since the run's last irregular one
        self._phase = 0.0           # the run's periods ahead of its messages
        self._gap = 0               # exact stamps: the run's gap (periods) while uniform
        self.missing = 0

    def _sample(self, interval: int) -> None:
        """Put one interval into the ring; refresh the period when it is due."""
        seen = self._seen
        self._ring[seen & _MASK] = interval
        self._seen = seen = seen + 1
        if seen <= UPDATE or not seen & (UPDATE - 1):
            if self._exact and self._steady:
                return  # exact and nothing but one-period intervals since: nothing to learn
            self._steady = True
            recent = sorted(self._ring[:min(seen, WINDOW)])
            exact = exact_period(recent)
            self._set_period(exact or recent[len(recent) // 2], bool(exact))

    def _set_period(self, period: int, exact: bool) -> None:
        if abs(period - self._period) > WHOLE_TOLERANCE * period:
            self._end_run()  # a new rate: a run so far says nothing
        self._period, self._exact = period, exact
        if exact:  # a regular interval is one period, to the stamps' precision
            margin = max(1, int(period * WHOLE_TOLERANCE))
            self._low, self._high = period - margin, period + margin + 1
        else:
            self._low, self._high = period // 2, period + period // 2

    def observe(self, stamp_ns: int) -> int:
        """Take the next stamp; return how many messages were found missing."""
        last, self._last = self._last, stamp_ns
        if last is None or stamp_ns <= last:
            return 0
        interval = stamp_ns - last
        self._sample(interval)
        if self._low <= interval < self._high and not self._run:
            return 0  # the usual case
        return self._irregular(interval)

    def _irregular(self, interval: int) -> int:
        """Go on with (or end) an irregular run; return the messages it lost."""
        self._steady = False
        if self._seen < MIN_INTERVALS or not self._period:
            return 0
        ratio = interval / self._period
        self._phase += ratio - 1.0
        if not self._low <= interval < self._high:
            self._run += 1
            self._regular = 0
            if self._exact:
                return self._exact_gap(ratio)
            if self._run > MAX_RUN:  # a new rate or a long catch-up, not gaps
                self._end_run()
            return 0
        self._regular += 1
        if self._regular < (1 if self._exact else SETTLED):
            return 0  # a late message may still be followed by a catch-up
        return self._close()

    def _exact_gap(self, ratio: float) -> int:
        """Judge an irregular interval of exact stamps: a slower rate, or too many losses."""
        whole = round(ratio)
        uniform = whole >= 2 and abs(ratio - whole) <= WHOLE_TOLERANCE and (
            self._run == 1 or whole == self._gap)
        self._gap = whole if uniform else 0
        if self._gap and self._run > MAX_RUN:  # the same gap again and again: a slower rate
            interval = int(round(ratio * self._period))
            self._ring = [interval] * WINDOW
            self._set_period(interval, True)
            self._end_run()
            return 0
        return self._close() if self._run >= WINDOW else 0  # many losses: count them now

    def _end_run(self) -> None:
        self._run, self._regular, self._phase, self._gap = 0, 0, 0.0, 0

    def _close(self) -> int:
        """End the irregular run; return (and count) the messages it lost."""
        phase = self._phase
        self._end_run()
        whole = round(phase)
        if whole < 1 or abs(phase - whole) > WHOLE_TOLERANCE:
            return 0
        self.missing += whole
        return whole

    def observe_times(self, times_ns: Sequence[int]) -> int:
        """
        Take a message's first, second (if any) and last point times; return the missing.

        Consecutive points declare the period (one more interval for the period); only
        the interval from the previous message's last point to this one's first can hold
        a gap. A message of several points is on schedule by its own declaration, so it
        ends an irregular run at once.
        """
        several = len(times_ns) > 1 and times_ns[1] > times_ns[0]
        if several:
            self._sample(int(times_ns[1]) - int(times_ns[0]))
        missing = self.observe(int(times_ns[0]))
        self._last = int(times_ns[-1])
        if several and self._run:
            missing += self._close()
        return missing
