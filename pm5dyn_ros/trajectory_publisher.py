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
"""Publish the paper's circular trajectory (spec 5) as the dynamics node's inputs.

``mode`` = ``three_topics`` (default): every tick publishes one sample:
``desired_pose``, ``desired_twist`` and ``desired_accel`` with one shared stamp.
``mode`` = ``trajectory``: every ``chunk_size`` samples are one
trajectory_msgs/MultiDOFJointTrajectory on ``desired_trajectory`` (joint
``platform_joint``), stamped with its first sample's stamp, point j with
time_from_start = j / rate; the timer runs at rate / chunk_size. For load cases b and c
the constant external wrench in the platform frame goes on ``external_wrench`` with the
(first) sample's stamp. Sample k is stamped start + k / rate (start = the node clock at
start-up), so the stamps are exactly periodic even when the timer jitters; t = k / rate
runs on past one revolution (the circle repeats every pi s).

Run: ``ros2 run pm5dyn_ros trajectory_publisher --ros-args -p load_case:=b -p rate:=1000.0``.
"""

from __future__ import annotations

import sys
from typing import List, Optional

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from pm5dyn_ros import paper
from pm5dyn_ros.core import default_model
from pm5dyn_ros.messages import (
    MessageTypes, NS_PER_S, task_messages, task_trajectory_message, wrench_message,
)

MODES = ('three_topics', 'trajectory')


class TrajectoryPublisher(Node):
    """Publish the paper's circle with a load case at a fixed rate."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters and start the timer."""
        super().__init__('trajectory_publisher', **kwargs)
        ro = {'read_only': True}
        self._rate = self.declare_parameter('rate', 1000.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, description='samples per second [Hz]',
            floating_point_range=[FloatingPointRange(from_value=1.0, to_value=100000.0,
                                                     step=0.0)], **ro)).value
        case = self.declare_parameter('load_case', 'a', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, description='paper load case: a (none), '
            'b (cutting force and moment), c (100 N m about z_B)', **ro)).value
        self._base = self.declare_parameter('base_frame', 'base', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, description='frame_id of the motion',
            **ro)).value
        self._platform = self.declare_parameter('platform_frame', 'platform',
                                                ParameterDescriptor(
                                                    type=ParameterType.PARAMETER_STRING,
                                                    description='frame_id of the wrench',
                                                    **ro)).value
        self._count = self.declare_parameter('samples', 0, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, description='stop after this many samples '
            '(0 = run forever)', integer_range=[IntegerRange(from_value=0,
                                                             to_value=2**31 - 1, step=1)],
            **ro)).value
        depth = self.declare_parameter('qos_depth', 10, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, description='reliable keep-last depth',
            integer_range=[IntegerRange(from_value=1, to_value=10000, step=1)], **ro)).value
        self._mode = self.declare_parameter('mode', 'three_topics', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, description='three_topics (pose, twist, '
            'accel) or trajectory (MultiDOFJointTrajectory on desired_trajectory)',
            **ro)).value
        self._chunk = self.declare_parameter('chunk_size', 1, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, description='points per '
            'desired_trajectory message (mode trajectory)',
            integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)], **ro)).value
        self._joint = self.declare_parameter('platform_joint', 'platform', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING, description='joint name of the platform '
            'in desired_trajectory', **ro)).value
        if self._mode not in MODES:
            raise ValueError(f'parameter mode = {self._mode!r}: expected one of {MODES}')
        if case not in paper.LOAD_CASES:
            raise ValueError(f'parameter load_case = {case!r}: expected one of '
                             f'{sorted(paper.LOAD_CASES)}')
        self._load = paper.LOAD_CASES[case]
        self._types = MessageTypes.from_ros()
        self._model = default_model()
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        t = self._types
        self._pub_pose = self.create_publisher(t.PoseStamped, 'desired_pose', qos)
        self._pub_twist = self.create_publisher(t.TwistStamped, 'desired_twist', qos)
        self._pub_accel = self.create_publisher(t.AccelStamped, 'desired_accel', qos)
        self._pub_wrench = self.create_publisher(t.WrenchStamped, 'external_wrench', qos)
        self._pub_trajectory = self.create_publisher(t.MultiDOFJointTrajectory,
                                                     'desired_trajectory', qos)
        self._loaded = any(self._load.force) or any(self._load.moment)
        self._start_ns = self.get_clock().now().nanoseconds
        self._k = 0
        per_tick = self._chunk if self._mode == 'trajectory' else 1
        self._timer = self.create_timer(per_tick / self._rate, self._tick)
        self.get_logger().info(f'publishing the paper circle, load case {case} '
                               f'({self._load.description}) at {self._rate:g} Hz as '
                               f'{self._mode}' + (f' (chunks of {self._chunk})'
                                                  if self._mode == 'trajectory' else ''))

    def _tick(self) -> None:
        if self._count and self._k >= self._count:
            self._timer.cancel()
            return
        if self._mode == 'trajectory':
            self._tick_trajectory()
            return
        t = self._k / self._rate
        stamp = self._start_ns + int(round(t * NS_PER_S))
        x, xd, xdd = paper.circle_trajectory(np.array([t]))
        if self._loaded:
            self._pub_wrench.publish(wrench_message(self._types, stamp, self._platform,
                                                    self._load.force, self._load.moment))
        pose, twist, accel = task_messages(self._types, self._model, stamp, self._base,
                                           x[0], xd[0], xdd[0])
        self._pub_pose.publish(pose)
        self._pub_twist.publish(twist)
        self._pub_accel.publish(accel)
        self._k += 1

    def _tick_trajectory(self) -> None:
        n = self._chunk
        if self._count:
            n = min(n, self._count - self._k)
        k = self._k + np.arange(n)
        stamps = self._start_ns + np.round(k / self._rate * NS_PER_S).astype(np.int64)
        x, xd, xdd = paper.circle_trajectory(k / self._rate)
        stamp = int(stamps[0])
        if self._loaded:
            self._pub_wrench.publish(wrench_message(self._types, stamp, self._platform,
                                                    self._load.force, self._load.moment))
        self._pub_trajectory.publish(task_trajectory_message(
            self._types, self._model, stamp, self._base, self._joint, stamps - stamp,
            x, xd, xdd))
        self._k += n

    @property
    def published(self) -> int:
        """Number of samples published so far."""
        return self._k


def main(args: Optional[List[str]] = None) -> None:
    """Run until Ctrl-C (no traceback)."""
    rclpy.init(args=args)
    node = None
    try:
        node = TrajectoryPublisher()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'trajectory_publisher: {exc}', file=sys.stderr)
        sys.exit(1)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
