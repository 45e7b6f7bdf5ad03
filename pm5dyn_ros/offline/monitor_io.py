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
The monitor's bag input and output messages: JointState in, WrenchStamped out.

``JointStates`` decodes sensor_msgs/JointState messages (CDR bytes) into leg-ordered
arrays. Messages of one byte layout (same names, same counts: a recording of one
broadcaster) are decoded together with numpy from the first one's offsets, after a check
that every structural byte matches; any other message is decoded alone (the package's
fast decoder, else rosbags). A message without all five joints, with a position,
velocity or effort count that is not the names' count, or that cannot be decoded is a
counted rejection (``MISSING_JOINTS``, ``MISSING_FIELDS``, ``UNDECODABLE``) with a NaN row,
so the observer never sees it. ``wrench_stamped_bytes`` encodes WrenchStamped messages
(little-endian CDR) for N samples at once.
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.offline.ident_bag import _fast_joint_state

MISSING_JOINTS = 'missing_joints'
MISSING_FIELDS = 'missing_fields'
UNDECODABLE = 'undecodable'
_U32 = struct.Struct('<I')


def _layout(data: bytes) -> Tuple[Tuple[str, ...], List[Tuple[int, int]]]:
    """Return the names and the (offset, count) of position, velocity, effort in ``data``."""
    _, names, arrays = _fast_joint_state(data)
    base = np.frombuffer(data, np.uint8).__array_interface__['data'][0]
    return names, [(a.__array_interface__['data'][0] - base if a.size else 0, a.size)
                   for a in arrays]


class JointStates:
    """Collect joint states in leg order (module docstring); ``arrays`` returns them."""

    def __init__(self, joint_names: Sequence[str],
                 slow: Optional[Callable[[bytes], Any]] = None) -> None:
        """Prepare for the five ``joint_names``; ``slow`` decodes what the fast path cannot."""
        self.names = tuple(joint_names)
        self._slow = slow
        self._chunks: List[Tuple[np.ndarray, ...]] = []
        self.first_problem: Dict[str, str] = {}

    def add(self, datas: List[bytes]) -> None:
        """Decode a list of messages (one bag batch)."""
        if not datas:
            return
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
        order = np.argsort(sizes, kind='stable')
        n = len(datas)
        stamps = np.zeros(n, dtype=np.int64)
        values = np.full((3, n, 5), np.nan)
        code = np.full(n, '', dtype=object)
        bounds = np.flatnonzero(np.diff(sizes[order])) + 1
        for group in np.split(order, bounds):
            self._group([datas[i] for i in group], group, stamps, values, code)
        self._chunks.append((stamps, values[0], values[1], values[2], code))

    def _group(self, datas: List[bytes], idx: np.ndarray, stamps: np.ndarray,
               values: np.ndarray, code: np.ndarray) -> None:
        try:
            names, fields = _layout(datas[0])
        except (ValueError, struct.error, UnicodeDecodeError):
            for i, data in zip(idx, datas):
                self._one(i, data, stamps, values, code)
            return
        raw = np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), -1)
        structural = np.ones(raw.shape[1], dtype=bool)
        structural[4:12] = False  # the stamp
        for offset, count in fields:
            structural[offset:offset + 8 * count] = False
        same = (raw[:, structural] == raw[0, structural]).all(axis=1)
        for i, data in zip(idx[~same], [d for d, s in zip(datas, same) if not s]):
            self._one(i, data, stamps, values, code)
        rows, sub = idx[same], raw[same]
        head = np.ascontiguousarray(sub[:, 4:12]).view('<u4')
        stamps[rows] = head[:, 0].astype(np.int64) * 1_000_000_000 + head[:, 1]
        problem = self._problem(names, [c for _, c in fields])
        if problem:
            code[rows] = problem[0]
            self.first_problem.setdefault(problem[0], problem[1])
            return
        pick = [names.index(n) for n in self.names]
        for k, (offset, count) in enumerate(fields):
            block = np.ascontiguousarray(sub[:, offset:offset + 8 * count]).view('<f8')
            values[k, rows] = block[:, pick]

    def _problem(self, names: Tuple[str, ...], counts: List[int]) -> Optional[Tuple[str, str]]:
        missing = [n for n in self.names if n not in names]
        if missing:
            return MISSING_JOINTS, f'joints {missing} missing from name {list(names)}'
        bad = [what for what, c in zip(('position', 'velocity', 'effort'), counts)
               if c != len(names)]
        if bad:
            return MISSING_FIELDS, (f'{", ".join(bad)} with {counts} values for '
                                    f'{len(names)} names')
        return None

    def _one(self, i: int, data: bytes, stamps: np.ndarray, values: np.ndarray,
             code: np.ndarray) -> None:
        try:
            stamp, names, arrays = _fast_joint_state(data)
        except (ValueError, struct.error, UnicodeDecodeError):
            try:
                msg = self._slow(data) if self._slow is not None else None
            except Exception:  # noqa: B902 - rosbags raises many types on bad bytes
                msg = None
            if msg is None:
                code[i] = UNDECODABLE
                self.first_problem.setdefault(UNDECODABLE, 'bytes no decoder can read')
                return
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            names = tuple(msg.name)
            arrays = [np.asarray(a, dtype=np.float64)
                      for a in (msg.position, msg.velocity, msg.effort)]
        stamps[i] = stamp
        problem = self._problem(names, [a.size for a in arrays])
        if problem:
            code[i] = problem[0]
            self.first_problem.setdefault(problem[0], problem[1])
            return
        pick = [names.index(n) for n in self.names]
        for k in range(3):
            values[k, i] = arrays[k][pick]

    def arrays(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return stamps (N,) ns, l, ld, f (N, 5) and the decode codes (N,), in bag order."""
        if not self._chunks:
            empty = np.zeros((0, 5))
            return np.zeros(0, np.int64), empty, empty, empty, np.zeros(0, dtype=object)
        parts = list(zip(*self._chunks))
        return (np.concatenate(parts[0]), np.concatenate(parts[1]),
                np.concatenate(parts[2]), np.concatenate(parts[3]),
                np.concatenate(parts[4]))


def wrench_stamped_bytes(stamps_ns: np.ndarray, frame_id: str, force: np.ndarray,
                         torque: np.ndarray) -> np.ndarray:
    """
    Return N serialized geometry_msgs/WrenchStamped messages as an (N, size) uint8 array.

    CDR little endian: header (stamp sec int32, nanosec uint32, frame_id string), padding
    to 8, then force and torque (6 float64).
    """
    name = frame_id.encode() + b'\0'
    head = 4 + 8 + 4 + len(name)
    pad = -(head - 4) % 8
    size = head + pad + 48
    n = len(stamps_ns)
    out = np.zeros((n, size), dtype=np.uint8)
    out[:, 1] = 1  # CDR_LE encapsulation 00 01 00 00
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    out[:, 4:12] = np.stack([sec.astype('<i4'), nsec.astype('<u4').view('<i4')],
                            axis=1).view(np.uint8)
    out[:, 12:16] = np.frombuffer(_U32.pack(len(name)), np.uint8)
    out[:, 16:16 + len(name)] = np.frombuffer(name, np.uint8)
    body = np.concatenate([np.asarray(force, '<f8'), np.asarray(torque, '<f8')], axis=1)
    out[:, head + pad:] = np.ascontiguousarray(body).view(np.uint8)
    return out
