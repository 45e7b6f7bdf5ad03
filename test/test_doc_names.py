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
Every Python name the docs cite exists in the package, so the docs cannot drift again.

The README and docs/*.md cite code as `` `pm5dyn_ros.x.y` ``, `` `module.Name` ``,
`` `Class.member` `` and `` `Name` ``. Each cited name is looked up in an index of the
package's sources built with ``ast`` (no import, so the rclpy nodes count too): modules,
their top-level names and the members of their classes. A dotted name whose first part is
data, not code (a message field such as ``header.frame_id``, a parameter such as
``model.platform.mass`` or ``platform.m``, a report key), or an outside module (numpy,
rclpy, rosbags, ...) is left alone; an undotted one is checked when it looks like code
(``CamelCase`` that is no ROS message type, ``UPPER_CASE``, ``_private`` or ``call()``).
"""

import ast
import builtins
from pathlib import Path
import re
from typing import Dict, Iterator, List, Set, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'pm5dyn_ros'
DOCS = [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))
#: First parts of dotted names that are outside code, not ours to check.
EXTERNAL = {'np', 'numpy', 'scipy', 'rclpy', 'rosbags', 'mcap', 'pin', 'pinocchio', 'yaml',
            'launch', 'launch_ros', 'launch_testing', 'matplotlib', 'pytest', 'hypothesis',
            'std_msgs', 'geometry_msgs', 'sensor_msgs', 'trajectory_msgs', 'diagnostic_msgs',
            'builtin_interfaces', 'rosgraph_msgs', 'ros2', 'colcon', 'sys', 'os', 'math',
            'typing', 'enum', 'dataclasses', 'argparse', 'subprocess', 'json', 'csv',
            'ndarray', 'McapWriter', 'Reader', 'Writer'}
#: First parts of dotted names that are data: message fields, report keys.
DATA = {'header', 'pose', 'twist', 'accel', 'wrench', 'points', 'transforms', 'velocities',
        'accelerations', 'position', 'orientation', 'linear', 'angular', 'force', 'torque',
        'effort', 'data', 'stamp', 'layout', 'fit', 'validation', 'settings', 'timing',
        'runs', 'summary', 'status', 'diagnostics', 'messages_missing', 'messages_lost',
        'rejected', 'wrench_rejected', 'improvement_over_pd', 'base', 'consistent', 'wls'}
TOKEN = re.compile(r'`([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)(\(\))?`')
FILE_SUFFIX = re.compile(r'\.(py|yaml|yml|md|png|jpg|csv|json|c|h|bag|mcap|db3|txt|xml|cfg|'
                         r'so|rst|launch|toml)$')


class Index:
    """Modules (dotted and by last part), their top-level names, their classes' members."""

    def __init__(self) -> None:
        self.modules: Dict[str, Set[str]] = {}
        self.classes: Dict[str, Set[str]] = {}
        for path in sorted(PACKAGE.rglob('*.py')):
            rel = path.relative_to(ROOT).with_suffix('')
            parts = list(rel.parts[:-1] if rel.name == '__init__' else rel.parts)
            names: Set[str] = set()
            for node in ast.parse(path.read_text()).body:
                names |= _defined(node)
                if isinstance(node, ast.ClassDef):
                    members = self.classes.setdefault(node.name, set())
                    for item in node.body:
                        members |= _defined(item)
                    members |= {b.id for b in node.bases if isinstance(b, ast.Name)}
            self.modules['.'.join(parts)] = names
        for path in sorted(PACKAGE.rglob('*.c')):  # extension modules: their Python names
            source = path.read_text()
            methods = set(re.findall(r'\{"(\w+)",', source))
            self.modules['.'.join(path.relative_to(ROOT).with_suffix('').parts)] = methods
            for type_name in re.findall(r'\.tp_name = "[\w.]*\.(\w+)"', source):
                self.classes.setdefault(type_name, set()).update(methods)
        self.by_last: Dict[str, List[str]] = {}
        for dotted in self.modules:
            self.by_last.setdefault(dotted.rsplit('.', 1)[-1], []).append(dotted)
        self.top_level = set().union(*self.modules.values())
        self.all_members = set().union(*self.classes.values())

    def member(self, owner: str, name: str) -> bool:
        """Whether class ``owner`` (or a base class of the package's) has ``name``."""
        seen: Set[str] = set()
        todo = [owner]
        while todo:
            cls = todo.pop()
            if cls in seen or cls not in self.classes:
                continue
            seen.add(cls)
            if name in self.classes[cls]:
                return True
            todo.extend(self.classes[cls])  # base names are kept among the members
        return False

    def resolves(self, dotted: str) -> bool:
        """Whether a dotted name names a module, a module's name or a class member."""
        parts = dotted.split('.')
        starts = ([dotted_mod for dotted_mod in self.modules if dotted_mod == 'pm5dyn_ros']
                  if parts[0] == 'pm5dyn_ros' else self.by_last.get(parts[0], []))
        for start in starts:
            if self._walk(start, parts[1:]):
                return True
        if parts[0] in self.classes:
            return self.member(parts[0], parts[1])
        return False

    def _walk(self, module: str, rest: List[str]) -> bool:
        while rest and f'{module}.{rest[0]}' in self.modules:
            module = f'{module}.{rest[0]}'
            rest = rest[1:]
        if not rest:
            return True
        if rest[0] not in self.modules[module]:
            return False
        return len(rest) == 1 or self.member(rest[0], rest[1])


def _defined(node: ast.AST) -> Set[str]:
    """Return the names a statement defines (def, class, assignment, import)."""
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return {node.name}
    if isinstance(node, ast.Assign):
        return {t.id for target in node.targets for t in ast.walk(target)
                if isinstance(t, ast.Name)}
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return {node.target.id}
    if isinstance(node, (ast.Import, ast.ImportFrom)):
        return {(a.asname or a.name).split('.')[0] for a in node.names}
    if isinstance(node, (ast.If, ast.Try)):
        return set().union(set(), *(_defined(n) for n in ast.walk(node) if n is not node
                                    and isinstance(n, ast.stmt)))
    return set()


def _message_types() -> Set[str]:
    """Return the ROS message type names the package uses (TYPE_PATHS of message_types)."""
    source = (PACKAGE / 'codec' / 'message_types.py').read_text()
    return set(re.findall(r"'(\w+)': '\w+/msg/\w+'", source)) | set(
        re.findall(r'/msg/(\w+)', source))


def _data_names() -> Set[str]:
    """Return the first parts of parameter names, and the commands' metavars."""
    from pm5dyn_ros.ident.regressor import PARAMETER_NAMES
    metavars = set(re.findall(r"metavar='(\w+)'", ''.join(
        p.read_text() for p in (PACKAGE / 'offline' / 'cli').glob('*.py'))))
    environment = set(re.findall(r"environ(?:\.get)?\(?\[?'(\w+)'", ''.join(
        p.read_text() for p in PACKAGE.rglob('*.py'))))
    return {name.split('.')[0] for name in PARAMETER_NAMES} | metavars | environment


def _looks_like_code(name: str, call: bool, ros_types: Set[str]) -> bool:
    if call or name.startswith('_'):
        return True
    if name in ros_types or hasattr(builtins, name):
        return False
    camel = re.fullmatch(r'[A-Z][a-z0-9]+(?:[A-Z][a-z0-9]*)+', name) is not None
    upper = re.fullmatch(r'[A-Z]{2,}[A-Z0-9]*(?:_[A-Z0-9]+)+', name) is not None
    return camel or upper


def citations() -> Iterator[Tuple[str, int, str, bool]]:
    """Yield (doc, line, name, called) for each cited name."""
    for doc in DOCS:
        for number, line in enumerate(doc.read_text().splitlines(), 1):
            for name, call in TOKEN.findall(line):
                if not FILE_SUFFIX.search(name):
                    yield doc.name, number, name, bool(call)


INDEX = Index()
ROS_TYPES = _message_types()
SKIP = EXTERNAL | DATA | _data_names() | {'model', 'node'}


def unresolved() -> List[str]:
    """Return 'doc:line: name' for every cited Python name that the package lacks."""
    bad = []
    for doc, number, name, call in citations():
        parts = name.split('.')
        if len(parts) > 1:
            if parts[0] in SKIP or INDEX.resolves(name):
                continue
        elif not _looks_like_code(name, call, ROS_TYPES) or name in SKIP \
                or name in INDEX.top_level or name in INDEX.classes \
                or name in INDEX.by_last or name in INDEX.all_members:
            continue
        bad.append(f'{doc}:{number}: {name}{"()" if call else ""}')
    return bad


def test_every_cited_python_name_exists() -> None:
    bad = unresolved()
    assert not bad, 'the docs cite names the package lacks:\n' + '\n'.join(bad)


@pytest.mark.parametrize('name,exists', [
    ('pm5dyn_ros.core.default_model', True), ('core.MODEL_PARAMETERS', True),
    ('cdr.OutputEncoder', True), ('DynamicsEngine.process_samples', True),
    ('Model.kernel_parameters', True), ('pm5dyn_ros.core.PARAMETERS', False),
    ('messages.OutputBuilder', False), ('DynamicsProcessor.process_samples', False),
    ('WrenchTracker.lookup_many', False), ('pm5dyn_ros.cli.ExitCode', False)])
def test_the_index_tells_present_from_removed(name: str, exists: bool) -> None:
    """The guard can fail: names removed from the code are not found."""
    assert INDEX.resolves(name) is exists
