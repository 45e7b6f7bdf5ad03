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
"""pm5dyn-trajectory -> pm5dyn-replay -> output bag, compared with the batch core."""

from pathlib import Path

from conftest import requires
import numpy as np
from offline_helpers import run_module
from pm5dyn_ros.codec.stamps import stamp_to_ns
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.offline.bagio import BagReader
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES, sample_times
import pytest

pytestmark = requires('rosbags')  # the tools read and write bags


RATE = 200.0
START = 1.0


def read_outputs(bag: Path) -> dict:
    """Return {topic: [(bag time, msg)]} of the output bag."""
    out: dict = {}
    with BagReader(bag) as reader:
        for m in reader.messages(reader.topics()):
            out.setdefault(m.topic, []).append((m.time_ns, m.msg))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('case', ['a', 'b'])
def test_round_trip_matches_batch_core(tmp_path: Path, storage: str, case: str) -> None:
    in_bag, out_bag = tmp_path / 'in', tmp_path / 'out'
    r = run_module('trajectory', in_bag, '--case', case, '--rate', RATE,
                   '--storage', storage)
    assert r.returncode == 0, r.stderr
    r = run_module('replay', in_bag, '-o', out_bag)
    assert r.returncode == 0, r.stderr
    assert (out_bag / 'metadata.yaml').is_file()
    t = sample_times(RATE)
    x, xd, xdd = circle_trajectory(t)
    load = LOAD_CASES[case]
    n = len(t)
    ref = inverse_dynamics_batch(default_model(), x, xd, xdd, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)), WrenchFrame.PLATFORM)
    assert np.all(ref.status == 0)
    out = read_outputs(out_bag)
    assert sorted(out) == ['/feedforward/forces', '/feedforward/joint_state',
                           '/feedforward/upu_constraint_torque',
                           '/feedforward/upu_constraint_torque_scalar']
    assert all(len(v) == n for v in out.values())
    stamps = np.array([stamp_to_ns(m.header.stamp) for _, m in out['/feedforward/joint_state']])
    expected = np.round((START + t) * 1e9).astype(np.int64)
    np.testing.assert_array_equal(stamps, expected)
    np.testing.assert_array_equal([tm for tm, _ in out['/feedforward/forces']], expected)
    forces = np.array([m.data for _, m in out['/feedforward/forces']])
    js = out['/feedforward/joint_state']
    np.testing.assert_allclose(forces, ref.f, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose([m.effort for _, m in js], ref.f, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose([m.position for _, m in js], ref.l, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([m.velocity for _, m in js], ref.ld, rtol=1e-9, atol=1e-12)
    tau = np.array([m.data for _, m in out['/feedforward/upu_constraint_torque_scalar']])
    np.testing.assert_allclose(tau, ref.tau_c, rtol=1e-9, atol=1e-8)
    vec = np.array([(m.vector.x, m.vector.y, m.vector.z)
                    for _, m in out['/feedforward/upu_constraint_torque']])
    np.testing.assert_allclose(vec, ref.tau_c_vec, rtol=1e-9, atol=1e-8)
    assert 'samples computed' in r.stdout and str(n) in r.stdout


def test_replay_is_deterministic(tmp_path: Path) -> None:
    in_bag = tmp_path / 'in'
    assert run_module('trajectory', in_bag, '--case', 'c', '--rate', RATE).returncode == 0
    for k in (1, 2):
        r = run_module('replay', in_bag, '-o', tmp_path / f'out{k}', '--csv',
                       tmp_path / f'{k}.csv')
        assert r.returncode == 0, r.stderr
    assert (tmp_path / '1.csv').read_bytes() == (tmp_path / '2.csv').read_bytes()
    a, b = read_outputs(tmp_path / 'out1'), read_outputs(tmp_path / 'out2')
    assert a.keys() == b.keys()
    for topic in a:
        assert [(t, repr(m)) for t, m in a[topic]] == [(t, repr(m)) for t, m in b[topic]]


def test_truncated_bag_keeps_what_was_computed(tmp_path: Path) -> None:
    in_bag = tmp_path / 'in'
    # long enough for several 1 MiB mcap chunks, so the cut leaves whole chunks before it
    r = run_module('trajectory', in_bag, '--case', 'a', '--duration', 12.0)
    assert r.returncode == 0, r.stderr
    mcap = next(in_bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    r = run_module('replay', in_bag, '-o', tmp_path / 'out', '--csv', tmp_path / 'o.csv')
    assert r.returncode == 4
    assert 'corrupt or truncated' in r.stderr and 'messages were read' in r.stderr
    assert 'Traceback' not in r.stderr
    rows = (tmp_path / 'o.csv').read_text().splitlines()[1:]
    assert 1000 < len(rows) < 12001
    out = read_outputs(tmp_path / 'out')
    assert len(out['/feedforward/forces']) == len(rows)


def test_bad_samples_are_rejected_and_the_rest_computed(tmp_path: Path) -> None:
    from pm5dyn_ros.offline.bagio import BagWriter, Storage
    from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs
    src, bad = tmp_path / 'in', tmp_path / 'bad'
    assert run_module('trajectory', src, '--case', 'a', '--rate', RATE).returncode == 0
    with BagReader(src) as reader, BagWriter(bad, Storage.MCAP) as writer:
        for topic, msgtype in reader.topics().items():
            writer.add_topic(topic, msgtype)
        poses = 0
        for m in reader.messages(reader.topics()):
            if m.topic == '/desired_pose':
                poses += 1
                if poses == 10:
                    m.msg.pose.position.x = float('nan')
                elif poses == 20:
                    m.msg.pose.orientation.w = 0.0
                elif poses == 30:
                    m.msg.pose.position.z = 5.0  # far outside the strokes
            writer.write(m.topic, m.time_ns, m.msg)
    summary = replay(bad, ReplayOptions(), ReplayOutputs(csv=tmp_path / 'o.csv'))
    n = len(sample_times(RATE))
    assert summary.counts.paired == n
    assert summary.rejected_total == 3
    assert summary.counts.computed == n - 3
    assert summary.counts.rejected['stroke_limit'] == 1
    assert len((tmp_path / 'o.csv').read_text().splitlines()) == n - 3 + 1


def test_replay_names_every_rejected_input(tmp_path: Path) -> None:
    """Stamp, topic, rule and the node's text of each rejection: listed and written."""
    import csv
    from pm5dyn_ros.offline.bagio import BagWriter, Storage
    src, bad = tmp_path / 'in', tmp_path / 'bad'
    assert run_module('trajectory', src, '--case', 'b', '--rate', RATE).returncode == 0
    with BagReader(src) as reader, BagWriter(bad, Storage.MCAP) as writer:
        for topic, msgtype in reader.topics().items():
            writer.add_topic(topic, msgtype)
        seen: dict = {}
        for m in reader.messages(reader.topics()):
            k = seen[m.topic] = seen.get(m.topic, 0) + 1
            if m.topic == '/desired_pose' and k == 10:
                m.msg.pose.position.x = float('nan')
            if m.topic == '/desired_pose' and k == 20:
                m.msg.header.frame_id = 'world'
            if m.topic == '/external_wrench' and k == 5:
                m.msg.wrench.torque.z = float('inf')
            if m.topic == '/desired_twist' and k == 30:
                writer.write_raw(m.topic, m.time_ns, b'\x00\x01\x00\x00\x07')  # cut short
                continue
            writer.write(m.topic, m.time_ns, m.msg)
    out = tmp_path / 'rejections.csv'
    r = run_module('replay', bad, '--no-bag', '--rejections', out)
    assert r.returncode == 0, r.stderr
    stamp = [f'{START + (k - 1) / RATE:.9f}' for k in (5, 10, 20)]
    assert 'rejected inputs: 4:' in r.stdout
    assert (f'stamp {stamp[0]} s (/external_wrench): invalid_input: '
            'external_wrench.wrench.torque.z = inf: not a finite number') in r.stdout
    with open(out, newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert [(row['stamp_s'], row['topic'], row['code']) for row in rows] == [
        (stamp[0], '/external_wrench', 'invalid_input'),
        (stamp[1], 'sample', 'invalid_input'),
        (stamp[2], 'sample', 'unknown_frame_id'),
        ('', '/desired_twist', rows[3]['code'])]
    assert rows[1]['message'] == 'desired_pose.pose.position.x = nan: not a finite number'
    assert "frame_id = 'world'" in rows[2]['message']
    assert rows[3]['code'] and rows[3]['bag_time_s'] > rows[2]['bag_time_s']
    samples_rejected = int(r.stdout.split('samples rejected')[1].split()[0])
    wrenches_rejected = int(r.stdout.split('external wrenches rejected')[1].split()[0])
    assert (samples_rejected, wrenches_rejected) == (3, 1)  # the bytes count as a sample's


def test_trajectory_point_rejections_carry_the_point_stamp(tmp_path: Path) -> None:
    """A bad point of a desired_trajectory chunk: its own time, not the message's."""
    from pm5dyn_ros.offline.bagio import BagWriter, Storage
    from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs
    src, bad = tmp_path / 'in', tmp_path / 'bad'
    assert run_module('trajectory', src, '--case', 'a', '--rate', RATE, '--mode',
                      'trajectory', '--chunk', 10).returncode == 0
    with BagReader(src) as reader, BagWriter(bad, Storage.MCAP) as writer:
        for topic, msgtype in reader.topics().items():
            writer.add_topic(topic, msgtype)
        n = 0
        for m in reader.messages(reader.topics()):
            if m.topic == '/desired_trajectory':
                n += 1
                if n == 3:
                    m.msg.points[4].transforms[0].translation.z = 5.0  # outside the strokes
            writer.write(m.topic, m.time_ns, m.msg)
    summary = replay(bad, ReplayOptions(), ReplayOutputs())
    rejected = summary.rejections
    assert rejected.count == 1
    (item,) = rejected.first
    assert item.code == 'stroke_limit' and item.topic == '/desired_trajectory'
    assert item.stamp_ns == int(round((START + (2 * 10 + 4) / RATE) * 1e9))


def test_a_long_chunk_keeps_its_load_on_every_point(tmp_path: Path) -> None:
    """Chunks of 500 points at 1 kHz (0.5 s, five wrench timeouts): no point loses the load."""
    from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs
    chunked, topics = tmp_path / 'chunked', tmp_path / 'topics'
    assert run_module('trajectory', chunked, '--case', 'b', '--mode', 'trajectory',
                      '--chunk', 500, '--duration', 1.2).returncode == 0
    assert run_module('trajectory', topics, '--case', 'b', '--duration', 1.2).returncode == 0
    a = replay(chunked, ReplayOptions(), ReplayOutputs(csv=tmp_path / 'a.csv'))
    b = replay(topics, ReplayOptions(), ReplayOutputs(csv=tmp_path / 'b.csv'))
    assert a.counts.wrench_expired == 0 and a.counts.computed == b.counts.computed == 1201
    fa = np.loadtxt(tmp_path / 'a.csv', delimiter=',', skiprows=1)
    fb = np.loadtxt(tmp_path / 'b.csv', delimiter=',', skiprows=1)
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-9)


@pytest.mark.parametrize('storage,chunk', [('mcap', 1), ('sqlite3', 1), ('mcap', 20),
                                           ('sqlite3', 20)])
def test_trajectory_mode_round_trip_matches_batch_core(tmp_path: Path, storage: str,
                                                       chunk: int) -> None:
    in_bag, out_bag = tmp_path / 'in', tmp_path / 'out'
    r = run_module('trajectory', in_bag, '--case', 'b', '--rate', RATE, '--storage',
                   storage, '--mode', 'trajectory', '--chunk', chunk)
    assert r.returncode == 0, r.stderr
    with BagReader(in_bag) as reader:
        assert reader.storage.value == storage
        assert sorted(reader.topics()) == ['/desired_trajectory', '/external_wrench']
    r = run_module('replay', in_bag, '-o', out_bag, '--csv', tmp_path / 'o.csv')
    assert r.returncode == 0, r.stderr
    t = sample_times(RATE)
    n = len(t)
    load = LOAD_CASES['b']
    ref = inverse_dynamics_batch(default_model(), *circle_trajectory(t),
                                 np.tile(load.force, (n, 1)), np.tile(load.moment, (n, 1)),
                                 WrenchFrame.PLATFORM)
    out = read_outputs(out_bag)
    assert sorted(out) == ['/feedforward/joint_trajectory',
                           '/feedforward/upu_constraint_torque_trajectory']
    messages = -(-n // chunk)
    assert all(len(v) == messages for v in out.values())
    stamps = np.round((START + t) * 1e9).astype(np.int64)
    forces, torques = out['/feedforward/joint_trajectory'], out[
        '/feedforward/upu_constraint_torque_trajectory']
    times, points, torque_points = [], [], []
    for k, ((bag_time, msg), (_, tmsg)) in enumerate(zip(forces, torques)):
        first = stamps[k * chunk]
        assert bag_time == first
        assert stamp_to_ns(msg.header.stamp) == stamp_to_ns(tmsg.header.stamp) == first
        assert list(tmsg.joint_names) == ['leg_1_upu_constraint']
        for p, q in zip(msg.points, tmsg.points):
            assert stamp_to_ns(p.time_from_start) == stamp_to_ns(q.time_from_start)
            times.append(first + stamp_to_ns(p.time_from_start))
            points.append(p)
            torque_points.append(q)
    np.testing.assert_array_equal(times, stamps)
    np.testing.assert_allclose([p.effort for p in points], ref.f, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose([p.positions for p in points], ref.l, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([p.velocities for p in points], ref.ld, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose([p.accelerations for p in points], ref.ldd, rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose([q.effort[0] for q in torque_points], ref.tau_c, rtol=1e-9,
                               atol=1e-8)
    assert all(len(q.positions) == 0 and len(q.effort) == 1 for q in torque_points)
    rows = (tmp_path / 'o.csv').read_text().splitlines()[1:]
    assert len(rows) == n
    np.testing.assert_allclose([float(r.split(',')[-3]) for r in rows], ref.f[:, 4],
                               rtol=1e-9, atol=1e-7)


def _raw_messages(bag: Path) -> list:
    """Return every (topic, bag time, bytes) of a bag as rosbags' reader yields them."""
    with BagReader(bag) as reader:
        return [(m.topic, m.time_ns, bytes(m.msg))
                for m in reader.messages(reader.topics(), raw=True)]


def _replay_in_process(in_bag: Path, out: Path, blocks: bool,
                       monkeypatch: pytest.MonkeyPatch) -> None:
    from pm5dyn_ros.offline import mcap_block
    from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs
    with monkeypatch.context() as patch:
        if not blocks:
            patch.setattr(mcap_block, 'supports', lambda writer: False)
        replay(in_bag, ReplayOptions(chunk=700), ReplayOutputs(bag=out))


def test_block_written_bag_equals_the_message_by_message_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks laid out with numpy: the same messages, times, counts and valid indexes."""
    in_bag = tmp_path / 'in'
    assert run_module('trajectory', in_bag, '--case', 'b', '--rate', 1000,
                      '--duration', 3).returncode == 0
    from pm5dyn_ros.offline import mcap_block
    from pm5dyn_ros.offline.bagio import BagWriter
    with BagWriter(tmp_path / 'probe') as probe:  # this rosbags takes blocks (or we'd know)
        assert mcap_block.supports(probe._writer)
    _replay_in_process(in_bag, tmp_path / 'blocks', True, monkeypatch)
    _replay_in_process(in_bag, tmp_path / 'messages', False, monkeypatch)
    blocks, messages = _raw_messages(tmp_path / 'blocks'), _raw_messages(tmp_path / 'messages')
    assert len(blocks) == 4 * 3001 and blocks == messages
    metadata = [(tmp_path / name / 'metadata.yaml').read_text().replace(name, 'BAG')
                for name in ('blocks', 'messages')]  # counts, times and topics alike
    assert metadata[0] == metadata[1] and 'message_count: 12004' in metadata[0]
    pytest.importorskip('mcap')
    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader
    path = next((tmp_path / 'blocks').glob('*.mcap'))
    with open(path, 'rb') as f:  # the mcap library's indexed reader: the same messages
        reader = make_reader(f)
        indexed = [(c.topic, m.log_time, bytes(m.data)) for _, c, m in reader.iter_messages()]
        stats = reader.get_summary().statistics
    assert indexed == blocks and stats.message_count == len(blocks)
    chunk = None
    checked = 0
    with open(path, 'rb') as f:  # every message index entry points at its message
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                chunk = record.data
            elif isinstance(record, MessageIndex):
                assert chunk is not None
                for log_time, offset in record.records:
                    assert chunk[offset] == 0x05
                    head = int.from_bytes(chunk[offset + 9:offset + 11], 'little')
                    time = int.from_bytes(chunk[offset + 15:offset + 23], 'little')
                    assert (head, time) == (record.channel_id, log_time)
                    checked += 1
    assert checked == len(blocks)
