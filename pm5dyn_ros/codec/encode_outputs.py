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
``OutputEncoder``: the node's output messages as CDR bytes, one sample or a batch.

The bytes equal rosbags' ``serialize_cdr`` of the message objects the package's
``OutputBuilder`` builds for the same numbers (frame ids, joint names, the forces
layout: one dimension ``actuators`` of size = stride = number of joints, data_offset 0;
the constraint-torque trajectory: one joint, empty positions / velocities /
accelerations, effort [tau_c]). Each message's pattern (``cdr_format.Pattern``: its
constant bytes and where the numbers go) is computed once, in the constructor:

* Float64MultiArray (forces): 4 dim count 1, 8 label length 10, 12 "actuators" + NUL,
  24 size n, 28 stride n, 32 data_offset 0, 36 data count n, 40 n float64.
* JointState: 4 stamp (int32 sec, uint32 nanosec), 12 frame_id (length, bytes, NUL),
  name count and n names, then position, velocity, effort: count n, padding to 8, n
  float64 each.
* Vector3Stamped: stamp, frame_id, padding to 8, x, y, z. Float64: 4 the float64.
* JointTrajectory: stamp, frame_id, joint_names, point count N, N points: positions,
  velocities, accelerations, effort (count, padding to 8 when not empty, float64s),
  time_from_start (int32 sec, uint32 nanosec).

(Absolute offsets; the first 4 bytes are the header 00 01 00 00; ``n`` joints.)
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Dict, List, Sequence, Tuple

import numpy as np

from pm5dyn_ros.codec.cdr_format import (
    check_int_range, float64_bytes, INT32_MAX, INT32_MIN, Pattern, Template, U32)
from pm5dyn_ros.codec.encode import (
    duration_bytes, encode_points, float_blocks, int_array, Points, scalar_int, stamp_bytes,
    trajectory_head, trajectory_head_template)
from pm5dyn_ros.codec.stamps import NS_PER_S

_D1 = struct.Struct('<d').pack
_ONE = U32.pack(1)
_JT_NAMES = ('l', 'ld', 'ldd', 'f')
_join = b''.join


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


class _Batch:
    """One message type as a numpy record: the template bytes and its slot fields."""

    def __init__(self, template: Template) -> None:
        self.pattern = template.pattern()
        self.dtype = template.dtype()
        self.record = np.frombuffer(bytes(template.buf), dtype=np.uint8)
        self.size = len(template.buf)

    def records(self, n: int, values: Dict[str, np.ndarray]) -> np.ndarray:
        """Return the n messages with the slot values (arrays of n rows): (n, size) uint8."""
        buf = np.empty((n, self.size), dtype=np.uint8)
        buf[:] = self.record
        rec = buf.view(self.dtype)[:, 0]
        for name, value in values.items():
            rec[name] = value
        return buf


