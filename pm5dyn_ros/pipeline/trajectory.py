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
The desired_trajectory input: one MultiDOFJointTrajectory message, one or many points.

Point k's time is header.stamp + time_from_start[k]; the external wrench is looked up at
that time. Every point goes through the rules of a three-topic sample (``rules``,
``compute``): the points of a message, one or many, are checked, computed and judged
together (``checked_trajectory``, ``compute_batch``). A bad point is rejected with its
reason and index, and then nothing is published unless ``trajectory_partial_output`` is
set (the good points are published then), so a controller never gets a trajectory with
holes by default.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
from pm5dyn_ros.codec.values import TrajectoryRows
from pm5dyn_ros.core import DynamicsResult, Model
from pm5dyn_ros.core.limit_monitor import LimitMonitor
from pm5dyn_ros.pipeline.compute import compute_batch, Computed, count_limits
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.counters import Counters
from pm5dyn_ros.pipeline.rules import (
    checked_trajectory, Notice, point_fields, Rejection, result_rows, trajectory_error,
)
from pm5dyn_ros.pipeline.wrench import WrenchTracker


@dataclass(slots=True)
class TrajectoryOutcome:
    """
    What became of one desired_trajectory message.

    ``published`` holds the indices of the points to publish (empty: publish nothing);
    ``rejections`` one ``Rejection`` per bad point (with its index) or one for the whole
    message; ``point_times_ns`` the point times; ``computed`` the points' computation
    (None if nothing was computed) and ``x`` (N, 5) the task states the core saw (NaN for
    a point refused before computing).
    """

    stamp_ns: int
    time_from_start_ns: np.ndarray
    computed: Optional[Computed] = None
    rejections: Tuple[Rejection, ...] = ()
    notices: Tuple[Notice, ...] = ()
    published: Tuple[int, ...] = ()
    point_times_ns: Tuple[int, ...] = ()
    x: Optional[np.ndarray] = None

    @property
    def result(self) -> Optional[DynamicsResult]:
        """Return every point's result as a batch ``DynamicsResult`` (None: not computed)."""
        return None if self.computed is None else self.computed.result()

    def published_result(self) -> DynamicsResult:
        """Return the results of the published points, as a batch."""
        assert self.computed is not None and self.published
        return result_rows(self.computed.result(), np.array(self.published, dtype=np.int64))

    def published_time_from_start_ns(self) -> np.ndarray:
        """Return the time_from_start (ns) of the published points."""
        if len(self.published) == self.time_from_start_ns.shape[0]:
            return self.time_from_start_ns
        return self.time_from_start_ns[list(self.published)]


def compute_trajectory(model: Model, config: PipelineConfig, counters: Counters,
                       wrenches: WrenchTracker, rows: TrajectoryRows,
                       limits: Optional[LimitMonitor] = None) -> TrajectoryOutcome:
    """
    Apply the rules to every point of a decoded desired_trajectory and compute them.

    Counts the rejections, the warnings and a message withheld or published in part; the
    caller counts a published message (``engine.LaneHooks.accepted_points``). ``limits``
    counts the published points over a drive limit (``compute.count_limits``).
    """
    stamp = rows.stamp_ns
    tfs = np.asarray(rows.time_from_start_ns, dtype=np.int64)
    error = trajectory_error(rows, config.base_frame)
    if error is not None:
        counters.trajectories_rejected += 1
        rejection = Rejection(error.code, str(error))
        counters.note_rejection(rejection.code, rejection.message)
        return TrajectoryOutcome(stamp, tfs, rejections=(rejection,))
    times = tfs + stamp
    n = len(rows)
    joint = rows.joint_index
    motions, errors = checked_trajectory(rows, config.quaternion_tolerance)
    refused = {i: Rejection(e.code, str(e), i) for i, e in errors}
    out = compute_batch(model, config, counters, motions, times,
                        wrenches.take_times(times), refused, lambda i: point_fields(i, joint))
    for rejection in out.rejections:
        counters.note_rejection(rejection.code, rejection.message)
    x = out.x.copy()
    if refused:
        x[list(refused)] = math.nan
    rejected = len(out.rejections)
    if rejected and (not config.trajectory_partial_output or rejected == n):
        counters.trajectories_rejected += 1
        counters.trajectory_points_withheld += n - rejected
        published: Tuple[int, ...] = ()
    elif rejected:
        published = tuple(np.flatnonzero(out.good).tolist())
        counters.trajectories_partial += 1
    else:
        published = tuple(range(n))
    if limits is not None:
        count_limits(limits, counters, out.computed.rows, times, published)
    return TrajectoryOutcome(stamp, tfs, out.computed, out.rejections, out.notices,
                             published, tuple(times.tolist()), x)
