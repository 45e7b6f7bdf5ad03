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
The physically consistent estimate: a semidefinite program (docs/identification.md 5).

A body's inertial parameters are physically consistent (some mass distribution has
them) exactly when its pseudo-inertia

    J = [[Sigma, h], [h^T, m]],  Sigma = tr(I_ref) / 2 E - I_ref,  h = m c,

is positive semidefinite (Wensing, Kim & Slotine 2017; Sousa & Cortesao 2014 for the
LMI form): m >= 0, I_com >= 0 with the triangle inequality. J is linear in the standard
parameters, so the set of consistent pi is convex and the fit below has one optimum,
which an interior-point solver (Clarabel, through cvxpy) finds in a few dozen
iterations. The model's structure fixes some values and leaves others without effect
(section 1); J is written for the values that exist, the fixed ones at their value and
the ones without effect as free variables of the LMI ("inactive", kept near CAD):

- platform (about O_B, {B}): m, h (3), I_O (6): the full 4 x 4 J;
- flange and platform cross (CoM at P_1, h = 0): J = diag(Sigma_com, m);
- UPU cylinder / piston (CoM on the rod axis z, about A_1 / P_1): m, m l, I_ref (6),
  h = (0, 0, m l) (the sign of h does not change J >= 0: its Schur complement is
  Sigma_com);
- UPS cylinder / piston (axisymmetric, CoM on the axis): m, m l, I_t and the inactive
  I_zz: J = diag(I_zz / 2, I_zz / 2, [[I_t - I_zz / 2, m l], [m l, m]]);
- UPU base cross (CoM at A_1, turning about u1 only): m, I_xx and the inactive I_yy,
  I_zz, I_xy, I_xz, I_yz: J = diag(Sigma_com, m);
- the CoM offsets of the rods m l >= 0 and the drive terms b, F_c, J_rotor >= 0 (the
  model's ranges).

Strictness: each J, scaled by the CAD model's diagonal (D J D with D = diag(J_cad)^-1/2),
must exceed ``MARGIN`` E, so the result is a valid Model (mass > 0, I_com positive
definite). With pi_b = pi_wls + A^-1 u (A = R / s, cov(pi_wls) = (A^T A)^-1, so u is
the distance from the WLS estimate in its own sigmas) and the unseen values q (the
dependent standard parameters and the inactive elements, in units of ``prior_scale``;
pi_1 = pi_b - beta pi_2), the fit is

    min |[u; (q - q_cad) / p_u]|  subject to the LMIs,

one second-order cone and the PSD cones. The data weigh each base parameter by its
sigma; the prior (relative width p_u = ``prior_unseen``) decides only what the data
cannot see. When the WLS standard vector (unseen values at CAD) is consistent, the
optimum is u = 0, q = q_cad: the WLS estimate, to the solver's tolerance.

The solver is cvxpy with Clarabel (``pip install cvxpy``), imported on first use.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import Model
from pm5dyn_ros.ident.base import BaseParameters
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, INDEX, NUM_STANDARD, parameter_scale,
    standard_parameters,
)
import scipy.linalg

#: The smallest eigenvalue of each CAD-scaled pseudo-inertia (strict consistency).
MARGIN = 1e-6
#: Clarabel's tolerances (relative duality gap, feasibility) and iteration limit.
SOLVER_TOLERANCE = 1e-9
MAX_ITERATIONS = 200
#: The values without effect that the LMIs keep free, with their Model element.
INACTIVE: Tuple[Tuple[str, str, int], ...] = (
    ('ups_cylinder.I_zz', 'ups_cylinder', 2), ('ups_piston.I_zz', 'ups_piston', 2),
    ('upu_base_cross.I_yy', 'upu_base_cross', 1), ('upu_base_cross.I_zz', 'upu_base_cross', 2),
    ('upu_base_cross.I_xy', 'upu_base_cross', 3), ('upu_base_cross.I_xz', 'upu_base_cross', 4),
    ('upu_base_cross.I_yz', 'upu_base_cross', 5),
)
INACTIVE_NAMES = tuple(name for name, _, _ in INACTIVE)
_INACTIVE_INDEX = {name: NUM_STANDARD + k for k, name in enumerate(INACTIVE_NAMES)}
_RODS = ('ups_cylinder', 'ups_piston', 'upu_cylinder', 'upu_piston')
_FIRST_DRIVE = INDEX['leg1.viscous']


