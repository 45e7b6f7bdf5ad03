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
Estimating the base parameters from measured forces (docs/identification.md 4-5).

**Weighted least squares.** With the base regressor W = Y_1 (5 N, r) and the measured
forces f (stacked like W), the model is f - f_0 = W pi_b + e with e_k ~ N(0, sigma_k^2)
per leg k. Ordinary least squares gives a first pi_b; the residual variance of each leg,
sigma_k^2 = |e_k|^2 / (N - r / 5), gives the weights 1 / sigma_k and the weighted problem
min |S (W pi_b - (f - f_0))|^2 (S = diag(1 / sigma_k) per row) is solved again
(``iterations`` times; Gautier & Poignet 2001). The covariance of the estimate is

    cov(pi_b) = s^2 (W_S^T W_S)^-1,  W_S = S W,  s^2 = |S e|^2 / (5 N - r),

and the standard deviations are its diagonal's square roots.

**Physically consistent estimate.** The WLS estimate need not correspond to any real
bodies. ``consistent_estimate`` fits the full standard vector pi(theta), parameterised so
that every body is physically consistent by construction (Rucker & Wensing 2022):

- a body with a free CoM (the platform): its pseudo-inertia J = [[Sigma, h], [h^T, m]],
  Sigma = tr(I)/2 E - I (about O_B), as J = U U^T with U = e^alpha [[e^d1, s12, s13,
  t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]] (log-Cholesky, 10 values):
  m > 0 and a positive definite J, i.e. I_com positive definite with the triangle
  inequality;
- a body with its CoM at its reference point (flange, platform cross): m = e^a and
  Sigma_com = L L^T (L lower triangular with exponentiated diagonal);
- a rod (CoM on the leg axis, l >= 0 from its reference point): m = e^a, l = e^b and
  Sigma_com = L L^T (UPU bodies) or I_t,com = e^c (axisymmetric UPS bodies), with
  I_ref = I_com + m l^2 diag(1, 1, 0);
- the base cross: m = e^a, I_xx = e^c;
- viscous, Coulomb, rotor inertia: the values themselves, bounded below by 0.

It minimises

    |R K pi(theta) - z|^2 + |(theta - theta_cad) / (tau rho)|^2
        + sum_unseen ((pi_j - pi_cad,j) / (p_u scale_j))^2,

where S W = Q R and z = Q^T S (f - f_0) (the same weighted residual, compressed to r
rows), the second term a weak log-normal prior on the bodies (``prior_log`` tau = 3: a
factor e^3 costs as much as one sigma of data; rho = 1 for the logarithms, the body's
radius of gyration for the lengths; none on the drive terms) and the third a prior of
relative width ``prior_unseen`` (1) on the standard parameters the data cannot see
(dependent or zero columns), which keeps them near CAD. Solved with
``scipy.optimize.least_squares`` (trust-region reflective, exact Jacobian by the complex
step).

Why one module of ~640 lines: the weighted least squares and the consistent fit share the
weights, the compressed data (``_compress``) and the prior, and ``identify`` runs both;
split, each half would need the other's internals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from pm5dyn_ros.core import Model, Status, WrenchFrame
from pm5dyn_ros.ident.base import base_parameters, BaseParameters
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, INDEX, NUM_LEGS, NUM_STANDARD,
    parameter_floor, PARAMETER_NAMES, parameter_scale, regressor_batch, standard_parameters,
)
import scipy.linalg
import scipy.optimize

#: Default limit on the condition number of the column-normalised base regressor.
DEFAULT_MAX_CONDITION = 1e4


