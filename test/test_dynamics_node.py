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
The live node under rclpy: outputs equal the core, runtime parameter changes.

The outputs are checked with a wrench and after it expired (zero load, counted).

Skips where rclpy is missing. DDS discovery is restricted to this host.
"""

import os
import time

import numpy as np
import pytest

from pm5dyn_ros import paper  # noqa: I100
from pm5dyn_ros.codec.builders import (
    task_messages, task_trajectory_message, wrench_message,
)
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.stamps import stamp_to_ns
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is imported
try:  # no module-level skip: under launch_testing's plugin it would end the collection
    import rclpy
    from pm5dyn_ros.node.dynamics_node import DynamicsNode
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
except ImportError:
    rclpy = None
pytestmark = pytest.mark.skipif(rclpy is None, reason='needs rclpy (ROS 2)')


@pytest.fixture
def ros():
    rclpy.init()
    node = DynamicsNode()
    client = rclpy.create_node('pm5dyn_test_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(client)
    yield node, client, executor
    executor.shutdown()
    client.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown()


def _spin_until(executor, predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


class SampleTopics:
    """A client's publishers of the three-topic inputs and its subscriptions to the outputs."""

    def __init__(self, client, executor, types):
        self.executor = executor
        self.types = types
        self.pubs = {name: client.create_publisher(cls, name, QOS) for name, cls in (
            ('desired_pose', types.PoseStamped), ('desired_twist', types.TwistStamped),
            ('desired_accel', types.AccelStamped), ('external_wrench', types.WrenchStamped))}
        self.forces, self.states, self.scalars = [], [], []
        for cls, name, into in ((types.Float64MultiArray, 'feedforward/forces', self.forces),
                                (types.JointState, 'feedforward/joint_state', self.states),
                                (types.Float64, 'feedforward/upu_constraint_torque_scalar',
                                 self.scalars)):
            client.create_subscription(cls, name, into.append, QOS)
        assert _spin_until(executor, lambda: all(p.get_subscription_count()
                                                 for p in self.pubs.values()))

    def wrench(self, stamp, load):
        """Publish an external wrench in the platform frame."""
        self.pubs['external_wrench'].publish(wrench_message(
            self.types, stamp, 'platform', load.force, load.moment))
        self.executor.spin_once(timeout_sec=0.01)

    def sample(self, model, stamp, x, xd, xdd):
        """Publish one sample's pose, twist and accel; wait for its three outputs."""
        pose, twist, accel = task_messages(self.types, model, stamp, 'base', x, xd, xdd)
        for name, msg in (('desired_pose', pose), ('desired_twist', twist),
                          ('desired_accel', accel)):
            self.pubs[name].publish(msg)
        i = len(self.states)
        assert _spin_until(self.executor, lambda: len(self.states) > i
                           and len(self.forces) > i and len(self.scalars) > i)


