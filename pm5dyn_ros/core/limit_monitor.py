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
The limits of a live stream: count every flag, per quantity and leg (docs/limits.md §5).

``LimitMonitor`` is what the node's pipeline calls for each computed sample (``sample``,
plain Python floats: a few microseconds) or chunk (``batch``, numpy), to count in
/diagnostics which limit was exceeded, on which leg, how often and by how much (the
worst ``Violation``). A flag never rejects a sample. The RMS force of the stream is
followed by ``StreamRms``: the windowed RMS of ``limits.SlidingRms`` one sample at a time
(the same definition, E(t) of a backward-held f², without numpy per call, for the
node's per-sample path).
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core.limits import (
    DriveLimits, LimitStatus, NUM_LEGS, Quantity, SAMPLE_QUANTITIES, utilisation, Violation,
)


def _floats(values: Sequence[float]) -> List[float]:
    """Return 5 numbers (a numpy row or a sequence) as a list of Python floats."""
    tolist = getattr(values, 'tolist', None)
    return tolist() if tolist is not None else [float(v) for v in values]


class StreamRms:
    """The RMS force over a trailing window, one sample at a time (``SlidingRms``'s rule)."""

    def __init__(self, window_s: float) -> None:
        """Follow the RMS over ``window_s`` seconds (0: since the first sample)."""
        self.window = float(window_s)
        self._origin: Optional[int] = None
        self._t = 0.0
        self._e = [0.0] * NUM_LEGS
        self._tail: Deque[Tuple[float, Tuple[float, ...]]] = deque()

    def add(self, stamp_ns: int, f: Sequence[float]) -> Optional[List[float]]:
        """Take one sample; return the RMS of the window ending at it (None: not full)."""
        if self._origin is None:
            self._origin = int(stamp_ns)
        t = (int(stamp_ns) - self._origin) * 1e-9
        dt = t - self._t if t > self._t else 0.0
        e = [ek + fk * fk * dt for ek, fk in zip(self._e, f)]
        self._t, self._e = max(t, self._t), e
        w = self.window
        if w == 0.0:
            return [math.sqrt(ek / t) for ek in e] if t > 0.0 else [abs(fk) for fk in f]
        tail = self._tail
        tail.append((t, tuple(e)))
        start = t - w
        if start < -1e-12:
            return None
        while len(tail) > 2 and tail[1][0] <= start:
            tail.popleft()
        (t0, e0), (t1, e1) = tail[0], tail[1]
        frac = (start - t0) / (t1 - t0) if t1 > t0 and start > t0 else 0.0
        return [math.sqrt(max(ek - (a + frac * (b - a)), 0.0) / w)
                for ek, a, b in zip(e, e0, e1)]


class LimitMonitor:
    """
    Counts of a stream's exceeded limits, per quantity and leg, with the worst of each.

    ``counts[(quantity, leg)]`` samples over that limit (leg 1-based), ``worst`` the
    largest ``Violation`` of each, ``samples`` and ``samples_over`` (over any limit).
    Make a new monitor when the model (its limits) changes.
    """

    def __init__(self, limits: DriveLimits) -> None:
        """Watch ``limits``; nothing to do when none is set (``limits.active`` False)."""
        self.limits = limits
        self.samples = 0
        self.samples_over = 0
        self.counts: Dict[Tuple[Quantity, int], int] = {}
        self.worst: Dict[Tuple[Quantity, int], Violation] = {}
        #: True when some limit is set (otherwise ``sample`` / ``batch`` only count).
        self.active = limits.active
        self._bounds = {q: tuple(limits.bound(q).tolist()) for q in Quantity}
        self._checked = [q for q in SAMPLE_QUANTITIES if limits.limited(q)]
        self._rms = StreamRms(limits.rms_window) if limits.limited(Quantity.RMS_FORCE) else None

    def sample(self, stamp_ns: int, f: Sequence[float], ld: Sequence[float],
               ldd: Sequence[float]) -> int:
        """Count the flags of one computed sample, f, l̇, l̈ of 5 numbers; return its bits."""
        self.samples += 1
        if not self.active:
            return 0
        f, ld, ldd = _floats(f), _floats(ld), _floats(ldd)
        bits = 0
        for q in self._checked:
            values = (f if q is Quantity.PEAK_FORCE else ld if q is Quantity.SPEED
                      else ldd if q is Quantity.ACCELERATION else
                      [a * b for a, b in zip(f, ld)])
            for k, (value, bound) in enumerate(zip(values, self._bounds[q])):
                if abs(value) > bound:
                    bits |= q.flag
                    self._count(q, k + 1, abs(value), bound, 1)
        if self._rms is not None:
            rms = self._rms.add(stamp_ns, f)
            for k, (value, bound) in enumerate(zip(rms or (), self._bounds[Quantity.RMS_FORCE])):
                if value > bound:
                    bits |= LimitStatus.RMS_FORCE
                    self._count(Quantity.RMS_FORCE, k + 1, value, bound, 1)
        self.samples_over += bits != 0
        return int(bits)

    def batch(self, stamps_ns: np.ndarray, f: np.ndarray, ld: np.ndarray,
              ldd: np.ndarray) -> np.ndarray:
        """Count N samples (stamps (N,), f, l̇, l̈ (N, 5)); return their bits (N,)."""
        n = len(stamps_ns)
        self.samples += n
        if not self.active or n == 0:
            return np.zeros(n, dtype=np.int64)
        u = utilisation(self.limits, f, ld, ldd)
        ratios = u.stacked()  # (N, 4, 5)
        bits = u.status.astype(np.int64)
        for j, q in enumerate(SAMPLE_QUANTITIES):
            self._count_many(q, ratios[:, j, :])
        if self._rms is not None:
            rms = np.array([self._rms.add(int(s), row) or [math.nan] * NUM_LEGS
                            for s, row in zip(stamps_ns, np.asarray(f).tolist())])
            with np.errstate(invalid='ignore'):
                ratio = np.nan_to_num(rms / self.limits.bound(Quantity.RMS_FORCE))
            self._count_many(Quantity.RMS_FORCE, ratio)
            bits |= np.where((ratio > 1.0).any(axis=1), int(LimitStatus.RMS_FORCE), 0)
        self.samples_over += int(np.count_nonzero(bits))
        return bits

    def _count_many(self, q: Quantity, ratio: np.ndarray) -> None:
        """Count the (N, 5) ratios of one quantity above 1, keeping each leg's worst."""
        over = ratio > 1.0
        for k in np.flatnonzero(over.any(axis=0)):
            i = int(np.argmax(ratio[:, k]))
            bound = self._bounds[q][k]
            self._count(q, int(k) + 1, float(ratio[i, k]) * bound, bound,
                        int(over[:, k].sum()))

    def _count(self, q: Quantity, leg: int, value: float, bound: float, times: int) -> None:
        key = (q, leg)
        self.counts[key] = self.counts.get(key, 0) + times
        seen = self.worst.get(key)
        if seen is None or value > seen.value:
            self.worst[key] = Violation(q, leg, value, bound)

    def values(self) -> List[Tuple[str, str]]:
        """Return (key, value) pairs for a DiagnosticStatus: totals, then one per limit."""
        out = [('limits: samples over a limit', f'{self.samples_over} of {self.samples}')]
        for key in sorted(self.counts, key=lambda k: (list(Quantity).index(k[0]), k[1])):
            q, leg = key
            out.append((f'limit {q.value} leg {leg}',
                        f'{self.counts[key]} samples, worst {self.worst[key].text()}'))
        return out
