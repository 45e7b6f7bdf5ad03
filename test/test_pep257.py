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
"""Docstrings: ament_pep257 under ROS 2; pydocstyle with ament's convention elsewhere."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
# ament_pep257's "ament" convention: every pydocstyle check but these.
AMENT_IGNORES = 'D100,D101,D102,D103,D104,D105,D106,D107,D203,D212,D404'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257() -> None:
    """No pep257 docstring errors in the package and the tests."""
    try:
        from ament_pep257.main import main
    except ImportError:
        pytest.importorskip('pydocstyle')
        proc = subprocess.run(
            [sys.executable, '-m', 'pydocstyle', '--ignore', AMENT_IGNORES, 'pm5dyn_ros',
             'test', 'launch', 'benchmarks', 'tools', '.ci'],
            cwd=ROOT, capture_output=True, text=True)
        assert proc.returncode == 0, 'pydocstyle found:\n' + proc.stdout + proc.stderr
        return
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found code style errors / warnings'
