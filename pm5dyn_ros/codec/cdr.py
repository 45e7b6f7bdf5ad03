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
Fast CDR codec: serialized ROS 2 messages straight to numbers and back, no objects.

The live node (subscriptions and publishers with raw bytes) and the offline replay (bag
records) use this instead of building message objects: decoding a stamped input costs
about a microsecond, a trajectory of N points one numpy record view, and the outputs
are written from precomputed templates. No rclpy; rosbags only for big-endian input.

The codec is cut by what it holds: the wire format (``cdr_format``: XCDR1 as ROS 2 uses
it, the checking ``Reader``, ``Template`` and ``Pattern``), decoding (``decode``, which
``decode_rows`` assembles into ``values.TrajectoryRows``), the pieces both encoders use
(``encode``), encoding the inputs (``encode_inputs``, for bags and tests) and the outputs
(``encode_outputs``); ``message_types`` holds the message classes of the object builders.
This module is the public API of the bytes:

* ``CdrError`` (``msgtype``, ``offset``, ``reason``, ``code``: ``truncated_message`` or
  ``malformed_message``), the only exception a decoder raises;
* ``decode_pose_stamped`` / ``decode_twist_stamped`` / ``decode_accel_stamped`` /
  ``decode_wrench_stamped`` -> ``StampedValues(stamp_ns, frame_id, values)``;
* ``decode_multidof_trajectory(data, joint_name)`` -> ``TrajectoryRows``;
* ``OutputEncoder(joint_names, base_frame, constraint_joint)``: ``forces``,
  ``joint_state``, ``constraint_torque``, ``constraint_torque_scalar``,
  ``joint_trajectory``, ``constraint_trajectory``, ``encode_samples``;
* ``encode_pose_stamped`` / ``encode_twist_stamped`` / ``encode_accel_stamped`` /
  ``encode_wrench_stamped``, ``encode_multidof_trajectory`` and ``MultiDofEncoder``
  (the input messages, for the trajectory publisher, bag writers and tests).
"""

from pm5dyn_ros.codec.cdr_format import (
    CDR_LE_HEADER, CdrError, MALFORMED, split_ns, TRUNCATED)
from pm5dyn_ros.codec.decode import (
    ACCEL_STAMPED, decode_accel_stamped, decode_multidof_trajectory, decode_pose_stamped,
    decode_twist_stamped, decode_wrench_stamped, MULTIDOF_TRAJECTORY, POSE_STAMPED,
    TWIST_STAMPED, WRENCH_STAMPED)
from pm5dyn_ros.codec.decode_rows import ROW_COLUMNS
from pm5dyn_ros.codec.encode_inputs import (
    encode_accel_stamped, encode_multidof_trajectory, encode_pose_stamped,
    encode_twist_stamped, encode_wrench_stamped, MultiDofEncoder)
from pm5dyn_ros.codec.encode_outputs import OutputEncoder
from pm5dyn_ros.codec.values import StampedValues, TrajectoryRows

__all__ = [
    'ACCEL_STAMPED', 'CDR_LE_HEADER', 'CdrError', 'decode_accel_stamped',
    'decode_multidof_trajectory', 'decode_pose_stamped', 'decode_twist_stamped',
    'decode_wrench_stamped', 'encode_accel_stamped', 'encode_multidof_trajectory',
    'encode_pose_stamped', 'encode_twist_stamped', 'encode_wrench_stamped', 'MALFORMED',
    'MULTIDOF_TRAJECTORY', 'MultiDofEncoder', 'OutputEncoder', 'POSE_STAMPED',
    'ROW_COLUMNS', 'split_ns', 'StampedValues', 'TrajectoryRows', 'TRUNCATED',
    'TWIST_STAMPED', 'WRENCH_STAMPED',
]
