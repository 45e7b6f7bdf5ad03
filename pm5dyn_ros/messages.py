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
the trajectory publisher and the offline trajectory tool). The desired_trajectory input
(MultiDOFJointTrajectory) is read by ``trajectory_point_sample`` (one point, the same
samples as the three topics; ``trajectory_point_values`` gives the same numbers as one
tuple) and ``trajectory_arrays`` (a chunk, as arrays), built by
``trajectory_message`` / ``task_trajectory_message``; ``OutputBuilder.trajectory`` builds
its two JointTrajectory outputs.
"""

from __future__ import annotations

import array
import dataclasses
from dataclasses import dataclass
import itertools
import math
import operator
import struct
from typing import Any, Callable, Iterable, List, Optional, Sequence, Tuple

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


def _numpy_rows(values: np.ndarray) -> List[np.ndarray]:
    """Return the rows of an (N, k) array as N float64[] values for rosbags (one copy)."""
    return list(np.array(values, dtype=np.float64))


def _array_rows(values: np.ndarray) -> List[array.array]:
    """Return the rows of an (N, k >= 1) array as N array.array('d') for rclpy (one copy)."""
    a = np.ascontiguousarray(values, dtype=np.float64)
    raw, step = a.tobytes(), a.itemsize * a.shape[1]
    return [array.array('d', raw[k:k + step]) for k in range(0, len(raw), step)]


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
    float_rows: Callable[[np.ndarray], List[Any]]

    @classmethod
    def from_rosbags(cls, typestore: Any = None) -> 'MessageTypes':
        """Return the ROS 2 Jazzy classes of a rosbags typestore (default: Jazzy's)."""
        if typestore is None:
            from rosbags.typesys import get_typestore, Stores
            typestore = get_typestore(Stores.ROS2_JAZZY)
        t = typestore.types
        return cls(**{name: t[path] for name, path in _TYPE_PATHS.items()},
                   float_array=_numpy_floats, float_rows=_numpy_rows)

    @classmethod
    def from_ros(cls) -> 'MessageTypes':
        """Return the rclpy message classes (needs a sourced ROS 2 installation)."""
        import importlib
        classes = {}
        for name, path in _TYPE_PATHS.items():
            package, _, type_name = path.split('/')
            classes[name] = getattr(importlib.import_module(f'{package}.msg'), type_name)
        return cls(**classes, float_array=_array_floats, float_rows=_array_rows)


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
    'Transform': 'geometry_msgs/msg/Transform',
    'MultiDOFJointTrajectory': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'MultiDOFJointTrajectoryPoint': 'trajectory_msgs/msg/MultiDOFJointTrajectoryPoint',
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


TRAJECTORY_TOPIC = 'desired_trajectory'


@dataclass(frozen=True)
class MotionRows:
    """N commanded platform motions as one (N, 19) array, in ``STAND_IN_ROW``'s layout.

    Columns: position (O_B in the base frame, m), orientation (unit quaternion x, y, z, w),
    velocity, omega, acceleration, omega_dot (SI); the views below name them.
    """

    rows: np.ndarray

    @property
    def position(self) -> np.ndarray:
        """Return O_B positions (N, 3)."""
        return self.rows[:, 0:3]

    @property
    def orientation(self) -> np.ndarray:
        """Return unit quaternions (x, y, z, w) (N, 4)."""
        return self.rows[:, 3:7]

    @property
    def velocity(self) -> np.ndarray:
        """Return pdot (N, 3)."""
        return self.rows[:, 7:10]

    @property
    def omega(self) -> np.ndarray:
        """Return angular velocities (N, 3)."""
        return self.rows[:, 10:13]

    @property
    def acceleration(self) -> np.ndarray:
        """Return pddot (N, 3)."""
        return self.rows[:, 13:16]

    @property
    def omega_dot(self) -> np.ndarray:
        """Return angular accelerations (N, 3)."""
        return self.rows[:, 16:19]


@dataclass(frozen=True)
class TrajectoryInput(MotionRows):
    """A converted MultiDOFJointTrajectory of N points, as ``MotionRows`` (SI units).

    ``time_from_start_ns`` (N,) int64. ``errors`` holds (index, MessageError) of the
    points that failed validation; their rows hold a harmless stand-in (home-like zeros,
    identity orientation) and must not be used. ``durations`` are the points'
    time_from_start Duration objects when every one is normalised (0 <= nanosec < 1e9),
    so that each equals ``duration(time_from_start_ns[k])`` and the outputs can reuse it
    (``OutputBuilder.trajectory``); None otherwise.
    """

    stamp_ns: int
    frame_id: str
    joint_index: int
    time_from_start_ns: np.ndarray
    errors: Tuple[Tuple[int, MessageError], ...]
    durations: Optional[List[Any]] = None

    def __len__(self) -> int:
        """Return the number of points."""
        return int(self.time_from_start_ns.shape[0])


def trajectory_joint_index(msg: Any, joint_name: str, topic: str = TRAJECTORY_TOPIC) -> int:
    """Return the index of ``joint_name`` in a MultiDOFJointTrajectory's joint_names.

    Raises ``MessageError`` (code ``unknown_joint``) when the name is missing and
    (``empty_trajectory``) when the message has no points.
    """
    names = list(msg.joint_names)
    try:
        index = names.index(joint_name)
    except ValueError:
        raise MessageError(f'{topic}.joint_names', names, f'does not name the platform '
                           f'joint {joint_name!r}', 'unknown_joint') from None
    if not len(msg.points):
        raise MessageError(f'{topic}.points', [], 'no points', 'empty_trajectory')
    return index


def trajectory_point_sample(point: Any, joint: int, index: int, stamp_ns: int,
                            frame_id: str, quaternion_tolerance: float,
                            topic: str = TRAJECTORY_TOPIC
                            ) -> Tuple[PoseSample, MotionSample, MotionSample]:
    """Convert point ``index`` of a MultiDOFJointTrajectory to (pose, twist, accel).

    ``joint`` is the platform joint's index; ``stamp_ns`` the point's time (header stamp
    plus time_from_start). The same validation as the three input topics: raises
    ``MessageError`` naming the field (``desired_trajectory.points[3].velocities[0]...``).
    """
    v = trajectory_point_values(point, joint, index, quaternion_tolerance, topic)
    return (PoseSample(stamp_ns, frame_id, v[0:3], v[3:7]),
            MotionSample(stamp_ns, frame_id, v[7:10], v[10:13]),
            MotionSample(stamp_ns, frame_id, v[13:16], v[16:19]))


def trajectory_point_values(point: Any, joint: int, index: int, quaternion_tolerance: float,
                            topic: str = TRAJECTORY_TOPIC) -> Tuple[float, ...]:
    """Return the 19 validated numbers of point ``index`` in ``STAND_IN_ROW``'s layout.

    Position, unit quaternion (normalised as in ``normalized_quaternion``), velocity,
    omega, acceleration, omega_dot of the platform joint (index ``joint``). The same
    validation and ``MessageError`` as ``trajectory_point_sample``; the field names are
    only formatted when a check fails.
    """
    try:
        v = tuple(map(float, _TRANSFORM_VALUES(point.transforms[joint])
                      + _TWIST_VALUES(point.velocities[joint])
                      + _TWIST_VALUES(point.accelerations[joint])))
    except IndexError:
        v = None
    if v is not None and math.isfinite(sum(v)):  # an overflow of the sum: checked below
        qx, qy, qz, qw = v[3:7]
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if norm >= ZERO_QUATERNION_NORM and abs(norm - 1.0) <= quaternion_tolerance:
            return v[0:3] + (qx / norm, qy / norm, qz / norm, qw / norm) + v[7:19]
    return _checked_point_values(point, joint, index, quaternion_tolerance, topic)


def _checked_point_values(point: Any, joint: int, index: int, quaternion_tolerance: float,
                          topic: str) -> Tuple[float, ...]:
    """``trajectory_point_values`` field by field, raising the error of the first bad one."""
    field = f'{topic}.points[{index}]'
    for name in ('transforms', 'velocities', 'accelerations'):
        if len(getattr(point, name)) <= joint:
            raise MessageError(f'{field}.{name}', len(getattr(point, name)),
                               f'needs an entry for the platform joint (index {joint})')
    tr, vel, acc = point.transforms[joint], point.velocities[joint], point.accelerations[joint]
    tf = f'{field}.transforms[{joint}]'
    vf, af = f'{field}.velocities[{joint}]', f'{field}.accelerations[{joint}]'
    return (_vector(tr.translation, f'{tf}.translation')
            + normalized_quaternion(tr.rotation, f'{tf}.rotation', quaternion_tolerance)
            + _vector(vel.linear, f'{vf}.linear') + _vector(vel.angular, f'{vf}.angular')
            + _vector(acc.linear, f'{af}.linear') + _vector(acc.angular, f'{af}.angular'))


# One C-level call reads all numbers of a Transform (7) or a Twist (6).
_TRANSFORM_VALUES = operator.attrgetter(
    'translation.x', 'translation.y', 'translation.z', 'rotation.x', 'rotation.y',
    'rotation.z', 'rotation.w')
_TWIST_VALUES = operator.attrgetter('linear.x', 'linear.y', 'linear.z', 'angular.x',
                                    'angular.y', 'angular.z')
_SEC, _NANOSEC = operator.attrgetter('sec'), operator.attrgetter('nanosec')
#: The numbers of a point that failed validation: home-like zeros, identity orientation.
STAND_IN_ROW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) + (0.0,) * 12


