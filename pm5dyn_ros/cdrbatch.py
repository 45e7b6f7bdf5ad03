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
"""Vectorised CDR encoding of the node's four per-sample output messages (replay speed).

The replay writes four messages per sample; building and serialising each with rosbags
costs several microseconds in Python. Their CDR layout is fixed once the frame id and
joint names are (no other variable-length field), so ``OutputEncoder`` serialises ONE
template of each with rosbags (``typestore.serialize_cdr`` of ``OutputBuilder.build``,
the node's own builder), finds where each number of the sample lands in it (distinct
sentinel values), and then writes the numbers of a whole chunk into copies of the
template with numpy. On construction it checks itself against rosbags on a sample;
the tests check every byte against ``serialize_cdr`` on real samples.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Any, List, NamedTuple, Tuple

import numpy as np

from pm5dyn_ros.messages import NS_PER_S, OutputBuilder

#: Message types of ``Outputs.forces``, ``joint_state``, ``constraint_torque``, ``..._scalar``.
OUTPUT_TYPES = ('std_msgs/msg/Float64MultiArray', 'sensor_msgs/msg/JointState',
                'geometry_msgs/msg/Vector3Stamped', 'std_msgs/msg/Float64')

#: Columns of the value matrix: f (5), l (5), ld (5), tau_c, tau_c_vec (3).
_N_VALUES = 19
_SENTINEL_SEC, _SENTINEL_NSEC = 0x2345_6789, 0x0FED_CBA9


class EncoderError(AssertionError):
    """The template does not have the fixed layout this encoder relies on (a bug)."""


class _Row(NamedTuple):
    """One sample in the shape ``OutputBuilder.build`` reads."""

    f: np.ndarray
    l: np.ndarray  # noqa: E741 (the spec's name for leg lengths)
    ld: np.ndarray
    ldd: np.ndarray
    tau_c: float
    tau_c_vec: np.ndarray


def _row(values: np.ndarray) -> _Row:
    v = values
    return _Row(v[0:5], v[5:10], v[10:15], np.zeros(5), float(v[15]), v[16:19])


def _sentinels() -> np.ndarray:
    """Return ``_N_VALUES`` distinct doubles whose byte patterns occur nowhere else."""
    return np.array([(k + 1) * 3.0541592653589793e250 for k in range(_N_VALUES)])


@dataclass(frozen=True)
class _Layout:
    """One message type: the template bytes and where the sample's numbers go."""

    template: np.ndarray                    # (L,) uint8
    values: Tuple[Tuple[int, int], ...]     # (byte offset, value column)
    stamp_offset: int                       # offset of header.stamp.sec, -1: no header


class OutputEncoder:
    """Encode the forces, joint_state, constraint torque and scalar of N samples at once."""

    def __init__(self, typestore: Any, builder: OutputBuilder) -> None:
        """Derive the four layouts from ``builder``'s messages serialised by ``typestore``."""
        self._typestore = typestore
        self._builder = builder
        sentinel = _sentinels()
        stamp = _SENTINEL_SEC * NS_PER_S + _SENTINEL_NSEC
        templates = self._serialise(stamp, sentinel)
        stamp_bytes = struct.pack('<iI', _SENTINEL_SEC, _SENTINEL_NSEC)
        self._layouts: List[_Layout] = []
        for raw in templates:
            slots = []
            for col in range(_N_VALUES):
                pattern = struct.pack('<d', sentinel[col])
                at = raw.find(pattern)
                if at >= 0:
                    if raw.find(pattern, at + 1) >= 0:
                        raise EncoderError(f'value {col} occurs twice in a template')
                    slots.append((at, col))
            at = raw.find(stamp_bytes)
            self._layouts.append(_Layout(np.frombuffer(raw, dtype=np.uint8).copy(),
                                         tuple(slots), at))
        check = np.linspace(-1.0, 1.0, _N_VALUES) * 123.456
        ns = 1_234_567_890_123
        if self.encode(np.array([ns]), check[None, :]) != [
                [r] for r in self._serialise(ns, check)]:
            raise EncoderError('vectorised encoding differs from rosbags')

    def _serialise(self, stamp_ns: int, values: np.ndarray) -> List[bytes]:
        out = self._builder.build(stamp_ns, _row(values))
        msgs = (out.forces, out.joint_state, out.constraint_torque,
                out.constraint_torque_scalar)
        return [bytes(self._typestore.serialize_cdr(m, t)) for m, t in zip(msgs, OUTPUT_TYPES)]

    def encode(self, stamps_ns: np.ndarray, values: np.ndarray) -> List[List[bytes]]:
        """Return, per output type (``OUTPUT_TYPES`` order), the N serialised messages.

        ``values`` (N, 19): f (5), l (5), ld (5), tau_c, tau_c_vec (3) per sample.
        """
        n = int(stamps_ns.shape[0])
        vals = np.ascontiguousarray(values, dtype='<f8').view(np.uint8).reshape(n, -1, 8)
        sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), NS_PER_S)
        stamp = np.empty((n, 2), dtype='<u4')
        stamp[:, 0] = sec.astype('<i4').view('<u4')
        stamp[:, 1] = nsec
        stamp_bytes = stamp.view(np.uint8).reshape(n, 8)
        result = []
        for layout in self._layouts:
            size = layout.template.shape[0]
            buf = np.empty((n, size), dtype=np.uint8)
            buf[:] = layout.template
            for at, col in layout.values:
                buf[:, at:at + 8] = vals[:, col]
            if layout.stamp_offset >= 0:
                buf[:, layout.stamp_offset:layout.stamp_offset + 8] = stamp_bytes
            raw = buf.tobytes()
            result.append([raw[k:k + size] for k in range(0, n * size, size)])
        return result


def output_values(res: Any) -> np.ndarray:
    """Return the (N, 19) value matrix of a batch ``DynamicsResult`` for ``encode``."""
    return np.column_stack([res.f, res.l, res.ld, np.asarray(res.tau_c), res.tau_c_vec])
