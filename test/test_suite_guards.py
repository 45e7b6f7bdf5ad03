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
Guards of the test suite itself: a missing optional dependency skips only its own tests.

Under launch_testing's pytest plugin (``colcon test``) a skip raised while a module is
imported (``pytest.importorskip`` or ``pytest.skip(allow_module_level=True)`` at module
level) ends the collection of the whole suite: ``collected 0 items / 1 skipped``. So no
test module may skip at import time; each uses a ``pytestmark = pytest.mark.skipif(...)``.
A module that cannot be imported for want of a required test dependency is one skipped test
that names it (``conftest.pytest_pycollect_makemodule``); the other modules still run.
"""

import ast
import os
from pathlib import Path
import re
import subprocess
import sys
from typing import Iterator, List

from conftest import REQUIRED
import pytest

TEST_DIR = Path(__file__).resolve().parent


def _module_level_calls(tree: ast.Module) -> Iterator[ast.Call]:
    """Yield the calls run when the module is imported (not those inside functions)."""
    todo: List[ast.AST] = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        if isinstance(node, ast.ClassDef):
            todo.extend(node.decorator_list + node.bases)  # not the methods' bodies
            continue
        if isinstance(node, ast.Call):
            yield node
        todo.extend(ast.iter_child_nodes(node))


def _is_import_time_skip(call: ast.Call) -> bool:
    name = getattr(call.func, 'attr', getattr(call.func, 'id', ''))
    if name == 'importorskip':
        return True
    return name == 'skip' and any(k.arg == 'allow_module_level' for k in call.keywords)


@pytest.mark.parametrize('path', sorted(TEST_DIR.glob('*.py')), ids=lambda p: p.name)
def test_no_module_skips_at_import_time(path: Path) -> None:
    tree = ast.parse(path.read_text(), str(path))
    bad = [call.lineno for call in _module_level_calls(tree) if _is_import_time_skip(call)]
    assert not bad, f'{path.name}: a skip at import time on line(s) {bad}; use pytestmark'


def test_the_guard_sees_an_import_time_skip() -> None:
    """The check above finds both forms, at top level and inside a top-level try."""
    src = ("import pytest\ntry:\n    m = pytest.importorskip('m')\nexcept Exception:\n    pass\n"
           "pytest.skip('x', allow_module_level=True)\n"
           "def f():\n    pytest.importorskip('n')\n")
    calls = [c for c in _module_level_calls(ast.parse(src)) if _is_import_time_skip(c)]
    assert sorted(c.lineno for c in calls) == [3, 6]


HIDE = """import importlib.abc, sys
class _Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == {name!r}:
            raise ModuleNotFoundError('No module named ' + repr(name), name=name)
sys.meta_path.insert(0, _Hide())
"""
#: A test module that imports each REQUIRED package at its top.
NEEDS = {'hypothesis': 'test_pairing.py', 'rosbags': 'test_cdr_codec.py',
         'scipy': 'test_kinematics.py'}


@pytest.mark.parametrize('name', REQUIRED)
def test_a_missing_requirement_skips_only_the_modules_that_need_it(name: str,
                                                                   tmp_path: Path) -> None:
    """With one required package hidden, its module is one skip naming it; others run."""
    (tmp_path / 'sitecustomize.py').write_text(HIDE.format(name=name))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    # hypothesis's own pytest plugin would be gone with it
    plugins = ['-p', 'no:hypothesispytest'] if name == 'hypothesis' else []
    r = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-rs', '-p', 'no:cacheprovider']
                       + plugins + [str(TEST_DIR / 'test_gaps.py'), str(TEST_DIR / NEEDS[name])],
                       capture_output=True, text=True, env=env, cwd=str(TEST_DIR.parent),
                       timeout=300)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert re.search(r'\b2[0-9] passed, 1 skipped\b', out), out  # test_gaps: 27 tests
    assert f'{NEEDS[name]} needs {name}: python3 -m pip install -r requirements-test.txt' \
        in out, out


def test_any_other_import_error_still_fails(tmp_path: Path) -> None:
    """A module importing a name that does not exist is an error, not a skip."""
    broken = tmp_path / 'test_broken.py'
    broken.write_text('from pm5dyn_ros.core import NoSuchName\n\n\ndef test_x():\n    pass\n')
    r = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                        '--rootdir', str(TEST_DIR.parent), '-c', '/dev/null',
                        '--confcutdir', str(tmp_path), str(broken)], capture_output=True,
                       text=True, cwd=str(TEST_DIR.parent), timeout=120)
    assert r.returncode == 2 and 'NoSuchName' in r.stdout + r.stderr, r.stdout + r.stderr
