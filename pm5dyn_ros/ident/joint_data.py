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
Task states from measured leg lengths: forward kinematics, then zero-phase differentiation.

x_k = FK(l_k) (``core.forward.forward_kinematics_batch``, Newton from the home pose),
then x (smoothed), x_dot and x_ddot by one of two zero-phase filters on the uniformly
sampled x (docs/identification.md section 6):

- ``butterworth`` (default): a Butterworth low-pass of order ``order`` (4) at ``cutoff``
  Hz (20), run forwards and backwards (scipy.signal.filtfilt: zero phase, the order
  doubled), then central differences (numpy.gradient) for x_dot and x_ddot.
- ``savgol``: a Savitzky-Golay fit of degree ``polyorder`` (5) over ``window`` samples
  (101), differentiated analytically (scipy.signal.savgol_filter with deriv = 1, 2).

Measured on the designed excitation at 1 kHz (harmonics up to 0.83 Hz, |x_ddot| up to
6.4 m/s^2), the largest x_ddot error without noise / with 1 um of noise on the lengths:
Butterworth 20 Hz 2.9e-5 / 2.4e-2 m/s^2, 10 Hz 4.6e-5 / 3.8e-3; Savitzky-Golay 101/5
1.6e-5 / 1.8e-2, 51/3 (a common choice) 4.0e-3 / 3.1e-2. A lower cut-off rejects more
noise but also the PD's corrections a closed loop records (modes of 2.5-32 Hz at 20 Hz
gains): on such data a 10 Hz cut-off doubles the identified model's tracking error
(docs/identification.md). Both filters distort the first and last samples (a half
window; for Butterworth, 3 / cutoff seconds); those are dropped at each end. The forces
are not filtered (both filters are zero-phase, so states and forces stay aligned).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Tuple

import numpy as np
from pm5dyn_ros.core import Model
from pm5dyn_ros.core.forward import FKStatus, forward_kinematics_batch
from pm5dyn_ros.ident.regressor import IdentificationError, IdentificationErrorCode

#: Largest accepted relative spread of the sampling intervals (the filters need a grid).
MAX_JITTER = 0.01
FILTERS = ('butterworth', 'savgol')


@dataclass(frozen=True)
class DifferentiationOptions:
    """How x_dot and x_ddot are obtained from the sampled x (module docstring)."""

    method: str = 'butterworth'
    window: int = 101
    polyorder: int = 5
    cutoff: float = 20.0
    order: int = 4

    def check(self) -> None:
        """Raise ValueError naming the option that is out of range."""
        if self.method not in FILTERS:
            raise ValueError(f'filter {self.method!r}: expected one of {FILTERS}')
        if self.window < 5 or self.window % 2 == 0:
            raise ValueError(f'window {self.window}: must be odd and >= 5')
        if not 2 <= self.polyorder < self.window:
            raise ValueError(f'polyorder {self.polyorder}: must be >= 2 (for x_ddot) and '
                             f'< window ({self.window})')
        if not (self.cutoff > 0.0 and math.isfinite(self.cutoff)):
            raise ValueError(f'cutoff {self.cutoff}: must be > 0 Hz')
        if not 1 <= self.order <= 8:
            raise ValueError(f'order {self.order}: must be in [1, 8]')

    def trim(self, rate: float) -> int:
        """Return how many samples at each end the filter distorts."""
        if self.method == 'savgol':
            return self.window // 2
        return int(math.ceil(3.0 * rate / self.cutoff))


def sample_rate(stamps_ns: np.ndarray) -> float:
    """Return the rate (Hz) of uniformly spaced stamps; IdentificationError if they are not."""
    dt = np.diff(np.asarray(stamps_ns, dtype=np.int64)) * 1e-9
    if dt.size == 0 or not (dt > 0.0).all():
        k = int(np.flatnonzero(dt <= 0.0)[0]) + 1 if dt.size else 0
        raise IdentificationError(IdentificationErrorCode.BAD_INPUT,
                                  f'joint state stamps must increase (sample {k})',
                                  samples=[k])
    mean = float(dt.mean())
    spread = float(np.abs(dt - mean).max()) / mean
    if spread > MAX_JITTER:
        k = int(np.argmax(np.abs(dt - mean))) + 1
        raise IdentificationError(
            IdentificationErrorCode.BAD_INPUT,
            f'joint state stamps are not uniformly spaced: interval {dt[k - 1] * 1e3:.3f} ms '
            f'before sample {k}, mean {mean * 1e3:.3f} ms ({100 * spread:.1f} % > '
            f'{100 * MAX_JITTER:g} %); the differentiation needs a uniform grid (a gap: '
            'split the recording)', samples=[k])
    return 1.0 / mean


def task_states_from_lengths(model: Model, stamps_ns: np.ndarray, lengths: np.ndarray,
                             options: DifferentiationOptions = DifferentiationOptions()
                             ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, slice]:
    """
    Return x, x_dot, x_ddot (M, 5) of measured lengths (N, 5) and the kept slice of N.

    Raises IdentificationError: BAD_INPUT (stamps not uniform, too few samples for the
    filter), INVALID_SAMPLES (lengths forward kinematics cannot solve, named by index).
    """
    from scipy import signal

    options.check()
    lengths = np.asarray(lengths, dtype=np.float64)
    rate = sample_rate(stamps_ns)
    trim = options.trim(rate)
    n = lengths.shape[0]
    if n < 4 * trim + 1:
        raise IdentificationError(
            IdentificationErrorCode.TOO_FEW_SAMPLES,
            f'{n} joint states: the {options.method} filter needs at least {4 * trim + 1} '
            f'({trim} are dropped at each end)')
    fk = forward_kinematics_batch(model, lengths)
    bad = np.flatnonzero(fk.status != FKStatus.OK)
    if bad.size:
        flags = FKStatus(int(np.bitwise_or.reduce(fk.status[bad])))
        raise IdentificationError(
            IdentificationErrorCode.INVALID_SAMPLES,
            f'forward kinematics fails for {bad.size} of {n} joint states ({flags!r}; '
            f'first: sample {bad[0]}, lengths {np.round(lengths[bad[0]], 6).tolist()} m)',
            samples=bad)
    h = 1.0 / rate
    if options.method == 'savgol':
        x, xd, xdd = (signal.savgol_filter(fk.x, options.window, options.polyorder, deriv=k,
                                           delta=h, axis=0, mode='interp') for k in range(3))
    else:
        b, a = signal.butter(options.order, options.cutoff, fs=rate)
        x = signal.filtfilt(b, a, fk.x, axis=0)
        xd = np.gradient(x, h, axis=0)
        xdd = np.gradient(xd, h, axis=0)
    keep = slice(trim, n - trim)
    return x[keep], xd[keep], xdd[keep], keep
