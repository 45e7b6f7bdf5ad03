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
``pm5dyn-paper``: the paper's three load cases end to end, as figures and CSVs.

For each case the circular trajectory is written to a bag (the node's input topics),
replayed through the same pairing and batch computation as ``pm5dyn-replay``, and drawn
like the paper's Fig. 3: ``paper_<case>.png`` and ``paper_<case>.csv`` in ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
from typing import List, Optional, Sequence

from pm5dyn_ros.core import default_model, model_from_yaml
from pm5dyn_ros.offline.bagio import prepare_output
from pm5dyn_ros.offline.cli.common import ExitCode, run
from pm5dyn_ros.offline.input_bag import TrajectoryOptions, write_trajectory_bag
from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs
from pm5dyn_ros.paper import LOAD_CASES

PROG = 'pm5dyn-paper'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Compute the paper's example (circular trajectory, load "
        'cases a, b, c) end to end and write paper_<case>.png and paper_<case>.csv.')
    p.add_argument('--out', type=Path, default=Path('.'), metavar='DIR',
                   help='folder for the figures and CSVs (created; default: .)')
    p.add_argument('--cases', default=''.join(sorted(LOAD_CASES)),
                   help='which load cases, e.g. "ab" (default: all)')
    p.add_argument('--rate', type=float, default=1000.0, help='sample rate in Hz (1000)')
    p.add_argument('--params', type=Path, metavar='pm5dyn.yaml',
                   help='ROS 2 parameters file of the model (default: the embedded model)')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    return p


def title(case: str) -> str:
    """Return the figure title of a load case."""
    return (f'Load case ({case}): {LOAD_CASES[case].description}. Circle X = 0.15 cos 2t, '
            'Y = 0.15 sin 2t, Z = 0.98 m')


def main(argv: List[str]) -> int:
    """Parse ``argv`` and write the figures."""
    p = parser()
    args = p.parse_args(argv)
    unknown = sorted(set(args.cases) - set(LOAD_CASES))
    if unknown or not args.cases:
        p.error(f'--cases: unknown load case(s) {"".join(unknown)!r}; choose from '
                + ', '.join(sorted(LOAD_CASES)))
    model = model_from_yaml(args.params) if args.params else default_model()
    cases = sorted(set(args.cases))
    outputs = {c: (args.out / f'paper_{c}.png', args.out / f'paper_{c}.csv') for c in cases}
    for png, csv in outputs.values():  # refuse before computing anything
        prepare_output(png, args.force)
        prepare_output(csv, args.force)
    args.out.mkdir(parents=True, exist_ok=True)
    options = ReplayOptions(model=model)
    with tempfile.TemporaryDirectory(prefix='pm5dyn-paper-') as tmp:
        for case in cases:
            bag = Path(tmp) / f'paper_{case}'
            write_trajectory_bag(bag, TrajectoryOptions(case=case, rate=args.rate),
                                 model=model)
            png, csv = outputs[case]
            summary = replay(bag, options, ReplayOutputs(csv=csv, plot=png, title=title(case)))
            peaks = ', '.join(f'{e.value:.1f}' for e in summary.force_peaks)
            print(f'case {case}: {summary.counts.computed} samples, peak f = [{peaks}] N, peak '
                  f'tau_c = {summary.tau_peak.value:.2f} N m -> {png}, {csv}')
    return ExitCode.OK


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
