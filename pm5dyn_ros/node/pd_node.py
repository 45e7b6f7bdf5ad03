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
A joint-space PD controller node with feedforward, for the twin (docs/twin.md).

f = Kp (l_des - l) + Kd (l_dot_des - l_dot) + f_ff per actuator (``sim.control``): the
desired lengths, rates and the feedforward forces come from the dynamics node's
``feedforward/joint_state``, the measured lengths and rates from ``joint_states``; every
measurement gives one ``commands`` message (std_msgs/Float64MultiArray, legs 1..5), as a
drive's position loop would. With ``match_stamps`` (the default) a measurement is
answered with the desired state of its own stamp (within 1 us), waited for if it has not
come yet; a newer desired state releases it with the latest desired state not after it,
a newer measurement replaces it (so the twin in lockstep and a trajectory at the twin's rate
give the loop of ``pm5dyn-closedloop``). ``match_stamps:=false`` answers at once with
the latest desired state. ``feedforward:=false`` leaves f_ff out (PD alone). Gains:
``kp`` / ``kd`` per leg, default from ``sim.control.default_gains`` (``bandwidth`` Hz on
the model's effective leg masses).

Run: ``ros2 run pm5dyn_ros pd_node --ros-args -p use_sim_time:=true``.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Deque, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import model_from_parameters, MODEL_PARAMETERS, ModelError
from pm5dyn_ros.core.parameters import ParameterSpec, spec_table
from pm5dyn_ros.node.parameters import accept_integers, declare
from pm5dyn_ros.node.run import run
from pm5dyn_ros.pipeline import ConfigError
from pm5dyn_ros.sim.control import (
    DEFAULT_BANDWIDTH_HZ, DEFAULT_DAMPING, default_gains, JointPDController, PDGains,
)
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Desired states kept for matching stamps; a stamp match within MATCH_NS.
DESIRED_KEPT = 64
MATCH_NS = 1000

#: The PD node's parameters; empty kp / kd: the default gains of ``bandwidth``.
PD_PARAMETERS = spec_table(
    ParameterSpec('bandwidth', DEFAULT_BANDWIDTH_HZ, 'Hz', 'closed-loop bandwidth of the '
                  'default gains', low=0.0, low_open=True, read_only=True),
    ParameterSpec('damping', DEFAULT_DAMPING, '1', 'damping ratio of the default gains',
                  low=0.0, low_open=True, read_only=True),
    ParameterSpec('kp', (0.0,) * 5, 'N/m', 'position gain per leg (all zero: the default)',
                  low=0.0, read_only=True),
    ParameterSpec('kd', (0.0,) * 5, 'N*s/m', 'rate gain per leg (all zero: the default)',
                  low=0.0, read_only=True),
    ParameterSpec('match_stamps', True, '', 'answer a measurement with the desired state '
                  'of its stamp, waiting for it (false: the latest, at once)',
                  read_only=True),
    ParameterSpec('feedforward', True, '', "add the dynamics node's forces (false: PD "
                  'alone)', read_only=True),
)


class PDNode(Node):
    """Close the loop: measured joint states and the feedforward in, commands out."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, compute the gains and wire the topics."""
        super().__init__('pd_node', **kwargs)
        model = model_from_parameters(declare(self, MODEL_PARAMETERS, ModelError))
        p = declare(self, PD_PARAMETERS, ConfigError)
        accept_integers(self, MODEL_PARAMETERS, PD_PARAMETERS)
        gains = default_gains(model, p['bandwidth'], p['damping'])
        if any(p['kp']) or any(p['kd']):
            gains = PDGains(tuple(p['kp']), tuple(p['kd']))
        self._pd = JointPDController(gains)
        self._feedforward = p['feedforward']
        self._match = p['match_stamps']
        self._desired: Deque[Tuple[int, JointState]] = deque(maxlen=DESIRED_KEPT)
        self._pending: Optional[Tuple[int, JointState]] = None  # measurement to answer
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._commands = self.create_publisher(Float64MultiArray, 'commands', qos)
        self.create_subscription(JointState, 'feedforward/joint_state', self._on_desired, qos)
        self.create_subscription(JointState, 'joint_states', self._on_measured, qos)
        self._layout = Float64MultiArray().layout
        self._layout.dim = [MultiArrayDimension(label='actuators', size=5, stride=5)]
        self.get_logger().info(f'PD with kp {np.round(gains.kp, 1).tolist()} N/m, kd '
                               f'{np.round(gains.kd, 1).tolist()} N s/m, feedforward '
                               f'{"on" if self._feedforward else "off"}')

    def _on_desired(self, msg: JointState) -> None:
        t = _stamp_ns(msg)
        newer = self._pending is not None and t > self._pending[0] + MATCH_NS
        self._desired.append((t, msg))
        if self._pending is not None and (newer or abs(t - self._pending[0]) <= MATCH_NS):
            self._answer()

    def _on_measured(self, msg: JointState) -> None:
        self._pending = (_stamp_ns(msg), msg)
        latest = self._desired[-1][0] if self._desired else None
        if latest is not None and (not self._match or latest >= self._pending[0] - MATCH_NS):
            self._answer()

    def _answer(self) -> None:
        """Command the pending measurement with the latest desired state not after it."""
        t, measured = self._pending
        self._pending = None
        if not self._desired:
            return
        older = [d for s, d in self._desired if s <= t + MATCH_NS]
        desired = older[-1] if older else self._desired[0][1]
        f = self._pd.force(np.asarray(measured.position), np.asarray(measured.velocity),
                           np.asarray(desired.position), np.asarray(desired.velocity),
                           np.asarray(desired.effort) if self._feedforward else None)
        self._commands.publish(Float64MultiArray(layout=self._layout, data=f.tolist()))


def _stamp_ns(msg: JointState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def main(args: Optional[List[str]] = None) -> None:
    """Run until Ctrl-C (exit 0); exit 1 with one line on invalid parameters."""
    run(PDNode, 'pd_node', args)


if __name__ == '__main__':
    main()
