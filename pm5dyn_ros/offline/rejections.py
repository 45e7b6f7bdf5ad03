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
Every input the replay rejected, with its stamp, topic, rule and the node's own text.

The replay prints the first few (``Rejections.first``) under its summary and, with
``--rejections FILE``, streams them all to a CSV: ``stamp_s`` (the sample's or point's
header stamp; empty when the message could not be decoded), ``bag_time_s`` (when the bag
received it), ``topic``, ``code`` (the rejection code, as counted in the summary) and
``message`` (field, value and rule: the text the node logs).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import List, Optional, TextIO, Type

from pm5dyn_ros.offline.csvout import format_stamp

#: CSV columns.
COLUMNS = ('stamp_s', 'bag_time_s', 'topic', 'code', 'message')
#: How many rejections are kept for the summary's listing.
FIRST = 5


@dataclass(frozen=True)
class RejectedInput:
    """One rejected input: stamps (ns; None: not decoded), topic, code, text."""

    stamp_ns: Optional[int]
    bag_time_ns: int
    topic: str
    code: str
    message: str

    def line(self) -> str:
        """Return the one-line form printed under the summary."""
        stamp = 'stamp ?' if self.stamp_ns is None else f'stamp {format_stamp(self.stamp_ns)} s'
        return f'{stamp} ({self.topic}): {self.code}: {self.message}'


class Rejections:
    """
    Collect the replay's rejections; use as a context manager when writing ``path``.

    Keeps the first ``FIRST`` for printing and the total count; with a ``path`` every one
    is written. ``add`` holds them until ``flush``, which puts them in bag-time order
    (the replay computes samples in batches, while wrenches are judged as they come) and
    writes them: the replay flushes after every batch, so memory stays bounded.
    """

    def __init__(self, path: Optional[Path] = None) -> None:
        """Prepare to collect (and, with ``path``, to write) the rejections."""
        self.path = path
        self.count = 0
        self.first: List[RejectedInput] = []
        self._held: List[RejectedInput] = []
        self._file: Optional[TextIO] = None
        self._writer: Optional[object] = None

    def __enter__(self) -> 'Rejections':
        """Create the CSV file (if any) and write its header."""
        if self.path is not None:
            self._file = self.path.open('w', encoding='utf-8', newline='')
            self._writer = csv.writer(self._file, lineterminator='\n')
            self._writer.writerow(COLUMNS)  # type: ignore[attr-defined]
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Write what is held, close the file (what was written stays)."""
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None

    def add(self, stamp_ns: Optional[int], bag_time_ns: int, topic: str, code: str,
            message: str) -> None:
        """Take one rejected sample, point, wrench or undecodable message."""
        self.count += 1
        self._held.append(RejectedInput(stamp_ns, bag_time_ns, topic, code, message))

    def flush(self) -> None:
        """Keep and write what is held, in bag-time order."""
        if not self._held:
            return
        held = sorted(self._held, key=lambda r: r.bag_time_ns)  # stable
        self._held.clear()
        self.first.extend(held[:FIRST - len(self.first)])
        if self._writer is not None:
            self._writer.writerows(  # type: ignore[attr-defined]
                ('' if r.stamp_ns is None else format_stamp(r.stamp_ns),
                 format_stamp(r.bag_time_ns), r.topic, r.code, r.message) for r in held)

    def text(self) -> str:
        """Return the listing printed under the summary ('' when nothing was rejected)."""
        self.flush()
        if not self.count:
            return ''
        shown = len(self.first)
        head = (f'rejected inputs: {self.count}' + (f', the first {shown}:' if shown < self.count
                                                    else ':'))
        lines = [head] + [f'  {r.line()}' for r in self.first]
        if shown < self.count:
            lines.append('  (all of them: --rejections FILE)' if self.path is None
                         else f'  (all of them in {self.path})')
        return '\n'.join(lines)
