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
From a per-leg force residual to the external wrench (docs/monitor.md §2-4).

The virtual-work balance of the inverse dynamics (docs/model.md, paper eq. 50) is
J_x^T f = -T^T W: the actuator forces see a wrench w on the platform only through the
five generalized forces Q = T^T w (w = force F and moment M about O_B, in {A}), where

    T^T = [[I_3, g e3^T], [0, a^T], [0, b^T]],  a = e1 + G_3 e3,  b = e2 + G_4 e3,

g = (G_0, G_1, G_2) and G_j the gamma-rate gains (``PlatformMotion.gamma_rate_gain``).
An external wrench therefore adds r = -J_x^-T T^T w to the measured forces. T^T has a
one-dimensional null space, the UPU leg's constraint wrench: the moment direction
n_u = a x b (with the force -g (e3 . n_u)), which the UPU constraint torque carries and
no actuator feels. ``observable_wrench`` returns the wrench with no moment about n_u
that explains r exactly; ``tcp_force`` the least-squares force at a known tool centre
point (3 unknowns from 5 legs: observable), with the 2-norm condition number of its map.

Every function takes arrays with a leading shape () (one sample) or (N,) (a batch);
``pose_kinematics`` takes the pose as five Python floats or five (N,) arrays, as the
core's kinematics do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import kinematics as kin
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.vec3 import Scalar


@dataclass(slots=True)
class PoseKinematics:
    """
    The position kinematics of poses, leading shape () or (N,).

    l (..., 5): leg lengths; J (..., 5, 5): J_x, l_dot = J_x x_dot; rot (..., 3, 3): R;
    gain (..., 5): G_j; e2, e3 (..., 3): the Euler axes (e1 = x_A); ok (...,): the UPU
    constraint is solvable and its base U joint regular there.
    """

    l: np.ndarray  # noqa: E741 (the leg lengths' name in the docs)
    J: np.ndarray
    rot: np.ndarray
    gain: np.ndarray
    e2: np.ndarray
    e3: np.ndarray
    ok: np.ndarray


