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
An optimised periodic excitation trajectory (Swevers, Ganseman et al. 1997).

Each task coordinate is a finite Fourier series with base pulsation w_f = 2 pi / T and
H harmonics, centred on the home pose q_0 (its mean over a period is q_0):

    q_i(t)   = q_0,i + sum_l (A_il sin(l w_f t) + B_il cos(l w_f t)),
    qd_i(t)  = sum_l l w_f (A_il cos(l w_f t) - B_il sin(l w_f t)),
    qdd_i(t) = -sum_l (l w_f)^2 (A_il sin(l w_f t) + B_il cos(l w_f t)),

exactly differentiated. With ``rest_at_start`` (default) the coefficients also satisfy
sum_l B_il = 0, sum_l l A_il = 0 and sum_l l^2 B_il = 0, so every period starts and ends
at the home pose at rest (q = q_0, qd = qdd = 0 at t = 0, T, 2T, ...): the machine can
enter and leave it from standstill at home.

The coefficients minimise the condition number of the column-equilibrated stacked base
regressor over one period (``design_excitation``; column equilibration makes it
independent of the parameters' units and is within a factor sqrt(r) of the best
diagonal scaling, van der Sluis 1969). The optimiser (SLSQP, ``scipy.optimize.minimize``,
on the normalised coefficients in [-1, 1] from a random start drawn with ``seed``:
deterministic) minimises the smooth bound log sigma_max + log (sum_i sigma_i^-2)^(1/2)
of log cond, subject to limits checked on a dense time grid: every leg inside its stroke
by ``margin``, the actuation Jacobian's condition number below ``cond_fraction`` times
``model.max_condition_number``, the UPU constraint solvable, and optional leg speed and
acceleration limits. Each limit enters as one smooth constraint, the
Kreisselmeier-Steinhauser minimum of its normalised margins over the grid (a lower bound
of the true minimum). The result is checked on the grid again and, if needed, shrunk
towards home until every limit holds.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Callable, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import inverse_dynamics_batch, Model, Status
from pm5dyn_ros.ident.base import base_parameters, BaseParameters
from pm5dyn_ros.ident.regressor import (
    IdentificationError, IdentificationErrorCode, regressor_batch,
)
import scipy.linalg
import scipy.optimize

#: Default period (s) and number of harmonics of the designed excitation.
DEFAULT_PERIOD = 6.0
DEFAULT_HARMONICS = 5
#: Amplitude of one normalised coefficient: m for X, Y, Z; rad for alpha, beta.
COEFFICIENT_SCALE = (0.05, 0.05, 0.05, 0.1, 0.1)
#: Sharpness of the Kreisselmeier-Steinhauser smooth minimum of the limit margins.
KS_SHARPNESS = 50.0
NUM_LEGS = 5


@dataclass(frozen=True)
class ExcitationLimits:
    """
    The worst values of a trajectory on a dense time grid over one period.

    ``stroke_margin`` (m): the smallest distance of any leg to its stroke limits;
    ``jacobian_condition``: the largest condition number of J_x; ``leg_speed`` (m/s),
    ``leg_acceleration`` (m/s^2): the largest |ldot|, |lddot|; ``solvable``: the UPU
    constraint has a solution everywhere.
    """

    stroke_margin: float
    jacobian_condition: float
    leg_speed: float
    leg_acceleration: float
    solvable: bool


