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
The CDR codec against rosbags, the oracle: every decode and every encode, byte for byte.

Random messages (hypothesis): frame ids of 0..40 characters (ASCII and a few non-ASCII,
so every alignment of the numbers after them occurs), 0..200 trajectory points, several
joints with the platform joint at any index or absent, ragged points, NaN / +-inf / -0.0
(compared bit for bit), stamps before the epoch and nanosec up to 999999999. Broken
input (truncated at every byte, mutated, random) must raise ``CdrError`` and nothing else.
"""

import subprocess
import sys
import time
from typing import Any, List, Sequence

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from pm5dyn_ros.codec import cdr, decode as cdr_decoding
from pm5dyn_ros.codec.cdr import (
    CdrError, decode_accel_stamped, decode_multidof_trajectory, decode_pose_stamped,
    decode_twist_stamped, decode_wrench_stamped, encode_accel_stamped,
    encode_multidof_trajectory, encode_pose_stamped, encode_twist_stamped,
    encode_wrench_stamped, MultiDofEncoder, OutputEncoder,
)
import pytest
from rosbags_messages import (
    header, MULTIDOF, multidof_message, NS, serialize, stamped_message, T, TS, vec3,
)

JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
ERROR_CODES = {'truncated_message', 'malformed_message'}

SETTINGS = settings(max_examples=100, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# --------------------------------------------------------------------------- strategies

NON_ASCII = 'éü中🙂ß'
frame_ids = st.text(alphabet=st.sampled_from(
    [chr(c) for c in range(0x20, 0x7f)] + list(NON_ASCII)), max_size=40)
names = st.text(alphabet=st.sampled_from('abcdefghijklmnopqrstuvwxyz_0123456789/é'),
                min_size=0, max_size=12)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
special = st.sampled_from([0.0, -0.0, float('nan'), float('inf'), float('-inf'), 1e-310,
                           -1.5, 1.7976931348623157e308])
floats = st.one_of(any_float, special)
stamps = st.builds(lambda s, n: s * NS + n, st.integers(-2 ** 31, 2 ** 31 - 1),
                   st.integers(0, NS - 1))


def bits(values: Any) -> np.ndarray:
    """Return float64 values as their bit patterns (NaN payloads and -0.0 compare)."""
    return np.ascontiguousarray(np.asarray(values, dtype=np.float64)).view(np.uint64)


def assert_same_floats(a: Any, b: Any) -> None:
    """Assert equal bit patterns."""
    np.testing.assert_array_equal(bits(a), bits(b))


@st.composite
def float_arrays(draw: Any, shape: Sequence[int]) -> np.ndarray:
    """Return random float64 arrays with some special values (NaN, inf, -0.0...)."""
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 10.0, size=shape)
    n = a.size
    if n:
        k = draw(st.integers(0, min(n, 8)))
        for _ in range(k):
            a.flat[draw(st.integers(0, n - 1))] = draw(floats)
    return a


# --------------------------------------------------------------------------- oracle


STAMPED = {
    'pose': ('geometry_msgs/msg/PoseStamped', 7, decode_pose_stamped, encode_pose_stamped,
             ('position', 'orientation')),
    'twist': ('geometry_msgs/msg/TwistStamped', 6, decode_twist_stamped, encode_twist_stamped,
              ('linear', 'angular')),
    'accel': ('geometry_msgs/msg/AccelStamped', 6, decode_accel_stamped, encode_accel_stamped,
              ('linear', 'angular')),
    'wrench': ('geometry_msgs/msg/WrenchStamped', 6, decode_wrench_stamped,
               encode_wrench_stamped, ('force', 'torque')),
}


def stamped_values(kind: str, msg: Any) -> List[float]:
    """Return the numbers of a deserialized stamped message, as the decoder orders them."""
    inner = getattr(msg, kind)
    out = []
    for group in STAMPED[kind][4]:
        part = getattr(inner, group)
        out += [part.x, part.y, part.z] + ([part.w] if group == 'orientation' else [])
    return out


def expected_rows(msg: Any, joint: int) -> np.ndarray:
    """Return (rows, missing) of a deserialized MultiDOFJointTrajectory, independently."""
    rows, missing = [], []
    for pt in msg.points:
        if joint < 0 or min(len(pt.transforms), len(pt.velocities),
                            len(pt.accelerations)) <= joint:
            rows.append([float('nan')] * 19)
            missing.append(True)
            continue
        tr, ve, ac = pt.transforms[joint], pt.velocities[joint], pt.accelerations[joint]
        rows.append([tr.translation.x, tr.translation.y, tr.translation.z, tr.rotation.x,
                     tr.rotation.y, tr.rotation.z, tr.rotation.w,
                     ve.linear.x, ve.linear.y, ve.linear.z, ve.angular.x, ve.angular.y,
                     ve.angular.z, ac.linear.x, ac.linear.y, ac.linear.z, ac.angular.x,
                     ac.angular.y, ac.angular.z])
        missing.append(False)
    return np.array(rows, dtype=np.float64).reshape(-1, 19), np.array(missing, dtype=bool)


def check_trajectory(raw: bytes, joint_name: str) -> None:
    """Assert that the decoder gives what rosbags' deserialize_cdr gives."""
    msg = TS.deserialize_cdr(raw, MULTIDOF)
    names = list(msg.joint_names)
    joint = names.index(joint_name) if joint_name in names else -1
    for data in (raw, bytearray(raw), memoryview(raw), raw + b'\x00\x07\x00'):
        got = decode_multidof_trajectory(data, joint_name)
        assert got.stamp_ns == msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        assert got.frame_id == msg.header.frame_id
        assert got.joint_names == tuple(names)
        assert got.joint_index == joint
        rows, missing = expected_rows(msg, joint)
        assert got.rows.shape == (len(msg.points), 19) and got.rows.dtype == np.float64
        assert_same_floats(got.rows, rows)
        np.testing.assert_array_equal(got.missing, missing)
        assert len(got) == len(msg.points)
        np.testing.assert_array_equal(got.entries, np.array([
            (len(p.transforms), len(p.velocities), len(p.accelerations))
            for p in msg.points], dtype=np.int64).reshape(-1, 3))
        sec = [p.time_from_start.sec for p in msg.points]
        nanosec = [p.time_from_start.nanosec for p in msg.points]
        np.testing.assert_array_equal(got.time_from_start_sec, sec)
        np.testing.assert_array_equal(got.time_from_start_nanosec, nanosec)
        np.testing.assert_array_equal(got.time_from_start_ns,
                                      [s * NS + n for s, n in zip(sec, nanosec)])
        assert got.time_from_start_ns.dtype == np.int64


