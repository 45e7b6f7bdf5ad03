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
Decoders: serialized (CDR) input messages of the node straight to numbers.

Each decoder takes the bytes of one message as a subscription with ``raw=True`` or a bag
reader gives them (``bytes``, ``bytearray`` or ``memoryview``, encapsulation header
included), never builds a message object and returns plain Python / numpy values. Any
input that is not a complete message of the type raises ``CdrError`` (and nothing else);
bytes after the end of the message are ignored (a writer may pad). Big-endian messages
(encapsulation ``00 00``) are handed to rosbags (imported only then).

Layouts (absolute byte offsets, header included; ``L`` = frame_id length with its NUL):

* Stamped messages (PoseStamped, TwistStamped, AccelStamped, WrenchStamped): 0 header,
  4 int32 sec, 8 uint32 nanosec, 12 uint32 L, 16 the frame_id and its NUL, padding to
  the next offset that is 4 mod 8, then 7 (pose) or 6 float64.
* MultiDOFJointTrajectory: the same header (stamp, frame_id); uint32 count J and J
  strings (joint_names); uint32 count N and N points, each: uint32 count T, T Transforms
  (7 float64: translation xyz, rotation xyzw), uint32 count V, V Twists (6 float64:
  linear xyz, angular xyz), uint32 count A, A Twists, Duration time_from_start (int32 sec,
  uint32 nanosec). Before the first float64 of a non-empty sequence, padding to 8 (data-
  relative); none after the count of an empty one. When T = V = A = J (the normal case),
  every point after the first starts 8-aligned and has the same size, 32 + 152 J bytes
  (20 if J = 0): a point is read with one ``struct`` call, and when more than
  ``BULK_AFTER`` such points follow, all of them with one numpy record view (its counts
  checked vectorised). A point that differs (ragged) is read field by field.
