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
Code style: ament_flake8 under ROS 2; the same check with plain flake8 elsewhere.

The fallback runs flake8 with ament_flake8's configuration (setup.cfg holds a copy of it)
and the plugins ament_flake8 depends on (requirements-test.txt), so both give one verdict.
"""

import importlib.metadata
import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
#: The flake8 plugins ament_flake8 runs with (its package.xml dependencies).
AMENT_PLUGINS = ('flake8-blind-except', 'flake8-builtins', 'flake8-class-newline',
                 'flake8-comprehensions', 'flake8-deprecated', 'flake8-docstrings',
                 'flake8-import-order', 'flake8-quotes')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8() -> None:
    """No flake8 errors in the package, tests, launch files and benchmarks."""
    try:
        from ament_flake8.main import main_with_errors
    except ImportError:
        pytest.importorskip('flake8')
        proc = subprocess.run(
            [sys.executable, '-m', 'flake8', 'pm5dyn_ros', 'test', 'launch', 'benchmarks',
             'tools', '.ci', 'setup.py'], cwd=ROOT, capture_output=True, text=True)
        for plugin in AMENT_PLUGINS:  # without them the fallback would check less
            try:
                importlib.metadata.distribution(plugin)
            except importlib.metadata.PackageNotFoundError:
                pytest.fail(f'flake8 plugin {plugin} is missing (requirements-test.txt)')

        assert proc.returncode == 0, 'flake8 found:\n' + proc.stdout + proc.stderr
        return
    rc, errors = main_with_errors(argv=[])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