# --------------------------------------------------------------------------- stamped


@SETTINGS
@given(kind=st.sampled_from(sorted(STAMPED)), stamp=stamps, frame_id=frame_ids,
       data=st.data())
def test_stamped_decode_and_encode_equal_rosbags(kind: str, stamp: int, frame_id: str,
                                                 data: Any) -> None:
    typename, count, decode, encode, _ = STAMPED[kind]
    values = data.draw(float_arrays((count,)))
    msg = stamped_message(kind, stamp, frame_id, values)
    raw = serialize(msg, typename)
    assert encode(stamp, frame_id, values) == raw
    assert encode(stamp, frame_id, values.tolist()) == raw
    oracle = TS.deserialize_cdr(raw, typename)
    for buf in (raw, bytearray(raw), memoryview(raw), raw + b'\x00\x00\x00',
                raw + b'garbage after the message', serialize(msg, typename, False),
                serialize(msg, typename, False) + b'more garbage'):
        got = decode(buf)
        assert got.stamp_ns == stamp == oracle.header.stamp.sec * NS + oracle.header.stamp.nanosec
        assert got.frame_id == frame_id == oracle.header.frame_id
        assert isinstance(got.values, tuple) and len(got.values) == count
        assert_same_floats(got.values, stamped_values(kind, oracle))
        assert_same_floats(got.values, values)


def test_stamped_layout_offsets() -> None:
    """The doubles start at the offset that is 4 mod 8 after the frame id (docstring)."""
    for n in range(0, 12):
        raw = encode_pose_stamped(1, 'x' * n, range(7))
        end = 16 + n + 1
        start = end + (4 - end) % 8
        assert len(raw) == start + 56
        assert raw[start:start + 8] == b'\x00' * 8  # 0.0
        assert raw[start + 8:start + 16] == np.float64(1.0).tobytes()


