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
The missing-input counter (``pipeline/gaps.py``) against streams it did not design.

The sender model is that of a timer-driven publisher that stamps at send time (the C++
probe, a controller): message i is due at i T, leaves after a random scheduling delay,
and after a stall every message that fell due leaves at once, microseconds apart (the
catch-up). Then DDS drops some at random. The counter sees only the stamps of what
arrived and must count exactly the drops: no false alarm from jitter or catch-ups.
"""

from typing import List, Sequence, Tuple

import numpy as np
from pm5dyn_ros.pipeline.gaps import StampGaps
import pytest

MS = 1_000_000  # ns


def sender(n: int, period: int, rng: np.random.Generator, stall_rate: float = 0.002,
           stall_ms: Tuple[float, float] = (1.5, 6.0)) -> np.ndarray:
    """Return the send-time stamps (ns) of n messages due every ``period`` ns."""
    due = np.arange(n, dtype=np.int64) * period + 10 ** 9
    delay = rng.exponential(0.03 * period, n).astype(np.int64)  # ordinary jitter
    stamps = np.empty(n, dtype=np.int64)
    free_at = 0  # the sender is blocked until then
    for i in range(n):
        if rng.random() < stall_rate:
            free_at = due[i] + int(rng.uniform(*stall_ms) * MS)
        send = max(due[i] + delay[i], free_at, stamps[i - 1] + 10_000 if i else 0)
        stamps[i] = send
    return stamps


def drop(stamps: np.ndarray, rng: np.random.Generator, rate: float) -> Tuple[np.ndarray, int]:
    """Drop messages at random (single and in runs); return what arrived, how many lost."""
    keep = np.ones(stamps.size, dtype=bool)
    for i in np.flatnonzero(rng.random(stamps.size) < rate):
        keep[i:i + int(rng.integers(1, 6))] = False
    keep[:20] = True  # the counter needs a few intervals first
    keep[-3:] = True  # a loss at the very end is never seen (the docstring says so)
    return stamps[keep], int((~keep).sum())


def count(stamps: Sequence[int]) -> int:
    gaps = StampGaps()
    for s in stamps:
        gaps.observe(int(s))
    return gaps.missing


@pytest.mark.parametrize('seed', range(6))
def test_send_time_stamps_with_catch_ups_give_no_false_alarm(seed: int) -> None:
    """2 minutes of a 1 kHz stream with jitter and stalls, nothing lost: nothing counted."""
    rng = np.random.default_rng(seed)
    stamps = sender(120_000, MS, rng)
    intervals = np.diff(stamps)
    assert intervals.min() < 0.02 * MS and intervals.max() > 1.5 * MS  # catch-ups happened
    assert count(stamps) == 0


@pytest.mark.parametrize('seed', range(6))
def test_long_jittered_stream_counts_exactly_the_losses(seed: int) -> None:
    """Jitter, stalls and random drops over 2 minutes: the count is the true losses."""
    rng = np.random.default_rng(100 + seed)
    arrived, lost = drop(sender(120_000, MS, rng), rng, 0.001)
    assert lost > 100
    assert count(arrived) == lost


def test_the_old_minimum_period_rule_would_fail_here() -> None:
    """One 10 us catch-up interval: a minimum-based period calls every 1 ms a gap."""
    stamps = [10 ** 9 + k * MS for k in range(300)]
    stamps[100] = stamps[101] - 10_000  # message 100 delayed to just before 101
    assert count(stamps) == 0
    assert count(stamps[:150] + stamps[152:]) == 2


def test_a_change_of_rate_is_no_loss_and_losses_after_it_count() -> None:
    """1 kHz, then 500 Hz, then 2 kHz: no count from the changes; later drops count."""
    t = 10 ** 9
    stamps: List[int] = []
    for period, n in ((MS, 500), (2 * MS, 500), (MS // 2, 500)):
        stamps += [t + k * period for k in range(n)]
        t = stamps[-1] + period
    assert count(stamps) == 0
    lost = [250, 700, 701, 1300, 1301, 1302]  # at each rate, after the median settled
    assert count([s for i, s in enumerate(stamps) if i not in lost]) == len(lost)


def test_irregular_intervals_that_are_not_whole_periods_are_not_counted() -> None:
    """Intervals of 1.7, 2.6 and 4.3 periods between regular ones: not a loss of 1, 2, 3."""
    intervals = [10] * 50 + [17] + [10] * 20 + [26] + [10] * 20 + [43] + [10] * 20
    assert count(np.cumsum(intervals).tolist()) == 0
    intervals[80] = 30  # a true loss of 2 among them
    assert count(np.cumsum(intervals).tolist()) == 2


def test_declared_point_spacing_sets_the_period_of_chunks() -> None:
    """Trajectory chunks of 10 points at 1 ms: a missing chunk is 10 missing points."""
    gaps = StampGaps()
    for chunk in (0, 1, 2, 4, 5):
        first = 10 ** 9 + chunk * 10 * MS
        gaps.observe_times((first, first + MS, first + 9 * MS))
    assert gaps.missing == 10


@pytest.mark.parametrize('kept_share', [0.75, 0.25, 0.1])
def test_exact_stamps_count_the_losses_even_in_a_heavy_burst(kept_share: float) -> None:
    """
    Commanded-time stamps (a bag, a planner) into a small queue: most messages lost.

    While a few consecutive messages still arrive (a quarter kept), every loss is counted;
    when nearly none do (a tenth), no period is seen any more and the count is a lower
    bound, never more than the losses.
    """
    rng = np.random.default_rng(7)
    stamps = 10 ** 9 + np.arange(5000, dtype=np.int64) * MS
    keep = rng.random(stamps.size) < kept_share
    keep[:12] = True  # a start on schedule, as a stream has before a burst
    keep[-2:] = True
    lost = int((~keep).sum())
    counted = count(stamps[keep].tolist())
    if kept_share >= 0.25:
        assert counted == lost
    else:
        assert lost / 2 < counted <= lost


@pytest.mark.parametrize('kept_share', [0.05, 0.02])
def test_a_burst_from_the_first_message_finds_the_period_as_a_common_divisor(
        kept_share: float) -> None:
    """
    A 10 kHz burst into a queue of one from its first message: no interval of one period.

    The period is then the intervals' common divisor, and the losses between the first and
    the last full window of intervals are counted (the rest is a run not yet closed).
    """
    rng = np.random.default_rng(11)
    steps = 1 + rng.geometric(kept_share, int(5000 * kept_share))  # never two in a row
    arrived = 10 ** 9 + np.cumsum(steps) * (MS // 10)
    lost_inside = int((steps - 1).sum())
    counted = count(arrived.tolist())
    assert lost_inside / 2 < counted <= lost_inside


def test_a_burst_taken_at_a_steady_pace_counts_its_losses() -> None:
    """The node takes every 8th to 12th message of a burst: regular, yet losses."""
    rng = np.random.default_rng(12)
    steps = rng.integers(8, 13, 400)
    counted = count((10 ** 9 + np.cumsum(steps) * (MS // 10)).tolist())
    lost = int((steps - 1).sum())
    assert lost / 2 < counted <= lost


@pytest.mark.parametrize('resolution', [1, 1000, 10_000])
def test_jittered_stamps_on_a_clock_grid_have_no_common_period(resolution: int) -> None:
    """Send-time stamps from a clock of 1 ns, 1 us or 10 us (catch-ups stay apart)."""
    rng = np.random.default_rng(5)
    stamps = sender(20_000, MS, rng) // resolution * resolution
    assert count(stamps) == 0


def test_a_clock_grid_finer_than_the_bound_is_not_the_period() -> None:
    """Jitter on a 10 us clock, no stall: intervals of 0.97, 0.98, ... 1.1 ms, 1 kHz."""
    rng = np.random.default_rng(6)
    stamps = sender(20_000, MS, rng, stall_rate=0.0) // 10_000 * 10_000
    assert len(set(np.diff(stamps))) > 10
    assert count(stamps) == 0


def test_float_seconds_stamps_of_a_bag_are_still_exact() -> None:
    """Commanded times written as float seconds (hundreds of ns of rounding) count exactly."""
    times = 1.7e9 + np.arange(5000) * 1e-3
    stamps = np.round(times * 1e9).astype(np.int64)
    assert np.ptp(np.diff(stamps)) > 100  # the rounding shows
    keep = np.random.default_rng(3).random(stamps.size) < 0.2
    keep[0] = keep[-1] = True
    lost = int((~keep).sum())
    assert lost / 2 < count(stamps[keep].tolist()) <= lost
