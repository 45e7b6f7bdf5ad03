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
Publish the paper's circular trajectory as the dynamics node's inputs.

``mode`` = ``three_topics`` (default): every tick publishes one sample:
``desired_pose``, ``desired_twist`` and ``desired_accel`` with one shared stamp.
``mode`` = ``trajectory``: every ``chunk_size`` samples are one
trajectory_msgs/MultiDOFJointTrajectory on ``desired_trajectory`` (joint
``platform_joint``), stamped with its first sample's stamp, point j with
time_from_start = j / rate; the timer runs at rate / chunk_size. For load cases b and c
the constant external wrench in the platform frame goes on ``external_wrench`` with the
(first) sample's stamp. Sample k is stamped start + k / rate (start = the node clock at
the first tick, so on simulation time sample k carries the time it is published at), so
the stamps are exactly periodic even when the timer jitters; t = k / rate runs on past
one revolution (the circle repeats every pi s). The messages are published
as serialized bytes (``codec.cdr``).

Run: ``ros2 run pm5dyn_ros trajectory_publisher --ros-args -p load_case:=b -p rate:=1000.0``.
"""

from __future__ import annotations

from typing import Any, List, Optional

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.core import default_model
from pm5dyn_ros.core.kinematics import platform_rows_from_task
from pm5dyn_ros.core.parameters import ParameterSpec, spec_table
from pm5dyn_ros.node.dynamics_node import message_class
from pm5dyn_ros.node.parameters import accept_integers, declare
from pm5dyn_ros.node.run import run
from pm5dyn_ros.pipeline import ConfigError, topics
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

MODES = ('three_topics', 'trajectory')

#: The publisher's parameters (all read-only).
PUBLISHER_PARAMETERS = spec_table(
    ParameterSpec('rate', 1000.0, 'Hz', 'samples per second', low=1.0, high=100000.0,
                  read_only=True),
    ParameterSpec('load_case', 'a', '', 'paper load case: a (none), b (cutting force and '
                  'moment), c (100 N m about z_B)', read_only=True, rule='a, b or c'),
    ParameterSpec('base_frame', 'base', '', 'frame_id of the motion', read_only=True),
    ParameterSpec('platform_frame', 'platform', '', 'frame_id of the wrench', read_only=True),
    ParameterSpec('samples', 0, 'samples', 'stop after this many samples (0 = run forever)',
                  low=0, read_only=True),
    ParameterSpec('qos_depth', 10, 'messages', 'reliable keep-last depth', low=1, high=10000,
                  read_only=True),
    ParameterSpec('mode', 'three_topics', '', 'three_topics (pose, twist, accel) or '
                  'trajectory (MultiDOFJointTrajectory on desired_trajectory)', read_only=True,
                  rule='three_topics or trajectory'),
    ParameterSpec('chunk_size', 1, 'points', 'points per desired_trajectory message (mode '
                  'trajectory)', low=1, high=100000, read_only=True),
    ParameterSpec('platform_joint', 'platform', '', 'joint name of the platform in '
                  'desired_trajectory', read_only=True),
)


class TrajectoryPublisher(Node):
    """Publish the paper's circle with a load case at a fixed rate."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters and start the timer (``ConfigError`` if they are bad)."""
        super().__init__('trajectory_publisher', **kwargs)
        p = declare(self, PUBLISHER_PARAMETERS, ConfigError)
        accept_integers(self, PUBLISHER_PARAMETERS)
        if p['mode'] not in MODES:
            raise ConfigError('mode', p['mode'], f'expected one of {MODES}')
        if p['load_case'] not in paper.LOAD_CASES:
            raise ConfigError('load_case', p['load_case'],
                              f'expected one of {sorted(paper.LOAD_CASES)}')
        self._rate, self._count, self._mode = p['rate'], p['samples'], p['mode']
        self._chunk = p['chunk_size'] if self._mode == 'trajectory' else 1
        self._base, self._platform = p['base_frame'], p['platform_frame']
        self._load = paper.LOAD_CASES[p['load_case']]
        self._wrench = self._load.force + self._load.moment
        self._loaded = any(self._wrench)
        self._trajectory = cdr.MultiDofEncoder(self._base, [p['platform_joint']])
        self._model = default_model()
        qos = QoSProfile(depth=p['qos_depth'], reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._pub = {name: self.create_publisher(message_class(name), name, qos)
                     for name in topics.INPUTS + (topics.DESIRED_TRAJECTORY,)}
        self._start_ns = -1  # set at the first tick
        self._k = 0
        self._timer = self.create_timer(self._chunk / self._rate, self._tick)
        self.get_logger().info(
            f"publishing the paper circle, load case {p['load_case']} "
            f'({self._load.description}) at {self._rate:g} Hz as {self._mode}'
            + (f' (chunks of {self._chunk})' if self._mode == 'trajectory' else ''))

    @property
    def published(self) -> int:
        """Return the number of samples published so far."""
        return self._k

    def _tick(self) -> None:
        n = self._chunk if not self._count else min(self._chunk, self._count - self._k)
        if n <= 0:
            self._timer.cancel()
            return
        if self._start_ns < 0:
            self._start_ns = self.get_clock().now().nanoseconds
        k = self._k + np.arange(n)
        stamps = self._start_ns + np.round(k / self._rate * NS_PER_S).astype(np.int64)
        rows = platform_rows_from_task(self._model, *paper.circle_trajectory(k / self._rate))
        stamp = int(stamps[0])
        pub = self._pub
        if self._loaded:
            pub[topics.EXTERNAL_WRENCH].publish(
                cdr.encode_wrench_stamped(stamp, self._platform, self._wrench))
        if self._mode == 'trajectory':
            sec, nanosec = np.divmod(stamps - stamp, NS_PER_S)
            pub[topics.DESIRED_TRAJECTORY].publish(
                self._trajectory.encode(stamp, rows, sec, nanosec))
        else:
            r = rows[0].tolist()
            pub[topics.DESIRED_POSE].publish(cdr.encode_pose_stamped(stamp, self._base, r[0:7]))
            pub[topics.DESIRED_TWIST].publish(
                cdr.encode_twist_stamped(stamp, self._base, r[7:13]))
            pub[topics.DESIRED_ACCEL].publish(
                cdr.encode_accel_stamped(stamp, self._base, r[13:19]))
        self._k += n


def main(args: Optional[List[str]] = None) -> None:
    """Run until Ctrl-C (exit 0); exit 1 with one line on invalid parameters."""
    run(TrajectoryPublisher, 'trajectory_publisher', args)


if __name__ == '__main__':
    main()
