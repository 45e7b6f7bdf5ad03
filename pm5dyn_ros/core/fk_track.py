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
Forward kinematics along a measured motion: the pose of every joint-state sample.

A measured trajectory moves little between samples, so each pose is Newton's method
x <- x - J_x^-1 (l(x) - l*) on the numpy kinematics (``residual.pose_kinematics``: J_x in
one evaluation, no kernel rows), started close:

- one sample (``track_one``): from the previous pose;
- a batch (``track_batch``): the robust core FK (``forward.forward_kinematics_batch``,
  damped, from the home pose or a guess) every ``COARSE`` samples; Newton every ``FINE``
  samples from poses interpolated linearly between those; then every sample from the
  cubic Hermite interpolation of the fine poses and their rates x_dot = J_x^-1 l_dot,
  which is usually within ``TOLERANCE`` already, so one evaluation checks it.

A sample Newton does not bring within ``TOLERANCE`` in ``ITERATIONS`` gets the robust FK
from its guess; if that fails too it is reported as not converged, never given a pose
from another assembly branch.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core.forward import FKStatus, forward_kinematics_batch
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.residual import pose_kinematics, PoseKinematics

#: Largest leg-length residual max_k |l_k(x) - l*_k| of a converged pose (m), and the
#: residual from which one more Newton step is taken as the last (see ``newton``).
TOLERANCE = 1e-9
FINAL = 1e-6
#: Newton iterations from a guess before the robust FK takes over.
ITERATIONS = 8
#: Samples between the robust seeds, and between the Newton seeds, of a batch.
COARSE = 256
FINE = 16
_LOST = int(FKStatus.INVALID_INPUT | FKStatus.CONSTRAINT_UNSOLVABLE | FKStatus.NO_CONVERGENCE)
_FIELDS = [f.name for f in dataclasses.fields(PoseKinematics)]


def newton(model: Model, target: np.ndarray, x: np.ndarray,
           iterations: int = ITERATIONS) -> Tuple[np.ndarray, PoseKinematics, np.ndarray]:
    """
    Return (x, kinematics, converged) for lengths ``target`` from guesses ``x``.

    Shapes (5,) or (N, 5); a batch re-evaluates only the samples still iterating.
    Converged: max_k |l_k - l*_k| <= TOLERANCE, or <= FINAL before a last step (Newton's
    quadratic convergence leaves ~1e-12 m after it), which is then taken without a new
    evaluation: the kinematics are those of the last evaluation, within FINAL of x.
    """
    x = np.array(x, dtype=np.float64)
    if x.ndim == 1:
        for i in range(iterations + 1):
            pk = pose_kinematics(model, x.tolist())
            err = pk.l - target
            worst = float(np.abs(err).max())
            ok = bool(worst <= FINAL and pk.ok)
            if worst <= TOLERANCE or i == iterations or not np.isfinite(pk.J).all():
                return x, pk, np.asarray(ok and worst <= TOLERANCE)
            try:
                x = x - np.linalg.solve(pk.J, err)
            except np.linalg.LinAlgError:
                return x, pk, np.asarray(False)
            if ok:
                return x, pk, np.asarray(True)
    pk = pose_kinematics(model, list(x.T))
    converged = np.zeros(x.shape[0], dtype=bool)
    active = np.arange(x.shape[0])
    sub = pk
    for i in range(iterations + 1):
        err = sub.l - target[active]
        with np.errstate(invalid='ignore'):
            worst = np.abs(err).max(axis=1)
            small = (worst <= FINAL) & sub.ok
        converged[active[small]] = True
        move = ~(worst <= TOLERANCE) & np.isfinite(sub.J).all(axis=(1, 2))
        if i == iterations:
            converged[active[~(worst <= TOLERANCE)]] = False
            break
        if not move.any():
            break
        active, jac, err, small = active[move], sub.J[move], err[move], small[move]
        try:
            step = np.linalg.solve(jac, err[..., None])[..., 0]
        except np.linalg.LinAlgError:
            regular = np.abs(np.linalg.det(jac)) > 0.0
            active, jac, err, small = active[regular], jac[regular], err[regular], small[regular]
            step = np.linalg.solve(jac, err[..., None])[..., 0]
        x[active] -= step
        active = active[~small]  # the last step of the small ones is taken: done
        if active.size == 0:
            break
        sub = pose_kinematics(model, list(x[active].T))
        for name in _FIELDS:
            getattr(pk, name)[active] = getattr(sub, name)
    return x, pk, converged


