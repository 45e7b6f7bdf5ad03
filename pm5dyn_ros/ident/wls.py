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
Weighted least squares of the base parameters (docs/identification.md 4).

With the base regressor W = Y_1 (5 N, r) and b = f - f_0 (stacked like W: row 5 i + k is
leg k + 1 of sample i), the model is b = W pi_b + e with e_k ~ N(0, sigma_k^2) per leg
k. Ordinary least squares gives a first pi_b; the residual variance of each leg,
sigma_k^2 = |e_k|^2 / (N - r / 5), gives the weights 1 / sigma_k, and the weighted
problem min |S (W pi_b - b)|^2 (S = diag(1 / sigma_k) per row) is solved again
(``iterations`` times; Gautier & Poignet 2001). The covariance of the estimate is

    cov(pi_b) = s^2 (W_S^T W_S)^-1 = s^2 R^-1 R^-T,  W_S = S W = Q R,
    s^2 = |S e|^2 / (5 N - r).

Everything is computed from one QR per leg (``LegFactors``): [W_k  b_k] = Q_k T_k with
T_k (r + 1, r + 1) upper triangular. Because the weights are per leg, the weighted
problem's R and z = Q^T S b are the QR of the 5 (r + 1) rows [w_k T_k] (a tall-skinny QR,
exact), and |e_k|^2 = |T_k [pi_b; -1]|^2. A 600 000-equation recording is reduced once
to 5 small triangles; the iterations, the covariance and the excitation check then work
in r dimensions. The excitation check of W is the same on R: both have the same column
norms and the same pivoted QR (W = Q R, Q orthonormal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.ident.regressor import IdentificationError, IdentificationErrorCode, NUM_LEGS
import scipy.linalg

#: Default limit on the condition number of the column-normalised base regressor.
DEFAULT_MAX_CONDITION = 1e4
#: A leg's noise sigma is at least this fraction of its RMS measured force (noise-free
#: synthetic data would otherwise give infinite weights).
SIGMA_FLOOR = 1e-12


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

    ``w`` is W itself or any matrix with the same W^T W (its QR factor R). A parameter
    is not excited when its column is zero, or when the pivoted QR of the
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


@dataclass(frozen=True, eq=False)
class LegFactors:
    """
    Per leg k the triangular factor T_k of [W_k  b_k] = Q_k T_k (module docstring).

    ``t`` (5, r + 1, r + 1); ``samples`` N. Rows of W and b are sample-major.
    """

    t: np.ndarray
    samples: int

    @classmethod
    def of(cls, w: np.ndarray, b: np.ndarray) -> 'LegFactors':
        """Return the factors of the stacked base regressor W (5 N, r) and b (5 N,)."""
        n_eq, r = w.shape
        out = np.zeros((NUM_LEGS, r + 1, r + 1))
        for k in range(NUM_LEGS):
            tri = scipy.linalg.qr(np.column_stack([w[k::NUM_LEGS], b[k::NUM_LEGS]]),
                                  mode='r', overwrite_a=True, check_finite=False)[0]
            out[k, :tri.shape[0]] = tri[:r + 1]
        return cls(out, n_eq // NUM_LEGS)

    @property
    def count(self) -> int:
        """Return r, the number of base parameters."""
        return self.t.shape[1] - 1

    def regressor(self, weights: Optional[np.ndarray] = None) -> np.ndarray:
        """Return R (r, r) with S W = Q R (``weights`` 1 / sigma_k; default 1)."""
        return self.combined(weights)[0]

    def combined(self, weights: Optional[np.ndarray] = None
                 ) -> Tuple[np.ndarray, np.ndarray, float]:
        """Return (R, z, c): |S (W p - b)|^2 = |R p - z|^2 + c for every p."""
        w = np.ones(NUM_LEGS) if weights is None else np.asarray(weights, dtype=np.float64)
        stacked = (self.t * w[:, None, None]).reshape(-1, self.count + 1)
        tri = scipy.linalg.qr(stacked, mode='r', check_finite=False)[0]
        r = self.count
        return tri[:r, :r], tri[:r, r], float(tri[r, r] ** 2)

    def residual_norms2(self, pi_b: np.ndarray) -> np.ndarray:
        """Return |b_k - W_k pi_b|^2 per leg, shape (5,)."""
        v = np.append(np.asarray(pi_b, dtype=np.float64), -1.0)
        return np.sum((self.t @ v) ** 2, axis=1)

    def residual_rms(self, pi_b: np.ndarray) -> np.ndarray:
        """Return the RMS residual per leg (5,) of an estimate."""
        return np.sqrt(self.residual_norms2(pi_b) / self.samples)


@dataclass(frozen=True, eq=False)
class WlsFit:
    """
    The weighted least-squares estimate: ``estimate`` pi_b, ``cov``, ``leg_sigma`` (5,).

    ``weights`` (5,) 1 / sigma_k used for the final solve, ``r`` and ``z`` its compressed
    data (|S (W p - b)|^2 = |R p - z|^2 + const), ``scale2`` s^2.
    """

    estimate: np.ndarray
    cov: np.ndarray
    leg_sigma: np.ndarray
    weights: np.ndarray
    r: np.ndarray
    z: np.ndarray
    scale2: float


def weighted_least_squares(factors: LegFactors, iterations: int = 2) -> WlsFit:
    """
    Return the per-leg weighted least-squares estimate (module docstring).

    ``iterations`` = 0 gives ordinary least squares (sigma_legs still from its
    residuals). W must have full column rank (``excitation_check``).
    """
    n, r = factors.samples, factors.count
    dof_leg = n - r / NUM_LEGS
    floor = SIGMA_FLOOR * np.linalg.norm(factors.t[:, :, r], axis=1) / np.sqrt(n)
    weights = np.ones(NUM_LEGS)
    for it in range(iterations + 1):
        r_mat, z, _ = factors.combined(weights)
        sol = scipy.linalg.solve_triangular(r_mat, z)
        sigma = np.maximum(np.sqrt(factors.residual_norms2(sol) / dof_leg),
                           np.maximum(floor, 1e-300))
        if it < iterations:
            weights = 1.0 / sigma
    s2 = float(np.sum(factors.residual_norms2(sol) * weights ** 2)) / (NUM_LEGS * n - r)
    r_inv = scipy.linalg.solve_triangular(r_mat, np.eye(r))
    return WlsFit(sol, s2 * (r_inv @ r_inv.T), sigma, weights, r_mat, z, s2)
