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
Identification from measured samples: WLS, then the physically consistent estimate.

``identify`` checks the data (``wls.check_data``), builds the base regressor from the
kernel (``regressor.regressor_batch``), reduces it to one triangular factor per leg
(``wls.LegFactors``), checks the excitation, solves the per-leg weighted least squares
and, if asked, the semidefinite program of ``consistent`` (docs/identification.md 4-5).
A failed consistent fit does not discard the WLS result: it is returned with
``consistent_error`` set.
"""

from __future__ import annotations

import time
from typing import Callable, Dict, Optional, Tuple, Union

import numpy as np
from pm5dyn_ros.core import Model, Status, WrenchFrame
from pm5dyn_ros.ident.base import base_parameters, BaseParameters
from pm5dyn_ros.ident.consistent import (
    consistent_estimate, ConsistentEstimate, ConsistentFitError, INACTIVE_NAMES,
    inactive_values, min_eigenvalue,
)
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, NUM_LEGS, NUM_STANDARD, PARAMETER_NAMES,
    parameter_scale, regressor_batch, standard_parameters,
)
from pm5dyn_ros.ident.result import IdentificationResult
from pm5dyn_ros.ident.wls import (
    check_data, DEFAULT_MAX_CONDITION, excitation_check, LegFactors, weighted_least_squares,
)

#: An unseen standard parameter "moved" when it changed by more than this fraction of
#: max(|CAD value|, floor) (``regressor.parameter_scale``).
MOVED_TOLERANCE = 1e-3


def moved_parameters(base: BaseParameters, pi: np.ndarray, pi_cad: np.ndarray
                     ) -> Tuple[str, ...]:
    """Return the unseen standard parameters of pi that left CAD (MOVED_TOLERANCE)."""
    scale = parameter_scale(pi_cad)
    seen = set(base.independent)
    return tuple(PARAMETER_NAMES[j] for j in range(NUM_STANDARD) if j not in seen
                 and abs(pi[j] - pi_cad[j]) > MOVED_TOLERANCE * scale[j])


def identify(model: Model, x: object, xd: object, xdd: object, f: object,
             force: object = None, moment: object = None,
             frame: Union[WrenchFrame, np.ndarray] = WrenchFrame.PLATFORM, *,
             base: Optional[BaseParameters] = None, iterations: int = 2,
             max_condition: float = DEFAULT_MAX_CONDITION, min_samples: Optional[int] = None,
             consistent: bool = True,
             progress: Optional[Callable[[str], None]] = None) -> IdentificationResult:
    """
    Identify the base parameters from N measured samples.

    ``model`` is the CAD model (geometry, fixed values, the anchor of the unseen
    values); x, xd, xdd (N, 5) the task states, f (N, 5) the measured actuator forces
    (N), force / moment (N, 3) the measured external wrench on the platform in
    ``frame`` (see ``inverse_dynamics_batch``), or None. ``consistent`` also runs the
    physically consistent fit; its failure is returned in ``consistent_error`` (the WLS
    result stays). ``progress(text)`` hears of each step. Raises
    ``IdentificationError``: BAD_INPUT, NAN_IN_DATA, INVALID_SAMPLES (states the kernel
    flags: outside the strokes, singular, unsolvable), TOO_FEW_SAMPLES (N <
    ``min_samples``, default r), and ILL_CONDITIONED (naming the base parameters the
    data do not excite).
    """
    say = progress if progress is not None else (lambda text: None)
    seconds: Dict[str, float] = {}
    started = time.perf_counter()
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
    say(f'regressor of {n} samples, {r} base parameters')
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
    factors = LegFactors.of(reg.Y, f.reshape(-1) - reg.offset)
    del reg
    seconds['regressor'] = time.perf_counter() - started
    mark = time.perf_counter()
    excitation_check(factors.regressor(), base.names, max_condition)
    pi_cad = standard_parameters(model)
    cad = base.values(pi_cad)
    wls = weighted_least_squares(factors, iterations)
    cond = excitation_check(wls.r, base.names, max_condition)
    seconds['wls'] = time.perf_counter() - mark
    result_consistent, error = None, None
    if consistent:
        try:
            result_consistent = _consistent(base, wls.r / np.sqrt(wls.scale2), wls.estimate,
                                            model, factors, say)
        except ConsistentFitError as exc:
            error = exc
        seconds['consistent'] = (result_consistent.seconds if result_consistent is not None
                                 else error.seconds)
    return IdentificationResult(
        base=base, estimate=wls.estimate, std=np.sqrt(np.diag(wls.cov)), cov=wls.cov,
        cad=cad, leg_sigma=wls.leg_sigma, condition_number=cond,
        residual_rms_cad=factors.residual_rms(cad),
        residual_rms=factors.residual_rms(wls.estimate), standard_cad=pi_cad,
        consistent=result_consistent, samples=n, equations=NUM_LEGS * n,
        consistent_error=error, seconds=seconds)


def _consistent(base: BaseParameters, a_mat: np.ndarray, pi_wls: np.ndarray, model: Model,
                factors: LegFactors, say: Callable[[str], None]) -> ConsistentEstimate:
    """Run the consistent fit and check its result (a ConsistentFitError if it fails)."""
    say('physically consistent fit (semidefinite program)')
    pi, inactive, distance, iterations, seconds, status = consistent_estimate(
        base, a_mat, pi_wls, model)
    pi_cad = standard_parameters(model)
    v_cad = np.concatenate([pi_cad, inactive_values(model)])
    worst = min_eigenvalue(np.concatenate([pi, inactive]), v_cad)
    if not worst > 0.0:
        raise ConsistentFitError(
            IdentificationErrorCode.NOT_CONVERGED,
            f'the physically consistent fit ended ({status}, {iterations} iterations, '
            f'{seconds:.1f} s) with a pseudo-inertia eigenvalue of {worst:.3g} < 0: not '
            'consistent; the WLS estimate is kept; try --estimate wls, or a richer '
            'recording', stage='check', status=status, seconds=seconds)
    pb = base.values(pi)
    return ConsistentEstimate(pi, pb, dict(zip(INACTIVE_NAMES, inactive.tolist())),
                              moved_parameters(base, pi, pi_cad), factors.residual_rms(pb),
                              distance, worst, iterations, seconds, status)
