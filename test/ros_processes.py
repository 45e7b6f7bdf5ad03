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

A test module sets ``pytestmark = requires_installed_package``: its tests skip where rclpy
or the installed package (an ament index entry: ``colcon build`` and a sourced workspace)
is missing. Importing this module never skips (a module-level skip would end the whole
collection under launch_testing's pytest plugin), and it keeps DDS on this host.
"""

import os
import signal
import subprocess
from typing import Optional

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def _missing() -> Optional[str]:
    """Return why the installed executables cannot run here, or None."""
    try:
        import rclpy  # noqa: F401
        from ament_index_python import packages
    except ImportError as exc:
        return f'needs ROS 2 (rclpy, ament_index_python): {exc}'
    try:
        packages.get_package_prefix('pm5dyn_ros')
    except packages.PackageNotFoundError:
        return 'pm5dyn_ros is not installed in a sourced workspace'
    return None


MISSING = _missing()
requires_installed_package = pytest.mark.skipif(MISSING is not None, reason=MISSING or '')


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
