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
The decoded form of the node's input messages: what the codecs give the pipeline.

Both decoders, ``cdr`` (serialized bytes, the node and the replay) and ``objects``
(message objects of rclpy or rosbags, the library), produce these types, so the pipeline
has one input path. Numbers are as received: the pipeline's rules
(``pipeline.rules``) check and normalise them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Tuple

import numpy as np

#: Columns of a platform motion row (``TrajectoryRows.rows``, ``MOTION_COLUMNS`` wide):
#: position of O_B (3), orientation quaternion x, y, z, w (4), velocity (3), angular
#: velocity (3), acceleration (3), angular acceleration (3), all in the base frame.
POSITION, ORIENTATION = slice(0, 3), slice(3, 7)
VELOCITY, OMEGA = slice(7, 10), slice(10, 13)
ACCELERATION, OMEGA_DOT = slice(13, 16), slice(16, 19)
MOTION_COLUMNS = 19


class StampedValues(NamedTuple):
    """
    A decoded PoseStamped, TwistStamped, AccelStamped or WrenchStamped.

    ``values``: PoseStamped position x, y, z and orientation x, y, z, w (7); the others
    linear / force x, y, z then angular / torque x, y, z (6). A NamedTuple: one is made
    per message at 1 kHz.
    """

    stamp_ns: int
    frame_id: str
    values: Tuple[float, ...]


@dataclass(slots=True, eq=False)
class TrajectoryRows:
    """
    A decoded MultiDOFJointTrajectory, reduced to the platform joint (``joint_index``).

    ``rows`` (N, 19) float64: per point the joint's transform, velocity and acceleration
    in the columns above; NaN where ``missing`` (the point has no transform, velocity or
    acceleration for the joint, or the joint is not in ``joint_names``: ``joint_index``
    -1). ``time_from_start_sec`` and ``time_from_start_nanosec`` are the values as sent
    (int64), ``time_from_start_ns`` is sec * 1e9 + nanosec. ``entries`` (N, 3) int64: how
    many transforms, velocities and accelerations each point has.
    """

    stamp_ns: int
    frame_id: str
    joint_names: Tuple[str, ...]
    joint_index: int
    rows: np.ndarray
    time_from_start_sec: np.ndarray
    time_from_start_nanosec: np.ndarray
    time_from_start_ns: np.ndarray
    missing: np.ndarray
    entries: np.ndarray

    def __len__(self) -> int:
        """Return the number of points."""
        return int(self.rows.shape[0])
