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
The ROS 2 message classes the builders use: rosbags' Jazzy classes or rclpy's.

Reading needs no classes (``objects`` uses attribute access only); building does, and
both kinds of class take every field as a keyword argument. ``MessageTypes.from_rosbags``
serves the tests and the offline tools, ``MessageTypes.from_ros`` the rclpy nodes.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import importlib
from typing import Any, Callable, Dict, List

import numpy as np

#: Field name -> message type of every class the builders use.
TYPE_PATHS: Dict[str, str] = {
    'Time': 'builtin_interfaces/msg/Time',
    'Duration': 'builtin_interfaces/msg/Duration',
    'Header': 'std_msgs/msg/Header',
    'Float64': 'std_msgs/msg/Float64',
    'Float64MultiArray': 'std_msgs/msg/Float64MultiArray',
    'MultiArrayLayout': 'std_msgs/msg/MultiArrayLayout',
    'MultiArrayDimension': 'std_msgs/msg/MultiArrayDimension',
    'Vector3': 'geometry_msgs/msg/Vector3',
    'Vector3Stamped': 'geometry_msgs/msg/Vector3Stamped',
    'Point': 'geometry_msgs/msg/Point',
    'Quaternion': 'geometry_msgs/msg/Quaternion',
    'Pose': 'geometry_msgs/msg/Pose',
    'PoseStamped': 'geometry_msgs/msg/PoseStamped',
    'Twist': 'geometry_msgs/msg/Twist',
    'TwistStamped': 'geometry_msgs/msg/TwistStamped',
    'Accel': 'geometry_msgs/msg/Accel',
    'AccelStamped': 'geometry_msgs/msg/AccelStamped',
    'Wrench': 'geometry_msgs/msg/Wrench',
    'WrenchStamped': 'geometry_msgs/msg/WrenchStamped',
    'JointState': 'sensor_msgs/msg/JointState',
    'JointTrajectory': 'trajectory_msgs/msg/JointTrajectory',
    'JointTrajectoryPoint': 'trajectory_msgs/msg/JointTrajectoryPoint',
    'DiagnosticArray': 'diagnostic_msgs/msg/DiagnosticArray',
    'DiagnosticStatus': 'diagnostic_msgs/msg/DiagnosticStatus',
    'KeyValue': 'diagnostic_msgs/msg/KeyValue',
    'Transform': 'geometry_msgs/msg/Transform',
    'MultiDOFJointTrajectory': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'MultiDOFJointTrajectoryPoint': 'trajectory_msgs/msg/MultiDOFJointTrajectoryPoint',
}


def _numpy_floats(values: np.ndarray) -> np.ndarray:
    """Return a float64[] field value as rosbags wants it: a float64 numpy array (a copy)."""
    return np.array(values, dtype=np.float64)


def _array_floats(values: np.ndarray) -> array.array:
    """Return a float64[] field value as rclpy wants it: array.array('d')."""
    return array.array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


@dataclass(frozen=True)
class MessageTypes:
    """The message classes the builders use, plus how to fill a float64[] field."""

    Time: Any
    Duration: Any
    Header: Any
    Float64: Any
    Float64MultiArray: Any
    MultiArrayLayout: Any
    MultiArrayDimension: Any
    Vector3: Any
    Vector3Stamped: Any
    Point: Any
    Quaternion: Any
    Pose: Any
    PoseStamped: Any
    Twist: Any
    TwistStamped: Any
    Accel: Any
    AccelStamped: Any
    Wrench: Any
    WrenchStamped: Any
    JointState: Any
    JointTrajectory: Any
    JointTrajectoryPoint: Any
    DiagnosticArray: Any
    DiagnosticStatus: Any
    KeyValue: Any
    Transform: Any
    MultiDOFJointTrajectory: Any
    MultiDOFJointTrajectoryPoint: Any
    float_array: Callable[[np.ndarray], Any]

    @classmethod
    def from_rosbags(cls, typestore: Any = None) -> 'MessageTypes':
        """Return the ROS 2 Jazzy classes of a rosbags typestore (default: Jazzy's)."""
        if typestore is None:
            from rosbags.typesys import get_typestore, Stores
            typestore = get_typestore(Stores.ROS2_JAZZY)
        t = typestore.types
        return cls(**{name: t[path] for name, path in TYPE_PATHS.items()},
                   float_array=_numpy_floats)

    @classmethod
    def from_ros(cls) -> 'MessageTypes':
        """Return the rclpy message classes (needs a sourced ROS 2 installation)."""
        classes = {}
        for name, path in TYPE_PATHS.items():
            package, _, type_name = path.split('/')
            classes[name] = getattr(importlib.import_module(f'{package}.msg'), type_name)
        return cls(**classes, float_array=_array_floats)

    def float_rows(self, values: np.ndarray) -> List[Any]:
        """Return the rows of an (N, k) array as N float64[] field values."""
        return [self.float_array(row) for row in np.asarray(values, dtype=np.float64)]
