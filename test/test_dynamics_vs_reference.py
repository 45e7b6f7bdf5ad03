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
The core against the independent Newton-Euler reference (docs/model.md §12, docs/validation.md).

The reference (test/reference_dynamics.py) shares no code with pm5dyn_ros: its own
kinematics by Taylor-jet arithmetic, and a Newton-Euler solve of all 78 joint reactions.
"""

import math

from conftest import random_valid_states
import numpy as np
from pm5dyn_ros.core import (
    inverse_dynamics, Model, model_from_parameters, model_parameters, WrenchFrame,
)
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
import pytest
import reference_dynamics as rd

RTOL = 1e-6


def assert_close_to_reference(res, ref) -> None:
    """Check that f and M_1 (hence tau_c) agree to RTOL relative to their magnitudes."""
    f_scale = np.abs(ref['f']).max()
    assert np.abs(res.f - ref['f']).max() <= RTOL * f_scale
    # Moments scale with forces times the platform size (0.3 m).
    m_scale = max(np.abs(ref['M1']).max(), 0.3 * f_scale)
    assert np.abs(res.upu_moment - ref['M1']).max() <= RTOL * m_scale
    assert abs(res.tau_c - ref['tau_c']) <= RTOL * m_scale
    np.testing.assert_allclose(res.l, ref['l'], rtol=1e-12)
    np.testing.assert_allclose(res.ld, ref['ld'], rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.ldd, ref['ldd'], rtol=0, atol=1e-9)
    assert res.gamma == pytest.approx(ref['gamma'], abs=1e-10)
    assert res.gamma_d == pytest.approx(ref['gammad'], abs=1e-9)
    assert res.gamma_dd == pytest.approx(ref['gammadd'], abs=1e-8)


def test_random_states_agree_with_reference(model: Model, ref_model: dict) -> None:
    """300 random valid states, each with a random external wrench in {B}."""
    rng = np.random.default_rng(7)
    for x, xd, xdd in random_valid_states(model, seed=1, count=300):
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        res = inverse_dynamics(model, x, xd, xdd, force, moment, WrenchFrame.PLATFORM)
        assert res.valid
        assert_close_to_reference(res, rd.reference_inverse_dynamics(
            ref_model, x, xd, xdd, force, moment))


def test_base_frame_wrench_agrees_with_reference(model: Model, ref_model: dict) -> None:
    """A wrench given in {A} about O_A equals the same wrench given in {B} about O_B."""
    rng = np.random.default_rng(8)
    for x, xd, xdd in random_valid_states(model, seed=2, count=40):
        force_b, moment_b = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd, force_b, moment_b)
        rot, p = ref['R'], ref['p']
        force_a = rot @ force_b
        moment_a = rot @ moment_b + np.cross(p, force_a)
        res = inverse_dynamics(model, x, xd, xdd, force_a, moment_a, WrenchFrame.BASE)
        assert_close_to_reference(res, ref)


@pytest.mark.parametrize('case', ['a', 'b', 'c'])
def test_paper_trajectory_agrees_with_reference(model: Model, ref_model: dict,
                                                case: str) -> None:
    """The paper's three load cases over one revolution (docs/model.md §12)."""
    load = LOAD_CASES[case]
    t = np.linspace(0.0, math.pi, 25)
    xs, xds, xdds = circle_trajectory(t)
    for x, xd, xdd in zip(xs, xds, xdds):
        res = inverse_dynamics(model, x, xd, xdd, load.force, load.moment)
        assert res.valid
        assert_close_to_reference(res, rd.reference_inverse_dynamics(
            ref_model, x, xd, xdd, load.force, load.moment))


