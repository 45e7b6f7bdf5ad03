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
Dynamic-parameter identification: regressor, base parameters, estimation, excitation.

The synthetic identification (``synthetic`` fixture) designs the excitation trajectory
once (about 10-20 s), simulates a "true" machine with every inertial parameter changed
by up to 30 % and friction and rotor inertia on, adds Gaussian force noise of 1 % of each
leg's RMS force, identifies, and checks the estimates against the true base values and
the predictions on the paper's circle against fresh noisy measurements.
"""

import json
from typing import Dict, Tuple

from conftest import random_valid_states, requires
import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics, inverse_dynamics_batch, Model, model_from_parameters,
    model_from_yaml, model_parameters, ModelError, WrenchFrame,
)
from pm5dyn_ros.ident.base import base_parameters, workspace_states
from pm5dyn_ros.ident.estimate import IdentificationResult, identify
from pm5dyn_ros.ident.excitation import design_excitation, ExcitationTrajectory, trajectory_limits
from pm5dyn_ros.ident.identified_model import (
    identified_parameters, wls_standard, write_parameters_file,
)
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, INDEX, model_with_parameters, NUM_STANDARD,
    regressor, regressor_batch, standard_parameters,
)
from pm5dyn_ros.paper import circle_trajectory
import pytest
import yaml

NOISE = 0.01  # force noise: 1 % of each leg's RMS force


def perturbed_model(rng: np.random.Generator, geometry: bool = False) -> Model:
    """
    Return the default model with every inertial parameter changed by up to 30 %.

    Masses and CoM offsets scale by U(0.7, 1.3); inertia tensors by a common U(0.7, 1.3)
    plus changes of up to 30 % of their smallest moment (products up to 10 %), UPS
    bodies staying axisymmetric; the platform CoM moves by up to 3 cm; friction and
    rotor inertia are switched on. ``geometry`` also moves the joints, tilts gravity and
    changes the leads and the Coulomb smoothing velocity. Resampled until valid.
    """
    cad = model_parameters(default_model())
    while True:
        p: Dict[str, object] = dict(cad)
        for name, value in cad.items():
            if name.endswith(('.mass', '.com_offset')):
                p[name] = float(value) * rng.uniform(0.7, 1.3)
            elif name.endswith('.inertia'):
                i = np.array(value) * rng.uniform(0.7, 1.3)
                small = i[:3].min()
                if 'ups_' in name:
                    i[0] = i[1] = i[0] + rng.uniform(-0.3, 0.3) * small
                    i[2] *= rng.uniform(0.7, 1.3)
                else:
                    i[:3] += rng.uniform(-0.3, 0.3, 3) * small
                    i[3:] = rng.uniform(-0.1, 0.1, 3) * small
                p[name] = tuple(i)
        p['model.platform.com'] = tuple(rng.uniform(-0.03, 0.03, 3))
        p['model.actuators.viscous'] = tuple(rng.uniform(100.0, 500.0, 5))
        p['model.actuators.coulomb'] = tuple(rng.uniform(10.0, 60.0, 5))
        p['model.actuators.rotor_inertia'] = tuple(rng.uniform(1e-5, 1e-4, 5))
        if geometry:
            for name in ('model.geometry.base_joints', 'model.geometry.platform_joints'):
                joints = np.array(cad[name])
                joints[np.arange(15) % 3 != 2] += rng.normal(0.0, 0.01, 10)
                p[name] = tuple(joints)
            p['model.gravity'] = tuple(np.array(cad['model.gravity']) + rng.normal(0, 0.5, 3))
            p['model.actuators.screw_lead'] = tuple(rng.uniform(0.005, 0.02, 5))
            p['model.actuators.coulomb_velocity'] = 0.005
        try:
            return model_from_parameters(p)
        except ModelError:
            continue


def stacked(states: list) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the (x, xd, xdd) arrays (N, 5) of a list of states."""
    return tuple(np.array([s[i] for s in states]) for i in range(3))  # type: ignore


@pytest.fixture(scope='module')
def true_model() -> Model:
    """Return the 'true' machine of the synthetic identification."""
    return perturbed_model(np.random.default_rng(2026))


@pytest.fixture(scope='module')
def synthetic(model: Model, true_model: Model,
              excitation: ExcitationTrajectory) -> Tuple[IdentificationResult, np.ndarray]:
    """Return the identification of noisy data of ``true_model`` and the noise levels."""
    rng = np.random.default_rng(7)
    x, xd, xdd = excitation.sample(excitation.times(200.0, periods=2.0))
    f = inverse_dynamics_batch(true_model, x, xd, xdd).f
    sigma = NOISE * np.sqrt(np.mean(f ** 2, axis=0))
    return identify(model, x, xd, xdd, f + rng.normal(0.0, 1.0, f.shape) * sigma), sigma


