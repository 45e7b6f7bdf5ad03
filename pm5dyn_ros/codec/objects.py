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
Reading message objects (rclpy's or rosbags' classes) into ``values`` types.

Only attribute access is used, so any class with the ROS 2 field names works. Nothing is
checked here: the pipeline's rules check the numbers (``pipeline.rules``), exactly as for
the ``cdr`` decoder of serialized messages.
"""

from __future__ import annotations

import operator
from typing import Any, List

import numpy as np
from pm5dyn_ros.codec.stamps import NS_PER_S, stamp_to_ns
from pm5dyn_ros.codec.values import MOTION_COLUMNS, StampedValues, TrajectoryRows

# One C-level call reads all numbers of a part of a message.
_POSE = operator.attrgetter('pose.position.x', 'pose.position.y', 'pose.position.z',
                            'pose.orientation.x', 'pose.orientation.y',
                            'pose.orientation.z', 'pose.orientation.w')
_TWIST = operator.attrgetter('twist.linear.x', 'twist.linear.y', 'twist.linear.z',
                             'twist.angular.x', 'twist.angular.y', 'twist.angular.z')
_ACCEL = operator.attrgetter('accel.linear.x', 'accel.linear.y', 'accel.linear.z',
                             'accel.angular.x', 'accel.angular.y', 'accel.angular.z')
_WRENCH = operator.attrgetter('wrench.force.x', 'wrench.force.y', 'wrench.force.z',
                              'wrench.torque.x', 'wrench.torque.y', 'wrench.torque.z')
_TRANSFORM = operator.attrgetter('translation.x', 'translation.y', 'translation.z',
                                 'rotation.x', 'rotation.y', 'rotation.z', 'rotation.w')
_MOTION = operator.attrgetter('linear.x', 'linear.y', 'linear.z', 'angular.x',
                              'angular.y', 'angular.z')


def _stamped(msg: Any, read: Any) -> StampedValues:
    return StampedValues(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                         tuple(map(float, read(msg))))


def pose_values(msg: Any) -> StampedValues:
    """Return a geometry_msgs/PoseStamped's stamp, frame and 7 numbers."""
    return _stamped(msg, _POSE)


def twist_values(msg: Any) -> StampedValues:
    """Return a geometry_msgs/TwistStamped's stamp, frame and 6 numbers."""
    return _stamped(msg, _TWIST)


def accel_values(msg: Any) -> StampedValues:
    """Return a geometry_msgs/AccelStamped's stamp, frame and 6 numbers."""
    return _stamped(msg, _ACCEL)


def wrench_values(msg: Any) -> StampedValues:
    """Return a geometry_msgs/WrenchStamped's stamp, frame, force and torque."""
    return _stamped(msg, _WRENCH)


def trajectory_rows(msg: Any, joint_name: str) -> TrajectoryRows:
    """
    Return a trajectory_msgs/MultiDOFJointTrajectory as ``TrajectoryRows``.

    The rows hold joint ``joint_name``'s transform, velocity and acceleration per point
    (NaN where the joint is not named or a point lacks an entry for it).
    """
    names = tuple(msg.joint_names)
    joint = names.index(joint_name) if joint_name in names else -1
    points = msg.points
    n = len(points)
    entries = np.array([(len(p.transforms), len(p.velocities), len(p.accelerations))
                        for p in points], dtype=np.int64).reshape(n, 3)
    rows = np.full((n, MOTION_COLUMNS), np.nan)
    if joint >= 0:
        values: List[float] = []
        extend = values.extend
        complete = (entries > joint).all(axis=1)
        for p, ok in zip(points, complete.tolist()):
            if ok:
                extend(_TRANSFORM(p.transforms[joint]))
                extend(_MOTION(p.velocities[joint]))
                extend(_MOTION(p.accelerations[joint]))
        rows[complete] = np.array(values, dtype=np.float64).reshape(-1, MOTION_COLUMNS)
    sec = np.array([int(p.time_from_start.sec) for p in points], dtype=np.int64)
    nanosec = np.array([int(p.time_from_start.nanosec) for p in points], dtype=np.int64)
    missing = ~(entries > joint).all(axis=1) if joint >= 0 else np.ones(n, dtype=bool)
    return TrajectoryRows(stamp_to_ns(msg.header.stamp), msg.header.frame_id, names, joint,
                          rows, sec, nanosec, sec * NS_PER_S + nanosec, missing, entries)
