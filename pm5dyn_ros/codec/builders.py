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
Building message objects (rclpy's or rosbags' classes) from numbers and results.

``OutputBuilder`` turns a ``DynamicsResult`` into the node's output messages, for library
users and tests that want message objects (the node itself publishes the bytes of
``cdr.OutputEncoder``, which are identical). The input builders (``motion_messages``,
``task_messages``, ``wrench_message``, ``trajectory_message``,
``task_trajectory_message``) make the node's inputs, for the trajectory publisher, the
offline bag writer and the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.stamps import ns_to_sec_nanosec
from pm5dyn_ros.codec.values import ACCELERATION, OMEGA, OMEGA_DOT, ORIENTATION, POSITION, VELOCITY
from pm5dyn_ros.core.kinematics import platform_rows_from_task

Vec3 = Tuple[float, float, float]
Quat = Tuple[float, float, float, float]  # x, y, z, w


def header(types: MessageTypes, stamp_ns: int, frame_id: str) -> Any:
    """Return a std_msgs/Header with the stamp (integer ns) and frame id."""
    sec, nanosec = ns_to_sec_nanosec(stamp_ns)
    return types.Header(stamp=types.Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def duration(types: MessageTypes, ns: int) -> Any:
    """Return a builtin_interfaces/Duration of ``ns`` nanoseconds."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return types.Duration(sec=sec, nanosec=nanosec)


# --------------------------------------------------------------------------- outputs

@dataclass(frozen=True)
class SampleMessages:
    """The output messages of one computed sample (``joint_trajectory`` may be None)."""

    forces: Any                    # std_msgs/Float64MultiArray [f1..f5]
    joint_state: Any               # sensor_msgs/JointState
    constraint_torque: Any         # geometry_msgs/Vector3Stamped, tau_c n_c in {A}
    constraint_torque_scalar: Any  # std_msgs/Float64, signed tau_c
    joint_trajectory: Optional[Any]  # trajectory_msgs/JointTrajectory, one point


@dataclass(frozen=True)
class TrajectoryMessages:
    """The two output messages of one desired_trajectory message."""

    joint_trajectory: Any              # JointTrajectory: l, l_dot, l_ddot, f per point
    constraint_torque_trajectory: Any  # JointTrajectory: effort = [tau_c] per point


class OutputBuilder:
    """
    Build the node's output messages from results (the messages of ``cdr.OutputEncoder``).

    Every message of a sample or trajectory carries the input's stamp and the base frame;
    the forces' layout is one dimension ``actuators`` of size 5.
    """

    def __init__(self, types: MessageTypes, joint_names: Sequence[str], base_frame: str,
                 constraint_joint: str = 'leg_1_upu_constraint') -> None:
        """Prepare the builder for these actuator names, frame and constraint joint."""
        self.types = types
        self.joint_names = list(joint_names)
        self.base_frame = base_frame
        self.constraint_names = [constraint_joint]
        n = len(self.joint_names)
        self._layout = types.MultiArrayLayout(
            dim=[types.MultiArrayDimension(label='actuators', size=n, stride=n)],
            data_offset=0)

    def sample(self, stamp_ns: int, result: Any,
               trajectory_time_from_start_ns: Optional[int] = None) -> SampleMessages:
        """
        Return the output messages of one valid sample from its one-sample result.

        With ``trajectory_time_from_start_ns`` the sample is also a one-point
        JointTrajectory with that time_from_start.
        """
        t = self.types
        fa = t.float_array
        hdr = header(t, stamp_ns, self.base_frame)
        vec = result.tau_c_vec
        trajectory = None
        if trajectory_time_from_start_ns is not None:
            trajectory = self.trajectory(stamp_ns, result,
                                         [trajectory_time_from_start_ns]).joint_trajectory
        return SampleMessages(
            t.Float64MultiArray(layout=self._layout, data=fa(result.f)),
            joint_state_message(t, hdr, self.joint_names, result.l, result.ld, result.f),
            t.Vector3Stamped(header=hdr, vector=t.Vector3(x=float(vec[0]), y=float(vec[1]),
                                                          z=float(vec[2]))),
            t.Float64(data=float(result.tau_c)), trajectory)

    def trajectory(self, stamp_ns: int, result: Any,
                   time_from_start_ns: Sequence[int]) -> TrajectoryMessages:
        """
        Return the two trajectory messages of the points of ``result``.

        ``result`` is a batch (N,) result or a one-sample one; point k gets
        ``time_from_start_ns[k]`` (normalised: 0 <= nanosec < 1e9).
        """
        t = self.types
        hdr = header(t, stamp_ns, self.base_frame)
        l, ld, ldd, f = (np.atleast_2d(a) for a in (result.l, result.ld, result.ldd, result.f))
        tau = np.atleast_1d(np.asarray(result.tau_c, dtype=np.float64))
        empty = t.float_array(np.empty(0))
        points: List[Any] = []
        torques: List[Any] = []
        for k, tfs in enumerate(time_from_start_ns):
            d = duration(t, int(tfs))
            points.append(t.JointTrajectoryPoint(
                positions=t.float_array(l[k]), velocities=t.float_array(ld[k]),
                accelerations=t.float_array(ldd[k]), effort=t.float_array(f[k]),
                time_from_start=d))
            torques.append(t.JointTrajectoryPoint(
                positions=empty, velocities=empty, accelerations=empty,
                effort=t.float_array(tau[k:k + 1]), time_from_start=d))
        return TrajectoryMessages(
            t.JointTrajectory(header=hdr, joint_names=self.joint_names, points=points),
            t.JointTrajectory(header=hdr, joint_names=self.constraint_names, points=torques))


def diagnostic_array(types: MessageTypes, stamp_ns: int, level: int, name: str,
                     message: str, hardware_id: str,
                     values: Sequence[Tuple[str, str]]) -> Any:
    """Return a DiagnosticArray holding one DiagnosticStatus with key/value pairs."""
    level_is_bytes = isinstance(getattr(types.DiagnosticStatus, 'OK', 0), bytes)  # rclpy
    status = types.DiagnosticStatus(
        level=int(level).to_bytes(1, 'little') if level_is_bytes else int(level),
        name=name, message=message, hardware_id=hardware_id,
        values=[types.KeyValue(key=k, value=v) for k, v in values])
    return types.DiagnosticArray(header=header(types, stamp_ns, ''), status=[status])


# --------------------------------------------------------------------------- inputs

def _vec3(cls: Any, v: Sequence[float]) -> Any:
    return cls(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(types: MessageTypes, q: Sequence[float]) -> Any:
    return types.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def motion_messages(types: MessageTypes, stamp_ns: int, frame_id: str, position: Vec3,
                    orientation: Quat, velocity: Vec3, omega: Vec3, acceleration: Vec3,
                    omega_dot: Vec3) -> Tuple[Any, Any, Any]:
    """
    Return (PoseStamped, TwistStamped, AccelStamped) of one commanded platform motion.

    All three share the stamp and the frame (the base frame): the inputs of one sample.
    """
    hdr = header(types, stamp_ns, frame_id)
    pose = types.PoseStamped(header=hdr, pose=types.Pose(
        position=_vec3(types.Point, position), orientation=_quat(types, orientation)))
    twist = types.TwistStamped(header=hdr, twist=types.Twist(
        linear=_vec3(types.Vector3, velocity), angular=_vec3(types.Vector3, omega)))
    accel = types.AccelStamped(header=hdr, accel=types.Accel(
        linear=_vec3(types.Vector3, acceleration), angular=_vec3(types.Vector3, omega_dot)))
    return pose, twist, accel


def task_messages(types: MessageTypes, model: Any, stamp_ns: int, frame_id: str,
                  x: Sequence[float], xd: Sequence[float],
                  xdd: Sequence[float]) -> Tuple[Any, Any, Any]:
    """
    Return (PoseStamped, TwistStamped, AccelStamped) of task state (x, xd, xdd).

    gamma and its rates come from the UPU constraint of ``model``
    (``kinematics.platform_rows_from_task``), so the node projects the messages back to
    (x, xd, xdd) with no yaw disagreement.
    """
    row = platform_rows_from_task(model, x, xd, xdd)[0]
    return motion_messages(types, stamp_ns, frame_id, row[POSITION], row[ORIENTATION],
                           row[VELOCITY], row[OMEGA], row[ACCELERATION], row[OMEGA_DOT])


def joint_state_message(types: MessageTypes, hdr: Any, names: Sequence[str],
                        position: Any, velocity: Any, effort: Any) -> Any:
    """Return a JointState: positions (m), velocities (m/s), efforts (N) of ``names``."""
    fa = types.float_array
    return types.JointState(header=hdr, name=list(names), position=fa(position),
                            velocity=fa(velocity), effort=fa(effort))


def wrench_message(types: MessageTypes, stamp_ns: int, frame_id: str, force: Vec3,
                   torque: Vec3) -> Any:
    """Return a WrenchStamped (force N, torque N m about the origin of ``frame_id``)."""
    return types.WrenchStamped(header=header(types, stamp_ns, frame_id), wrench=types.Wrench(
        force=_vec3(types.Vector3, force), torque=_vec3(types.Vector3, torque)))


def trajectory_message(types: MessageTypes, stamp_ns: int, frame_id: str, joint_name: str,
                       time_from_start_ns: Sequence[int], position: np.ndarray,
                       orientation: np.ndarray, velocity: np.ndarray, omega: np.ndarray,
                       acceleration: np.ndarray, omega_dot: np.ndarray) -> Any:
    """
    Return a MultiDOFJointTrajectory of N platform motions (arrays (N, 3) / (N, 4)).

    One joint (``joint_name``); point k has transforms[0] = (position, orientation (x, y,
    z, w)), velocities[0] = (velocity, omega), accelerations[0] = (acceleration,
    omega_dot) and time_from_start ``time_from_start_ns[k]``; its time is the header
    stamp plus that.
    """
    t = types
    points = [t.MultiDOFJointTrajectoryPoint(
        transforms=[t.Transform(translation=_vec3(t.Vector3, position[k]),
                                rotation=_quat(t, orientation[k]))],
        velocities=[t.Twist(linear=_vec3(t.Vector3, velocity[k]),
                            angular=_vec3(t.Vector3, omega[k]))],
        accelerations=[t.Twist(linear=_vec3(t.Vector3, acceleration[k]),
                               angular=_vec3(t.Vector3, omega_dot[k]))],
        time_from_start=duration(t, int(tfs))) for k, tfs in enumerate(time_from_start_ns)]
    return t.MultiDOFJointTrajectory(header=header(t, stamp_ns, frame_id),
                                     joint_names=[joint_name], points=points)


def task_trajectory_message(types: MessageTypes, model: Any, stamp_ns: int, frame_id: str,
                            joint_name: str, time_from_start_ns: Sequence[int],
                            x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> Any:
    """
    Return the MultiDOFJointTrajectory of task states (x, xd, xdd), each (N, 5).

    gamma and its rates come from the UPU constraint (as in ``task_messages``).
    """
    rows = platform_rows_from_task(model, x, xd, xdd)
    return trajectory_message(types, stamp_ns, frame_id, joint_name, time_from_start_ns,
                              rows[:, POSITION], rows[:, ORIENTATION], rows[:, VELOCITY],
                              rows[:, OMEGA], rows[:, ACCELERATION], rows[:, OMEGA_DOT])
