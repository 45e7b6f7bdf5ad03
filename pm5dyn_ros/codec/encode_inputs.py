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
Encoding the node's input messages: numbers straight to serialized (CDR) bytes.

``encode_pose_stamped``, ``encode_twist_stamped``, ``encode_accel_stamped``,
``encode_wrench_stamped``, ``MultiDofEncoder`` and ``encode_multidof_trajectory`` write
the bytes rosbags' ``serialize_cdr`` writes for the same messages, for the trajectory
publisher, the bag writers and the tests. Layouts: ``decode``'s docstring (the decoder
reads what these write).
"""

from __future__ import annotations

from typing import Any, Dict, Sequence, Tuple

import numpy as np

from pm5dyn_ros.codec.cdr_format import float64_bytes, Template, U32
from pm5dyn_ros.codec.decode import point_template
from pm5dyn_ros.codec.encode import (
    duration_bytes, encode_points, Points, scalar_int, stamp_bytes, times, trajectory_head)

_U32_PACK = U32.pack
_ONE = U32.pack(1)
_join = b''.join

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