def test_decoders_take_any_bytes_like_object() -> None:
    raw = encode_pose_stamped(7, 'base', np.arange(7.0))
    want = decode_pose_stamped(raw)
    spread = bytearray(2 * len(raw))
    spread[::2] = raw
    for data in (memoryview(raw).cast('c'), memoryview(bytearray(raw)),
                 memoryview(spread)[::2], memoryview(np.frombuffer(raw + b'\0' * 4, '<f8'))):
        assert decode_pose_stamped(data) == want
    traj = encode_multidof_trajectory(3, 'b', ['p'], np.ones((9, 19)), range(9), [0] * 9)
    spread = bytearray(2 * len(traj))
    spread[::2] = traj
    assert_same_floats(decode_multidof_trajectory(memoryview(spread)[::2], 'p').rows,
                       np.ones((9, 19)))


def test_decode_result_does_not_alias_the_input() -> None:
    raw = bytearray(encode_multidof_trajectory(0, 'base', ['p'], np.ones((20, 19)),
                                               np.arange(20), np.zeros(20, int)))
    got = decode_multidof_trajectory(raw, 'p')
    raw[:] = bytes(len(raw))
    assert (got.rows == 1.0).all() and got.time_from_start_sec.tolist() == list(range(20))


# --------------------------------------------------------------------------- trajectory


@st.composite
def trajectories(draw: Any, ragged: bool) -> Any:
    """Return (raw bytes, joint_name) of a random MultiDOFJointTrajectory (rosbags)."""
    joints = draw(st.integers(0, 4))
    joint_names = draw(st.lists(names, min_size=joints, max_size=joints, unique=True))
    platform = draw(st.sampled_from(joint_names + ['platform_not_there']))
    n = draw(st.one_of(st.integers(0, 12), st.integers(0, 200)))
    values = draw(float_arrays((n, joints + 2, 19)))
    counts = np.full((n, 3), joints, dtype=int)
    if ragged and n:
        for _ in range(draw(st.integers(1, 4))):
            k = draw(st.integers(0, n - 1))
            counts[k, draw(st.integers(0, 2))] = draw(st.integers(0, joints + 2))
    tfs = draw(st.lists(st.integers(-2 ** 31 * NS, 2 ** 31 * NS - 1), min_size=n,
                        max_size=n))
    msg = multidof_message(draw(stamps), draw(frame_ids), joint_names, values, counts, tfs)
    little = draw(st.booleans()) if ragged else True
    return serialize(msg, MULTIDOF, little), platform


@SETTINGS
@given(case=trajectories(ragged=False))
def test_multidof_decode_equals_rosbags(case: Any) -> None:
    check_trajectory(*case)


@SETTINGS
@given(case=trajectories(ragged=True))
def test_multidof_ragged_and_big_endian_decode_equals_rosbags(case: Any) -> None:
    check_trajectory(*case)


@pytest.mark.parametrize('joint_names', [['p'], ['a', 'p'], ['p', 'b', 'c'], ['a', 'b', 'p']])
def test_multidof_every_alignment(joint_names: List[str]) -> None:
    """Frame ids of every length mod 8, point counts around the per-point/bulk switch."""
    rng = np.random.default_rng(len(joint_names))
    joints = len(joint_names)
    for n in (1, 2, cdr_decoding.BULK_AFTER + 1, cdr_decoding.BULK_AFTER + 2, 60):
        values = rng.normal(size=(n, joints, 19))
        for length in range(8):
            raw = serialize(multidof_message(-n, 'f' * length, joint_names, values,
                                             np.full((n, 3), joints), np.arange(n) * 10),
                            MULTIDOF)
            check_trajectory(raw, 'p')
            got = decode_multidof_trajectory(raw, 'p')
            assert_same_floats(got.rows, values[:, joint_names.index('p')])


def test_multidof_many_ragged_points_stay_linear() -> None:
    """Every 7th point ragged in 3000: correct, and not one bulk attempt per point."""
    rng = np.random.default_rng(4)
    n = 3000
    values = rng.normal(size=(n, 2, 19))
    counts = np.ones((n, 3), dtype=int)
    counts[::7] = (2, 1, 0)
    raw = serialize(multidof_message(1, 'base', ['p'], values, counts, np.arange(n)),
                    MULTIDOF)
    t0 = time.perf_counter()
    got = decode_multidof_trajectory(raw, 'p')
    assert time.perf_counter() - t0 < 0.5
    assert got.missing.tolist() == [k % 7 == 0 for k in range(n)]
    check_trajectory(raw, 'p')


