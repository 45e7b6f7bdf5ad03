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
Helpers of the tests that run the installed executables: start, Ctrl-C.

Importing this module skips the importing test module where rclpy or the installed
package (an ament index entry: ``colcon build`` and a sourced workspace) is missing, and
keeps DDS on this host.
"""

import os
import signal
import subprocess

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
rclpy = pytest.importorskip('rclpy')
packages = pytest.importorskip('ament_index_python.packages')
try:
    packages.get_package_prefix('pm5dyn_ros')
except packages.PackageNotFoundError:
    pytest.skip('pm5dyn_ros is not installed in a sourced workspace', allow_module_level=True)


def start(*cmd: str) -> subprocess.Popen:
    """Start ``ros2 cmd...`` in its own process group, output (and errors) piped."""
    return subprocess.Popen(['ros2', *cmd], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def ctrl_c(proc: subprocess.Popen, timeout: float = 20.0) -> str:
    """Send SIGINT to the process group, as Ctrl-C does; return the output."""
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f'no exit {timeout} s after SIGINT:\n{out}')
    return out
