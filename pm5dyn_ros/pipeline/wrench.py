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
The external-wrench rule: which wrench applies to a sample (docs/node.md, wrench).

The wrench that applies at a sample's stamp is the latest one stamped at or before it;
when that one is older than the sample by more than the timeout, zero applies instead
and the lookup says ``EXPIRED`` so the caller can warn. Stamps only, no wall clock, so
the live node and the replay agree.
"""

from __future__ import annotations

import bisect
import enum
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import WrenchFrame

Vec3 = Tuple[float, float, float]


class AppliedWrench(NamedTuple):
    """
    A validated external wrench: its frame, force (N) and moment (N m) about its origin.

    A NamedTuple: one is made per wrench message at 1 kHz.
    """

    frame: WrenchFrame
    force: Vec3
    moment: Vec3


class WrenchState(enum.Enum):
    """Which external wrench applied to a sample."""

    NONE = 'none'        # no wrench stamped at or before the sample: zero applies
    FRESH = 'fresh'      # the latest wrench not later than the sample applies
    EXPIRED = 'expired'  # that wrench is older than the timeout: zero applies (warn)


class WrenchLookup(NamedTuple):
    """The wrench for one sample: ``wrench`` is the applied one (None = zero)."""

    state: WrenchState
    wrench: Optional[AppliedWrench] = None
    stamp_ns: int = 0
    age_ns: int = 0


_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing
Load = Tuple[float, float, float, float, float, float, float]
#: The load of a sample to which no wrench applies: zero, in the platform frame.
NO_LOAD: Load = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
_NONE_APPLIES = WrenchLookup(WrenchState.NONE)
_FIRST = (0,)  # ``WrenchBatch.expired_samples`` of one expired sample
_NONE, _EXPIRED = -1, -2  # ``WrenchTracker._applies``: no wrench, an expired one


def load_of(wrench: AppliedWrench) -> Load:
    """Return a wrench as the kernel's load: force, moment, 1.0 if in the platform frame."""
    return (*wrench.force, *wrench.moment,
            1.0 if wrench.frame is WrenchFrame.PLATFORM else 0.0)  # type: ignore[return-value]


class WrenchBatch(NamedTuple):
    """
    The external wrench that applies to each of N samples (the rule's outcome).

    ``loads`` (N, 7) the kernel's loads (``load_of``; ``NO_LOAD`` where none applies),
    ``lookups`` the N one-sample lookups they come from, ``expired_samples`` the indices
    of the samples whose latest wrench was too old (zero applied). The views ``force``, ``moment``
    (N, 3) and ``in_platform`` (N,) and the arrays ``expired`` (N,), ``wrench_stamp_ns``
    and ``age_ns`` read them; one sample costs one array.
    """

    loads: np.ndarray
    lookups: Tuple[WrenchLookup, ...]
    expired_samples: Tuple[int, ...]

    @classmethod
    def of(cls, lookups: Sequence[WrenchLookup]) -> 'WrenchBatch':
        """Return the batch of N one-sample lookups (the replay collects them)."""
        fresh, gone = WrenchState.FRESH, WrenchState.EXPIRED
        if len(lookups) == 1:  # a live sample: no loop (a third of this call's cost)
            look = lookups[0]
            state = look.state
            return _new(cls, (np.array((load_of(look.wrench) if state is fresh  # type: ignore
                                        else NO_LOAD,)), (look,),
                              _FIRST if state is gone else ()))
        loads = [load_of(look.wrench) if look.state is fresh  # type: ignore[arg-type]
                 else NO_LOAD for look in lookups]
        return _new(cls, (np.array(loads, dtype=np.float64) if loads
                          else np.empty((0, len(NO_LOAD))), tuple(lookups),
                          tuple(i for i, look in enumerate(lookups) if look.state is gone)))

    @property
    def force(self) -> np.ndarray:
        """Return the forces (N, 3), zero where none applies."""
        return self.loads[:, 0:3]

    @property
    def moment(self) -> np.ndarray:
        """Return the moments (N, 3) about the wrench frame's origin, zero where none applies."""
        return self.loads[:, 3:6]

    @property
    def in_platform(self) -> np.ndarray:
        """Return True (N,) where the wrench is in the platform frame (zero: as NO_LOAD)."""
        return self.loads[:, 6] != 0.0

    @property
    def expired(self) -> np.ndarray:
        """Return True (N,) where the latest wrench was too old (``expired_samples``)."""
        expired = np.zeros(len(self.lookups), dtype=bool)
        expired[list(self.expired_samples)] = True
        return expired

    @property
    def wrench_stamp_ns(self) -> np.ndarray:
        """Return the stamp (N,) of each expired wrench, for the warning (0 elsewhere)."""
        stamps = np.zeros(len(self.lookups), dtype=np.int64)
        for i in self.expired_samples:
            stamps[i] = self.lookups[i].stamp_ns
        return stamps

    @property
    def age_ns(self) -> np.ndarray:
        """Return the age (N,) of the latest wrench at each sample (0 where there is none)."""
        return np.array([look.age_ns for look in self.lookups], dtype=np.int64)


#: Wrenches stamped ahead of the samples that a tracker keeps, by default.
DEFAULT_HISTORY = 64


