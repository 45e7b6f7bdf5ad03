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
The digital twin under ROS 2: the closed loop of demo.launch.py twin:=true, bad commands.

Real processes on simulation time; the probe node runs on /clock too. Skips where rclpy
or the installed package is missing. DDS stays on this host.
"""

import time
from typing import Dict, Tuple

import numpy as np
from ros_processes import ctrl_c, MISSING, requires_installed_package, start

if MISSING is None:  # the ROS imports only where ROS is (the tests skip elsewhere)
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

pytestmark = requires_installed_package

#: Steps compared (simulation time 1.5 s at 1 kHz: past the start-from-rest transient).
STEPS = 1500
Stamp = Tuple[int, int]


def _leg_errors(feedforward: bool) -> Tuple[np.ndarray, str]:
    """Run the twin's loop until STEPS steps matched; return l - l_des per step, output."""
    proc = start('launch', 'pm5dyn_ros', 'demo.launch.py', 'twin:=true', 'load_case:=b',
                 f'feedforward:={str(feedforward).lower()}')
    rclpy.init()
    probe = rclpy.create_node('pm5dyn_twin_probe',
                              parameter_overrides=[Parameter('use_sim_time', value=True)])
    measured: Dict[Stamp, np.ndarray] = {}
    desired: Dict[Stamp, np.ndarray] = {}

    def keep(into: Dict[Stamp, np.ndarray]):
        return lambda m: into.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec),
                                          np.array(m.position))
    try:
        probe.create_subscription(JointState, 'joint_states', keep(measured), 100)
        probe.create_subscription(JointState, 'feedforward/joint_state', keep(desired), 100)
        deadline = time.monotonic() + 90.0
        while len(set(measured) & set(desired)) < STEPS and time.monotonic() < deadline:
            rclpy.spin_once(probe, timeout_sec=0.1)
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
        out = ctrl_c(proc)
    assert proc.returncode == 0 and 'Traceback' not in out, out
    common = sorted(set(measured) & set(desired))
    assert len(common) >= STEPS, f'{len(common)} matched steps in 90 s:\n{out}'
    return np.array([measured[k] - desired[k] for k in common]), out


def test_feedforward_closes_the_loop_to_microns() -> None:
    """PD + the dynamics node's forces on the twin: microns; PD alone: millimetres."""
    with_ff, out = _leg_errors(feedforward=True)
    assert 'machine state' not in out and 'stall' not in out, out
    without, _ = _leg_errors(feedforward=False)
    tail_ff = np.sqrt((with_ff[-500:] ** 2).mean())
    tail_pd = np.sqrt((without[-500:] ** 2).mean())
    print(f'leg error RMS over the last 0.5 s: PD + feedforward {tail_ff * 1e6:.2f} um, '
          f'PD alone {tail_pd * 1e6:.0f} um')
    assert tail_ff < 2e-5
    assert tail_pd > 100.0 * tail_ff


def test_bad_command_is_refused_by_name() -> None:
    """Four forces instead of five: one error naming the field; the node stays up."""
    proc = start('run', 'pm5dyn_ros', 'twin_node')
    rclpy.init()
    client = rclpy.create_node('pm5dyn_twin_commander')
    states = []
    try:
        pub = client.create_publisher(Float64MultiArray, 'commands', 10)
        client.create_subscription(JointState, 'joint_states', states.append, 10)
        deadline = time.monotonic() + 30.0
        while (pub.get_subscription_count() == 0 or not states) and time.monotonic() < deadline:
            rclpy.spin_once(client, timeout_sec=0.1)
        pub.publish(Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0]))
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            rclpy.spin_once(client, timeout_sec=0.1)
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
        out = ctrl_c(proc)
    assert proc.returncode == 0, out
    assert states and list(states[-1].name) == [f'leg_{i}' for i in range(1, 6)]
    assert 'command refused (1 so far): commands.data has 4 values' in out, out
