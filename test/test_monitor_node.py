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
monitor_node under ROS 2: 1 kHz joint states with a crash, the latched collision event.

A real process; the test publishes the study's joint states (cutting, then a 1500 N
crash) at 1 kHz and counts the answers. Skips where rclpy or the installed package is
missing. DDS stays on this host.
"""

import time

import numpy as np
from pm5dyn_ros.core import default_model, observer as ob
from pm5dyn_ros.paper import circle_trajectory
from pm5dyn_ros.sim import monitor_study as ms
from ros_processes import ctrl_c, MISSING, requires_installed_package, start

if MISSING is None:  # the ROS imports only where ROS is (the tests skip elsewhere)
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

pytestmark = requires_installed_package

SECONDS, CRASH = 2.0, 1.5


def test_crash_is_flagged_live_and_latched() -> None:
    """Every settled sample answered; one onset within 10 ms, late subscribers get it."""
    model = default_model()
    t = np.arange(int(SECONDS * 1000)) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    data = ms.perfect_joint_states(model, t, x, xd, xdd,
                                   ms.CuttingProfile(crash_time=CRASH), 5.0)
    # every joint state answered: as many estimates as the batch path gives (all but the
    # first sample and the observer's settling, 3 / (2 pi 50 Hz) = 10 ms)
    expect, _ = ob.observe(model, ob.MonitorConfig(tcp=(0.0, 0.0, -0.2)), data.stamps_ns,
                           data.l, data.ld, data.f)
    wanted = int(expect.valid.sum())
    proc = start('run', 'pm5dyn_ros', 'monitor_node', '--ros-args', '-p',
                 'tcp:=[0.0, 0.0, -0.2]')
    rclpy.init()
    node = rclpy.create_node('pm5dyn_monitor_probe')
    answers = []
    sent, received = {}, {}

    def answered(msg) -> None:
        answers.append(msg)
        received[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = time.monotonic()
    try:
        pub = node.create_publisher(JointState, 'joint_states', 100)
        node.create_subscription(WrenchStamped, 'monitor/tcp_wrench', answered, 1000)
        diags = []
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0 or node.count_publishers(
                'monitor/tcp_wrench') == 0:
            rclpy.spin_once(node, timeout_sec=0.1)
            assert time.monotonic() < deadline, 'monitor_node did not come up'
        time.sleep(1.0)  # discovery both ways
        start_time = time.monotonic()
        for k in range(t.size):
            msg = JointState()
            sec, nsec = divmod(int(data.stamps_ns[k]), 1_000_000_000)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.name = [f'leg_{i}' for i in range(1, 6)]
            msg.position, msg.velocity, msg.effort = (data.l[k].tolist(), data.ld[k].tolist(),
                                                      data.f[k].tolist())
            pub.publish(msg)
            sent[(sec, nsec)] = time.monotonic()
            rclpy.spin_once(node, timeout_sec=0.0)
            while time.monotonic() < start_time + (k + 1) * 1e-3:
                rclpy.spin_once(node, timeout_sec=0.0002)
        end = time.monotonic() + 3.0
        while time.monotonic() < end and len(answers) < wanted:
            rclpy.spin_once(node, timeout_sec=0.05)
        late = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(WrenchStamped, 'monitor/collision', late.append, latched)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not late:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        out = ctrl_c(proc)
    assert proc.returncode == 0 and 'Traceback' not in out, out
    if diags:
        print({kv.key: kv.value for kv in diags[-1].status[0].values})
    latency = np.array([received[k] - sent[k] for k in received]) * 1e3
    print(f'{len(answers)} estimates for {t.size} joint states sent at 1 kHz '
          f'({wanted} expected); latency p50 {np.median(latency):.2f} ms, p99 '
          f'{np.percentile(latency, 99):.2f} ms (the probe in the same process spins too)')
    assert len(answers) == wanted, out
    assert 'first collision onset' in out and '[ERROR]' in out, out
    assert len(late) == 1
    stamp = late[0].header.stamp.sec * 1_000_000_000 + late[0].header.stamp.nanosec
    delay = stamp - int(round((ms.START + CRASH) * 1e9))
    assert 0 <= delay <= 10_000_000
    assert np.hypot(late[0].wrench.force.x, late[0].wrench.force.y) > 1000.0
