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
The desired_trajectory input's edge cases: times, readers, wrenches.

Unnormalised input durations (normalised outputs), partial output, rclpy-like keyword-only
classes in the builder, a one-point message against the same point in a chunk, the
one-wrench lookup of a trajectory's points, and the batch rules when some points are
refused before computing.
"""

import dataclasses
import math

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.builders import OutputBuilder, task_trajectory_message, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.objects import trajectory_rows
from pm5dyn_ros.codec.stamps import stamp_to_ns
from pm5dyn_ros.core import default_model, inverse_dynamics, WrenchFrame
from pm5dyn_ros.pipeline import MessageAdapter, MessageError, PipelineConfig
from pm5dyn_ros.pipeline.rules import checked_trajectory, STAND_IN_ROW
from pm5dyn_ros.pipeline.wrench import AppliedWrench, WrenchTracker
import pytest
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = MessageTypes.from_rosbags(TYPESTORE)
MODEL = default_model()
NS = 1_000_000_000
STAMP = 7 * NS + 55


def _chunk(times, stamp=STAMP):
    x, xd, xdd = paper.circle_trajectory(np.asarray(times))
    tfs = np.round(np.asarray(times) * NS).astype(np.int64) + 1000
    return task_trajectory_message(TYPES, MODEL, stamp, 'base', 'platform', tfs, x, xd,
                                   xdd), tfs


def _times_of(points):
    return [stamp_to_ns(p.time_from_start) for p in points]


# ----------------------------------------------------------------------- times

@pytest.mark.parametrize('n', [1, 4])
def test_unnormalised_input_durations_are_rebuilt_normalised(n):
    msg, tfs = _chunk(0.2 + np.arange(n) / 1000.0)
    for point in msg.points:  # the same time, written as sec - 1 and nanosec + 1e9
        d = point.time_from_start
        point.time_from_start = TYPES.Duration(sec=d.sec - 1, nanosec=d.nanosec + NS)
    out = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert out.rejections == ()
    for m in (out.outputs.joint_trajectory, out.outputs.constraint_torque_trajectory):
        for point in m.points:
            assert 0 <= point.time_from_start.nanosec < NS
        assert _times_of(m.points) == tfs.tolist()
    assert out.point_times_ns == tuple((tfs + STAMP).tolist())


def test_partial_output_keeps_the_times_of_the_published_points():
    msg, tfs = _chunk(0.3 + np.arange(6) / 1000.0)
    msg.points[2].velocities[0].linear.x = math.nan
    msg.points[4].transforms[0].rotation.w = 0.0
    msg.points[4].transforms[0].rotation.x = 0.0
    msg.points[4].transforms[0].rotation.y = 0.0
    msg.points[4].transforms[0].rotation.z = 0.0
    proc = MessageAdapter(MODEL, PipelineConfig(trajectory_partial_output=True), TYPES)
    out = proc.add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(2, 'invalid_input'),
                                                           (4, 'zero_quaternion')]
    good = [0, 1, 3, 5]
    assert out.published == tuple(good)
    for m in (out.outputs.joint_trajectory, out.outputs.constraint_torque_trajectory):
        assert _times_of(m.points) == tfs[good].tolist()
    full = MessageAdapter(MODEL, types=TYPES).add_trajectory(_chunk(
        0.3 + np.arange(6) / 1000.0)[0])
    for k, i in enumerate(good):
        np.testing.assert_array_equal(out.outputs.joint_trajectory.points[k].effort,
                                      full.outputs.joint_trajectory.points[i].effort)
    assert proc.stats().trajectories_partial == 1 and proc.stats().computed == 4


def test_builder_takes_a_one_sample_result():
    builder = OutputBuilder(TYPES, ['a', 'b', 'c', 'd', 'e'], 'base')
    x, xd, xdd = paper.circle_trajectory(np.array([0.1]))
    one = inverse_dynamics(MODEL, x[0], xd[0], xdd[0])
    single = builder.trajectory(STAMP, one, [2 * NS + 3])
    assert _times_of(single.joint_trajectory.points) == [2 * NS + 3]
    np.testing.assert_array_equal(single.joint_trajectory.points[0].effort, one.f)
    assert single.constraint_torque_trajectory.points[0].effort[0] == one.tau_c


class _KeywordPoint:
    """A JointTrajectoryPoint class that, like rclpy's, takes keyword arguments only."""

    def __init__(self, **kwargs):
        self.__dict__.update(kwargs)


