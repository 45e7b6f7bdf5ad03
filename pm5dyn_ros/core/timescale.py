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
The time-scaling factor that brings a trajectory inside the drives' limits (docs/limits.md §3).

Slowing a trajectory by s (x(t) -> x(t/s)) divides every velocity by s and every
acceleration by s^2 (γ̇, l̇ too: they are linear in ẋ; γ̈, l̈ quadratic in (ẋ, ẍ)). With
w = 1/s, each actuator force splits into parts that scale differently:

    f(w) = f_static + f_inertial w^2 + c_v l̇ w + c_c tanh(l̇ w / v_c)

f_static (gravity and the external load) does not scale; f_inertial (the rigid bodies'
inertial and velocity-product terms, plus the reflected rotor mass times l̈) scales with
w^2; the viscous and Coulomb terms are the model's drive terms. ``split_forces`` computes
the split from a computed batch: f_inertial is the inverse dynamics of the same motion
without gravity and load, f_static the rest of f_rigid. Leg speed is |l̇| w, acceleration
|l̈| w^2, power |f(w) l̇| w, and the RMS window of W seconds covers W w of the original time.

``time_scale`` returns the smallest s from which every slower run is inside every limit:
each sample's largest violating s is found on a logarithmic grid of s (``GRID``) from
slow to fast and refined by bisection, the RMS rating likewise on the whole series. When
the static part alone exceeds a limit, no slowing helps: ``TimeScale.exists`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional, Tuple, Union

import numpy as np
from pm5dyn_ros.core.dynamics import inverse_dynamics_batch
from pm5dyn_ros.core.limits import (
    DriveLimits, NUM_LEGS, peak_rms, Quantity, SAMPLE_QUANTITIES, Utilisation, utilisation,
)
from pm5dyn_ros.core.model import Model

#: A time-scale argument w = 1/s: one number, or one per sample ((N, 1)).
Scale = Union[float, np.ndarray]
#: A trajectory: times t (N,) in s -> x, xd, xdd (each (N, 5)).
Motion = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray, np.ndarray]]

#: The grid of s searched, from slow to fast: 10^3 down to 10^-3, 32 points a decade.
GRID = np.logspace(3.0, -3.0, 6 * 32 + 1)
#: Bisection steps after the grid: the grid step (7.5 %) / 2^32, below 2e-11 relative.
BISECTIONS = 32


@dataclass(frozen=True)
class ForceSplit:
    """
    The parts of N samples' forces that scale differently with the time scale, (N, 5) each.

    ``static``: gravity and external load; ``inertial``: the part proportional to 1/s^2;
    ``ld``, ``ldd``: leg rates and accelerations at s = 1 (the drive terms follow from
    them and the model).
    """

    static: np.ndarray
    inertial: np.ndarray
    ld: np.ndarray
    ldd: np.ndarray

    def select(self, rows: np.ndarray) -> 'ForceSplit':
        """Return the split of the samples ``rows`` (index or mask)."""
        return ForceSplit(self.static[rows], self.inertial[rows], self.ld[rows],
                          self.ldd[rows])

    @staticmethod
    def concatenate(parts: Tuple['ForceSplit', ...]) -> 'ForceSplit':
        """Return the splits of several batches as one."""
        if not parts:
            empty = np.zeros((0, NUM_LEGS))
            return ForceSplit(empty, empty, empty, empty)
        return ForceSplit(*(np.concatenate([getattr(p, name) for p in parts])
                            for name in ('static', 'inertial', 'ld', 'ldd')))


def split_forces(model: Model, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray,
                 f_rigid: np.ndarray, ld: np.ndarray, ldd: np.ndarray) -> ForceSplit:
    """
    Return the split of computed samples: task states x, xd, xdd (N, 5) and their results.

    ``f_rigid``, ``ld``, ``ldd`` (N, 5) are the batch's ``DynamicsResult`` fields (reused);
    one more batch of inverse dynamics, on the model without gravity and load, gives the
    inertial part. Gravity and load enter the virtual-work balance linearly and apart
    from the motion (docs/model.md §5), so f_rigid - inertial is exactly the static part.
    """
    moving = replace(model, gravity=(0.0, 0.0, 0.0))
    inertial = inverse_dynamics_batch(moving, x, xd, xdd).f_rigid
    ldd = np.asarray(ldd, dtype=np.float64)
    reflected = np.asarray(model.reflected_mass)
    return ForceSplit(static=np.asarray(f_rigid) - inertial,
                      inertial=inertial + reflected * ldd,
                      ld=np.asarray(ld, dtype=np.float64), ldd=ldd)


def scaled_forces(model: Model, split: ForceSplit, w: Scale) -> np.ndarray:
    """Return the (N, 5) forces of the samples slowed by s = 1/w (module docstring)."""
    f = split.static + split.inertial * (w * w)
    if model.has_drive_terms:
        f = (f + np.asarray(model.viscous) * split.ld * w
             + np.asarray(model.coulomb) * np.tanh(split.ld * (w / model.coulomb_velocity)))
    return f


def scaled_utilisation(model: Model, split: ForceSplit, w: Scale) -> Utilisation:
    """Return the samples' utilisation when slowed by s = 1/w (w a number or (N, 1))."""
    return utilisation(model.limits, scaled_forces(model, split, w), split.ld * w,
                       split.ldd * (w * w))


def scaled_ratio(model: Model, split: ForceSplit, w: Scale) -> np.ndarray:
    """Return each sample's largest per-sample utilisation (N,) when slowed by s = 1/w."""
    return scaled_utilisation(model, split, w).worst


def scaled_rms_ratios(model: Model, stamps_ns: np.ndarray, split: ForceSplit,
                      w: float) -> np.ndarray:
    """Return the (5,) RMS rating / limit when slowed by s = 1/w (0: no RMS limit)."""
    limits = model.limits
    if not limits.limited(Quantity.RMS_FORCE) or len(stamps_ns) == 0:
        return np.zeros(NUM_LEGS)
    if w == 0.0:  # infinitely slow: a window of W > 0 shrinks to one sample
        f = split.static
        rms = (np.abs(f).max(axis=0) if limits.rms_window > 0.0
               else peak_rms(0.0, stamps_ns, f))
    else:
        rms = peak_rms(limits.rms_window * w, stamps_ns, scaled_forces(model, split, w))
    return rms / limits.bound(Quantity.RMS_FORCE)


def scaled_rms_ratio(model: Model, stamps_ns: np.ndarray, split: ForceSplit,
                     w: float) -> float:
    """Return the largest RMS force / rating when slowed by s = 1/w (0: no RMS limit)."""
    return float(np.max(scaled_rms_ratios(model, stamps_ns, split, w)))


@dataclass(frozen=True)
class TimeScale:
    """
    The time-scaling factor of a trajectory (docs/limits.md §3).

    ``factor`` s: slowed by s or more (x(t) -> x(t/s)) every limit is inside; s < 1 is
    headroom (the trajectory may run 1/s times faster). ``quantity``, ``leg`` and
    ``index`` (the sample; None for the RMS) say which limit sets it. When the static
    part alone (gravity, load) exceeds a limit no factor exists: ``exists`` is False,
    ``factor`` inf and quantity/leg/index name where. ``below_grid``: every limit stays
    inside even at the grid's fastest s (the factor is at most ``GRID[-1]``).
    """

    factor: float
    quantity: Optional[Quantity] = None
    leg: Optional[int] = None
    index: Optional[int] = None
    below_grid: bool = False

    @property
    def exists(self) -> bool:
        """Return True when some slowing brings every limit inside."""
        return bool(np.isfinite(self.factor))

    @property
    def headroom(self) -> bool:
        """Return True when the trajectory is inside with room to spare (s < 1)."""
        return self.factor < 1.0

    def text(self) -> str:
        """Return the factor in words."""
        where = '' if self.quantity is None else f' (set by {self.quantity.label}' + (
            '' if self.leg is None else f', leg {self.leg}') + ')'
        if not self.exists:
            return ('none: gravity and the external load alone exceed a limit, no slowing '
                    f'brings it inside{where}')
        if self.below_grid:
            return (f's <= {self.factor:.9g}: inside even {1.0 / self.factor:.6g} times '
                    'faster')
        if self.factor < 1.0:
            return (f's = {self.factor:.9g}: inside with headroom, may run '
                    f'{1.0 / self.factor:.6g} times faster{where}')
        return f's = {self.factor:.9g}: slow the trajectory by this factor{where}'


def time_scale(model: Model, stamps_ns: np.ndarray, split: ForceSplit) -> TimeScale:
    """
    Return the smallest s from which every slower run of the samples is inside.

    ``stamps_ns`` (N,) ascending, ``split`` of the same samples (``split_forces``); the
    limits are ``model.limits``. Per-sample limits and the RMS rating are searched apart
    (module docstring) and the larger factor wins.
    """
    limits: DriveLimits = model.limits
    static = _static_violation(model, stamps_ns, split)
    if static is not None:
        return static
    if not limits.active or len(stamps_ns) == 0:
        return TimeScale(float(GRID[-1]), below_grid=True)
    w_sample, index = _sample_bound(model, split)
    w_rms = _bisect_rms(model, stamps_ns, split)
    w = min(w_sample, w_rms)
    if not np.isfinite(w) or w <= 0.0:
        return TimeScale(float(GRID[-1]), below_grid=True)
    factor = 1.0 / w
    if w_rms < w_sample:
        leg = int(np.argmax(scaled_rms_ratios(model, stamps_ns, split, w_rms))) + 1
        return TimeScale(factor, Quantity.RMS_FORCE, leg)
    quantity, leg = _which(model, split.select(np.array([index])), w)
    return TimeScale(factor, quantity, leg, index)


def _static_violation(model: Model, stamps_ns: np.ndarray,
                      split: ForceSplit) -> Optional[TimeScale]:
    """Return the no-factor answer when the static part alone exceeds a limit, else None."""
    limits = model.limits
    over = np.abs(split.static) / limits.bound(Quantity.PEAK_FORCE)
    if over.size and over.max() > 1.0:
        i, leg = np.unravel_index(int(np.argmax(over)), over.shape)
        return TimeScale(np.inf, Quantity.PEAK_FORCE, int(leg) + 1, int(i))
    ratio = scaled_rms_ratios(model, stamps_ns, split, 0.0)
    if ratio.max() > 1.0:
        return TimeScale(np.inf, Quantity.RMS_FORCE, int(np.argmax(ratio)) + 1)
    return None


def _sample_bound(model: Model, split: ForceSplit) -> Tuple[float, int]:
    """
    Return the smallest w at which some sample first exceeds, and that sample.

    The grid is walked from slow to fast (w up), each sample from where ``_safe_bound``
    proves it inside, up to the first grid step where any sample exceeds: a sample still
    inside there cannot exceed first. Those samples' brackets (last inside w, first
    exceeding w) are bisected, dropping each that can no longer hold the smallest.
    inf when none exceeds.
    """
    lo = _safe_bound(model, split)   # inside for every w up to these
    open_ = np.flatnonzero(np.isfinite(lo))
    found = np.zeros(0, dtype=np.int64)
    hi = np.inf
    for s in GRID:
        w = 1.0 / float(s)
        walk = open_[lo[open_] < w]
        if walk.size:
            over = scaled_ratio(model, split.select(walk), w) > 1.0
            if over.any():
                found, hi = walk[over], w
                break
            lo[walk] = w
    if found.size == 0:
        return np.inf, -1
    a, b = lo[found], np.full(found.size, hi)
    for _ in range(BISECTIONS):
        keep = a < b.min()           # a sample inside beyond the best crossing: not it
        found, a, b = found[keep], a[keep], b[keep]
        mid = 0.5 * (a + b)
        over = scaled_ratio(model, split.select(found), mid[:, None]) > 1.0
        a, b = np.where(over, a, mid), np.where(over, mid, b)
    k = int(np.argmin(a))
    return float(a[k]), int(found[k])


def _safe_bound(model: Model, split: ForceSplit) -> np.ndarray:
    """
    Return per sample a w up to which every per-sample limit is provably inside (N,).

    From majorants increasing in w: |f(w)| <= A + B w + D w^2 with A = |f_static| +
    c_c, B = c_v |l̇|, D = |f_inertial|; speed |l̇| w, acceleration |l̈| w^2 and power
    (A + B w + D w^2) |l̇| w. Each is solved for its limit in closed form (the power
    conservatively, ``_cubic_bound``); inf where nothing is limited.
    """
    limits = model.limits
    a = np.abs(split.static) + np.asarray(model.coulomb)
    b = np.asarray(model.viscous) * np.abs(split.ld)
    d = np.abs(split.inertial)
    speed, accel = np.abs(split.ld), np.abs(split.ldd)
    with np.errstate(divide='ignore', invalid='ignore'):
        room = limits.bound(Quantity.PEAK_FORCE) - a
        root = np.sqrt(b * b + 4.0 * d * room)
        w_force = np.where(room <= 0.0, 0.0, np.where(
            d > 0.0, (root - b) / (2.0 * d), np.where(b > 0.0, room / b, np.inf)))
        w_force = np.where(np.isnan(w_force), np.inf, w_force)  # inf room, no motion
        w_speed = limits.bound(Quantity.SPEED) / speed
        w_accel = np.sqrt(limits.bound(Quantity.ACCELERATION) / accel)
        w_power = _cubic_bound(a, b, d, speed, limits.bound(Quantity.POWER))
    bounds = np.stack([w_force, w_speed, w_accel, w_power])
    return np.nan_to_num(bounds, nan=np.inf).min(axis=(0, 2))


def _cubic_bound(a: np.ndarray, b: np.ndarray, d: np.ndarray, speed: np.ndarray,
                 power: np.ndarray) -> np.ndarray:
    """
    Return a w with (a w + b w^2 + d w^3) speed <= power (inf: never exceeded).

    Each of the three terms kept at or below a third of power / speed: safe, closed form.
    """
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        q = power / (3.0 * speed)
        return np.minimum(np.minimum(q / a, np.sqrt(q / b)), np.cbrt(q / d))


def _bisect_rms(model: Model, stamps_ns: np.ndarray, split: ForceSplit) -> float:
    """
    Return the smallest w at which the RMS rating first exceeds (inf: never).

    An RMS is a mean of f^2, so while every sample's |f| stays within the RMS limit the
    RMS does too: the per-sample search with f_peak = f_rms gives that w cheaply, and the
    whole-series evaluations start there.
    """
    limits = model.limits
    if not limits.limited(Quantity.RMS_FORCE):
        return np.inf
    peak_only = replace(model, limits=DriveLimits(peak_force=limits.rms_force))
    lo, _ = _sample_bound(peak_only, split)
    if not np.isfinite(lo):
        return np.inf
    for s in GRID:
        w = 1.0 / float(s)
        if w <= lo:
            continue
        if scaled_rms_ratio(model, stamps_ns, split, w) > 1.0:
            hi = w
            break
        lo = w
    else:
        return np.inf
    return _illinois(lambda w: scaled_rms_ratio(model, stamps_ns, split, w) - 1.0, lo, hi)


def _illinois(excess: Callable[[float], float], lo: float, hi: float) -> float:
    """
    Return the largest w found with excess(w) <= 0, from a bracket excess(lo) <= 0 < excess(hi).

    Regula falsi with the Illinois step (each evaluation is a pass over the whole series),
    keeping the bracket, to a relative width of 1e-10.
    """
    e_lo, e_hi = excess(lo), excess(hi)
    side = 0
    for _ in range(4 * BISECTIONS):
        if hi - lo <= 1e-10 * hi:
            break
        mid = (lo * e_hi - hi * e_lo) / (e_hi - e_lo) if e_hi != e_lo else 0.5 * (lo + hi)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        e_mid = excess(mid)
        if e_mid > 0.0:
            hi, e_hi = mid, e_mid
            e_lo = e_lo * 0.5 if side == -1 else e_lo
            side = -1
        else:
            lo, e_lo = mid, e_mid
            e_hi = e_hi * 0.5 if side == 1 else e_hi
            side = 1
    return lo


def _which(model: Model, one: ForceSplit, w: float) -> Tuple[Quantity, int]:
    """Return the quantity and leg (1-based) nearest their limit in one sample at w."""
    ratios = scaled_utilisation(model, one, w).stacked()[0]
    q, leg = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
    return SAMPLE_QUANTITIES[int(q)], int(leg) + 1


def slowed(motion: Motion, factor: float) -> Motion:
    """Return ``motion`` slowed by ``factor`` s: x(t/s), xd(t/s) / s, xdd(t/s) / s^2."""
    if not (factor > 0.0 and np.isfinite(factor)):
        raise ValueError(f'time-scaling factor must be a finite number > 0, got {factor!r}')

    def run(t: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, xd, xdd = motion(np.asarray(t, dtype=np.float64) / factor)
        return x, xd / factor, xdd / (factor * factor)
    return run
