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
The desired_trajectory input (MultiDOFJointTrajectory) on rosbags Jazzy messages.

Conversion, chunk (batch) results against the single-sample path point by point, stamps
and time_from_start, per-point rejection (whole message vs partial output), the wrench
rule per point, diagnostics.
"""

import math

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.builders import (
    task_messages, task_trajectory_message, trajectory_message, wrench_message,
)
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.objects import trajectory_rows
from pm5dyn_ros.codec.stamps import stamp_to_ns
from pm5dyn_ros.codec.values import ACCELERATION, OMEGA, OMEGA_DOT, ORIENTATION, POSITION
from pm5dyn_ros.codec.values import VELOCITY
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.core.kinematics import platform_motion, quaternion_from_matrix
from pm5dyn_ros.pipeline import MessageAdapter, MessageError, PipelineConfig
from pm5dyn_ros.pipeline.diagnostics import DiagnosticsReporter, ERROR
from pm5dyn_ros.pipeline.rules import checked_trajectory
import pytest
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = MessageTypes.from_rosbags(TYPESTORE)
MODEL = default_model()
NS = 1_000_000_000
STAMP = 5 * NS + 123


def _chunk(times, stamp=STAMP, joint='platform', frame='base', model=MODEL):
    """Return (message, time_from_start_ns, x, xd, xdd) of the paper circle at ``times``."""
    x, xd, xdd = paper.circle_trajectory(np.asarray(times))
    tfs = np.round(np.asarray(times) * NS).astype(np.int64) + 1000
    return (task_trajectory_message(TYPES, model, stamp, frame, joint, tfs, x, xd, xdd),
            tfs, x, xd, xdd)


def _single_path(x, xd, xdd, times_ns, wrenches=()):
    """Results of the three-topic (float) path, one sample per point."""
    proc = MessageAdapter(MODEL, types=TYPES)
    out = []
    for i, t in enumerate(times_ns):
        for w in wrenches:
            if w[0] <= t and (i == 0 or w[0] > times_ns[i - 1]):
                proc.add_wrench(wrench_message(TYPES, *w))
        pose, twist, accel = task_messages(TYPES, MODEL, int(t), 'base', x[i], xd[i], xdd[i])
        proc.add_pose(pose)
        proc.add_twist(twist)
        o = proc.add_accel(accel)
        assert o.outputs is not None, o.rejection
        out.append(o.result)
    return out


def _assert_points_equal(traj_outputs, results, rows=None):
    rows = range(len(results)) if rows is None else rows
    points = traj_outputs.joint_trajectory.points
    torques = traj_outputs.constraint_torque_trajectory.points
    assert len(points) == len(torques) == len(rows)
    for point, torque, i in zip(points, torques, rows):
        r = results[i]
        np.testing.assert_allclose(point.positions, r.l, rtol=1e-12)
        np.testing.assert_allclose(point.velocities, r.ld, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(point.accelerations, r.ldd, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(point.effort, r.f, rtol=1e-9, atol=1e-8)
        assert len(torque.effort) == 1 and len(torque.positions) == 0
        assert torque.effort[0] == pytest.approx(r.tau_c, abs=1e-8)


# ----------------------------------------------------------------------- conversion

def test_conversion_reads_the_platform_joint_among_others():
    times = np.array([0.1, 0.2, 0.3])
    msg, tfs, x, xd, xdd = _chunk(times, joint='platform')
    other, *_ = _chunk(times + 1.0, joint='tool')
    msg.joint_names = ['tool', 'platform']
    for p, q in zip(msg.points, other.points):
        p.transforms.insert(0, q.transforms[0])
        p.velocities.insert(0, q.velocities[0])
        p.accelerations.insert(0, q.accelerations[0])
    decoded = trajectory_rows(msg, 'platform')
    rows, errors = checked_trajectory(decoded, 1e-3)
    assert errors == () and len(decoded) == 3 and decoded.joint_index == 1
    np.testing.assert_array_equal(decoded.time_from_start_ns, tfs)
    m = platform_motion(MODEL, list(x.T), list(xd.T), list(xdd.T))
    np.testing.assert_allclose(rows[:, POSITION], np.column_stack(m.p), atol=1e-15)
    np.testing.assert_allclose(rows[:, VELOCITY], np.column_stack(m.vel), atol=1e-15)
    np.testing.assert_allclose(rows[:, OMEGA], np.column_stack(m.omega), atol=1e-15)
    np.testing.assert_allclose(rows[:, ACCELERATION], np.column_stack(m.acc), atol=1e-15)
    np.testing.assert_allclose(rows[:, OMEGA_DOT], np.column_stack(m.omega_d), atol=1e-15)
    rot = np.array(m.rot).transpose(2, 0, 1)
    for k in range(3):
        np.testing.assert_allclose(rows[k, ORIENTATION], quaternion_from_matrix(rot[k]),
                                   atol=1e-15)
    proc = MessageAdapter(MODEL, types=TYPES)
    out = proc.add_trajectory(msg)
    _assert_points_equal(out.outputs, _single_path(x, xd, xdd, tfs + STAMP))


def test_unnormalized_quaternion_normalized_like_three_topics():
    msg, *_ = _chunk([0.1, 0.2])
    q = msg.points[1].transforms[0].rotation
    q.x, q.y, q.z, q.w = q.x * 1.0004, q.y * 1.0004, q.z * 1.0004, q.w * 1.0004
    rows, errors = checked_trajectory(trajectory_rows(msg, 'platform'), 1e-3)
    assert errors == ()
    np.testing.assert_allclose(np.linalg.norm(rows[:, ORIENTATION], axis=1), 1.0, rtol=1e-15)


@pytest.mark.parametrize('code,edit', [
    ('unknown_joint', lambda m: setattr(m, 'joint_names', ['tool'])),
    ('unknown_frame_id', lambda m: setattr(m.header, 'frame_id', 'world')),
    ('empty_trajectory', lambda m: setattr(m, 'points', [])),
])
def test_whole_message_problems_rejected(code, edit):
    msg, *_ = _chunk([0.1, 0.2])
    edit(msg)
    proc = MessageAdapter(MODEL, types=TYPES)
    out = proc.add_trajectory(msg)
    assert out.outputs is None and len(out.rejections) == 1
    assert out.rejections[0].code == code and out.rejections[0].index is None
    stats = proc.stats()
    assert stats.rejected[code] == 1 and stats.trajectories_rejected == 1
    assert stats.computed == 0


# ----------------------------------------------------------------------- chunk == single

@pytest.mark.parametrize('case', ['a', 'b', 'c'])
def test_chunk_equals_single_sample_path_point_by_point(case):
    times = 0.7 + np.arange(64) / 1000.0   # 1 kHz: the wrench stays fresh (timeout 0.1 s)
    msg, tfs, x, xd, xdd = _chunk(times)
    load = paper.LOAD_CASES[case]
    wrenches = [(int(tfs[0]) + STAMP, 'platform', load.force, load.moment)]
    single = _single_path(x, xd, xdd, tfs + STAMP, wrenches)
    proc = MessageAdapter(MODEL, types=TYPES)
    proc.add_wrench(wrench_message(TYPES, *wrenches[0]))
    out = proc.add_trajectory(msg)
    assert out.rejections == () and out.notices == ()
    _assert_points_equal(out.outputs, single)
    assert proc.stats().computed == len(times)
    assert proc.stats().trajectories_computed == 1


def test_one_point_messages_equal_single_sample_path():
    times = paper.sample_times(20.0)[:10]
    x, xd, xdd = paper.circle_trajectory(times)
    stamps = STAMP + np.round(times * NS).astype(np.int64)
    single = _single_path(x, xd, xdd, stamps)
    proc = MessageAdapter(MODEL, types=TYPES)
    for i, stamp in enumerate(stamps):
        # stamp + time_from_start is the point time, split differently each time
        tfs = i * 1000
        msg = task_trajectory_message(TYPES, MODEL, int(stamp) - tfs, 'base', 'platform',
                                      [tfs], x[i:i + 1], xd[i:i + 1], xdd[i:i + 1])
        out = proc.add_trajectory(msg)
        assert out.rejections == ()
        _assert_points_equal(out.outputs, single[i:i + 1])
        assert out.point_times_ns == (int(stamp),)
        for m in (out.outputs.joint_trajectory, out.outputs.constraint_torque_trajectory):
            assert stamp_to_ns(m.header.stamp) == int(stamp) - tfs
            assert stamp_to_ns(m.points[0].time_from_start) == tfs


def test_stamps_time_from_start_and_names_preserved():
    msg, tfs, *_ = _chunk([0.0, 0.25, 0.5, 1.75])
    config = PipelineConfig(joint_names=('a', 'b', 'c', 'd', 'e'), constraint_joint='tc')
    out = MessageAdapter(MODEL, config, TYPES).add_trajectory(msg)
    jt, tt = out.outputs.joint_trajectory, out.outputs.constraint_torque_trajectory
    assert list(jt.joint_names) == ['a', 'b', 'c', 'd', 'e'] and list(tt.joint_names) == ['tc']
    for m in (jt, tt):
        assert stamp_to_ns(m.header.stamp) == STAMP and m.header.frame_id == 'base'
        assert [stamp_to_ns(p.time_from_start) for p in m.points] == tfs.tolist()
    assert out.point_times_ns == tuple((tfs + STAMP).tolist())


# ----------------------------------------------------------------------- rejection

def _nan_point(msg, i):
    msg.points[i].velocities[0].angular.y = math.nan


@pytest.mark.parametrize('partial', [False, True])
def test_bad_points_reject_message_or_are_left_out(partial):
    times = paper.sample_times(20.0)[:8]
    msg, tfs, x, xd, xdd = _chunk(times)
    _nan_point(msg, 3)
    msg.points[5].transforms[0].translation.z = 1.45  # beyond the strokes
    proc = MessageAdapter(MODEL, PipelineConfig(trajectory_partial_output=partial), TYPES)
    out = proc.add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(3, 'invalid_input'),
                                                           (5, 'stroke_limit')]
    assert 'desired_trajectory.points[3].velocities[0].angular.y = nan' in \
        out.rejections[0].message
    assert out.rejections[1].message.startswith('desired_trajectory.points[5] x = ')
    assert 'leg' in out.rejections[1].message
    stats = proc.stats()
    assert stats.rejected == {'invalid_input': 1, 'stroke_limit': 1}
    if partial:
        good = [0, 1, 2, 4, 6, 7]
        assert out.published == tuple(good)
        single = _single_path(x, xd, xdd, tfs + STAMP)
        _assert_points_equal(out.outputs, single, rows=good)
        assert [stamp_to_ns(p.time_from_start) for p in
                out.outputs.joint_trajectory.points] == tfs[good].tolist()
        assert stats.computed == 6 and stats.trajectories_partial == 1
    else:
        assert out.outputs is None and out.published == ()
        assert stats.computed == 0 and stats.trajectories_rejected == 1
        assert stats.trajectory_points_withheld == 6
    report = DiagnosticsReporter().report(stats)
    assert report.level == ERROR
    values = dict(report.values)
    assert values['rejected.stroke_limit'] == '1'
    assert values['trajectories_partial' if partial else 'trajectories_rejected'] == '1'


def test_bad_point_text_equals_one_point_message_text():
    times = [0.1, 0.2, 0.3]
    msg, tfs, x, xd, xdd = _chunk(times)
    _nan_point(msg, 0)
    msg.points[1].transforms[0].rotation.w = 0.0
    msg.points[1].transforms[0].rotation.x = 0.0
    msg.points[1].transforms[0].rotation.y = 0.0
    msg.points[1].transforms[0].rotation.z = 0.0
    chunk_out = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert [r.code for r in chunk_out.rejections] == ['invalid_input', 'zero_quaternion']
    one = task_trajectory_message(TYPES, MODEL, STAMP, 'base', 'platform', tfs[:1], x[:1],
                                  xd[:1], xdd[:1])
    _nan_point(one, 0)
    one_out = MessageAdapter(MODEL, types=TYPES).add_trajectory(one)
    assert one_out.rejections == chunk_out.rejections[:1]


def test_time_from_start_must_increase():
    msg, *_ = _chunk([0.1, 0.2, 0.3])
    msg.points[2].time_from_start = msg.points[1].time_from_start
    out = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(2, 'time_not_increasing')]
    assert out.outputs is None


def test_missing_velocity_rejected():
    msg, *_ = _chunk([0.1, 0.2])
    msg.points[1].velocities = []
    out = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(1, 'invalid_input')]
    assert 'points[1].velocities' in out.rejections[0].message


def test_euler_singularity_and_yaw_rule_per_point():
    s = math.sqrt(0.5)
    n = 3
    pos = np.tile([0.0, 0.0, 0.98], (n, 1))
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    quat[1] = (0.0, s, 0.0, s)                      # beta = 90 deg
    quat[2] = (0.0, 0.0, math.sin(0.05), math.cos(0.05))  # yaw 0.1 rad, constraint: 0
    zeros = np.zeros((n, 3))
    msg = trajectory_message(TYPES, STAMP, 'base', 'platform', [0, 1, 2], pos, quat, zeros,
                             zeros, zeros, zeros)
    out = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(1, 'euler_singularity')]
    assert [w.code for w in out.notices] == ['yaw_disagreement']
    assert 'points[2].transforms[0].rotation yaw' in out.notices[0].message
    strict = MessageAdapter(MODEL, PipelineConfig(strict_yaw=True), TYPES)
    out = strict.add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(1, 'euler_singularity'),
                                                           (2, 'yaw_disagreement')]


# ----------------------------------------------------------------------- wrench per point

def test_wrench_looked_up_per_point_time():
    times = 0.3 + np.arange(20) / 1000.0
    msg, tfs, x, xd, xdd = _chunk(times)
    point_times = tfs + STAMP
    load = paper.LOAD_CASES['b']
    switch = int(point_times[7]) + 1        # second wrench from point 8 on, in {A}
    wrenches = [(int(point_times[0]), 'platform', load.force, load.moment),
                (switch, 'base', (10.0, -20.0, 30.0), (1.0, 2.0, -3.0))]
    proc = MessageAdapter(MODEL, types=TYPES)
    for w in wrenches:
        proc.add_wrench(wrench_message(TYPES, *w))
    out = proc.add_trajectory(msg)
    assert out.rejections == ()
    single = _single_path(x, xd, xdd, point_times, wrenches)
    _assert_points_equal(out.outputs, single)
    # and against the core directly: point 7 with the platform-frame load only
    n = len(times)
    ref = inverse_dynamics_batch(MODEL, x, xd, xdd, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)), WrenchFrame.PLATFORM)
    np.testing.assert_allclose(out.outputs.joint_trajectory.points[7].effort, ref.f[7],
                               rtol=1e-9)
    assert not np.allclose(out.outputs.joint_trajectory.points[8].effort, ref.f[8])


def test_expired_wrench_gives_zero_and_warns_per_point():
    times = np.array([0.0, 0.05, 0.2, 0.3])
    msg, tfs, x, xd, xdd = _chunk(times)
    load = paper.LOAD_CASES['b']
    proc = MessageAdapter(MODEL, types=TYPES)
    proc.add_wrench(wrench_message(TYPES, STAMP, 'platform', load.force, load.moment))
    out = proc.add_trajectory(msg)
    assert [w.code for w in out.notices] == ['wrench_expired']
    assert proc.stats().wrench_expired == 2        # points 2 and 3 (> 0.1 s old)
    zero = inverse_dynamics_batch(MODEL, x, xd, xdd)
    loaded = inverse_dynamics_batch(MODEL, x, xd, xdd, np.tile(load.force, (4, 1)),
                                    np.tile(load.moment, (4, 1)))
    effort = np.array([p.effort for p in out.outputs.joint_trajectory.points])
    np.testing.assert_allclose(effort[:2], loaded.f[:2], rtol=1e-9)
    np.testing.assert_allclose(effort[2:], zero.f[2:], rtol=1e-9)


def test_message_error_is_a_value_error():
    assert issubclass(MessageError, ValueError)
