# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""ROS-free conversion between ROS 2 messages and numbers, for the node and the replay.

Everything here works on duck-typed message objects: the classes rclpy generates and the
Jazzy typestore classes of ``rosbags`` alike. Reading needs only attribute access
(``msg.header.stamp.sec``); building needs the classes, passed in as a ``MessageTypes``
namespace (``MessageTypes.from_rosbags()`` for tests and replay,
``MessageTypes.from_ros()`` in the node), and every message is constructed with all of its
fields as keyword arguments, which both kinds of class accept.

Input conversion (``pose_from_msg``, ``twist_from_msg``, ``accel_from_msg``,
``wrench_from_msg``) validates the numbers and raises ``MessageError`` naming the field and
value. Output building (``OutputBuilder``) turns one ``DynamicsResult`` into the node's
output messages; ``motion_messages`` / ``wrench_message`` build the input messages (used by
the trajectory publisher and the offline trajectory tool).
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
from typing import Any, Callable, Optional, Sequence, Tuple

import numpy as np

Vec3 = Tuple[float, float, float]
Quat = Tuple[float, float, float, float]  # x, y, z, w

NS_PER_S = 1_000_000_000

#: Quaternions whose norm is below this are "zero" (no orientation at all).
ZERO_QUATERNION_NORM = 1e-9


class MessageError(ValueError):
    """An input message holds a value that cannot be used.

    ``field`` is the dotted field path including the topic (``desired_pose.pose.position.x``),
    ``value`` the offending value, ``code`` a short reason key for the diagnostics counters.
    """

    def __init__(self, field: str, value: object, reason: str, code: str = 'invalid_input'):
        self.field = field
        self.value = value
        self.reason = reason
        self.code = code
        super().__init__(f'{field} = {value!r}: {reason}')


# --------------------------------------------------------------------------- stamps

