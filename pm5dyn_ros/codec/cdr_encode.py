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
Encoders: numbers straight to serialized (CDR, little-endian) ROS 2 messages.

``OutputEncoder`` (in ``cdr_output.py``, from the layouts here) writes the node's output
messages byte for byte as rosbags' ``serialize_cdr`` writes the objects
``builders.OutputBuilder`` builds (the tests check every byte); the ``encode_*`` functions
and ``MultiDofEncoder`` write the input messages.
Nothing here needs rosbags or rclpy: each message is laid out once (``Template``) into
constant pieces and the offsets of its numbers, and a call joins the pieces with the
numbers (``struct`` / ``ndarray.tobytes``); a trajectory's points after the first have a
fixed size and are written with one numpy record array.

Layouts (absolute offsets; the first 4 bytes are the header 00 01 00 00; ``n`` joints):

* Float64MultiArray (forces): 4 dim count 1, 8 label length 10, 12 "actuators" + NUL,
  24 size n, 28 stride n, 32 data_offset 0, 36 data count n, 40 n float64.
* JointState: 4 stamp (int32 sec, uint32 nanosec), 12 frame_id (length, bytes, NUL),
  name count and n names, then position, velocity, effort: count n, padding to 8, n
  float64 each.
* Vector3Stamped: stamp, frame_id, padding to 8, x, y, z. Float64: 4 the float64.
* JointTrajectory: stamp, frame_id, joint_names, point count N, N points: positions,
  velocities, accelerations, effort (count, padding to 8 when not empty, float64s),
  time_from_start (int32 sec, uint32 nanosec).
"""

from __future__ import annotations

import math
import operator
import struct
from typing import Any, Callable, Dict, List, Sequence, Tuple

import numpy as np

from pm5dyn_ros.codec.cdr_decode import point_template
from pm5dyn_ros.codec.cdr_layout import (
    check_int_range, float64_bytes, INT32_MAX, INT32_MIN, NS_PER_S, STAMP, Template, U32,
    UINT32_MAX)

#: A trajectory of at most this many points is written point by point (struct), a longer
#: one with numpy records.
SMALL_TRAJECTORY = 8

_STAMP_PACK = STAMP.pack
_U32_PACK = U32.pack
_join = b''.join


def stamp_bytes(stamp_ns: Any, what: str = 'stamp') -> bytes:
    """Return the 8 bytes of a Time of ``stamp_ns`` integer nanoseconds."""
    try:
        return _STAMP_PACK(*divmod(stamp_ns, NS_PER_S))
    except (struct.error, TypeError):
        raise ValueError(f'{what} {stamp_ns!r} is not integer nanoseconds whose seconds fit '
                         'an int32') from None


def duration_bytes(sec: Any, nanosec: Any) -> bytes:
    """Return the 8 bytes of a Duration (int32 sec, uint32 nanosec)."""
    try:
        return _STAMP_PACK(sec, nanosec)
    except struct.error:
        raise ValueError(f'time_from_start ({sec!r}, {nanosec!r}) must be an int32 sec and '
                         'a uint32 nanosec') from None


def scalar_int(value: Any) -> Any:
    """Return an integer scalar, or the only element of a one-element sequence or array."""
    if value.__class__ is int:
        return value
    try:
        shape = getattr(value, 'shape', None)
        if shape is not None:  # numpy: a scalar or an array
            if math.prod(shape) != 1:
                raise ValueError(f'shape {shape}')
            return operator.index(value.item() if shape else value)
        if isinstance(value, Sequence):
            if len(value) != 1:
                raise ValueError(f'{len(value)} values')
            return operator.index(value[0])
        return operator.index(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'expected one integer time_from_start value, got {value!r} '
                         f'({exc})') from None


class Points:
    """
    The points of a trajectory message: point 0 at its offset, the others tiled.

    ``make(start)`` returns the Template of one point at absolute offset ``start``;
    ``fields`` are its float64 slots in wire order (each one block of numbers per point),
    followed by the Duration slot ``tfs``.
    """

    def __init__(self, make: Callable[[int], Template], fields: Sequence[str],
                 start: int) -> None:
        """Lay out point 0 at ``start`` and the fixed-size record of the next points."""
        first = make(start)
        self.first_layout = first.layout()
        self.fields = tuple(fields)
        self.widths = tuple(int(np.prod(first.slots[f][2])) for f in fields)
        self.first = first.pieces(list(fields) + ['tfs'])
        after = start + len(first.buf)
        rec = make(after)
        again = make(after + len(rec.buf))
        if rec.buf != again.buf or rec.slots != again.slots:  # pragma: no cover
            raise AssertionError('trajectory points do not have a fixed layout')
        self.pieces = rec.pieces(list(fields) + ['tfs'])
        self.next_layout = rec.layout()
        self.dtype = rec.dtype()
        self.record = np.frombuffer(bytes(rec.buf), dtype=np.uint8)
        self.size0 = len(first.buf)
        self.size = len(rec.buf)

    def one(self, blocks: Sequence[bytes], tfs: bytes) -> List[bytes]:
        """Return the pieces of a one-point trajectory's point (bytes of each block)."""
        p = self.first
        out = [p[0]]
        for i, raw in enumerate(blocks):
            out.append(raw)
            out.append(p[i + 1])
        out.append(tfs)
        out.append(p[-1])
        return out

    def small(self, blocks: Sequence[np.ndarray], secs: Sequence[Any],
              nanosecs: Sequence[Any]) -> List[bytes]:
        """Return the pieces of a few points, one by one (``struct`` checks the times)."""
        raws = [b.tobytes() for b in blocks]
        steps = [8 * w for w in self.widths]
        out: List[bytes] = []
        pieces = self.first
        for k in range(len(secs)):
            out.append(pieces[0])
            for i, raw in enumerate(raws):
                out.append(raw[k * steps[i]:(k + 1) * steps[i]])
                out.append(pieces[i + 1])
            out.append(duration_bytes(secs[k], nanosecs[k]))
            out.append(pieces[-1])
            pieces = self.pieces
        return out

    def many(self, blocks: Sequence[np.ndarray], sec: np.ndarray,
             nanosec: np.ndarray) -> List[bytes]:
        """
        Return the pieces of N >= 1 points; ``blocks[i]`` (N, width i) float64.

        Point 0 from its pieces, the others as one numpy record array.
        """
        n = sec.shape[0]
        out = self.one([b[0].tobytes() for b in blocks],
                       _STAMP_PACK(int(sec[0]), int(nanosec[0])))
        buf = np.empty((n - 1, self.size), dtype=np.uint8)
        buf[:] = self.record
        rec = buf.view(self.dtype)[:, 0]
        for name, block in zip(self.fields, blocks):
            rec[name] = block[1:].reshape(rec[name].shape)
        rec['tfs_sec'] = sec[1:]
        rec['tfs_nanosec'] = nanosec[1:]
        out.append(buf.tobytes())
        return out