class ConsistentFitError(IdentificationError):
    """
    The consistent fit did not give a result; ``stage``, ``status`` and ``seconds`` say how.

    ``code`` is NOT_CONVERGED (the solver stopped without an optimum, or its result
    failed the check) or MISSING_DEPENDENCY (cvxpy or Clarabel is not installed).
    """

    def __init__(self, code: IdentificationErrorCode, message: str, stage: str = '',
                 status: str = '', seconds: float = 0.0) -> None:
        """Record the stage and solver status; ``message`` says what to try."""
        super().__init__(code, message)
        self.stage, self.status, self.seconds = stage, status, float(seconds)


@dataclass(frozen=True, eq=False)
class ConsistentEstimate:
    """
    A physically consistent full standard parameter vector fitted to the data.

    ``standard`` (P,) is pi, ``base`` (r,) = K pi, ``inactive`` the values without effect
    the LMIs chose (``INACTIVE_NAMES`` -> value), ``moved`` the names of the standard
    parameters the data cannot see that left their CAD value (by more than 0.1 % of their
    scale); ``residual_rms`` (5,) per leg (N); ``distance`` |A (K pi - pi_wls)|, the
    distance from the WLS estimate in sigmas (0: the WLS estimate was consistent);
    ``min_eigenvalue`` the smallest eigenvalue of the CAD-scaled pseudo-inertias;
    ``iterations`` and ``seconds`` of both stages; ``message`` the solver status.
    """

    standard: np.ndarray
    base: np.ndarray
    inactive: Dict[str, float]
    moved: Tuple[str, ...]
    residual_rms: np.ndarray
    distance: float
    min_eigenvalue: float
    iterations: int
    seconds: float
    message: str


def _cvxpy() -> Any:
    """Return the cvxpy module with Clarabel, or raise ConsistentFitError with the fix."""
    try:
        import cvxpy
    except ImportError as exc:
        raise ConsistentFitError(
            IdentificationErrorCode.MISSING_DEPENDENCY,
            f'the physically consistent fit needs the Python package cvxpy ({exc}): '
            'install it with "python3 -m pip install cvxpy", or use the WLS estimate '
            '(--estimate wls)', stage='import') from None
    if 'CLARABEL' not in cvxpy.installed_solvers():
        raise ConsistentFitError(
            IdentificationErrorCode.MISSING_DEPENDENCY,
            'the physically consistent fit needs the Clarabel solver: install it with '
            '"python3 -m pip install clarabel"', stage='import')
    return cvxpy


def inactive_values(model: Model) -> np.ndarray:
    """Return the model's values of ``INACTIVE_NAMES`` (the elements without effect)."""
    return np.array([getattr(model, body).inertia[k] for _, body, k in INACTIVE])


def _sigma(i6: Sequence[Any]) -> List[List[Any]]:
    """Return Sigma = tr(I)/2 E - I of Ixx Iyy Izz Ixy Ixz Iyz as nested rows."""
    xx, yy, zz, xy, xz, yz = i6
    return [[0.5 * (yy + zz - xx), -xy, -xz], [-xy, 0.5 * (xx + zz - yy), -yz],
            [-xz, -yz, 0.5 * (xx + yy - zz)]]


