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
Diagnostics of the dynamics processor: level, summary and key/value fields (ROS-free).

``DiagnosticsReporter.report`` is called every ``diagnostics_period`` with a snapshot of
the processor's ``Counters``; the level reflects what happened since the previous report:

* ERROR: a sample (a trajectory point counts as a sample) or an external wrench was
  rejected;
* WARN: input messages were lost (the middleware's ``message_lost`` event) or are missing
  (gaps in a fixed-rate stream's stamps: ``gaps``), a sample was dropped (incomplete),
  a duplicate or late part arrived, the yaw disagreed with the constraint (warn mode), or
  an expired wrench was replaced by zero;
* OK otherwise (``idle`` when no sample was computed).

The values are the totals since start, so a monitor can difference them itself.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Tuple

from pm5dyn_ros.core import kernel
from pm5dyn_ros.pipeline import lane
from pm5dyn_ros.pipeline.counters import Counters

OK, WARN, ERROR = 0, 1, 2

_WARN_FIELDS = (('dropped_incomplete', 'dropped (incomplete)'),
                ('duplicates', 'duplicate parts'), ('out_of_order', 'late parts'),
                ('yaw_warnings', 'yaw disagreements'), ('wrench_expired', 'expired wrench'))


@dataclass(frozen=True)
class DiagnosticReport:
    """One DiagnosticStatus worth of content."""

    level: int
    message: str
    values: Tuple[Tuple[str, str], ...]


def _number(v: float) -> str:
    return 'n/a' if isinstance(v, float) and math.isnan(v) else f'{v:.6g}'


class DiagnosticsReporter:
    """Turn successive ``Counters`` snapshots into ``DiagnosticReport`` s."""

    def __init__(self) -> None:
        """Start with nothing reported."""
        self._previous = Counters()

    def report(self, stats: Counters) -> DiagnosticReport:
        """Return the report for ``stats``, judged against the previous call's snapshot."""
        prev, self._previous = self._previous, stats

        def delta(name: str) -> int:
            now, before = getattr(stats, name), getattr(prev, name)
            if isinstance(now, dict):
                return sum(now.values()) - sum(before.values())
            return now - before

        rejected, wrench_rejected = delta('rejected'), delta('wrench_rejected')
        parts: List[str] = []
        level = OK
        if rejected or wrench_rejected:
            level = ERROR
            if rejected:
                parts.append(f'{rejected} samples rejected')
            if wrench_rejected:
                parts.append(f'{wrench_rejected} external wrenches rejected')
            parts.append(f'last: {stats.last_rejection}')
        if delta('trajectories_rejected'):
            parts.append(f"{delta('trajectories_rejected')} trajectory messages not published")
        if delta('trajectories_partial'):
            parts.append(f"{delta('trajectories_partial')} trajectory messages published "
                         'without their rejected points')
        for name, label in (('messages_lost', 'lost by the middleware'),
                            ('messages_missing', 'missing (gaps in the stamps)')):
            n = delta(name)
            if n:
                level = max(level, WARN)
                now, before = getattr(stats, name), getattr(prev, name)
                topics = ', '.join(f'{t} {k - before.get(t, 0)}' for t, k in sorted(now.items())
                                   if k != before.get(t, 0))
                parts.append(f'{n} input messages {label} ({topics})')
        over = delta('samples_over_limits')
        if over:
            level = max(level, WARN)
            parts.append(f'{over} samples over a drive limit (published; see the limit values)')
        for name, label in _WARN_FIELDS:
            n = delta(name)
            if n:
                level = max(level, WARN)
                parts.append(f'{n} {label}')
        computed = delta('computed')
        head = f'{computed} samples computed' if computed else 'idle: no sample computed'
        return DiagnosticReport(level, '; '.join([head] + parts), diagnostic_values(stats))


def diagnostic_values(stats: Counters) -> Tuple[Tuple[str, str], ...]:
    """Return the key/value fields of a ``Counters`` snapshot (totals since start)."""
    p50, p99 = stats.compute_time_us
    t50, t99 = stats.trajectory_time_us
    values: List[Tuple[str, str]] = [
        ('samples_computed', str(stats.computed)),
        ('dynamics_implementation', kernel.backend()),
        ('fast_lane', 'on' if lane.available() else 'off'),
        ('samples_dropped_incomplete', str(stats.dropped_incomplete)),
        ('samples_rejected', str(sum(stats.rejected.values()))),
    ]
    values += [(f'rejected.{k}', str(v)) for k, v in sorted(stats.rejected.items())]
    values.append(('wrenches_rejected', str(sum(stats.wrench_rejected.values()))))
    values += [(f'wrench_rejected.{k}', str(v))
               for k, v in sorted(stats.wrench_rejected.items())]
    for name in ('messages_lost', 'messages_missing'):
        table = getattr(stats, name)
        values.append((name, str(sum(table.values()))))
        values += [(f'{name}.{k}', str(v)) for k, v in sorted(table.items())]
    values += [
        ('duplicate_parts', str(stats.duplicates)),
        ('out_of_order_parts', str(stats.out_of_order)),
        ('yaw_warnings', str(stats.yaw_warnings)),
        ('wrench_expired', str(stats.wrench_expired)),
        ('compute_time_p50_us', _number(p50)),
        ('compute_time_p99_us', _number(p99)),
        ('last_condition_number', _number(stats.last_condition_number)),
        ('last_min_stroke_margin_m', _number(stats.last_min_stroke_margin)),
        ('last_min_stroke_margin_leg', str(stats.last_min_stroke_margin_leg or 'n/a')),
        ('trajectories_computed', str(stats.trajectories_computed)),
        ('trajectories_rejected', str(stats.trajectories_rejected)),
        ('trajectories_partial', str(stats.trajectories_partial)),
        ('trajectory_points_withheld', str(stats.trajectory_points_withheld)),
        ('trajectory_compute_time_p50_us', _number(t50)),
        ('trajectory_compute_time_p99_us', _number(t99)),
        ('last_rejection', stats.last_rejection),
        ('last_warning', stats.last_warning),
    ]
    if stats.limits:  # drive limits set: the totals, then per limit and leg
        values += [('samples_over_limits', str(stats.samples_over_limits))] + list(stats.limits)
    return tuple(values)


__all__ = ['diagnostic_values', 'DiagnosticReport', 'DiagnosticsReporter', 'ERROR', 'OK',
           'WARN']