# ---- Standard parameters and the regressor --------------------------------------------

def test_standard_parameters_round_trip(model: Model) -> None:
    """model_with_parameters inverts standard_parameters (up to rounding)."""
    for m in (model, perturbed_model(np.random.default_rng(1), geometry=True)):
        back = model_parameters(model_with_parameters(m, standard_parameters(m)))
        for name, value in model_parameters(m).items():
            assert np.ravel(back[name]) == pytest.approx(np.ravel(value), rel=1e-12,
                                                         abs=1e-14), name


@pytest.mark.parametrize('which', ['default', 'perturbed'])
def test_regressor_reproduces_inverse_dynamics(model: Model, which: str) -> None:
    """Y pi + f_0 equals the kernel's forces to 1e-9 relative, with wrenches in both frames."""
    rng = np.random.default_rng(3)
    m = model if which == 'default' else perturbed_model(rng, geometry=True)
    x, xd, xdd = stacked(random_valid_states(m, seed=11, count=200))
    pi = standard_parameters(m)
    force, moment = rng.normal(0.0, 300.0, (200, 3)), rng.normal(0.0, 80.0, (200, 3))
    frame = rng.uniform(size=200) < 0.5
    for args in ((), (force, moment, WrenchFrame.BASE), (force, moment, frame)):
        f = inverse_dynamics_batch(m, x, xd, xdd, *args).f.reshape(-1)
        reg = regressor_batch(m, x, xd, xdd, *args)
        assert reg.Y.shape == (1000, NUM_STANDARD) and reg.valid.all()
        scale = np.abs(f).max()
        assert np.abs(reg.Y @ pi + reg.offset - f).max() <= 1e-9 * scale
        if not args:
            assert not reg.offset.any()
    # one sample, and a column subset
    y1, f01 = regressor(m, x[0], xd[0], xdd[0], force[0], moment[0])
    res = inverse_dynamics(m, x[0], xd[0], xdd[0], force[0], moment[0])
    assert np.abs(y1 @ pi + f01 - res.f).max() <= 1e-9 * np.abs(res.f).max()
    cols = (0, 5, INDEX['leg2.coulomb'])
    sub = regressor_batch(m, x[:20], xd[:20], xdd[:20], columns=cols)
    full = regressor_batch(m, x[:20], xd[:20], xdd[:20])
    assert sub.names == ('platform.m', 'platform.I_yy', 'leg2.coulomb')
    assert np.allclose(sub.Y, full.Y[:, list(cols)], rtol=1e-9, atol=1e-9)


# ---- Base parameters -----------------------------------------------------------------

def test_base_parameters_count_and_regrouping(model: Model) -> None:
    """40 base parameters; the regrouping is structural (the same from other states)."""
    base = base_parameters(model)
    assert base.count == 40
    assert set(base.unidentifiable) == {'ups_cylinder.m', 'upu_cylinder.m', 'upu_base_cross.m'}
    assert base.expressions[0] == ('platform.m + upu_flange.m + 4 ups_piston.m + '
                                   'upu_piston.m + upu_platform_cross.m')
    named = dict(zip(base.names, base.expressions))
    assert named['ups_cylinder.I_t'] == 'ups_cylinder.I_t + ups_piston.I_t'
    assert named['platform.I_xy'] == 'platform.I_xy + upu_flange.I_xy'
    assert named['upu_cylinder.I_yy'] == 'upu_cylinder.I_yy + upu_piston.I_yy'
    assert 'leg3.rotor_inertia' in base.names and 'ups_piston.ml' in base.names
    assert not any(n.startswith('upu_flange') for n in base.names)
    # a gap of many orders between the independent and the dependent columns
    assert base.r_diag[list(base.independent)].min() > 1e-2
    assert base.r_diag[list(base.dependent)].max() < 1e-8
    other = base_parameters(model, states=workspace_states(model, 150, seed=99))
    assert other.independent == base.independent and other.expressions == base.expressions
    assert np.abs(other.K - base.K).max() < 1e-6
    # Y pi == Y_1 K pi on fresh states: the regrouping is exact
    x, xd, xdd = stacked(random_valid_states(model, seed=12, count=50))
    y = regressor_batch(model, x, xd, xdd).Y
    pi = np.random.default_rng(0).normal(size=NUM_STANDARD)
    assert np.abs(y @ pi - base.columns(y) @ base.values(pi)).max() < 1e-8 * np.abs(y).max()