def pseudo_inertias(v: Any, zero: Any = 0.0) -> List[Tuple[str, List[List[Any]]]]:
    """
    Return (label, J as nested rows) per constraint, linear in v = [pi; inactive].

    ``v`` may be a numpy vector or a cvxpy expression (module docstring); ``zero`` is
    the zero of its entries. The mass of a body whose CoM is its reference point is
    its own 1 x 1 block.
    """
    def at(name: str) -> Any:
        return v[_INACTIVE_INDEX[name] if name in _INACTIVE_INDEX else INDEX[name]]

    def six(body: str) -> List[Any]:
        return [at(f'{body}.I_{a}') for a in ('xx', 'yy', 'zz', 'xy', 'xz', 'yz')]

    out: List[Tuple[str, List[List[Any]]]] = []
    sig = _sigma(six('platform'))
    h = [at('platform.mc_x'), at('platform.mc_y'), at('platform.mc_z')]
    out.append(('platform', [sig[0] + [h[0]], sig[1] + [h[1]], sig[2] + [h[2]],
                             h + [at('platform.m')]]))
    for body in ('upu_flange', 'upu_platform_cross', 'upu_base_cross'):
        out.append((body, _sigma(six(body))))
        out.append((f'{body}.m', [[at(f'{body}.m')]]))
    for body in ('upu_cylinder', 'upu_piston'):
        sig, ml = _sigma(six(body)), at(f'{body}.ml')
        out.append((body, [sig[0] + [zero], sig[1] + [zero], sig[2] + [ml],
                           [zero, zero, ml, at(f'{body}.m')]]))
    for body in ('ups_cylinder', 'ups_piston'):
        izz, ml = at(f'{body}.I_zz'), at(f'{body}.ml')
        out.append((f'{body}.I_zz', [[0.5 * izz]]))
        out.append((body, [[at(f'{body}.I_t') - 0.5 * izz, ml], [ml, at(f'{body}.m')]]))
    return out


def prior_scale(v_cad: np.ndarray) -> np.ndarray:
    """
    Return a typical magnitude per value of v = [pi; inactive] (CAD), for stage 2.

    mass: m; first moment: |m l| (rods) or sqrt(m tr(Sigma)) (platform); every inertia
    element (products too): half the trace of the body's CAD inertia, or |I_t| of the
    UPS bodies; drive terms: their floors (they are always identifiable).
    """
    pi_cad = v_cad[:NUM_STANDARD]
    out = np.array(parameter_scale(pi_cad).tolist() + [0.0] * len(INACTIVE))
    for body in ('platform', 'upu_flange', 'upu_platform_cross', 'upu_cylinder',
                 'upu_piston'):
        first = INDEX[f'{body}.I_xx']
        out[first:first + 6] = 0.5 * np.sum(pi_cad[first:first + 3])
    half = 0.5 * np.sum(pi_cad[INDEX['platform.I_xx']:INDEX['platform.I_xx'] + 3])
    out[INDEX['platform.mc_x']:INDEX['platform.mc_x'] + 3] = np.sqrt(
        abs(pi_cad[INDEX['platform.m']]) * half)
    cross = np.abs(v_cad[[INDEX['upu_base_cross.I_xx'], _INACTIVE_INDEX['upu_base_cross.I_yy'],
                          _INACTIVE_INDEX['upu_base_cross.I_zz']]])
    for name, body, _ in INACTIVE:
        out[_INACTIVE_INDEX[name]] = (abs(pi_cad[INDEX[f'{body}.I_t']]) if body in _RODS
                                      else 0.5 * cross.sum())
    return out


def _scalings(v_cad: np.ndarray) -> List[np.ndarray]:
    """Return D = diag(J_cad)^-1/2 per constraint; raise if CAD is not strictly consistent."""
    out = []
    for label, rows in pseudo_inertias(v_cad):
        j = np.array(rows, dtype=np.float64)
        d = np.diag(j)
        if not np.all(d > 0.0) or np.linalg.eigvalsh(j / np.sqrt(np.outer(d, d)))[0] <= \
                100.0 * MARGIN:
            raise ConsistentFitError(
                IdentificationErrorCode.NOT_CONVERGED,
                f'the CAD model is not strictly physically consistent ({label}: its '
                'pseudo-inertia is singular or indefinite): it cannot anchor the '
                'consistent fit; fix its inertial values (--params)', stage='setup')
        out.append(1.0 / np.sqrt(d))
    return out


def min_eigenvalue(v: np.ndarray, v_cad: np.ndarray) -> float:
    """Return the smallest eigenvalue of the CAD-scaled pseudo-inertias of v."""
    worst = np.inf
    for (_, rows), d in zip(pseudo_inertias(v), _scalings(v_cad)):
        worst = min(worst, float(np.linalg.eigvalsh(np.array(rows) * np.outer(d, d))[0]))
    return worst


