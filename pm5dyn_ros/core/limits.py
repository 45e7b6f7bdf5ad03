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
The drives' limits: per-sample utilisation, status flags, windowed RMS force (docs/limits.md).

``DriveLimits`` holds the limits of the five actuators (``model.limits.*``; 0 = no limit).
``utilisation`` turns a sample's (or N samples') forces f, leg rates l̇ and accelerations l̈
into per-leg ratios |f| / f_peak, |l̇| / v_max, |l̈| / a_max and |f l̇| / P_max (0 where a
leg has no limit) and ``LimitStatus`` flags (a ratio above 1 is exceeded). ``SlidingRms``
follows the RMS force over a trailing window of ``rms_window`` seconds, chunk by chunk, for
the continuous rating; ``violations`` lists one sample's exceeded limits (leg, value,
limit), as the node's diagnostics report them. Everything is numpy, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import List, Optional, Tuple

import numpy as np
from pm5dyn_ros.core.parameters import NUM_LEGS


class LimitStatus(enum.IntFlag):
    """Which limits a sample exceeds (0 = every limit inside). Several flags may be set."""

    OK = 0
    PEAK_FORCE = 1
    RMS_FORCE = 2
    SPEED = 4
    ACCELERATION = 8
    POWER = 16


class Quantity(enum.Enum):
    """A limited quantity: its parameter name (``model.limits.<value>``) and unit."""

    PEAK_FORCE = 'peak_force'
    RMS_FORCE = 'rms_force'
    SPEED = 'speed'
    ACCELERATION = 'acceleration'
    POWER = 'power'

    @property
    def flag(self) -> LimitStatus:
        """Return the status flag of this quantity."""
        return LimitStatus[self.name]

    @property
    def unit(self) -> str:
        """Return the SI unit of the quantity."""
        return _UNITS[self]

    @property
    def label(self) -> str:
        """Return a short human name: 'peak force', 'RMS force', 'speed', ..."""
        return 'RMS force' if self is Quantity.RMS_FORCE else self.value.replace('_', ' ')


_UNITS = {Quantity.PEAK_FORCE: 'N', Quantity.RMS_FORCE: 'N', Quantity.SPEED: 'm/s',
          Quantity.ACCELERATION: 'm/s^2', Quantity.POWER: 'W'}
#: The per-sample quantities, in the order of ``Utilisation.stacked``.
SAMPLE_QUANTITIES = (Quantity.PEAK_FORCE, Quantity.SPEED, Quantity.ACCELERATION,
                     Quantity.POWER)
_NONE = (0.0,) * NUM_LEGS


@dataclass(frozen=True)
class DriveLimits:
    """
    The limits of the five actuators (legs 1..5); 0 means no limit (the default).

    ``rms_window`` (s) is the window of the RMS force: 0 takes the whole trajectory (the
    duty cycle), W > 0 the largest RMS over any W seconds (docs/limits.md §2).
    """

    peak_force: Tuple[float, ...] = _NONE
    rms_force: Tuple[float, ...] = _NONE
    speed: Tuple[float, ...] = _NONE
    acceleration: Tuple[float, ...] = _NONE
    power: Tuple[float, ...] = _NONE
    rms_window: float = 0.0

    @property
    def active(self) -> bool:
        """Return True when any leg has any limit."""
        return any(self.limited(q) for q in Quantity)

    def limited(self, quantity: Quantity) -> bool:
        """Return True when some leg has a limit on ``quantity``."""
        return any(v > 0.0 for v in getattr(self, quantity.value))

    def bound(self, quantity: Quantity) -> np.ndarray:
        """Return the (5,) limits of ``quantity``, inf for a leg without one."""
        values = np.asarray(getattr(self, quantity.value), dtype=np.float64)
        return np.where(values > 0.0, values, np.inf)