class WrenchTracker:
    """
    Keep recent external wrenches and pick the one that applies at a stamp.

    ``history`` bounds how many wrenches stamped ahead of the samples are kept.
    """

    def __init__(self, timeout_ns: int, history: int = DEFAULT_HISTORY) -> None:
        """Create an empty tracker (timeout_ns >= 0, history >= 1)."""
        if timeout_ns < 0:
            raise ValueError(f'timeout_ns must be >= 0, got {timeout_ns}')
        if history < 1:
            raise ValueError(f'history must be >= 1, got {history}')
        self.timeout_ns = int(timeout_ns)
        self.history = int(history)
        self._stamps: List[int] = []  # sorted
        self._wrenches: List[AppliedWrench] = []

    def add(self, stamp_ns: int, wrench: AppliedWrench) -> None:
        """Store a wrench stamped ``stamp_ns`` (a later one with the same stamp replaces it)."""
        stamps = self._stamps
        if not stamps or stamp_ns > stamps[-1]:  # the usual case: the newest, appended
            stamps.append(stamp_ns)
            self._wrenches.append(wrench)
            if len(stamps) > self.history:
                del stamps[0], self._wrenches[0]
            return
        index = bisect.bisect_right(stamps, stamp_ns)
        if index > 0 and self._stamps[index - 1] == stamp_ns:
            self._wrenches[index - 1] = wrench
            return
        self._stamps.insert(index, stamp_ns)
        self._wrenches.insert(index, wrench)
        if len(self._stamps) > self.history:
            del self._stamps[0], self._wrenches[0]

    def _applies(self, stamp_ns: int, index: int) -> int:
        """
        Return which wrench applies at ``stamp_ns``: the rule, written once.

        The latest wrench stamped at or before ``stamp_ns`` applies (``index`` is
        ``bisect_right`` of ``stamp_ns`` in the stamps): its index; zero applies when it
        is older than the timeout (``_EXPIRED``) or when there is none (``_NONE``).
        """
        if index == 0:
            return _NONE
        if stamp_ns - self._stamps[index - 1] > self.timeout_ns:
            return _EXPIRED
        return index - 1

    def _lookup(self, stamp_ns: int, index: int) -> WrenchLookup:
        """Return ``_applies`` as a ``WrenchLookup`` (the wrench, its stamp and age)."""
        which = self._applies(stamp_ns, index)
        if which == _NONE:
            return _NONE_APPLIES
        wrench_stamp = self._stamps[index - 1]
        if which == _EXPIRED:
            return WrenchLookup(WrenchState.EXPIRED, None, wrench_stamp, stamp_ns - wrench_stamp)
        return _new(WrenchLookup, (WrenchState.FRESH, self._wrenches[which], wrench_stamp,
                                   stamp_ns - wrench_stamp))

    def take(self, stamp_ns: int) -> WrenchLookup:
        """
        Return the wrench that applies at ``stamp_ns`` and forget the older ones.

        Samples come in increasing stamp order, so the wrenches older than the one that
        applies are of no further use.
        """
        index = bisect.bisect_right(self._stamps, stamp_ns)
        look = self._lookup(stamp_ns, index)
        self._forget(index)
        return look

    def take_times(self, times_ns: np.ndarray) -> WrenchBatch:
        """
        Return the wrenches that apply at N stamps (the points of one trajectory message).

        ``take``'s rule at each stamp; afterwards the wrenches older than the one that
        applies at the earliest stamp are forgotten.
        """
        times = np.asarray(times_ns, dtype=np.int64).tolist()
        stamps, lookup = self._stamps, self._lookup
        batch = WrenchBatch.of([lookup(t, bisect.bisect_right(stamps, t)) for t in times])
        if times:
            self._forget(bisect.bisect_right(stamps, min(times)))
        return batch

    def take_uniform(self, first_ns: int, last_ns: int) -> Optional[Load]:
        """
        Return the load that applies at every stamp in [first_ns, last_ns], if one does.

        ``take``'s rule for the stamps of one message when one wrench (or none) applies
        to all of them and none has expired: its load (``NO_LOAD`` for none). None when
        another wrench is stamped within the interval or the one that applies is too old
        at ``last_ns``; then nothing is forgotten (the caller takes each stamp, and warns).
        """
        stamps = self._stamps
        index = bisect.bisect_right(stamps, first_ns)
        if index < len(stamps) and stamps[index] <= last_ns:
            return None
        which = self._applies(last_ns, index)  # no other wrench: the same one applies
        if which == _EXPIRED:
            return None
        self._forget(index)
        return NO_LOAD if which == _NONE else load_of(self._wrenches[0])

    def take_expired(self, first_ns: int, last_ns: int) -> Optional[WrenchLookup]:
        """
        Return the lookup at ``first_ns`` when the wrench has expired at every stamp.

        ``take``'s rule for the stamps of one message where ``take_uniform`` gave None:
        when the wrench that applies at ``first_ns`` has expired there and no other is
        stamped up to ``last_ns``, it is the latest one at every stamp in between and
        older than the timeout at each, so zero applies to all of them (the caller
        warns). None otherwise. Forgets as ``take(first_ns)``.
        """
        look = self.take(first_ns)  # the one that applies is now the first one kept
        if look.state is not WrenchState.EXPIRED:
            return None
        stamps = self._stamps
        return look if len(stamps) < 2 or stamps[1] > last_ns else None

    def _forget(self, index: int) -> None:
        """Forget the wrenches before the one at ``index - 1`` (``bisect_right`` of a stamp)."""
        if index > 1:
            del self._stamps[:index - 1], self._wrenches[:index - 1]
