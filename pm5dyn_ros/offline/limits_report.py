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
Can the drives do it? A trajectory's (or a replay's) forces against the limits (docs/limits.md §4).

``LimitsReport`` takes computed samples chunk by chunk (stamps, task states, results) and
keeps per leg the peak and RMS force, the peak speed, acceleration and power with their
utilisation, the first and the worst violation (stamp, pose, what), the spans of samples
over a limit (for the plot) and, at the end, the time-scaling factor
(``core.timescale``). ``check_trajectory`` runs it on a trajectory in memory (the
library's answer); the replay feeds it from the node's pipeline. Memory: the split of
every sample (about 170 bytes each) is kept for the time-scaling search.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from pm5dyn_ros.core.dynamics import DynamicsResult, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.core.limits import (
    LimitStatus, NUM_LEGS, Quantity, SlidingRms, utilisation, Violation, violations,
)
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.timescale import ForceSplit, split_forces, time_scale, TimeScale

#: At most this many spans over a limit are kept for the plot (then neighbours merge).
MAX_SPANS = 500
#: Samples per batch in ``check_trajectory``.
CHUNK = 8192


@dataclass(frozen=True)
class LimitEvent:
    """A sample over a limit: its stamp, pose x (5,), worst ratio and what is exceeded."""

    stamp_ns: int
    x: Tuple[float, ...]
    ratio: float
    violations: Tuple[Violation, ...]

    def text(self, origin_ns: int) -> str:
        """Return the event in one line, the time relative to ``origin_ns``."""
        pose = ', '.join(f'{v + 0.0:.6g}' for v in self.x)  # + 0.0: no '-0'
        what = '; '.join(v.text() for v in self.violations)
        return f'{when(self.stamp_ns, origin_ns)}, pose (X, Y, Z, alpha, beta) = ({pose}): {what}'


def when(stamp_ns: int, origin_ns: int) -> str:
    """Return 't = 1.234000 s (stamp 2.234000000 s)': relative to ``origin_ns``, absolute."""
    return f't = {(stamp_ns - origin_ns) * 1e-9:.6f} s (stamp {stamp_ns * 1e-9:.9f} s)'


class LimitsReport:
    """The limits' verdict on computed samples, fed in stamp order (module docstring)."""

    def __init__(self, model: Model) -> None:
        """Judge against ``model.limits`` (its ``rms_window`` sets the RMS window)."""
        self.model = model
        self.limits = model.limits
        self.rms = SlidingRms(self.limits.rms_window)
        self.samples = 0
        self.over = 0                       # samples over a per-sample or window limit
        self.origin_ns: Optional[int] = None
        self.last_ns: Optional[int] = None
        self.last_x: Tuple[float, ...] = ()
        self.peaks = {q: np.zeros(NUM_LEGS) for q in Quantity if q is not Quantity.RMS_FORCE}
        self.first: Optional[LimitEvent] = None
        self.worst: Optional[LimitEvent] = None
        self.spans: List[Tuple[float, float]] = []
        self._splits: List[ForceSplit] = []
        self._stamps: List[np.ndarray] = []
        self._scale: Optional[TimeScale] = None

    def add(self, stamps_ns: np.ndarray, task: np.ndarray, res: DynamicsResult) -> None:
        """Take N valid samples: stamps (N,), task rows (N, >= 15: x, xd, xdd), results."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if stamps.size == 0:
            return
        task = np.asarray(task, dtype=np.float64)
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        self.samples += stamps.size
        self._scale = None
        for q, values in ((Quantity.PEAK_FORCE, res.f), (Quantity.SPEED, res.ld),
                          (Quantity.ACCELERATION, res.ldd), (Quantity.POWER, res.f * res.ld)):
            self.peaks[q] = np.maximum(self.peaks[q], np.abs(values).max(axis=0))
        util = utilisation(self.limits, res.f, res.ld, res.ldd)
        rms = self.rms.add(stamps, res.f)
        ratio, flags = util.worst, util.status
        if self.limits.rms_window > 0.0:  # W = 0: judged once, on the whole run
            with np.errstate(invalid='ignore'):
                rms_ratio = np.nan_to_num(rms / self.limits.bound(Quantity.RMS_FORCE))
            ratio = np.maximum(ratio, rms_ratio.max(axis=1))
            flags = flags | np.where((rms_ratio > 1.0).any(axis=1), int(LimitStatus.RMS_FORCE),
                                     0)
        bad = np.flatnonzero(flags)
        self.over += bad.size
        if bad.size:
            if self.first is None:
                self.first = self._event(bad[0], stamps, task, res, rms, ratio)
            i = int(bad[np.argmax(ratio[bad])])
            if self.worst is None or ratio[i] > self.worst.ratio:
                self.worst = self._event(i, stamps, task, res, rms, ratio)
            self._add_spans(stamps, flags != 0)
        self.last_ns, self.last_x = int(stamps[-1]), tuple(map(float, task[-1, 0:5]))
        self._stamps.append(stamps)
        self._splits.append(split_forces(self.model, task[:, 0:5], task[:, 5:10],
                                         task[:, 10:15], res.f_rigid, res.ld, res.ldd))

    def _event(self, i: int, stamps: np.ndarray, task: np.ndarray, res: DynamicsResult,
               rms: np.ndarray, ratio: np.ndarray) -> LimitEvent:
        window = rms[i] if self.limits.rms_window > 0.0 else None
        found = violations(self.limits, res.f[i], res.ld[i], res.ldd[i], window)
        return LimitEvent(int(stamps[i]), tuple(map(float, task[i, 0:5])), float(ratio[i]),
                          tuple(found))

    def _add_spans(self, stamps: np.ndarray, over: np.ndarray) -> None:
        """Add the runs of samples over a limit, in s since the first sample."""
        t = (stamps - self.origin_ns) * 1e-9
        edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1):
            span = (float(t[a]), float(t[b]))
            if self.spans and self.spans[-1][1] >= span[0] - 1e-12:
                span = (self.spans.pop()[0], span[1])
            self.spans.append(span)
        while len(self.spans) > MAX_SPANS:  # merge each pair of neighbours
            pairs = zip(self.spans[0::2], self.spans[1::2] + [self.spans[-1]])
            self.spans = [(a[0], b[1]) for a, b in pairs]

    @property
    def rms_rating(self) -> np.ndarray:
        """Return the (5,) RMS force compared with the continuous rating (``SlidingRms``)."""
        return self.rms.rating()

    @property
    def rms_exceeded(self) -> bool:
        """Return True when the RMS rating of some leg is above its limit."""
        return bool((self.rms_rating > self.limits.bound(Quantity.RMS_FORCE)).any())

    @property
    def inside(self) -> bool:
        """Return True when no sample and no RMS window exceeds a limit."""
        return self.over == 0 and not self.rms_exceeded

    @property
    def scale(self) -> TimeScale:
        """Return the time-scaling factor of every sample taken (computed once)."""
        if self._scale is None:
            stamps = np.concatenate(self._stamps) if self._stamps else np.zeros(0, np.int64)
            self._scale = time_scale(self.model, stamps, ForceSplit.concatenate(
                tuple(self._splits)))
        return self._scale

    def utilisation(self, quantity: Quantity) -> np.ndarray:
        """Return the (5,) peak (or RMS rating) over its limit; NaN where no limit."""
        value = self.rms_rating if quantity is Quantity.RMS_FORCE else self.peaks[quantity]
        bound = self.limits.bound(quantity)
        return np.where(np.isfinite(bound), value / bound, np.nan)

    def rows(self) -> List[Tuple[str, str]]:
        """Return the report as (name, value) rows of the replay's summary."""
        window = (f'{self.limits.rms_window:g} s window' if self.limits.rms_window > 0.0
                  else 'whole run')
        rows = [('drive limits (docs/limits.md)', f'{self.samples} samples judged')]
        for q in Quantity:
            value = self.rms_rating if q is Quantity.RMS_FORCE else self.peaks[q]
            util = self.utilisation(q)
            name = (f'RMS force ({window})' if q is Quantity.RMS_FORCE
                    else q.label if q is Quantity.PEAK_FORCE else f'peak {q.label}')
            cells = [f'{v:.6g}' + ('' if np.isnan(u) else f' ({100.0 * u:.1f} %)')
                     for v, u in zip(value, util)]
            rows.append((f'  {name} ({q.unit}), legs 1..5', ', '.join(cells)))
        rows.append(('  samples over a limit', f'{self.over} of {self.samples}'))
        if self.rms_exceeded and self.limits.rms_window == 0.0:
            legs = np.flatnonzero(self.rms_rating > self.limits.bound(Quantity.RMS_FORCE))
            rows.append(('  RMS force over the whole run', 'exceeded on leg(s) '
                         + ', '.join(str(k + 1) for k in legs)))
        origin = self.origin_ns or 0
        for name, event in (('first violation', self.first), ('worst violation', self.worst)):
            if event is not None:
                rows.append((f'  {name}', event.text(origin)))
        if self.samples:
            rows.append(('  time-scaling factor', self.scale.text()))
            if self.scale.index is not None:
                stamp = int(np.concatenate(self._stamps)[self.scale.index])
                rows.append(('    set at', when(stamp, origin)))
        rows.append(('  verdict', 'inside every limit' if self.inside
                     else 'LIMIT EXCEEDED'))
        return rows

    def text(self) -> str:
        """Return the report as an aligned plain-text table."""
        rows = self.rows()
        width = max(len(name) for name, _ in rows)
        return '\n'.join(f'{name:<{width}}  {value}'.rstrip() for name, value in rows)


def check_trajectory(model: Model, stamps_ns: np.ndarray, x: np.ndarray, xd: np.ndarray,
                     xdd: np.ndarray, force: Optional[np.ndarray] = None,
                     moment: Optional[np.ndarray] = None,
                     frame: WrenchFrame = WrenchFrame.PLATFORM) -> LimitsReport:
    """
    Return the limits' report on a trajectory: stamps (N,) ns, x, xd, xdd (N, 5).

    ``force``, ``moment`` (N, 3) or (3,): the external wrench in ``frame`` (default none).
    Samples the core cannot compute (``status`` != 0) raise their typed error.
    """
    report = LimitsReport(model)
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    n = stamps.size
    wrench = [None if a is None else np.broadcast_to(np.asarray(a, np.float64), (n, 3))
              for a in (force, moment)]
    for a in range(0, n, CHUNK):
        part = slice(a, a + CHUNK)
        task = np.concatenate([np.asarray(v, np.float64)[part] for v in (x, xd, xdd)], axis=1)
        res = inverse_dynamics_batch(model, task[:, 0:5], task[:, 5:10], task[:, 10:15],
                                     *(None if w is None else w[part] for w in wrench),
                                     frame=frame)
        res.raise_for_status(model)
        report.add(stamps[part], task, res)
    return report