def trajectory_arrays(msg: Any, joint: int, quaternion_tolerance: float,
                      topic: str = TRAJECTORY_TOPIC) -> TrajectoryInput:
    """Convert every point of a MultiDOFJointTrajectory to arrays (see ``TrajectoryInput``).

    The numbers are read in one pass (one ``struct`` conversion into the array) and
    validated on the whole array; a point that fails is converted again by
    ``trajectory_point_sample``, whose ``MessageError`` (the same as a one-point message or
    a three-topic sample would get) goes into ``errors``. A point
    whose time_from_start is not later than the previous point's is an error too
    (``time_not_increasing``: a joint_trajectory_controller refuses such a trajectory).
    """
    stamp = stamp_to_ns(msg.header.stamp)
    points = msg.points
    n = len(points)
    durations = [pt.time_from_start for pt in points]
    secs = list(map(_SEC, durations))
    nanosecs = list(map(_NANOSEC, durations))
    tfs = [sec * NS_PER_S + nanosec for sec, nanosec in zip(secs, nanosecs)]
    short: List[int] = []
    values: List[float] = []  # row after row, STAND_IN_ROW's layout
    extend = values.extend
    try:
        for pt in points:
            extend(_TRANSFORM_VALUES(pt.transforms[joint]))
            extend(_TWIST_VALUES(pt.velocities[joint]))
            extend(_TWIST_VALUES(pt.accelerations[joint]))
    except IndexError:  # a point without an entry for the joint: mark it, read the rest
        values.clear()
        for i, pt in enumerate(points):
            try:
                tr, vel, acc = (pt.transforms[joint], pt.velocities[joint],
                                pt.accelerations[joint])
            except IndexError:
                short.append(i)
                extend(STAND_IN_ROW)
                continue
            extend(_TRANSFORM_VALUES(tr))
            extend(_TWIST_VALUES(vel))
            extend(_TWIST_VALUES(acc))
    data = np.empty((n, len(STAND_IN_ROW)), dtype=np.float64)
    struct.pack_into(f'{len(values)}d', data, 0, *values)  # one C-level conversion
    tfs_ns = np.array(tfs, dtype=np.int64)
    quat = data[:, 3:7]
    with np.errstate(invalid='ignore', over='ignore'):
        norm = np.sqrt(np.einsum('ij,ij->i', quat, quat))
        good = (np.isfinite(data).all(axis=1) & (norm >= ZERO_QUATERNION_NORM)
                & (np.abs(norm - 1.0) <= quaternion_tolerance))
    if short:
        good[short] = False
    errors: List[Tuple[int, MessageError]] = []
    if not good.all():
        for i in np.flatnonzero(~good).tolist():
            try:
                trajectory_point_sample(points[i], joint, i, stamp, msg.header.frame_id,
                                        quaternion_tolerance, topic)
            except MessageError as exc:
                errors.append((i, exc))
            else:  # pragma: no cover - the array test and the scalar one agree
                raise AssertionError(f'point {i} failed the array validation only')
        data[~good] = STAND_IN_ROW
        norm[~good] = 1.0
    later = np.flatnonzero(tfs_ns[1:] <= tfs_ns[:-1])
    if later.size:
        bad = {i for i, _ in errors}
        for i in (later + 1).tolist():
            if i not in bad:
                errors.append((i, MessageError(
                    f'{topic}.points[{i}].time_from_start', int(tfs_ns[i]),
                    f'not later than the previous point\'s ({int(tfs_ns[i - 1])} ns)',
                    'time_not_increasing')))
        errors.sort(key=lambda e: e[0])
    data[:, 3:7] /= norm[:, None]
    # The input's Durations are the outputs' time_from_start when already normalised.
    reusable = n > 0 and min(nanosecs) >= 0 and max(nanosecs) < NS_PER_S
    return TrajectoryInput(data, stamp, msg.header.frame_id, joint, tfs_ns, tuple(errors),
                           durations if reusable else None)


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


