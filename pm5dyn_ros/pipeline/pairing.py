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
Stamp-based pairing of the three motion inputs of a sample (docs/node.md, pairing).

``StampSynchronizer`` pairs the pose, twist and accel of one sample by their stamps
(integer nanoseconds) and emits each complete sample once, in strictly increasing stamp
order. It is fed one part at a time, so the live node (one call per callback) and the
offline replay (one call per bag message in bag order, ``flush()`` at the end) share one
implementation and give the same samples.

Rules:

* A part joins the pending sample whose stamp is within ``tolerance_ns`` of its own
  (nearest first); the sample's stamp is the pose's stamp once the pose has arrived.
* A second part of the same kind for a pending or already emitted sample is a
  *duplicate*: counted and ignored (the first one wins, so samples never mix).
* A part stamped at or before the newest sample already emitted or dropped is *out of
  order* (it arrived too late): counted and ignored (the outputs are a feedforward
  stream; a stale sample is of no use).
* When a sample completes, every older pending sample can no longer complete (each topic
  is delivered in order), so it is dropped and counted as *incomplete*; so is the oldest
  pending sample when more than ``queue_size`` are pending, and every pending sample at
  ``flush()``.
"""

from __future__ import annotations

from typing import Any, Dict, List, NamedTuple, Optional

from pm5dyn_ros.pipeline.counters import Counters

POSE, TWIST, ACCEL = 'pose', 'twist', 'accel'
KINDS = (POSE, TWIST, ACCEL)
_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing


class Sample(NamedTuple):
    """
    One complete sample: the three parts (whatever the caller fed) and their stamp.

    A NamedTuple: one is made per sample at 1 kHz.
    """

    stamp_ns: int
    pose: Any
    twist: Any
    accel: Any


class _Pending:
    """An incomplete sample: its stamp and the parts so far."""

    __slots__ = ('stamp_ns', 'parts')

    def __init__(self, stamp_ns: int) -> None:
        self.stamp_ns = stamp_ns
        self.parts: Dict[str, Any] = {}


class StampSynchronizer:
    """Pair pose, twist and accel by stamp; see the module docstring for the rules."""

    def __init__(self, tolerance_ns: int = 0, queue_size: int = 10,
                 counters: Optional[Counters] = None) -> None:
        """
        Create an empty synchroniser counting into ``counters`` (default: its own).

        ``tolerance_ns`` >= 0, ``queue_size`` >= 1 samples.
        """
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns must be >= 0, got {tolerance_ns}')
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        self.tolerance_ns = int(tolerance_ns)
        self.queue_size = int(queue_size)
        self.counters = counters if counters is not None else Counters()
        self._pending: List[_Pending] = []  # sorted by stamp
        self._last_emitted: Optional[int] = None
        self._horizon: Optional[int] = None  # newest stamp emitted or given up on

    @property
    def pending(self) -> int:
        """Return the number of incomplete samples waiting for their other parts."""
        return len(self._pending)

    def add(self, kind: str, stamp_ns: int, item: Any) -> Optional[Sample]:
        """
        Add one part (``kind`` in KINDS) stamped ``stamp_ns``; return a completed sample.

        ``item`` is stored as given (a converted message, or the error converting it), so
        the caller decides per complete sample what to do with it.
        """
        if kind not in KINDS:
            raise ValueError(f'kind must be one of {KINDS}, got {kind!r}')
        last = self._last_emitted
        if last is not None and abs(stamp_ns - last) <= self.tolerance_ns:
            self.counters.duplicates += 1
            return None
        if self._horizon is not None and stamp_ns <= self._horizon:
            self.counters.out_of_order += 1
            return None
        pending = self._pending
        if pending and pending[-1].stamp_ns == stamp_ns and kind not in pending[-1].parts:
            slot: Optional[_Pending] = pending[-1]  # the usual case: the nearest, at gap 0
        else:
            slot = self._match(kind, stamp_ns)
            if slot is None:
                return None
        slot.parts[kind] = item
        if kind == POSE:
            slot.stamp_ns = stamp_ns
        if len(slot.parts) < len(KINDS):
            return None
        return self._emit(slot)

    def flush(self) -> int:
        """Drop every pending (incomplete) sample, count them, and return how many."""
        n = len(self._pending)
        if n:
            self._give_up(self._pending[-1].stamp_ns)
        self.counters.dropped_incomplete += n
        self._pending.clear()
        return n

    def _match(self, kind: str, stamp_ns: int) -> Optional[_Pending]:
        """Return the pending sample this part belongs to (new if none); None = ignored."""
        best: Optional[_Pending] = None
        best_gap = 0
        for slot in self._pending:
            gap = abs(slot.stamp_ns - stamp_ns)
            if gap <= self.tolerance_ns and (best is None or gap < best_gap):
                best, best_gap = slot, gap
        if best is not None:
            if kind in best.parts:
                self.counters.duplicates += 1
                return None
            return best
        slot = _Pending(stamp_ns)
        index = len(self._pending)
        while index > 0 and self._pending[index - 1].stamp_ns > stamp_ns:
            index -= 1
        self._pending.insert(index, slot)
        if len(self._pending) > self.queue_size:
            self._give_up(self._pending.pop(0).stamp_ns)
            self.counters.dropped_incomplete += 1
            if slot not in self._pending:
                return None
        return slot

    def _give_up(self, stamp_ns: int) -> None:
        """Ignore every later part stamped at or before ``stamp_ns``."""
        if self._horizon is None or stamp_ns > self._horizon:
            self._horizon = stamp_ns

    def _emit(self, slot: _Pending) -> Sample:
        pending = self._pending
        if pending[0] is slot:  # the usual case: the oldest completes
            del pending[0]
        else:
            index = pending.index(slot)
            self.counters.dropped_incomplete += index
            del pending[:index + 1]
        self._last_emitted = slot.stamp_ns
        self._give_up(slot.stamp_ns)
        self.counters.paired += 1
        parts = slot.parts
        return _new(Sample, (slot.stamp_ns, parts[POSE], parts[TWIST], parts[ACCEL]))
