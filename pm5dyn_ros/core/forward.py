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
Forward kinematics, mass matrix and forward dynamics (docs/twin.md).

Everything here is derived from the inverse dynamics kernel (``inverse_dynamics_batch``),
not from a second model, so the forward and inverse problems cannot disagree:

- The leg rates are linear in the task rates, l_dot = J_x x_dot, so a batch row with
  x_dot = e_j returns column j of J_x in ``ld`` (exactly, not a finite difference).
- The actuator forces are affine in the task accelerations,

      f = A(x) x_ddot + b(x, x_dot, wrench),

  rigid bodies, viscous and Coulomb friction (functions of l_dot only) and reflected rotor
  inertia (m_r l_ddot with l_ddot = J_x x_ddot + c) included. Rows with x_ddot = 0 and
  x_ddot = e_j give b = ID(x, x_dot, 0) and A[:, j] = ID(x, x_dot, e_j) - b, exact by
  linearity, and c = l_ddot(x, x_dot, 0).

Forward kinematics is Newton's method on l(x) = l* with dl/dx = J_x; forward dynamics
solves A x_ddot = f - b. Invalid states never raise: they get a status and NaN.

Why one module of ~530 lines: FK, the mass matrices, FD and the energies all build on
the same kernel rows (``dynamics_terms``, ``leg_lengths_and_jacobian``).
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Optional, Sequence, Tuple, Union

import numpy as np
from pm5dyn_ros.core import kinematics as kin
from pm5dyn_ros.core.dynamics import inverse_dynamics_batch
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.result import Status, status_ok, WrenchFrame

ArrayOrFloat = Union[np.ndarray, float]
#: Default FK tolerance on max_k |l_k(x) - l*_k| (m) and iteration limit.
FK_TOLERANCE = 1e-13
FK_MAX_ITERATIONS = 50
#: Largest Newton step of FK per iteration: position (m), angles (rad).
FK_MAX_STEP = (0.05, 0.1)
_FK_HALVINGS = 12
_UNIT_ACCELERATIONS = np.vstack([np.zeros(5), np.eye(5)])
_GARBAGE = int(Status.INVALID_INPUT | Status.CONSTRAINT_UNSOLVABLE | Status.NON_FINITE_OUTPUT)


class FKStatus(enum.IntFlag):
    """
    Why a forward-kinematics result is not valid (0 = converged, valid).

    The bits shared with ``Status`` have the same values and meanings.
    """

    OK = 0
    INVALID_INPUT = 1          # NaN/inf in the lengths or the guess
    CONSTRAINT_UNSOLVABLE = 2  # the guess (start) has no UPU solution
    STROKE_LIMIT = 4           # a requested length is outside [stroke_min, stroke_max]
    SINGULAR = 8               # J_x singular on the way, or cond > limit at the solution
    NO_CONVERGENCE = 32        # residual above tolerance after the iterations


@dataclass(slots=True)
class ForwardKinematicsResult:
    """
    Forward kinematics of one sample (shape ()) or of N samples (leading shape (N,)).

    x: task coordinates (X, Y, Z, alpha, beta) (m, rad); gamma: from the UPU constraint;
    status: ``FKStatus``; iterations: Newton iterations used; residual: max_k
    |l_k(x) - l*_k| (m); cond: 1-norm condition number of J_x at x. x and gamma are NaN
    for INVALID_INPUT, CONSTRAINT_UNSOLVABLE and NO_CONVERGENCE, kept (with the flag)
    for STROKE_LIMIT and SINGULAR.
    """

    x: np.ndarray
    gamma: ArrayOrFloat
    status: Union[FKStatus, np.ndarray]
    iterations: Union[int, np.ndarray]
    residual: ArrayOrFloat
    cond: ArrayOrFloat

    @property
    def valid(self) -> Union[bool, np.ndarray]:
        """Return True where the status is 0."""
        if isinstance(self.status, np.ndarray):
            return self.status == 0
        return self.status == FKStatus.OK


@dataclass(slots=True)
class DynamicsTerms:
    """
    The affine dynamics f = A x_ddot + b and l_ddot = J_x x_ddot + c at N states.

    A, J (N, 5, 5); b, c, l, ld, stroke_margin (N, 5); gamma, gamma_d, cond (N,);
    status (N,) ``Status`` codes (OR over the rows that built the sample). For an invalid
    sample A, b, J, c are NaN (l, ld, stroke_margin, cond kept as the inverse dynamics
    keeps them).
    """

    A: np.ndarray
    b: np.ndarray
    J: np.ndarray
    c: np.ndarray
    l: np.ndarray
    ld: np.ndarray
    gamma: np.ndarray
    gamma_d: np.ndarray
    cond: np.ndarray
    stroke_margin: np.ndarray
    status: np.ndarray


