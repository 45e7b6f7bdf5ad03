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
Rewrite config/pm5dyn.yaml and the README's parameter tables from the parameter tables.

Usage: ``python3 tools/gen_params.py`` (``--check``: exit 1 when either is out of date).
"""

import argparse
from pathlib import Path
import sys

from pm5dyn_ros.pipeline.params_file import render_parameter_tables, render_params_file

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'pm5dyn.yaml'
README = ROOT / 'README.md'
BEGIN, END = '<!-- parameter tables: begin (tools/gen_params.py) -->', \
    '<!-- parameter tables: end -->'


def readme_with_tables(text: str) -> str:
    """Return the README text with the generated tables between the markers."""
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f'README.md has no {BEGIN} ... {END} block')
    return head + BEGIN + '\n' + render_parameter_tables() + END + tail


def main() -> int:
    """Write (or with --check compare) both files; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='only report stale files')
    args = parser.parse_args()
    wanted = {CONFIG: render_params_file(), README: readme_with_tables(README.read_text())}
    stale = [path for path, text in wanted.items() if path.read_text() != text]
    if args.check:
        for path in stale:
            print(f'{path.relative_to(ROOT)} is out of date: run tools/gen_params.py')
        return 1 if stale else 0
    for path in stale:
        path.write_text(wanted[path])
        print(f'wrote {path.relative_to(ROOT)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
