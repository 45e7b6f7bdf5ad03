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
launch_testing: the demo launch brings up both nodes and forces come out.

Skips where launch_testing (ROS 2) is missing. DDS discovery is restricted to this host.
"""

import os
import time
import unittest

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is imported
try:  # no module-level skip: under launch_testing's plugin it would end the collection
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch_testing import post_shutdown_test
    import launch_testing.actions
    import launch_testing.asserts
    import rclpy
    from std_msgs.msg import Float64MultiArray
except ImportError:
    rclpy = None

    def post_shutdown_test():  # noqa: D103 (the classes below skip without ROS)
        return lambda cls: cls
pytestmark = pytest.mark.skipif(rclpy is None, reason='needs ROS 2 (rclpy, launch_testing)')


@pytest.mark.launch_test
def generate_test_description():
    """Launch demo.launch.py with load case b at 100 Hz."""
    demo = os.path.join(get_package_share_directory('pm5dyn_ros'), 'launch',
                        'demo.launch.py')
    return LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(demo),
                                 launch_arguments={'load_case': 'b', 'rate': '100.0'}.items()),
        launch_testing.actions.ReadyToTest(),
    ])


class TestDemo(unittest.TestCase):
    """Forces arrive on feedforward/forces while the demo runs."""

    def test_forces_published(self):
        """Five finite forces per message, within a few seconds."""
        rclpy.init()
        node = rclpy.create_node('pm5dyn_demo_probe')
        received = []
        node.create_subscription(Float64MultiArray, 'feedforward/forces', received.append, 10)
        try:
            deadline = time.monotonic() + 15.0
            while len(received) < 5 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        self.assertGreaterEqual(len(received), 5)
        for msg in received:
            self.assertEqual(len(msg.data), 5)
            self.assertTrue(all(abs(v) < 1e5 for v in msg.data))


@post_shutdown_test()
class TestShutdown(unittest.TestCase):
    """Both processes exit cleanly on shutdown (SIGINT: no traceback, code 0)."""

    def test_exit_codes(self, proc_info):
        """Every launched process exited with an allowed code."""
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