def pose_kinematics(model: Model, x: Sequence[Scalar]) -> PoseKinematics:
    """Return l, J_x, R, G, e2, e3 at the poses x = (X, Y, Z, alpha, beta)."""
    zero = 0.0 * x[0]
    rates = (zero,) * 5
    motion = kin.platform_motion(model, x, rates, rates)
    legs = kin.leg_kinematics(model, motion)
    rows = kin.actuation_jacobian(motion, legs)
    ok = np.asarray(motion.constraint_ok & kin.upu_gimbal_ok(model, legs[0]))
    _, e2, e3 = motion.axes
    if not kin.is_batch(x[0]):
        jac = np.array(rows)
        length, rot, gain, e2a, e3a = (np.array(v, dtype=np.float64) for v in (
            [leg.length for leg in legs], motion.rot, motion.gamma_rate_gain, e2, e3))
    else:  # fill sample-major arrays column by column (cheaper than stacking)
        n = np.shape(x[0])[0]
        jac, rot = np.empty((n, 5, 5)), np.empty((n, 3, 3))
        length, gain = np.empty((n, 5)), np.empty((n, 5))
        e2a, e3a = np.empty((n, 3)), np.empty((n, 3))
        for k in range(5):
            length[:, k], gain[:, k] = legs[k].length, motion.gamma_rate_gain[k]
            for j in range(5):
                jac[:, k, j] = rows[k][j]
        for i in range(3):
            e2a[:, i], e3a[:, i] = e2[i], e3[i]
            for j in range(3):
                rot[:, i, j] = motion.rot[i][j]
    return PoseKinematics(length, jac, rot, gain, e2a, e3a, ok)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a x b over the last axis (np.cross costs ~10x more on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def generalized_rows(pk: PoseKinematics) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (g, a, b) of T^T (module docstring): (..., 3) each."""
    g = pk.gain[..., 0:3]
    e1 = np.zeros_like(pk.e3)
    e1[..., 0] = 1.0
    a = e1 + pk.gain[..., 3:4] * pk.e3
    b = pk.e2 + pk.gain[..., 4:5] * pk.e3
    return g, a, b


def generalized_force(pk: PoseKinematics, residual: np.ndarray) -> np.ndarray:
    """Return Q = T^T w = -J_x^T r (..., 5) of the per-leg residual r (..., 5)."""
    return -np.einsum('...kj,...k->...j', pk.J, residual)


def observable_wrench(pk: PoseKinematics, residual: np.ndarray) -> np.ndarray:
    """
    Return the wrench (F, M) (..., 6) at O_B in {A} with T^T w = -J_x^T r, M . n_u = 0.

    M = alpha a + beta b solves the two moment rows (a . M, b . M) = (Q_3, Q_4); then
    F = Q_0..2 - g (e3 . M). Adding any multiple of the null screw (``null_wrench``)
    explains r as well: that is the component the actuators cannot see.
    """
    q = generalized_force(pk, residual)
    g, a, b = generalized_rows(pk)
    aa, ab, bb = (np.einsum('...i,...i->...', u, v) for u, v in ((a, a), (a, b), (b, b)))
    det = aa * bb - ab * ab
    alpha = (bb * q[..., 3] - ab * q[..., 4]) / det
    beta = (aa * q[..., 4] - ab * q[..., 3]) / det
    moment = alpha[..., None] * a + beta[..., None] * b
    m3 = np.einsum('...i,...i->...', pk.e3, moment)
    force = q[..., 0:3] - g * m3[..., None]
    return np.concatenate((force, moment), axis=-1)


def null_wrench(pk: PoseKinematics) -> np.ndarray:
    """Return the unit-moment null screw of T^T (..., 6): (-g (e3 . n_u), n_u)."""
    g, a, b = generalized_rows(pk)
    n = _cross(a, b)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    m3 = np.einsum('...i,...i->...', pk.e3, n)
    return np.concatenate((-g * m3[..., None], n), axis=-1)


def tcp_force_map(pk: PoseKinematics, tcp: Sequence[float]) -> np.ndarray:
    """
    Return B (..., 5, 3) with r = B F for a force F ({A}) at the TCP (in {B}).

    The wrench at O_B of F at rho = R p_tcp is (F, rho x F); its generalized force is
    A F with A = [[I + g c^T], (a x rho)^T, (b x rho)^T], c = e3 x rho, so B = -J_x^-T A.
    """
    rho = np.einsum('...ij,j->...i', pk.rot, np.asarray(tcp, dtype=np.float64))
    g, a, b = generalized_rows(pk)
    c_ab = _cross(np.stack((pk.e3, a, b), axis=-2), rho[..., None, :])  # c, a x rho, b x rho
    top = np.eye(3) + g[..., :, None] * c_ab[..., 0:1, :]
    amat = np.concatenate((top, c_ab[..., 1:3, :]), axis=-2)
    return -np.linalg.solve(np.swapaxes(pk.J, -1, -2), amat)


def tcp_force(pk: PoseKinematics, tcp: Sequence[float],
              residual: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (F (..., 3) in {A}, cond (...,)): the least-squares TCP force of r (..., 5).

    F = (B^T B)^-1 B^T r minimises the per-leg force misfit |r - B F| (the maximum
    likelihood estimate for equal, independent noise on the five legs); cond is the
    2-norm condition number of B, sqrt(lambda_max / lambda_min) of B^T B (inf where B
    loses rank). For many samples the 3x3 inverse and eigenvalues are closed forms
    (vectorised); for a few, LAPACK's (cheaper than the closed forms' many small calls).
    """
    bmat = tcp_force_map(pk, tcp)
    s = np.einsum('...ki,...kj->...ij', bmat, bmat)
    btr = np.einsum('...ki,...k->...i', bmat, residual)
    with np.errstate(divide='ignore', invalid='ignore'):
        if s.ndim == 2 or s.shape[0] <= 64:
            eig = np.linalg.eigvalsh(s)
            low, high = eig[..., 0], eig[..., -1]
            try:
                force = np.linalg.solve(s, btr[..., None])[..., 0]
            except np.linalg.LinAlgError:
                force = np.full(btr.shape, np.nan)
        else:
            rows = (s[..., 1, :], s[..., 2, :], s[..., 0, :])
            adj = _cross(np.stack(rows, axis=-2),
                         np.stack((s[..., 2, :], s[..., 0, :], s[..., 1, :]), axis=-2))
            adj = np.swapaxes(adj, -1, -2)  # adj(S) = cof(S)^T, cofactor rows = crosses
            det = np.einsum('...i,...i->...', s[..., 0, :], adj[..., :, 0])
            force = np.einsum('...ij,...j->...i', adj, btr) / det[..., None]
            low, high = _extreme_eigenvalues(s)
        cond = np.sqrt(high / low)
    return force, np.where(low > 0.0, cond, np.inf)


def _extreme_eigenvalues(s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return the smallest and largest eigenvalues of symmetric 3x3 matrices (Smith 1961)."""
    q = np.trace(s, axis1=-2, axis2=-1) / 3.0
    off = s[..., 0, 1] ** 2 + s[..., 0, 2] ** 2 + s[..., 1, 2] ** 2
    diag = [s[..., i, i] - q for i in range(3)]
    p = np.sqrt((diag[0] ** 2 + diag[1] ** 2 + diag[2] ** 2 + 2.0 * off) / 6.0)
    with np.errstate(divide='ignore', invalid='ignore'):
        shifted = (s - q[..., None, None] * np.eye(3)) / p[..., None, None]
        half_det = 0.5 * np.linalg.det(shifted)
    phi = np.arccos(np.clip(np.where(np.isfinite(half_det), half_det, 0.0), -1.0, 1.0)) / 3.0
    high = np.where(p > 0.0, q + 2.0 * p * np.cos(phi), q)
    low = np.where(p > 0.0, q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0), q)
    return low, high
