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
The pipeline's counters: one set, kept by the processor, read by diagnostics and summaries.

``Counters`` is mutable and owned by one ``DynamicsEngine`` (the pairing and the
wrench rule count into it too); ``Counters.snapshot`` returns an independent copy for
the diagnostics, the replay summary and tests. Totals are since start.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import math
from typing import Dict, List, Sequence, Tuple

import numpy as np


_SEQUENCES = (tuple, list)  # margins of these types have .index: no copy


@dataclass
class Counters:
    """Every count of the pipeline, plus the latest geometry and texts."""

    computed: int = 0                 # samples (three-topic or trajectory points) computed
    paired: int = 0                   # complete three-topic samples
    dropped_incomplete: int = 0       # three-topic samples that never completed
    duplicates: int = 0               # a second part of one kind for one stamp
    out_of_order: int = 0             # a part older than what was already emitted
    rejected: Dict[str, int] = field(default_factory=dict)         # by rejection code
    wrench_rejected: Dict[str, int] = field(default_factory=dict)  # by rejection code
    messages_lost: Dict[str, int] = field(default_factory=dict)    # by topic (DDS event)
    messages_missing: Dict[str, int] = field(default_factory=dict)  # by topic (stamp gaps)
    yaw_warnings: int = 0
    wrench_expired: int = 0
    trajectories_computed: int = 0    # desired_trajectory messages published
    trajectories_rejected: int = 0    # ... not published
    trajectories_partial: int = 0     # ... published without their rejected points
    trajectory_points_withheld: int = 0  # good points not published with a rejected message
    lane_decoded: int = 0             # input messages the fast lane decoded and checked
    lane_computed: int = 0            # samples and trajectory messages it computed, encoded
    last_condition_number: float = math.nan
    last_min_stroke_margin: float = math.nan
    last_min_stroke_margin_leg: int = 0
    last_rejection: str = ''
    last_rejection_code: str = ''
    rejections_noted: int = 0         # every rejection (samples, points, wrenches, bytes)
    last_warning: str = ''
    samples_over_limits: int = 0      # computed samples over a drive limit (not rejected)
    limits: Tuple[Tuple[str, str], ...] = ()  # per limit and leg: count, worst (stats only)
    compute_time_us: Tuple[float, float] = (math.nan, math.nan)     # p50, p99, samples
    trajectory_time_us: Tuple[float, float] = (math.nan, math.nan)  # p50, p99, messages

    def count(self, table: Dict[str, int], key: str, n: int = 1) -> None:
        """Add ``n`` to ``table[key]`` (one of the per-code or per-topic tables)."""
        table[key] = table.get(key, 0) + n

    def note_rejection(self, code: str, message: str, wrench: bool = False) -> None:
        """Count a rejected sample (or external wrench) by its code and keep its text."""
        self.count(self.wrench_rejected if wrench else self.rejected, code)
        self.last_rejection = message
        self.last_rejection_code = code
        self.rejections_noted += 1

    def note_geometry(self, margin: Sequence[float], cond: float) -> None:
        """Keep a computed sample's stroke margins (5) and condition number (finite ones)."""
        values = margin if margin.__class__ in _SEQUENCES else list(margin)
        smallest = min(values)
        if math.isfinite(smallest + sum(values) + cond):  # NaN would break min()
            leg = values.index(smallest)
            self.last_condition_number = float(cond)
            self.last_min_stroke_margin = float(smallest)
            self.last_min_stroke_margin_leg = leg + 1

    def snapshot(self) -> 'Counters':
        """Return an independent copy (the tables copied too)."""
        return copy.deepcopy(self)


class TimingWindow:
    """The last ``size`` durations (ns) of something, for p50 / p99 in microseconds."""

    def __init__(self, size: int) -> None:
        """Keep up to ``size`` >= 1 durations."""
        self._buf: List[int] = []  # a ring once full: a list item costs less than numpy's
        self._size = size
        self._count = 0

    def add(self, ns: int) -> None:
        """Record one duration in nanoseconds."""
        if self._count < self._size:
            self._buf.append(ns)
        else:
            self._buf[self._count % self._size] = ns
        self._count += 1

    def percentiles_us(self) -> Tuple[float, float]:
        """Return (p50, p99) in microseconds (NaN when nothing was recorded)."""
        if not self._buf:
            return math.nan, math.nan
        p50, p99 = np.percentile(np.array(self._buf, dtype=np.int64), (50.0, 99.0)) / 1e3
        return float(p50), float(p99)
