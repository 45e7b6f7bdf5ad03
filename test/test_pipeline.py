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
The message-to-force pipeline on real rosbags Jazzy messages.

Outputs, rejections, the yaw rule, the external wrench, parameter validation and the
diagnostics.
"""

import math

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.builders import (
    diagnostic_array, motion_messages, task_messages, wrench_message,
)
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.stamps import stamp_to_ns
from pm5dyn_ros.core import (
    default_model, inverse_dynamics, inverse_dynamics_batch, model_from_parameters, ModelError,
)
from pm5dyn_ros.core import kernel, WrenchFrame
from pm5dyn_ros.core.kinematics import platform_motion, quaternion_from_matrix
from pm5dyn_ros.pipeline import (
    apply_parameter_changes, ConfigError, lane, MessageAdapter, NODE_PARAMETERS,
    PipelineConfig,
)
from pm5dyn_ros.pipeline.diagnostics import DiagnosticsReporter, ERROR, OK, WARN
import pytest
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = MessageTypes.from_rosbags(TYPESTORE)
MODEL = default_model()
NS = 1_000_000_000


def _feed(proc, msgs):
    """Feed pose, twist, accel; return the outcome of the completed sample."""
    pose, twist, accel = msgs
    assert proc.add_pose(pose) is None
    assert proc.add_twist(twist) is None
    return proc.add_accel(accel)


def _paper_msgs(t, model=MODEL):
    x, xd, xdd = paper.circle_trajectory(np.array([t]))
    return task_messages(TYPES, model, int(round(t * NS)), 'base', x[0], xd[0], xdd[0])


def _state_msgs(x, xd=(0.0,) * 5, xdd=(0.0,) * 5, stamp=NS, model=MODEL):
    return task_messages(TYPES, model, stamp, 'base', x, xd, xdd)


@pytest.mark.parametrize('case', ['a', 'b', 'c'])
def test_paper_trajectory_outputs_equal_core(case):
    times = paper.sample_times(20.0)
    x, xd, xdd = paper.circle_trajectory(times)
    load = paper.LOAD_CASES[case]
    n = len(times)
    ref = inverse_dynamics_batch(MODEL, x, xd, xdd, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)), WrenchFrame.PLATFORM)
    proc = MessageAdapter(MODEL, PipelineConfig(publish_joint_trajectory=True), TYPES)
    for i, t in enumerate(times):
        stamp = int(round(t * NS))
        assert proc.add_wrench(wrench_message(TYPES, stamp, 'platform', load.force,
                                              load.moment)) is None
        out = _feed(proc, task_messages(TYPES, MODEL, stamp, 'base', x[i], xd[i], xdd[i]))
        assert out.rejection is None and out.notices == ()
        o = out.outputs
        np.testing.assert_allclose(o.forces.data, ref.f[i], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(o.joint_state.position, ref.l[i], rtol=1e-12)
        np.testing.assert_allclose(o.joint_state.velocity, ref.ld[i], atol=1e-12)
        np.testing.assert_allclose(o.joint_state.effort, ref.f[i], rtol=1e-9, atol=1e-9)
        v = o.constraint_torque.vector
        np.testing.assert_allclose([v.x, v.y, v.z], ref.tau_c_vec[i], atol=1e-9)
        assert o.constraint_torque_scalar.data == pytest.approx(ref.tau_c[i], abs=1e-9)
        assert stamp_to_ns(o.joint_state.header.stamp) == stamp
        assert stamp_to_ns(o.constraint_torque.header.stamp) == stamp
        point = o.joint_trajectory.points[0]
        np.testing.assert_allclose(point.accelerations, ref.ldd[i], atol=1e-9)
    assert proc.stats().computed == n


def test_worked_example_pi_over_4_case_b():
    """Spec section 7 (case b, t = pi/4), through messages end to end."""
    proc = MessageAdapter(MODEL, types=TYPES)
    load = paper.LOAD_CASES['b']
    stamp = int(round(math.pi / 4 * NS))
    proc.add_wrench(wrench_message(TYPES, stamp, 'platform', load.force, load.moment))
    out = _feed(proc, _paper_msgs(math.pi / 4))
    np.testing.assert_allclose(out.outputs.forces.data,
                               [795.5210, 543.2958, 237.2573, 1364.6425, -1161.5819],
                               atol=1e-4)
    assert out.outputs.constraint_torque_scalar.data == pytest.approx(76.6073, abs=1e-4)


def test_base_frame_wrench_equals_platform_frame_wrench():
    t = 0.7
    msgs = _paper_msgs(t)
    motion = platform_motion(MODEL, *(a[0] for a in paper.circle_trajectory(np.array([t]))))
    rot, p = np.array(motion.rot), np.array(motion.p)
    load = paper.LOAD_CASES['b']
    f_a = rot @ np.array(load.force)
    m_a = rot @ np.array(load.moment) + np.cross(p, f_a)  # moment about O_A
    stamp = stamp_to_ns(msgs[0].header.stamp)
    results = []
    for frame, force, moment in (('platform', load.force, load.moment), ('base', f_a, m_a)):
        proc = MessageAdapter(MODEL, types=TYPES)
        proc.add_wrench(wrench_message(TYPES, stamp, frame, tuple(force), tuple(moment)))
        results.append(_feed(proc, msgs).outputs.forces.data)
    np.testing.assert_allclose(results[0], results[1], rtol=1e-9, atol=1e-7)


def test_mixed_stamps_are_not_computed_and_incomplete_counted():
    proc = MessageAdapter(MODEL, types=TYPES)
    a, b = _paper_msgs(0.1), _paper_msgs(0.2)
    assert proc.add_pose(a[0]) is None
    assert proc.add_twist(b[1]) is None
    assert proc.add_accel(a[2]) is None
    assert proc.add_pose(b[0]) is None
    out = proc.add_accel(b[2])
    assert out is not None and out.stamp_ns == stamp_to_ns(b[0].header.stamp)
    stats = proc.stats()
    assert stats.computed == 1 and stats.dropped_incomplete == 1
    assert proc.flush() == 0


# ----------------------------------------------------------------------- rejections

def _reject(proc, msgs, code, *needles):
    out = _feed(proc, msgs)
    assert out.outputs is None, 'a rejected sample must not produce outputs'
    assert out.rejection is not None and out.rejection.code == code, out.rejection
    for needle in needles:
        assert needle in out.rejection.message, out.rejection.message
    assert proc.stats().rejected[code] >= 1
    return out


@pytest.mark.parametrize('topic,path', [
    ('desired_pose', ('pose', 'position', 'y')),
    ('desired_twist', ('twist', 'linear', 'z')),
    ('desired_twist', ('twist', 'angular', 'x')),
    ('desired_accel', ('accel', 'linear', 'x')),
    ('desired_accel', ('accel', 'angular', 'y')),
])
@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_non_finite_rejected_naming_field(topic, path, bad):
    msgs = _paper_msgs(0.3)
    index = ('desired_pose', 'desired_twist', 'desired_accel').index(topic)
    obj = msgs[index]
    for name in path[:-1]:
        obj = getattr(obj, name)
    setattr(obj, path[-1], bad)
    _reject(MessageAdapter(MODEL, types=TYPES), msgs, 'invalid_input',
            f'{topic}.{".".join(path)}', repr(bad))


def test_zero_quaternion_rejected():
    pose, twist, accel = _paper_msgs(0.3)
    q = pose.pose.orientation
    q.x = q.y = q.z = q.w = 0.0
    _reject(MessageAdapter(MODEL, types=TYPES), (pose, twist, accel), 'zero_quaternion',
            'desired_pose.pose.orientation')


def test_unnormalized_quaternion_normalized_within_tolerance_else_rejected():
    msgs = _paper_msgs(0.3)
    ref = _feed(MessageAdapter(MODEL, types=TYPES), msgs).outputs.forces.data
    msgs[0].pose.orientation.w = 1.0005
    out = _feed(MessageAdapter(MODEL, types=TYPES), msgs)
    np.testing.assert_allclose(out.outputs.forces.data, ref, rtol=1e-12)
    msgs[0].pose.orientation.w = 1.01
    _reject(MessageAdapter(MODEL, types=TYPES), msgs, 'unnormalized_quaternion',
            'desired_pose.pose.orientation', '1.01')
    proc = MessageAdapter(MODEL, PipelineConfig(quaternion_tolerance=0.02), TYPES)
    assert _feed(proc, msgs).outputs is not None


@pytest.mark.parametrize('index,topic', [(0, 'desired_pose'), (1, 'desired_twist'),
                                         (2, 'desired_accel')])
def test_unknown_frame_id_rejected(index, topic):
    msgs = _paper_msgs(0.3)
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([0.3])))
    stamp = stamp_to_ns(msgs[0].header.stamp)
    odd = task_messages(TYPES, MODEL, stamp, 'world', x, xd, xdd)
    msgs = tuple(odd[i] if i == index else msgs[i] for i in range(3))
    _reject(MessageAdapter(MODEL, types=TYPES), msgs, 'unknown_frame_id',
            f'{topic}.header.frame_id', "'world'")


def test_stroke_limit_rejected_naming_leg():
    out = _reject(MessageAdapter(MODEL, types=TYPES), _state_msgs((0.0, 0.0, 1.4, 0, 0)),
                  'stroke_limit', 'desired_pose x = (0, 0, 1.4, 0, 0)', 'leg 2')
    assert out.result is not None and not out.result.valid


def test_near_singular_rejected_with_condition_number():
    model = model_from_parameters({'model.geometry.max_condition_number': 33.0})
    msgs = _state_msgs((0.3, 0.0, 0.98, 0.0, 0.0), model=model)
    _reject(MessageAdapter(model, types=TYPES), msgs, 'singular', 'condition number',
            '> 33')
    stats = MessageAdapter(model, types=TYPES).stats()
    assert math.isnan(stats.last_condition_number)


def test_constraint_unsolvable_rejected():
    model = model_from_parameters({'model.geometry.stroke_min': [0.1] * 5,
                                   'model.geometry.stroke_max': [5.0] * 5})
    # UPU leg along its base outer axis u1: the base U joint is at gimbal lock.
    msgs = motion_messages(TYPES, NS, 'base', (1.5, 0.0, 1e-9), (0.0, 0.0, 0.0, 1.0),
                           (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    _reject(MessageAdapter(model, types=TYPES), msgs, 'constraint_unsolvable', 'UPU')


def test_euler_singularity_rejected():
    s = math.sqrt(0.5)
    msgs = motion_messages(TYPES, NS, 'base', (0.0, 0.0, 0.98), (0.0, s, 0.0, s),
                           (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    _reject(MessageAdapter(MODEL, types=TYPES), msgs, 'euler_singularity', '90 deg')


def test_rejection_does_not_block_next_sample():
    proc = MessageAdapter(MODEL, types=TYPES)
    _reject(proc, _state_msgs((0.0, 0.0, 1.4, 0, 0), stamp=NS), 'stroke_limit')
    assert _feed(proc, _paper_msgs(2.0)).outputs is not None
    assert proc.stats().computed == 1


# ----------------------------------------------------------------------- yaw rule

def _yawed_msgs(d_gamma=0.0, d_rate=0.0):
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([0.4])))
    m = platform_motion(MODEL, x, xd, xdd)
    g = m.gamma + d_gamma
    rot_z = np.array([[math.cos(d_gamma), -math.sin(d_gamma), 0.0],
                      [math.sin(d_gamma), math.cos(d_gamma), 0.0], [0.0, 0.0, 1.0]])
    q = quaternion_from_matrix(np.array(m.rot) @ rot_z)
    e3 = np.array(m.rot)[:, 2]
    omega = tuple(np.array(m.omega) + d_rate * e3)
    assert g == pytest.approx(d_gamma)
    return motion_messages(TYPES, NS, 'base', m.p, q, m.vel, omega, m.acc, m.omega_d)


def test_yaw_within_tolerance_silent():
    out = _feed(MessageAdapter(MODEL, types=TYPES), _yawed_msgs(5e-4, 5e-4))
    assert out.outputs is not None and out.notices == ()


@pytest.mark.parametrize('d_gamma,d_rate', [(0.05, 0.0), (0.0, 0.05)])
def test_yaw_disagreement_warns_and_uses_constraint(d_gamma, d_rate):
    ref = _feed(MessageAdapter(MODEL, types=TYPES), _yawed_msgs()).outputs.forces.data
    proc = MessageAdapter(MODEL, types=TYPES)
    out = _feed(proc, _yawed_msgs(d_gamma, d_rate))
    assert out.rejection is None and [w.code for w in out.notices] == ['yaw_disagreement']
    assert 'UPU constraint' in out.notices[0].message
    assert out.result.gamma == pytest.approx(0.0, abs=1e-12)
    if d_gamma == 0.0:  # same alpha, beta and rates: the same forces
        np.testing.assert_allclose(out.outputs.forces.data, ref, rtol=1e-9)
    assert proc.stats().yaw_warnings == 1


def test_yaw_disagreement_rejected_when_strict():
    proc = MessageAdapter(MODEL, PipelineConfig(strict_yaw=True), TYPES)
    _reject(proc, _yawed_msgs(0.05), 'yaw_disagreement', 'desired_pose.pose.orientation yaw',
            'strict_yaw')


# ----------------------------------------------------------------------- external wrench

def test_wrench_applies_until_timeout_then_zero_with_warning():
    load = paper.LOAD_CASES['b']
    proc = MessageAdapter(MODEL, PipelineConfig(wrench_timeout=0.1), TYPES)
    proc.add_wrench(wrench_message(TYPES, 0, 'platform', load.force, load.moment))
    t_fresh, t_stale = 0.1, 0.25
    fresh = _feed(proc, _paper_msgs(t_fresh))
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([t_fresh])))
    ref = inverse_dynamics(MODEL, x, xd, xdd, load.force, load.moment)
    np.testing.assert_allclose(fresh.outputs.forces.data, ref.f, rtol=1e-9)
    stale = _feed(proc, _paper_msgs(t_stale))
    assert [w.code for w in stale.notices] == ['wrench_expired']
    assert 'wrench_timeout 0.1 s' in stale.notices[0].message
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([t_stale])))
    np.testing.assert_allclose(stale.outputs.forces.data,
                               inverse_dynamics(MODEL, x, xd, xdd).f, rtol=1e-9)
    assert proc.stats().wrench_expired == 1


def test_wrench_stamped_after_sample_not_applied():
    load = paper.LOAD_CASES['c']
    proc = MessageAdapter(MODEL, types=TYPES)
    proc.add_wrench(wrench_message(TYPES, int(0.5 * NS), 'platform', load.force,
                                   load.moment))
    out = _feed(proc, _paper_msgs(0.4))
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([0.4])))
    np.testing.assert_allclose(out.outputs.forces.data, inverse_dynamics(MODEL, x, xd, xdd).f,
                               rtol=1e-9)
    assert out.notices == ()


def test_bad_wrench_rejected_and_not_applied():
    proc = MessageAdapter(MODEL, types=TYPES)
    rej = proc.add_wrench(wrench_message(TYPES, 0, 'tool', (1.0, 0.0, 0.0), (0.0,) * 3))
    assert rej.code == 'unknown_frame_id' and "'tool'" in rej.message
    msg = wrench_message(TYPES, 0, 'platform', (math.nan, 0.0, 0.0), (0.0,) * 3)
    rej = proc.add_wrench(msg)
    assert rej.code == 'invalid_input' and 'external_wrench.wrench.force.x' in rej.message
    out = _feed(proc, _paper_msgs(0.05))
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([0.05])))
    np.testing.assert_allclose(out.outputs.forces.data, inverse_dynamics(MODEL, x, xd, xdd).f,
                               rtol=1e-9)
    assert proc.stats().wrench_rejected == {'unknown_frame_id': 1, 'invalid_input': 1}


# ----------------------------------------------------------------------- parameters

def test_parameter_change_revalidates_model():
    config = PipelineConfig()
    model, cfg = apply_parameter_changes(MODEL, config, {'model.platform.mass': 120.0})
    assert model.platform.mass == 120.0 and cfg is config
    assert model.ups_piston.mass == MODEL.ups_piston.mass
    proc = MessageAdapter(MODEL, types=TYPES)
    before = _feed(proc, _paper_msgs(0.2)).outputs.forces.data
    proc.reconfigure(model, proc.config)
    after = _feed(proc, _paper_msgs(0.3)).outputs.forces.data
    x, xd, xdd = (a[0] for a in paper.circle_trajectory(np.array([0.3])))
    np.testing.assert_allclose(after, inverse_dynamics(model, x, xd, xdd).f, rtol=1e-9)
    assert not np.allclose(before, after)


@pytest.mark.parametrize('changes,parameter', [
    ({'model.platform.mass': -1.0}, 'model.platform.mass'),
    ({'model.ups_cylinder.inertia': [1.0, 2.0, 0.03, 0, 0, 0]}, 'model.ups_cylinder.inertia'),
    ({'model.geometry.stroke_max': [0.95] * 5}, 'model.geometry.home_pose'),
    ({'model.nonsense': 1.0}, 'model.nonsense'),
])
def test_invalid_model_change_refused_with_reason(changes, parameter):
    with pytest.raises(ModelError) as err:
        apply_parameter_changes(MODEL, PipelineConfig(), changes)
    assert err.value.parameter == parameter and err.value.reason


@pytest.mark.parametrize('changes,parameter', [
    ({'yaw_tolerance': -1.0}, 'yaw_tolerance'),
    ({'wrench_timeout': math.inf}, 'wrench_timeout'),
    ({'quaternion_tolerance': 1.5}, 'quaternion_tolerance'),
    ({'joint_names': ['a', 'b', 'c', 'd']}, 'joint_names'),
    ({'joint_names': ['a', 'a', 'c', 'd', 'e']}, 'joint_names'),
    ({'platform_frame': 'base'}, 'platform_frame'),
    ({'base_frame': ''}, 'base_frame'),
    ({'queue_size': 0}, 'queue_size'),
    ({'no_such_parameter': 1}, 'no_such_parameter'),
])
def test_invalid_config_change_refused(changes, parameter):
    with pytest.raises(ConfigError) as err:
        apply_parameter_changes(MODEL, PipelineConfig(), changes)
    assert err.value.parameter == parameter


def test_config_change_applies():
    proc = MessageAdapter(MODEL, types=TYPES)
    _, cfg = apply_parameter_changes(MODEL, proc.config, {'strict_yaw': True,
                                                          'queue_size': 3})
    proc.reconfigure(proc.model, cfg)
    _reject(proc, _yawed_msgs(0.05), 'yaw_disagreement')


def test_parameter_table_covers_every_field():
    assert list(NODE_PARAMETERS) == list(PipelineConfig.__dataclass_fields__)
    defaults = PipelineConfig()
    for name, spec in NODE_PARAMETERS.items():
        assert getattr(defaults, name) == spec.default, name


# ----------------------------------------------------------------------- diagnostics

def test_diagnostics_levels_and_content():
    proc = MessageAdapter(MODEL, types=TYPES)
    reporter = DiagnosticsReporter()
    rep = reporter.report(proc.stats())
    assert rep.level == OK and rep.message.startswith('idle')
    values = dict(rep.values)
    assert values['compute_time_p99_us'] == 'n/a'

    for t in (0.1, 0.2, 0.3):
        _feed(proc, _paper_msgs(t))
    rep = reporter.report(proc.stats())
    values = dict(rep.values)
    assert rep.level == OK and rep.message == '3 samples computed'
    assert values['samples_computed'] == '3'
    assert values['dynamics_implementation'] == kernel.backend()
    assert values['fast_lane'] == ('on' if lane.available() else 'off')
    assert float(values['compute_time_p50_us']) > 0.0
    assert float(values['compute_time_p99_us']) >= float(values['compute_time_p50_us'])
    assert float(values['last_condition_number']) > 1.0
    assert float(values['last_min_stroke_margin_m']) > 0.0
    assert values['last_min_stroke_margin_leg'] in {'1', '2', '3', '4', '5'}

    proc.add_pose(_paper_msgs(0.4)[0])  # never completed
    _feed(proc, _paper_msgs(0.5))
    rep = reporter.report(proc.stats())
    assert rep.level == WARN and '1 dropped (incomplete)' in rep.message

    _feed(proc, _state_msgs((0.0, 0.0, 1.4, 0, 0), stamp=NS))
    rep = reporter.report(proc.stats())
    values = dict(rep.values)
    assert rep.level == ERROR and '1 samples rejected' in rep.message
    assert values['rejected.stroke_limit'] == '1' and values['samples_rejected'] == '1'
    assert 'leg' in values['last_rejection']
    assert reporter.report(proc.stats()).level == OK  # nothing new since

    msg = diagnostic_array(TYPES, 0, rep.level, 'pm5dyn_ros: dynamics', rep.message,
                           'pm5dyn', rep.values)
    raw = TYPESTORE.serialize_cdr(msg, msg.__msgtype__)
    assert TYPESTORE.deserialize_cdr(raw, msg.__msgtype__).status[0].level == ERROR


def test_a_typo_in_a_node_parameter_suggests_the_name() -> None:
    from pm5dyn_ros.pipeline import ConfigError
    with pytest.raises(ConfigError, match="did you mean 'wrench_timeout'"):
        PipelineConfig().updated({'wrench_timeot': 0.2})
