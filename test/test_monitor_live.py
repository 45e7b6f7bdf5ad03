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
"""The live monitor's logic without ROS: messages in any order, refusals, diagnostics."""

import numpy as np
from pm5dyn_ros.core import default_model
from pm5dyn_ros.core import monitor_live as live, observer as ob
from pm5dyn_ros.paper import circle_trajectory
from pm5dyn_ros.sim import monitor_study as ms

NAMES = ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5')


def _crash(seconds: float = 0.6, crash: float = 0.4):
    cad = default_model()
    t = np.arange(int(seconds * 1000)) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    profile = ms.CuttingProfile(engage=0.0, ramp=0.05, crash_time=crash)
    return cad, ms.perfect_joint_states(cad, t, x, xd, xdd, profile, noise=5.0)


def test_messages_give_the_batch_estimates_and_the_crash() -> None:
    """Reordered names, an extra joint: the batch's numbers; one onset after the crash."""
    model, data = _crash()
    config = ob.MonitorConfig(tcp=ms.STUDY_TCP)
    batch, _ = ob.observe(model, config, data.stamps_ns, data.l, data.ld, data.f)
    mon = live.LiveMonitor(model, config, NAMES)
    order = [2, 0, 4, 1, 3]
    names = [NAMES[i] for i in order] + ['spindle']
    onsets = []
    for k in range(data.stamps_ns.size):
        out = mon.joint_state(int(data.stamps_ns[k]), names,
                              *(np.r_[a[k][order], 7.0] for a in (data.l, data.ld, data.f)))
        assert out.valid == batch.valid[k]
        if out.valid:
            assert np.allclose(out.tcp_force, batch.tcp_force[k], rtol=0, atol=0.01)
        if out.collision is not None:
            onsets.append(out.collision)
    assert len(onsets) == 1 and len(batch.collisions) == 1
    assert onsets[0].stamp_ns == batch.collisions[0].stamp_ns
    assert abs(onsets[0].magnitude - batch.collisions[0].magnitude) < 0.01
    crash_ns = data.stamps_ns[0] + int(0.4e9)
    assert 0 <= onsets[0].stamp_ns - crash_ns <= 10_000_000
    level, message, values = mon.diagnostics()
    assert level == live.ERROR and 'collision' in message
    assert dict(values)['collisions'] == '1' and 'compute time p99 (us)' in dict(values)


def test_refusals_are_counted_and_reported() -> None:
    """Missing joints and short arrays: refused by name, counted, the stream goes on."""
    model, data = _crash(0.2, crash=10.0)
    mon = live.LiveMonitor(model, ob.MonitorConfig(), NAMES)
    assert mon.diagnostics()[0] == live.WARN  # nothing yet
    for k in range(data.stamps_ns.size):
        args = [data.l[k], data.ld[k], data.f[k]]
        names = list(NAMES)
        if k == 50:
            names[3] = 'leg_four'
        if k == 60:
            args[1] = args[1][:4]
        if k == 70:
            args[2] = [np.nan] * 5
        out = mon.joint_state(int(data.stamps_ns[k]), names, *args)
        if k in (50, 60, 70):
            assert not out.valid and out.code
    assert mon.rejections == {live.MISSING_JOINTS: 1, live.MISSING_FIELDS: 1,
                              ob.INVALID_INPUT: 1}
    level, message, values = mon.diagnostics()
    assert level == live.WARN and '3 joint states rejected' in message
    assert mon.valid > 150 and not mon.collisions


def test_backlogs_give_the_same_estimates() -> None:
    """Messages taken in uneven groups (a node catching up) give the one-by-one results."""
    model, data = _crash(0.5, crash=0.35)
    config = ob.MonitorConfig(tcp=ms.STUDY_TCP)
    one = live.LiveMonitor(model, config, NAMES)
    grouped = live.LiveMonitor(model, config, NAMES)
    messages = [(int(data.stamps_ns[k]), NAMES, data.l[k], data.ld[k], data.f[k])
                for k in range(data.stamps_ns.size)]
    singles = [one.joint_state(*m) for m in messages]
    rng = np.random.default_rng(5)
    groups, k = [], 0
    while k < len(messages):
        size = int(rng.integers(1, 40))
        groups.extend(grouped.joint_states(messages[k:k + size]))
        k += size
    assert [s.valid for s in singles] == [g.valid for g in groups]
    for s, g in zip(singles, groups):
        if s.valid:
            assert np.allclose(s.tcp_force, g.tcp_force, rtol=0, atol=0.01)
    assert len(one.collisions) == len(grouped.collisions) == 1
    assert one.collisions[0].stamp_ns == grouped.collisions[0].stamp_ns
    assert [s.collision is not None for s in singles] == [g.collision is not None
                                                          for g in groups]


def test_docs_list_every_monitor_parameter() -> None:
    """docs/monitor.md §8.2 has a row for each MONITOR_PARAMETERS name, with its default."""
    from pathlib import Path
    import re

    from pm5dyn_ros.core.monitor_config import MONITOR_PARAMETERS
    text = (Path(__file__).resolve().parents[1] / 'docs' / 'monitor.md').read_text()
    rows = {line.split('|')[1].strip().strip('`'): line.split('|')[2]
            for line in text.splitlines() if line.startswith('| `')}
    for name, spec in MONITOR_PARAMETERS.items():
        assert name in rows, name
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            first = re.search(r'[-+]?\d+(\.\d*)?', rows[name])
            assert first and float(first.group(0)) == spec.default, (name, rows[name])