def trajectory_message(types: MessageTypes, stamp_ns: int, frame_id: str, joint_name: str,
                       time_from_start_ns: Sequence[int], position: np.ndarray,
                       orientation: np.ndarray, velocity: np.ndarray, omega: np.ndarray,
                       acceleration: np.ndarray, omega_dot: np.ndarray) -> Any:
    """Return a MultiDOFJointTrajectory of N platform motions (arrays (N, 3) / (N, 4)).

    One joint (``joint_name``); point k has transforms[0] = (position, orientation (x, y,
    z, w)), velocities[0] = (velocity, omega), accelerations[0] = (acceleration,
    omega_dot) and time_from_start ``time_from_start_ns[k]``; its time is the header
    stamp plus that.
    """
    t = types
    points = []
    for k, tfs in enumerate(time_from_start_ns):
        q = orientation[k]
        points.append(t.MultiDOFJointTrajectoryPoint(
            transforms=[t.Transform(translation=_vec3_msg(t.Vector3, position[k]),
                                    rotation=t.Quaternion(x=float(q[0]), y=float(q[1]),
                                                          z=float(q[2]), w=float(q[3])))],
            velocities=[t.Twist(linear=_vec3_msg(t.Vector3, velocity[k]),
                                angular=_vec3_msg(t.Vector3, omega[k]))],
            accelerations=[t.Twist(linear=_vec3_msg(t.Vector3, acceleration[k]),
                                   angular=_vec3_msg(t.Vector3, omega_dot[k]))],
            time_from_start=duration(t, int(tfs))))
    return t.MultiDOFJointTrajectory(header=header(t, stamp_ns, frame_id),
                                     joint_names=[joint_name], points=points)


