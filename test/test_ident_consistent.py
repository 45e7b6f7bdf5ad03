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
The physically consistent fit: the LMIs, its agreement with WLS, the sweep's cases.

The pseudo-inertia LMIs are checked against the model's own validity rules on random
models; the fit against the WLS estimate where that is consistent; a few cases of the
sweep benchmark (benchmarks/bench_ident_sweep.py, different seeds) as regression tests;
and one identification whose "measured" forces come from the independent Newton-Euler
reference (test/reference_dynamics.py), not from the kernel the regressor is built from.
"""

from conftest import requires
from ident_cases import random_machine, random_multisine, run_case, validation_states
import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics_batch, Model, model_from_parameters, model_parameters,
    ModelError,
)
from pm5dyn_ros.ident import identified_parameters, identify, standard_parameters
from pm5dyn_ros.ident.base import workspace_states
from pm5dyn_ros.ident.consistent import (
    ConsistentFitError, inactive_values, min_eigenvalue, pseudo_inertias,
)
from pm5dyn_ros.ident.identified_model import nested_parameters, wls_standard
from pm5dyn_ros.ident.regressor import IdentificationErrorCode, INDEX
import pytest
import reference_dynamics as rd


def _values(model: Model) -> np.ndarray:
    return np.concatenate([standard_parameters(model), inactive_values(model)])


def test_pseudo_inertias_are_positive_exactly_for_valid_bodies() -> None:
    """Every valid model passes the LMIs; a body violating a model rule fails them."""
    cad = default_model()
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = _values(random_machine(rng))
        for label, rows in pseudo_inertias(v):
            assert np.linalg.eigvalsh(np.array(rows))[0] > 0.0, label
    # The triangle inequality broken in the platform cross (I_zz > I_xx + I_yy), which
    # model_from_parameters refuses: its LMI fails, the others hold.
    params = dict(model_parameters(cad))
    params['model.upu_platform_cross.inertia'] = (0.001, 0.001, 0.0025, 0.0, 0.0, 0.0)
    with pytest.raises(ModelError):
        model_from_parameters(params)
    v = _values(cad)
    v[INDEX['upu_platform_cross.I_zz']] = 0.0025
    v[INDEX['upu_platform_cross.I_xx']] = 0.001
    v[INDEX['upu_platform_cross.I_yy']] = 0.001
    worst = {label: np.linalg.eigvalsh(np.array(rows))[0] for label, rows in pseudo_inertias(v)}
    assert worst['upu_platform_cross'] < 0.0
    assert all(e > 0.0 for label, e in worst.items() if label != 'upu_platform_cross')
    assert min_eigenvalue(v, _values(cad)) < 0.0 < min_eigenvalue(_values(cad), _values(cad))


@requires('cvxpy')  # the consistent fit
def test_consistent_estimate_equals_a_consistent_wls_estimate(model: Model) -> None:
    """
    Where the WLS standard vector is consistent, the fit returns it unchanged.

    (Drive terms whose true value is 0 are not such a case: noise makes their WLS
    estimates slightly negative, and the fit moves them to 0.)
    """
    params = dict(model_parameters(model))
    params['model.platform.mass'] = 118.0
    params['model.platform.com'] = (0.004, -0.002, 0.01)
    params['model.actuators.viscous'] = (300.0, 250.0, 280.0, 260.0, 310.0)
    params['model.actuators.coulomb'] = (40.0, 35.0, 30.0, 45.0, 38.0)
    params['model.actuators.rotor_inertia'] = (2e-5, 3e-5, 1e-5, 4e-5, 2e-5)
    true = model_from_parameters(params)  # the unseen parameters are CAD's, none on a bound
    rng = np.random.default_rng(1)
    x, xd, xdd = workspace_states(model, 600, seed=2)
    f = inverse_dynamics_batch(true, x, xd, xdd).f + rng.normal(0.0, 1e-3, (600, 5))
    result = identify(model, x, xd, xdd, f)
    assert result.consistent_error is None
    assert min_eigenvalue(np.concatenate([wls_standard(result), inactive_values(model)]),
                          _values(model)) > 1e-3  # well inside: the LMIs are inactive
    c = result.consistent
    assert c.distance < 1e-6  # sigmas of the WLS estimate
    assert np.abs(c.base - result.estimate).max() <= 1e-6 * result.std.max()
    assert c.moved == ()
    assert c.inactive == pytest.approx(dict(zip(c.inactive, inactive_values(model))))


@requires('cvxpy')  # the consistent fit
@pytest.mark.parametrize('seed, kind, expected', [
    (101, 'multisine', 'converged'), (104, 'circle+slow', 'converged'),
    (103, 'excitation', 'converged'), (102, 'circle+slow', 'ill_conditioned')])
def test_sweep_cases_converge_and_predict_within_half_the_noise(
        seed: int, kind: str, expected: str, excitation) -> None:
    """
    Cases of the sweep benchmark: random machine, trajectory, noise; 100 Hz, 30 s.

    Excited data converge and predict within 0.5 sigma; the others get the named "not
    excited" answer (seed 102: the circle and a slow multi-sine leave the platform
    cross's I_xx unexcited), never a failed fit.
    """
    from ident_cases import trajectory
    rng = np.random.default_rng(seed)
    true = random_machine(rng, drive=seed % 2 == 1)
    noise = float(rng.uniform(2.0, 20.0))
    states = trajectory(kind, rng, 100.0, 30.0, (excitation,))
    out = run_case(true, states, noise, rng, validation_states(rng))
    assert out.status == expected, out.message
    if expected == 'ill_conditioned':
        assert 'upu_platform_cross.I_xx' in out.message
        return
    assert out.validation_rms < 0.5 * noise, (out.validation_rms, noise)
    assert out.cad_rms > 2.0 * out.validation_rms


@requires('cvxpy')  # the consistent fit
def test_the_issue_recording_converges(model: Model) -> None:
    """
    Issue 19's case: every parameter 10-30 % off, a random 30 s multi-sine at 100 Hz.

    The old fit ran out of evaluations on this seed of the reproduction; the LMI fit
    converges, gives a valid model and predicts an unseen multi-sine within 0.5 sigma.
    """
    rng = np.random.default_rng(7)
    true = random_machine(rng, drive=False)
    traj = random_multisine(rng, 30.0, 8)
    x, xd, xdd = traj.sample(np.arange(3000) / 100.0)
    f = inverse_dynamics_batch(true, x, xd, xdd).f + rng.normal(0.0, 5.0, (3000, 5))
    result = identify(model, x, xd, xdd, f)
    assert result.consistent_error is None, result.consistent_error
    assert result.consistent.iterations < 60 and result.consistent.min_eigenvalue > 0.0
    ident = identified_parameters(result, model)
    xv = validation_states(rng)
    err = inverse_dynamics_batch(ident.model, *xv).f - inverse_dynamics_batch(true, *xv).f
    assert np.sqrt(np.mean(err ** 2)) < 2.5


@requires('cvxpy')  # the consistent fit
def test_cad_not_strictly_consistent_is_a_named_failure(model: Model) -> None:
    """A CAD model on the consistency boundary cannot anchor the fit: WLS stays."""
    params = dict(model_parameters(model))
    params['model.upu_platform_cross.inertia'] = (0.001, 0.001, 0.002, 0.0, 0.0, 0.0)
    flat = model_from_parameters(params)  # a flat disc: allowed, on the boundary
    x, xd, xdd = workspace_states(flat, 300, seed=4)
    f = inverse_dynamics_batch(flat, x, xd, xdd).f + np.random.default_rng(0).normal(
        0.0, 1.0, (300, 5))
    result = identify(flat, x, xd, xdd, f)
    err = result.consistent_error
    assert isinstance(err, ConsistentFitError) and result.consistent is None
    assert err.code == IdentificationErrorCode.NOT_CONVERGED and err.stage == 'setup'
    assert 'upu_platform_cross' in str(err) and '--params' in str(err)
    assert result.estimate.shape == (40,)  # the WLS result is kept
    with pytest.raises(ConsistentFitError):
        identified_parameters(result, flat)


@requires('cvxpy')  # the consistent fit
def test_identification_from_newton_euler_forces(model: Model, tmp_path) -> None:
    """
    The "measured" forces come from the independent Newton-Euler reference.

    So the regressor (built from the kernel) is tested against physics: the identified
    model must predict fresh reference forces of the same machine within 0.5 sigma.
    """
    rng = np.random.default_rng(11)
    true = random_machine(rng, drive=True)
    ref = rd.model_from_dict(nested_parameters(model_parameters(true))['model'])

    def measure(m: Model, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray) -> np.ndarray:
        assert m is true
        return np.array([rd.reference_inverse_dynamics(ref, *s)['f_total']
                         for s in zip(x, xd, xdd)])

    states = workspace_states(model, 500, seed=21)
    out = run_case(true, states, 2.0, rng, workspace_states(model, 200, seed=22), measure)
    assert out.status == 'converged', out.message
    assert out.validation_rms < 1.0, out
    assert out.cad_rms > 20.0 * out.validation_rms