class OutputEncoder:
    """
    Serialize the node's outputs for fixed joint names, base frame and constraint joint.

    Per sample: ``forces`` (std_msgs/Float64MultiArray), ``joint_state``
    (sensor_msgs/JointState), ``constraint_torque`` (geometry_msgs/Vector3Stamped),
    ``constraint_torque_scalar`` (std_msgs/Float64); per desired_trajectory message:
    ``joint_trajectory`` and ``constraint_trajectory`` (trajectory_msgs/JointTrajectory);
    for the replay: ``encode_samples`` (the four per-sample messages of N samples).
    Stamps are integer nanoseconds (negative before the epoch); every method raises
    ``ValueError`` for numbers that do not fit the message (a wrong count of values, a
    stamp whose seconds are outside int32, a time_from_start outside int32/uint32).
    """

    def __init__(self, joint_names: Sequence[str], base_frame: str,
                 constraint_joint: str = 'leg_1_upu_constraint') -> None:
        """Lay every output message out once."""
        names = tuple(str(name) for name in joint_names)
        if not names:
            raise ValueError('OutputEncoder needs at least one joint name')
        self.joint_names = names
        self.base_frame = str(base_frame)
        self.constraint_joint = str(constraint_joint)
        n = self._n = len(names)

        t = Template.message()  # Float64MultiArray
        t.u32(1)
        t.string('actuators')
        t.u32(n)
        t.u32(n)
        t.u32(0)
        t.sequence('f', n, (n,))
        self._forces, _ = t.pieces(['f'])
        self._forces_batch = _Batch(t)

        t = Template.message()  # JointState
        t.stamp('stamp')
        t.string(self.base_frame)
        t.strings(names)
        for field in ('l', 'ld', 'f'):
            t.sequence(field, n, (n,))
        self._js = tuple(t.pieces(['stamp', 'l', 'ld', 'f'])[:-1])
        self._js_batch = _Batch(t)

        t = Template.message()  # Vector3Stamped
        t.stamp('stamp')
        t.string(self.base_frame)
        t.raw_doubles('vec', (3,))
        self._vec = tuple(t.pieces(['stamp', 'vec'])[:-1])
        self._vec_batch = _Batch(t)

        t = Template.message()  # Float64
        t.raw_doubles('tau', (1,))
        self._scalar = t.pieces(['tau'])[0]
        self._scalar_batch = _Batch(t)

        enc, mid, start = trajectory_head(self.base_frame, names)
        self._jt = (enc, mid)
        self._jt_points = Points(joint_point(n), ('l', 'ld', 'ldd', 'f'), start)
        enc, mid, start = trajectory_head(self.base_frame, [self.constraint_joint])
        self._ct = (enc, mid)
        self._ct_points = Points(constraint_point, ('tau',), start)

    def patterns(self) -> Dict[str, Pattern]:
        """
        Return every output's pattern, for encoders elsewhere (``pipeline.lane``).

        The per-sample messages by method name; each trajectory as ``<name>.head`` (up
        to and with its point count), ``<name>.first`` (point 0) and ``<name>.next``
        (each later point), ``<name>`` being ``joint_trajectory`` or
        ``constraint_trajectory``.
        """
        out = {'forces': self._forces_batch.pattern, 'joint_state': self._js_batch.pattern,
               'constraint_torque': self._vec_batch.pattern,
               'constraint_torque_scalar': self._scalar_batch.pattern}
        for name, joints, points in (
                ('joint_trajectory', self.joint_names, self._jt_points),
                ('constraint_trajectory', [self.constraint_joint], self._ct_points)):
            out[name + '.head'] = trajectory_head_template(self.base_frame, joints).pattern()
            out[name + '.first'] = points.first_pattern
            out[name + '.next'] = points.next_pattern
        return out

    # ------------------------------------------------------------------ one sample

    def forces(self, f: Any) -> bytes:
        """Return std_msgs/Float64MultiArray ``[f1..fn]`` (layout dim ``actuators``)."""
        return self._forces + float64_bytes(f, self._n, 'f')

    def joint_state(self, stamp_ns: int, l: Any, ld: Any, f: Any) -> bytes:  # noqa: E741
        """
        Return sensor_msgs/JointState: name = joint names, position l, velocity ld, effort f.

        The header has the stamp and the base frame.
        """
        p = self._js
        n = self._n
        return _join((p[0], stamp_bytes(stamp_ns), p[1], float64_bytes(l, n, 'l'), p[2],
                      float64_bytes(ld, n, 'ld'), p[3], float64_bytes(f, n, 'f')))

    def constraint_torque(self, stamp_ns: int, vec: Any) -> bytes:
        """Return geometry_msgs/Vector3Stamped (tau_c n_c; header: stamp, base frame)."""
        p = self._vec
        return _join((p[0], stamp_bytes(stamp_ns), p[1], float64_bytes(vec, 3, 'vec')))

    def constraint_torque_scalar(self, tau: Any) -> bytes:
        """Return std_msgs/Float64 (signed tau_c)."""
        if isinstance(tau, (float, int)):  # np.float64 is a float
            return self._scalar + _D1(tau)
        return self._scalar + float64_bytes(tau, 1, 'tau')

    # ------------------------------------------------------------------ trajectories

    def joint_trajectory(self, stamp_ns: int, tfs_sec: Any, tfs_nanosec: Any,
                         l: Any, ld: Any, ldd: Any, f: Any) -> bytes:  # noqa: E741
        """
        Return trajectory_msgs/JointTrajectory of N points (l, ld, ldd, f: (N, n)).

        Header: the stamp and the base frame; joint_names; point k: positions l[k],
        velocities ld[k], accelerations ldd[k], effort f[k], time_from_start
        (tfs_sec[k], tfs_nanosec[k]). One point may be given as (n,) arrays and scalar
        times.
        """
        n = self._n
        enc, mid = self._jt
        return encode_points(self._jt_points, [enc, stamp_bytes(stamp_ns), mid],
                             (l, ld, ldd, f), (n, n, n, n), _JT_NAMES, tfs_sec, tfs_nanosec)

    def constraint_trajectory(self, stamp_ns: int, tfs_sec: Any, tfs_nanosec: Any,
                              tau: Any) -> bytes:
        """
        Return the constraint-torque trajectory_msgs/JointTrajectory of N points.

        Header: the stamp and the base frame; joint_names [constraint joint]; point k:
        empty positions, velocities, accelerations, effort [tau[k]], time_from_start
        (tfs_sec[k], tfs_nanosec[k]). ``tau`` (N,) (a scalar: one point).
        """
        enc, mid = self._ct
        head = [enc, stamp_bytes(stamp_ns), mid]
        if not isinstance(tau, float):  # an array (np.float64 is a float)
            tau = np.asarray(tau, dtype=np.float64)
            return encode_points(self._ct_points, head, (tau.reshape(-1, 1),), (1,),
                                 ('tau',), tfs_sec, tfs_nanosec)
        head.append(_ONE)
        return _join(head + self._ct_points.one(
            [_D1(tau)], duration_bytes(scalar_int(tfs_sec), scalar_int(tfs_nanosec))))

    # ------------------------------------------------------------------ batch

    def encode_samples(self, stamps_ns: Any, f: Any,
                       l: Any, ld: Any, tau_c: Any,  # noqa: E741
                       tau_c_vec: Any) -> Tuple[List[bytes], ...]:
        """
        Return (forces, joint_state, constraint_torque, scalar): N messages each.

        ``stamps_ns`` (N,) integer ns; ``f``, ``l``, ``ld`` (N, n); ``tau_c`` (N,);
        ``tau_c_vec`` (N, 3). Sample k's messages equal the per-sample methods' (one
        numpy record array per message type, no loop per sample).
        """
        out = []
        for records in self.sample_records(stamps_ns, f, l, ld, tau_c, tau_c_vec):
            raw, size = records.tobytes(), records.shape[1]
            out.append([raw[k:k + size] for k in range(0, len(raw), size)])
        return tuple(out)

    def sample_records(self, stamps_ns: Any, f: Any,
                       l: Any, ld: Any, tau_c: Any,  # noqa: E741
                       tau_c_vec: Any) -> Tuple[np.ndarray, ...]:
        """``encode_samples`` as four (N, size) uint8 arrays: row k is sample k's message."""
        stamps = int_array(stamps_ns, -2 ** 63, 2 ** 63 - 1, 'stamps_ns')
        count = stamps.shape[0]
        n = self._n
        _, (f, l, ld) = float_blocks((f, l, ld), (n, n, n), ('f', 'l', 'ld'))
        tau = np.asarray(tau_c, dtype=np.float64).reshape(-1, 1)
        vec = np.asarray(tau_c_vec, dtype=np.float64).reshape(-1, 3)
        for name, a in (('f', f), ('l', l), ('ld', ld), ('tau_c', tau),
                        ('tau_c_vec', vec)):
            if a.shape[0] != count:
                raise ValueError(f'{name}: expected {count} rows (one per stamp), got '
                                 f'{a.shape[0]}')
        sec, nanosec = np.divmod(stamps, NS_PER_S)
        check_int_range(sec, INT32_MIN, INT32_MAX, 'stamp seconds')
        stamp = {'stamp_sec': sec, 'stamp_nanosec': nanosec}
        return (self._forces_batch.records(count, {'f': f}),
                self._js_batch.records(count, {**stamp, 'l': l, 'ld': ld, 'f': f}),
                self._vec_batch.records(count, {**stamp, 'vec': vec}),
                self._scalar_batch.records(count, {'tau': tau}))