# ---- The excitation trajectory -------------------------------------------------------

def test_excitation_is_analytic_periodic_and_at_rest_at_the_start(model: Model) -> None:
    """xd, xdd are the derivatives of x; the period starts and ends at home at rest."""
    calls: list = []
    traj = design_excitation(model, period=4.0, harmonics=3, max_iterations=2,
                             design_samples=40, check_samples=200,
                             progress=lambda done, total: calls.append((done, total)))
    again = design_excitation(model, period=4.0, harmonics=3, max_iterations=2,
                              design_samples=40, check_samples=200)
    assert np.array_equal(traj.sine, again.sine) and np.array_equal(traj.cosine, again.cosine)
    assert calls[-1] == (2, 2) and len(calls) >= 2  # the design reports its iterations
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))
    t = np.linspace(0.0, 4.0, 9)
    h = 1e-5
    x, xd, xdd = traj.sample(t)
    xp, xdp, _ = traj.sample(t + h)
    xm, xdm, _ = traj.sample(t - h)
    assert np.abs((xp - xm) / (2 * h) - xd).max() < 1e-8
    assert np.abs((xdp - xdm) / (2 * h) - xdd).max() < 1e-7
    for k in (0, -1):
        assert x[k] == pytest.approx(model.home_pose, abs=1e-12)
        assert np.abs(xd[k]).max() < 1e-12 and np.abs(xdd[k]).max() < 1e-12
    mean = traj.sample(np.linspace(0.0, 4.0, 400, endpoint=False))[0].mean(axis=0)
    assert mean == pytest.approx(model.home_pose, abs=1e-12)


def test_designed_excitation_respects_the_limits(model: Model,
                                                 excitation: ExcitationTrajectory) -> None:
    """Strokes kept by 10 mm, far from singular, actuator limits, well conditioned."""
    limits = trajectory_limits(model, excitation, samples=5000)
    assert limits.solvable
    assert limits.stroke_margin >= 0.01 - 1e-6
    assert limits.jacobian_condition < 0.5 * model.max_condition_number
    assert limits.leg_speed <= 0.4 + 1e-6 and limits.leg_acceleration <= 4.0 + 1e-6
    assert excitation.condition_number < 200.0  # a random start gives ~2000


# ---- Synthetic identification ---------------------------------------------------------

def test_every_base_parameter_within_three_sigma(model: Model, true_model: Model,
                                                 synthetic: tuple) -> None:
    """The WLS estimate recovers every base parameter of the true machine within 3 sigma."""
    result, sigma = synthetic
    truth = result.base.values(standard_parameters(true_model))
    z = (result.estimate - truth) / result.std
    assert np.abs(z).max() < 3.0, dict(zip(result.names, np.round(z, 2)))
    assert result.leg_sigma == pytest.approx(sigma, rel=0.05)
    assert result.residual_rms == pytest.approx(sigma, rel=0.05)
    assert (result.residual_rms_cad > 5.0 * sigma).all()
    assert result.condition_number < 200.0
    summary = json.loads(json.dumps(result.summary()))
    assert summary['base'][0]['name'] == 'platform.m' and len(summary['base']) == 40
    assert summary['residual_rms'] == pytest.approx(list(result.residual_rms))


@requires('cvxpy')  # the consistent fit
def test_consistent_model_is_valid_and_predicts_a_new_trajectory(
        model: Model, true_model: Model, synthetic: tuple) -> None:
    """The consistent estimate is a valid model predicting the circle to the noise level."""
    result, sigma = synthetic
    assert result.consistent is not None and result.consistent_error is None
    assert result.consistent.min_eigenvalue > 0.0
    ident = identified_parameters(result, model)
    assert ident.model == model_from_parameters(ident.parameters)  # validated
    assert 'model.platform.inertia' in ident.identified
    assert 'model.upu_flange.inertia' in ident.kept_cad + ident.moved
    assert 'model.geometry.base_joints' in ident.fixed
    rng = np.random.default_rng(8)
    x, xd, xdd = circle_trajectory(np.linspace(0.0, np.pi, 400))
    f_true = inverse_dynamics_batch(true_model, x, xd, xdd).f
    measured = f_true + rng.normal(0.0, 1.0, f_true.shape) * sigma
    noise_rms = np.sqrt(np.mean((measured - f_true) ** 2, axis=0))
    predicted = inverse_dynamics_batch(ident.model, x, xd, xdd).f
    rms = np.sqrt(np.mean((measured - predicted) ** 2, axis=0))
    assert (rms < 1.2 * noise_rms).all(), rms / noise_rms
    cad = inverse_dynamics_batch(model, x, xd, xdd).f
    assert (np.sqrt(np.mean((measured - cad) ** 2, axis=0)) > 3.0 * noise_rms).all()


