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
The node's topics: the one table of names, message types, directions and meanings.

Names are relative (so namespaces and remaps apply); a bag stores them with a leading
'/'. The node, the offline tools, the trajectory publisher and the README's topic table
all read this table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple


@dataclass(frozen=True)
class Topic:
    """One topic of the dynamics node."""

    name: str
    msgtype: str
    direction: str  # 'in' or 'out'
    meaning: str
    unit: str = ''


DESIRED_POSE = 'desired_pose'
DESIRED_TWIST = 'desired_twist'
DESIRED_ACCEL = 'desired_accel'
EXTERNAL_WRENCH = 'external_wrench'
DESIRED_TRAJECTORY = 'desired_trajectory'
FORCES = 'feedforward/forces'
JOINT_STATE = 'feedforward/joint_state'
CONSTRAINT_TORQUE = 'feedforward/upu_constraint_torque'
CONSTRAINT_TORQUE_SCALAR = 'feedforward/upu_constraint_torque_scalar'
JOINT_TRAJECTORY = 'feedforward/joint_trajectory'
CONSTRAINT_TORQUE_TRAJECTORY = 'feedforward/upu_constraint_torque_trajectory'
DIAGNOSTICS = '/diagnostics'

_TRAJ = 'trajectory_msgs/msg/JointTrajectory'

TOPICS: Dict[str, Topic] = {t.name: t for t in (
    Topic(DESIRED_POSE, 'geometry_msgs/msg/PoseStamped', 'in',
          'O_B position and {B} orientation in the base frame {A}', 'm, unit quaternion'),
    Topic(DESIRED_TWIST, 'geometry_msgs/msg/TwistStamped', 'in',
          'velocity of O_B and angular velocity, in {A}', 'm/s, rad/s'),
    Topic(DESIRED_ACCEL, 'geometry_msgs/msg/AccelStamped', 'in',
          'acceleration of O_B and angular acceleration, in {A}', 'm/s², rad/s²'),
    Topic(DESIRED_TRAJECTORY, 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'in',
          'pose, twist and acceleration of one or many points per message (the 1 kHz '
          'input)', 'as above'),
    Topic(EXTERNAL_WRENCH, 'geometry_msgs/msg/WrenchStamped', 'in, optional',
          'load on the platform in `header.frame_id` (`base_frame` or `platform_frame`), '
          "moment about that frame's origin", 'N, N·m'),
    Topic(FORCES, 'std_msgs/msg/Float64MultiArray', 'out',
          '`[f1..f5]`, leg 1 = UPU leg, f > 0 extends the leg', 'N'),
    Topic(JOINT_STATE, 'sensor_msgs/msg/JointState', 'out',
          'position l, velocity l̇, effort f of the five actuators', 'm, m/s, N'),
    Topic(CONSTRAINT_TORQUE, 'geometry_msgs/msg/Vector3Stamped', 'out', 'τ_c n_c in {A}',
          'N·m'),
    Topic(CONSTRAINT_TORQUE_SCALAR, 'std_msgs/msg/Float64', 'out',
          'signed τ_c = M_1 · n_c', 'N·m'),
    Topic(JOINT_TRAJECTORY, _TRAJ, 'out (trajectory input, or `publish_joint_trajectory`)',
          'per point: positions l, velocities l̇, accelerations l̈, effort f',
          'm, m/s, m/s², N'),
    Topic(CONSTRAINT_TORQUE_TRAJECTORY, _TRAJ, 'out (trajectory input)',
          'one joint (`constraint_joint`), effort = τ_c per point, same stamp and '
          '`time_from_start` as `feedforward/joint_trajectory`', 'N·m'),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', 'out',
          'every `diagnostics_period`: counts computed / dropped / lost / rejected (by '
          'reason), compute time p50/p99, condition number, smallest stroke margin'),
)}

#: A topic of the offline tools beyond the node's: pm5dyn-identify's measured actuators.
MEASURED_JOINT_STATE = 'measured_joint_state'
TOOL_TOPICS: Dict[str, Topic] = {MEASURED_JOINT_STATE: Topic(
    MEASURED_JOINT_STATE, 'sensor_msgs/msg/JointState', 'in (pm5dyn-identify)',
    'measured actuator forces as effort (and lengths as position), by joint name',
    'N (m)')}

#: The three parts of a sample, then the optional wrench.
MOTION_INPUTS: Tuple[str, ...] = (DESIRED_POSE, DESIRED_TWIST, DESIRED_ACCEL)
INPUTS: Tuple[str, ...] = MOTION_INPUTS + (EXTERNAL_WRENCH,)
#: The four outputs of every computed three-topic sample.
SAMPLE_OUTPUTS: Tuple[str, ...] = (FORCES, JOINT_STATE, CONSTRAINT_TORQUE,
                                   CONSTRAINT_TORQUE_SCALAR)
#: The two outputs of a desired_trajectory message.
TRAJECTORY_OUTPUTS: Tuple[str, ...] = (JOINT_TRAJECTORY, CONSTRAINT_TORQUE_TRAJECTORY)


def msgtype(name: str) -> str:
    """Return the message type of node topic ``name``."""
    return TOPICS[name].msgtype