def test_paper_samples_give_core_forces(ros):
    node, client, executor = ros
    io = SampleTopics(client, executor, MessageTypes.from_ros())
    times = paper.sample_times(4.0)[:5]
    x, xd, xdd = paper.circle_trajectory(times)
    load = paper.LOAD_CASES['b']
    model = default_model()
    n = len(times)
    ref = inverse_dynamics_batch(model, x, xd, xdd, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)), WrenchFrame.PLATFORM)
    for i, t in enumerate(times):
        stamp = 1_000_000_000 + int(round(t * 1e9))
        io.wrench(stamp, load)
        io.sample(model, stamp, x[i], xd[i], xdd[i])
    for i in range(n):
        np.testing.assert_allclose(io.forces[i].data, ref.f[i], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(io.states[i].position, ref.l[i], rtol=1e-12)
        assert stamp_to_ns(io.states[i].header.stamp) == 1_000_000_000 + int(
            round(times[i] * 1e9))
        assert io.scalars[i].data == pytest.approx(ref.tau_c[i], abs=1e-9)
    assert node.processor.stats().computed == n


def test_an_expired_wrench_gives_unloaded_forces_and_is_counted(ros):
    """One wrench, then samples later than wrench_timeout (0.1 s): zero load, each counted."""
    node, client, executor = ros
    io = SampleTopics(client, executor, MessageTypes.from_ros())
    times = paper.sample_times(4.0)[:5]
    x, xd, xdd = paper.circle_trajectory(times)
    model = default_model()
    n = len(times)
    zero = np.zeros((n, 3))
    ref = inverse_dynamics_batch(model, x, xd, xdd, zero, zero, WrenchFrame.PLATFORM)
    io.wrench(1_000_000_000, paper.LOAD_CASES['b'])
    for i, t in enumerate(times):
        io.sample(model, 1_200_000_000 + int(round(t * 1e9)), x[i], xd[i], xdd[i])
    for i in range(n):
        np.testing.assert_allclose(io.forces[i].data, ref.f[i], rtol=1e-9, atol=1e-9)
    stats = node.processor.stats()
    assert (stats.computed, stats.wrench_expired) == (n, n)
    assert stats.last_warning.startswith('external_wrench: the latest wrench (stamp '
                                         '1000000000 ns)')
    assert stats.lane_computed == (n if node.processor.fast else 0)


def test_runtime_parameter_change_accepted_and_refused(ros):
    node, _, _ = ros
    result = node.set_parameters([Parameter('model.platform.mass', value=120.0)])[0]
    assert result.successful
    assert node.processor.model.platform.mass == 120.0
    result = node.set_parameters([Parameter('model.platform.mass', value=-1.0)])[0]
    assert not result.successful and 'model.platform.mass' in result.reason
    assert node.processor.model.platform.mass == 120.0  # running model untouched
    # a rigid-body inertia (it meets the triangle inequality) that is not axisymmetric
    result = node.set_parameters([Parameter('model.ups_cylinder.inertia',
                                            value=[1.2, 1.22, 0.05, 0.0, 0.0, 0.0])])[0]
    assert not result.successful and 'axisymmetric' in result.reason
    result = node.set_parameters([Parameter('model.geometry.stroke_max',
                                            value=[1.5] * 5)])[0]
    assert not result.successful  # read-only: the machine's build
    result = node.set_parameters([Parameter('strict_yaw', value=True)])[0]
    assert result.successful and node.processor.config.strict_yaw


def test_integers_are_taken_for_double_parameters(ros):
    """A mass of 150 (an integer, as YAML and ros2 param set give it) is 150.0."""
    node, _, _ = ros
    result = node.set_parameters([Parameter('model.platform.mass', value=150)])[0]
    assert result.successful, result.reason
    assert node.processor.model.platform.mass == 150.0
    assert node.get_parameter('model.platform.mass').type_ is Parameter.Type.DOUBLE
    result = node.set_parameters([Parameter('model.upu_piston.inertia',
                                            value=[1, 1, 0, 0, 0, 0])])[0]
    assert not result.successful and 'model.upu_piston.inertia' in result.reason  # checked
    result = node.set_parameters([Parameter('model.platform.mass', value=-2)])[0]
    assert not result.successful and 'value: -2.0' in result.reason  # widened, then ranged


def test_descriptors_name_units_and_read_only(ros):
    node, _, _ = ros
    desc = node.describe_parameter('model.platform.mass')
    assert 'kg' in desc.description and not desc.read_only
    assert desc.floating_point_range[0].from_value == 0.0
    assert node.describe_parameter('model.geometry.base_joints').read_only
    assert node.describe_parameter('qos_depth').read_only
    assert '[1 or 5 numbers, N]' in node.describe_parameter('model.limits.peak_force').description
    assert '[5 numbers, m]' in node.describe_parameter('model.geometry.stroke_min').description


def test_desired_trajectory_chunk_and_stream_give_core_forces(ros):
    node, client, executor = ros
    types = MessageTypes.from_ros()
    pub = client.create_publisher(types.MultiDOFJointTrajectory, 'desired_trajectory', QOS)
    trajectories, torques = [], []
    client.create_subscription(types.JointTrajectory, 'feedforward/joint_trajectory',
                               trajectories.append, QOS)
    client.create_subscription(types.JointTrajectory,
                               'feedforward/upu_constraint_torque_trajectory',
                               torques.append, QOS)
    assert _spin_until(executor, lambda: pub.get_subscription_count() > 0)
    times = np.arange(6) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    model = default_model()
    ref = inverse_dynamics_batch(model, x, xd, xdd)
    tfs = np.round(times * 1e9).astype(np.int64)
    stamp = 2_000_000_000
    pub.publish(task_trajectory_message(types, model, stamp, 'base', 'platform', tfs, x, xd,
                                        xdd))
    for i in range(2):  # one-point stream
        pub.publish(task_trajectory_message(types, model, stamp + int(tfs[i]) + 10**9, 'base',
                                            'platform', [0], x[i:i + 1], xd[i:i + 1],
                                            xdd[i:i + 1]))
    assert _spin_until(executor, lambda: len(trajectories) >= 3 and len(torques) >= 3)
    chunk = trajectories[0]
    assert stamp_to_ns(chunk.header.stamp) == stamp and len(chunk.points) == 6
    for k, point in enumerate(chunk.points):
        np.testing.assert_allclose(point.effort, ref.f[k], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(point.positions, ref.l[k], rtol=1e-12)
        assert stamp_to_ns(point.time_from_start) == tfs[k]
        assert torques[0].points[k].effort[0] == pytest.approx(ref.tau_c[k], abs=1e-9)
    for i in range(2):
        np.testing.assert_allclose(trajectories[1 + i].points[0].effort, ref.f[i],
                                   rtol=1e-9, atol=1e-9)
    assert node.processor.stats().trajectories_computed == 3