def consistent_estimate(base: BaseParameters, a_mat: np.ndarray, pi_wls: np.ndarray,
                        cad: Model, prior_unseen: float = 1.0
                        ) -> Tuple[np.ndarray, np.ndarray, float, int, float, str]:
    """
    Return (pi, inactive, distance, iterations, seconds, status) of the consistent fit.

    ``a_mat`` (r, r) with cov(pi_wls) = (A^T A)^-1, ``pi_wls`` the WLS base estimate,
    ``cad`` the CAD model (strictly consistent: the anchor of the unseen values),
    ``prior_unseen`` the prior's relative width p_u. ``distance`` is |A (K pi -
    pi_wls)|. Raises ConsistentFitError (module docstring).
    """
    cp = _cvxpy()
    started = time.perf_counter()
    v_cad = np.concatenate([standard_parameters(cad), inactive_values(cad)])
    scalings = _scalings(v_cad)
    scale = prior_scale(v_cad)
    ind, dep = list(base.independent), list(base.dependent)
    # pi = M_b pi_b + M_2 pi_2: pi_1 = pi_b - beta pi_2, pi_2 free (the unseen values).
    m_b = np.zeros((NUM_STANDARD, len(ind)))
    m_b[ind, np.arange(len(ind))] = 1.0
    m_2 = np.zeros((NUM_STANDARD, len(dep)))
    m_2[ind] = -base.beta
    m_2[dep, np.arange(len(dep))] = 1.0
    free_scale = np.concatenate([scale[dep], scale[NUM_STANDARD:]])
    free_cad = np.concatenate([v_cad[dep], v_cad[NUM_STANDARD:]]) / free_scale
    # pi_b = pi_wls + A^-1 u: u is the distance from the WLS estimate in its sigmas, so
    # the data term is |u| whatever the noise level and the units.
    l_mat = scipy.linalg.inv(a_mat)
    u, q = cp.Variable(len(ind)), cp.Variable(free_scale.size)
    free = cp.multiply(free_scale, q)
    pi = m_b @ (pi_wls + l_mat @ u) + m_2 @ free[:len(dep)]
    v = cp.hstack([pi, free[len(dep):]])
    lower = [INDEX[f'{body}.ml'] for body in _RODS] + list(range(_FIRST_DRIVE, NUM_STANDARD))
    constraints = [pi[lower] >= 0.0]
    for (_, rows), d in zip(pseudo_inertias(v), scalings):
        j = cp.bmat(rows) if len(rows) > 1 else cp.reshape(rows[0][0], (1, 1), order='C')
        dd = np.diag(d)
        constraints.append(dd @ j @ dd >> MARGIN * np.eye(d.size))
    problem = cp.Problem(cp.Minimize(cp.norm(cp.hstack([u, (q - free_cad) / prior_unseen]),
                                             2)), constraints)
    try:
        problem.solve(solver=cp.CLARABEL, tol_gap_abs=SOLVER_TOLERANCE,
                      tol_gap_rel=SOLVER_TOLERANCE, tol_feas=SOLVER_TOLERANCE,
                      max_iter=MAX_ITERATIONS)
    except cp.error.SolverError as exc:
        status = f'solver error: {exc}'
    else:
        status = str(problem.status)
    iterations = int(getattr(problem.solver_stats, 'num_iters', 0) or 0)
    seconds = time.perf_counter() - started
    if status not in ('optimal', 'optimal_inaccurate') or q.value is None:
        raise ConsistentFitError(
            IdentificationErrorCode.NOT_CONVERGED,
            f'the physically consistent fit failed after {seconds:.1f} s ({iterations} '
            f'iterations): Clarabel status {status}; the WLS estimate is kept; try '
            '--estimate wls, or a richer or longer recording (pm5dyn-trajectory '
            '--excitation)', stage='solve', status=status, seconds=seconds)
    values = pi.value.copy()
    values[lower] = np.maximum(values[lower], 0.0)  # bounds met to the solver's tolerance
    return (values, free.value[len(dep):], float(np.linalg.norm(u.value)), iterations,
            seconds, status)
