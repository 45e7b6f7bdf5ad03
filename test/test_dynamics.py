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
"""Properties of the inverse dynamics: spec examples, symmetry, statics, linearity, flags."""

import math

from conftest import random_states, random_valid_states
from hypothesis import given, settings, strategies as st
import numpy as np
from pm5dyn_ros.core import (
    ConstraintError, default_model, InvalidInputError, inverse_dynamics,
    inverse_dynamics_batch, Model, model_from_parameters, SingularityError, Status,
    StrokeLimitError, WrenchFrame,
)
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
import pytest
import reference_dynamics as rd

# The paper's example (docs/model.md §12): case, t, f1..f5, tau_c.
SPEC_TABLE = [
    ('a', 0.0, (2391.7244, -1124.4047, 663.5404, 663.5404, -1124.4047), 0.0000),
    ('a', math.pi / 4, (1312.7650, 101.6677, 269.7688, 841.2423, -1003.7395), 45.0277),
    ('b', math.pi / 4, (795.5210, 543.2958, 237.2573, 1364.6425, -1161.5819), 76.6073),
]


@pytest.mark.parametrize('case, t, f_expected, tau_expected', SPEC_TABLE)
def test_spec_worked_examples(model: Model, case, t, f_expected, tau_expected) -> None:
    """The spec's worked examples, to the table's 4 decimals."""
    load = LOAD_CASES[case]
    x, xd, xdd = (a[0] for a in circle_trajectory(np.array([t])))
    res = inverse_dynamics(model, x, xd, xdd, load.force, load.moment)
    np.testing.assert_allclose(res.f, f_expected, rtol=0, atol=5e-5)
    assert res.tau_c == pytest.approx(tau_expected, abs=5e-5)


def test_paper_case_a_symmetry_at_t0(model: Model) -> None:
    """At t = 0 of case (a): f2 = f5, f3 = f4, tau_c = 0 (mirror symmetry, docs/model.md §12)."""
    res = inverse_dynamics(model, *(a[0] for a in circle_trajectory(np.array([0.0]))))
    assert res.f[1] == pytest.approx(res.f[4], abs=1e-9)
    assert res.f[2] == pytest.approx(res.f[3], abs=1e-9)
    assert abs(res.tau_c) < 1e-9


def test_statics_equal_potential_energy_gradient(model: Model, ref_model: dict) -> None:
    """At rest, J_x^T f = grad V with V = -sum m g . c (both by finite differences)."""
    g = np.array(model.gravity)
    h = 1e-6

    def potential(x):
        bodies = rd.reference_kinematics(ref_model, x, np.zeros(5), np.zeros(5))['bodies']
        return -sum(b['m'] * g @ b['c'] for b in bodies)

    for x, _, _ in random_valid_states(model, seed=21, count=15):
        zero = np.zeros(5)
        res = inverse_dynamics(model, x, zero, zero)
        grad, jac = np.empty(5), np.empty((5, 5))
        for j in range(5):
            step = np.zeros(5)
            step[j] = h
            grad[j] = (potential(x + step) - potential(x - step)) / (2 * h)
            jac[:, j] = (inverse_dynamics(model, x + step, zero, zero).l
                         - inverse_dynamics(model, x - step, zero, zero).l) / (2 * h)
        f_static = np.linalg.solve(jac.T, grad)
        np.testing.assert_allclose(res.f, f_static, rtol=0,
                                   atol=1e-5 * np.abs(f_static).max())


def test_forces_are_affine_in_the_external_wrench(model: Model) -> None:
    """f(w1 + w2) - f(0) = (f(w1) - f(0)) + (f(w2) - f(0)), in both frames."""
    rng = np.random.default_rng(22)
    for x, xd, xdd in random_valid_states(model, seed=22, count=20):
        for frame in WrenchFrame:
            w1, w2 = rng.normal(0, 200, 6), rng.normal(0, 200, 6)

            def f(w):
                res = inverse_dynamics(model, x, xd, xdd, w[:3], w[3:], frame)
                return np.append(res.f, res.tau_c)
            base = f(np.zeros(6))
            np.testing.assert_allclose(f(w1 + w2) - base, (f(w1) - base) + (f(w2) - base),
                                       atol=1e-9 * np.abs(base).max())
            np.testing.assert_allclose(f(3.0 * w1) - base, 3.0 * (f(w1) - base),
                                       atol=1e-9 * np.abs(base).max())


