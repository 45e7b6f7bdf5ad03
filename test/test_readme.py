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
"""The README's two commands stay true: CI runs the README's test command."""

import os
import re

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')


def _read(name: str) -> str:
    with open(os.path.join(ROOT, name)) as f:
        return f.read()


def test_ci_runs_the_readme_test_command() -> None:
    """The test command in the README's first screen is the one .ci/run executes."""
    readme = _read('README.md')
    blocks = re.findall(r'```bash\n(.*?)\n```', readme, flags=re.S)
    assert len(blocks) >= 2
    test_cmd = blocks[1].strip()
    ci = _read('.ci/run')
    match = re.search(r"^TEST_CMD='(.*)'$", ci, flags=re.M)
    assert match, 'no TEST_CMD in .ci/run'
    assert match.group(1) == test_cmd
    assert 'bash -c "$TEST_CMD"' in ci


def test_main_job_command_names_an_existing_entry_point() -> None:
    """The main-job command runs a module that exists and is a console script."""
    readme = _read('README.md')
    main_cmd = re.findall(r'```bash\n(.*?)\n```', readme, flags=re.S)[0]
    module = re.search(r'python3 -m (pm5dyn_ros\.\w+)', main_cmd).group(1)
    assert os.path.exists(os.path.join(ROOT, *module.split('.')) + '.py')
    assert module.split('.')[-1] in _read('setup.py')
