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
"""Forward kinematics, mass matrices, forward dynamics, energy (pm5dyn_ros.core.forward)."""

from conftest import random_valid_states
import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics, inverse_dynamics_batch, kinematics, Model,
    model_from_parameters, Status, WrenchFrame,
)
from pm5dyn_ros.core.forward import (
    actuator_mass_matrix, dynamics_terms, FKStatus, forward_dynamics, forward_dynamics_batch,
    forward_kinematics, forward_kinematics_batch, kinetic_energy, leg_lengths_and_jacobian,
    mass_matrix, potential_energy, task_mass_matrix,
)
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES, sample_times
import pytest
import reference_dynamics as rd

DRIVES = {'model.actuators.viscous': (120.0, 90.0, 60.0, 150.0, 80.0),
          'model.actuators.coulomb': (35.0, 20.0, 50.0, 10.0, 25.0),
          'model.actuators.coulomb_velocity': 0.002,
          'model.actuators.rotor_inertia': (2e-4, 1e-4, 3e-4, 1.5e-4, 2.5e-4)}


@pytest.fixture(scope='module')
def drive_model() -> Model:
    """Return the default machine with friction and rotor inertia on every drive."""
    return model_from_parameters(DRIVES)


def _legs(model: Model, x: np.ndarray) -> np.ndarray:
    return inverse_dynamics(model, x, np.zeros(5), np.zeros(5)).l


def _poses(model: Model, seed: int, count: int) -> np.ndarray:
    return np.array([s[0] for s in random_valid_states(model, seed, count)])


# --------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------
def test_fk_round_trip_random_poses(model: Model) -> None:
    """The legs of FK(l) equal l to 1e-12 m and the pose is found again (200 poses)."""
    for x in _poses(model, 11, 200):
        target = _legs(model, x)
        res = forward_kinematics(model, target)
        assert res.status == FKStatus.OK, res
        assert res.residual <= 1e-12
        assert np.abs(_legs(model, res.x) - target).max() <= 1e-12
        assert np.abs(res.x - x).max() <= 1e-9
        assert res.iterations <= 10
        assert abs(res.gamma - inverse_dynamics(model, x, np.zeros(5),
                                                np.zeros(5)).gamma) <= 1e-9


def test_fk_batch_matches_single_and_warm_start(model: Model) -> None:
    """Vectorised FK, sequential warm-started FK and single FK agree on the circle."""
    t = sample_times(50.0)
    x, _, _ = circle_trajectory(t)
    lengths = inverse_dynamics_batch(model, x, np.zeros_like(x), np.zeros_like(x)).l
    together = forward_kinematics_batch(model, lengths)
    warm = forward_kinematics_batch(model, lengths, guess=x[0], warm_start=True)
    for res in (together, warm):
        assert not res.status.any()
        assert np.abs(res.x - x).max() <= 1e-10
        assert np.abs(inverse_dynamics_batch(model, res.x, np.zeros_like(x),
                                             np.zeros_like(x)).l - lengths).max() <= 1e-12
    # Warm starting from the previous sample needs few iterations.
    assert warm.iterations[1:].max() <= 4
    single = forward_kinematics(model, lengths[7])
    assert np.abs(single.x - together.x[7]).max() < 1e-13


def test_fk_returns_the_assembly_nearest_the_guess(model: Model) -> None:
    """
    The mirror image of a pose in the base plane has the same legs; a guess picks it.

    With all joints in their frames' z = 0 planes, (X, Y, -Z, -alpha, -beta) (same gamma)
    is a second assembly with identical leg lengths.
    """
    x = np.array([0.04, -0.03, 1.0, 0.08, -0.05])
    target = _legs(model, x)
    up = forward_kinematics(model, target, guess=model.home_pose)
    mirror_guess = np.array([0.0, 0.0, -0.98, 0.0, 0.0])
    down = forward_kinematics(model, target, guess=mirror_guess)
    assert up.valid and down.valid
    assert np.abs(up.x - x).max() < 1e-10
    assert np.abs(down.x - x * np.array([1, 1, -1, -1, -1])).max() < 1e-10
    assert abs(down.gamma - up.gamma) < 1e-10


