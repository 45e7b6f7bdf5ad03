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
The monitor node: the external force and collisions, live, from the joint states.

A thin shell around ``core.monitor_live.LiveMonitor`` (docs/monitor.md §8). In:
``joint_states`` (sensor_msgs/JointState: position = leg length, velocity = rate,
effort = force, as joint_state_broadcaster publishes them). Out, per valid estimate:
``monitor/tcp_wrench`` (geometry_msgs/WrenchStamped, the force at the TCP in the base
frame, torque zero), ``monitor/wrench`` (the observable wrench at O_B, in the base frame)
and ``monitor/residual`` (sensor_msgs/JointState, effort = the per-leg force residual);
at each collision onset ``monitor/collision`` (WrenchStamped: the onset's stamp and
force; reliable, transient local, so a controller that subscribes later still gets the
last one), logged at ERROR; ``/diagnostics`` every ``diagnostics_period``. Stamps are
the joint state's. The model: the ``model.*`` parameters, or ``model_file``.

Each callback also takes the joint states that queued meanwhile (the executor's own
``take_message``) and computes them together, where each costs less, so a monitor that
falls behind catches up instead of dropping.

Run: ``ros2 run pm5dyn_ros monitor_node [--ros-args -p tcp:=[0.0,0.0,-0.2]]``.
"""

from __future__ import annotations

from typing import Any, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from pm5dyn_ros.core import model_from_parameters, model_from_yaml, MODEL_PARAMETERS, ModelError
from pm5dyn_ros.core.monitor_config import (
    monitor_config, MONITOR_PARAMETERS, MonitorParameterError, NS_PER_S,
)
from pm5dyn_ros.core.monitor_live import LiveMonitor, LiveSample, MISSING_FIELDS, MISSING_JOINTS
from pm5dyn_ros.node.parameters import accept_integers, declare
from pm5dyn_ros.node.run import run
from pm5dyn_ros.node.throttled_log import ThrottledLog
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

THROTTLE_S = 1.0
#: Most joint states taken together (a backlog after a stall).
MAX_BACKLOG = 256


class MonitorNode(Node):
    """Estimate the external force from joint_states; publish it and collision onsets."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, build the monitor and wire the topics."""
        super().__init__('monitor_node', **kwargs)
        self._throttled = ThrottledLog(self.get_logger(), THROTTLE_S)
        declared = model_from_parameters(declare(self, MODEL_PARAMETERS, ModelError))
        p = declare(self, MONITOR_PARAMETERS, MonitorParameterError)
        accept_integers(self, MODEL_PARAMETERS, MONITOR_PARAMETERS)
        model = model_from_yaml(p['model_file']) if p['model_file'] else declared
        self._config = monitor_config(p)
        self._monitor = LiveMonitor(model, self._config, p['joint_names'])
        self._frame = p['base_frame']
        self._names = list(p['joint_names'])
        qos = QoSProfile(depth=p['qos_depth'], reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._tcp = self.create_publisher(WrenchStamped, 'monitor/tcp_wrench', qos)
        self._wrench = self.create_publisher(WrenchStamped, 'monitor/wrench', qos)
        self._residual = self.create_publisher(JointState, 'monitor/residual', qos)
        self._collision = self.create_publisher(WrenchStamped, 'monitor/collision', latched)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._sub = self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                             qos)
        self.create_timer(p['diagnostics_period'], self._publish_diagnostics)
        c = self._config
        self.get_logger().info(
            f'monitoring joint_states: TCP {list(c.tcp)} m in the platform frame, '
            f'bandwidth {c.bandwidth:g} Hz, collision above {c.collision_force:g} N; '
            f'platform mass {model.platform.mass:g} kg')

    @property
    def monitor(self) -> LiveMonitor:
        """Return the monitor and its counters."""
        return self._monitor

    def _on_joint_state(self, msg: JointState) -> None:
        messages = [msg] + self._backlog()
        for out in self._monitor.joint_states([
                (m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec, m.name, m.position,
                 m.velocity, m.effort) for m in messages]):
            self._answer(out)

    def _backlog(self) -> List[JointState]:
        """Take the joint states already waiting (the executor's own take, rclpy's API)."""
        taken: List[JointState] = []
        try:
            while len(taken) < MAX_BACKLOG:
                with self._sub.handle:
                    info = self._sub.handle.take_message(JointState, False)
                if info is None:
                    break
                taken.append(info[0])
        except (AttributeError, TypeError):  # an rclpy without it: one at a time
            pass
        return taken

    def _answer(self, out: LiveSample) -> None:
        if out.code in (MISSING_JOINTS, MISSING_FIELDS):
            self._throttled.warning('refused',
                                    f'joint state refused: {self._monitor.last_problem}')
        if not out.valid:
            return
        sec, nanosec = divmod(out.stamp_ns, NS_PER_S)
        tcp = WrenchStamped()
        tcp.header.stamp.sec, tcp.header.stamp.nanosec = sec, nanosec
        tcp.header.frame_id = self._frame
        f = tcp.wrench.force
        f.x, f.y, f.z = out.tcp_force.tolist()
        self._tcp.publish(tcp)
        wrench = WrenchStamped()
        wrench.header = tcp.header
        f, m = wrench.wrench.force, wrench.wrench.torque
        (f.x, f.y, f.z, m.x, m.y, m.z) = out.wrench.tolist()
        self._wrench.publish(wrench)
        residual = JointState()
        residual.header = tcp.header
        residual.name = self._names
        residual.effort = out.residual.tolist()
        self._residual.publish(residual)
        if out.collision is not None:
            self._collision.publish(tcp)
            c = out.collision
            first = 'first ' if c is self._monitor.collisions[0] else ''
            self.get_logger().error(
                f'{first}collision onset at stamp {c.stamp_ns / NS_PER_S:.9f} s: estimated '
                f'TCP force {c.magnitude:.1f} N {[round(v, 1) for v in c.force]} (threshold '
                f'{self._config.collision_force:g} N)')

    def _publish_diagnostics(self) -> None:
        level, message, values = self._monitor.diagnostics()
        status = DiagnosticStatus(level=bytes([level]), name=f'{self.get_name()}: monitor',
                                  hardware_id='pm5dyn', message=message,
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args: Optional[List[str]] = None) -> None:
    """Run the monitor until Ctrl-C (exit 0); exit 1 with one line on invalid parameters."""
    run(MonitorNode, 'monitor_node', args)


if __name__ == '__main__':
    main()
