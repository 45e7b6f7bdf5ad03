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
"""The paper's example (sec. 5; docs/model.md §7): circular trajectory and the three load cases."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, Tuple

import numpy as np

#: Circle radius (m), height (m) and angular rate (rad/s) of X = R cos wt, Y = R sin wt.
RADIUS, HEIGHT, RATE = 0.15, 0.98, 2.0
#: One revolution: t from 0 to pi s.
DURATION = math.pi


@dataclass(frozen=True)
class LoadCase:
    """An external wrench on the platform in {B}, moment about O_B (paper eqs. 34-35)."""

    name: str
    force: Tuple[float, float, float]
    moment: Tuple[float, float, float]
    description: str


LOAD_CASES: Dict[str, LoadCase] = {
    'a': LoadCase('a', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 'no load'),
    'b': LoadCase('b', (-312.16, 156.09, -249.74), (60.438, -124.864, 2.497),
                  'cutting force and moment'),
    'c': LoadCase('c', (0.0, 0.0, 0.0), (0.0, 0.0, 100.0), '100 N m about z_B'),
}


def circle_trajectory(t: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return x, xd, xdd (each (N, 5)) of the paper's circle at times t (s).

    X = 0.15 cos 2t, Y = 0.15 sin 2t, Z = 0.98, alpha = beta = 0 (counter-clockwise).
    """
    t = np.asarray(t, dtype=np.float64)
    c, s = np.cos(RATE * t), np.sin(RATE * t)
    zero, one = np.zeros_like(t), np.ones_like(t)
    x = np.stack([RADIUS * c, RADIUS * s, HEIGHT * one, zero, zero], axis=-1)
    xd = np.stack([-RADIUS * RATE * s, RADIUS * RATE * c, zero, zero, zero], axis=-1)
    xdd = np.stack([-RADIUS * RATE ** 2 * c, -RADIUS * RATE ** 2 * s, zero, zero, zero],
                   axis=-1)
    return x, xd, xdd


#: The most samples ``sample_times`` makes: 400 MB of times, 14 h at 1 kHz.
MAX_SAMPLES = 50_000_000


def sample_times(rate_hz: float, duration: float = DURATION) -> np.ndarray:
    """
    Return the sample times 0, 1/rate, ... up to and including ``duration``.

    ValueError for a rate that is not > 0 and finite, a duration that is not >= 0 and
    finite, or more than ``MAX_SAMPLES`` samples (a mistyped rate would exhaust memory).
    """
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)) \
            or not (duration >= 0.0 and math.isfinite(duration)):
        raise ValueError(f'rate must be > 0 and duration >= 0, both finite (got {rate_hz}, '
                         f'{duration})')
    n = int(math.floor(duration * rate_hz + 1e-9)) + 1
    if n > MAX_SAMPLES:
        raise ValueError(f'rate {rate_hz:g} Hz over {duration:g} s is {n:.3g} samples; at most '
                         f'{MAX_SAMPLES:.0e} (about 14 h at 1 kHz) are made at once')
    return np.arange(n) / rate_hz