def test_wls_standard_vector_keeps_the_unseen_parameters_at_cad(synthetic: tuple) -> None:
    """pi_wls reproduces the WLS base estimate with every unseen parameter at CAD."""
    result, _ = synthetic
    pi = wls_standard(result)
    assert result.base.values(pi) == pytest.approx(result.estimate, rel=1e-9, abs=1e-12)
    dep = list(result.base.dependent)
    assert np.array_equal(pi[dep], result.standard_cad[dep])


@requires('cvxpy')  # the consistent fit
def test_written_parameters_file_loads_back(tmp_path, model: Model, synthetic: tuple) -> None:
    """The YAML file is a complete ROS 2 parameters file that model_from_yaml loads equal."""
    result, _ = synthetic
    ident = identified_parameters(result, model)
    path = write_parameters_file(tmp_path / 'identified.yaml', ident.parameters,
                                 comment='identified by test_ident')
    assert model_from_yaml(path) == ident.model
    doc = yaml.safe_load(path.read_text())
    params = doc['dynamics_node']['ros__parameters']['model']
    assert isinstance(params['platform']['mass'], float)
    assert all(isinstance(v, float) for v in params['geometry']['stroke_min'])
    assert path.read_text().startswith('# identified by test_ident')


def test_noise_free_identification_with_a_wrench_is_exact(model: Model) -> None:
    """Without noise, on random states with a measured wrench in {A}, the WLS is exact."""
    rng = np.random.default_rng(5)
    true = perturbed_model(rng)
    x, xd, xdd = workspace_states(model, 300, seed=4)
    force, moment = rng.normal(0.0, 300.0, (300, 3)), rng.normal(0.0, 80.0, (300, 3))
    f = inverse_dynamics_batch(true, x, xd, xdd, force, moment, WrenchFrame.BASE).f
    f += rng.normal(0.0, 1e-9, f.shape)  # keeps the per-leg weights finite
    result = identify(model, x, xd, xdd, f, force, moment, WrenchFrame.BASE,
                      consistent=False)
    truth = result.base.values(standard_parameters(true))
    assert result.estimate == pytest.approx(truth, rel=1e-6, abs=1e-9)


# ---- Errors --------------------------------------------------------------------------

def test_static_data_are_ill_conditioned_and_name_the_parameters(model: Model) -> None:
    """A static pose excites only gravity: the error names the parameters it misses."""
    n = 200
    x = np.tile(model.home_pose, (n, 1))
    zero = np.zeros((n, 5))
    f = inverse_dynamics_batch(model, x, zero, zero).f
    with pytest.raises(IdentificationError) as info:
        identify(model, x, zero, zero, f)
    err = info.value
    assert err.code == IdentificationErrorCode.ILL_CONDITIONED
    for name in ('platform.I_xx', 'ups_cylinder.I_t', 'leg1.viscous', 'leg5.coulomb',
                 'leg3.rotor_inertia'):
        assert name in err.parameters and name in str(err)
    assert 'platform.m' not in err.parameters  # gravity alone excites the total mass


def test_nan_and_malformed_data_give_clear_errors(model: Model) -> None:
    """NaN/inf, wrong shapes, too few and invalid samples each have their code."""
    x, xd, xdd = workspace_states(model, 100, seed=6)
    f = inverse_dynamics_batch(model, x, xd, xdd).f
    bad = f.copy()
    bad[17, 2] = np.nan
    with pytest.raises(IdentificationError) as info:
        identify(model, x, xd, xdd, bad)
    assert info.value.code == IdentificationErrorCode.NAN_IN_DATA
    assert info.value.samples == (17,) and 'in f at 1 of 100 samples' in str(info.value)
    with pytest.raises(IdentificationError) as info:
        identify(model, x, xd, xdd, f[:, :4])
    assert info.value.code == IdentificationErrorCode.BAD_INPUT
    with pytest.raises(IdentificationError) as info:
        identify(model, x[:20], xd[:20], xdd[:20], f[:20])
    assert info.value.code == IdentificationErrorCode.TOO_FEW_SAMPLES
    far = x.copy()
    far[3, 2] = 1.6  # every leg beyond its stroke
    with pytest.raises(IdentificationError) as info:
        identify(model, far, xd, xdd, f)
    assert info.value.code == IdentificationErrorCode.INVALID_SAMPLES
    assert info.value.samples == (3,)
