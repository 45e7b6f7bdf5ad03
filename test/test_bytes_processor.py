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
The node's bytes path (``BytesProcessor``): the same outputs as message objects, no crash.

The rclpy node only moves what ``BytesProcessor.handle`` returns, so these tests are the
node's message path without ROS: outputs byte-for-byte equal to rosbags' serialization
of the message objects ``MessageAdapter`` builds; garbage bytes on any topic are
counted rejections, never exceptions; every published force equals the core's.
"""

from hypothesis import given, settings, strategies as st
import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.builders import task_messages, task_trajectory_message, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import default_model
from pm5dyn_ros.offline.bagio import jazzy_typestore
from pm5dyn_ros.pipeline import MessageAdapter, PipelineConfig, topics
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor, ERROR
import pytest

TYPESTORE = jazzy_typestore()
TYPES = MessageTypes.from_rosbags(TYPESTORE)
MODEL = default_model()
NS = 1_000_000_000


def _bytes(msg) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def _serialized(outputs, names):
    return [(name, _bytes(getattr(outputs, field))) for name, field in names]


SAMPLE_FIELDS = [(topics.FORCES, 'forces'), (topics.JOINT_STATE, 'joint_state'),
                 (topics.CONSTRAINT_TORQUE, 'constraint_torque'),
                 (topics.CONSTRAINT_TORQUE_SCALAR, 'constraint_torque_scalar')]
TRAJECTORY_FIELDS = [(topics.JOINT_TRAJECTORY, 'joint_trajectory'),
                     (topics.CONSTRAINT_TORQUE_TRAJECTORY, 'constraint_torque_trajectory')]


@pytest.mark.parametrize('config', [
    PipelineConfig(),
    PipelineConfig(publish_joint_trajectory=True, trajectory_time_from_start=0.25,
                   joint_names=('a', 'bb', 'ccc', 'd', 'e'), base_frame='world',
                   constraint_joint='tc'),
])
def test_three_topic_bytes_equal_the_message_objects(config) -> None:
    wire, objects = BytesProcessor(MODEL, config), MessageAdapter(MODEL, config, TYPES)
    load = paper.LOAD_CASES['b']
    times = paper.sample_times(20.0)[:12]
    x, xd, xdd = paper.circle_trajectory(times)
    fields = SAMPLE_FIELDS + ([(topics.JOINT_TRAJECTORY, 'joint_trajectory')]
                              if config.publish_joint_trajectory else [])
    for i, t in enumerate(times):
        stamp = NS + int(round(t * NS))
        wrench = wrench_message(TYPES, stamp, config.platform_frame, load.force, load.moment)
        assert wire.handle(topics.EXTERNAL_WRENCH, _bytes(wrench)) == []
        objects.add_wrench(wrench)
        msgs = task_messages(TYPES, MODEL, stamp, config.base_frame, x[i], xd[i], xdd[i])
        for name, msg, add in zip(topics.MOTION_INPUTS, msgs,
                                  (objects.add_pose, objects.add_twist, objects.add_accel)):
            out, ref = wire.handle(name, _bytes(msg)), add(msg)
        assert ref.outputs is not None
        assert out == _serialized(ref.outputs, fields)
    assert wire.stats().computed == len(times)


@pytest.mark.parametrize('partial', [False, True])
@pytest.mark.parametrize('n', [1, 7])
def test_trajectory_bytes_equal_the_message_objects(n, partial) -> None:
    config = PipelineConfig(trajectory_partial_output=partial)
    wire, objects = BytesProcessor(MODEL, config), MessageAdapter(MODEL, config, TYPES)
    times = 0.4 + np.arange(n) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    tfs = np.round((times - times[0]) * NS).astype(np.int64) + 17
    msg = task_trajectory_message(TYPES, MODEL, 3 * NS + 5, 'base', 'platform', tfs, x, xd, xdd)
    if n > 1:
        msg.points[3].transforms[0].translation.z = 1.5  # outside the strokes
    out, ref = wire.handle(topics.DESIRED_TRAJECTORY, _bytes(msg)), objects.add_trajectory(msg)
    if ref.outputs is None:
        assert out == [] and not partial
    else:
        assert out == _serialized(ref.outputs, TRAJECTORY_FIELDS)
    assert ref.published == wire.add_trajectory(_bytes(msg))[0].published


@settings(max_examples=200, deadline=None)
@given(topic=st.sampled_from(topics.INPUTS + (topics.DESIRED_TRAJECTORY,)),
       data=st.binary(max_size=300))
def test_garbage_bytes_are_counted_never_raised(topic, data) -> None:
    logged = []
    wire = BytesProcessor(MODEL, log=lambda level, text: logged.append((level, text)))
    assert wire.handle(topic, data) == [] or topic == topics.DESIRED_TRAJECTORY
    stats = wire.stats()
    if logged:
        assert logged[0][0] == ERROR
    assert sum(stats.rejected.values()) + sum(stats.wrench_rejected.values()) <= 1


def test_truncated_message_is_a_named_rejection() -> None:
    wire = BytesProcessor(MODEL)
    pose = _bytes(task_messages(TYPES, MODEL, NS, 'base', (0.1, 0, 0.98, 0, 0), (0,) * 5,
                                (0,) * 5)[0])
    assert wire.handle(topics.DESIRED_POSE, pose[:30]) == []
    stats = wire.stats()
    assert stats.rejected == {'truncated_message': 1}
    assert stats.last_rejection.startswith('desired_pose: ')


number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0))
plausible = st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(0.85, 1.2))
MOTION_TYPES = ('geometry_msgs/msg/PoseStamped', 'geometry_msgs/msg/TwistStamped',
                'geometry_msgs/msg/AccelStamped')


@settings(max_examples=150, deadline=None)
@given(samples=st.lists(st.tuples(st.integers(0, 20),
                                  st.sampled_from(['base', 'platform', '', 'world']),
                                  st.one_of(plausible, st.tuples(number, number, number)),
                                  st.one_of(st.just((0.0, 0.0, 0.0, 1.0)),
                                            st.tuples(number, number, number, number)),
                                  st.tuples(*[number] * 12), st.permutations([0, 1, 2])),
                        max_size=6))
def test_any_numbers_in_bytes_give_what_the_message_objects_give(samples) -> None:
    """Arbitrary values in any order: the bytes path publishes exactly the objects path's."""
    wire, objects = BytesProcessor(MODEL), MessageAdapter(MODEL, types=TYPES)
    encoders = (cdr.encode_pose_stamped, cdr.encode_twist_stamped, cdr.encode_accel_stamped)
    adders = (objects.add_pose, objects.add_twist, objects.add_accel)
    for stamp, frame, p, q, rest, order in samples:
        parts = (p + q, rest[0:6], rest[6:12])
        for i in order:
            data = encoders[i](stamp * 1_000_000, frame, parts[i])
            out = wire.handle(topics.MOTION_INPUTS[i], data)
            ref = adders[i](TYPESTORE.deserialize_cdr(data, MOTION_TYPES[i]))
            if ref is None or ref.outputs is None:
                assert out == []
                continue
            assert out == _serialized(ref.outputs, SAMPLE_FIELDS)
            forces = TYPESTORE.deserialize_cdr(out[0][1], 'std_msgs/msg/Float64MultiArray')
            assert np.isfinite(forces.data).all()
            np.testing.assert_array_equal(forces.data, ref.result.f)
    assert wire.stats().rejected == objects.stats().rejected