@dataclass(slots=True)
class ForwardDynamicsResult:
    """
    x_ddot = A^-1 (f - b) for one sample (shape ()) or N samples (leading (N,)).

    xdd: task accelerations; l, ld: leg lengths and rates of the state; gamma, gamma_d;
    cond; stroke_margin; status: ``Status`` flags (0 valid). xdd is NaN where invalid.
    """

    xdd: np.ndarray
    l: np.ndarray
    ld: np.ndarray
    gamma: ArrayOrFloat
    gamma_d: ArrayOrFloat
    cond: ArrayOrFloat
    stroke_margin: np.ndarray
    status: Union[Status, np.ndarray]

    @property
    def valid(self) -> Union[bool, np.ndarray]:
        """Return True where the status is 0."""
        return status_ok(self.status)


# --------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------
def leg_lengths_and_jacobian(model: Model, x: np.ndarray
                             ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                        np.ndarray]:
    """
    Return l (N, 5), J_x (N, 5, 5), gamma (N,), cond (N,), status (N,) at poses x (N, 5).

    One kernel call on 5N rows (x_i, x_dot = e_j, x_ddot = 0): l_dot = J_x e_j is
    column j of J_x (linear, exact).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    rows = np.repeat(x, 5, axis=0)
    xd = np.tile(np.eye(5), (n, 1))
    res = inverse_dynamics_batch(model, rows, xd, np.zeros_like(rows))
    jac = np.asarray(res.ld).reshape(n, 5, 5).transpose(0, 2, 1)  # [i, k, j] = ld_k(e_j)
    status = np.bitwise_or.reduce(np.asarray(res.status).reshape(n, 5), axis=1)
    return (np.asarray(res.l)[::5], jac, np.asarray(res.gamma)[::5],
            np.asarray(res.cond)[::5], status)


def forward_kinematics(model: Model, lengths: Sequence[float],
                       guess: Optional[Sequence[float]] = None,
                       tol: float = FK_TOLERANCE,
                       max_iterations: int = FK_MAX_ITERATIONS) -> ForwardKinematicsResult:
    """
    Return the pose x with leg lengths l(x) = ``lengths``, nearest the guess.

    Damped Newton on the exact Jacobian: J_x(x_i) dx = -(l(x_i) - l*), x_{i+1} = x_i +
    s dx, the step clipped to FK_MAX_STEP and halved (s = 1, 1/2, ...) until the
    residual max_k |l_k - l*_k| decreases; it starts from ``guess`` (default the model's
    home pose), so it follows the assembly branch of the guess. Converged when the
    residual is <= ``tol`` (m). Never raises for bad numbers: see ``status``.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.shape != (5,):
        raise ValueError(f'lengths must have shape (5,), got {lengths.shape}')
    g = None if guess is None else np.asarray(guess, dtype=np.float64)[None, :]
    res = forward_kinematics_batch(model, lengths[None, :], g, tol=tol,
                                   max_iterations=max_iterations)
    return ForwardKinematicsResult(x=res.x[0], gamma=float(res.gamma[0]),
                                   status=FKStatus(int(res.status[0])),
                                   iterations=int(res.iterations[0]),
                                   residual=float(res.residual[0]), cond=float(res.cond[0]))