def encode_points(points: Points, head: List[bytes], arrays: Sequence[Any],
                  widths: Sequence[int], names: Sequence[str], tfs_sec: Any,
                  tfs_nanosec: Any) -> bytes:
    """
    Return ``head`` + the point count + the points of ``arrays`` (one block each).

    ``arrays[i]`` is (N, widths[i]) (or (widths[i],) for one point, then the times may be
    scalars). One point: ``struct`` / ``tobytes`` only; up to ``SMALL_TRAJECTORY``
    points: one slice of each block's bytes per point; more: one numpy record array.
    """
    try:
        shape = arrays[0].shape
    except AttributeError:  # lists: as arrays ([] is no point)
        arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
        shape = arrays[0].shape
    if (len(shape) == 1 and shape[0]) or (len(shape) == 2 and shape[0] == 1):
        blocks = [float64_bytes(a, w, name) for a, w, name in zip(arrays, widths, names)]
        head.append(_ONE)
        return _join(head + points.one(blocks, duration_bytes(scalar_int(tfs_sec),
                                                              scalar_int(tfs_nanosec))))
    count, blocks = float_blocks(arrays, widths, names)
    head.append(_U32_PACK(count))
    if count <= SMALL_TRAJECTORY:
        try:
            secs, nanosecs = list(tfs_sec), list(tfs_nanosec)
        except TypeError:
            raise ValueError(f'time_from_start: expected {count} sec and nanosec values, '
                             f'got {tfs_sec!r} and {tfs_nanosec!r}') from None
        if len(secs) != count or len(nanosecs) != count:
            raise ValueError(f'time_from_start: expected {count} sec and nanosec values, '
                             f'got {len(secs)} and {len(nanosecs)}')
        return _join(head + points.small(blocks, secs, nanosecs))
    sec, nanosec = times(tfs_sec, tfs_nanosec, count)
    return _join(head + points.many(blocks, sec, nanosec))


_ONE = U32.pack(1)


def float_blocks(arrays: Sequence[Any], widths: Sequence[int],
                 names: Sequence[str]) -> Tuple[int, List[np.ndarray]]:
    """Return (N, the arrays as C-contiguous float64 (N, width)); (width,) is one point."""
    out = []
    n = -1
    for a, w, name in zip(arrays, widths, names):
        a = np.ascontiguousarray(a, dtype=np.float64)
        if a.ndim == 1:
            a = a.reshape(1 if a.size else 0, -1 if a.size else w)
        if n < 0:
            n = a.shape[0]
        if a.ndim != 2 or a.shape != (n, w):
            raise ValueError(f'{name}: expected shape ({n}, {w}), got {a.shape}')
        out.append(a)
    return n, out


