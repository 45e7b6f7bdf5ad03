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
"""Stamp-based pairing of the three motion inputs and the external-wrench rule (ROS-free).

``StampSynchronizer`` pairs the pose, twist and accel of one sample by their stamps
(integer nanoseconds) and emits each complete sample once, in strictly increasing stamp
order; ``WrenchTracker`` picks the external wrench that applies to a sample. Both are
plain objects fed one message at a time, so the live node (one call per callback) and the
offline replay (one call per bag message in bag order, ``flush()`` at the end) share one
implementation and give the same samples.

Rules (issue 3):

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

from dataclasses import dataclass, field
import enum
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

POSE, TWIST, ACCEL = 'pose', 'twist', 'accel'
KINDS = (POSE, TWIST, ACCEL)


@dataclass(frozen=True)
class Sample:
    """One complete sample: the three parts (whatever the caller fed) and their stamp."""

    stamp_ns: int
    pose: Any
    twist: Any
    accel: Any


@dataclass
class PairingCounters:
    """Counts of the synchroniser's decisions since it was created."""

    complete: int = 0
    dropped_incomplete: int = 0
    duplicates: int = 0
    out_of_order: int = 0  # parts that arrived after their sample was emitted or dropped


@dataclass
class _Pending:
    stamp_ns: int
    parts: Dict[str, Any] = field(default_factory=dict)
    stamps: Dict[str, int] = field(default_factory=dict)


