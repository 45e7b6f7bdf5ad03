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
"""The replay's summary: what was read, the pipeline's counters, the result extremes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import DynamicsResult, Model
from pm5dyn_ros.offline.limits_report import LimitsReport, when
from pm5dyn_ros.offline.rejections import Rejections
from pm5dyn_ros.pipeline import Counters, REJECTION_REASONS


@dataclass
class Extreme:
    """An extreme value, the stamp where it occurred and (if any) the leg (1-based)."""

    value: float = float('nan')
    stamp_ns: Optional[int] = None
    leg: Optional[int] = None
    _key: float = float('-inf')

    def offer(self, value: float, stamp_ns: int, key: float, leg: Optional[int] = None) -> None:
        """Keep (value, stamp, leg) when ``key`` beats the current one (ties: earliest)."""
        if self.stamp_ns is None or key > self._key:
            self.value, self.stamp_ns, self.leg, self._key = value, stamp_ns, leg, key


@dataclass
class ReplaySummary:
    """What a replay read (messages per bag topic), the counters and the result extremes."""

    messages: Dict[str, int] = field(default_factory=dict)
    counts: Counters = field(default_factory=Counters)
    first_stamp_ns: Optional[int] = None
    force_peaks: List[Extreme] = field(default_factory=lambda: [Extreme() for _ in range(5)])
    tau_peak: Extreme = field(default_factory=Extreme)
    min_margin: Extreme = field(default_factory=Extreme)
    max_cond: Extreme = field(default_factory=Extreme)
    error: Optional[str] = None
    rejections: Rejections = field(default_factory=Rejections)  # the rejected inputs
    limits: Optional[LimitsReport] = None  # the drive limits' verdict (a model with limits)

    @classmethod
    def for_model(cls, model: Model) -> 'ReplaySummary':
        """Return an empty summary that judges the drive limits when ``model`` has any."""
        return cls(limits=LimitsReport(model) if model.limits.active else None)

    @property
    def limits_exceeded(self) -> bool:
        """Return True when a drive limit is exceeded (False without limits)."""
        return self.limits is not None and not self.limits.inside

    @property
    def rejected_total(self) -> int:
        """Return the number of samples (or points) that were rejected."""
        return sum(self.counts.rejected.values())

    def add_results(self, stamps_ns: np.ndarray, res: DynamicsResult,
                    task: Optional[np.ndarray] = None) -> None:
        """
        Account for the extremes of a chunk of valid results (rows of ``res``).

        ``task`` (N, >= 15: x, xd, xdd, as the pipeline's ``Computed.task``) feeds the
        drive limits' report, when there is one.
        """
        if len(stamps_ns) == 0:
            return
        if self.limits is not None and task is not None:
            self.limits.add(stamps_ns, task, res)
        if self.first_stamp_ns is None:
            self.first_stamp_ns = int(stamps_ns[0])
        for k in range(5):
            i = int(np.argmax(np.abs(res.f[:, k])))
            self.force_peaks[k].offer(float(res.f[i, k]), int(stamps_ns[i]),
                                      abs(float(res.f[i, k])))
        tau = np.asarray(res.tau_c)
        i = int(np.argmax(np.abs(tau)))
        self.tau_peak.offer(float(tau[i]), int(stamps_ns[i]), abs(float(tau[i])))
        i, leg = np.unravel_index(int(np.argmin(res.stroke_margin)), res.stroke_margin.shape)
        margin = float(res.stroke_margin[i, leg])
        self.min_margin.offer(margin, int(stamps_ns[i]), -margin, int(leg) + 1)
        cond = np.asarray(res.cond)
        i = int(np.argmax(cond))
        self.max_cond.offer(float(cond[i]), int(stamps_ns[i]), float(cond[i]))

    def text(self) -> str:
        """Return the summary as an aligned plain-text table."""
        c = self.counts
        rows = [('messages read', '')]
        rows += [(f'  {topic}', str(n)) for topic, n in sorted(self.messages.items())]
        rows += [
            ('samples paired (three topics)', str(c.paired)),
            ('samples computed', str(c.computed)),
            ('samples dropped (incomplete)', str(c.dropped_incomplete)),
            ('messages ignored (duplicate)', str(c.duplicates)),
            ('messages ignored (out of order)', str(c.out_of_order)),
            ('samples rejected', str(self.rejected_total)),
        ]
        rows += _reasons(c.rejected)
        if c.trajectories_computed or c.trajectories_rejected:
            rows += [('trajectory messages published', str(c.trajectories_computed)),
                     ('trajectory messages rejected', str(c.trajectories_rejected)),
                     ('  good points withheld with them', str(c.trajectory_points_withheld))]
        if c.wrench_rejected:
            rows.append(('external wrenches rejected', str(sum(c.wrench_rejected.values()))))
            rows += _reasons(c.wrench_rejected)
        if c.yaw_warnings:
            rows.append(('samples with yaw off the constraint (constrained used)',
                         str(c.yaw_warnings)))
        if c.wrench_expired:
            rows.append(('samples with expired wrench (zero used)', str(c.wrench_expired)))
        if c.computed and self.first_stamp_ns is not None:
            for k, peak in enumerate(self.force_peaks):
                rows.append((f'peak |f{k + 1}|', f'{abs(peak.value):.4f} N (f{k + 1} = '
                             f'{peak.value:+.4f} N) at {self._t(peak)}'))
            rows.append(('peak |tau_c|', f'{abs(self.tau_peak.value):.4f} N m (tau_c = '
                         f'{self.tau_peak.value:+.4f} N m) at {self._t(self.tau_peak)}'))
            rows.append(('smallest stroke margin', f'{self.min_margin.value:.6f} m (leg '
                         f'{self.min_margin.leg}) at {self._t(self.min_margin)}'))
            rows.append(('largest condition number', f'{self.max_cond.value:.4f} at '
                         f'{self._t(self.max_cond)}'))
        width = max(len(name) for name, _ in rows)
        lines = [f'{name:<{width}}  {value}'.rstrip() for name, value in rows]
        if self.limits is not None:
            lines.append(self.limits.text())
        if self.rejections.count:
            lines.append(self.rejections.text())
        if self.error:
            lines.append(f'stopped early: {self.error}')
        return '\n'.join(lines)

    def _t(self, extreme: Extreme) -> str:
        assert extreme.stamp_ns is not None and self.first_stamp_ns is not None
        return when(extreme.stamp_ns, self.first_stamp_ns)


def _reasons(counts: Dict[str, int]) -> List[Tuple[str, str]]:
    """Return one summary row per rejection code: code, its meaning, count."""
    return [(f'  {code} ({REJECTION_REASONS.get(code, "other")})', str(n))
            for code, n in sorted(counts.items())]