def _robust(model: Model, target: np.ndarray, guess: np.ndarray
            ) -> Tuple[np.ndarray, np.ndarray]:
    """Return (x, found) of the core's damped FK of (M, 5) lengths from (M, 5) guesses."""
    res = forward_kinematics_batch(model, target, guess)
    return res.x, (res.status & _LOST) == 0


def track_one(model: Model, lengths: np.ndarray,
              previous: Optional[np.ndarray]) -> Tuple[np.ndarray, PoseKinematics, bool]:
    """Return (x, kinematics, converged) of one sample, from the previous pose (or home)."""
    guess = np.asarray(model.home_pose if previous is None else previous, dtype=np.float64)
    x, pk, ok = newton(model, lengths, guess)
    if not ok:
        rx, found = _robust(model, lengths[None, :], guess[None, :])
        if not found[0]:
            return x, pk, False
        x, pk, ok = newton(model, lengths, rx[0], iterations=1)
    return x, pk, bool(ok)


def _solve(model: Model, target: np.ndarray, init: np.ndarray
           ) -> Tuple[np.ndarray, PoseKinematics, np.ndarray]:
    """Newton from ``init``; the robust FK for the samples it leaves unconverged."""
    x, pk, converged = newton(model, target, init)
    lost = np.flatnonzero(~converged)
    if lost.size:
        rx, found = _robust(model, target[lost], init[lost])
        again = lost[found]
        if again.size:
            fx, fpk, fok = newton(model, target[again], rx[found], iterations=1)
            x[again] = fx
            for name in _FIELDS:
                getattr(pk, name)[again] = getattr(fpk, name)
            converged[again] = fok
    return x, pk, converged


def track_batch(model: Model, lengths: np.ndarray, times: Optional[np.ndarray] = None,
                rates: Optional[np.ndarray] = None, guess: Optional[Sequence[float]] = None,
                ) -> Tuple[np.ndarray, PoseKinematics, np.ndarray]:
    """
    Return (x (N, 5), kinematics, converged (N,)) of a time series of lengths (N, 5).

    ``times`` (N,) s, increasing (default: the sample index) place the interpolation;
    with ``rates`` (N, 5), the measured l_dot per second of ``times``, the guesses are
    Hermite (module docstring), else linear. ``guess`` starts the robust FK (default home).
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    n = lengths.shape[0]
    t = np.arange(n, dtype=np.float64) if times is None else np.asarray(times, np.float64)
    start = np.asarray(model.home_pose if guess is None else guess, dtype=np.float64)
    at = np.arange(n)
    coarse = np.unique(np.r_[at[::COARSE], n - 1])
    cx, found = _robust(model, lengths[coarse], np.tile(start, (coarse.size, 1)))
    if not found.any():
        return _solve(model, lengths, np.tile(start, (n, 1)))
    fine = np.unique(np.r_[at[::FINE], n - 1])
    fx, fpk, fok = _solve(model, lengths[fine], _linear(t[fine], t[coarse[found]], cx[found]))
    if not fok.any():
        return _solve(model, lengths, np.tile(start, (n, 1)))
    if rates is None or fok.sum() < 2:
        return _solve(model, lengths, _linear(t, t[fine[fok]], fx[fok]))
    keep = fine[fok]
    xd = np.linalg.solve(fpk.J[fok], np.asarray(rates, dtype=np.float64)[keep][..., None])
    return _solve(model, lengths, _hermite(t, t[keep], fx[fok], xd[..., 0]))


def _linear(t: np.ndarray, knots: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Return the (len(t), 5) linear interpolation of the knots' values (clamped)."""
    return np.stack([np.interp(t, knots, values[:, j]) for j in range(5)], axis=1)


def _hermite(t: np.ndarray, knots: np.ndarray, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
    """Return the cubic Hermite interpolation at t of poses x with rates xd at the knots."""
    seg = np.clip(np.searchsorted(knots, t, side='right') - 1, 0, knots.size - 2)
    t0, t1 = knots[seg], knots[seg + 1]
    span = (t1 - t0)[:, None]
    s = np.clip((t - t0)[:, None] / span, 0.0, 1.0)
    h00, h10 = (1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2
    h01, h11 = s * s * (3 - 2 * s), s * s * (s - 1)
    return (h00 * x[seg] + h10 * span * xd[seg] + h01 * x[seg + 1] + h11 * span * xd[seg + 1])