def test_fk_invalid_inputs_have_a_status_never_an_exception(model: Model) -> None:
    """NaN, stroke limits and impossible lengths give flags (and NaN where lost)."""
    home = _legs(model, np.array(model.home_pose))
    nan = forward_kinematics(model, [np.nan, 1.0, 1.0, 1.0, 1.0])
    assert nan.status == FKStatus.INVALID_INPUT and np.isnan(nan.x).all()
    bad_guess = forward_kinematics(model, home, guess=[0.0, 0.0, np.inf, 0.0, 0.0])
    assert bad_guess.status & FKStatus.INVALID_INPUT
    # Beyond the stroke but geometrically fine: solved, kept and flagged.
    high = np.array([0.0, 0.0, 1.45, 0.0, 0.0])
    over = forward_kinematics(model, _legs(model, high))
    assert over.status == FKStatus.STROKE_LIMIT
    assert np.abs(over.x - high).max() < 1e-10
    # No assembly: legs that cannot close.
    lost = forward_kinematics(model, [0.1, 2.5, 0.1, 2.5, 0.1])
    assert lost.status & FKStatus.NO_CONVERGENCE
    assert np.isnan(lost.x).all()
    batch = forward_kinematics_batch(model, np.array([home, [np.nan] * 5,
                                                      [0.1, 2.5, 0.1, 2.5, 0.1]]))
    assert batch.status[0] == 0 and batch.status[1] == FKStatus.INVALID_INPUT
    assert batch.status[2] & FKStatus.NO_CONVERGENCE
    assert np.abs(batch.x[0] - model.home_pose).max() < 1e-12
    with pytest.raises(ValueError):
        forward_kinematics(model, [1.0, 1.0])


def test_fk_flags_a_near_singular_solution() -> None:
    """A solution above max_condition_number is kept and flagged SINGULAR."""
    x, _, _ = circle_trajectory(sample_times(20.0))
    free = inverse_dynamics_batch(default_model(), x, np.zeros_like(x), np.zeros_like(x))
    assert free.valid.all()
    limit = 0.5 * (np.min(free.cond) + np.max(free.cond))  # some poses above, some below
    strict = model_from_parameters({'model.geometry.max_condition_number': float(limit)})
    res = inverse_dynamics_batch(strict, x, np.zeros_like(x), np.zeros_like(x))
    assert (res.status[free.cond <= limit] == 0).all()
    assert (res.status[free.cond > limit] & Status.SINGULAR).all()
    worst = int(np.argmax(res.cond))
    assert res.cond[worst] > limit and res.status[worst] & Status.SINGULAR
    fk = forward_kinematics(strict, res.l[worst], guess=x[worst] + 0.01)
    assert fk.status == FKStatus.SINGULAR
    assert np.abs(fk.x - x[worst]).max() < 1e-10 and fk.cond == pytest.approx(res.cond[worst])


def test_fk_jacobian_is_the_kinematics_jacobian(model: Model) -> None:
    """J_x from the kernel's l_dot columns equals kinematics.actuation_jacobian."""
    x = _poses(model, 21, 10)
    length, jac, gamma, _, status = leg_lengths_and_jacobian(model, x)
    assert not status.any()
    for i, xi in enumerate(x):
        motion = kinematics.platform_motion(model, list(xi), [0.0] * 5, [0.0] * 5)
        legs = kinematics.leg_kinematics(model, motion)
        expected = np.array(kinematics.actuation_jacobian(motion, legs))
        assert np.abs(jac[i] - expected).max() <= 1e-13
        assert np.abs(length[i] - [leg.length for leg in legs]).max() <= 1e-15
        assert gamma[i] == pytest.approx(motion.gamma, abs=1e-15)


# --------------------------------------------------------------------------------------
# The affine dynamics and the mass matrices
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('drives', [False, True])
def test_forces_are_affine_in_the_accelerations(model: Model, drive_model: Model,
                                                drives: bool) -> None:
    """ID(x, xd, xdd) = A(x) xdd + b(x, xd, wrench), friction and rotor inertia included."""
    m = drive_model if drives else model
    rng = np.random.default_rng(5)
    for x, xd, xdd in random_valid_states(m, 12, 40):
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        terms = dynamics_terms(m, x[None], xd[None], force, moment)
        f = inverse_dynamics(m, x, xd, xdd, force, moment).f
        scale = np.abs(f).max() + 1.0
        assert np.abs(terms.A[0] @ xdd + terms.b[0] - f).max() <= 1e-10 * scale
        res = inverse_dynamics(m, x, xd, xdd)
        assert np.abs(terms.J[0] @ xdd + terms.c[0] - res.ldd).max() <= 1e-12
        assert np.abs(terms.J[0] @ xd - res.ld).max() <= 1e-12
        # A does not depend on the rates nor on the wrench.
        assert np.abs(terms.A[0] - mass_matrix(m, x)).max() <= 1e-10 * np.abs(terms.A).max()