def test_keyword_only_point_classes_get_the_same_points():
    kw_types = dataclasses.replace(TYPES, JointTrajectoryPoint=_KeywordPoint)
    msg, tfs = _chunk(0.4 + np.arange(5) / 1000.0)
    fast = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    slow = MessageAdapter(MODEL, types=kw_types).add_trajectory(msg)
    for name in ('joint_trajectory', 'constraint_torque_trajectory'):
        a, b = getattr(fast.outputs, name).points, getattr(slow.outputs, name).points
        assert len(a) == len(b) == 5 and all(isinstance(p, _KeywordPoint) for p in b)
        for p, q in zip(a, b):
            for field in ('positions', 'velocities', 'accelerations', 'effort'):
                np.testing.assert_array_equal(getattr(p, field), getattr(q, field))
            assert stamp_to_ns(p.time_from_start) == stamp_to_ns(q.time_from_start)


# ----------------------------------------------------------------------- readers

@pytest.mark.parametrize('short', [[0], [3], [1, 4]])
def test_points_without_the_joint_leave_the_other_rows_as_read(short):
    msg, tfs = _chunk(0.6 + np.arange(5) / 1000.0)
    whole, _ = checked_trajectory(trajectory_rows(msg, 'platform'), 1e-3)
    for i in short:
        msg.points[i].accelerations = []
    decoded = trajectory_rows(msg, 'platform')
    rows, errors = checked_trajectory(decoded, 1e-3)
    assert [(i, e.field) for i, e in errors] == [
        (i, f'desired_trajectory.points[{i}].accelerations') for i in short]
    good = [i for i in range(5) if i not in short]
    np.testing.assert_array_equal(rows[good], whole[good])
    np.testing.assert_array_equal(rows[short], np.tile(STAND_IN_ROW, (len(short), 1)))
    np.testing.assert_array_equal(decoded.time_from_start_ns, tfs)


def _one_point():
    msg, _ = _chunk([0.25])
    return msg


def _points(msg, copies):
    """Return the message with its one point repeated ``copies`` times, decoded."""
    msg.points = msg.points * copies
    return trajectory_rows(msg, 'platform')


def _one(msg):
    """Return the checked row of a one-point message, or raise its point's error."""
    rows, errors = checked_trajectory(trajectory_rows(msg, 'platform'), 1e-3)
    if errors:
        raise errors[0][1]
    return tuple(rows[0].tolist())


def test_one_point_equals_the_same_point_in_a_chunk():
    msg = _one_point()
    v = _one(msg)
    rows, errors = checked_trajectory(_points(msg, 2), 1e-3)
    assert [e.code for _, e in errors] == ['time_not_increasing']  # the same point twice
    assert v == tuple(rows[0]) == tuple(rows[1])
    msg = _one_point()
    q = msg.points[0].transforms[0].rotation
    q.x, q.y, q.z, q.w = q.x * 1.0005, q.y * 1.0005, q.z * 1.0005, q.w * 1.0005
    v = _one(msg)
    assert math.sqrt(sum(c * c for c in v[3:7])) == pytest.approx(1.0, abs=1e-15)


def test_one_point_accepts_finite_numbers_whose_sum_overflows():
    msg = _one_point()
    msg.points[0].velocities[0].linear.x = 1e308
    msg.points[0].velocities[0].linear.y = 1e308
    v = _one(msg)
    assert v[7:9] == (1e308, 1e308)