def test_multidof_missing_joint_and_empty() -> None:
    raw = encode_multidof_trajectory(5, 'base', ['a', 'b'], np.ones((3, 2, 19)), [0, 1, 2],
                                     [0, 0, 0])
    got = decode_multidof_trajectory(raw, 'platform')
    assert got.joint_index == -1 and got.missing.all() and np.isnan(got.rows).all()
    assert got.time_from_start_sec.tolist() == [0, 1, 2]
    got = decode_multidof_trajectory(encode_multidof_trajectory(
        -1, '', [], np.empty((0, 0, 19)), [], []), 'platform')
    assert got.rows.shape == (0, 19) and got.stamp_ns == -1 and got.joint_names == ()


def test_multidof_fast_and_per_point_paths_agree() -> None:
    """One ragged point in the middle of a long trajectory: both paths, one result."""
    rng = np.random.default_rng(3)
    n, joints = 60, 3
    values = rng.normal(size=(n, joints + 1, 19))
    for k_bad in (0, 1, 7, 30, n - 1):
        counts = np.full((n, 3), joints)
        counts[k_bad] = (joints + 1, 0, joints)
        raw = serialize(multidof_message(7, 'odd', ['a', 'p', 'c'], values, counts,
                                         np.arange(n) * 1000), MULTIDOF)
        check_trajectory(raw, 'p')
        got = decode_multidof_trajectory(raw, 'p')
        assert got.missing.tolist() == [k == k_bad for k in range(n)]
        assert_same_floats(np.delete(got.rows, k_bad, 0), np.delete(values[:, 1], k_bad, 0))


@SETTINGS
@given(joints=st.integers(1, 3), n=st.one_of(st.integers(0, 10), st.integers(0, 200)),
       stamp=stamps, frame_id=frame_ids, data=st.data())
def test_multidof_encode_equals_rosbags(joints: int, n: int, stamp: int, frame_id: str,
                                        data: Any) -> None:
    joint_names = [f'j{i}' for i in range(joints)]
    values = data.draw(float_arrays((n, joints, 19)))
    tfs = np.array(data.draw(st.lists(st.integers(-2 ** 31 * NS, 2 ** 31 * NS - 1),
                                      min_size=n, max_size=n)), dtype=np.int64)
    sec, nanosec = np.divmod(tfs, NS)
    msg = multidof_message(stamp, frame_id, joint_names, values, np.full((n, 3), joints),
                           tfs)
    raw = serialize(msg, MULTIDOF)
    assert encode_multidof_trajectory(stamp, frame_id, joint_names, values, sec,
                                      nanosec) == raw
    if joints == 1:
        assert MultiDofEncoder(frame_id, joint_names).encode(stamp, values[:, 0], sec,
                                                             nanosec) == raw
        if n == 1:
            assert encode_multidof_trajectory(stamp, frame_id, joint_names, values[0, 0],
                                              int(sec[0]), int(nanosec[0])) == raw


# --------------------------------------------------------------------------- outputs


def forces_message(n: int, f: np.ndarray) -> Any:
    """Return the Float64MultiArray of the node: one dimension 'actuators' of size n."""
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=[T['std_msgs/msg/MultiArrayDimension'](
        label='actuators', size=n, stride=n)], data_offset=0)
    return T['std_msgs/msg/Float64MultiArray'](layout=layout, data=np.array(f, dtype=float))


def sample_messages(joint_names: Sequence[str], base: str, stamp_ns: int, f: np.ndarray,
                    l: np.ndarray, ld: np.ndarray, tau: float,  # noqa: E741
                    vec: np.ndarray) -> List[bytes]:
    """Return rosbags' bytes of the four per-sample outputs, built as OutputBuilder does."""
    hdr = header(stamp_ns, base)
    msgs = (forces_message(len(joint_names), f),
            T['sensor_msgs/msg/JointState'](header=hdr, name=list(joint_names),
                                            position=np.array(l), velocity=np.array(ld),
                                            effort=np.array(f)),
            T['geometry_msgs/msg/Vector3Stamped'](header=hdr, vector=vec3(vec)),
            T['std_msgs/msg/Float64'](data=float(tau)))
    return [serialize(m, t) for m, t in zip(msgs, OUTPUT_TYPES)]