@dataclass(frozen=True, eq=False)
class ConsistentEstimate:
    """
    A physically consistent full standard parameter vector fitted to the data.

    ``standard`` (P,) is pi, ``base`` (r,) = K pi, ``moved`` the names of the standard
    parameters the data cannot see that had to leave their CAD value (by more than 0.1 %
    of their scale) to stay consistent; ``residual_rms`` (5,) per leg (N); ``cost`` the
    weighted data cost |S e|^2; ``success`` / ``message`` from the solver.
    """

    standard: np.ndarray
    base: np.ndarray
    moved: Tuple[str, ...]
    residual_rms: np.ndarray
    cost: float
    success: bool
    message: str


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """
    Everything an identification report needs; arrays per base parameter are (r,).

    ``names`` / ``expressions``: the base parameters (``base``); ``estimate`` the WLS
    estimate, ``std`` its standard deviations, ``cov`` (r, r) the covariance, ``cad``
    the CAD model's base values. ``leg_sigma`` (5,) the noise standard deviation per leg
    (N) from the final residuals; ``condition_number`` that of the column-normalised,
    weighted base regressor; ``residual_rms_cad`` / ``residual_rms`` (5,) the RMS force
    residual per leg (N) of the CAD model and of the WLS estimate. ``standard_cad`` (P,)
    the CAD standard parameters; ``consistent`` the physically consistent estimate (or
    None); ``samples`` N; ``equations`` 5 N.
    """

    base: BaseParameters
    estimate: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    cad: np.ndarray
    leg_sigma: np.ndarray
    condition_number: float
    residual_rms_cad: np.ndarray
    residual_rms: np.ndarray
    standard_cad: np.ndarray
    consistent: Optional[ConsistentEstimate]
    samples: int
    equations: int

    @property
    def names(self) -> Tuple[str, ...]:
        """Return the base parameter names."""
        return self.base.names

    @property
    def expressions(self) -> Tuple[str, ...]:
        """Return the base parameters as combinations of standard parameters."""
        return self.base.expressions

    @property
    def relative_std(self) -> np.ndarray:
        """Return 100 sigma / |estimate| (%) per base parameter (inf for a zero value)."""
        with np.errstate(divide='ignore'):
            return 100.0 * self.std / np.abs(self.estimate)

    def summary(self) -> Dict[str, Any]:
        """Return the report's values as plain Python types (JSON-serialisable)."""
        def floats(a: np.ndarray) -> List[float]:
            return [float(v) for v in np.ravel(a)]

        out: Dict[str, Any] = {
            'samples': self.samples, 'equations': self.equations,
            'condition_number': float(self.condition_number),
            'leg_sigma': floats(self.leg_sigma),
            'residual_rms_cad': floats(self.residual_rms_cad),
            'residual_rms': floats(self.residual_rms),
            'unidentifiable': list(self.base.unidentifiable),
            'regrouped': list(self.base.regrouped),
            'base': [{'name': n, 'expression': e, 'cad': float(c), 'estimate': float(v),
                      'std': float(s)}
                     for n, e, c, v, s in zip(self.names, self.expressions, self.cad,
                                              self.estimate, self.std)],
        }
        if self.consistent is not None:
            for row, value in zip(out['base'], self.consistent.base):
                row['consistent'] = float(value)
            out['consistent'] = {'residual_rms': floats(self.consistent.residual_rms),
                                 'moved': list(self.consistent.moved),
                                 'message': self.consistent.message}
        return out

    def table(self) -> str:
        """Return a plain-text table: base name, CAD, WLS estimate, sigma, consistent."""
        width = max(len(n) for n in self.names)
        head = f"{'base parameter':<{width}}  {'CAD':>12}  {'estimate':>12}  " \
               f"{'sigma':>10}  {'sigma %':>8}  {'consistent':>12}"
        lines = [head]
        for i, name in enumerate(self.names):
            cons = '' if self.consistent is None else f'{self.consistent.base[i]:12.6g}'
            lines.append(f'{name:<{width}}  {self.cad[i]:12.6g}  {self.estimate[i]:12.6g}  '
                         f'{self.std[i]:10.3g}  {self.relative_std[i]:8.3g}  {cons:>12}')
        return '\n'.join(lines)


def _as_rows(a: object, width: int, name: str, n: Optional[int]) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise IdentificationError(IdentificationErrorCode.BAD_INPUT,
                                  f'{name} is not numeric: {exc}') from None
    if arr.ndim != 2 or arr.shape[1] != width or (n is not None and arr.shape[0] != n):
        want = f"({'N' if n is None else n}, {width})"
        raise IdentificationError(IdentificationErrorCode.BAD_INPUT,
                                  f'{name} must have shape {want}, got {arr.shape}')
    return arr