class StampSynchronizer:
    """Pair pose, twist and accel by stamp; see the module docstring for the rules."""

    def __init__(self, tolerance_ns: int = 0, queue_size: int = 10) -> None:
        """Create an empty synchroniser (tolerance >= 0 ns, queue_size >= 1 samples)."""
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns must be >= 0, got {tolerance_ns}')
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        self.tolerance_ns = int(tolerance_ns)
        self.queue_size = int(queue_size)
        self.counters = PairingCounters()
        self._pending: List[_Pending] = []  # sorted by stamp
        self._last_emitted: Optional[int] = None
        self._horizon: Optional[int] = None  # newest stamp emitted or given up on

    @property
    def pending(self) -> int:
        """Number of incomplete samples waiting for their other parts."""
        return len(self._pending)

    def add(self, kind: str, stamp_ns: int, item: Any) -> Optional[Sample]:
        """Add one part (``kind`` in KINDS) stamped ``stamp_ns``; return a completed sample.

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
        slot = self._match(kind, stamp_ns)
        if slot is None:
            return None
        slot.parts[kind] = item
        slot.stamps[kind] = stamp_ns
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
        index = self._pending.index(slot)
        self.counters.dropped_incomplete += index
        del self._pending[:index + 1]
        self._last_emitted = slot.stamp_ns
        self._give_up(slot.stamp_ns)
        self.counters.complete += 1
        return Sample(slot.stamp_ns, slot.parts[POSE], slot.parts[TWIST], slot.parts[ACCEL])


class WrenchState(enum.Enum):
    """Which external wrench applied to a sample."""

    NONE = 'none'        # no wrench stamped at or before the sample: zero applies
    FRESH = 'fresh'      # the latest wrench not later than the sample applies
    EXPIRED = 'expired'  # that wrench is older than the timeout: zero applies (warn)


@dataclass(frozen=True)
class WrenchLookup:
    """The wrench for one sample: ``wrench`` is the applied item (None = zero)."""

    state: WrenchState
    wrench: Any = None
    stamp_ns: Optional[int] = None
    age_ns: Optional[int] = None


class WrenchTracker:
    """Keep recent external wrenches and pick the one that applies to a sample stamp.

    The wrench that applies is the latest by stamp not later than the sample's stamp; when
    its stamp is older than the sample's by more than ``timeout_ns``, zero applies instead
    and the lookup says ``EXPIRED`` so the caller can warn. Stamps only, no wall clock, so
    live and replay agree. ``history`` bounds how many wrenches stamped ahead of the
    samples are kept.
    """

    def __init__(self, timeout_ns: int, history: int = 64) -> None:
        """Create an empty tracker (timeout_ns >= 0, history >= 1)."""
        if timeout_ns < 0:
            raise ValueError(f'timeout_ns must be >= 0, got {timeout_ns}')
        if history < 1:
            raise ValueError(f'history must be >= 1, got {history}')
        self.timeout_ns = int(timeout_ns)
        self.history = int(history)
        self._items: List[Tuple[int, Any]] = []  # sorted by stamp
        self.expired_lookups = 0

    def add(self, stamp_ns: int, wrench: Any) -> None:
        """Store a wrench stamped ``stamp_ns`` (a later duplicate stamp replaces it)."""
        items = self._items
        index = len(items)
        while index > 0 and items[index - 1][0] > stamp_ns:
            index -= 1
        if index > 0 and items[index - 1][0] == stamp_ns:
            items[index - 1] = (stamp_ns, wrench)
            return
        items.insert(index, (stamp_ns, wrench))
        if len(items) > self.history:
            items.pop(0)

    def lookup(self, stamp_ns: int) -> WrenchLookup:
        """Return the wrench that applies at ``stamp_ns`` (see the class docstring).

        Wrenches older than the applicable one are forgotten, since samples come in
        increasing stamp order.
        """
        items = self._items
        index = len(items)
        while index > 0 and items[index - 1][0] > stamp_ns:
            index -= 1
        if index == 0:
            return WrenchLookup(WrenchState.NONE)
        if index > 1:
            del items[:index - 1]
        wrench_stamp, wrench = items[0]
        age = stamp_ns - wrench_stamp
        if age > self.timeout_ns:
            self.expired_lookups += 1
            return WrenchLookup(WrenchState.EXPIRED, None, wrench_stamp, age)
        return WrenchLookup(WrenchState.FRESH, wrench, wrench_stamp, age)

    def lookup_many(self, stamps_ns: np.ndarray) -> 'WrenchLookups':
        """Return the wrench that applies at each of ``stamps_ns`` (same rule as ``lookup``).

        Vectorised and non-destructive (the points of one trajectory message need not come
        after every earlier lookup); call ``forget_before`` once the message is done.
        """
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        items = self._items
        if not items:
            n = stamps.shape[0]
            return WrenchLookups(np.full(n, WRENCH_NONE, dtype=np.int8),
                                 np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64),
                                 np.zeros(0, dtype=np.int64), [])
        item_stamps = np.fromiter((s for s, _ in items), dtype=np.int64, count=len(items))
        index = np.searchsorted(item_stamps, stamps, side='right') - 1
        age = np.where(index >= 0, stamps - item_stamps[np.maximum(index, 0)], 0)
        state = np.where(index < 0, WRENCH_NONE,
                         np.where(age > self.timeout_ns, WRENCH_EXPIRED, WRENCH_FRESH))
        return WrenchLookups(state.astype(np.int8), index, age, item_stamps,
                             [w for _, w in items])

    def forget_before(self, stamp_ns: int) -> None:
        """Forget the wrenches older than the one that applies at ``stamp_ns``."""
        items = self._items
        index = len(items)
        while index > 0 and items[index - 1][0] > stamp_ns:
            index -= 1
        if index > 1:
            del items[:index - 1]


#: ``WrenchLookups.state`` codes: no wrench yet (zero), fresh, expired (zero, warn).
WRENCH_NONE, WRENCH_FRESH, WRENCH_EXPIRED = 0, 1, 2


@dataclass(frozen=True)
class WrenchLookups:
    """The wrenches for N stamps: ``state`` (N,) codes, ``index`` (N,) into ``wrenches``.

    ``age_ns`` is the stamp minus the applicable wrench's stamp (0 where there is none);
    ``wrench_stamps`` and ``wrenches`` are the stored wrenches in stamp order.
    """

    state: np.ndarray
    index: np.ndarray
    age_ns: np.ndarray
    wrench_stamps: np.ndarray
    wrenches: List[Any]
