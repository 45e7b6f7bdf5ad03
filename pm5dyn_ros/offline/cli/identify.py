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
"""``pm5dyn-identify``: identify the inertial and friction parameters from recorded bags."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import List, Optional, Sequence

from pm5dyn_ros.core import default_model, model_from_yaml
from pm5dyn_ros.ident.joint_data import DifferentiationOptions, FILTERS
from pm5dyn_ros.ident.prediction import DEFAULT_PREDICTION_LIMIT
from pm5dyn_ros.ident.wls import DEFAULT_MAX_CONDITION
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.cli.common import add_pairing_options, ExitCode, pairing_config, run
from pm5dyn_ros.offline.ident_bag import DataOptions
from pm5dyn_ros.offline.identify import identify_bags, IdentifyOptions, SOURCES
from pm5dyn_ros.pipeline import PipelineConfig

PROG = 'pm5dyn-identify'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    d, f = PipelineConfig(), DifferentiationOptions()
    p = argparse.ArgumentParser(
        prog=PROG, description='Identify the base inertial parameters, friction and rotor '
        'inertia of the machine from recorded bags (platform motion and measured actuator '
        'forces), with standard deviations and a physically consistent estimate; write '
        'identified.yaml (a parameters file of the dynamics node), report.json and fit.png.')
    p.add_argument('bags', type=Path, nargs='+', metavar='BAG',
                   help='bag folders (or .mcap/.db3 files) to identify from')
    p.add_argument('--out', type=Path, required=True, metavar='DIR',
                   help='folder for identified.yaml, report.json and fit.png (created)')
    p.add_argument('--validate', type=Path, action='append', default=[], metavar='BAG',
                   help='also report the residuals on this bag, not used for the fit '
                   '(repeatable)')
    p.add_argument('--predict', type=Path, action='append', default=[], metavar='BAG',
                   help='a planned motion (desired_pose, desired_twist, desired_accel; no '
                   "joint states needed): report the estimate's predicted force error on it "
                   'and exit 9 (not excited) when it exceeds --prediction-limit '
                   '(repeatable)')
    p.add_argument('--prediction-limit', type=float, default=DEFAULT_PREDICTION_LIMIT,
                   metavar='SIGMAS', help='the largest predicted force error on a --predict '
                   'motion, RMS over the legs in noise sigmas (%(default)g)')
    p.add_argument('--params', type=Path, metavar='pm5dyn.yaml',
                   help='parameters file of the CAD model: geometry, and the prior of the '
                   'parameters the data cannot see (default: the embedded model)')
    p.add_argument('--from-joint-positions', action='store_true',
                   help='take the motion from the measured joint positions (forward '
                   'kinematics, then filtered differentiation) instead of desired_pose, '
                   'desired_twist and desired_accel')
    p.add_argument('--filter', choices=FILTERS, default=f.method,
                   help='differentiation with --from-joint-positions (%(default)s)')
    p.add_argument('--window', type=int, default=f.window, metavar='N',
                   help='savgol window in samples, odd (%(default)d)')
    p.add_argument('--polyorder', type=int, default=f.polyorder,
                   help='savgol polynomial degree (%(default)d)')
    p.add_argument('--cutoff', type=float, default=f.cutoff, metavar='HZ',
                   help='butterworth cut-off frequency in Hz (%(default)g)')
    p.add_argument('--order', type=int, default=f.order,
                   help='butterworth order, doubled by filtfilt (%(default)d)')
    p.add_argument('--joint-names', default=','.join(d.joint_names), metavar='N1,..,N5',
                   help='names of the five actuators in measured_joint_state, legs 1..5 '
                   '(%(default)s)')
    p.add_argument('--topics', action='append', default=[], metavar='NAME:=/TOPIC',
                   help='bag topic of a topic, e.g. measured_joint_state:=/joint_states '
                   '(repeatable, or comma separated)')
    add_pairing_options(p, 'the motion topics and the joint states')
    p.add_argument('--estimate', choices=SOURCES, default='consistent',
                   help='which estimate identified.yaml holds: the physically consistent '
                   'one, or WLS with the unseen parameters at CAD (%(default)s)')
    p.add_argument('--max-condition', type=float, default=DEFAULT_MAX_CONDITION,
                   metavar='K', help='a base parameter whose column is a combination of the '
                   'others within 1/K is "not excited" (%(default)g)')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    return p


def main(argv: List[str]) -> int:
    """Parse ``argv``, identify, print the report."""
    p = parser()
    args = p.parse_args(argv)
    names = tuple(n.strip() for n in args.joint_names.split(','))
    config = pairing_config(p, args, joint_names=names)
    differentiation = DifferentiationOptions(args.filter, args.window, args.polyorder,
                                             args.cutoff, args.order)
    try:
        differentiation.check()
    except ValueError as exc:
        p.error(str(exc))
    if not args.max_condition > 1.0:
        p.error(f'--max-condition {args.max_condition}: must be > 1')
    if not args.prediction_limit > 0.0:
        p.error(f'--prediction-limit {args.prediction_limit}: must be > 0')
    model = model_from_yaml(args.params) if args.params else default_model()
    options = IdentifyOptions(
        data=DataOptions(BagTopics().remapped(args.topics), config,
                         args.from_joint_positions, differentiation),
        source=args.estimate, max_condition=args.max_condition, force=args.force,
        prediction_limit=args.prediction_limit)

    def say(text: str) -> None:
        if not args.quiet:
            print(f'{PROG}: {text}', file=sys.stderr, flush=True)

    report = identify_bags(args.bags, model, args.out, options, args.validate, say,
                           args.predict)
    print(report.text())
    print('wrote ' + ', '.join(str(path) for path in report.files.values()))
    if report.failure is not None:
        raise report.failure
    return ExitCode.OK


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