def test_batch_equals_single_sample(model: Model) -> None:
    """The batch path gives the single-sample numbers (rounding only) and flags."""
    states = list(random_states(seed=23, count=400))
    x, xd, xdd = (np.array(a) for a in zip(*states))
    rng = np.random.default_rng(23)
    force, moment = rng.normal(0, 200, (400, 3)), rng.normal(0, 50, (400, 3))
    x[5, 2] = np.nan                     # an invalid input in the batch
    x[6, 2] = 2.0                        # a pose outside the strokes
    batch = inverse_dynamics_batch(model, x, xd, xdd, force, moment, WrenchFrame.BASE)
    assert batch.valid.sum() > 100 and (~batch.valid).sum() > 2
    for i in range(400):
        one = inverse_dynamics(model, x[i], xd[i], xdd[i], force[i], moment[i],
                               WrenchFrame.BASE)
        assert int(one.status) == int(batch.status[i])
        # Moments come out of cancelling leg moments: their scale is forces x 0.3 m.
        moment_scale = 0.3 * np.abs(one.f).max() if one.valid else 0.0
        for name in ('f', 'f_rigid', 'tau_c', 'tau_c_vec', 'upu_moment', 'gamma', 'gamma_d',
                     'gamma_dd', 'l', 'ld', 'ldd', 'cond', 'stroke_margin'):
            a, b = np.asarray(getattr(one, name)), np.asarray(getattr(batch, name)[i])
            scale = np.abs(a).max() if np.isfinite(a).all() else 0.0
            if name in ('tau_c', 'tau_c_vec', 'upu_moment'):
                scale = max(scale, moment_scale)
            np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * scale, equal_nan=True,
                                       err_msg=f'{name} of sample {i}')
    assert batch.status[5] == Status.INVALID_INPUT
    assert batch.status[6] & Status.STROKE_LIMIT


def test_batch_with_per_sample_wrench_frames(model: Model) -> None:
    """A bool frame mask gives each sample the result of its own frame."""
    states = random_valid_states(model, seed=24, count=50)
    x, xd, xdd = (np.array(a) for a in zip(*states))
    rng = np.random.default_rng(24)
    force, moment = rng.normal(0, 200, (50, 3)), rng.normal(0, 50, (50, 3))
    mask = rng.random(50) < 0.5
    mixed = inverse_dynamics_batch(model, x, xd, xdd, force, moment, mask)
    base = inverse_dynamics_batch(model, x, xd, xdd, force, moment, WrenchFrame.BASE)
    plat = inverse_dynamics_batch(model, x, xd, xdd, force, moment, WrenchFrame.PLATFORM)
    np.testing.assert_array_equal(mixed.f[mask], plat.f[mask])
    np.testing.assert_array_equal(mixed.f[~mask], base.f[~mask])
    assert not np.allclose(plat.f, base.f)
    with pytest.raises(ValueError, match='bool array'):
        inverse_dynamics_batch(model, x, xd, xdd, force, moment, mask[:10])


def test_stroke_violation_is_flagged_with_leg_and_excess(model: Model) -> None:
    """A pose beyond the strokes is flagged; raise_for_status names leg and excess."""
    res = inverse_dynamics(model, (0.0, 0.0, 1.45, 0.0, 0.0), np.zeros(5), np.zeros(5))
    assert res.status & Status.STROKE_LIMIT and not res.valid
    assert np.isnan(res.f).all() and np.isfinite(res.l).all()
    with pytest.raises(StrokeLimitError) as err:
        res.raise_for_status()
    leg = int(np.argmin(res.stroke_margin)) + 1
    assert err.value.leg == leg
    assert err.value.excess == pytest.approx(res.l[leg - 1] - 1.40)
    assert f'leg {leg}' in str(err.value)


def test_singularity_is_flagged(model: Model) -> None:
    """A near-singular pose inside the strokes (found by a workspace scan) is SINGULAR."""
    x = (0.21188488, 0.03063436, 1.06908896, 0.03319549, -0.91537095)
    res = inverse_dynamics(model, x, np.zeros(5), np.zeros(5))
    assert res.cond > 1e5
    assert res.status == Status.SINGULAR and (res.stroke_margin > 0).all()
    assert np.isnan(res.f).all()
    stricter = model_from_parameters({'model.geometry.max_condition_number': 40.0})
    tilted = inverse_dynamics(stricter, (0.1, 0.1, 1.1, 0.3, 0.3), np.zeros(5), np.zeros(5))
    assert tilted.status == (Status.SINGULAR if tilted.cond > 40.0 else Status.OK)
    with pytest.raises(SingularityError) as err:
        res.raise_for_status(model)
    with pytest.raises(SingularityError) as err:
        res.raise_for_status(model)
    assert err.value.condition_number == pytest.approx(res.cond)