@dataclass(frozen=True)
class Utilisation:
    """
    Per-leg ratios of N samples (shape (N, 5)) or one (shape (5,)); 1 = at the limit.

    peak_force |f| / f_peak, speed |l̇| / v_max, acceleration |l̈| / a_max, power
    |f l̇| / P_max; 0 for a leg without that limit.
    """

    peak_force: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray
    power: np.ndarray

    def stacked(self) -> np.ndarray:
        """Return the ratios as one (..., 4, 5) array, quantities in SAMPLE_QUANTITIES order."""
        return np.stack([self.peak_force, self.speed, self.acceleration, self.power], axis=-2)

    @property
    def worst(self) -> np.ndarray:
        """Return the largest ratio of each sample over legs and quantities ((N,) or ())."""
        return self.stacked().max(axis=(-2, -1))

    @property
    def status(self) -> np.ndarray:
        """Return the LimitStatus bits of each sample as ints ((N,) or ())."""
        over = (self.stacked() > 1.0).any(axis=-1)
        bits = np.array([int(q.flag) for q in SAMPLE_QUANTITIES])
        return (over * bits).sum(axis=-1)


def utilisation(limits: DriveLimits, f: np.ndarray, ld: np.ndarray,
                ldd: np.ndarray) -> Utilisation:
    """
    Return the utilisation of samples with forces f, leg rates ld and accelerations ld.

    f, ld, ldd: (5,) for one sample or (N, 5), as ``DynamicsResult`` holds them (N, m/s,
    m/s^2). The RMS force is a property of a window, not of a sample: ``SlidingRms``.
    """
    f, ld, ldd = (np.asarray(a, dtype=np.float64) for a in (f, ld, ldd))
    return Utilisation(peak_force=np.abs(f) / limits.bound(Quantity.PEAK_FORCE),
                       speed=np.abs(ld) / limits.bound(Quantity.SPEED),
                       acceleration=np.abs(ldd) / limits.bound(Quantity.ACCELERATION),
                       power=np.abs(f * ld) / limits.bound(Quantity.POWER))


@dataclass(frozen=True)
class Violation:
    """One exceeded limit of one sample: the quantity, the leg (1-based), value and limit."""

    quantity: Quantity
    leg: int
    value: float
    limit: float

    @property
    def ratio(self) -> float:
        """Return value / limit (> 1)."""
        return self.value / self.limit

    def text(self) -> str:
        """Return e.g. 'leg 2 peak force 5123.4 N > 5000 N (102.5 %)'."""
        unit = self.quantity.unit
        return (f'leg {self.leg} {self.quantity.label} {self.value:.6g} {unit} > '
                f'{self.limit:.6g} {unit} ({100.0 * self.ratio:.1f} %)')


def violations(limits: DriveLimits, f: np.ndarray, ld: np.ndarray, ldd: np.ndarray,
               rms: Optional[np.ndarray] = None) -> List[Violation]:
    """
    Return one sample's exceeded limits (empty: all inside), legs in order.

    f, ld, ldd (5,) as ``utilisation`` takes them; ``rms`` (5,) the RMS force of the
    window ending at this sample (``SlidingRms.add``; NaN or None: not judged).
    """
    f, ld, ldd = (np.asarray(a, dtype=np.float64).reshape(NUM_LEGS) for a in (f, ld, ldd))
    values = {Quantity.PEAK_FORCE: np.abs(f), Quantity.SPEED: np.abs(ld),
              Quantity.ACCELERATION: np.abs(ldd), Quantity.POWER: np.abs(f * ld)}
    if rms is not None:
        values[Quantity.RMS_FORCE] = np.asarray(rms, dtype=np.float64).reshape(NUM_LEGS)
    out = []
    for leg in range(NUM_LEGS):
        for quantity, value in values.items():
            limit = float(limits.bound(quantity)[leg])
            if value[leg] > limit:  # False for NaN and for no limit (inf)
                out.append(Violation(quantity, leg + 1, float(value[leg]), limit))
    return out