def int_array(values: Any, low: int, high: int, what: str, n: int = -1) -> np.ndarray:
    """
    Return integers as an int64 (N,) array, checked to be in [low, high].

    ``n`` >= 0 is the number of values expected. Raises ``ValueError`` for a wrong
    count, non-integers or a value out of range.
    """
    try:
        a = np.asarray(values).reshape(-1)
    except (OverflowError, TypeError, ValueError) as exc:
        raise ValueError(f'{what}: not an array of integers ({exc})') from None
    if n >= 0 and a.shape[0] != n:
        raise ValueError(f'{what}: expected {n} values, got {a.shape[0]}')
    if a.size and a.dtype.kind not in 'iu':
        raise ValueError(f'{what} must be integers, got {a.dtype}')
    check_int_range(a, low, high, what)
    return a.astype(np.int64)


def times(tfs_sec: Any, tfs_nanosec: Any, n: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return the time_from_start arrays (int64 (n,)), checked against the wire ranges."""
    return (int_array(tfs_sec, INT32_MIN, INT32_MAX, 'time_from_start sec', n),
            int_array(tfs_nanosec, 0, UINT32_MAX, 'time_from_start nanosec', n))


def trajectory_head_template(frame_id: str, joint_names: Sequence[str]) -> Template:
    """Return the Template of a trajectory message up to its point count (slot ``points``)."""
    t = Template.message()
    t.stamp('stamp')
    t.string(frame_id)
    t.strings(list(joint_names))
    t.u32(0, 'points')
    return t


def trajectory_head(frame_id: str, joint_names: Sequence[str]) -> Tuple[bytes, bytes, int]:
    """
    Return (header bytes before the stamp, bytes after it before the point count, p0).

    p0 is the absolute offset of point 0.
    """
    t = trajectory_head_template(frame_id, joint_names)
    enc, mid, tail = t.pieces(['stamp', 'points'])
    if tail:  # pragma: no cover - the point count is the last field
        raise AssertionError('bytes after the point count')
    return enc, mid, t.pos


def joint_point(joints: int) -> Callable[[int], Template]:
    """Return the Template maker of a JointTrajectoryPoint with ``joints`` of each field."""
    def make(start: int) -> Template:
        t = Template(start)
        for name in ('l', 'ld', 'ldd', 'f'):
            t.sequence(name, joints, (joints,))
        t.stamp('tfs')
        return t
    return make


def constraint_point(start: int) -> Template:
    """Return the Template of a constraint-torque point: three empty fields, effort [tau]."""
    t = Template(start)
    for _ in range(3):
        t.u32(0)
    t.sequence('tau', 1, (1,))
    t.stamp('tfs')
    return t


# --------------------------------------------------------------------------- inputs

_STAMPED: Dict[Tuple[str, int], Tuple[bytes, bytes]] = {}


def _stamped_pieces(frame_id: str, count: int) -> Tuple[bytes, bytes]:
    """Return (header before the stamp, frame_id and padding) of a stamped message."""
    key = (frame_id, count)
    pieces = _STAMPED.get(key)
    if pieces is None:
        t = Template.message()
        t.stamp('stamp')
        t.string(frame_id)
        t.raw_doubles('values', (count,))
        enc, mid, _ = t.pieces(['stamp', 'values'])
        if len(_STAMPED) >= 256:
            _STAMPED.clear()
        pieces = _STAMPED[key] = (enc, mid)
    return pieces


def _encode_stamped(stamp_ns: int, frame_id: str, values: Any, count: int) -> bytes:
    enc, mid = _stamped_pieces(frame_id, count)
    return _join((enc, stamp_bytes(stamp_ns), mid, float64_bytes(values, count, 'values')))


def encode_pose_stamped(stamp_ns: int, frame_id: str, values: Any) -> bytes:
    """Return a geometry_msgs/PoseStamped: position xyz, orientation xyzw (7 numbers)."""
    return _encode_stamped(stamp_ns, frame_id, values, 7)


def encode_twist_stamped(stamp_ns: int, frame_id: str, values: Any) -> bytes:
    """Return a geometry_msgs/TwistStamped: linear xyz, angular xyz (6 numbers)."""
    return _encode_stamped(stamp_ns, frame_id, values, 6)


def encode_accel_stamped(stamp_ns: int, frame_id: str, values: Any) -> bytes:
    """Return a geometry_msgs/AccelStamped: linear xyz, angular xyz (6 numbers)."""
    return _encode_stamped(stamp_ns, frame_id, values, 6)


def encode_wrench_stamped(stamp_ns: int, frame_id: str, values: Any) -> bytes:
    """Return a geometry_msgs/WrenchStamped: force xyz, torque xyz (6 numbers)."""
    return _encode_stamped(stamp_ns, frame_id, values, 6)


class MultiDofEncoder:
    """
    Encode trajectory_msgs/MultiDOFJointTrajectory messages of one frame and joint set.

    Every point has one Transform, Twist (velocity) and Twist (acceleration) per joint,
    from a row of 19 numbers in ``TrajectoryRows.rows``' column order.
    """

    def __init__(self, frame_id: str, joint_names: Sequence[str]) -> None:
        """Lay out the header and the points once."""
        self.frame_id = str(frame_id)
        self.joint_names = tuple(str(n) for n in joint_names)
        joints = len(self.joint_names)
        self._joints = joints
        self._enc, self._mid, start = trajectory_head(self.frame_id, self.joint_names)
        fields = ('tr', 've', 'ac') if joints else ()
        self._points = Points(lambda at: point_template(joints, at), fields, start)

    def encode(self, stamp_ns: int, rows: Any, tfs_sec: Any, tfs_nanosec: Any) -> bytes:
        """
        Return the message of N points.

        ``rows`` (N, 19) for one joint (or (19,) for one point), (N, J, 19) for J joints;
        ``tfs_sec``, ``tfs_nanosec`` (N,) integers (scalars for one point).
        """
        joints = self._joints
        rows = np.asarray(rows, dtype=np.float64)
        if joints == 1 and rows.shape in _ONE_ROW:  # streaming, one joint: no copies
            raw = rows.tobytes()
            p = self._points.first
            return _join((self._enc, stamp_bytes(stamp_ns), self._mid, _ONE, p[0], raw[0:56],
                          p[1], raw[56:104], p[2], raw[104:152], p[3], duration_bytes(
                              scalar_int(tfs_sec), scalar_int(tfs_nanosec)), p[4]))
        if rows.ndim == 1 and joints == 1:
            rows = rows.reshape(1, 1, -1)
        elif rows.ndim == 2 and joints == 1:
            rows = rows[:, None, :]
        if rows.ndim != 3 or rows.shape[1:] != (joints, 19):
            raise ValueError(f'rows: expected shape (N, {joints}, 19), got {rows.shape}')
        n = rows.shape[0]
        head = [self._enc, stamp_bytes(stamp_ns), self._mid]
        if not joints:  # points with empty sequences: only the times
            head.append(_U32_PACK(n))
            sec, nanosec = times(tfs_sec, tfs_nanosec, n)
            return _join(head + self._points.small([], sec.tolist(), nanosec.tolist()))
        if n == 1:  # streaming: slices of the row's bytes, no numpy copies
            raw = rows.tobytes()
            head.append(_ONE)
            return _join(head + self._points.one(
                [_join([raw[152 * j + 8 * a:152 * j + 8 * b] for j in range(joints)])
                 for a, b in _ROW_BLOCKS],
                duration_bytes(scalar_int(tfs_sec), scalar_int(tfs_nanosec))))
        blocks = [rows[:, :, a:b].reshape(n, (b - a) * joints) for a, b in _ROW_BLOCKS]
        return encode_points(self._points, head, blocks, [7 * joints, 6 * joints,
                                                          6 * joints], ('tr', 've', 'ac'),
                             tfs_sec, tfs_nanosec)


_ONE_ROW = ((19,), (1, 19), (1, 1, 19))
#: Columns of a row (``TrajectoryRows.rows``) that make a Transform, a Twist, a Twist.
_ROW_BLOCKS = ((0, 7), (7, 13), (13, 19))
_MULTIDOF: Dict[Tuple[str, Tuple[str, ...]], MultiDofEncoder] = {}


def encode_multidof_trajectory(stamp_ns: int, frame_id: str, joint_names: Sequence[str],
                               rows: Any, tfs_sec: Any, tfs_nanosec: Any) -> bytes:
    """
    Return a trajectory_msgs/MultiDOFJointTrajectory (see ``MultiDofEncoder.encode``).

    The layout of each (frame_id, joint_names) is kept for the next call.
    """
    key = (frame_id, tuple(joint_names))
    encoder = _MULTIDOF.get(key)
    if encoder is None:
        if len(_MULTIDOF) >= 64:
            _MULTIDOF.clear()
        encoder = _MULTIDOF[key] = MultiDofEncoder(frame_id, joint_names)
    return encoder.encode(stamp_ns, rows, tfs_sec, tfs_nanosec)