def check_data(x: object, xd: object, xdd: object, f: object, force: object = None,
               moment: object = None) -> Tuple[np.ndarray, ...]:
    """
    Return the arrays as float (N, 5) / (N, 3), or raise IdentificationError.

    BAD_INPUT for wrong shapes, NAN_IN_DATA (naming the arrays and the first samples)
    for NaN or inf anywhere.
    """
    x = _as_rows(x, 5, 'x', None)
    n = x.shape[0]
    arrays = [x, _as_rows(xd, 5, 'xd', n), _as_rows(xdd, 5, 'xdd', n),
              _as_rows(f, 5, 'f', n)]
    names = ['x', 'xd', 'xdd', 'f']
    for value, name in ((force, 'force'), (moment, 'moment')):
        arrays.append(np.zeros((n, 3)) if value is None else _as_rows(value, 3, name, n))
        names.append(name)
    bad = [~np.isfinite(a).all(axis=1) for a in arrays]
    if any(b.any() for b in bad):
        rows = np.flatnonzero(np.logical_or.reduce(bad))
        which = ', '.join(nm for nm, b in zip(names, bad) if b.any())
        raise IdentificationError(
            IdentificationErrorCode.NAN_IN_DATA,
            f'NaN or inf in {which} at {rows.size} of {n} samples (first: '
            f'{rows[:5].tolist()}); remove or interpolate them', samples=rows)
    return tuple(arrays)


def excitation_check(w: np.ndarray, names: Sequence[str],
                     max_condition: float = DEFAULT_MAX_CONDITION) -> float:
    """
    Return cond of the column-normalised regressor W, or raise ILL_CONDITIONED.

    A parameter is not excited when its column is zero, or when the pivoted QR of the
    column-normalised W puts it behind the others with |R_jj| < |R_00| / max_condition
    (its column is, within that tolerance, a combination of the others). The error
    names every such parameter.
    """
    norms = np.linalg.norm(w, axis=0)
    zero = norms <= 1e-12 * max(norms.max(), 1e-300)
    wn = w / np.where(zero, 1.0, norms)
    wn[:, zero] = 0.0
    r, piv = scipy.linalg.qr(wn, mode='r', pivoting=True)
    diag = np.abs(np.diag(r))
    weak = {int(piv[i]) for i in np.flatnonzero(diag < diag[0] / max_condition)}
    weak |= {int(j) for j in np.flatnonzero(zero)}
    if weak:
        listed = [names[j] for j in sorted(weak)]
        raise IdentificationError(
            IdentificationErrorCode.ILL_CONDITIONED,
            f'the data do not excite {len(listed)} of {len(names)} base parameters '
            f'(condition limit {max_condition:g}): ' + ', '.join(listed)
            + '; record a richer trajectory (pm5dyn-trajectory --excitation)',
            parameters=listed)
    sv = np.linalg.svd(r, compute_uv=False)  # those of wn (r is its QR factor)
    return float(sv[0] / sv[-1])


def leg_rms(residual: np.ndarray) -> np.ndarray:
    """Return the RMS of a stacked (5 N,) residual per leg, shape (5,)."""
    return np.sqrt(np.mean(residual.reshape(-1, NUM_LEGS) ** 2, axis=0))


