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
The fast lane changes nothing: the same bytes, logs and counters as the Python path.

Two ``BytesProcessor``s, one with the lane and one without (``fast=False``), take the same
stream of input bytes, and every output message, log line and counter must be equal,
message for message. The streams are the paper's circle (where the lane answers, which
is checked too) and random mutations of it (hypothesis): other frames, joint lists with
the platform joint anywhere, duplicated or absent and non-ASCII names, ragged points,
NaN / inf, quaternions scaled around the tolerance and to zero, time_from_start not
increasing, stamps at the int32 limits, poses at the Euler singularity, outside the
strokes or with a yaw that disagrees, wrenches fresh, expired, several per chunk or in
another frame, truncated and flipped bytes, under strict_yaw, partial output and the
one-point joint_trajectory of a three-topic sample.
"""

import dataclasses
from typing import Any, Dict, List, Sequence, Tuple

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.core import default_model, kernel
from pm5dyn_ros.core.build import model_from_parameters
from pm5dyn_ros.core.dynamics import solve_motions
from pm5dyn_ros.core.kinematics import platform_rows_from_task
from pm5dyn_ros.pipeline import lane, PipelineConfig, topics
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor
import pytest
from rosbags_messages import MULTIDOF, multidof_message, serialize

pytestmark = pytest.mark.skipif(not lane.available(), reason='the fast lane is not built')

NS = 1_000_000_000
MODEL = default_model()
TIMES = np.arange(400) / 1000.0
ROWS = platform_rows_from_task(MODEL, *paper.circle_trajectory(TIMES))
LOAD = paper.LOAD_CASES['b']
WRENCH = tuple(LOAD.force) + tuple(LOAD.moment)
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
Event = Tuple[str, bytes]


class Pair:
    """A processor with the lane and one without, fed the same bytes."""

    def __init__(self, config: PipelineConfig = PipelineConfig()) -> None:
        self.logs: Dict[bool, List[Tuple[int, str]]] = {True: [], False: []}
        self.wires = {fast: BytesProcessor(MODEL, config, self._logger(fast), fast=fast)
                      for fast in (True, False)}
        assert self.wires[True].fast and not self.wires[False].fast

    def _logger(self, fast: bool) -> Any:
        return lambda level, text: self.logs[fast].append((level, text))

    def feed(self, events: Sequence[Event]) -> List[Any]:
        """Feed both; return the fast one's outputs after checking that they are equal."""
        outputs = []
        for topic, data in events:
            got = {}
            for fast, wire in self.wires.items():
                try:
                    got[fast] = wire.handle(topic, data)
                except Exception as exc:  # noqa: BLE001 - both must fail alike
                    got[fast] = ('raised', type(exc), str(exc))
            assert got[True] == got[False], (topic, data)
            outputs.append(got[True])
        assert self.logs[True] == self.logs[False]
        assert counters(self.wires[True]) == counters(self.wires[False])
        return outputs


def counters(wire: BytesProcessor) -> Dict[str, Any]:
    """Return every counter but the compute times and the lane's own (differ by nature)."""
    snap = dataclasses.asdict(wire.stats())
    for name in ('compute_time_us', 'trajectory_time_us', 'lane_decoded', 'lane_computed'):
        del snap[name]
    return {k: (repr(v) if isinstance(v, float) else v) for k, v in snap.items()}


