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
The digital twin node: the simulated machine behind the interface of real drives.

It steps ``sim.twin.Twin`` at ``rate`` Hz (a wall-clock timer) and, with ``sim_clock``,
publishes the simulation time on ``/clock`` so the other nodes run on it
(``use_sim_time``). With ``lockstep`` (the default) the next step is taken when the
command that answers the last published one arrives, so the controller always acts on
the last step, as in ``pm5dyn-closedloop``, and the simulation time runs as fast as the
loop does; a controller silent for ``lockstep_wait`` (wall time) gets a step anyway (the
held command, the brake before the first one). A stall longer than that while an
answer is in flight leaves two answers in flight from then on (two steps of delay): the
twin warns when it happens. In: ``commands`` (std_msgs/Float64MultiArray, the five actuator
forces, as a forward_command_controller sends them) and the optional ``external_wrench``.
Out: ``joint_states`` (sensor_msgs/JointState: l, l_dot and the applied force per
actuator, as joint_state_broadcaster publishes them), ``platform_pose`` and
``platform_twist`` (stamped, in {A}). The model comes from the ``model.*`` parameters,
or from ``model_file``: a parameters file of the dynamics node (its ``dynamics_node`` or
``/**`` section), the same file the dynamics node reads or another one (a "true" machine
that differs from the feedforward's model).

Run: ``ros2 run pm5dyn_ros twin_node [--ros-args --params-file true_machine.yaml]``.
"""

from __future__ import annotations

import time
from typing import Any, List, Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from pm5dyn_ros.codec.stamps import ns_to_sec_nanosec
from pm5dyn_ros.core import (
    model_from_parameters, model_from_yaml, MODEL_PARAMETERS, ModelError,
)
from pm5dyn_ros.node.parameters import accept_integers, declare
from pm5dyn_ros.node.run import run
from pm5dyn_ros.node.throttled_log import ThrottledLog
from pm5dyn_ros.pipeline import ConfigError
from pm5dyn_ros.sim.twin import Twin, TWIN_PARAMETERS, TwinState
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

THROTTLE_S = 1.0


class TwinNode(Node):
    """Simulate the machine; take force commands, publish joint states and the platform."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, build the twin and wire the topics."""
        super().__init__('twin_node', **kwargs)
        self._throttled = ThrottledLog(self.get_logger(), THROTTLE_S)
        declared = model_from_parameters(declare(self, MODEL_PARAMETERS, ModelError))
        p = declare(self, TWIN_PARAMETERS, ConfigError)
        accept_integers(self, MODEL_PARAMETERS, TWIN_PARAMETERS)
        model = model_from_yaml(p['model_file']) if p['model_file'] else declared
        self._twin = Twin(model, 1.0 / p['rate'], p['command_timeout'], p['initial_pose'])
        self._sim_clock = p['sim_clock']
        self._lockstep = p['lockstep'] and p['sim_clock']
        self._wait_s = p['lockstep_wait']
        self._published_at = 0.0  # monotonic time of the last step, for lockstep_wait
        self._stalls = 0
        self._names = list(p['joint_names'])
        self._base, self._platform = p['base_frame'], p['platform_frame']
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._clock_pub = self.create_publisher(Clock, '/clock', 10) if self._sim_clock else None
        self._joints = self.create_publisher(JointState, 'joint_states', qos)
        self._pose = self.create_publisher(PoseStamped, 'platform_pose', qos)
        self._twist = self.create_publisher(TwistStamped, 'platform_twist', qos)
        self.create_subscription(Float64MultiArray, 'commands', self._on_command, qos)
        self.create_subscription(WrenchStamped, 'external_wrench', self._on_wrench, qos)
        self.create_timer(1.0 / p['rate'], self._on_timer)
        self.get_logger().info(f"simulating at {p['rate']:g} Hz on "
                               f"{'/clock' if self._sim_clock else 'the wall clock'}"
                               f"{', in lockstep with the commands' if self._lockstep else ''}; "
                               f'platform mass {model.platform.mass:g} kg')

    @property
    def twin(self) -> Twin:
        """Return the simulated machine and its command counters."""
        return self._twin

    def _on_command(self, msg: Float64MultiArray) -> None:
        refused = self._twin.command(msg.data)
        if refused is not None:
            count = sum(self._twin.rejected.values())
            self._throttled.error('command', f'command refused ({count} so far): {refused}')
        if self._lockstep:  # the answer to the last step (refused: the held command)
            self._on_step()

    def _on_timer(self) -> None:
        if not self._lockstep:
            self._on_step()
        elif time.monotonic() - self._published_at > self._wait_s:
            if self._twin.commands:
                self._stalls += 1
                self._throttled.warning(
                    'stall', f'no command for {self._wait_s:g} s in lockstep (stall '
                    f'{self._stalls}): stepping with the held command; an answer still in '
                    'flight will leave one more step of delay')
            self._on_step()

    def _on_wrench(self, msg: WrenchStamped) -> None:
        w = msg.wrench
        values = (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
        if msg.header.frame_id not in (self._base, self._platform) or not all(
                abs(v) < float('inf') for v in values):
            self._throttled.error('wrench', 'external wrench refused: frame '
                                  f'{msg.header.frame_id!r} or values {values}')
            return
        self._twin.set_wrench(values[0:3], values[3:6], msg.header.frame_id == self._platform)

    def _on_step(self) -> None:
        state = self._twin.step()
        if self._sim_clock:
            sec, nanosec = ns_to_sec_nanosec(round(state.t * 1e9))
            stamp = Time(sec=sec, nanosec=nanosec)
            self._clock_pub.publish(Clock(clock=stamp))
        else:
            stamp = self.get_clock().now().to_msg()
        self._publish(state, stamp)
        self._published_at = time.monotonic()
        if state.status and self._throttled.due('state'):  # the text only when printed
            m = self._twin.machine
            self.get_logger().warning(
                f'machine state {state.status!r} at t = {state.t:.3f} s: legs {state.l.round(4)} '
                f'm, applied force {state.f.round(1)} N, stops {m.stops.tolist()}'
                + (f', frozen: {m.fault!r}' if m.fault else ''))

    def _publish(self, state: TwinState, stamp: Time) -> None:
        js = JointState()
        js.header.stamp, js.header.frame_id = stamp, self._base
        js.name = self._names
        js.position, js.velocity, js.effort = (state.l.tolist(), state.ld.tolist(),
                                               state.f.tolist())
        self._joints.publish(js)
        pose = PoseStamped()
        pose.header = js.header
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = state.position
        q.x, q.y, q.z, q.w = state.orientation
        self._pose.publish(pose)
        twist = TwistStamped()
        twist.header = js.header
        v, w = twist.twist.linear, twist.twist.angular
        v.x, v.y, v.z = state.velocity
        w.x, w.y, w.z = state.omega
        self._twist.publish(twist)


def main(args: Optional[List[str]] = None) -> None:
    """Run the twin until Ctrl-C (exit 0); exit 1 with one line on invalid parameters."""
    run(TwinNode, 'twin_node', args)


if __name__ == '__main__':
    main()
