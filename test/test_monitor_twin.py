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
The issue's goals on short runs (docs/monitor.md §7; the full figures: bench_monitor_twin.py).

5 N of noise per leg: the TCP force within 15 N RMS per axis, a 1500 N crash flagged
within 10 ms at a 1000 N threshold, no false alarm before it; on the study's machine
followed perfectly and on the twin closed by PD, and on a random machine, trajectory and
TCP.
"""

from ident_cases import random_machine, random_multisine
import numpy as np
from pm5dyn_ros.core import default_model
from pm5dyn_ros.core.monitor_config import MonitorConfig
from pm5dyn_ros.core.observer import observe
from pm5dyn_ros.paper import circle_trajectory
from pm5dyn_ros.sim import monitor_study as ms


def _check(score, rms=15.0) -> None:
    assert max(score['rms_error_N']) <= rms, score
    assert score['false_alarms'] == 0, score
    assert score['delay_ms'] is not None and 0.0 <= score['delay_ms'] <= 10.0, score


def test_goals_followed_perfectly_and_on_the_twin() -> None:
    """The study's real machine: both sources meet the goals; CAD's error is far larger."""
    cad = default_model()
    true = ms.true_machine(cad)
    t = np.arange(1500) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    profile = ms.CuttingProfile(engage=0.1, ramp=0.1, crash_time=1.2)
    config = MonitorConfig(tcp=ms.STUDY_TCP)
    for data in (ms.perfect_joint_states(true, t, x, xd, xdd, profile, 5.0, seed=1),
                 ms.twin_joint_states(true, cad, t, x, xd, xdd, profile, 5.0, seed=2)):
        out, _ = observe(true, config, data.stamps_ns, data.l, data.ld, data.f)
        _check(ms.score(config, data, out, 1.2))
        wrong, _ = observe(cad, config, data.stamps_ns, data.l, data.ld, data.f)
        bad = ms.score(config, data, wrong, 1.2)
        good = ms.score(config, data, out, 1.2)
        assert max(bad['rms_error_N']) > 5 * max(good['rms_error_N'])


def test_goals_on_a_random_machine_trajectory_and_tcp() -> None:
    """A machine, motion and tool the study did not design: the same goals."""
    rng = np.random.default_rng(21)
    model = random_machine(rng)
    t = np.arange(2000) / 1000.0
    x, xd, xdd = random_multisine(rng, 2.0, 5, model).sample(t)
    tcp = tuple(rng.uniform(-0.25, 0.25, 3))
    mean = rng.uniform(-300, 300, 3)
    crash = rng.normal(size=3)
    crash *= 1500.0 * np.sign(crash @ mean) / np.linalg.norm(crash)  # |F| > 1500 N after
    profile = ms.CuttingProfile(mean=tuple(mean), engage=0.1, ramp=0.1, crash_time=1.6,
                                crash=tuple(crash.tolist()))
    config = MonitorConfig(tcp=tcp)
    data = ms.perfect_joint_states(model, t, x, xd, xdd, profile, 5.0, seed=3, tcp=tcp)
    out, _ = observe(model, config, data.stamps_ns, data.l, data.ld, data.f)
    _check(ms.score(config, data, out, 1.6))