def trajectory(stamp_ns: int, rows: np.ndarray, tfs_ns: Sequence[int],
               frame_id: str = 'base', joint_names: Sequence[str] = ('platform',)) -> Event:
    """Return a desired_trajectory event: rows (N, 19), the same for every joint."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 19)
    joints = len(joint_names)
    sec, nanosec = np.divmod(np.asarray(tfs_ns, dtype=np.int64), NS)
    return (topics.DESIRED_TRAJECTORY, cdr.encode_multidof_trajectory(
        stamp_ns, frame_id, joint_names, np.repeat(rows[:, None, :], joints, axis=1),
        sec, nanosec))


def wrench(stamp_ns: int, frame_id: str = 'platform', values: Sequence[float] = WRENCH
           ) -> Event:
    """Return an external_wrench event."""
    return topics.EXTERNAL_WRENCH, cdr.encode_wrench_stamped(stamp_ns, frame_id, values)


def sample(stamp_ns: int, row: np.ndarray, frames: Sequence[str] = ('base',) * 3
           ) -> List[Event]:
    """Return the pose, twist and accel events of one three-topic sample."""
    return [(topics.DESIRED_POSE, cdr.encode_pose_stamped(stamp_ns, frames[0], row[0:7])),
            (topics.DESIRED_TWIST, cdr.encode_twist_stamped(stamp_ns, frames[1], row[7:13])),
            (topics.DESIRED_ACCEL, cdr.encode_accel_stamped(stamp_ns, frames[2],
                                                            row[13:19]))]


# --------------------------------------------------------------------------- the circle


def test_lane_answers_the_circle_with_the_python_bytes() -> None:
    """One-point messages, chunks and three-topic samples: the lane answers all, alike."""
    config = PipelineConfig(publish_joint_trajectory=True, trajectory_time_from_start=0.25,
                            wrench_timeout=100.0)  # the one wrench applies to every sample
    pair = Pair(config)
    stamps = (TIMES * NS).astype(np.int64).tolist()
    events: List[Event] = [wrench(0)]
    for i in range(100):
        events.append(trajectory(stamps[i], ROWS[i], [0]))
    for k in range(1, 4):  # chunks of 1, 7 and 100 points after the one-point messages
        for n in (1, 7, 100):
            events.append(trajectory(k * NS, ROWS[:n], stamps[:n]))
    for i in range(100, 200):
        events += sample(stamps[i], ROWS[i])
    outputs = pair.feed(events)
    assert all(len(out) == 2 for out in outputs[1:110])
    assert sum(len(out) == 5 for out in outputs) == 100  # each sample: 5 messages
    fast = pair.wires[True]
    # the lane itself answers these (no fallback hides behind the equality)
    pieces = lane.make_lane(MODEL, PipelineConfig(), cdr.OutputEncoder(
        PipelineConfig().joint_names, 'base'))
    assert pieces.decode(events[1][1]) is not None
    assert pieces.points(*((0.0,) * 6 + (1.0,))) is not None
    assert fast.stats().computed == 100 + 3 * 108 + 100
    # ... and says so in its counters: every message decoded by it, every output from it
    stats = fast.stats()
    assert stats.lane_decoded == len(events)
    assert stats.lane_computed == 100 + 9 + 100
    slow = pair.wires[False].stats()
    assert (slow.lane_decoded, slow.lane_computed) == (0, 0)


def test_lane_answers_an_expired_wrench_with_zero_and_the_python_warning() -> None:
    """A wrench too old at every stamp: the lane computes with zero, warns and counts alike."""
    pair = Pair(PipelineConfig(wrench_timeout=0.01, publish_joint_trajectory=True))
    stamps = (TIMES * NS).astype(np.int64).tolist()
    events: List[Event] = [wrench(0)]
    fresh = [trajectory(stamps[i], ROWS[i], [0]) for i in range(5)]  # 0..4 ms: fresh
    chunks = [trajectory(stamps[8], ROWS[8:12], stamps[:4]),    # 8..11 ms: fresh to expired
              trajectory(stamps[20], ROWS[20:24], stamps[:4])]  # 20..23 ms: expired
    ones = [trajectory(stamps[i], ROWS[i], [0]) for i in range(30, 40)]
    mixed = [wrench(stamps[52]), trajectory(stamps[50], ROWS[50:54], stamps[:4])]  # 50, 51
    events += fresh + chunks + ones + mixed
    for i in range(100, 150):
        events += sample(stamps[i], ROWS[i])
    events.append(wrench(stamps[200]))  # a new wrench: fresh again, no warning
    events += sample(stamps[201], ROWS[201])
    outputs = pair.feed(events)
    assert all(len(out) == 2 for out in outputs[1:18] + outputs[19:20])  # all published
    fast, slow = pair.wires[True].stats(), pair.wires[False].stats()
    # point 11 of the first chunk (10 ms is not older than 0.01 s), points 50 and 51
    assert fast.wrench_expired == 1 + 4 + 10 + 2 + 50
    warnings = [text for level, text in pair.logs[True] if 'wrench_timeout' in text]
    assert len(warnings) == 1 + 1 + 10 + 1 + 50  # one per message or sample, as in Python
    assert warnings[0] == pair.logs[False][0][1] and '(stamp 0 ns)' in warnings[0]
    assert 'older than the sample (stamp 20000000 ns)' in warnings[1]  # the chunk's first
    # the lane answered all but the two chunks with fresh and expired points (Python's)
    assert fast.lane_computed == 5 + 1 + 10 + 50 + 1
    assert slow.lane_computed == 0


def test_results_are_the_answered_rows_at_their_times() -> None:
    """``Lane.results``: the times and kernel rows of the last answer, nothing otherwise."""
    pieces = lane.make_lane(MODEL, PipelineConfig(), cdr.OutputEncoder(
        PipelineConfig().joint_names, 'base'))
    with pytest.raises(RuntimeError, match='not answered'):
        pieces.results()
    tfs = (np.arange(7) * 3_000_000).tolist()
    stamp = 5 * NS + 17
    load = (10.0, -20.0, 30.0, 1.0, -2.0, 3.0, 1.0)
    assert pieces.decode(trajectory(stamp, ROWS[:7], tfs)[1]) is not None
    with pytest.raises(RuntimeError, match='not answered'):
        pieces.results()  # decoded, not yet computed
    assert pieces.points(*load) is not None
    times, rows = pieces.results()
    motions = np.asarray(ROWS[:7], dtype=np.float64)
    expected = solve_motions(MODEL, motions, np.tile(load, (7, 1)))[1]
    assert np.frombuffer(times, dtype=np.int64).tolist() == [stamp + t for t in tfs]
    assert np.array_equal(np.frombuffer(rows).reshape(7, kernel.OUTPUT_WIDTH), expected)
    assert pieces.sample(-3 * NS, -1, tuple(ROWS[9]), load) is not None  # before 1970 too
    times, rows = pieces.results()
    assert np.frombuffer(times, dtype=np.int64).tolist() == [-3 * NS]
    assert np.array_equal(np.frombuffer(rows), solve_motions(
        MODEL, np.asarray([ROWS[9]], dtype=np.float64), np.array([load]))[1][0])
    spun = list(ROWS[9])
    spun[12] += 5.0  # a yaw rate the machine cannot follow: the yaw rule objects
    assert pieces.sample(NS, -1, tuple(spun), load) is None
    with pytest.raises(RuntimeError, match='not answered'):
        pieces.results()
    assert pieces.sample(NS, -1, tuple(ROWS[9]), load) is not None
    assert pieces.decode(b'not a message') is None
    with pytest.raises(RuntimeError, match='not answered'):
        pieces.results()


def test_reconfigure_rebuilds_the_lane() -> None:
    """A new model and base frame apply to the lane from the next message on."""
    pair = Pair()
    before = pair.feed([wrench(0), trajectory(1000, ROWS[1], [0], frame_id='world'),
                        trajectory(2000, ROWS[2], [0])])
    assert before[1] == [] and len(before[2]) == 2  # 'world' is not the base frame yet
    heavy = model_from_parameters({'model.platform.mass': 2 * MODEL.platform.mass})
    for wire in pair.wires.values():
        wire.reconfigure(heavy, PipelineConfig(base_frame='world'))
    after = pair.feed([trajectory(3000, ROWS[2], [0], frame_id='world')])
    assert len(after[0]) == 2 and after[0][0][1] != before[2][0][1]  # heavier: other forces


# --------------------------------------------------------------------------- mutations

QUATERNION_SCALES = [1.0 + 5e-4, 1.0 - 9.99e-4, 1.0 + 1.001e-3, 1.5, 1e-12, 0.0]
SPECIAL = [float('nan'), float('inf'), -float('inf'), 1e300, -0.0]
NAMES = ['platform', 'other', 'plätform', 'platform ', '']


def yawed(q: np.ndarray, angle: float) -> Tuple[float, ...]:
    """Return quaternion q (x, y, z, w) turned by ``angle`` about its z axis."""
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    return (q[0] * c + q[1] * s, q[1] * c - q[0] * s, q[2] * c + q[3] * s, q[3] * c - q[2] * s)


#: Every way a motion row can break a rule (or come close): name -> change of the row.
ROW_CHANGES: Dict[str, Any] = {
    **{f'column {c} = {v}': (lambda r, c=c, v=v: r.__setitem__(c, v))
       for c in (0, 4, 6, 9, 12, 18) for v in SPECIAL},
    **{f'quaternion * {f}': (lambda r, f=f: r.__setitem__(slice(3, 7), r[3:7] * f))
       for f in QUATERNION_SCALES},
    'euler singularity': lambda r: r.__setitem__(slice(3, 7), (0.0, np.sqrt(0.5), 0.0,
                                                               np.sqrt(0.5))),
    **{f'z + {dz}': (lambda r, dz=dz: r.__setitem__(2, r[2] + dz)) for dz in (0.3, -0.3, 2.0)},
    **{f'yaw + {a}': (lambda r, a=a: r.__setitem__(slice(3, 7), yawed(r[3:7], a)))
       for a in (1e-9, 5e-4, 0.01, 0.5)},
    **{f'yaw rate + {w}': (lambda r, w=w: r.__setitem__(12, r[12] + w))
       for w in (5e-4, 0.01)},
}


@st.composite
def point_rows(draw: Any, n: int) -> np.ndarray:
    """Return n motion rows of the circle, each maybe broken (``ROW_CHANGES``)."""
    start = draw(st.integers(0, len(ROWS) - n))
    rows = ROWS[start:start + n].copy()
    for _ in range(draw(st.integers(0, 2))):
        ROW_CHANGES[draw(st.sampled_from(sorted(ROW_CHANGES)))](rows[draw(st.integers(0, n - 1))])
    return rows


@pytest.mark.parametrize('change', sorted(ROW_CHANGES))
@pytest.mark.parametrize('strict_yaw', [False, True])
def test_each_rule_alike(change: str, strict_yaw: bool) -> None:
    """One broken row in a one-point message, a 5-point chunk and a three-topic sample."""
    pair = Pair(PipelineConfig(strict_yaw=strict_yaw, publish_joint_trajectory=True))
    events = [wrench(0)]
    for k, (n, broken) in enumerate(((1, 0), (5, 0), (5, 3), (5, 4))):
        rows = ROWS[10 * k:10 * k + n].copy()
        ROW_CHANGES[change](rows[broken])
        events.append(trajectory(k * 10_000_000, rows, np.arange(n) * 1_000_000))
    row = ROWS[100].copy()
    ROW_CHANGES[change](row)
    events += sample(100_000_000, row)
    events += sample(101_000_000, ROWS[101])
    pair.feed(events)


def test_message_rules_alike() -> None:
    """Frames, joint lists, time_from_start and stamps that the outputs cannot hold."""
    pair = Pair()
    events = [wrench(0)]
    for frame in ('world', 'bäse', 'base '):
        events.append(trajectory(1000, ROWS[0], [0], frame_id=frame))
    for names in (['other'], [], ['platform', 'platform'], ['plätform', 'platform'],
                  ['platform', 'plätform'], ['other', 'platform', 'x']):
        events.append(trajectory(2000, ROWS[1], [0], joint_names=names))
    for tfs in ([0, 0, 1], [0, 2, 1], [5, 4, 6], [-3, -2, -1]):
        events.append(trajectory(3000, ROWS[:3], tfs))
    top, bottom = (2 ** 31 - 1) * NS + NS - 1, -2 ** 31 * NS
    for stamp, tfs in ((top, [0]), (bottom, [0]), (0, [top]), (0, [bottom]),
                       (top - 5 * NS, [0, 6 * NS]), (bottom, [0, -NS + 1])):
        events.append(trajectory(stamp, ROWS[2:2 + len(tfs)], tfs))
    events.append(trajectory(4000, ROWS[:0], []))
    outputs = pair.feed(events)
    assert sum(bool(out) for out in outputs) >= 6  # some pass: the lane answered those


@st.composite
def trajectory_events(draw: Any, stamp_ns: int) -> Event:
    """Return a desired_trajectory event, regular or ragged, maybe broken."""
    n = draw(st.sampled_from([0, 1, 1, 1, 2, 5, 12]))
    if draw(st.booleans()):  # a clean one, which the lane answers (unless its wrench...)
        start = draw(st.integers(0, len(ROWS) - max(n, 1)))
        return trajectory(stamp_ns, ROWS[start:start + n], np.arange(n) * 1_000_000,
                          joint_names=draw(st.sampled_from([['platform'],
                                                            ['other', 'platform']])))
    rows = draw(point_rows(max(n, 1)))[:n]
    tfs = (np.arange(n, dtype=np.int64) * draw(st.sampled_from([1_000_000, 0, 1]))).tolist()
    if n > 1 and draw(st.booleans()):
        tfs[draw(st.integers(1, n - 1))] = draw(st.sampled_from([0, -5, tfs[-1]]))
    if n and draw(st.integers(0, 9)) == 0:  # times that do not fit the outputs
        tfs[0] = draw(st.sampled_from([-2 ** 31 * NS, (2 ** 31 - 1) * NS + NS - 1]))
    frame = draw(st.sampled_from(['base', 'base', 'base', 'world', 'bäse']))
    joints = draw(st.sampled_from([['platform'], ['platform'], ['other', 'platform'],
                                   ['platform', 'platform'], ['plätform', 'platform'],
                                   ['other']] + [draw(st.lists(st.sampled_from(NAMES),
                                                               max_size=3))]))
    if draw(st.integers(0, 3)) == 0:  # ragged: rosbags builds it
        j = len(joints)
        counts = np.full((n, 3), j, dtype=int)
        for k in range(n):
            if draw(st.booleans()):
                counts[k, draw(st.integers(0, 2))] = draw(st.integers(0, j + 1))
        values = np.repeat(rows[:, None, :], j + 2, axis=1)
        raw = serialize(multidof_message(stamp_ns, frame, joints, values, counts, tfs),
                        MULTIDOF, draw(st.integers(0, 5)) > 0)
        return topics.DESIRED_TRAJECTORY, raw
    return trajectory(stamp_ns, rows, tfs, frame, joints)


def damaged(draw: Any, event: Event) -> Event:
    """Return the event, maybe truncated or with a byte changed."""
    topic, raw = event
    what = draw(st.integers(0, 9))
    if what == 0 and raw:
        return topic, raw[:draw(st.integers(0, len(raw) - 1))]
    if what == 1 and raw:
        at = draw(st.integers(0, len(raw) - 1))
        return topic, raw[:at] + bytes([draw(st.integers(0, 255))]) + raw[at + 1:]
    return event


@st.composite
def streams(draw: Any) -> List[Event]:
    """Return a stream of wrenches, trajectories and three-topic parts."""
    events: List[Event] = []
    stamp = draw(st.sampled_from([0, 5 * NS, (2 ** 31 - 2) * NS]))
    for _ in range(draw(st.integers(1, 12))):
        stamp += draw(st.sampled_from([1_000_000, 1_000_000, 3_000_000, 0, -1_000_000]))
        kind = draw(st.sampled_from(['wrench', 'trajectory', 'trajectory', 'sample']))
        if kind == 'wrench':
            frame = draw(st.sampled_from(['platform', 'base', 'tool']))
            at = stamp + draw(st.sampled_from([0, -NS, 2_000_000, -3 * NS]))
            events.append(damaged(draw, wrench(at, frame)))
        elif kind == 'trajectory':
            events.append(damaged(draw, draw(trajectory_events(stamp))))
        elif draw(st.booleans()):  # a clean sample
            events += sample(stamp, ROWS[draw(st.integers(0, len(ROWS) - 1))])
        else:
            frames = [draw(st.sampled_from(['base', 'base', 'base', 'world']))
                      for _ in range(3)]
            parts = sample(stamp, draw(point_rows(1))[0], frames)
            order = draw(st.permutations(range(3)))
            events += [damaged(draw, parts[i]) for i in order[:draw(st.integers(1, 3))]]
    return events


configs = st.builds(PipelineConfig, strict_yaw=st.booleans(),
                    trajectory_partial_output=st.booleans(),
                    publish_joint_trajectory=st.booleans(),
                    wrench_timeout=st.sampled_from([0.5, 0.0015, 100.0]))


@SETTINGS
@given(events=streams(), config=configs)
def test_lane_and_python_path_agree_on_any_stream(events: List[Event],
                                                  config: PipelineConfig) -> None:
    """Every output byte, log line and counter equal, message for message."""
    Pair(config).feed(events)
