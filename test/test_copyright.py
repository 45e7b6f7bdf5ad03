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
"""License headers: ament_copyright under ROS 2; a header check elsewhere."""

import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
#: The standard Apache-2.0 file header that ament_copyright recognises.
APACHE_LINES = (
    '# Copyright 2026 pm5dyn_ros contributors\n#\n',
    '# Licensed under the Apache License, Version 2.0 (the "License");\n',
    '# you may not use this file except in compliance with the License.\n',
    '#     http://www.apache.org/licenses/LICENSE-2.0\n',
    '# limitations under the License.\n',
)


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright() -> None:
    """Every Python file starts with the copyright line and the Apache-2.0 header."""
    try:
        from ament_copyright.main import main
    except ImportError:
        missing = []
        for folder in ('pm5dyn_ros', 'test', 'launch', 'benchmarks', 'tools', '.ci'):
            for dirpath, _, names in os.walk(os.path.join(ROOT, folder)):
                for name in names:
                    if name.endswith('.py'):
                        path = os.path.join(dirpath, name)
                        with open(path) as f:
                            head = f.read(800)
                        if not all(line in head for line in APACHE_LINES):
                            missing.append(os.path.relpath(path, ROOT))
        assert not missing, 'no copyright/license header in: ' + ', '.join(missing)
        return
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found errors'
