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
``pm5dyn-monitor`` end to end (docs/monitor.md §6).

The input bags come from ``pm5dyn-trajectory --measured`` (another tool: the paper's
circle with load case b, the forces the true model needs, with noise) and from rosbags'
own writer and message classes (bad and odd messages).
"""

import csv
import json
from pathlib import Path

import numpy as np
from offline_helpers import check, run_module
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.offline.monitor_io import wrench_stamped_bytes
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
import pytest
from rosbags.rosbag2 import Reader, Writer
from rosbags_messages import header, serialize, T, TS

JOINTS = ['leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5']
JS = 'sensor_msgs/msg/JointState'


@pytest.fixture(scope='module')
def case_b(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a bag of the circle under load case b with measured forces (5 N noise)."""
    bag = tmp_path_factory.mktemp('monitor') / 'b.bag'
    r = run_module('trajectory', bag, '--case', 'b', '--duration', '1.0', '--measured',
                   'config/pm5dyn.yaml', '--noise', '5')
    check(r, 0)
    return bag


def _rows(path: Path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_case_b_load_comes_back(case_b: Path, tmp_path: Path) -> None:
    """The five-component estimate is load case b (the force to noise; the bag holds it)."""
    out = tmp_path / 'out'
    r = run_module('monitor', case_b, '--out', out)
    check(r, 0)
    assert 'no collision above 1000 N' in r.stdout
    rows = _rows(out / 'wrench.csv')
    assert len(rows) == 1001 and list(rows[0]) == [
        'stamp_s', 'tcp_fx_N', 'tcp_fy_N', 'tcp_fz_N', 'tcp_force_N', 'tcp_cond', 'fx_N',
        'fy_N', 'fz_N', 'mx_Nm', 'my_Nm', 'mz_Nm', 'r1_N', 'r2_N', 'r3_N', 'r4_N', 'r5_N',
        'valid', 'rejection']
    valid = [row for row in rows if row['valid'] == '1']
    assert len(valid) > 980
    # load case b's force, given in {B}, in {A}: the circle keeps alpha = beta = 0 and
    # gamma (from the UPU constraint) small, so compare the magnitude and the z part
    force = np.array([[float(row[k]) for k in ('fx_N', 'fy_N', 'fz_N')] for row in valid])
    load = np.array(LOAD_CASES['b'].force)
    assert np.abs(np.linalg.norm(force, axis=1) - np.linalg.norm(load)).max() < 15.0
    # 5 N per leg of noise: its 1 s mean (~0.2 N a leg) maps to a few N on F_z
    assert abs(np.mean(force[:, 2]) - load[2]) < 8.0
    events = json.loads((out / 'events.json').read_text())
    assert events['collisions'] == [] and events['samples'] == 1001
    assert events['rejections'] == {}
    # the output bag: one WrenchStamped per valid sample on each topic
    with Reader(out / 'bag') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conn = [c for c in reader.connections if c.topic == '/monitor/wrench'][0]
        first = next(reader.messages(connections=[conn]))
        msg = TS.deserialize_cdr(first[2], conn.msgtype)
    assert counts == {'/monitor/tcp_wrench': len(valid), '/monitor/wrench': len(valid)}
    assert msg.header.frame_id == 'base'
    assert msg.wrench.force.x == pytest.approx(float(valid[0]['fx_N']))
    assert (out / 'monitor.png').stat().st_size > 10000
    # again: the outputs exist
    check(run_module('monitor', case_b, '--out', out), 5, 'exists')
    check(run_module('monitor', case_b, '--out', out, '--force', '--no-bag',
                     '--collision-force', '300'), 0)
    events = json.loads((out / 'events.json').read_text())
    assert len(events['collisions']) == 1  # above 300 N from the first settled sample
    assert events['collisions'][0]['force_N'] > 300.0


def test_wrench_bytes_match_rosbags() -> None:
    """The fast WrenchStamped encoder gives rosbags' bytes (any frame id length)."""
    rng = np.random.default_rng(0)
    for frame in ('', 'b', 'base', 'base_link_17'):
        stamps = np.array([0, 1_500_000_001, 12_345_678_901_234])
        force, torque = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        ours = wrench_stamped_bytes(stamps, frame, force, torque)
        for i, s in enumerate(stamps):
            msg = T['geometry_msgs/msg/WrenchStamped'](
                header=header(int(s), frame), wrench=T['geometry_msgs/msg/Wrench'](
                    force=T['geometry_msgs/msg/Vector3'](*map(float, force[i])),
                    torque=T['geometry_msgs/msg/Vector3'](*map(float, torque[i]))))
            assert ours[i].tobytes() == serialize(msg, 'geometry_msgs/msg/WrenchStamped')


def _joint_state(stamp_ns, names, position, velocity, effort):
    return T[JS](header=header(stamp_ns, ''), name=list(names),
                 position=np.asarray(position, dtype=np.float64),
                 velocity=np.asarray(velocity, dtype=np.float64),
                 effort=np.asarray(effort, dtype=np.float64))


def _write_bag(path: Path, messages) -> None:
    with Writer(path, version=9) as writer:
        conn = writer.add_connection('/measured_joint_state', JS, typestore=TS)
        for stamp, msg in messages:
            writer.write(conn, stamp, serialize(msg, JS))


def _circle_states(n: int, force=(400.0, -200.0, 100.0)):
    model = default_model()
    t = np.arange(n) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    load = np.tile(force, (n, 1))
    res = inverse_dynamics_batch(model, x, xd, xdd, load, np.cross(x[:, :3], load),
                                 WrenchFrame.BASE)
    stamps = np.round((2.0 + t) * 1e9).astype(np.int64)
    return stamps, res.l, res.ld, res.f


def test_bad_messages_are_named_counted_rejections(tmp_path: Path) -> None:
    """NaN, missing joints, short arrays: counted by name; odd but valid messages used."""
    stamps, l, ld, f = _circle_states(600)
    messages, expect = [], {}
    rng = np.random.default_rng(1)
    for k in range(600):
        names, pos, vel, eff = list(JOINTS), l[k], ld[k], f[k]
        kind = k % 10 if k > 50 else -1
        if kind == 1:  # reversed order and an extra joint: fine
            order = [4, 3, 2, 1, 0]
            names = [JOINTS[i] for i in order] + ['spindle']
            pos, vel, eff = (np.r_[a[order], 0.0] for a in (pos, vel, eff))
        elif kind == 3:
            eff = eff.copy()
            eff[rng.integers(5)] = np.nan
            expect['invalid_input'] = expect.get('invalid_input', 0) + 1
        elif kind == 5:
            names = JOINTS[:4] + ['leg_six']
            expect['missing_joints'] = expect.get('missing_joints', 0) + 1
        elif kind == 7:
            vel = []
            expect['missing_fields'] = expect.get('missing_fields', 0) + 1
        messages.append((int(stamps[k]), _joint_state(int(stamps[k]), names, pos, vel, eff)))
    bag = tmp_path / 'bad.bag'
    _write_bag(bag, messages)
    out = tmp_path / 'out'
    r = run_module('monitor', bag, '--out', out, '--collision-force', '600')
    check(r, 0)
    events = json.loads((out / 'events.json').read_text())
    assert events['rejections'] == expect
    assert 'missing_joints' in events['first_problems']
    assert events['collisions'] == []  # 458 N applied, below 600 N: never an alarm
    rows = _rows(out / 'wrench.csv')
    assert {row['rejection'] for row in rows} == {''} | set(expect)
    force = np.array([[float(row[k]) for k in ('tcp_fx_N', 'tcp_fy_N', 'tcp_fz_N')]
                      for row in rows if row['valid'] == '1'])
    assert np.abs(force - [400.0, -200.0, 100.0]).max() < 5.0  # no noise: discretisation


def test_exit_codes(case_b: Path, tmp_path: Path) -> None:
    """Usage 2, no joint states 3, nothing usable 8, a bad parameters file 6: one line."""
    check(run_module('monitor', case_b, '--out', tmp_path / 'a', '--tcp', '1,2'), 2, '--tcp')
    check(run_module('monitor', case_b, '--out', tmp_path / 'a', '--bandwidth', '-1'), 2,
          'bandwidth')
    plain = tmp_path / 'plain.bag'
    check(run_module('trajectory', plain, '--case', 'a', '--duration', '0.1'), 0)
    check(run_module('monitor', plain, '--out', tmp_path / 'b'), 3, 'measured_joint_state')
    stamps, l, ld, f = _circle_states(50)
    bag = tmp_path / 'nan.bag'
    _write_bag(bag, [(int(s), _joint_state(int(s), JOINTS, l[k], ld[k], [np.nan] * 5))
                     for k, s in enumerate(stamps)])
    check(run_module('monitor', bag, '--out', tmp_path / 'c'), 8, 'invalid_input: 50')
    params = tmp_path / 'p.yaml'
    params.write_text('monitor_node:\n  ros__parameters:\n    collision_force: -3.0\n')
    check(run_module('monitor', case_b, '--out', tmp_path / 'd', '--params', params), 6,
          'collision_force')


def test_parameters_file_gives_model_and_tcp(case_b: Path, tmp_path: Path) -> None:
    """A monitor_node entry sets the TCP; --tcp overrides it; the median cond follows."""
    params = tmp_path / 'p.yaml'
    params.write_text('monitor_node:\n  ros__parameters:\n    tcp: [0.0, 0.0, -0.3]\n'
                      '    bandwidth: 30.0\n')
    check(run_module('monitor', case_b, '--out', tmp_path / 'a', '--params', params,
                     '--no-bag'), 0)
    a = json.loads((tmp_path / 'a' / 'events.json').read_text())
    assert a['tcp_m'] == [0.0, 0.0, -0.3] and a['bandwidth_hz'] == 30.0
    check(run_module('monitor', case_b, '--out', tmp_path / 'b', '--params', params,
                     '--tcp', '0,0,0', '--no-bag'), 0)
    b = json.loads((tmp_path / 'b' / 'events.json').read_text())
    assert b['tcp_m'] == [0.0, 0.0, 0.0] and b['median_tcp_cond'] < a['median_tcp_cond']


def test_truncated_bag_keeps_what_was_read(tmp_path: Path) -> None:
    """A recording cut off: exit 4, the outputs hold the joint states before the damage."""
    n = 12000  # about 3 MB: several MCAP chunks, so whole ones survive the cut
    stamps, l, ld, f = _circle_states(n)
    bag = tmp_path / 'cut.bag'
    from pm5dyn_ros.offline.bagio import BagWriter
    with BagWriter(bag) as writer:
        writer.add_topic('/measured_joint_state', JS)
        for k in range(n):
            writer.write('/measured_joint_state', int(stamps[k]),
                         _joint_state(int(stamps[k]), JOINTS, l[k], ld[k], f[k]))
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(0.7 * len(data))])
    out = tmp_path / 'out'
    r = run_module('monitor', bag, '--out', out, '--no-bag')
    check(r, 4, 'outputs hold what was read')
    rows = _rows(out / 'wrench.csv')
    assert 0 < len(rows) < n
    events = json.loads((out / 'events.json').read_text())
    assert events['error'] and events['samples'] == len(rows)
