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
Base parameters: the identifiable combinations of the standard parameters.

The stacked regressor Y (over many random states) has rank r < P: some columns are zero
(a parameter with no effect, e.g. the mass of a body turning about a fixed point) and
some are linear combinations of others (a parameter that moves exactly like another, e.g.
the flange and the platform). With Y = [Y_1 Y_2] split into r independent columns Y_1 and
the dependent ones Y_2 = Y_1 beta,

    Y pi = Y_1 (pi_1 + beta pi_2) = Y_1 pi_b,   pi_b = K pi,   K = [E  beta] (permuted),

so only the r base parameters pi_b are identifiable (Gautier & Khalil 1990; Gautier 1991
for the numerical QR form). The rank comes from a QR decomposition with column pivoting of
the column-normalised Y (``scipy.linalg.qr(..., pivoting=True)``); the independent columns
are then chosen in the order of ``STANDARD_PARAMETERS`` (an unpivoted QR: column j is
independent when its distance to the span of the columns before it, |R_jj|, exceeds the
tolerance), so that a dependent parameter regroups into the bodies listed before it
(the flange into the platform, the piston into the cylinder). beta is solved by least
squares on Y and cleaned of entries below the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, Model
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, NUM_STANDARD, PARAMETER_NAMES,
    parameter_scale, regressor_batch, standard_parameters,
)
import scipy.linalg

#: Relative tolerance on |R_jj| of the column-normalised regressor (a sine of an angle).
#: Structural dependencies give about 1e-9 (rounding of the column differences); the
#: weakest independent column of the default machine about 3e-2.
DEFAULT_TOLERANCE = 1e-6
#: A column whose force contribution is below this fraction of the largest is zero.
ZERO_TOLERANCE = 1e-10


@dataclass(frozen=True, eq=False)
class BaseParameters:
    """
    The base parameter set of a geometry: pi_b = K pi.

    ``independent`` (r,) and ``dependent`` are standard parameter indices; ``beta``
    (r, P - r) gives Y_dependent = Y_independent beta; ``K`` (r, P) maps pi to pi_b.
    ``names`` are the standard names of the independent columns (each base parameter
    is named after the standard parameter it contains with coefficient 1) and
    ``expressions`` the full combinations, e.g. ``platform.m + upu_flange.m + ...``.
    ``unidentifiable`` lists the standard parameters with a zero column (no effect on
    the forces), ``regrouped`` the other dependent ones. ``r_diag`` is |R_jj| of the
    ordered QR (per standard parameter), ``pivoted_diag`` that of the pivoted QR.
    """

    independent: Tuple[int, ...]
    dependent: Tuple[int, ...]
    beta: np.ndarray
    K: np.ndarray
    names: Tuple[str, ...]
    expressions: Tuple[str, ...]
    unidentifiable: Tuple[str, ...]
    regrouped: Tuple[str, ...]
    tolerance: float
    r_diag: np.ndarray
    pivoted_diag: np.ndarray
    samples: int

    @property
    def count(self) -> int:
        """Return r, the number of base parameters."""
        return len(self.independent)

    def values(self, pi: np.ndarray) -> np.ndarray:
        """Return pi_b = K pi for a standard parameter vector (or (..., P) array)."""
        return np.asarray(pi, dtype=np.float64) @ self.K.T

    def columns(self, y: np.ndarray) -> np.ndarray:
        """Return the base regressor Y_1 = Y[:, independent] of a full regressor."""
        return y[:, list(self.independent)]

    def terms(self, i: int) -> List[Tuple[str, float]]:
        """Return base parameter i as (standard name, coefficient) pairs."""
        return [(PARAMETER_NAMES[j], float(self.K[i, j])) for j in range(NUM_STANDARD)
                if self.K[i, j] != 0.0]

    def table(self) -> str:
        """Return a plain-text table: index, base name, combination."""
        width = max(len(n) for n in self.names)
        lines = [f'{i:3d}  {n:<{width}}  {e}'
                 for i, (n, e) in enumerate(zip(self.names, self.expressions))]
        none = ', '.join(self.unidentifiable) or 'none'
        lines.append(f'not identifiable (no effect): {none}')
        lines.append('regrouped into the above: ' + (', '.join(self.regrouped) or 'none'))
        return '\n'.join(lines)


def workspace_states(model: Model, count: int, seed: int = 0) -> Tuple[np.ndarray, ...]:
    """
    Return ``count`` random valid states (x, xd, xdd) around the home pose.

    Poses uniform in X, Y +-0.2 m, Z -0.13..+0.22 m about home, alpha, beta +-0.35
    rad; rates and accelerations normal (as test/conftest.py); only states the kernel
    computes (status 0) are kept.
    """
    rng = np.random.default_rng(seed)
    home = np.asarray(model.home_pose, dtype=np.float64)
    out: List[np.ndarray] = []
    kept = 0
    for _ in range(50):
        n = 4 * count
        x = home + np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)),
                                    rng.uniform(-0.13, 0.22, n),
                                    rng.uniform(-0.35, 0.35, (n, 2))])
        xd = rng.normal(0.0, [0.3, 0.3, 0.2, 0.6, 0.6], (n, 5))
        xdd = rng.normal(0.0, [2.0, 2.0, 1.5, 4.0, 4.0], (n, 5))
        ok = inverse_dynamics_batch(model, x, xd, xdd).valid
        out.append(np.concatenate([x[ok], xd[ok], xdd[ok]], axis=1))
        kept += int(ok.sum())
        if kept >= count:
            rows = np.concatenate(out)[:count]
            return rows[:, 0:5], rows[:, 5:10], rows[:, 10:15]
    raise IdentificationError(IdentificationErrorCode.INVALID_SAMPLES,
                              'could not draw enough valid random states around the home '
                              'pose: check the geometry')


