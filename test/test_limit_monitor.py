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
"""The node's hook: LimitMonitor per sample and per batch, StreamRms against SlidingRms."""

import numpy as np
from pm5dyn_ros.core.limit_monitor import LimitMonitor, StreamRms
from pm5dyn_ros.core.limits import (
    DriveLimits, LimitStatus, Quantity, SAMPLE_QUANTITIES, SlidingRms, utilisation,
)
import pytest


def _stream(seed: int, n: int = 1500):
    rng = np.random.default_rng(seed)
    stamps = 5_000_000_000 + np.cumsum(rng.integers(200_000, 3_000_000, n))
    f = rng.normal(0.0, 800.0, (n, 5)) + np.linspace(-300, 300, 5)
    ld = rng.normal(0.0, 0.08, (n, 5))
    ldd = rng.normal(0.0, 0.5, (n, 5))
    return stamps, f, ld, ldd


LIMITS = DriveLimits(peak_force=(2000.0, 0.0, 1800.0, 2200.0, 2000.0), rms_force=(900.0,) * 5,
                     speed=(0.15,) * 5, acceleration=(0.0, 1.0, 1.0, 1.0, 0.0),
                     power=(150.0,) * 5, rms_window=0.2)


@pytest.mark.parametrize('window', [0.0, 0.05, 0.2])
def test_stream_rms_equals_the_sliding_rms(window) -> None:
    stamps, f, _, _ = _stream(int(window * 100))
    expected = SlidingRms(window).add(stamps, f)
    rms = StreamRms(window)
    got = np.array([rms.add(int(s), row) or [np.nan] * 5 for s, row in zip(stamps, f)])
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    ok = ~np.isnan(expected)
    assert np.allclose(got[ok], expected[ok], rtol=1e-9)


def _independent(stamps, f, ld, ldd, limits):
    """Bits and counts per (quantity, leg) from utilisation and SlidingRms."""
    u = utilisation(limits, f, ld, ldd)
    rms = SlidingRms(limits.rms_window).add(stamps, f)
    with np.errstate(invalid='ignore'):
        rms_ratio = np.nan_to_num(rms / limits.bound(Quantity.RMS_FORCE))
    bits = u.status | np.where((rms_ratio > 1).any(axis=1), int(LimitStatus.RMS_FORCE), 0)
    ratios = dict(zip(SAMPLE_QUANTITIES, np.moveaxis(u.stacked(), 1, 0)))
    ratios[Quantity.RMS_FORCE] = rms_ratio
    counts = {(q, k + 1): int((r[:, k] > 1).sum()) for q, r in ratios.items() for k in range(5)
              if (r[:, k] > 1).any()}
    worst = {(q, k + 1): float(r[:, k].max()) for q, r in ratios.items() for k in range(5)
             if (r[:, k] > 1).any()}
    return bits, counts, worst


@pytest.mark.parametrize('seed', range(3))
def test_per_sample_batch_and_mixed_feeding_count_the_same(seed) -> None:
    stamps, f, ld, ldd = _stream(seed)
    bits, counts, worst = _independent(stamps, f, ld, ldd, LIMITS)
    assert bits.any() and len(counts) > 5  # the stream does exceed several limits
    one, many, mixed = LimitMonitor(LIMITS), LimitMonitor(LIMITS), LimitMonitor(LIMITS)
    got_one = np.array([one.sample(int(s), a, b, c) for s, a, b, c in zip(stamps, f, ld, ldd)])
    got_many = np.concatenate([many.batch(stamps[p], f[p], ld[p], ldd[p])
                               for p in np.array_split(np.arange(len(stamps)), 9)])
    rng = np.random.default_rng(seed)
    parts, i = [], 0
    while i < len(stamps):
        j = i + int(rng.integers(1, 60))
        if j - i == 1 or rng.random() < 0.3:
            parts.append([mixed.sample(int(stamps[i]), f[i], ld[i], ldd[i])])
            j = i + 1
        else:
            parts.append(mixed.batch(stamps[i:j], f[i:j], ld[i:j], ldd[i:j]).tolist())
        i = j
    got_mixed = np.concatenate(parts)
    for monitor, got in ((one, got_one), (many, got_many), (mixed, got_mixed)):
        assert np.array_equal(got, bits)
        assert monitor.counts == counts
        assert monitor.samples == len(stamps) and monitor.samples_over == int((bits != 0).sum())
        for key, v in monitor.worst.items():
            assert v.ratio == pytest.approx(worst[key], rel=1e-9)
            assert (v.quantity, v.leg) == key and v.limit == LIMITS.bound(key[0])[key[1] - 1]
    rows = dict(one.values())
    assert rows['limits: samples over a limit'] == f'{(bits != 0).sum()} of {len(stamps)}'
    assert all(f'limit {q.value} leg {k}' in rows for q, k in counts)


def test_no_limits_cost_nothing_and_count_nothing() -> None:
    stamps, f, ld, ldd = _stream(7, 50)
    monitor = LimitMonitor(DriveLimits())
    assert monitor.sample(int(stamps[0]), f[0], ld[0], ldd[0]) == 0
    assert not monitor.batch(stamps, f, ld, ldd).any()
    assert monitor.counts == {} and monitor.samples == 51 and monitor.samples_over == 0