def trajectory_message(names: Sequence[str], base: str, stamp_ns: int,
                       tfs_ns: Sequence[int], positions: Any, velocities: Any,
                       accelerations: Any, effort: Any) -> bytes:
    """Return rosbags' bytes of a JointTrajectory (the arrays are indexed by point)."""
    dur = T['builtin_interfaces/msg/Duration']
    points = []
    for k, tfs in enumerate(tfs_ns):
        sec, nanosec = divmod(int(tfs), NS)
        points.append(T['trajectory_msgs/msg/JointTrajectoryPoint'](
            positions=np.array(positions[k], dtype=float),
            velocities=np.array(velocities[k], dtype=float),
            accelerations=np.array(accelerations[k], dtype=float),
            effort=np.array(effort[k], dtype=float), time_from_start=dur(sec=sec,
                                                                         nanosec=nanosec)))
    return serialize(T[JOINT_TRAJECTORY](header=header(stamp_ns, base), joint_names=list(names),
                                         points=points), JOINT_TRAJECTORY)


OUTPUT_TYPES = ('std_msgs/msg/Float64MultiArray', 'sensor_msgs/msg/JointState',
                'geometry_msgs/msg/Vector3Stamped', 'std_msgs/msg/Float64')

joint_name_sets = st.lists(names, min_size=5, max_size=5, unique=True)


@SETTINGS
@given(joint_names=joint_name_sets, base=frame_ids, constraint=names,
       n=st.integers(1, 12), data=st.data())
def test_sample_outputs_equal_rosbags(joint_names: List[str], base: str, constraint: str,
                                      n: int, data: Any) -> None:
    enc = OutputEncoder(joint_names, base, constraint_joint=constraint)
    f, l, ld, ldd = (data.draw(float_arrays((n, 5))) for _ in range(4))
    tau, vec = data.draw(float_arrays((n,))), data.draw(float_arrays((n, 3)))
    stamp_list = data.draw(st.lists(stamps, min_size=n, max_size=n))
    batch = enc.encode_samples(np.array(stamp_list), f, l, ld, tau, vec)
    for k, stamp in enumerate(stamp_list):
        want = sample_messages(joint_names, base, stamp, f[k], l[k], ld[k], tau[k], vec[k])
        got = [enc.forces(f[k]), enc.joint_state(stamp, l[k], ld[k], f[k]),
               enc.constraint_torque(stamp, vec[k]), enc.constraint_torque_scalar(tau[k])]
        assert got == want
        assert all(len(raw) % 4 == 0 for raw in got)  # every message ends 4-aligned
        assert [b[k] for b in batch] == want
        assert enc.forces(f[k].tolist()) == want[0]
        assert enc.joint_state(stamp, l[k].tolist(), tuple(ld[k]), f[k]) == want[1]
        assert enc.constraint_torque_scalar(float(tau[k])) == want[3]
        one = trajectory_message(joint_names, base, stamp, [0], l[k:k + 1], ld[k:k + 1],
                                 ldd[k:k + 1], f[k:k + 1])
        assert enc.joint_trajectory(stamp, 0, 0, l[k], ld[k], ldd[k], f[k]) == one
        assert enc.joint_trajectory(stamp, [0], [0], l[k:k + 1], ld[k:k + 1], ldd[k:k + 1],
                                    f[k:k + 1]) == one


@SETTINGS
@given(joint_names=joint_name_sets, base=frame_ids, constraint=names, stamp=stamps,
       n=st.one_of(st.integers(0, 10), st.integers(0, 200)), data=st.data())
def test_trajectory_outputs_equal_rosbags(joint_names: List[str], base: str,
                                          constraint: str, stamp: int, n: int,
                                          data: Any) -> None:
    enc = OutputEncoder(joint_names, base, constraint_joint=constraint)
    f, l, ld, ldd = (data.draw(float_arrays((n, 5))) for _ in range(4))
    tau = data.draw(float_arrays((n,)))
    tfs = np.array(data.draw(st.lists(st.integers(-2 ** 31 * NS, 2 ** 31 * NS - 1),
                                      min_size=n, max_size=n)), dtype=np.int64)
    sec, nanosec = np.divmod(tfs, NS)
    want = trajectory_message(joint_names, base, stamp, tfs, l, ld, ldd, f)
    assert enc.joint_trajectory(stamp, sec, nanosec, l, ld, ldd, f) == want
    assert enc.joint_trajectory(stamp, sec.tolist(), nanosec.tolist(), l.tolist(),
                                ld.tolist(), ldd.tolist(), f.tolist()) == want
    empty = np.empty((n, 0))
    want = trajectory_message([constraint], base, stamp, tfs, empty, empty, empty,
                              tau[:, None])
    assert enc.constraint_trajectory(stamp, sec, nanosec, tau) == want
    if n == 1:
        assert enc.constraint_trajectory(stamp, int(sec[0]), int(nanosec[0]),
                                         float(tau[0])) == want
        assert enc.constraint_trajectory(stamp, sec, nanosec, tau[0]) == want