def test_stamp_gaps_of_a_fixed_rate_stream_count_missing_messages() -> None:
    """A 1 kHz stream with messages taken out: each missing one is counted and warned."""
    from pm5dyn_ros.pipeline.diagnostics import DiagnosticsReporter, WARN
    wire = BytesProcessor(MODEL)
    reporter = DiagnosticsReporter()
    reporter.report(wire.stats())
    kept = [k for k in range(200) if k % 10 != 3 and not 50 <= k < 60]  # 19 + 10 missing
    x, xd, xdd = paper.circle_trajectory(np.array(kept) / 1000.0)
    for i, k in enumerate(kept):
        for name, msg in zip(topics.MOTION_INPUTS, task_messages(
                TYPES, MODEL, NS + k * 1_000_000, 'base', x[i], xd[i], xdd[i])):
            wire.handle(name, _bytes(msg))
    stats = wire.stats()
    assert stats.messages_missing == dict.fromkeys(topics.MOTION_INPUTS, 29)
    report = reporter.report(stats)
    assert report.level == WARN and '87 input messages missing' in report.message
    assert dict(report.values)['messages_missing.desired_pose'] == '29'


def test_a_missing_trajectory_chunk_is_counted_point_by_point() -> None:
    wire = BytesProcessor(MODEL)
    tfs = np.arange(4) * 1_000_000
    for k in (0, 1, 3, 4):  # chunk 2 (4 points) never arrives
        t = (4 * k + np.arange(4)) / 1000.0
        msg = task_trajectory_message(TYPES, MODEL, NS + 4 * k * 1_000_000, 'base', 'platform',
                                      tfs, *paper.circle_trajectory(t))
        assert wire.handle(topics.DESIRED_TRAJECTORY, _bytes(msg))
    assert wire.stats().messages_missing == {topics.DESIRED_TRAJECTORY: 4}