def weighted_least_squares(w: np.ndarray, b: np.ndarray, iterations: int = 2,
                           ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (pi_b, cov, sigma_legs) of b = W pi_b + e by per-leg weighted LS.

    Rows are stacked sample-major (row 5 i + k is leg k + 1). ``iterations`` = 0 gives
    ordinary least squares (sigma_legs still from its residuals). W must have full
    column rank (``excitation_check``).
    """
    n_eq, r = w.shape
    dof_leg = (n_eq - r) / NUM_LEGS
    leg = np.arange(n_eq) % NUM_LEGS
    weights = np.ones(NUM_LEGS)
    for it in range(iterations + 1):
        s = weights[leg]
        q, r_mat = scipy.linalg.qr(w * s[:, None], mode='economic')
        sol = scipy.linalg.solve_triangular(r_mat, q.T @ (b * s))
        e = b - w @ sol
        sigma = np.sqrt(np.sum(e.reshape(-1, NUM_LEGS) ** 2, axis=0) / dof_leg)
        sigma = np.where(sigma > 0.0, sigma, max(sigma.max(), 1e-300))
        if it < iterations:
            weights = 1.0 / sigma
    # cov = s^2 (W_S^T W_S)^-1 = s^2 R^-1 R^-T with W_S = Q R, s^2 = |S e|^2 / (5 N - r).
    es = e * s
    s2 = float(es @ es) / (n_eq - r)
    r_inv = scipy.linalg.solve_triangular(r_mat, np.eye(r))
    return sol, s2 * (r_inv @ r_inv.T), sigma


# ---- The physically consistent parameterisation -------------------------------------

#: (kind, body, number of theta values) in the order of theta.
_BLOCKS = (('full', 'platform', 10), ('point', 'upu_flange', 7), ('rod1', 'ups_cylinder', 3),
           ('rod1', 'ups_piston', 3), ('rod6', 'upu_cylinder', 8), ('rod6', 'upu_piston', 8),
           ('cross', 'upu_base_cross', 2), ('point', 'upu_platform_cross', 7))
#: Which theta values of each kind are lengths (the others are logarithms).
_LENGTHS = {'full': (4, 5, 6, 7, 8, 9), 'point': (4, 5, 6), 'rod1': (), 'rod6': (5, 6, 7),
            'cross': ()}
_LOWER = ((1, 0), (2, 0), (2, 1))
_MIN_OFFSET = 1e-6  # m: a CoM offset of 0 is taken as this (its logarithm is used)


def _sigma_of_inertia(i6: np.ndarray) -> np.ndarray:
    """Return Sigma = tr(I)/2 E - I (the second moment of mass) of Ixx Iyy Izz Ixy Ixz Iyz."""
    xx, yy, zz, xy, xz, yz = i6
    i = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return 0.5 * np.trace(i) * np.eye(3) - i


def _inertia_of_sigma(sigma: np.ndarray) -> np.ndarray:
    """Return I = tr(Sigma) E - Sigma as the 6 values Ixx Iyy Izz Ixy Ixz Iyz."""
    i = np.trace(sigma) * np.eye(3) - sigma
    return np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def _sigma_of_log_cholesky(m: complex, c: np.ndarray) -> np.ndarray:
    """Return m L L^T, L lower triangular: diagonal exp(c[0:3]), below it c[3:6] (m)."""
    low = np.diag(np.exp(c[0:3]))
    for k, (i, j) in enumerate(_LOWER):
        low[i, j] = c[3 + k]
    return m * (low @ low.T)


def _log_cholesky_of_sigma(m: float, sigma: np.ndarray) -> np.ndarray:
    low = np.linalg.cholesky(sigma / m)
    return np.array([*np.log(np.diag(low)), *(low[i, j] for i, j in _LOWER)])


class ConsistentParameterisation:
    """
    pi(theta): standard parameters that are physically consistent for every theta.

    The log-Cholesky parameterisation of Rucker & Wensing (2022), adapted to the bodies
    of this model (module docstring): per body the logarithms of the mass, of the CoM
    offset (rods) and of the Cholesky diagonal of the second moment of mass, and the
    off-diagonal Cholesky entries and the CoM coordinates (m); then the 15 drive terms
    themselves (bounded below by 0: ``lower``). ``to_standard(theta)``,
    ``from_standard(pi)`` (pi strictly consistent), ``jacobian(theta)`` (complex step,
    exact), ``lengths`` marks the theta values that are lengths.
    """

    def __init__(self, drive_scale: Optional[np.ndarray] = None) -> None:
        """Lay out theta body by body; the drive terms are theta times ``drive_scale``."""
        self._blocks: List[Tuple[str, str, int]] = []
        size = 0
        self.lengths = np.zeros(0, dtype=bool)
        for kind, body, count in _BLOCKS:
            self._blocks.append((kind, body, size))
            flags = np.zeros(count, dtype=bool)
            flags[list(_LENGTHS[kind])] = True
            self.lengths = np.concatenate([self.lengths, flags])
            size += count
        self.drive = size
        self.size = size + 3 * NUM_LEGS
        self.lengths = np.concatenate([self.lengths, np.zeros(3 * NUM_LEGS, dtype=bool)])
        self.lower = np.full(self.size, -np.inf)
        self.lower[self.drive:] = 0.0
        self.upper = np.full(self.size, np.inf)
        self.drive_scale = (np.ones(3 * NUM_LEGS) if drive_scale is None
                            else np.asarray(drive_scale, dtype=np.float64))

    def blocks(self) -> List[Tuple[str, str, int]]:
        """Return (kind, body, first theta index) per body."""
        return list(self._blocks)

    def to_standard(self, theta: np.ndarray) -> np.ndarray:
        """Return pi(theta) (P,); complex theta gives complex pi (for the jacobian)."""
        pi = np.zeros(NUM_STANDARD, dtype=theta.dtype)
        for kind, body, o in self._blocks:
            i = INDEX[f'{body}.m']
            t = theta[o:]
            if kind == 'full':
                u = np.zeros((4, 4), dtype=theta.dtype)
                u[0, 0], u[1, 1], u[2, 2] = np.exp(t[1:4])
                u[0, 1], u[1, 2], u[0, 2] = t[4:7]
                u[0:3, 3] = t[7:10]
                u[3, 3] = 1.0
                j = np.exp(2.0 * t[0]) * (u @ u.T)
                pi[i] = j[3, 3]
                pi[i + 1:i + 4] = j[0:3, 3]
                pi[i + 4:i + 10] = _inertia_of_sigma(j[0:3, 0:3])
            elif kind == 'point':
                m = np.exp(t[0])
                pi[i] = m
                pi[i + 1:i + 7] = _inertia_of_sigma(_sigma_of_log_cholesky(m, t[1:7]))
            elif kind == 'rod1':
                m, length, i_t = np.exp(t[0:3])
                pi[i:i + 3] = (m, m * length, i_t + m * length ** 2)
            elif kind == 'rod6':
                m, length = np.exp(t[0:2])
                ref = _inertia_of_sigma(_sigma_of_log_cholesky(m, t[2:8]))
                ref[0:2] += m * length ** 2
                pi[i], pi[i + 1], pi[i + 2:i + 8] = m, m * length, ref
            else:  # the base cross: m, I_xx
                pi[i:i + 2] = np.exp(t[0:2])
        pi[INDEX['leg1.viscous']:] = theta[self.drive:] * self.drive_scale
        return pi

    def from_standard(self, pi: np.ndarray) -> np.ndarray:
        """Return theta with to_standard(theta) == pi (pi strictly consistent)."""
        theta = np.zeros(self.size)
        for kind, body, o in self._blocks:
            i = INDEX[f'{body}.m']
            m = pi[i]
            if kind == 'full':
                j = np.zeros((4, 4))
                j[0:3, 0:3] = _sigma_of_inertia(pi[i + 4:i + 10])
                j[0:3, 3] = j[3, 0:3] = pi[i + 1:i + 4]
                j[3, 3] = m
                flip = np.eye(4)[::-1]
                u = flip @ np.linalg.cholesky(flip @ j @ flip) @ flip
                u = u / u[3, 3]
                theta[o:o + 10] = (0.5 * np.log(m), *np.log(np.diag(u)[0:3]), u[0, 1],
                                   u[1, 2], u[0, 2], *u[0:3, 3])
            elif kind == 'point':
                theta[o] = np.log(m)
                theta[o + 1:o + 7] = _log_cholesky_of_sigma(
                    m, _sigma_of_inertia(pi[i + 1:i + 7]))
            elif kind == 'rod1':
                length = max(pi[i + 1] / m, _MIN_OFFSET)
                theta[o:o + 3] = np.log((m, length, pi[i + 2] - m * length ** 2))
            elif kind == 'rod6':
                length = max(pi[i + 1] / m, _MIN_OFFSET)
                com = np.array(pi[i + 2:i + 8], dtype=np.float64)
                com[0:2] -= m * length ** 2
                theta[o:o + 2] = np.log((m, length))
                theta[o + 2:o + 8] = _log_cholesky_of_sigma(m, _sigma_of_inertia(com))
            else:
                theta[o:o + 2] = np.log(pi[i:i + 2])
        theta[self.drive:] = np.maximum(pi[INDEX['leg1.viscous']:], 0.0) / self.drive_scale
        return theta

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Return d pi / d theta (P, size) by the complex step (exact to rounding)."""
        out = np.empty((NUM_STANDARD, self.size))
        step = 1e-30
        for k in range(self.size):
            t = theta.astype(complex)
            t[k] += 1j * step
            out[:, k] = self.to_standard(t).imag / step
        return out


def body_lengths(pi_cad: np.ndarray) -> np.ndarray:
    """
    Return a length scale per theta value: each body's radius of gyration (CAD).

    rho = sqrt(tr(Sigma) / m) about the body's reference point; 1 for the logarithms.
    """
    par = ConsistentParameterisation()
    out = np.ones(par.size)
    for kind, body, o in par.blocks():
        i = INDEX[f'{body}.m']
        m = pi_cad[i]
        if kind == 'full':
            rho = np.sqrt(0.5 * np.sum(pi_cad[i + 4:i + 7]) / m)
        elif kind == 'point':
            rho = np.sqrt(0.5 * np.sum(pi_cad[i + 1:i + 4]) / m)
        elif kind == 'rod6':
            rho = np.sqrt(0.5 * np.sum(pi_cad[i + 2:i + 5]) / m)
        else:
            continue
        flags = par.lengths[o:o + {b: c for _, b, c in _BLOCKS}[body]]
        out[o:o + flags.size][flags] = rho
    return out


def prior_scale(pi_cad: np.ndarray) -> np.ndarray:
    """
    Return a scale per standard parameter for the prior on the unseen ones (CAD).

    mass: m; first moment: m times the CoM offset (rods) or the radius of gyration
    (platform); every inertia element (products too): half the trace of I_ref; drive
    terms: inf (no prior).
    """
    out = np.full(NUM_STANDARD, np.inf)
    for kind, body, _ in _BLOCKS:
        i = INDEX[f'{body}.m']
        m = abs(pi_cad[i])
        if kind == 'full':
            half = 0.5 * np.sum(pi_cad[i + 4:i + 7])
            out[i], out[i + 1:i + 4] = m, np.sqrt(half * m)
            out[i + 4:i + 10] = half
        elif kind == 'point':
            out[i], out[i + 1:i + 7] = m, 0.5 * np.sum(pi_cad[i + 1:i + 4])
        elif kind == 'rod1':
            out[i:i + 3] = m, abs(pi_cad[i + 1]), abs(pi_cad[i + 2])
        elif kind == 'rod6':
            out[i:i + 2] = m, abs(pi_cad[i + 1])
            out[i + 2:i + 8] = 0.5 * np.sum(pi_cad[i + 2:i + 5])
        else:
            out[i:i + 2] = m, abs(pi_cad[i + 1])
    return out


def _compress(ws: np.ndarray, bs: np.ndarray) -> Tuple[np.ndarray, np.ndarray, float]:
    """Return (R, z, c) with |ws p - bs|^2 = |R p - z|^2 + c (QR of ws)."""
    q, r = scipy.linalg.qr(ws, mode='economic')
    z = q.T @ bs
    return r, z, float(bs @ bs - z @ z)


def consistent_estimate(base: BaseParameters, r_mat: np.ndarray, z: np.ndarray,
                        pi_cad: np.ndarray, prior_log: float = 3.0,
                        prior_unseen: float = 1.0, drive_start: Optional[np.ndarray] = None,
                        drive_scale: Optional[np.ndarray] = None,
                        max_nfev: int = 1000) -> Tuple[np.ndarray, bool, str]:
    """
    Return (pi, success, message): the physically consistent fit.

    Minimises |R K pi(theta) - z|^2 + |(theta - theta_cad) / (tau rho)|^2
    + sum_unseen ((pi_j - pi_cad,j) / (p_u scale_j))^2 over theta (drive terms >= 0):
    the weighted data residual, a weak log-normal prior on every body (tau =
    ``prior_log``: a factor e^tau costs as much as one sigma of data; rho = 1 for the
    logarithms and the body's radius of gyration for the lengths; none on the drive
    terms), and a prior of relative width ``prior_unseen`` on the standard parameters
    the data cannot see (dependent or zero columns), which keeps them near CAD. Both
    priors make the optimum interior and unique. ``pi_cad`` must be strictly
    consistent. The drive terms are optimised in units of ``drive_scale`` (15,: e.g.
    their WLS standard deviations; default the parameter floors), which conditions the
    problem; the bodies start at CAD, the drive terms at ``drive_start`` (e.g. the WLS
    values; default CAD), at least one scale unit inside their bound 0. Solved by
    ``scipy.optimize.least_squares`` (trust-region reflective, exact Jacobian by the
    complex step, tolerances 1e-8).
    """
    first = INDEX['leg1.viscous']
    if drive_scale is None:
        drive_scale = np.array([parameter_floor(j) for j in range(first, NUM_STANDARD)])
    par = ConsistentParameterisation(drive_scale)
    theta_cad = par.from_standard(pi_cad)
    unseen = np.ones(NUM_STANDARD, dtype=bool)
    unseen[list(base.independent)] = False
    unseen &= np.isfinite(prior_scale(pi_cad))
    prior_pi = 1.0 / (prior_unseen * prior_scale(pi_cad)[unseen])
    prior_theta = np.where(np.arange(par.size) < par.drive,
                           1.0 / (prior_log * body_lengths(pi_cad)), 0.0)
    keep = prior_theta > 0.0
    data = r_mat @ base.K

    def residual(theta: np.ndarray) -> np.ndarray:
        pi = par.to_standard(theta)
        return np.concatenate([data @ pi - z, (pi[unseen] - pi_cad[unseen]) * prior_pi,
                               ((theta - theta_cad) * prior_theta)[keep]])

    def jac(theta: np.ndarray) -> np.ndarray:
        d = par.jacobian(theta)
        return np.vstack([data @ d, d[unseen] * prior_pi[:, None],
                          np.diag(prior_theta)[keep]])

    start = theta_cad.copy()
    drive = pi_cad[first:] if drive_start is None else np.asarray(drive_start, dtype=float)
    start[par.drive:] = np.maximum(drive / par.drive_scale, 1.0)
    sol = scipy.optimize.least_squares(residual, start, jac=jac,
                                       bounds=(par.lower, par.upper), method='trf',
                                       max_nfev=max_nfev, xtol=1e-8, ftol=1e-8)
    return par.to_standard(sol.x), bool(sol.status > 0), str(sol.message)


def identify(model: Model, x: object, xd: object, xdd: object, f: object,
             force: object = None, moment: object = None,
             frame: Union[WrenchFrame, np.ndarray] = WrenchFrame.PLATFORM, *,
             base: Optional[BaseParameters] = None, iterations: int = 2,
             max_condition: float = DEFAULT_MAX_CONDITION, min_samples: Optional[int] = None,
             consistent: bool = True, prior_log: float = 3.0,
             prior_unseen: float = 1.0) -> IdentificationResult:
    """
    Identify the base parameters from N measured samples.

    ``model`` is the CAD model (geometry, fixed values, prior); x, xd, xdd (N, 5) the
    task states, f (N, 5) the measured actuator forces (N), force / moment (N, 3) the
    measured external wrench on the platform in ``frame`` (see
    ``inverse_dynamics_batch``), or None. Raises ``IdentificationError``: BAD_INPUT,
    NAN_IN_DATA, INVALID_SAMPLES (states the kernel flags: outside the strokes,
    singular, unsolvable), TOO_FEW_SAMPLES (N < ``min_samples``, default r), and
    ILL_CONDITIONED (naming the base parameters the data do not excite), NOT_CONVERGED.
    """
    x, xd, xdd, f, force_a, moment_a = check_data(x, xd, xdd, f, force, moment)
    base = base_parameters(model) if base is None else base
    n, r = x.shape[0], base.count
    need = r if min_samples is None else min_samples
    need = max(need, int(np.ceil(2 * r / NUM_LEGS)))
    if n < need:
        raise IdentificationError(
            IdentificationErrorCode.TOO_FEW_SAMPLES,
            f'{n} samples ({NUM_LEGS * n} equations) for {r} base parameters: need at least '
            f'{need} samples')
    loaded = force is not None or moment is not None
    reg = regressor_batch(model, x, xd, xdd, force_a if loaded else None,
                          moment_a if loaded else None, frame, columns=base.independent)
    if not reg.valid.all():
        bad = np.flatnonzero(~reg.valid)
        flags = Status(int(np.bitwise_or.reduce(reg.status[bad])))
        raise IdentificationError(
            IdentificationErrorCode.INVALID_SAMPLES,
            f'{bad.size} of {n} samples cannot be computed ({flags!r}; first: '
            f'{bad[:5].tolist()}): outside the strokes, near-singular or the UPU '
            'constraint unsolvable; remove them', samples=bad)
    w, b = reg.Y, f.reshape(-1) - reg.offset
    cond0 = excitation_check(w, base.names, max_condition)
    pi_cad = standard_parameters(model)
    cad = base.values(pi_cad)
    estimate, cov, sigma = weighted_least_squares(w, b, iterations)
    s = (1.0 / sigma)[np.arange(w.shape[0]) % NUM_LEGS]
    ws = w * s[:, None]
    cond = excitation_check(ws, base.names, max_condition) if iterations else cond0
    result_consistent = None
    if consistent:
        r_mat, z, _ = _compress(ws, b * s)
        first = INDEX['leg1.viscous']
        drive = [base.independent.index(j) if j in base.independent else None
                 for j in range(first, NUM_STANDARD)]
        start = np.array([pi_cad[first + k] if i is None else estimate[i]
                          for k, i in enumerate(drive)])
        scale = np.array([parameter_floor(first + k) if i is None else np.sqrt(cov[i, i])
                          for k, i in enumerate(drive)])
        try:
            pi, ok, message = consistent_estimate(base, r_mat, z, pi_cad, prior_log,
                                                  prior_unseen, start, scale)
        except np.linalg.LinAlgError:
            raise IdentificationError(
                IdentificationErrorCode.NOT_CONVERGED,
                'the CAD model is not strictly physically consistent (an inertia on the '
                'triangle-inequality bound): it cannot start the consistent fit') from None
        if not ok:
            raise IdentificationError(IdentificationErrorCode.NOT_CONVERGED,
                                      f'the physically consistent fit failed: {message}')
        scale = parameter_scale(pi_cad)
        seen = set(base.independent)
        moved = tuple(PARAMETER_NAMES[j] for j in range(NUM_STANDARD) if j not in seen
                      and abs(pi[j] - pi_cad[j]) > 1e-3 * scale[j])
        pb = base.values(pi)
        e = b - w @ pb
        result_consistent = ConsistentEstimate(pi, pb, moved, leg_rms(e),
                                               float(np.sum((e * s) ** 2)), ok, message)
    return IdentificationResult(
        base=base, estimate=estimate, std=np.sqrt(np.diag(cov)), cov=cov, cad=cad,
        leg_sigma=sigma, condition_number=cond, residual_rms_cad=leg_rms(b - w @ cad),
        residual_rms=leg_rms(b - w @ estimate), standard_cad=pi_cad,
        consistent=result_consistent, samples=n, equations=5 * n)
