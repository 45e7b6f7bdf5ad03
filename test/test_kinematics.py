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
"""Exact kinematics against central finite differences (docs/model.md §3: no FD in the code)."""

import math

from conftest import random_valid_states
import numpy as np
from pm5dyn_ros.core import inverse_dynamics, Model, model_from_parameters
from pm5dyn_ros.core import kinematics as kin
import pytest
from scipy.spatial.transform import Rotation


def _along(x, xd, xdd, t):
    """Return the state at time t on the quadratic path x + xd t + xdd t^2 / 2."""
    return x + xd * t + 0.5 * xdd * t * t, xd + xdd * t, xdd


def test_gamma_and_leg_derivatives_match_finite_differences(model: Model) -> None:
    """gammadot, gammaddot, ldot, lddot equal central differences along a path."""
    h = 1e-4
    for x, xd, xdd in random_valid_states(model, seed=11, count=50):
        mid = inverse_dynamics(model, x, xd, xdd)
        plus = inverse_dynamics(model, *_along(x, xd, xdd, h))
        minus = inverse_dynamics(model, *_along(x, xd, xdd, -h))
        assert mid.gamma_d == pytest.approx((plus.gamma - minus.gamma) / (2 * h), abs=1e-7)
        fd2 = (plus.gamma - 2 * mid.gamma + minus.gamma) / h ** 2
        assert mid.gamma_dd == pytest.approx(fd2, abs=2e-5)
        np.testing.assert_allclose(mid.ld, (plus.l - minus.l) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(mid.ldd, (plus.l - 2 * mid.l + minus.l) / h ** 2,
                                   atol=2e-5)


def test_gamma_satisfies_constraint(model: Model) -> None:
    """(R u5) . (u1 x d_1) = 0 at the solved gamma, with |gamma| < pi/2 (docs/model.md §3)."""
    u1 = np.array(model.upu_base_axis)
    u5 = np.array(model.upu_platform_axis)
    for x, xd, xdd in random_valid_states(model, seed=12, count=100):
        res = inverse_dynamics(model, x, xd, xdd)
        rot = Rotation.from_euler('XYZ', [x[3], x[4], res.gamma]).as_matrix()
        d1 = x[:3] + rot @ np.array(model.platform_joints[0]) - model.base_joints[0]
        assert abs((rot @ u5) @ np.cross(u1, d1)) < 1e-12
        assert abs(res.gamma) < math.pi / 2
        assert res.l[0] == pytest.approx(np.linalg.norm(d1), abs=1e-12)


def test_gamma_is_the_root_nearest_zero() -> None:
    """With a tilted platform axis the constraint has two roots; take the nearer to 0."""
    model = model_from_parameters(
        {'model.geometry.upu_platform_axis': (math.cos(0.4), math.sin(0.4), 0.0)})
    x = np.array([0.03, 0.05, 1.0, 0.1, -0.1])
    res = inverse_dynamics(model, x, np.zeros(5), np.zeros(5))
    grid = np.linspace(-math.pi, math.pi, 20001)
    u1, u5 = np.array(model.upu_base_axis), np.array(model.upu_platform_axis)
    vals = []
    for g in grid:
        rot = Rotation.from_euler('XYZ', [x[3], x[4], g]).as_matrix()
        d1 = x[:3] + rot @ np.array(model.platform_joints[0]) - model.base_joints[0]
        vals.append((rot @ u5) @ np.cross(u1, d1))
    vals = np.array(vals)
    roots = grid[:-1][np.sign(vals[:-1]) != np.sign(vals[1:])]
    nearest = roots[np.argmin(np.abs(roots))]
    assert res.gamma == pytest.approx(nearest, abs=1e-3)
    assert len(roots) >= 2


def test_actuation_jacobian_matches_finite_differences(model: Model) -> None:
    """J_x (ldot = J_x xd) equals the central-difference Jacobian of l(x)."""
    h = 1e-6
    for x, xd, xdd in random_valid_states(model, seed=13, count=30):
        motion = kin.platform_motion(model, list(x), list(xd), list(xdd))
        jac = np.array(kin.actuation_jacobian(motion, kin.leg_kinematics(model, motion)))
        fd = np.empty((5, 5))
        for j in range(5):
            step = np.zeros(5)
            step[j] = h
            lp = inverse_dynamics(model, x + step, xd, xdd).l
            lm = inverse_dynamics(model, x - step, xd, xdd).l
            fd[:, j] = (lp - lm) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-7)
        np.testing.assert_allclose(jac @ xd, inverse_dynamics(model, x, xd, xdd).ld,
                                   atol=1e-12)


def test_platform_twist_matches_rotation_derivative(model: Model) -> None:
    """The omega of platform_motion equals vee(Rdot R^T) by central differences."""
    h = 1e-5
    for x, xd, xdd in random_valid_states(model, seed=14, count=30):
        def rot_at(t):
            m = kin.platform_motion(model, *[list(v) for v in _along(x, xd, xdd, t)])
            return np.array(m.rot), np.array(m.omega)
        r0, w0 = rot_at(0.0)
        rp, wp = rot_at(h)
        rm, wm = rot_at(-h)
        skew = (rp - rm) / (2 * h) @ r0.T
        np.testing.assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], w0, atol=1e-8)
        motion = kin.platform_motion(model, list(x), list(xd), list(xdd))
        np.testing.assert_allclose(motion.omega_d, (wp - wm) / (2 * h), atol=1e-6)
        ref_rot = Rotation.from_euler('XYZ', [x[3], x[4], motion.gamma]).as_matrix()
        np.testing.assert_allclose(r0, ref_rot, atol=1e-14)


def test_task_from_platform_inverts_platform_motion(model: Model) -> None:
    """Projecting the platform motion of a task state gives that task state back."""
    for x, xd, xdd in random_valid_states(model, seed=15, count=50):
        m = kin.platform_motion(model, list(x), list(xd), list(xdd))
        quat = Rotation.from_matrix(np.array(m.rot)).as_quat()  # x, y, z, w
        task = kin.task_from_platform(m.p, tuple(quat), m.vel, m.omega, m.acc, m.omega_d)
        np.testing.assert_allclose(task.x, x, atol=1e-12)
        np.testing.assert_allclose(task.xd, xd, atol=1e-11)
        np.testing.assert_allclose(task.xdd, xdd, atol=1e-10)
        assert task.gamma_cmd == pytest.approx(m.gamma, abs=1e-12)
        assert task.gamma_d_cmd == pytest.approx(m.gamma_d, abs=1e-11)


def test_paper_trajectory_has_gamma_zero(model: Model) -> None:
    """On the paper's trajectory gamma, its rate and acceleration vanish (docs/model.md §3)."""
    from pm5dyn_ros.paper import circle_trajectory
    from pm5dyn_ros.core import inverse_dynamics_batch
    res = inverse_dynamics_batch(model, *circle_trajectory(np.linspace(0, math.pi, 200)))
    assert res.valid.all()
    assert np.abs(res.gamma).max() < 1e-12
    assert np.abs(res.gamma_d).max() < 1e-12
    assert np.abs(res.gamma_dd).max() < 1e-12