class SlidingRms:
    """
    The RMS force over a trailing window, fed chunk by chunk (docs/limits.md §2).

    A sample's force holds over the interval that ends at it (backward zero-order hold),
    so E(t) = ∫ f² dt is piecewise linear in t and the window [t - W, t] has
    RMS = sqrt((E(t) - E(t - W)) / W). With W = 0 the window is everything since the
    first sample: RMS = sqrt(E(t) / (t - t_0)) (|f| at the first sample). State: the
    samples of the last W seconds only, so memory is bounded for any stream.
    """

    def __init__(self, window_s: float) -> None:
        """Follow the RMS over ``window_s`` seconds (0: since the first sample)."""
        if not (window_s >= 0.0 and np.isfinite(window_s)):
            raise ValueError(f'RMS window must be a finite time >= 0 s, got {window_s!r}')
        self.window = float(window_s)
        self._origin: Optional[int] = None
        self._t = np.zeros(0)
        self._e = np.zeros((0, NUM_LEGS))
        self.energy = np.zeros(NUM_LEGS)  # E(t) of the last sample, N^2 s
        self.duration = 0.0               # t - t_0 of the last sample, s
        self.peak = np.zeros(NUM_LEGS)    # largest RMS of a full window so far
        self.full = False                 # a full window has been seen
        self._last_f2 = np.zeros(NUM_LEGS)

    def add(self, stamps_ns: np.ndarray, f: np.ndarray) -> np.ndarray:
        """
        Take N samples (stamps (N,) in ns, ascending; forces (N, 5)); return their RMS.

        The (N, 5) RMS of the window ending at each sample: NaN before the first full
        window when W > 0, the RMS since the first sample when W = 0.
        """
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        f2 = np.asarray(f, dtype=np.float64).reshape(-1, NUM_LEGS) ** 2
        if stamps.size == 0:
            return np.zeros((0, NUM_LEGS))
        if self._origin is None:
            self._origin = int(stamps[0])
            self._last_f2 = f2[0]
        t = (stamps - self._origin) * 1e-9
        dt = np.maximum(np.diff(t, prepend=self.duration), 0.0)
        e = self.energy + np.cumsum(f2 * dt[:, None], axis=0)
        if self.window == 0.0:
            with np.errstate(invalid='ignore', divide='ignore'):
                rms = np.sqrt(np.where(t[:, None] > 0.0, e / t[:, None], f2))
        else:
            rms = self._windowed(t, e)
        self.energy, self.duration = e[-1].copy(), float(t[-1])
        self._last_f2 = f2[-1]
        return rms

    def _windowed(self, t: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Return the RMS of the windows ending at t (NaN if not full); keep the tail."""
        w = self.window
        all_t = np.concatenate((self._t, t))
        all_e = np.concatenate((self._e, e))
        start = t - w
        full = start >= -1e-12
        rms = np.full(e.shape, np.nan)
        if full.any():
            s = np.maximum(start[full], 0.0)
            j = np.clip(np.searchsorted(all_t, s, side='right') - 1, 0, all_t.size - 2)
            span = all_t[j + 1] - all_t[j]
            frac = np.where(span > 0.0, (s - all_t[j]) / np.where(span > 0.0, span, 1.0), 0.0)
            e_start = all_e[j] + frac[:, None] * (all_e[j + 1] - all_e[j])
            rms[full] = np.sqrt(np.maximum(e[full] - e_start, 0.0) / w)
            self.peak = np.maximum(self.peak, rms[full].max(axis=0))
            self.full = True
        keep = all_t >= all_t[-1] - w
        first = max(int(np.argmax(keep)) - 1, 0)  # one sample before the window too
        self._t, self._e = all_t[first:], all_e[first:]
        return rms

    def whole(self) -> np.ndarray:
        """Return the (5,) RMS over everything seen (|f| when one sample only)."""
        if self.duration > 0.0:
            return np.sqrt(self.energy / self.duration)
        return np.sqrt(self._last_f2)

    def rating(self) -> np.ndarray:
        """
        Return the (5,) RMS to compare with the continuous rating.

        W = 0: the whole run's; W > 0: the largest over the full windows, or the whole
        run's when it is shorter than one window.
        """
        return self.peak if self.window > 0.0 and self.full else self.whole()


def peak_rms(window_s: float, stamps_ns: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Return the (5,) ``SlidingRms.rating`` of a whole series (stamps (N,), f (N, 5))."""
    rms = SlidingRms(window_s)
    rms.add(stamps_ns, f)
    return rms.rating()