def task_trajectory_message(types: MessageTypes, model: Any, stamp_ns: int, frame_id: str,
                            joint_name: str, time_from_start_ns: Sequence[int],
                            x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> Any:
    """Return the MultiDOFJointTrajectory of task states (x, xd, xdd), each (N, 5).

    gamma and its rates come from the UPU constraint (as in ``task_messages``), so the node
    projects each point back to its (x, xd, xdd) with no yaw disagreement.
    """
    from pm5dyn_ros.core.kinematics import platform_motion

    x, xd, xdd = (np.asarray(a, dtype=np.float64).reshape(-1, 5) for a in (x, xd, xdd))
    m = platform_motion(model, list(x.T), list(xd.T), list(xdd.T))
    rot = np.array(m.rot, dtype=np.float64).transpose(2, 0, 1)  # (N, 3, 3)
    quats = np.array([quaternion_from_matrix(r) for r in rot])
    return trajectory_message(types, stamp_ns, frame_id, joint_name, time_from_start_ns,
                              np.column_stack(m.p), quats, np.column_stack(m.vel),
                              np.column_stack(m.omega), np.column_stack(m.acc),
                              np.column_stack(m.omega_d))


# --------------------------------------------------------------------------- output

@dataclass(frozen=True)
class Outputs:
    """The output messages of one computed sample (``joint_trajectory`` may be None)."""

    forces: Any                   # std_msgs/Float64MultiArray [f1..f5]
    joint_state: Any              # sensor_msgs/JointState
    constraint_torque: Any        # geometry_msgs/Vector3Stamped, tau_c n_c in {A}
    constraint_torque_scalar: Any  # std_msgs/Float64, signed tau_c
    joint_trajectory: Optional[Any]  # trajectory_msgs/JointTrajectory, one point


@dataclass(frozen=True)
class TrajectoryOutputs:
    """The output messages of one desired_trajectory message (one point per good point)."""

    joint_trajectory: Any             # trajectory_msgs/JointTrajectory: l, l_dot, l_ddot, f
    constraint_torque_trajectory: Any  # trajectory_msgs/JointTrajectory: effort = [tau_c]


class OutputBuilder:
    """Build the output messages of a sample from a ``DynamicsResult``.

    The forces layout (one dimension ``actuators`` of size 5) is built once and shared by
    every Float64MultiArray; a sample's messages share one Header (stamp = input stamp).
    """

    def __init__(self, types: MessageTypes, joint_names: Sequence[str], base_frame: str,
                 joint_trajectory: bool = False, time_from_start_ns: int = 0,
                 constraint_joint: str = 'leg_1_upu_constraint') -> None:
        """Prepare the builder; ``joint_trajectory`` enables the one-point trajectory.

        ``constraint_joint`` is the joint name of the constraint-torque trajectory.
        """
        self.types = types
        self.joint_names = list(joint_names)
        self.constraint_names = [constraint_joint]
        self._empty = types.float_array(np.empty(0))
        self._positional_points = _takes_positional(types.JointTrajectoryPoint, _POINT_FIELDS)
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

    def trajectory(self, stamp_ns: int, result: Any, time_from_start_ns: Any,
                   rows: Optional[np.ndarray] = None,
                   durations: Optional[Sequence[Any]] = None) -> TrajectoryOutputs:
        """Return the ``TrajectoryOutputs`` of the points ``rows`` of ``result``.

        ``result`` is a batch (N,) ``DynamicsResult`` (``rows`` selects the points to
        publish, default all) or a one-sample one (one point). Point k keeps the input's
        ``time_from_start_ns[k]``; both messages carry the input's header stamp. Every
        float64[] field is filled from one conversion of the whole array
        (``MessageTypes.float_rows``); the two messages share the Duration objects.
        ``durations`` (optional, one per point of ``result``) are Duration objects equal
        to ``time_from_start_ns`` (e.g. the input's, see ``TrajectoryInput``): when they
        are of this builder's Duration class they are used as they are, not rebuilt.
        """
        t = self.types
        hdr = header(t, stamp_ns, self.base_frame)
        l, ld, ldd, f = result.l, result.ld, result.ldd, result.f
        fr = t.float_rows
        if l.ndim == 1:  # one point: no batch arrays, no row selection
            positions, velocities, accelerations, efforts = ([r] for r in fr((l, ld, ldd, f)))
            torques = [t.float_array([float(result.tau_c)])]
            try:
                tfs: Any = [int(time_from_start_ns[0])]
            except (TypeError, IndexError):  # a scalar
                tfs = [int(time_from_start_ns)]
        else:
            tau = np.asarray(result.tau_c, dtype=np.float64)
            tfs = np.asarray(time_from_start_ns, dtype=np.int64)
            if rows is not None:
                l, ld, ldd, f, tau, tfs = (l[rows], ld[rows], ldd[rows], f[rows], tau[rows],
                                           tfs[rows])
                if durations is not None:
                    durations = [durations[i] for i in
                                 np.arange(len(durations))[rows].tolist()]
            n = l.shape[0]
            block = fr(np.concatenate((l, ld, ldd, f)))  # 4 n rows, one conversion
            positions, velocities = block[:n], block[n:2 * n]
            accelerations, efforts = block[2 * n:3 * n], block[3 * n:]
            torques = fr(tau[:, None])
        if durations is None or set(map(type, durations)) != {t.Duration}:
            durations = self._durations(tfs)
        empty = itertools.repeat(self._empty)  # endless: the points end with the torques
        return TrajectoryOutputs(
            t.JointTrajectory(header=hdr, joint_names=self.joint_names, points=self._points(
                positions, velocities, accelerations, efforts, durations)),
            t.JointTrajectory(header=hdr, joint_names=self.constraint_names,
                              points=self._points(empty, empty, empty, torques, durations)))

    def _durations(self, time_from_start_ns: Any) -> List[Any]:
        """Return one Duration per time_from_start (integer ns)."""
        dur = self.types.Duration
        if isinstance(time_from_start_ns, np.ndarray):
            secs, nsecs = np.divmod(time_from_start_ns, NS_PER_S)
            pairs: Iterable[Tuple[int, int]] = zip(secs.tolist(), nsecs.tolist())
        else:
            pairs = (divmod(int(v), NS_PER_S) for v in time_from_start_ns)
        return [dur(sec=s, nanosec=n) for s, n in pairs]

    def _points(self, positions: Iterable[Any], velocities: Iterable[Any],
                accelerations: Iterable[Any], efforts: Iterable[Any],
                durations: Iterable[Any]) -> List[Any]:
        """Return the JointTrajectoryPoints of the fields, point by point."""
        point = self.types.JointTrajectoryPoint
        if self._positional_points:  # a dataclass (rosbags): one C-level map
            return list(map(point, positions, velocities, accelerations, efforts, durations))
        return [point(positions=p, velocities=v, accelerations=a, effort=e,
                      time_from_start=d)
                for p, v, a, e, d in zip(positions, velocities, accelerations, efforts,
                                         durations)]


def _takes_positional(cls: Any, names: Tuple[str, ...]) -> bool:
    """Return True if ``cls`` is a dataclass whose __init__ takes ``names`` in order.

    rosbags message classes are; rclpy's take keyword arguments only.
    """
    if not dataclasses.is_dataclass(cls):
        return False
    init = [f for f in dataclasses.fields(cls) if f.init]
    rest = init[len(names):]
    return (tuple(f.name for f in init[:len(names)]) == names
            and all(f.default is not dataclasses.MISSING
                    or f.default_factory is not dataclasses.MISSING for f in rest))


_POINT_FIELDS = ('positions', 'velocities', 'accelerations', 'effort', 'time_from_start')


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