"""

from __future__ import annotations

import math
import operator
import struct
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Tuple

import numpy as np
from pm5dyn_ros.codec.cdr_format import (
    Buffer, byte_buffer, CdrError, doubles_struct, MALFORMED, Reader, Template, TRUNCATED, U32,
)
from pm5dyn_ros.codec.decode_rows import assemble_rows, NAN_BYTES, ROW_COLUMNS
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.codec.values import StampedValues, TrajectoryRows

POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
ACCEL_STAMPED = 'geometry_msgs/msg/AccelStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
MULTIDOF_TRAJECTORY = 'trajectory_msgs/msg/MultiDOFJointTrajectory'

#: When more than this many points follow a fixed-size one, they are read as one numpy
#: record view (fewer: one ``struct`` call each).
BULK_AFTER = 6


_HEAD = struct.Struct('<H2xiII')  # encapsulation (00 01 reads 256), sec, nanosec, len
_HEAD_UNPACK = _HEAD.unpack_from
_U32_UNPACK = U32.unpack_from
_CDR_LE = 256
_new = tuple.__new__


# --------------------------------------------------------------------------- big-endian

_TYPESTORE: List[Any] = []  # [typestore, the exceptions its decoder raises on bad bytes]
#: What rosbags' generated decoders raise on bytes that are not a message (with its own
#: SerdeError): struct.error and IndexError when they end early, the others on garbage.
_DECODE_ERRORS = (struct.error, ArithmeticError, AttributeError, LookupError, MemoryError,
                  RuntimeError, TypeError, ValueError)


def _rosbags_message(data: Buffer, typename: str) -> Any:
    """Deserialize a big-endian message with rosbags; ``CdrError`` if it cannot."""
    if not _TYPESTORE:
        try:
            from rosbags.typesys import get_typestore, Stores
        except ImportError:
            raise CdrError(typename, 0, 'big-endian CDR (encapsulation 0x0000) needs '
                           'rosbags, which is not installed', MALFORMED) from None
        try:
            from rosbags.serde import SerdeError
            errors: Tuple[type, ...] = _DECODE_ERRORS + (SerdeError,)
        except ImportError:  # pragma: no cover - rosbags without rosbags.serde
            errors = _DECODE_ERRORS
        _TYPESTORE.extend((get_typestore(Stores.ROS2_JAZZY), errors))
    store, errors = _TYPESTORE
    raw = bytes(data)
    get_msgdef = getattr(store, 'get_msgdef', None)
    try:
        if get_msgdef is None:  # another rosbags: only the public call (no trailing bytes)
            return store.deserialize_cdr(raw, typename)
        msgdef = get_msgdef(typename)
        message, pos = msgdef.deserialize_cdr_be(raw[4:], 0, msgdef.cls, store)
    except errors as exc:
        code = TRUNCATED if isinstance(exc, (struct.error, IndexError)) else MALFORMED
        raise CdrError(typename, 4, f'big-endian message rejected by rosbags: '
                       f'{type(exc).__name__}: {exc}', code) from None
    if pos + 4 > len(raw):
        raise CdrError(typename, len(raw), f'big-endian message needs {pos + 4} bytes '
                       f'but has {len(raw)}', TRUNCATED)
    return message


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


# --------------------------------------------------------------------------- stamped


def _stamped_decoder(typename: str, field: str, count: int,
                     values: Callable[[Any], Tuple[Any, ...]]
                     ) -> Callable[[Buffer], StampedValues]:
    """Return the decoder of a stamped message of ``count`` float64 after its header."""
    unpack = doubles_struct(count).unpack_from

    def checked(data: Buffer) -> StampedValues:
        """Decode field by field with ``Reader``: the exact ``CdrError`` or the result."""
        data = byte_buffer(data)
        r = Reader(data, typename)
        if not r.encapsulation():
            msg = _rosbags_message(data, typename)
            return StampedValues(_stamp_ns(msg), str(msg.header.frame_id),
                                 tuple(map(float, values(msg))))
        sec, nanosec = r.time('header.stamp')
        frame_id = r.string('header.frame_id')
        return StampedValues(sec * NS_PER_S + nanosec, frame_id, r.doubles(count, field))

    def decode(data: Buffer) -> StampedValues:
        try:
            if data.__class__ is memoryview:
                data = byte_buffer(data)
            enc, sec, nanosec, n = _HEAD_UNPACK(data, 0)
            end = 16 + n
            if enc == _CDR_LE and n and data[end - 1] == 0:
                return _new(StampedValues, (sec * NS_PER_S + nanosec,
                                            str(data[16:end - 1], 'utf-8'),
                                            unpack(data, end + ((4 - end) & 7))))
        except (struct.error, IndexError, UnicodeDecodeError):
            pass
        return checked(data)

    decode.__name__ = decode.__qualname__ = 'decode'
    return decode


def _attrs(prefix: str, groups: Tuple[Tuple[str, str], ...]) -> Callable[[Any], Tuple]:
    return operator.attrgetter(*(f'{prefix}.{g}.{axis}' for g, axes in groups
                                 for axis in axes))


_decode_pose = _stamped_decoder(POSE_STAMPED, 'pose', 7, _attrs(
    'pose', (('position', 'xyz'), ('orientation', 'xyzw'))))
_decode_twist = _stamped_decoder(TWIST_STAMPED, 'twist', 6, _attrs(
    'twist', (('linear', 'xyz'), ('angular', 'xyz'))))
_decode_accel = _stamped_decoder(ACCEL_STAMPED, 'accel', 6, _attrs(
    'accel', (('linear', 'xyz'), ('angular', 'xyz'))))
_decode_wrench = _stamped_decoder(WRENCH_STAMPED, 'wrench', 6, _attrs(
    'wrench', (('force', 'xyz'), ('torque', 'xyz'))))


def decode_pose_stamped(data: Buffer) -> StampedValues:
    """
    Decode a geometry_msgs/PoseStamped.

    ``values`` = position x, y, z, orientation x, y, z, w (7 float). Raises ``CdrError``.
    """
    return _decode_pose(data)


def decode_twist_stamped(data: Buffer) -> StampedValues:
    """Decode a geometry_msgs/TwistStamped: ``values`` = linear xyz, angular xyz."""
    return _decode_twist(data)


def decode_accel_stamped(data: Buffer) -> StampedValues:
    """Decode a geometry_msgs/AccelStamped: ``values`` = linear xyz, angular xyz."""
    return _decode_accel(data)


def decode_wrench_stamped(data: Buffer) -> StampedValues:
    """Decode a geometry_msgs/WrenchStamped: ``values`` = force xyz, torque xyz."""
    return _decode_wrench(data)


# --------------------------------------------------------------------------- trajectory

class _PointLayout(NamedTuple):
    """
    A MultiDOFJointTrajectoryPoint whose three sequences each have J elements.

    By phase (0: the point starts 8-aligned relative to byte 4, 1: 4 bytes past that):
    the struct that reads its counts and time (nt, nv, na, sec, nanosec; its size is
    the point's) and the offsets of its transforms, velocities and accelerations.
    """

    counts: Tuple[struct.Struct, struct.Struct]
    blocks: Tuple[Tuple[int, int, int], Tuple[int, int, int]]
    dtype: np.dtype  # the phase-0 point as a numpy record (fields nt, tr, nv, ...)


_LAYOUTS: Dict[int, _PointLayout] = {}
_COUNTS_AND_TIME = ('nt', 'nv', 'na', 'tfs_sec', 'tfs_nanosec')


def point_template(joints: int, start: int = 4) -> Template:
    """
    Return the layout of a point with ``joints`` transforms, velocities, accelerations.

    Slots: ``nt``/``nv``/``na`` (the counts), ``tr`` (J, 7), ``ve`` (J, 6), ``ac`` (J, 6)
    and ``tfs`` (time_from_start); ``start`` is the absolute offset of the point.
    """
    t = Template(start)
    t.sequence('tr', joints, (joints, 7), 'nt')
    t.sequence('ve', joints, (joints, 6), 'nv')
    t.sequence('ac', joints, (joints, 6), 'na')
    t.stamp('tfs')
    return t


def _layout(joints: int) -> _PointLayout:
    layout = _LAYOUTS.get(joints)
    if layout is None:
        t0, t4 = point_template(joints, 4), point_template(joints, 8)
        if not t0.tiles():  # pragma: no cover - a property of the layout
            raise AssertionError('a MultiDOFJointTrajectoryPoint does not tile')
        blocks = tuple(tuple(t.slots[k][0] for k in ('tr', 've', 'ac')) if joints
                       else (0, 0, 0) for t in (t0, t4))
        layout = _LAYOUTS[joints] = _PointLayout(
            (struct.Struct(t0.struct_format(_COUNTS_AND_TIME)),
             struct.Struct(t4.struct_format(_COUNTS_AND_TIME))), blocks, t0.dtype())
    return layout


_OFFSETS: Dict[Tuple[int, int], Tuple[Tuple[int, int, int], ...]] = {}


def _joint_offsets(joints: int, joint: int) -> Tuple[Tuple[int, int, int], ...]:
    """Return, by phase, the offsets of joint ``joint``'s numbers in a fixed-size point."""
    key = (joints, joint)
    offsets = _OFFSETS.get(key)
    if offsets is None:
        offsets = _OFFSETS[key] = tuple((a + 56 * joint, b + 48 * joint, c + 48 * joint)
                                        for a, b, c in _layout(joints).blocks)
    return offsets


def _fast_header(data: Buffer) -> Optional[Tuple[int, str, Tuple[str, ...], int, int]]:
    """
    Return (stamp_ns, frame_id, joint_names, N, offset of point 0) or None.

    None for anything unusual (big-endian, a bad length, the end of the bytes): the
    checked path then decodes or explains it.
    """
    try:
        enc, sec, nanosec, n = _HEAD_UNPACK(data, 0)
        end = 16 + n
        if enc != _CDR_LE or not n or data[end - 1] != 0:
            return None
        frame_id = str(data[16:end - 1], 'utf-8')
        pos = end + (-end & 3)
        count = _U32_UNPACK(data, pos)[0]
        pos += 4
        size = len(data)
        if count * 5 > size - pos:
            return None
        names = []
        for _ in range(count):
            n = _U32_UNPACK(data, pos)[0]
            end = pos + 4 + n
            if not n or data[end - 1] != 0:
                return None
            names.append(str(data[pos + 4:end - 1], 'utf-8'))
            pos = end + (-end & 3)
        points = _U32_UNPACK(data, pos)[0]
        pos += 4
        if points * 20 > size - pos:
            return None
        return sec * NS_PER_S + nanosec, frame_id, tuple(names), points, pos
    except (struct.error, IndexError, UnicodeDecodeError):
        return None


def _checked_header(r: Reader) -> Tuple[int, str, Tuple[str, ...], int, int]:
    """``_fast_header`` with ``Reader``: the result, or the ``CdrError`` of the bytes."""
    sec, nanosec = r.time('header.stamp')
    frame_id = r.string('header.frame_id')
    count = r.count('joint_names', 5)
    names = tuple([r.string('joint_names[]', i) for i in range(count)])
    points = r.count('points', 20)
    return sec * NS_PER_S + nanosec, frame_id, names, points, r.pos


def _checked_point(r: Reader, joint: int, k: int
                   ) -> Tuple[Optional[List[Any]], int, int, Tuple[int, ...]]:
    """
    Read point ``k`` at ``r.pos`` field by field: (value bytes, sec, nanosec, counts).

    The bytes of the joint's transform, velocity and acceleration (three slices), None
    when the point lacks one of them; the counts of the three sequences.
    """
    chunks: Optional[List[Any]] = []
    counts = []
    data = r.data
    for name, size in (('points[].transforms', 56), ('points[].velocities', 48),
                       ('points[].accelerations', 48)):
        count = r.count(name, size, k)
        counts.append(count)
        at = r.skip_doubles(size // 8 * count, name, k)
        if chunks is not None and 0 <= joint < count:
            chunks.append(data[at + size * joint:at + size * (joint + 1)])
        else:
            chunks = None
    sec, nanosec = r.time('points[].time_from_start', k)
    return chunks, sec, nanosec, tuple(counts)


def decode_multidof_trajectory(data: Buffer, joint_name: str) -> TrajectoryRows:
    """
    Decode a trajectory_msgs/MultiDOFJointTrajectory for the joint ``joint_name``.

    Any number of points and joints; see ``TrajectoryRows``. Raises ``CdrError``.
    """
    if data.__class__ is not bytes:
        data = byte_buffer(data)
    head = _fast_header(data)
    r = None
    if head is None:  # unusual or wrong: the checked path decodes it or says why
        r = Reader(data, MULTIDOF_TRAJECTORY)
        if not r.encapsulation():
            return _trajectory_from_msg(_rosbags_message(data, MULTIDOF_TRAJECTORY),
                                        joint_name)
        head = _checked_header(r)
    stamp_ns, frame_id, names, n, pos = head
    joints = len(names)
    joint = names.index(joint_name) if joint_name in names else -1
    layout = _layout(joints)
    structs = layout.counts
    offsets = _joint_offsets(joints, joint)
    chunks: List[Any] = []  # the bytes of the rows, 19 float64 each
    secs: List[int] = []
    nanosecs: List[int] = []
    totals: List[int] = []  # time_from_start in ns
    missing: List[bool] = []
    odd: Dict[int, Tuple[int, ...]] = {}  # the counts of points without J of each
    fixed = False  # the previous point had J of everything (the next one is 8-aligned)
    bulk_allowed = True  # until a bulk read fails: then point by point (linear time)
    k = 0
    while k < n:
        if fixed and bulk_allowed and n - k > BULK_AFTER:
            bulk = _bulk_points(data, pos, n - k, joints, joint, layout.dtype)
            if bulk is not None:
                return assemble_rows(stamp_ns, frame_id, names, joint, chunks, secs,
                                     nanosecs, totals, missing, odd, bulk)
            bulk_allowed = False
        phase = 0 if pos & 7 == 4 else 1
        s = structs[phase]
        try:
            nt, nv, na, sec, nanosec = s.unpack_from(data, pos)
            fixed = nt == joints and nv == joints and na == joints
        except struct.error:
            fixed = False
        if fixed:
            if joint >= 0:
                a, b, c = offsets[phase]
                a += pos
                b += pos
                c += pos
                chunks += (data[a:a + 56], data[b:b + 48], data[c:c + 48])
                missing.append(False)
            else:
                chunks.append(NAN_BYTES)
                missing.append(True)
            pos += s.size
        else:
            if r is None:
                r = Reader(data, MULTIDOF_TRAJECTORY)
            r.pos = pos
            point, sec, nanosec, counts = _checked_point(r, joint, k)
            pos = r.pos
            if counts != (joints, joints, joints):
                odd[k] = counts
            if point is None:
                chunks.append(NAN_BYTES)
                missing.append(True)
            else:
                chunks += point
                missing.append(False)
        secs.append(sec)
        nanosecs.append(nanosec)
        totals.append(sec * NS_PER_S + nanosec)
        k += 1
    return assemble_rows(stamp_ns, frame_id, names, joint, chunks, secs, nanosecs, totals,
                         missing, odd, None)


def _bulk_points(data: Buffer, pos: int, count: int, joints: int, joint: int,
                 dtype: np.dtype) -> Optional[Tuple[np.ndarray, ...]]:
    """
    Read ``count`` fixed-size points at ``pos`` with one record view, or None.

    None when the bytes are too few or a point does not have J of everything (then the
    caller reads them one by one).
    """
    if pos + count * dtype.itemsize > len(data):
        return None
    rec = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
    if joints and not ((rec['nt'] == joints).all() and (rec['nv'] == joints).all()
                       and (rec['na'] == joints).all()):
        return None
    if joints == 0 and ((rec['nt'] | rec['nv'] | rec['na']) != 0).any():
        return None
    rows = np.empty((count, ROW_COLUMNS))
    if joint >= 0:
        rows[:, 0:7] = rec['tr'][:, joint]
        rows[:, 7:13] = rec['ve'][:, joint]
        rows[:, 13:19] = rec['ac'][:, joint]
    else:
        rows.fill(math.nan)
    return rows, rec['tfs_sec'], rec['tfs_nanosec']


_TRANSFORM = operator.attrgetter('translation.x', 'translation.y', 'translation.z',
                                 'rotation.x', 'rotation.y', 'rotation.z', 'rotation.w')
_TWIST = operator.attrgetter('linear.x', 'linear.y', 'linear.z', 'angular.x',
                             'angular.y', 'angular.z')
_ROW_PACK = doubles_struct(ROW_COLUMNS).pack


def _trajectory_from_msg(msg: Any, joint_name: str) -> TrajectoryRows:
    """Return the ``TrajectoryRows`` of a MultiDOFJointTrajectory message object."""
    names = tuple(str(name) for name in msg.joint_names)
    joint = names.index(joint_name) if joint_name in names else -1
    flat: List[bytes] = []
    secs: List[int] = []
    nanosecs: List[int] = []
    missing: List[bool] = []
    odd: Dict[int, Tuple[int, ...]] = {}
    for k, pt in enumerate(msg.points):
        tr, ve, ac = pt.transforms, pt.velocities, pt.accelerations
        counts = (len(tr), len(ve), len(ac))
        if counts != (len(names),) * 3:
            odd[k] = counts
        if 0 <= joint < min(len(tr), len(ve), len(ac)):
            flat.append(_ROW_PACK(*_TRANSFORM(tr[joint]), *_TWIST(ve[joint]),
                                  *_TWIST(ac[joint])))
            missing.append(False)
        else:
            flat.append(NAN_BYTES)
            missing.append(True)
        secs.append(int(pt.time_from_start.sec))
        nanosecs.append(int(pt.time_from_start.nanosec))
    return assemble_rows(_stamp_ns(msg), str(msg.header.frame_id), names, joint, flat,
                         secs, nanosecs, [s * NS_PER_S + n for s, n in zip(secs, nanosecs)],
                         missing, odd, None)
