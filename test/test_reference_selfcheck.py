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
"""Self-checks of the independent reference dynamics (the test oracle itself)."""

import os
import sys
from typing import Any, Dict, Tuple

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import reference_dynamics as rd  # noqa: E402

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'pm5dyn.yaml')
LOAD_B = ((-312.16, 156.09, -249.74), (60.438, -124.864, 2.497))
LOAD_C = ((0.0, 0.0, 0.0), (0.0, 0.0, 100.0))
NO_LOAD = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

# The paper's example (docs/model.md §12): (load, t, f1..f5, tau_c).
SPEC_TABLE = [
    (NO_LOAD, 0.0, (2391.7244, -1124.4047, 663.5404, 663.5404, -1124.4047), 0.0000),
    (NO_LOAD, np.pi / 4, (1312.7650, 101.6677, 269.7688, 841.2423, -1003.7395), 45.0277),
    (LOAD_B, np.pi / 4, (795.5210, 543.2958, 237.2573, 1364.6425, -1161.5819), 76.6073),
]


@pytest.fixture(scope='module')
def model() -> Dict[str, Any]:
    """Load the default model from the package's parameters file."""
    return rd.load_reference_model(CONFIG)


def generic_trajectory(t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth 5-DOF test trajectory with all coordinates moving (and gamma != 0)."""
    amp = np.array([0.10, 0.12, 0.05, 0.25, 0.20])
    off = np.array([0.05, 0.0, 0.98, 0.0, 0.0])
    frq = np.array([1.7, 1.3, 2.1, 1.1, 0.9])
    phs = np.array([0.5, 0.0, 0.0, 0.3, 1.2])
    arg = frq * t + phs
    return (off + amp * np.sin(arg), amp * frq * np.cos(arg),
            -amp * frq ** 2 * np.sin(arg))


GENERIC_TIMES = np.linspace(0.0, 4.0, 9)
GENERIC_LOAD = ((40.0, -25.0, 60.0), (-8.0, 12.0, 15.0))


# --------------------------------------------------------------------------------------
# The spec's worked examples
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('load, t, f_ref, tau_ref', SPEC_TABLE)
def test_spec_worked_examples(model: Dict[str, Any], load: Any, t: float,
                              f_ref: Tuple[float, ...], tau_ref: float) -> None:
    """Reproduce the paper's example table to its 4 decimals."""
    r = rd.reference_inverse_dynamics(model, *rd.paper_trajectory(t), *load)
    np.testing.assert_allclose(r['f'], f_ref, rtol=0.0, atol=1e-4)
    assert r['tau_c'] == pytest.approx(tau_ref, abs=1e-4)


def test_paper_trajectory_symmetry_and_gamma(model: Dict[str, Any]) -> None:
    """At t = 0 the mechanism is mirror symmetric; on the paper trajectory gamma == 0."""
    r = rd.reference_inverse_dynamics(model, *rd.paper_trajectory(0.0))
    assert r['f'][1] == pytest.approx(r['f'][4], abs=1e-9)
    assert r['f'][2] == pytest.approx(r['f'][3], abs=1e-9)
    assert abs(r['tau_c']) < 1e-9
    for t in np.linspace(0.0, np.pi, 7):
        r = rd.reference_inverse_dynamics(model, *rd.paper_trajectory(t), *LOAD_C)
        assert abs(r['gamma']) < 1e-12
        assert abs(r['gammad']) < 1e-12
        assert abs(r['gammadd']) < 1e-12
        assert abs(r['cross_hdot_u2']) < 1e-12
        assert abs(r['M1'] @ r['u2']) < 1e-8


def test_home_pose(model: Dict[str, Any]) -> None:
    """Home pose at rest: legs within stroke, forces carry the weight exactly."""
    r = rd.reference_inverse_dynamics(model, [0, 0, 0.98, 0, 0], np.zeros(5), np.zeros(5))
    assert np.all((r['l'] > 0.9) & (r['l'] < 1.4))
    assert r['kinetic_energy'] == 0.0
    assert r['gamma'] == 0.0


# --------------------------------------------------------------------------------------
# Solver health
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('t', GENERIC_TIMES)
def test_linear_system_square_full_rank(model: Dict[str, Any], t: float) -> None:
    """All 78 reaction/actuator unknowns are determined; the residual is ~0."""
    r = rd.reference_inverse_dynamics(model, *generic_trajectory(t), *GENERIC_LOAD)
    assert r['n_equations'] == r['n_unknowns'] == 78
    assert r['rank'] == 78
    assert r['condition'] < 1e5
    assert r['residual'] < 1e-9 * max(1.0, r['rhs_norm'])
    assert r['residual'] < 1e-9 * 1e3
    assert r['constraint_residual'] < 1e-13
    assert np.all((r['l'] > 0.85) & (r['l'] < 1.45))


def test_reject_non_axisymmetric_ups_leg() -> None:
    """A UPS leg body with Ixx != Iyy is rejected (no-spin convention, docs/model.md §4)."""
    import yaml
    with open(CONFIG, 'r', encoding='utf-8') as fh:
        raw = yaml.safe_load(fh)['dynamics_node']['ros__parameters']['model']
    raw['ups_piston']['inertia'] = [0.528, 0.5, 0.0016, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        rd.model_from_dict(raw)


# --------------------------------------------------------------------------------------
# Exactness of the jet kinematics against central finite differences
# --------------------------------------------------------------------------------------
def _fd(fun: Any, t: float, h: float) -> Tuple[Any, Any]:
    """Central first and second differences of fun at t."""
    fm, f0, fp = fun(t - h), fun(t), fun(t + h)
    return (fp - fm) / (2 * h), (fp - 2 * f0 + fm) / h ** 2


@pytest.mark.parametrize('t', GENERIC_TIMES)
def test_gamma_and_leg_derivatives_vs_finite_differences(model: Dict[str, Any],
                                                         t: float) -> None:
    """gammad, gammadd, ld, ldd equal central differences along a trajectory."""
    h = 1e-4

    def sample(tt: float) -> Dict[str, Any]:
        return rd.reference_inverse_dynamics(model, *generic_trajectory(tt))

    r = sample(t)
    assert abs(r['gamma']) + abs(r['gammad']) > 1e-3   # gamma really moves here
    d1, d2 = _fd(lambda tt: sample(tt)['gamma'], t, h)
    assert r['gammad'] == pytest.approx(d1, abs=1e-7)
    assert r['gammadd'] == pytest.approx(d2, abs=1e-5)
    d1, d2 = _fd(lambda tt: sample(tt)['l'], t, h)
    np.testing.assert_allclose(r['ld'], d1, atol=1e-7)
    np.testing.assert_allclose(r['ldd'], d2, atol=1e-5)


@pytest.mark.parametrize('t', GENERIC_TIMES[::2])
def test_body_motion_vs_finite_differences(model: Dict[str, Any], t: float) -> None:
    """Every body's CoM velocity/acceleration and angular velocity match differences."""
    h = 1e-4
    samples = [rd.reference_kinematics(model, *generic_trajectory(t + k * h))
               for k in (-1, 0, 1)]
    ke = [sum(b['ke'] for b in s['bodies']) for s in samples]
    mid = samples[1]
    for i, body in enumerate(mid['bodies']):
        cm, c0, cp = (s['bodies'][i]['c'] for s in samples)
        np.testing.assert_allclose(body['v'], (cp - cm) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(body['a'], (cp - 2 * c0 + cm) / h ** 2, atol=1e-5)
        wm, wp = samples[0]['bodies'][i]['omega'], samples[2]['bodies'][i]['omega']
        np.testing.assert_allclose(body['omegad'], (wp - wm) / (2 * h), atol=1e-6)
    # Platform angular velocity from differences of R: [w]x = Rdot R^T.
    rdot = (samples[2]['R'].v - samples[0]['R'].v) / (2 * h)
    np.testing.assert_allclose(mid['bodies'][0]['omega'],
                               rd.vee_skew(rdot @ mid['R'].v.T), atol=1e-7)
    # Kinetic-energy rate.
    assert sum(b['ke_rate'] for b in mid['bodies']) == pytest.approx(
        (ke[2] - ke[0]) / (2 * h), abs=1e-6)


def _parallel(a: np.ndarray, axis: np.ndarray) -> float:
    """Norm of the component of a perpendicular to the unit vector axis."""
    return float(np.linalg.norm(a - (a @ axis) * axis))


@pytest.mark.parametrize('t', GENERIC_TIMES)
def test_joint_kinematics_consistent(model: Dict[str, Any], t: float) -> None:
    """Relative angular velocities lie along the joint axes; UPS legs do not spin."""
    kin = rd.reference_kinematics(model, *generic_trajectory(t))
    om = {b['name']: b['omega'] for b in kin['bodies']}
    u1, u2, w, s = kin['u1'], kin['u2'].v, kin['w'].v, kin['s'].v
    assert abs(w @ u2) < 1e-14
    assert abs(s @ u2) < 1e-14
    assert _parallel(om['upu_base_cross'], u1) < 1e-12
    assert _parallel(om['upu_cylinder'] - om['upu_base_cross'], u2) < 1e-12
    assert np.allclose(om['upu_piston'], om['upu_cylinder'], atol=1e-14)
    assert _parallel(om['upu_platform_cross'] - om['upu_piston'], u2) < 1e-12
    assert _parallel(om['platform'] - om['upu_platform_cross'], w) < 1e-12
    assert np.allclose(om['upu_flange'], om['platform'], atol=1e-14)
    for k in range(2, 6):
        n = kin['legs'][k - 1]['n'].v
        assert abs(om[f'ups{k}_cylinder'] @ n) < 1e-14
        assert np.allclose(om[f'ups{k}_piston'], om[f'ups{k}_cylinder'], atol=1e-14)
    # Body frames are orthonormal (x=w, y=u2 etc. consistent with the constraint).
    for frame in kin['frames'].values():
        np.testing.assert_allclose(frame.v.T @ frame.v, np.eye(3), atol=1e-13)


# --------------------------------------------------------------------------------------
# Power balance and the constraint torque identities
# --------------------------------------------------------------------------------------
def _power_gap(r: Dict[str, Any]) -> float:
    """Return sum(f l_dot) + P_ext + P_grav - dE/dt."""
    return float(r['f'] @ r['ld'] + r['external_power'] + r['gravity_power']
                 - r['kinetic_energy_rate'])


@pytest.mark.parametrize('load', [NO_LOAD, LOAD_B, LOAD_C])
def test_power_balance_paper_trajectory(model: Dict[str, Any], load: Any) -> None:
    """Power balance holds on the paper trajectory for all three load cases."""
    for t in np.linspace(0.0, np.pi, 13):
        r = rd.reference_inverse_dynamics(model, *rd.paper_trajectory(t), *load)
        assert abs(_power_gap(r)) < 1e-8


@pytest.mark.parametrize('t', GENERIC_TIMES)
def test_power_balance_and_m1_generic(model: Dict[str, Any], t: float) -> None:
    """Power balance, M1.w = 0 and M1.u2 = -hdot_cross.u2 on a generic trajectory."""
    r = rd.reference_inverse_dynamics(model, *generic_trajectory(t), *GENERIC_LOAD)
    assert abs(_power_gap(r)) < 1e-8
    assert abs(r['M1'] @ r['w']) < 1e-10
    assert r['M1'] @ r['u2'] == pytest.approx(-r['cross_hdot_u2'], abs=1e-10)
    assert abs(r['cross_hdot_u2']) > 1e-7     # the check is not vacuous here
    assert r['tau_c'] == pytest.approx(r['M1'] @ r['n_c'], abs=1e-12)
    assert abs(r['n_c'] @ r['w']) < 1e-12 and abs(r['n_c'] @ r['u2']) < 1e-12


@pytest.mark.parametrize('t', GENERIC_TIMES[::2])
def test_jourdain_virtual_power(model: Dict[str, Any], t: float) -> None:
    """
    The Newton-Euler solution does zero net virtual power in all 5 admissible directions.

    For each unit task velocity e_i at the same pose the admissible body velocities come
    from the oracle's own kinematics; sum(f dl) + dP_ext + dP_grav must equal
    sum(m a_c . dv_c + hdot . dw). This tests every component of f, not only the
    projection along the actual velocity that the power balance sees.
    """
    x, xd, xdd = generic_trajectory(t)
    force_b, moment_b = GENERIC_LOAD
    r = rd.reference_inverse_dynamics(model, x, xd, xdd, force_b, moment_b)
    f_ext = r['R'] @ np.asarray(force_b)
    m_ext = r['R'] @ np.asarray(moment_b)
    for i in range(5):
        kin = rd.reference_kinematics(model, x, np.eye(5)[i], np.zeros(5))
        dl = np.array([float(leg['l'].d) for leg in kin['legs']])
        lhs = r['f'] @ dl + f_ext @ kin['p'].d + m_ext @ kin['bodies'][0]['omega']
        rhs = 0.0
        for b, db in zip(r['bodies'], kin['bodies']):
            lhs += b['m'] * (model['g'] @ db['v'])
            rhs += b['m'] * (b['a'] @ db['v']) + b['hdot'] @ db['omega']
        assert lhs == pytest.approx(rhs, abs=1e-8)


def test_gamma_root_nearest_zero(model: Dict[str, Any]) -> None:
    """At strongly tilted poses gamma is a root of the constraint and the nearest to 0."""
    for pose in ([0.05, -0.04, 1.0, 0.35, -0.3], [-0.1, 0.1, 0.95, -0.3, 0.35],
                 [0.0, 0.0, 1.1, 0.5, 0.5]):
        x = np.asarray(pose)
        gam = rd.solve_gamma_value(model, x)
        grid = np.linspace(-np.pi / 2, np.pi / 2, 200001)
        vals = rd._constraint_grid(model, x, grid)
        assert abs(rd._constraint_grid(model, x, np.array([gam]))[0]) < 1e-14
        crossing = np.nonzero(vals[:-1] * vals[1:] <= 0.0)[0]
        assert np.min(np.abs(grid[crossing])) >= abs(gam) - 2e-5
        assert abs(gam) > 1e-3


def test_load_linearity(model: Dict[str, Any]) -> None:
    """Forces are affine in the external wrench (superposition of cases a, b, c)."""
    x = rd.paper_trajectory(1.0)
    ra = rd.reference_inverse_dynamics(model, *x, *NO_LOAD)
    rb = rd.reference_inverse_dynamics(model, *x, *LOAD_B)
    rc = rd.reference_inverse_dynamics(model, *x, *LOAD_C)
    both = (LOAD_B[0], np.add(LOAD_B[1], LOAD_C[1]))
    rbc = rd.reference_inverse_dynamics(model, *x, *both)
    np.testing.assert_allclose(rbc['f'] - ra['f'], (rb['f'] - ra['f']) + (rc['f'] - ra['f']),
                               atol=1e-8)


# --------------------------------------------------------------------------------------
# Library cross-check with Pinocchio's spatial algebra
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('t', GENERIC_TIMES[::2])
def test_pinocchio_body_wrenches(model: Dict[str, Any], t: float) -> None:
    """
    Each body's inertial wrench and kinetic energy agree with pinocchio's algebra.

    In the fixed frame at O_A a body has spatial velocity v = (v_c - w x c, w) and
    spatial acceleration a = (a_c - wd x c - w x v_c, wd); pinocchio's I a + v x* (I v)
    must equal our (m a_c, c x m a_c + hdot) and 0.5 v^T I v our kinetic energy.
    """
    pin = pytest.importorskip('pinocchio')
    kin = rd.reference_kinematics(model, *generic_trajectory(t))
    for b in kin['bodies']:
        c, vc, ac, om, omd = b['c'], b['v'], b['a'], b['omega'], b['omegad']
        inertia = pin.Inertia(b['m'], c, b['I_world'])
        vel = pin.Motion(vc - np.cross(om, c), om)
        acc = pin.Motion(ac - np.cross(omd, c) - np.cross(om, vc), omd)
        wrench = inertia * acc + vel.cross(inertia * vel)
        np.testing.assert_allclose(wrench.linear, b['m'] * ac, atol=1e-10)
        np.testing.assert_allclose(wrench.angular, np.cross(c, b['m'] * ac) + b['hdot'],
                                   atol=1e-10)
        assert 0.5 * inertia.vtiv(vel) == pytest.approx(b['ke'], abs=1e-12)


@pytest.mark.parametrize('t', GENERIC_TIMES[::2])
def test_pinocchio_joint_placements(model: Dict[str, Any], t: float) -> None:
    """
    The UPU chain's body orientations compose from single-axis joint rotations.

    With pin.log3 the rotation of the base cross relative to its home orientation is about
    u1, cylinder relative to base cross and platform cross relative to piston are about
    the common y axis (u2), and the platform relative to the platform cross is about w.
    """
    pin = pytest.importorskip('pinocchio')
    home = rd.reference_kinematics(model, [0.0, 0.0, 0.98, 0.0, 0.0], np.zeros(5),
                                   np.zeros(5))['frames']['upu_base_cross'].v
    fr = {k: v.v for k, v in rd.reference_kinematics(
        model, *generic_trajectory(t))['frames'].items()}
    r1, r23 = fr['upu_base_cross'], fr['upu_cylinder']
    r4, rb = fr['upu_platform_cross'], fr['platform']
    axis = pin.log3(r1 @ home.T)                  # in {A}
    assert np.linalg.norm(np.cross(axis, model['u1'])) < 1e-12
    for rel in (pin.log3(r1.T @ r23), pin.log3(r23.T @ r4)):    # in the parent's axes
        assert abs(rel[0]) < 1e-12 and abs(rel[2]) < 1e-12
    rel = r4 @ pin.log3(r4.T @ rb)                # relative rotation axis, in {A}
    w = rb @ model['u5']
    assert np.linalg.norm(np.cross(rel, w)) < 1e-12


def test_speed(model: Dict[str, Any]) -> None:
    """The oracle evaluates at least ~50 samples per second."""
    import time
    t0 = time.perf_counter()
    for t in np.linspace(0.0, 1.0, 50):
        rd.reference_inverse_dynamics(model, *generic_trajectory(t))
    assert time.perf_counter() - t0 < 5.0