@dataclass(frozen=True, eq=False)
class ExcitationTrajectory:
    """
    A periodic multi-sine trajectory in x = (X, Y, Z, alpha, beta) (module docstring).

    ``period`` T (s); ``center`` q_0 (5,); ``sine`` A and ``cosine`` B (5, H) position
    amplitudes (m, rad). Design record: ``seed``, ``condition_number`` (the
    column-equilibrated base regressor over one period at ``design_samples`` points),
    ``limits`` (``ExcitationLimits`` on the dense check grid), ``iterations`` and
    ``seconds`` of the optimisation.
    """

    period: float
    center: Tuple[float, ...]
    sine: np.ndarray
    cosine: np.ndarray
    seed: int = 0
    condition_number: float = math.nan
    limits: Optional[ExcitationLimits] = None
    design_samples: int = 0
    iterations: int = 0
    seconds: float = 0.0

    @property
    def harmonics(self) -> int:
        """Return H, the number of harmonics."""
        return int(self.sine.shape[1])

    @property
    def pulsation(self) -> float:
        """Return the base pulsation w_f = 2 pi / T (rad/s)."""
        return 2.0 * math.pi / self.period

    def sample(self, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return x, xd, xdd, each (N, 5), at the times t (s), analytically."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        w = self.pulsation * np.arange(1, self.harmonics + 1)  # (H,)
        phase = t[:, None] * w[None, :]  # (N, H)
        s, c = np.sin(phase), np.cos(phase)
        a, b = self.sine.T, self.cosine.T  # (H, 5)
        x = np.asarray(self.center) + s @ a + c @ b
        xd = (c * w) @ a - (s * w) @ b
        xdd = -((s * w ** 2) @ a + (c * w ** 2) @ b)
        return x, xd, xdd

    def times(self, rate_hz: float, periods: float = 1.0) -> np.ndarray:
        """Return sample times 0, 1/rate, ... over ``periods`` periods (end excluded)."""
        n = int(round(periods * self.period * rate_hz))
        return np.arange(n) / rate_hz


def _null_basis(rows: np.ndarray, size: int) -> np.ndarray:
    """Return an orthonormal basis (size, k) of the null space of ``rows``."""
    if rows.shape[0] == 0:
        return np.eye(size)
    return scipy.linalg.null_space(rows)


class _Coefficients:
    """Maps normalised free variables v to the amplitudes (A, B) of the five coordinates."""

    def __init__(self, harmonics: int, rest_at_start: bool) -> None:
        ell = np.arange(1, harmonics + 1, dtype=np.float64)
        if rest_at_start:
            self.na = _null_basis(ell[None, :], harmonics)
            self.nb = _null_basis(np.vstack([np.ones(harmonics), ell ** 2]), harmonics)
        else:
            self.na = self.nb = np.eye(harmonics)
        self.ka, self.kb = self.na.shape[1], self.nb.shape[1]
        self.size = 5 * (self.ka + self.kb)
        self.scale = np.asarray(COEFFICIENT_SCALE)[:, None]

    def amplitudes(self, v: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        va = v[:5 * self.ka].reshape(5, self.ka)
        vb = v[5 * self.ka:].reshape(5, self.kb)
        return self.scale * (va @ self.na.T), self.scale * (vb @ self.nb.T)


def trajectory_limits(model: Model, trajectory: ExcitationTrajectory,
                      samples: int = 2000) -> ExcitationLimits:
    """Return the worst stroke margin, Jacobian condition, leg speed and acceleration."""
    t = np.arange(samples) * (trajectory.period / samples)
    res = inverse_dynamics_batch(model, *trajectory.sample(t))
    status = np.asarray(res.status)
    solvable = not np.any(status & int(Status.CONSTRAINT_UNSOLVABLE | Status.INVALID_INPUT))
    with np.errstate(invalid='ignore'):
        return ExcitationLimits(
            stroke_margin=float(np.min(res.stroke_margin)) if solvable else -math.inf,
            jacobian_condition=float(np.max(res.cond)) if solvable else math.inf,
            leg_speed=float(np.max(np.abs(res.ld))) if solvable else math.inf,
            leg_acceleration=float(np.max(np.abs(res.ldd))) if solvable else math.inf,
            solvable=solvable)


def _singular_values(w: np.ndarray) -> np.ndarray:
    """
    Return the singular values of the column-equilibrated W (empty if a column is 0).

    They are those of R in W D = Q R (R is r x r: cheap), D = diag(1 / |column|).
    """
    norms = np.linalg.norm(w, axis=0)
    if not np.all(norms > 0.0) or not np.isfinite(w).all():
        return np.zeros(0)
    return np.linalg.svd(np.linalg.qr(w / norms, mode='r'), compute_uv=False)


def equilibrated_condition(w: np.ndarray) -> float:
    """Return cond(W D), D = diag(1 / |column|): the unit-free condition number of W."""
    sv = _singular_values(w)
    return float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0.0 else math.inf


def design_excitation(model: Model, period: float = DEFAULT_PERIOD,
                      harmonics: int = DEFAULT_HARMONICS, seed: int = 0,
                      margin: float = 0.01, cond_fraction: float = 0.5,
                      max_leg_speed: Optional[float] = 0.4,
                      max_leg_acceleration: Optional[float] = 4.0,
                      rest_at_start: bool = True, design_samples: int = 80,
                      check_samples: int = 1000, max_iterations: int = 40,
                      base: Optional[BaseParameters] = None,
                      progress: Optional[Callable[[int, int], None]] = None
                      ) -> ExcitationTrajectory:
    """
    Return an excitation trajectory with a minimal base-regressor condition number.

    ``period`` T (s) and ``harmonics`` H define the Fourier series (module docstring);
    ``seed`` the random start (the result is deterministic for a seed); ``margin`` (m)
    the distance kept from the stroke limits; ``cond_fraction`` the fraction of
    ``model.max_condition_number`` the Jacobian's condition number stays below;
    ``max_leg_speed`` (m/s), ``max_leg_acceleration`` (m/s^2) optional actuator limits.
    The regressor is stacked over ``design_samples`` points of one period, the limits
    checked at ``check_samples``; ``max_iterations`` bounds the SLSQP iterations (about
    0.3 s each with the defaults: 10-20 s in all on an idle 2-core machine).
    ``progress(done, max_iterations)`` is called after each SLSQP iteration (and with
    done = max_iterations at the end). Raises IdentificationError (ILL_CONDITIONED) when
    the random start, shrunk inside the limits, does not excite every base parameter.
    """
    if period <= 0.0 or harmonics < 1 or (rest_at_start and harmonics < 3):
        raise ValueError('need period > 0 and harmonics >= 1 (>= 3 with rest_at_start)')
    started = time.perf_counter()
    base = base_parameters(model) if base is None else base
    coef = _Coefficients(harmonics, rest_at_start)
    center = tuple(float(v) for v in model.home_pose)
    cond_limit = cond_fraction * model.max_condition_number
    t_design = np.arange(design_samples) * (period / design_samples)
    t_check = np.arange(check_samples) * (period / check_samples)

    def trajectory(v: np.ndarray) -> ExcitationTrajectory:
        a, b = coef.amplitudes(v)
        return ExcitationTrajectory(period, center, a, b, seed)

    def margins(v: np.ndarray) -> np.ndarray:
        """
        Return the normalised limit margins on the check grid (>= 0: inside).

        One array per limit (stroke by ``margin``, Jacobian condition, leg speed and
        acceleration), flattened; an unsolvable sample counts as -1 everywhere.
        """
        res = inverse_dynamics_batch(model, *trajectory(v).sample(t_check))
        bad = (np.asarray(res.status) & int(Status.CONSTRAINT_UNSOLVABLE)) != 0
        groups = [(np.asarray(res.stroke_margin) - margin) / 0.01,
                  np.repeat((cond_limit - np.asarray(res.cond))[:, None] / cond_limit,
                            NUM_LEGS, axis=1)]
        if max_leg_speed is not None:
            groups.append((max_leg_speed - np.abs(res.ld)) / max_leg_speed)
        if max_leg_acceleration is not None:
            groups.append((max_leg_acceleration - np.abs(res.ldd)) / max_leg_acceleration)
        out = []
        for g in groups:
            g = np.where(bad[:, None] | ~np.isfinite(g), -1.0, g)
            out.append(g.ravel())
        return np.concatenate(out)

    def violation(v: np.ndarray) -> float:
        return float(np.sum(np.minimum(margins(v), 0.0) ** 2))

    def smooth_min(v: np.ndarray) -> np.ndarray:
        """Return a smooth lower bound of each limit's smallest margin (KS function)."""
        g = margins(v).reshape(-1, t_check.size * NUM_LEGS)
        low = g.min(axis=1)
        return low - np.log(np.sum(np.exp(-KS_SHARPNESS * (g - low[:, None])), axis=1)) \
            / KS_SHARPNESS

    def singular_values(v: np.ndarray) -> np.ndarray:
        reg = regressor_batch(model, *trajectory(v).sample(t_design),
                              columns=base.independent)
        rows = np.isfinite(reg.Y).all(axis=1)
        return _singular_values(reg.Y[rows])

    def condition(v: np.ndarray) -> float:
        reg = regressor_batch(model, *trajectory(v).sample(t_design),
                              columns=base.independent)
        return equilibrated_condition(reg.Y[np.isfinite(reg.Y).all(axis=1)])

    def objective(v: np.ndarray) -> float:
        # log sigma_max + log (sum sigma_i^-2)^(1/2): a smooth bound of log cond (within
        # log sqrt(r) of it), the A-optimality of the equilibrated regressor.
        sv = singular_values(v)
        return (math.log(sv[0]) + 0.5 * math.log(float(np.sum(sv ** -2.0)))
                if sv.size and sv[-1] > 0.0 else 50.0)

    def shrink(v: np.ndarray) -> np.ndarray:
        """Return s v with the largest s in [0, 1] (bisection) inside every limit."""
        if violation(v) == 0.0:
            return v
        low, high = 0.0, 1.0
        for _ in range(20):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if violation(mid * v) == 0.0 else (low, mid)
        return low * v

    rng = np.random.default_rng(seed)
    v = 0.8 * shrink(rng.uniform(-1.0, 1.0, coef.size))  # strictly inside the limits
    if not math.isfinite(condition(v)):
        raise IdentificationError(IdentificationErrorCode.ILL_CONDITIONED,
                                  'the random start does not excite every base parameter; '
                                  'try another seed or more harmonics')
    done = [0]

    def iteration(_: np.ndarray) -> None:
        done[0] += 1
        if progress is not None:
            progress(min(done[0], max_iterations), max_iterations)

    sol = scipy.optimize.minimize(objective, v, method='SLSQP',
                                  bounds=[(-1.0, 1.0)] * coef.size,
                                  constraints=[{'type': 'ineq', 'fun': smooth_min}],
                                  options={'maxiter': max_iterations, 'eps': 1e-6},
                                  callback=iteration)
    if progress is not None:
        progress(max_iterations, max_iterations)
    iterations = int(sol.nit)
    if np.all(np.isfinite(sol.x)) and objective(sol.x) < objective(v):
        v = sol.x
    v = shrink(v)
    best = trajectory(v)
    return ExcitationTrajectory(
        period, center, best.sine, best.cosine, seed, condition(v),
        trajectory_limits(model, best, check_samples), design_samples, iterations,
        time.perf_counter() - started)