@pytest.mark.parametrize('drives', [False, True])
def test_mass_matrix_is_symmetric_in_task_and_actuator_coordinates(model: Model,
                                                                   drive_model: Model,
                                                                   drives: bool) -> None:
    """M_x = J_x^T A and M_l = A J_x^-1 are symmetric positive definite; A is not."""
    m = drive_model if drives else model
    x = _poses(m, 13, 60)
    terms = dynamics_terms(m, x, np.zeros_like(x))
    mx = np.einsum('nki,nkj->nij', terms.J, terms.A)
    ml = np.einsum('nik,nkj->nij', terms.A, np.linalg.inv(terms.J))
    for raw in (mx, ml):
        asym = np.abs(raw - raw.transpose(0, 2, 1)).max(axis=(1, 2))
        assert (asym <= 1e-12 * np.abs(raw).max(axis=(1, 2))).all()
        assert (np.linalg.eigvalsh(0.5 * (raw + raw.transpose(0, 2, 1)))[:, 0] > 0.0).all()
    a_asym = np.abs(terms.A - terms.A.transpose(0, 2, 1)).max(axis=(1, 2))
    assert (a_asym > 0.05 * np.abs(terms.A).max(axis=(1, 2))).all()
    assert np.allclose(task_mass_matrix(m, x), 0.5 * (mx + mx.transpose(0, 2, 1)),
                       rtol=0, atol=1e-12 * np.abs(mx).max())
    assert np.allclose(actuator_mass_matrix(m, x[0]), 0.5 * (ml[0] + ml[0].T), rtol=0,
                       atol=1e-12 * np.abs(ml).max())


def test_rotor_inertia_adds_its_reflected_mass(model: Model, drive_model: Model) -> None:
    """M_x(with rotors) - M_x(without) = J_x^T diag(m_r) J_x; friction changes nothing."""
    x = _poses(model, 14, 20)
    terms = dynamics_terms(model, x, np.zeros_like(x))
    m_r = np.diag(drive_model.reflected_mass)
    expected = np.einsum('nki,kl,nlj->nij', terms.J, m_r, terms.J)
    diff = task_mass_matrix(drive_model, x) - task_mass_matrix(model, x)
    assert np.abs(diff - expected).max() <= 1e-10 * np.abs(expected).max()


def test_mass_matrix_of_invalid_poses_is_nan(model: Model) -> None:
    """A pose outside the strokes gives NaN matrices (and a status in dynamics_terms)."""
    x = np.array([model.home_pose, [0.0, 0.0, 1.5, 0.0, 0.0]])
    a = mass_matrix(model, x)
    assert np.isfinite(a[0]).all() and np.isnan(a[1]).all()
    assert np.isnan(task_mass_matrix(model, x)[1]).all()
    terms = dynamics_terms(model, x, np.zeros_like(x))
    assert terms.status[0] == 0 and terms.status[1] & Status.STROKE_LIMIT
    assert np.isfinite(terms.l[1]).all()


# --------------------------------------------------------------------------------------
# Energy, against the independent Newton-Euler reference
# --------------------------------------------------------------------------------------
def test_kinetic_and_potential_energy_match_the_reference(model: Model,
                                                          ref_model: dict) -> None:
    """1/2 xd^T M_x xd and -g . sum m c equal the reference's per-body sums."""
    for x, xd, xdd in random_valid_states(model, 15, 25):
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd)
        t = kinetic_energy(model, x, xd)
        assert abs(t - ref['kinetic_energy']) <= 1e-10 * ref['kinetic_energy']
        v_ref = -sum(b['m'] * float(ref_model['g'] @ b['c']) for b in ref['bodies'])
        assert abs(potential_energy(model, x) - v_ref) <= 1e-9 * abs(v_ref)


def test_kinetic_energy_with_rotors(drive_model: Model, ref_model: dict) -> None:
    """With rotor inertia, T = reference T + 1/2 sum m_r l_dot^2."""
    for x, xd, xdd in random_valid_states(drive_model, 16, 10):
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd)
        rotor = 0.5 * float(np.sum(np.asarray(drive_model.reflected_mass) * ref['ld'] ** 2))
        t = kinetic_energy(drive_model, x, xd)
        assert abs(t - ref['kinetic_energy'] - rotor) <= 1e-10 * t


def test_potential_gradient_is_the_static_force(model: Model) -> None:
    """dV/dx (central differences) = J_x^T f(x, 0, 0): gravity in V and in the ID agree."""
    for x in _poses(model, 17, 10):
        f = inverse_dynamics(model, x, np.zeros(5), np.zeros(5)).f
        jac = dynamics_terms(model, x[None], np.zeros((1, 5))).J[0]
        h = 1e-6
        grad = np.array([(potential_energy(model, x + h * e) - potential_energy(model, x - h * e))
                         / (2 * h) for e in np.eye(5)])
        assert np.abs(grad - jac.T @ f).max() <= 1e-6 * np.abs(jac.T @ f).max()


