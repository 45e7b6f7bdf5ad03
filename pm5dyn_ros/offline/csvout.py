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
CSV of computed samples: deterministic text, one row per sample, units in the header.

Numbers are written with Python's shortest round-trip ``repr`` (exact, platform
independent) and stamps from their integer nanoseconds, so the same samples always give
byte-identical files.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import List, Optional, TextIO, Type

import numpy as np
from pm5dyn_ros.core import DynamicsResult


def _legs(prefix: str, unit: str) -> List[str]:
    return [f'{prefix}{k}_{unit}' for k in range(1, 6)]


#: Column names; the suffix is the unit (s, m, rad, m_per_s, N, Nm; cond is 1).
COLUMNS: List[str] = (['stamp_s', 't_s', 'X_m', 'Y_m', 'Z_m', 'alpha_rad', 'beta_rad',
                       'gamma_rad'] + _legs('l', 'm') + _legs('ld', 'm_per_s')
                      + _legs('f', 'N') + ['tau_c_Nm', 'cond'])


def format_stamp(ns: int) -> str:
    """Return integer nanoseconds as exact decimal seconds ('-' sign for negatives)."""
    sign = '-' if ns < 0 else ''
    sec, nsec = divmod(abs(int(ns)), 1_000_000_000)
    return f'{sign}{sec}.{nsec:09d}'


class CsvWriter:
    """
    Stream computed samples to a CSV file; use as a context manager.

    ``t_s`` is the time since ``origin_ns`` (the first sample written when not given).
    """

    def __init__(self, path: Path, origin_ns: Optional[int] = None) -> None:
        """Prepare to write ``path`` (created by ``with``)."""
        self.path = Path(path)
        self.origin_ns = origin_ns
        self.rows = 0
        self._file: Optional[TextIO] = None

    def __enter__(self) -> 'CsvWriter':
        """Create the file and write the header line."""
        self._file = self.path.open('w', encoding='ascii', newline='\n')
        self._file.write(','.join(COLUMNS) + '\n')
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Close the file (what was written stays)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def write(self, stamps_ns: np.ndarray, x: np.ndarray, res: DynamicsResult) -> None:
        """Append rows for samples with stamps (N,), task states x (N, 5) and results."""
        assert self._file is not None, 'CsvWriter used outside its with block'
        stamps = [int(s) for s in stamps_ns]
        if not stamps:
            return
        if self.origin_ns is None:
            self.origin_ns = stamps[0]
        values = np.column_stack([x, res.gamma, res.l, res.ld, res.f, res.tau_c, res.cond])
        lines = []
        for stamp, row in zip(stamps, values.tolist()):
            lines.append(','.join([format_stamp(stamp), format_stamp(stamp - self.origin_ns),
                                   *map(repr, row)]))
        self._file.write('\n'.join(lines) + '\n')
        self.rows += len(stamps)