class _Result:
    """The fields of a DynamicsResult that the package's OutputBuilder reads."""

    def __init__(self, f: Any, l: Any, ld: Any, ldd: Any, tau_c: Any,  # noqa: E741
                 tau_c_vec: Any) -> None:
        self.f, self.l, self.ld, self.ldd = f, l, ld, ldd
        self.tau_c, self.tau_c_vec = tau_c, tau_c_vec


def _package_builder(joint_names: Sequence[str], base: str, constraint: str) -> Any:
    """Return the package's OutputBuilder over rosbags' classes (its module moves)."""
    try:
        from pm5dyn_ros.codec.builders import OutputBuilder
        from pm5dyn_ros.codec.message_types import MessageTypes
    except ImportError:
        try:
            from pm5dyn_ros.messages import MessageTypes, OutputBuilder
        except ImportError:
            pytest.skip('no OutputBuilder in this tree')
    return OutputBuilder(MessageTypes.from_rosbags(TS), joint_names, base,
                         constraint_joint=constraint)


def test_equal_to_the_package_output_builder() -> None:
    """The bytes of the message objects the package builds (whatever its API now)."""
    joint_names = [f'leg_{i}' for i in range(1, 6)]
    builder = _package_builder(joint_names, 'base', 'leg_1_upu_constraint')
    enc = OutputEncoder(joint_names, 'base')
    rng = np.random.default_rng(5)
    f, l, ld, ldd = (rng.normal(size=5) for _ in range(4))
    one = _Result(f, l, ld, ldd, 0.25, rng.normal(size=3))
    stamp = -123_456_789_012
    build = getattr(builder, 'sample', None) or builder.build
    out = build(stamp, one)
    msgs = (out.forces, out.joint_state, out.constraint_torque, out.constraint_torque_scalar)
    assert [serialize(m, t) for m, t in zip(msgs, OUTPUT_TYPES)] == [
        enc.forces(f), enc.joint_state(stamp, l, ld, f),
        enc.constraint_torque(stamp, one.tau_c_vec), enc.constraint_torque_scalar(0.25)]
    n = 30
    batch = _Result(*(rng.normal(size=(n, 5)) for _ in range(4)), rng.normal(size=n),
                    np.zeros((n, 3)))
    tfs = np.arange(n, dtype=np.int64) * 333_333_333
    traj = builder.trajectory(stamp, batch, tfs)
    sec, nanosec = np.divmod(tfs, NS)
    assert serialize(traj.joint_trajectory, JOINT_TRAJECTORY) == enc.joint_trajectory(
        stamp, sec, nanosec, batch.l, batch.ld, batch.ldd, batch.f)
    assert serialize(traj.constraint_torque_trajectory, JOINT_TRAJECTORY) == \
        enc.constraint_trajectory(stamp, sec, nanosec, batch.tau_c)


def test_default_constraint_joint() -> None:
    enc = OutputEncoder([f'leg_{i}' for i in range(1, 6)], 'base')
    empty = np.empty((2, 0))
    assert enc.constraint_trajectory(-1, [0, 0], [1, 2], np.ones(2)) == trajectory_message(
        ['leg_1_upu_constraint'], 'base', -1, [1, 2], empty, empty, empty, np.ones((2, 1)))