def test_free_motion_power_balance_against_the_reference(model: Model,
                                                         ref_model: dict) -> None:
    """With f = 0 the FD accelerations satisfy dE_kin/dt = P_gravity (Newton-Euler ref)."""
    for x, xd, _ in random_valid_states(model, 18, 20):
        xdd = forward_dynamics(model, x, xd, np.zeros(5)).xdd
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd)
        assert np.abs(ref['f']).max() <= 1e-8 * 1000.0
        scale = abs(ref['gravity_power']) + abs(ref['kinetic_energy_rate']) + 1.0
        assert abs(ref['kinetic_energy_rate'] - ref['gravity_power']) <= 1e-9 * scale


# --------------------------------------------------------------------------------------
# Forward dynamics
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('drives', [False, True])
@pytest.mark.parametrize('frame', [WrenchFrame.PLATFORM, WrenchFrame.BASE])
def test_fd_inverts_id_on_random_states(model: Model, drive_model: Model, drives: bool,
                                        frame: WrenchFrame) -> None:
    """FD(x, xd, ID(x, xd, xdd)) = xdd to 1e-9 relative, with loads and drive terms."""
    m = drive_model if drives else model
    rng = np.random.default_rng(19)
    for x, xd, xdd in random_valid_states(m, 20, 100):
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        f = inverse_dynamics(m, x, xd, xdd, force, moment, frame).f
        res = forward_dynamics(m, x, xd, f, force, moment, frame)
        assert res.status == Status.OK
        assert np.abs(res.xdd - xdd).max() <= 1e-9 * (np.abs(xdd).max() + 1.0)


@pytest.mark.parametrize('drives', [False, True])
@pytest.mark.parametrize('case', sorted(LOAD_CASES))
def test_fd_inverts_id_on_the_paper_trajectory(model: Model, drive_model: Model,
                                               drives: bool, case: str) -> None:
    """The batch form inverts the batch ID over the paper's circle, per load case."""
    m = drive_model if drives else model
    load = LOAD_CASES[case]
    x, xd, xdd = circle_trajectory(sample_times(100.0))
    n = x.shape[0]
    force, moment = np.tile(load.force, (n, 1)), np.tile(load.moment, (n, 1))
    f = inverse_dynamics_batch(m, x, xd, xdd, force, moment).f
    res = forward_dynamics_batch(m, x, xd, f, force, moment)
    assert not res.status.any()
    assert np.abs(res.xdd - xdd).max() <= 1e-9 * (np.abs(xdd).max() + 1.0)
    one = forward_dynamics(m, x[3], xd[3], f[3], load.force, load.moment)
    assert np.abs(one.xdd - res.xdd[3]).max() <= 1e-12


def test_fd_invalid_states_give_status_and_nan(model: Model) -> None:
    """Stroke limit, NaN, unsolvable: a status and NaN accelerations, never an exception."""
    zero = np.zeros(5)
    over = forward_dynamics(model, [0.0, 0.0, 1.5, 0.0, 0.0], zero, zero)
    assert over.status & Status.STROKE_LIMIT and np.isnan(over.xdd).all()
    assert np.isfinite(over.l).all()
    nan_state = forward_dynamics(model, [np.nan, 0.0, 1.0, 0.0, 0.0], zero, zero)
    assert nan_state.status & Status.INVALID_INPUT and np.isnan(nan_state.xdd).all()
    nan_force = forward_dynamics(model, model.home_pose, zero, [np.nan] * 5)
    assert nan_force.status & Status.INVALID_INPUT and np.isnan(nan_force.xdd).all()
    twisted = forward_dynamics(model, [0.0, 0.0, 1.0, 1.5, 1.4], zero, zero)
    assert twisted.status and np.isnan(twisted.xdd).all()
    x = np.array([model.home_pose, [0.0, 0.0, 1.5, 0.0, 0.0], model.home_pose])
    batch = forward_dynamics_batch(model, x, np.zeros((3, 5)),
                                   np.array([zero, zero, [np.nan] * 5]))
    assert batch.status[0] == 0 and np.isfinite(batch.xdd[0]).all()
    assert batch.status[1] & Status.STROKE_LIMIT and batch.status[2] & Status.INVALID_INPUT
    assert np.isnan(batch.xdd[1:]).all()
    assert np.abs(batch.xdd[0] - forward_dynamics(model, model.home_pose, zero,
                                                  zero).xdd).max() == 0.0
    with pytest.raises(ValueError):
        forward_dynamics(model, zero, zero, zero[:3])


def test_fd_of_the_static_force_is_rest(model: Model) -> None:
    """Holding the static force keeps the platform at rest: FD(x, 0, ID(x, 0, 0)) = 0."""
    home = np.array(model.home_pose)
    f = inverse_dynamics(model, home, np.zeros(5), np.zeros(5)).f
    assert np.abs(forward_dynamics(model, home, np.zeros(5), f).xdd).max() <= 1e-12
    fall = forward_dynamics(model, home, np.zeros(5), np.zeros(5)).xdd
    assert fall[2] < -1.0  # falls (its rate is checked by the power balance above)
    assert default_model() == model