def test_unsolvable_constraint_is_flagged() -> None:
    """No gamma with |gamma| < pi/2 (tilted u5, large alpha), and UPU gimbal lock."""
    tilted = model_from_parameters(
        {'model.geometry.upu_platform_axis': (math.cos(0.6), 0.0, math.sin(0.6))})
    x = (0.10956935, 0.0855963, 0.96415983, 1.40471071, -0.20381963)  # from a scan
    for res in (inverse_dynamics(tilted, x, np.zeros(5), np.zeros(5)),
                inverse_dynamics_batch(tilted, np.array([x]), np.zeros((1, 5)),
                                       np.zeros((1, 5)))):
        assert np.all(res.status & Status.CONSTRAINT_UNSOLVABLE)
        assert np.isnan(res.f).all() and np.isnan(res.l).all()
    with pytest.raises(ConstraintError):
        inverse_dynamics(tilted, x, np.zeros(5), np.zeros(5)).raise_for_status()
    vertical_u1 = model_from_parameters({'model.geometry.upu_base_axis': (0.0, 0.0, 1.0)})
    for dx in (0.0, 0.01):  # leg 1 exactly along u1, and 0.6 deg away from it
        res = inverse_dynamics(vertical_u1, (0.25 + dx, 0, 0.98, 0, 0), np.zeros(5),
                               np.zeros(5))
        assert res.status & Status.CONSTRAINT_UNSOLVABLE
    fine = inverse_dynamics(vertical_u1, (0.28, 0, 0.98, 0, 0), np.zeros(5), np.zeros(5))
    assert fine.valid


def test_non_finite_input_is_flagged(model: Model) -> None:
    """A NaN or inf anywhere gives INVALID_INPUT and NaN outputs, never an exception."""
    for bad in (math.nan, math.inf, -math.inf):
        res = inverse_dynamics(model, (0, 0, 1, 0, 0), (0, 0, 0, bad, 0), np.zeros(5))
        assert res.status == Status.INVALID_INPUT
        assert np.isnan(res.f).all() and math.isnan(res.tau_c)
        with pytest.raises(InvalidInputError):
            res.raise_for_status()
    res = inverse_dynamics(model, (0, 0, 1, 0, 0), np.zeros(5), np.zeros(5),
                           moment=(0, math.nan, 0))
    assert res.status == Status.INVALID_INPUT


def test_wrong_shapes_raise_value_error(model: Model) -> None:
    """Programming errors (wrong lengths) are ValueError with the shapes named."""
    with pytest.raises(ValueError, match='5 numbers'):
        inverse_dynamics(model, (0, 0, 1, 0), np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match=r'shape \(N, 5\)'):
        inverse_dynamics_batch(model, np.zeros((3, 4)), np.zeros((3, 5)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match='same length'):
        inverse_dynamics_batch(model, np.zeros((3, 5)), np.zeros((2, 5)), np.zeros((3, 5)))


@pytest.mark.parametrize('args,words', [
    ((np.zeros((1, 5)), np.zeros(5), np.zeros(5)), 'x must be 5 numbers (a 1-D sequence), '
     'got an array of shape (1, 5); for many samples use inverse_dynamics_batch'),
    ((None, np.zeros(5), np.zeros(5)), 'x must be 5 numbers, got None'),
    (((0, 0, 1, 0, 0), (0,) * 6, (0,) * 4), 'xd must be 5 numbers, got 6'),
    (((0, 0, 1, 0, 0), (0,) * 5, 'abcde'), "xdd must be 5 numbers, got 'abcde'"),
    (((0, 0, 1, 0, 0), (0,) * 5, (0,) * 5, (1.0, 2.0)), 'force must be 3 numbers, got 2'),
])
def test_a_bad_single_sample_argument_is_named(model: Model, args: tuple, words: str) -> None:
    """Which argument, what it got: no numpy TypeError, no 'NoneType is not iterable'."""
    with pytest.raises(ValueError) as exc:
        inverse_dynamics(model, *args)
    assert words in str(exc.value)


finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), finite)


@settings(max_examples=300, deadline=None)
@given(x=st.tuples(*[st.floats(-3, 3)] * 5), xd=st.tuples(*[finite] * 5),
       xdd=st.tuples(*[finite] * 5), w=st.tuples(*[finite] * 6))
def test_any_finite_state_gives_flags_or_finite_outputs(x, xd, xdd, w) -> None:
    """Over arbitrary finite states: no exception; valid results are finite."""
    model = default_model()
    res = inverse_dynamics(model, x, xd, xdd, w[:3], w[3:])
    if res.valid:
        for v in (res.f, res.tau_c, res.upu_moment, res.l, res.ld, res.ldd, res.gamma_dd):
            assert np.isfinite(v).all()
        assert res.cond <= model.max_condition_number
        assert (res.stroke_margin >= 0).all()
    else:
        assert np.isnan(res.f).all()
        with pytest.raises(Exception) as err:
            res.raise_for_status(model)
        assert err.type.__module__ == 'pm5dyn_ros.core.errors'


@settings(max_examples=200, deadline=None)
@given(x=st.tuples(*[anything] * 5), xd=st.tuples(*[anything] * 5),
       xdd=st.tuples(*[anything] * 5))
def test_any_input_never_raises_and_batch_agrees(x, xd, xdd) -> None:
    """Arbitrary floats incl. NaN/inf/huge: flags, never an exception; batch agrees."""
    model = default_model()
    res = inverse_dynamics(model, x, xd, xdd)
    batch = inverse_dynamics_batch(model, np.array([x]), np.array([xd]), np.array([xdd]))
    assert int(res.status) == int(batch.status[0])
    assert res.valid == bool(batch.valid[0])
    if res.valid:
        assert np.isfinite(res.f).all()
