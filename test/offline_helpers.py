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
"""Helpers of the offline-tool tests: run a console module, check its failure."""

from pathlib import Path
import subprocess
import sys
from typing import List

ROOT = Path(__file__).resolve().parents[1]


def run_module(tool: str, *args: object) -> subprocess.CompletedProcess:
    """Run ``python3 -m pm5dyn_ros.offline.cli.<tool> args`` from the repository root."""
    cmd: List[str] = [sys.executable, '-m', f'pm5dyn_ros.offline.cli.{tool}',
                      *map(str, args)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


def check(r: subprocess.CompletedProcess, code: int, *words: str) -> None:
    """Assert exit ``code``, no traceback, and every one of ``words`` on stderr."""
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stderr
    for w in words:
        assert w in r.stderr, (w, r.stderr)
