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
"""package.xml declares every import (and nothing unused), and setup.py installs the rest."""

import ast
import os
import re
import sys
from xml.etree import ElementTree

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
#: Python top-level module -> rosdep key. ``None``: not a rosdep key (installed with pip).
ROSDEP = {
    'rclpy': 'rclpy', 'rcl_interfaces': 'rcl_interfaces',
    'builtin_interfaces': 'builtin_interfaces', 'std_msgs': 'std_msgs',
    'geometry_msgs': 'geometry_msgs', 'sensor_msgs': 'sensor_msgs',
    'diagnostic_msgs': 'diagnostic_msgs', 'trajectory_msgs': 'trajectory_msgs',
    'rosgraph_msgs': 'rosgraph_msgs',
    'launch': 'launch', 'launch_ros': 'launch_ros', 'ament_index_python': 'ament_index_python',
    'launch_testing': 'launch_testing', 'launch_testing_ros': 'launch_testing_ros',
    'ament_copyright': 'ament_copyright', 'ament_flake8': 'ament_flake8',
    'ament_pep257': 'ament_pep257', 'numpy': 'python3-numpy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis', 'scipy': 'python3-scipy', 'pinocchio': 'pinocchio',
    'flake8': None, 'pydocstyle': None,  # fallbacks of the ament linters
    'mcap': None,  # pip only (requirements-test.txt); its tests skip without it
    'rosbags': 'python3-rosbags-pip',  # a pip key of rosdistro's python.yaml
    'cvxpy': 'python3-cvxpy-pip',  # the same (it brings the Clarabel solver)
}
LOCAL = {'pm5dyn_ros', 'reference_dynamics', 'conftest', 'offline_helpers', 'ros_processes',
         'rosbags_messages', 'ident_cases'}


def _imports(folder: str) -> set:
    """Return the non-stdlib top-level modules imported by the .py files of ``folder``."""
    found = set()
    for dirpath, _, names in os.walk(os.path.join(ROOT, folder)):
        for name in names:
            if not name.endswith('.py'):
                continue
            with open(os.path.join(dirpath, name)) as f:
                tree = ast.parse(f.read())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    found |= {a.name.split('.')[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    found.add(node.module.split('.')[0])
                elif (isinstance(node, ast.Call) and getattr(node.func, 'attr', '')
                      == 'importorskip' and node.args
                      and isinstance(node.args[0], ast.Constant)):
                    found.add(node.args[0].value.split('.')[0])
    stdlib = set(sys.stdlib_module_names)
    return {m for m in found if m not in stdlib and m not in LOCAL}


def _declared(tags: tuple) -> set:
    """Return the package.xml dependency keys of the given tags."""
    root = ElementTree.parse(os.path.join(ROOT, 'package.xml')).getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def test_every_runtime_import_is_an_exec_depend() -> None:
    """Imports of the package and launch files are exec_depends, and vice versa."""
    # MessageTypes.from_ros() imports the message packages by name (importlib).
    from pm5dyn_ros.codec.message_types import TYPE_PATHS as _TYPE_PATHS
    modules = (_imports('pm5dyn_ros') | _imports('launch')
               | {path.split('/')[0] for path in _TYPE_PATHS.values()})
    unknown = modules - set(ROSDEP)
    assert not unknown, f'map these imports to rosdep keys: {sorted(unknown)}'
    needed = {ROSDEP[m] for m in modules if ROSDEP[m]}
    declared = _declared(('exec_depend', 'depend'))
    assert needed - declared == set(), f'undeclared: {sorted(needed - declared)}'
    assert declared - needed == set(), f'declared but not imported: {sorted(declared - needed)}'


def test_every_test_import_is_declared() -> None:
    """Imports of the tests are test_depends (or runtime dependencies)."""
    modules = _imports('test')
    unknown = modules - set(ROSDEP)
    assert not unknown, f'map these imports to rosdep keys: {sorted(unknown)}'
    needed = {ROSDEP[m] for m in modules if ROSDEP[m]}
    declared = _declared(('exec_depend', 'depend', 'test_depend'))
    assert needed - declared == set(), f'undeclared: {sorted(needed - declared)}'
    unused = _declared(('test_depend',)) - needed
    assert not unused, f'test_depend not imported by any test: {sorted(unused)}'


def test_pip_only_dependencies_are_installed_by_setup_py() -> None:
    """What has no rosdep key is in setup.py's install_requires or the test requirements."""
    with open(os.path.join(ROOT, 'setup.py')) as f:
        setup_py = f.read()
    with open(os.path.join(ROOT, 'requirements-test.txt')) as f:
        test_reqs = f.read()
    assert re.search(r"'rosbags", setup_py) and re.search(r"'cvxpy", setup_py)
    for module in ('flake8', 'pydocstyle', 'hypothesis', 'scipy', 'pin', 'mcap', 'cvxpy'):
        assert module in test_reqs