def test_power_balance(model: Model, ref_model: dict) -> None:
    """
    Check the power balance sum f_k ldot_k + P_ext + P_grav = dE_kin/dt at every sample.

    The energy terms come from the reference's own kinematics, the forces from the core.
    """
    rng = np.random.default_rng(9)
    for x, xd, xdd in random_valid_states(model, seed=3, count=60):
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        res = inverse_dynamics(model, x, xd, xdd, force, moment)
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd, force, moment)
        actuator_power = float(res.f @ res.ld)
        lhs = actuator_power + ref['external_power'] + ref['gravity_power']
        scale = np.abs(res.f * res.ld).sum() + abs(ref['gravity_power']) + 1.0
        assert lhs == pytest.approx(ref['kinetic_energy_rate'], abs=1e-9 * scale)


def test_upu_moment_body_equilibrium(model: Model, ref_model: dict) -> None:
    """M_1 . w = 0 exactly and M_1 . u2 = -d/dt(H_cross) . u2 (docs/model.md §6)."""
    for x, xd, xdd in random_valid_states(model, seed=4, count=60):
        res = inverse_dynamics(model, x, xd, xdd)
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd)
        scale = np.abs(res.f).max() * 0.3
        assert abs(res.upu_moment @ ref['w']) <= 1e-9 * scale
        assert res.upu_moment @ ref['u2'] == pytest.approx(-ref['cross_hdot_u2'],
                                                           abs=1e-9 * scale)
        np.testing.assert_allclose(res.tau_c_vec, res.tau_c * ref['n_c'], atol=1e-9 * scale)


def test_drive_terms_agree_with_reference(ref_model: dict) -> None:
    """Friction and reflected rotor inertia add exactly the documented terms."""
    params = {'model.actuators.viscous': (100.0, 200.0, 300.0, 400.0, 500.0),
              'model.actuators.coulomb': (20.0, 30.0, 40.0, 50.0, 60.0),
              'model.actuators.rotor_inertia': (1e-4, 2e-4, 3e-4, 4e-4, 5e-4)}
    model = model_from_parameters(params)
    ref_cfg = rd.model_from_dict(_nested(model_parameters(model)))
    for x, xd, xdd in random_valid_states(model, seed=5, count=30):
        res = inverse_dynamics(model, x, xd, xdd)
        ref = rd.reference_inverse_dynamics(ref_cfg, x, xd, xdd)
        np.testing.assert_allclose(res.f, ref['f_total'], rtol=RTOL,
                                   atol=RTOL * np.abs(ref['f_total']).max())
        np.testing.assert_allclose(res.f_rigid, ref['f'], rtol=RTOL,
                                   atol=RTOL * np.abs(ref['f']).max())


def test_non_default_model_agrees_with_reference() -> None:
    """A model with another geometry, CoM offset and full inertia tensors."""
    params = {
        'model.platform.com': (0.01, -0.02, 0.05),
        'model.platform.inertia': (2.7, 1.9, 1.8, 0.05, -0.02, 0.03),
        'model.upu_cylinder.inertia': (1.25, 1.28, 0.06, 0.01, 0.0, 0.002),
        'model.upu_platform_cross.inertia': (0.003, 0.0025, 0.001, 0.0002, 0.0, 0.0001),
        'model.upu_base_cross.inertia': (0.004, 0.003, 0.0012, 0.0, 0.0003, 0.0),
        'model.geometry.upu_platform_axis': (math.cos(0.2), math.sin(0.2), 0.0),
        'model.geometry.platform_joints': (0.3, 0.0, 0.02, 0.26, 0.15, 0.0, -0.1, 0.28,
                                           0.0, -0.1, -0.28, 0.0, 0.26, -0.15, 0.0),
    }
    model = model_from_parameters(params)
    ref_cfg = rd.model_from_dict(_nested(model_parameters(model)))
    rng = np.random.default_rng(10)
    for x, xd, xdd in random_valid_states(model, seed=6, count=40):
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        res = inverse_dynamics(model, x, xd, xdd, force, moment)
        assert_close_to_reference(res, rd.reference_inverse_dynamics(
            ref_cfg, x, xd, xdd, force, moment))


def _nested(flat: dict) -> dict:
    """Turn dotted model parameters back into the YAML's nested mapping."""
    out: dict = {}
    for name, value in flat.items():
        parts = name.split('.')[1:]
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return out