def _format(coefficient: float, name: str, first: bool) -> str:
    mag = abs(coefficient)
    text = name if abs(mag - 1.0) < 1e-9 else f'{mag:.6g} {name}'
    if first:
        return text if coefficient > 0 else '-' + text
    return (' + ' if coefficient > 0 else ' - ') + text


def analyse_regressor(y: np.ndarray, scale: np.ndarray,
                      tolerance: float = DEFAULT_TOLERANCE,
                      samples: int = 0) -> BaseParameters:
    """
    Return the base parameters of a stacked full regressor Y (5 N, P).

    Y must be rich (many random states): the result is meant to be structural.
    ``scale`` (P,) is a typical magnitude of each standard parameter: a column is zero
    when its force contribution |Y_j| scale_j is below ZERO_TOLERANCE times the largest
    one (rounding gives about 1e-16, the weakest parameter here about 1e-5).
    """
    if y.shape[1] != NUM_STANDARD or not np.isfinite(y).all():
        raise ValueError(f'Y must be a finite (5 N, {NUM_STANDARD}) regressor')
    norms = np.linalg.norm(y, axis=0)
    contribution = norms * np.asarray(scale, dtype=np.float64)
    zero = contribution <= ZERO_TOLERANCE * contribution.max()
    yn = y / np.where(zero, 1.0, norms)
    yn[:, zero] = 0.0
    pivoted = np.abs(np.diag(scipy.linalg.qr(yn, mode='r', pivoting=True)[0]))
    rank = int(np.sum(pivoted > tolerance))
    ordered = np.abs(np.diag(scipy.linalg.qr(yn, mode='r')[0]))
    independent = tuple(int(j) for j in np.flatnonzero(ordered > tolerance))
    dependent = tuple(j for j in range(NUM_STANDARD) if j not in independent)
    if len(independent) != rank:
        raise IdentificationError(
            IdentificationErrorCode.ILL_CONDITIONED,
            f'the base parameter rank is ambiguous (pivoted QR {rank}, ordered '
            f'{len(independent)} at tolerance {tolerance:g}); use more or richer states')
    y1 = yn[:, list(independent)]
    beta_n = scipy.linalg.lstsq(y1, yn[:, list(dependent)])[0] if dependent else \
        np.zeros((rank, 0))
    beta_n[np.abs(beta_n) < tolerance] = 0.0
    # Back to unnormalised columns: Y_j = sum_i beta_ij Y_i.
    n_ind = np.where(zero, 1.0, norms)[list(independent)]
    n_dep = np.where(zero, 1.0, norms)[list(dependent)]
    beta = beta_n * n_dep[None, :] / n_ind[:, None]
    beta[:, zero[list(dependent)]] = 0.0
    k_mat = np.zeros((rank, NUM_STANDARD))
    k_mat[np.arange(rank), list(independent)] = 1.0
    if dependent:
        k_mat[:, list(dependent)] = beta
    names = tuple(PARAMETER_NAMES[j] for j in independent)
    expressions = []
    for i in range(rank):
        parts = [_format(k_mat[i, j], PARAMETER_NAMES[j], n == 0)
                 for n, j in enumerate(j for j in range(NUM_STANDARD) if k_mat[i, j] != 0.0)]
        expressions.append(''.join(parts))
    return BaseParameters(
        independent=independent, dependent=dependent, beta=beta, K=k_mat, names=names,
        expressions=tuple(expressions),
        unidentifiable=tuple(PARAMETER_NAMES[j] for j in dependent if zero[j]),
        regrouped=tuple(PARAMETER_NAMES[j] for j in dependent if not zero[j]),
        tolerance=tolerance, r_diag=ordered, pivoted_diag=pivoted, samples=samples)


def _geometry_key(model: Model) -> tuple:
    """Return the model fields the base parameter structure depends on."""
    return (model.gravity, model.base_joints, model.platform_joints, model.stroke_min,
            model.stroke_max, model.upu_base_axis, model.upu_platform_axis,
            model.home_pose, model.max_condition_number, model.coulomb_velocity,
            model.screw_lead)


#: Structures already computed: (geometry key, samples, seed, tolerance) -> result.
_CACHE: Dict[tuple, BaseParameters] = {}


def base_parameters(model: Model, samples: int = 300, seed: int = 0,
                    tolerance: float = DEFAULT_TOLERANCE,
                    states: Optional[Sequence[np.ndarray]] = None) -> BaseParameters:
    """
    Return the base parameters of ``model``'s geometry (cached per geometry).

    The regressor is stacked over ``samples`` random valid states (``workspace_states``)
    or over the given ``states`` = (x, xd, xdd), each (N, 5). The structure depends on
    the geometry, gravity, the Coulomb smoothing velocity and the screw leads only, not
    on the inertial values (the zero-column test weighs each column with the default
    machine's parameter magnitudes, ``parameter_scale``).
    """
    scale = parameter_scale(standard_parameters(default_model()))
    if states is not None:
        x, xd, xdd = (np.asarray(a, dtype=np.float64) for a in states)
        return analyse_regressor(regressor_batch(model, x, xd, xdd).Y, scale, tolerance,
                                 x.shape[0])
    key = (_geometry_key(model), samples, seed, tolerance)
    if key not in _CACHE:
        x, xd, xdd = workspace_states(model, samples, seed)
        _CACHE[key] = analyse_regressor(regressor_batch(model, x, xd, xdd).Y, scale,
                                        tolerance, samples)
    return _CACHE[key]
