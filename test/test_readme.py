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
    module = re.search(r'python3 -m (pm5dyn_ros[\w.]+)', main_cmd).group(1)
    assert os.path.exists(os.path.join(ROOT, *module.split('.')) + '.py')
    assert f'{module}:' in _read('setup.py'), 'not a console script'


def test_every_cli_option_is_in_the_readme_tables() -> None:
    """Each option of each command-line tool has a row in the README."""
    import argparse
    from pm5dyn_ros.offline.cli import closedloop, identify, monitor, paper, replay, trajectory
    readme = _read('README.md')
    rows = [line for line in readme.splitlines() if line.startswith('| `')]
    cells = ' '.join(line.split('|')[1] for line in rows)
    missing = []
    for mod in (paper, trajectory, replay, closedloop, identify, monitor):
        for action in mod.parser()._actions:
            if not isinstance(action, argparse._HelpAction):
                for opt in action.option_strings:
                    if opt not in cells:
                        missing.append(f'{mod.__name__} {opt}')
    assert not missing, f'not in the README tables: {missing}'


def test_library_example_runs() -> None:
    """The README's Python example runs and gives the paper's t = 0 forces (docs/model.md §12)."""
    code = re.findall(r'```python\n(.*?)\n```', _read('README.md'), flags=re.S)[0]
    scope: dict = {}
    exec(compile(code, 'README.md', 'exec'), scope)  # noqa: S102 - our own README
    assert abs(scope['res'].f[0] - 2391.7244) < 1e-4
    assert scope['batch'].f.shape == (10_000, 5) and scope['batch'].valid.all()
