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
``pm5dyn-closedloop``: the closed-loop feedforward study on the simulated machine.

Simulates the paper's circle (load cases a, b, c) under joint PD alone, PD plus exact
inverse-dynamics feedforward, and PD plus feedforward from wrong models, and writes
``summary.json``, ``tracking.csv`` and ``tracking.png`` in ``--out`` (docs/twin.md).
Exit codes as the other offline tools (``pm5dyn_ros.offline.cli.common.ExitCode``): 0 OK,
2 usage, 5 output exists (no --force) or cannot be written, 11 a run faulted (the outputs
are written, its status is in summary.json, and no improvement figure is computed from it),
130 interrupted.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import List, Optional, Sequence, Tuple

from pm5dyn_ros.core import default_model
from pm5dyn_ros.offline.cli.common import ExitCode, run
from pm5dyn_ros.paper import DURATION, LOAD_CASES
from pm5dyn_ros.sim.closedloop import parse_model_error, run_study, StudyError, StudyOutputError
from pm5dyn_ros.sim.control import (
    ControlError, DEFAULT_BANDWIDTH_HZ, DEFAULT_DAMPING, default_gains, PDGains,
)
from pm5dyn_ros.sim.integrator import METHODS

PROG = 'pm5dyn-closedloop'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Simulate the paper's circle on the simulated machine under "
        'joint PD, PD + exact feedforward and PD + feedforward from wrong models; write '
        'summary.json, tracking.csv and tracking.png.')
    p.add_argument('--out', type=Path, default=Path('.'), metavar='DIR',
                   help='folder for the outputs (created; default: .)')
    p.add_argument('--cases', default=''.join(sorted(LOAD_CASES)),
                   help='which load cases, e.g. "ab" (default: all)')
    p.add_argument('--model-error', default='mass=0.8,1.2;com=0.01', metavar='SPEC',
                   help='wrong feedforward models: "mass=S[,S...]" scales every mass and '
                   'inertia (one model per S), "com=D" or "com=DX,DY,DZ" moves the platform '
                   'CoM (m, in {B}); parts joined by ";"; "none" for no wrong model '
                   '(default: %(default)s)')
    p.add_argument('--bandwidth', type=float, default=DEFAULT_BANDWIDTH_HZ, metavar='HZ',
                   help='PD bandwidth for the default gains (default: %(default)s Hz)')
    p.add_argument('--damping', type=float, default=DEFAULT_DAMPING,
                   help='PD damping ratio for the default gains (default: %(default)s)')
    p.add_argument('--kp', metavar='N/m', help='position gains: one value or 5 comma-'
                   'separated (default: from --bandwidth and the mass matrix)')
    p.add_argument('--kd', metavar='N*s/m', help='rate gains: one value or 5 comma-'
                   'separated (default: from --bandwidth, --damping and the mass matrix)')
    p.add_argument('--dt', type=float, default=1e-3, metavar='S',
                   help='integration and control step (default: %(default)s s)')
    p.add_argument('--duration', type=float, default=DURATION, metavar='S',
                   help='simulated time per run (default: pi s, one revolution)')
    p.add_argument('--method', choices=sorted(METHODS), default='rk4',
                   help='integrator (default: %(default)s)')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def _gain_list(text: Optional[str]) -> Optional[Tuple[float, ...]]:
    if text is None:
        return None
    values = tuple(float(v) for v in text.split(','))
    if len(values) == 1:
        values = values * 5
    if len(values) != 5 or not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ValueError('expected one or 5 finite values >= 0')
    return values


def main(argv: List[str]) -> int:
    """Parse ``argv``, run the study and print where the outputs are."""
    p = parser()
    args = p.parse_args(argv)
    try:
        spec = parse_model_error(args.model_error)
    except StudyError as exc:
        p.error(f'--model-error: {exc}')
    if not (args.dt > 0.0 and math.isfinite(args.dt)):
        p.error(f'--dt must be > 0 (got {args.dt})')
    if not (args.duration > 0.0 and math.isfinite(args.duration)):
        p.error(f'--duration must be > 0 (got {args.duration})')
    unknown = sorted(set(args.cases) - set(LOAD_CASES))
    if unknown or not args.cases:
        p.error(f'--cases: unknown load case(s) {"".join(unknown)!r}; choose from '
                + ', '.join(sorted(LOAD_CASES)))
    model = default_model()
    try:
        kp, kd = _gain_list(args.kp), _gain_list(args.kd)
    except ValueError as exc:
        p.error(f'--kp/--kd: {exc}')
    try:
        gains = default_gains(model, args.bandwidth, args.damping)
        gains = PDGains(kp or gains.kp, kd or gains.kd)
    except ControlError as exc:
        p.error(str(exc))

    def progress(text: str) -> None:
        if not args.quiet:
            sys.stderr.write(f'{PROG}: {text}\n')
            sys.stderr.flush()

    try:
        summary = run_study(args.out, args.cases, spec, gains, args.dt, args.duration,
                            args.bandwidth, model, args.method, args.force, progress)
    except StudyOutputError as exc:
        sys.stderr.write(f'{PROG}: error: {exc}\n')
        return ExitCode.OUTPUT
    except StudyError as exc:
        p.error(str(exc))
    timing = summary['timing']
    print(f'{len(summary["runs"])} runs, {timing["steps"]} steps in '  # type: ignore
          f'{timing["wall_time_s"]:.1f} s (real-time factor '  # type: ignore
          f'{timing["real_time_factor"]:.1f}), status {summary["status"]} -> '  # type: ignore
          + ', '.join(str(args.out / n) for n in ('summary.json', 'tracking.csv',
                                                  'tracking.png')))
    if summary['faulted_runs']:
        sys.stderr.write(f'{PROG}: error: faulted (the simulation diverged and stopped): '
                         + ', '.join(summary['faulted_runs'])  # type: ignore[arg-type]
                         + '; try a smaller --dt or other gains\n')
        return ExitCode.FAULT
    return ExitCode.OK


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