@pytest.mark.parametrize('edit,field,code', [
    (('accelerations', 'angular', 'z', math.inf),
     'desired_trajectory.points[0].accelerations[0].angular.z', 'invalid_input'),
    (('transforms', 'translation', 'y', math.nan),
     'desired_trajectory.points[0].transforms[0].translation.y', 'invalid_input'),
    (('transforms', 'rotation', 'w', 3.0),
     'desired_trajectory.points[0].transforms[0].rotation', 'unnormalized_quaternion'),
])
def test_one_point_names_the_bad_field(edit, field, code):
    msg = _one_point()
    group, part, axis, value = edit
    setattr(getattr(getattr(msg.points[0], group)[0], part), axis, value)
    with pytest.raises(MessageError) as info:
        _one(msg)
    assert info.value.field == field and info.value.code == code
    _, errors = checked_trajectory(_points(msg, 4), 1e-3)
    assert [str(e) for _, e in errors] == [str(info.value).replace('points[0]', f'points[{k}]')
                                           for k in range(4)]


def test_one_point_names_a_missing_entry():
    msg = _one_point()
    msg.points[0].accelerations = []
    with pytest.raises(MessageError) as info:
        _one(msg)
    assert info.value.field == 'desired_trajectory.points[0].accelerations'


def test_one_point_rejection_keeps_nan_state_and_counts():
    msg, tfs = _chunk([0.25])
    msg.points[0].velocities[0].angular.x = math.nan
    proc = MessageAdapter(MODEL, types=TYPES)
    out = proc.add_trajectory(msg)
    assert out.outputs is None and out.published == ()
    assert [(r.index, r.code) for r in out.rejections] == [(0, 'invalid_input')]
    assert 'points[0].velocities[0].angular.x = nan' in out.rejections[0].message
    assert out.x.shape == (1, 5) and np.isnan(out.x).all()
    assert out.point_times_ns == (int(tfs[0]) + STAMP,)
    stats = proc.stats()
    assert stats.trajectories_rejected == 1 and stats.rejected == {'invalid_input': 1}


def test_chunk_task_states_equal_one_point_task_states():
    msg, tfs = _chunk(0.5 + np.arange(4) / 1000.0)
    chunk = MessageAdapter(MODEL, types=TYPES).add_trajectory(msg)
    assert chunk.x.shape == (4, 5)
    for k in range(4):
        one, _ = _chunk([0.5 + k / 1000.0])
        out = MessageAdapter(MODEL, types=TYPES).add_trajectory(one)
        np.testing.assert_allclose(chunk.x[k], out.x[0], rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------- wrenches

@pytest.mark.parametrize('frame', ['platform', 'base'])
def test_one_wrench_for_every_point(frame):
    tracker = WrenchTracker(timeout_ns=10**8)
    tracker.add(STAMP - 10, AppliedWrench(WrenchFrame(frame), (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)))
    times = STAMP + np.arange(5, dtype=np.int64) * 1000
    w = tracker.take_times(times)
    np.testing.assert_array_equal(w.force, np.tile([1.0, 2.0, 3.0], (5, 1)))
    np.testing.assert_array_equal(w.moment, np.tile([4.0, 5.0, 6.0], (5, 1)))
    assert w.in_platform.tolist() == [frame == 'platform'] * 5
    assert not w.expired.any() and not w.wrench_stamp_ns.any()
    np.testing.assert_array_equal(w.age_ns, times - (STAMP - 10))
    w.force[0, 0] = 9.0  # writable, not shared between points
    assert w.force[1, 0] == 1.0


def test_expired_wrench_not_counted_for_refused_points():
    msg, tfs = _chunk(np.array([0.0, 0.2, 0.3, 0.4]))
    msg.points[2].transforms[0].translation.x = math.nan
    proc = MessageAdapter(MODEL, PipelineConfig(trajectory_partial_output=True), TYPES)
    proc.add_wrench(wrench_message(TYPES, STAMP, 'platform', (1.0, 0.0, 0.0),
                                   (0.0, 0.0, 0.0)))
    out = proc.add_trajectory(msg)
    assert [(r.index, r.code) for r in out.rejections] == [(2, 'invalid_input')]
    assert [w.code for w in out.notices] == ['wrench_expired']
    assert proc.stats().wrench_expired == 2  # points 1 and 3; point 2 was refused
    assert out.published == (0, 1, 3)
