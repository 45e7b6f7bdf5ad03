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
The installed executables under ROS 2: Ctrl-C, bad parameters files, input bursts.

Real processes (``ros2 run``, ``ros2 launch``) signalled as a terminal's Ctrl-C signals
them (the whole process group). Skips where rclpy or the installed package (an ament
index entry: ``colcon build`` and a sourced workspace) is missing. DDS stays on this host.
"""

from pathlib import Path
import subprocess
import time

import pytest
from ros_processes import ctrl_c, MISSING, requires_installed_package, start

if MISSING is None:  # the ROS imports only where ROS is (the tests skip elsewhere)
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

pytestmark = requires_installed_package


@pytest.mark.parametrize('run', range(2))
def test_ctrl_c_under_load_exits_cleanly(run: int) -> None:
    """The demo at 500 Hz, Ctrl-C: both processes finish cleanly, no traceback, exit 0."""
    proc = start('launch', 'pm5dyn_ros', 'demo.launch.py', 'rate:=500.0')
    time.sleep(6.0 + run)  # under load, at a different phase of the executor each run
    out = ctrl_c(proc)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out, out
    assert out.count('process has finished cleanly') == 2, out


@pytest.mark.parametrize('key,value,words', [
    ('mass', '-3.0', "'model.platform.mass' = -3.0: must be > 0.0"),
    ('mass', '"heavy"', "'model.platform.mass' = 'heavy': expected a number"),
    ('inertia', '[2.744, 1.92]', 'expected 6 numbers, got 2'),
    ('inertia', '[1.0, 1.0, 3.0, 0.0, 0.0, 0.0]', 'triangle inequality'),
])
def test_bad_parameters_file_ends_in_one_line(tmp_path: Path, key: str, value: str,
                                              words: str) -> None:
    """A bad value ends the node with exit 1 and one line naming parameter, value, rule."""
    params = tmp_path / 'bad.yaml'
    params.write_text('dynamics_node:\n  ros__parameters:\n    model:\n      platform:\n'
                      f'        {key}: {value}\n')
    r = subprocess.run(['ros2', 'run', 'pm5dyn_ros', 'dynamics_node', '--ros-args',
                        '--params-file', str(params)], capture_output=True, text=True,
                       timeout=60)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 1, r.stdout + r.stderr
    assert len(lines) == 1 and words in lines[0] and 'Traceback' not in r.stderr, lines


def test_integer_values_in_a_parameters_file_are_doubles(tmp_path: Path) -> None:
    """``mass: 150`` and an integer axis start the node as the library reads them."""
    params = tmp_path / 'ints.yaml'
    params.write_text('dynamics_node:\n  ros__parameters:\n    model:\n      platform:\n'
                      '        mass: 150\n      geometry:\n        upu_base_axis: [1, 0, 0]\n')
    proc = start('run', 'pm5dyn_ros', 'dynamics_node', '--ros-args', '--params-file',
                 str(params))
    time.sleep(5.0)
    out = ctrl_c(proc)
    assert proc.returncode == 0 and 'Traceback' not in out, out
    assert 'platform mass 150 kg' in out, out


def test_burst_into_a_depth_1_subscription_shows_missing_inputs() -> None:
    """5000 poses at once into qos_depth 1: most never reach the node; /diagnostics says so."""
    node = start('run', 'pm5dyn_ros', 'dynamics_node', '--ros-args', '-p', 'qos_depth:=1',
                 '-p', 'diagnostics_period:=0.5')
    rclpy.init()
    client = rclpy.create_node('pm5dyn_burst')
    try:
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        pub = client.create_publisher(PoseStamped, 'desired_pose', qos)
        reports = []
        client.create_subscription(DiagnosticArray, '/diagnostics', reports.append, 10)
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(client, timeout_sec=0.1)
        msg = PoseStamped()
        msg.header.frame_id = 'base'
        msg.pose.position.z = 0.98
        msg.pose.orientation.w = 1.0
        for k in range(5000):  # a 1 kHz stream's stamps, all at once
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, k * 100_000
            pub.publish(msg)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            rclpy.spin_once(client, timeout_sec=0.1)
        status = reports[-1].status[0]
        values = {kv.key: kv.value for kv in status.values}
        assert int(values['messages_missing.desired_pose']) > 0, values
        warned = [r.status[0] for r in reports if 'input messages missing' in r.status[0].message]
        assert warned and warned[0].level == b'\x01', [r.status[0].message for r in reports]
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
        out = ctrl_c(node)
    assert node.returncode == 0, out