def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces Time (or Duration) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> Tuple[int, int]:
    """Split integer nanoseconds into (sec, nanosec) with 0 <= nanosec < 1e9."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def seconds_to_ns(seconds: float) -> int:
    """Return seconds (float) as integer nanoseconds, rounded to the nearest."""
    return int(round(seconds * NS_PER_S))


# --------------------------------------------------------------------------- types

def _numpy_floats(values: np.ndarray) -> np.ndarray:
    """Return a float64[] field value as rosbags wants it: a float64 numpy array (a copy)."""
    return np.array(values, dtype=np.float64)


def _array_floats(values: np.ndarray) -> array.array:
    """Return a float64[] field value as rclpy wants it: array.array('d') (no copy loop)."""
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
    float_array: Callable[[np.ndarray], Any]

    @classmethod
    def from_rosbags(cls, typestore: Any = None) -> 'MessageTypes':
        """Return the ROS 2 Jazzy classes of a rosbags typestore (default: Jazzy's)."""
        if typestore is None:
            from rosbags.typesys import get_typestore, Stores
            typestore = get_typestore(Stores.ROS2_JAZZY)
        t = typestore.types
        return cls(**{name: t[path] for name, path in _TYPE_PATHS.items()},
                   float_array=_numpy_floats)

    @classmethod
    def from_ros(cls) -> 'MessageTypes':
        """Return the rclpy message classes (needs a sourced ROS 2 installation)."""
        import importlib
        classes = {}
        for name, path in _TYPE_PATHS.items():
            package, _, type_name = path.split('/')
            classes[name] = getattr(importlib.import_module(f'{package}.msg'), type_name)
        return cls(**classes, float_array=_array_floats)


_TYPE_PATHS = {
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
}


def header(types: MessageTypes, stamp_ns: int, frame_id: str) -> Any:
    """Return a std_msgs/Header with the stamp (integer ns) and frame id."""
    sec, nanosec = ns_to_sec_nanosec(stamp_ns)
    return types.Header(stamp=types.Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def duration(types: MessageTypes, ns: int) -> Any:
    """Return a builtin_interfaces/Duration of ``ns`` nanoseconds."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return types.Duration(sec=sec, nanosec=nanosec)


# --------------------------------------------------------------------------- input

@dataclass(frozen=True)
class PoseSample:
    """A validated PoseStamped: O_B position (m) and unit quaternion (x, y, z, w)."""

    stamp_ns: int
    frame_id: str
    position: Vec3
    orientation: Quat


@dataclass(frozen=True)
class MotionSample:
    """A validated TwistStamped or AccelStamped: linear and angular parts (SI)."""

    stamp_ns: int
    frame_id: str
    linear: Vec3
    angular: Vec3


@dataclass(frozen=True)
class WrenchSample:
    """A validated WrenchStamped: force (N) and torque (N m) about the frame's origin."""

    stamp_ns: int
    frame_id: str
    force: Vec3
    torque: Vec3


def _vector(obj: Any, field: str) -> Vec3:
    """Return (x, y, z) of a Vector3/Point, rejecting NaN/inf with the field's name."""
    x, y, z = float(obj.x), float(obj.y), float(obj.z)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        for axis, v in (('x', x), ('y', y), ('z', z)):
            if not math.isfinite(v):
                raise MessageError(f'{field}.{axis}', v, 'not a finite number')
    return x, y, z


def normalized_quaternion(q: Any, field: str, tolerance: float) -> Quat:
    """Return the unit quaternion (x, y, z, w) of a geometry_msgs/Quaternion.

    A quaternion whose norm differs from 1 by at most ``tolerance`` is normalised; a
    non-finite, zero or further unnormalised one raises ``MessageError``.
    """
    qx, qy, qz, qw = float(q.x), float(q.y), float(q.z), float(q.w)
    for axis, v in (('x', qx), ('y', qy), ('z', qz), ('w', qw)):
        if not math.isfinite(v):
            raise MessageError(f'{field}.{axis}', v, 'not a finite number')
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    value = (qx, qy, qz, qw)
    if norm < ZERO_QUATERNION_NORM:
        raise MessageError(field, value, 'zero quaternion (no orientation)', 'zero_quaternion')
    if abs(norm - 1.0) > tolerance:
        raise MessageError(field, value, f'quaternion norm {norm:.9g} differs from 1 by more '
                           f'than the tolerance {tolerance:g}', 'unnormalized_quaternion')
    return qx / norm, qy / norm, qz / norm, qw / norm


def pose_from_msg(msg: Any, quaternion_tolerance: float,
                  topic: str = 'desired_pose') -> PoseSample:
    """Convert a geometry_msgs/PoseStamped; raise ``MessageError`` for bad numbers."""
    pose = msg.pose
    return PoseSample(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                      _vector(pose.position, f'{topic}.pose.position'),
                      normalized_quaternion(pose.orientation, f'{topic}.pose.orientation',
                                            quaternion_tolerance))


def twist_from_msg(msg: Any, topic: str = 'desired_twist') -> MotionSample:
    """Convert a geometry_msgs/TwistStamped; raise ``MessageError`` for NaN/inf."""
    tw = msg.twist
    return MotionSample(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                        _vector(tw.linear, f'{topic}.twist.linear'),
                        _vector(tw.angular, f'{topic}.twist.angular'))


def accel_from_msg(msg: Any, topic: str = 'desired_accel') -> MotionSample:
    """Convert a geometry_msgs/AccelStamped; raise ``MessageError`` for NaN/inf."""
    ac = msg.accel
    return MotionSample(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                        _vector(ac.linear, f'{topic}.accel.linear'),
                        _vector(ac.angular, f'{topic}.accel.angular'))


def wrench_from_msg(msg: Any, topic: str = 'external_wrench') -> WrenchSample:
    """Convert a geometry_msgs/WrenchStamped; raise ``MessageError`` for NaN/inf."""
    wr = msg.wrench
    return WrenchSample(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                        _vector(wr.force, f'{topic}.wrench.force'),
                        _vector(wr.torque, f'{topic}.wrench.torque'))


def quaternion_from_matrix(rot: Sequence[Sequence[float]]) -> Quat:
    """Return the unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (rows)."""
    m = np.asarray(rot, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    if q[3] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return tuple(float(c) for c in q)  # type: ignore[return-value]


def _vec3_msg(cls: Any, v: Sequence[float]) -> Any:
    return cls(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def motion_messages(types: MessageTypes, stamp_ns: int, frame_id: str, position: Vec3,
                    orientation: Quat, velocity: Vec3, omega: Vec3, acceleration: Vec3,
                    omega_dot: Vec3) -> Tuple[Any, Any, Any]:
    """Return (PoseStamped, TwistStamped, AccelStamped) of one commanded platform motion.

    All three share the stamp and the frame (the base frame): the inputs of one sample.
    """
    hdr = header(types, stamp_ns, frame_id)
    q = orientation
    pose = types.PoseStamped(header=hdr, pose=types.Pose(
        position=_vec3_msg(types.Point, position),
        orientation=types.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                     w=float(q[3]))))
    twist = types.TwistStamped(header=hdr, twist=types.Twist(
        linear=_vec3_msg(types.Vector3, velocity), angular=_vec3_msg(types.Vector3, omega)))
    accel = types.AccelStamped(header=hdr, accel=types.Accel(
        linear=_vec3_msg(types.Vector3, acceleration),
        angular=_vec3_msg(types.Vector3, omega_dot)))
    return pose, twist, accel


def task_messages(types: MessageTypes, model: Any, stamp_ns: int, frame_id: str,
                  x: Sequence[float], xd: Sequence[float],
                  xdd: Sequence[float]) -> Tuple[Any, Any, Any]:
    """Return (PoseStamped, TwistStamped, AccelStamped) of task state (x, xd, xdd).

    x = (X, Y, Z, alpha, beta) and its derivatives; gamma and its rates come from the UPU
    constraint of ``model`` (spec 3), so the messages are exactly what the node projects
    back to (x, xd, xdd) with no yaw disagreement.
    """
    from pm5dyn_ros.core.kinematics import platform_motion

    m = platform_motion(model, [float(v) for v in x], [float(v) for v in xd],
                        [float(v) for v in xdd])
    return motion_messages(types, stamp_ns, frame_id, m.p, quaternion_from_matrix(m.rot),
                           m.vel, m.omega, m.acc, m.omega_d)


def wrench_message(types: MessageTypes, stamp_ns: int, frame_id: str, force: Vec3,
                   torque: Vec3) -> Any:
    """Return a WrenchStamped (force N, torque N m about the origin of ``frame_id``)."""
    return types.WrenchStamped(header=header(types, stamp_ns, frame_id), wrench=types.Wrench(
        force=_vec3_msg(types.Vector3, force), torque=_vec3_msg(types.Vector3, torque)))


# --------------------------------------------------------------------------- output

@dataclass(frozen=True)
class Outputs:
    """The output messages of one computed sample (``joint_trajectory`` may be None)."""

    forces: Any                   # std_msgs/Float64MultiArray [f1..f5]
    joint_state: Any              # sensor_msgs/JointState
    constraint_torque: Any        # geometry_msgs/Vector3Stamped, tau_c n_c in {A}
    constraint_torque_scalar: Any  # std_msgs/Float64, signed tau_c
    joint_trajectory: Optional[Any]  # trajectory_msgs/JointTrajectory, one point


class OutputBuilder:
    """Build the output messages of a sample from a ``DynamicsResult``.

    The forces layout (one dimension ``actuators`` of size 5) is built once and shared by
    every Float64MultiArray; a sample's messages share one Header (stamp = input stamp).
    """

    def __init__(self, types: MessageTypes, joint_names: Sequence[str], base_frame: str,
                 joint_trajectory: bool = False, time_from_start_ns: int = 0) -> None:
        """Prepare the builder; ``joint_trajectory`` enables the one-point trajectory."""
        self.types = types
        self.joint_names = list(joint_names)
        self.base_frame = base_frame
        self.joint_trajectory = joint_trajectory
        self.time_from_start_ns = int(time_from_start_ns)
        n = len(self.joint_names)
        self._layout = types.MultiArrayLayout(
            dim=[types.MultiArrayDimension(label='actuators', size=n, stride=n)],
            data_offset=0)

    def build(self, stamp_ns: int, result: Any) -> Outputs:
        """Return the ``Outputs`` of one valid sample stamped ``stamp_ns``."""
        t = self.types
        fa = t.float_array
        hdr = header(t, stamp_ns, self.base_frame)
        f = result.f
        vec = result.tau_c_vec
        forces = t.Float64MultiArray(layout=self._layout, data=fa(f))
        joint_state = t.JointState(header=hdr, name=self.joint_names, position=fa(result.l),
                                   velocity=fa(result.ld), effort=fa(f))
        torque = t.Vector3Stamped(header=hdr, vector=t.Vector3(
            x=float(vec[0]), y=float(vec[1]), z=float(vec[2])))
        scalar = t.Float64(data=float(result.tau_c))
        trajectory = None
        if self.joint_trajectory:
            trajectory = t.JointTrajectory(header=hdr, joint_names=self.joint_names, points=[
                self.trajectory_point(result, self.time_from_start_ns)])
        return Outputs(forces, joint_state, torque, scalar, trajectory)

    def trajectory_point(self, result: Any, time_from_start_ns: int, index: Any = ()) -> Any:
        """Return a JointTrajectoryPoint (l, l_dot, l_ddot, f) of ``result[index]``."""
        t = self.types
        fa = t.float_array
        return t.JointTrajectoryPoint(
            positions=fa(result.l[index]), velocities=fa(result.ld[index]),
            accelerations=fa(result.ldd[index]), effort=fa(result.f[index]),
            time_from_start=duration(t, time_from_start_ns))


def diagnostic_array(types: MessageTypes, stamp_ns: int, level: int, name: str,
                     message: str, hardware_id: str,
                     values: Sequence[Tuple[str, str]]) -> Any:
    """Return a DiagnosticArray holding one DiagnosticStatus with key/value pairs."""
    status = types.DiagnosticStatus(
        level=int(level).to_bytes(1, 'little') if _level_is_bytes(types) else int(level),
        name=name, message=message, hardware_id=hardware_id,
        values=[types.KeyValue(key=k, value=v) for k, v in values])
    return types.DiagnosticArray(header=header(types, stamp_ns, ''), status=[status])


def _level_is_bytes(types: MessageTypes) -> bool:
    """Return True when DiagnosticStatus.level is a ``byte`` field given as bytes (rclpy)."""
    return isinstance(getattr(types.DiagnosticStatus, 'OK', 0), bytes)
