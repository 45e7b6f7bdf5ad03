# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""Helpers of the offline-tool tests: run a console module as a subprocess."""

from pathlib import Path
import subprocess
import sys
from typing import List

ROOT = Path(__file__).resolve().parents[1]


def run_module(module: str, *args: object) -> subprocess.CompletedProcess:
    """Run ``python3 -m pm5dyn_ros.<module> args`` from the repository root."""
    cmd: List[str] = [sys.executable, '-m', f'pm5dyn_ros.{module}', *map(str, args)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