def forward_kinematics_batch(model: Model, lengths: np.ndarray,
                             guess: Optional[np.ndarray] = None, warm_start: bool = False,
                             tol: float = FK_TOLERANCE,
                             max_iterations: int = FK_MAX_ITERATIONS
                             ) -> ForwardKinematicsResult:
    """
    Return the forward kinematics of N samples: ``lengths`` (N, 5) -> x (N, 5).

    ``guess`` is (5,) for all samples, (N, 5) per sample, or None (home pose). With
    ``warm_start`` the samples are solved one after the other, each started from the
    previous solution (the first from ``guess``): for a trajectory this keeps the
    assembly branch and needs 2-3 iterations a sample. Without it all samples iterate
    together, vectorised (same Newton as ``forward_kinematics``).
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.ndim != 2 or lengths.shape[1] != 5:
        raise ValueError(f'lengths must have shape (N, 5), got {lengths.shape}')
    n = lengths.shape[0]
    start = np.asarray(model.home_pose if guess is None else guess, dtype=np.float64)
    start = np.broadcast_to(start, (n, 5)) if start.shape == (5,) else start
    if start.shape != (n, 5):
        raise ValueError(f'guess must have shape (5,) or ({n}, 5), got {start.shape}')
    if not warm_start or n <= 1:
        return _newton(model, lengths, np.array(start), tol, max_iterations)
    parts = []
    prev = start[0]
    for i in range(n):
        one = _newton(model, lengths[i:i + 1], prev[None, :].copy(), tol, max_iterations)
        parts.append(one)
        if np.all(np.isfinite(one.x[0])):
            prev = one.x[0]
    return ForwardKinematicsResult(
        x=np.concatenate([p.x for p in parts]),
        gamma=np.concatenate([p.gamma for p in parts]),
        status=np.concatenate([p.status for p in parts]),
        iterations=np.concatenate([p.iterations for p in parts]),
        residual=np.concatenate([p.residual for p in parts]),
        cond=np.concatenate([p.cond for p in parts]))


def _newton(model: Model, target: np.ndarray, x: np.ndarray, tol: float,
            max_iterations: int) -> ForwardKinematicsResult:
    """Run the damped Newton iteration on all samples at once (see forward_kinematics)."""
    n = target.shape[0]
    status = np.zeros(n, dtype=np.int64)
    bad = ~(np.isfinite(target).all(axis=1) & np.isfinite(x).all(axis=1))
    status[bad] = FKStatus.INVALID_INPUT
    x[bad] = model.home_pose
    lmin, lmax = np.asarray(model.stroke_min), np.asarray(model.stroke_max)
    outside = ~bad & ((target < lmin) | (target > lmax)).any(axis=1)
    status[outside] |= FKStatus.STROKE_LIMIT
    length, jac, gamma, cond, kstat = leg_lengths_and_jacobian(model, x)
    unsolvable = ~bad & ((kstat & _GARBAGE) != 0)
    status[unsolvable] |= FKStatus.CONSTRAINT_UNSOLVABLE
    with np.errstate(invalid='ignore'):
        residual = np.abs(length - target).max(axis=1)
    iterations = np.zeros(n, dtype=np.int64)
    active = ~bad & ~unsolvable & ~(residual <= tol)
    singular = np.zeros(n, dtype=bool)
    step_cap = np.array([FK_MAX_STEP[0]] * 3 + [FK_MAX_STEP[1]] * 2)
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        iterations[idx] += 1
        ok = np.isfinite(jac[idx]).all(axis=(1, 2))
        ok[ok] = np.abs(np.linalg.det(jac[idx][ok])) > 0.0
        singular[idx[~ok]] = True
        active[idx[~ok]] = False
        idx = idx[ok]
        if idx.size == 0:
            break
        dx = -np.linalg.solve(jac[idx], (length[idx] - target[idx])[..., None])[..., 0]
        over = np.abs(dx / step_cap).max(axis=1)
        dx /= np.maximum(over, 1.0)[:, None]
        pending, scale = idx, np.ones(idx.size)
        step = dx
        for _ in range(_FK_HALVINGS):
            trial = x[pending] + scale[:, None] * step
            lt, jt, gt, ct, st = leg_lengths_and_jacobian(model, trial)
            with np.errstate(invalid='ignore'):
                rt = np.abs(lt - target[pending]).max(axis=1)
            accept = ((st & _GARBAGE) == 0) & (rt < residual[pending])
            acc = pending[accept]
            x[acc], length[acc], jac[acc] = trial[accept], lt[accept], jt[accept]
            gamma[acc], cond[acc], residual[acc] = gt[accept], ct[accept], rt[accept]
            pending, step, scale = pending[~accept], step[~accept], 0.5 * scale[~accept]
            if pending.size == 0:
                break
        active[pending] = False  # no decrease along the Newton direction: stuck
        active &= ~(residual <= tol)
    converged = residual <= tol
    status[~bad & ~unsolvable & ~converged] |= FKStatus.NO_CONVERGENCE
    status[singular | (converged & (cond > model.max_condition_number))] |= FKStatus.SINGULAR
    lost = (status & int(FKStatus.INVALID_INPUT | FKStatus.CONSTRAINT_UNSOLVABLE
                         | FKStatus.NO_CONVERGENCE)) != 0
    x[lost] = np.nan
    gamma = np.where(lost, np.nan, gamma)
    return ForwardKinematicsResult(x=x, gamma=gamma, status=status, iterations=iterations,
                                   residual=residual, cond=cond)


# --------------------------------------------------------------------------------------
# The affine dynamics, mass matrices, forward dynamics
# --------------------------------------------------------------------------------------
def dynamics_terms(model: Model, x: np.ndarray, xd: np.ndarray,
                   force: Optional[np.ndarray] = None, moment: Optional[np.ndarray] = None,
                   frame: WrenchFrame = WrenchFrame.PLATFORM) -> DynamicsTerms:
    """
    Return A, b, J_x, c of f = A x_ddot + b, l_ddot = J_x x_ddot + c at N states.

    x, xd (N, 5); force, moment (N, 3) or (3,) in ``frame`` (as the inverse dynamics).
    One kernel call on 6N rows: (x, x_dot, 0) gives b, c, l, l_dot; (x, x_dot, e_j) gives
    A[:, j] = f(e_j) - b and J_x[:, j] = l_ddot(e_j) - c.
    """
    x = np.asarray(x, dtype=np.float64)
    xd = np.asarray(xd, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 5 or xd.shape != x.shape:
        raise ValueError(f'x and xd must have the same shape (N, 5), got {x.shape}, '
                         f'{xd.shape}')
    n = x.shape[0]
    accel = _UNIT_ACCELERATIONS if n == 1 else np.tile(_UNIT_ACCELERATIONS, (n, 1))
    wrench = []
    for w in (force, moment):
        if w is not None:
            w = np.asarray(w, dtype=np.float64)
            if w.shape == (3,) or w.shape == (1, 3):
                w = w.reshape(3)          # the same wrench on every row: broadcast
            elif w.shape == (n, 3):
                w = np.repeat(w, 6, axis=0)
            else:
                raise ValueError(f'force and moment must have shape (3,) or ({n}, 3), '
                                 f'got {w.shape}')
        wrench.append(w)
    res = inverse_dynamics_batch(model, np.repeat(x, 6, axis=0), np.repeat(xd, 6, axis=0),
                                 accel, wrench[0], wrench[1], frame)
    f = res.f.reshape(n, 6, 5)
    ldd = res.ldd.reshape(n, 6, 5)
    status = res.status.reshape(n, 6)
    status = status[:, 0] if not status.any() else np.bitwise_or.reduce(status, axis=1)
    b, c = f[:, 0, :], ldd[:, 0, :]
    big_a = (f[:, 1:, :] - b[:, None, :]).transpose(0, 2, 1)   # [i, k, j]
    jac = (ldd[:, 1:, :] - c[:, None, :]).transpose(0, 2, 1)
    if status.any():
        bad = status != 0
        big_a, b, jac, c = big_a.copy(), b.copy(), jac.copy(), c.copy()
        big_a[bad], b[bad], jac[bad], c[bad] = np.nan, np.nan, np.nan, np.nan
    return DynamicsTerms(A=big_a, b=b, J=jac, c=c, l=res.l[::6], ld=res.ld[::6],
                         gamma=res.gamma[::6], gamma_d=res.gamma_d[::6],
                         cond=res.cond[::6], stroke_margin=res.stroke_margin[::6],
                         status=status)


def _one_or_many(x: np.ndarray) -> Tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=np.float64)
    if x.shape == (5,):
        return x[None, :], True
    if x.ndim == 2 and x.shape[1] == 5:
        return x, False
    raise ValueError(f'x must have shape (5,) or (N, 5), got {x.shape}')


def mass_matrix(model: Model, x: np.ndarray) -> np.ndarray:
    """
    Return A(x) of f = A x_ddot + b: (5, 5) for x (5,), (N, 5, 5) for x (N, 5).

    A = J_x^-T M_x: the forces per unit task acceleration, rotor inertia included. It
    does not depend on x_dot (taken 0) nor on friction. Not symmetric: see
    ``task_mass_matrix`` and ``actuator_mass_matrix``. NaN where x is invalid.
    """
    xs, single = _one_or_many(x)
    terms = dynamics_terms(model, xs, np.zeros_like(xs))
    return terms.A[0] if single else terms.A


def task_mass_matrix(model: Model, x: np.ndarray) -> np.ndarray:
    """
    Return the symmetric mass matrix in task coordinates, M_x = J_x^T A (5, 5) / (N, 5, 5).

    Virtual work, J_x^T f = M_x x_ddot + h(x, x_dot) + dV/dx, with M_x the Hessian of the
    kinetic energy T = 1/2 x_dot^T M_x x_dot in the task rates (X_dot, Y_dot, Z_dot,
    alpha_dot, beta_dot: Euler-angle rates). Rotor inertia adds J_x^T diag(m_r) J_x.
    Symmetric to rounding (<= 1e-14 of its norm); the symmetric part is returned.
    """
    xs, single = _one_or_many(x)
    terms = dynamics_terms(model, xs, np.zeros_like(xs))
    m = np.einsum('nki,nkj->nij', terms.J, terms.A)
    m = 0.5 * (m + m.transpose(0, 2, 1))
    return m[0] if single else m


def actuator_mass_matrix(model: Model, x: np.ndarray) -> np.ndarray:
    """
    Return the symmetric mass matrix in actuator coordinates, M_l = A J_x^-1.

    M_l = J_x^-T M_x J_x^-1 (a congruence of M_x, so also symmetric): the force per unit
    leg acceleration, f = M_l l_ddot + ... Its diagonal is the effective mass each drive
    sees with the other legs locked. (5, 5) for x (5,), (N, 5, 5) for x (N, 5).
    """
    xs, single = _one_or_many(x)
    terms = dynamics_terms(model, xs, np.zeros_like(xs))
    # M_l = A J^-1  <=>  J^T M_l^T = A^T
    m = np.linalg.solve(terms.J.transpose(0, 2, 1), terms.A.transpose(0, 2, 1))
    m = m.transpose(0, 2, 1)
    m = 0.5 * (m + m.transpose(0, 2, 1))
    return m[0] if single else m


def forward_dynamics(model: Model, x: Sequence[float], xd: Sequence[float],
                     f: Sequence[float], force: Sequence[float] = (0.0, 0.0, 0.0),
                     moment: Sequence[float] = (0.0, 0.0, 0.0),
                     frame: WrenchFrame = WrenchFrame.PLATFORM) -> ForwardDynamicsResult:
    """
    Return x_ddot from the actuator forces f: the solution of A(x) x_ddot = f - b.

    b = ID(x, x_dot, 0, wrench) holds gravity, velocity products, friction and the
    external wrench (in ``frame``, moment about its origin, as ``inverse_dynamics``).
    Inverse of the inverse dynamics: FD(x, x_dot, ID(x, x_dot, x_ddot)) = x_ddot. Never
    raises for bad numbers: an invalid state has a ``status`` and NaN x_ddot.
    """
    arrays = [np.asarray(a, dtype=np.float64) for a in (x, xd, f, force, moment)]
    if [a.shape for a in arrays] != [(5,), (5,), (5,), (3,), (3,)]:
        raise ValueError('x, xd, f need 5 numbers each; force and moment 3 each')
    res = forward_dynamics_batch(model, *(a[None, :] for a in arrays), frame=frame)
    return ForwardDynamicsResult(
        xdd=res.xdd[0], l=res.l[0], ld=res.ld[0], gamma=float(res.gamma[0]),
        gamma_d=float(res.gamma_d[0]), cond=float(res.cond[0]),
        stroke_margin=res.stroke_margin[0], status=Status(int(res.status[0])))


def forward_dynamics_batch(model: Model, x: np.ndarray, xd: np.ndarray, f: np.ndarray,
                           force: Optional[np.ndarray] = None,
                           moment: Optional[np.ndarray] = None,
                           frame: WrenchFrame = WrenchFrame.PLATFORM
                           ) -> ForwardDynamicsResult:
    """Return x_ddot = A^-1 (f - b) for N states: x, xd, f (N, 5); force, moment (N, 3)."""
    x = np.asarray(x, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    if f.shape != x.shape:
        raise ValueError(f'f must have the shape of x {x.shape}, got {f.shape}')
    terms = dynamics_terms(model, x, xd, force, moment, frame)
    return solve_terms(terms, f)


def solve_terms(terms: DynamicsTerms, f: np.ndarray) -> ForwardDynamicsResult:
    """
    Return the forward dynamics x_ddot = A^-1 (f - b) of precomputed ``terms``.

    A and b do not depend on f, so one ``dynamics_terms`` call serves several forces
    (e.g. a controller's sensing and the integrator's first stage). A non-finite f gives
    INVALID_INPUT, a singular A (exactly, as LAPACK's getrf) SINGULAR.
    """
    status = terms.status
    rhs = np.asarray(f, dtype=np.float64) - terms.b
    if not status.any():
        try:
            xdd = np.linalg.solve(terms.A, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            xdd = None
        if xdd is not None and np.isfinite(xdd).all():
            return _fd_result(terms, xdd, status)
    status = status.copy()
    xdd = np.full(terms.b.shape, np.nan)
    finite = np.isfinite(rhs).all(axis=1)
    status[(status == 0) & ~finite] |= int(Status.INVALID_INPUT)
    for i in np.flatnonzero(status == 0):
        try:
            xdd[i] = np.linalg.solve(terms.A[i], rhs[i])
        except np.linalg.LinAlgError:
            status[i] |= int(Status.SINGULAR)
    return _fd_result(terms, xdd, status)


def _fd_result(terms: DynamicsTerms, xdd: np.ndarray,
               status: np.ndarray) -> ForwardDynamicsResult:
    return ForwardDynamicsResult(xdd=xdd, l=terms.l, ld=terms.ld, gamma=terms.gamma,
                                 gamma_d=terms.gamma_d, cond=terms.cond,
                                 stroke_margin=terms.stroke_margin, status=status)


# --------------------------------------------------------------------------------------
# Energy
# --------------------------------------------------------------------------------------
def kinetic_energy(model: Model, x: np.ndarray, xd: np.ndarray) -> ArrayOrFloat:
    """
    Return T = 1/2 x_dot^T M_x(x) x_dot (J), rotor inertia included (float or (N,)).

    Equals the sum over all bodies of 1/2 m v_c^2 + 1/2 omega . I omega, plus
    1/2 m_r l_dot_k^2 per drive.
    """
    xs, single = _one_or_many(x)
    vs, _ = _one_or_many(xd)
    m = task_mass_matrix(model, xs)
    if m.ndim == 2:
        m = m[None]
    t = 0.5 * np.einsum('ni,nij,nj->n', vs, m, vs)
    return float(t[0]) if single else t


def potential_energy(model: Model, x: np.ndarray) -> ArrayOrFloat:
    """
    Return the gravity potential V = -g . sum_i m_i c_i (J) of every body (docs/model.md §4).

    The CoMs c_i: platform p + R com; UPU flange and platform cross at P_1; UPS leg k
    cylinder at A_k + l_U n_k and piston at P_k - l_S n_k; UPU cylinder at A_1 + l_U s,
    piston at P_1 - l_S s, base cross at A_1. Its gradient is the static force of the
    inverse dynamics, dV/dx = J_x^T f(x, 0, 0). Float for x (5,), (N,) for x (N, 5).
    """
    xs, single = _one_or_many(x)
    cols = list(np.ascontiguousarray(xs.T))
    zero = [np.zeros(xs.shape[0])] * 5
    with np.errstate(all='ignore'):
        motion = kin.platform_motion(model, cols, zero, zero)
        legs = kin.leg_kinematics(model, motion)
    moment = np.zeros((xs.shape[0], 3))   # sum_i m_i c_i
    p = np.stack(motion.p, axis=-1)
    rc = np.stack(kin.rotate(motion.rot, model.platform_com), axis=-1)
    moment += model.platform.mass * (p + rc)
    base = np.asarray(model.base_joints)
    for k, leg in enumerate(legs):
        n = np.stack(leg.n, axis=-1)
        pk = p + np.stack(leg.r, axis=-1)
        if k == 0:
            cyl, pis = model.upu_cylinder, model.upu_piston
            moment += (model.upu_flange.mass + model.upu_platform_cross.mass) * pk
            moment += model.upu_base_cross.mass * base[0]
        else:
            cyl, pis = model.ups_cylinder, model.ups_piston
        moment += cyl.mass * (base[k] + cyl.com_offset * n)
        moment += pis.mass * (pk - pis.com_offset * n)
    v = -moment @ np.asarray(model.gravity)
    v = np.where(motion.constraint_ok, v, np.nan)  # no gamma: no pose, no energy
    return float(v[0]) if single else v