def test_encoders_reject_numbers_that_do_not_fit() -> None:
    enc = OutputEncoder([f'leg_{i}' for i in range(1, 6)], 'base')
    five = np.ones(5)
    with pytest.raises(ValueError):
        enc.forces(np.ones(4))
    with pytest.raises(ValueError):
        enc.forces([1.0] * 6)
    with pytest.raises(ValueError):
        enc.joint_state(2 ** 31 * NS, five, five, five)
    with pytest.raises(ValueError):
        enc.joint_state(-2 ** 31 * NS - 1, five, five, five)
    enc.joint_state(-2 ** 31 * NS, five, five, five)
    with pytest.raises(ValueError):
        enc.joint_state(1.5e9, five, five, five)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, 0, -1, five, five, five, five)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, 0.5, 0, five, five, five, five)
    with pytest.raises(ValueError):
        enc.constraint_trajectory(0, [0, 1], 0, 1.0)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, 0, 0, np.ones((2, 5)), *(np.ones((2, 5)),) * 3)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, np.zeros(20), np.zeros(20, int), *(np.ones((20, 5)),) * 4)
    with pytest.raises(ValueError):
        enc.constraint_trajectory(0, [2 ** 70] * 20, [0] * 20, np.ones(20))
    with pytest.raises(ValueError):
        enc.encode_samples([0.5], np.ones((1, 5)), np.ones((1, 5)), np.ones((1, 5)),
                           np.ones(1), np.ones((1, 3)))
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, [0, 1], [0], np.ones((2, 5)), *(np.ones((2, 5)),) * 3)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, np.zeros(20, int), np.full(20, 2 ** 32),
                             *(np.ones((20, 5)),) * 4)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, np.full(20, 2 ** 31), np.zeros(20, int),
                             *(np.ones((20, 5)),) * 4)
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, [0, 0], [0, 0], np.ones((2, 5)), np.ones((3, 5)),
                             np.ones((2, 5)), np.ones((2, 5)))
    with pytest.raises(ValueError):
        enc.joint_trajectory(0, [0, 0], [0, 0], np.ones((2, 4)), *(np.ones((2, 5)),) * 3)
    with pytest.raises(ValueError):
        enc.encode_samples([0, 1], np.ones((2, 5)), np.ones((2, 5)), np.ones((2, 5)),
                           np.ones(3), np.ones((2, 3)))
    with pytest.raises(ValueError):
        enc.encode_samples([2 ** 31 * NS], np.ones((1, 5)), np.ones((1, 5)),
                           np.ones((1, 5)), np.ones(1), np.ones((1, 3)))
    with pytest.raises(ValueError):
        OutputEncoder([], 'base')
    with pytest.raises(ValueError):
        encode_pose_stamped(0, 'base', [1.0] * 6)
    with pytest.raises(ValueError):
        encode_multidof_trajectory(0, 'base', ['a', 'b'], np.ones((3, 19)), [0] * 3,
                                   [0] * 3)


# --------------------------------------------------------------------------- errors


def _samples() -> List[Any]:
    """Return (decoder, raw) of a few valid messages of every input type."""
    out = []
    for kind, (_, count, decode, encode, _) in STAMPED.items():
        out.append((decode, encode(-5, 'frame_é', np.arange(count, dtype=float))))
    rng = np.random.default_rng(0)
    counts = np.full((9, 3), 2)
    counts[4] = (0, 2, 1)
    for joint_names, n in ((['a', 'platform'], 9), (['platform'], 1), ([], 3)):
        ragged = joint_names == ['a', 'platform']
        c = counts[:n] if ragged else np.full((n, 3), len(joint_names))
        msg = multidof_message(3, 'b', joint_names, rng.normal(size=(n, 3, 19)), c,
                               np.arange(n))
        out.append((lambda d: decode_multidof_trajectory(d, 'platform'),
                    serialize(msg, MULTIDOF)))
    return out


def _check_error(exc: CdrError, size: int) -> None:
    assert isinstance(exc, ValueError)
    assert exc.code in ERROR_CODES
    assert 0 <= exc.offset <= size + 7  # a field after padding may start past the end
    assert exc.msgtype in str(exc) and f'byte {exc.offset}' in str(exc) and exc.reason


def test_truncation_at_every_byte_is_a_cdr_error() -> None:
    for decode, raw in _samples():
        decode(raw)
        for cut in range(len(raw)):
            with pytest.raises(CdrError) as info:
                decode(raw[:cut])
            _check_error(info.value, cut)
            if cut < 4:
                assert info.value.code == 'truncated_message'
    # Big-endian too (through rosbags).
    msg = stamped_message('pose', 5, 'base', range(7))
    raw = serialize(msg, 'geometry_msgs/msg/PoseStamped', little_endian=False)
    for cut in range(len(raw)):
        with pytest.raises(CdrError) as info:
            decode_pose_stamped(raw[:cut])
        _check_error(info.value, cut)


def test_specific_errors() -> None:
    raw = encode_pose_stamped(5, 'base', range(7))
    with pytest.raises(CdrError) as info:
        decode_pose_stamped(raw[:40])
    assert info.value.code == 'truncated_message' and info.value.offset == 28
    assert 'geometry_msgs/msg/PoseStamped' in str(info.value)
    for bad, offset, words in (
            (b'\x00\x03' + raw[2:], 0, 'encapsulation'),          # PL_CDR_LE
            (b'\x01\x01' + raw[2:], 0, 'encapsulation'),
            (raw[:12] + b'\xff\xff\x00\x00' + raw[16:], 12, 'runs past'),
            (raw[:12] + b'\x00\x00\x00\x00' + raw[16:], 12, 'length 0'),
            (raw[:20] + b'\x01' + raw[21:], 20, 'NUL'),
            (raw[:16] + b'\xff' + raw[17:], 16, 'UTF-8')):
        with pytest.raises(CdrError) as info:
            decode_pose_stamped(bad)
        assert info.value.code == 'malformed_message', info.value
        assert info.value.offset == offset and words in info.value.reason, info.value
    traj = bytearray(encode_multidof_trajectory(0, 'base', ['p'], np.ones((2, 19)),
                                                [0, 1], [0, 0]))
    # header 4, stamp 8, 'base' 4 + 5 + 3 padding, joint_names count 4, 'p' 4 + 2 + 2
    at = 4 + 8 + (4 + 5 + 3) + 4 + (4 + 2 + 2)
    assert traj[at:at + 4] == b'\x02\x00\x00\x00'
    traj[at:at + 4] = b'\xff\xff\xff\x0f'
    with pytest.raises(CdrError) as info:
        decode_multidof_trajectory(bytes(traj), 'p')
    assert info.value.code == 'malformed_message' and 'points' in info.value.reason
    assert info.value.offset == at


@settings(max_examples=300, deadline=None)
@given(body=st.binary(max_size=400), head=st.sampled_from(
    [b'', b'\x00\x01\x00\x00', b'\x00\x00\x00\x00', b'\x00\x01', b'\x00\x07\x00\x00']))
def test_random_bytes_raise_only_cdr_errors(body: bytes, head: bytes) -> None:
    data = head + body
    for decode in (decode_pose_stamped, decode_twist_stamped, decode_accel_stamped,
                   decode_wrench_stamped, lambda d: decode_multidof_trajectory(d, 'p')):
        try:
            decode(data)
        except CdrError as exc:
            _check_error(exc, len(data))


@settings(max_examples=200, deadline=None)
@given(case=st.integers(0, len(_samples()) - 1), data=st.data())
def test_mutated_messages_raise_only_cdr_errors(case: int, data: Any) -> None:
    decode, raw = _samples()[case]
    buf = bytearray(raw)
    for _ in range(data.draw(st.integers(1, 6))):
        buf[data.draw(st.integers(0, len(buf) - 1))] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        buf[0:2] = b'\x00\x00'  # now big-endian garbage, for rosbags
    cut = data.draw(st.integers(0, len(buf)))
    try:
        decode(bytes(buf[:cut]))
    except CdrError as exc:
        _check_error(exc, cut)


def test_big_endian_without_rosbags(monkeypatch: Any) -> None:
    raw = serialize(stamped_message('twist', 5, 'base', range(6)),
                    'geometry_msgs/msg/TwistStamped', little_endian=False)
    monkeypatch.setattr(cdr_decoding, '_TYPESTORE', [])
    monkeypatch.setitem(sys.modules, 'rosbags.typesys', None)
    with pytest.raises(CdrError) as info:
        decode_twist_stamped(raw)
    assert info.value.code == 'malformed_message' and 'rosbags' in info.value.reason
    # little-endian does not need it
    assert decode_twist_stamped(encode_twist_stamped(5, 'base', range(6))).values[5] == 5.0


def test_module_imports_neither_rclpy_nor_rosbags() -> None:
    code = ('import sys, pm5dyn_ros.codec.cdr as c; '
            'c.decode_pose_stamped(c.encode_pose_stamped(0, "b", range(7))); '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosbags")]; '
            'assert not bad, bad')
    subprocess.run([sys.executable, '-c', code], check=True)


def test_public_api() -> None:
    for name in cdr.__all__:
        assert hasattr(cdr, name), name
    assert issubclass(CdrError, ValueError)
    from pm5dyn_ros.core.errors import Pm5dynError
    assert issubclass(CdrError, Pm5dynError)
