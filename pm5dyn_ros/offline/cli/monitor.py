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
"""``pm5dyn-monitor``: the external force and collisions from a bag's joint states."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

from pm5dyn_ros.core import default_model, Model, model_from_yaml, ModelError, ParameterError
from pm5dyn_ros.core.monitor_config import (
    monitor_config, MONITOR_PARAMETERS, monitor_values, MonitorConfig,
)
from pm5dyn_ros.core.parameters import flatten_parameters, ros_parameters_section
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.cli.common import ExitCode, run
from pm5dyn_ros.offline.monitor import MonitorOptions, run_monitor
from pm5dyn_ros.offline.progress import Progress
import yaml

PROG = 'pm5dyn-monitor'
NODE = 'monitor_node'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    d = {name: spec.default for name, spec in MONITOR_PARAMETERS.items()}
    p = argparse.ArgumentParser(
        prog=PROG, description='Estimate the external force on the platform (the cutting '
        'force at the tool centre point) and detect collisions from the measured joint '
        'states of a bag, with the momentum observer of the model (docs/monitor.md); '
        'write wrench.csv, events.json, monitor.png and a bag of WrenchStamped.')
    p.add_argument('bag', type=Path, metavar='BAG', help='input bag folder (or .mcap/.db3)')
    p.add_argument('--out', type=Path, required=True, metavar='DIR',
                   help='folder for the outputs (created)')
    p.add_argument('--tcp', metavar='X,Y,Z', help='tool centre point in the platform frame, '
                   'm (default: tcp of the parameters file, else 0,0,0 = O_B)')
    p.add_argument('--collision-force', type=float, metavar='N',
                   help='TCP force magnitude of a collision onset (default '
                   f'{d["collision_force"]:g})')
    p.add_argument('--bandwidth', type=float, metavar='HZ',
                   help=f'observer bandwidth (default {d["bandwidth"]:g})')
    p.add_argument('--rearm-fraction', type=float, metavar='F',
                   help=f're-arm below this fraction of the threshold (default '
                   f'{d["rearm_fraction"]:g})')
    p.add_argument('--max-gap', type=float, metavar='S',
                   help=f'restart the observer after a longer gap (default {d["max_gap"]:g})')
    p.add_argument('--params', type=Path, metavar='pm5dyn.yaml',
                   help='ROS 2 parameters file: the model (model.*) and the parameters '
                   'of the monitor, from its monitor_node (or /**, else dynamics_node) entry; '
                   'an identified.yaml works (default: the embedded model)')
    p.add_argument('--joint-names', default=','.join(d['joint_names']), metavar='N1,..,N5',
                   help='the five actuators in measured_joint_state, legs 1..5 (%(default)s)')
    p.add_argument('--topics', action='append', default=[], metavar='NAME:=/TOPIC',
                   help='bag topic of a topic, e.g. measured_joint_state:=/joint_states')
    p.add_argument('--base-frame', default=d['base_frame'],
                   help='frame_id of the output wrenches (%(default)s)')
    p.add_argument('--no-bag', action='store_true', help='write no output bag')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def load_parameters(path: Optional[Path]) -> Tuple[Model, Dict[str, Any]]:
    """Return the model and the monitor parameters of a parameters file (or the defaults)."""
    if path is None:
        return default_model(), {}
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ModelError('file', str(path), f'cannot read parameters file: {exc}')
    for node in (NODE, 'dynamics_node'):
        try:
            section = flatten_parameters(ros_parameters_section(doc, node, str(path)))
        except ModelError:
            continue
        return model_from_yaml(path, node), {k: v for k, v in section.items()
                                             if k in MONITOR_PARAMETERS}
    raise ModelError('file', str(path), f'no "{NODE}:", "dynamics_node:" nor "/**" entry '
                     'with ros__parameters in the file')


def _tcp(p: argparse.ArgumentParser, text: str) -> Tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError:
        values = ()
    if len(values) != 3:
        p.error(f'--tcp {text!r}: expected three numbers X,Y,Z (m, platform frame)')
    return values


def config_of(p: argparse.ArgumentParser, args: argparse.Namespace,
              file_values: Dict[str, Any]) -> MonitorConfig:
    """
    Return the configuration: the file's monitor parameters, then the options.

    A bad value in the file raises (exit 6, as a bad model parameter); a bad option
    value is a usage error (exit 2).
    """
    monitor_values(file_values)
    values = dict(file_values)
    for name, option in (('collision_force', args.collision_force),
                         ('bandwidth', args.bandwidth), ('max_gap', args.max_gap),
                         ('rearm_fraction', args.rearm_fraction)):
        if option is not None:
            values[name] = option
    if args.tcp is not None:
        values['tcp'] = _tcp(p, args.tcp)
    try:
        return monitor_config(values)
    except ParameterError as exc:
        p.error(str(exc))
        raise  # not reached


def main(argv: List[str]) -> int:
    """Parse ``argv``, run the monitor, print the summary."""
    p = parser()
    args = p.parse_args(argv)
    names = tuple(n.strip() for n in args.joint_names.split(','))
    if len(names) != 5 or len(set(names)) != 5 or not all(names):
        p.error(f'--joint-names {args.joint_names!r}: expected five distinct names')
    model, file_values = load_parameters(args.params)
    config = config_of(p, args, file_values)
    options = MonitorOptions(config, names, BagTopics().remapped(args.topics),
                             args.base_frame, write_bag=not args.no_bag, force=args.force)
    bars: Dict[str, Progress] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if not args.quiet:
            bar = bars.setdefault(stage, Progress(sys.stderr, f'{PROG}: {stage}'))
            bar.update(done, total)
            if done >= total:
                bar.close()

    report = run_monitor(args.bag, args.out, model, options, progress)
    rejected = sum(report.rejections.values())
    print(f'{report.samples} joint states, {report.valid} estimates, {rejected} rejected '
          + (f'({", ".join(f"{k}: {v}" for k, v in sorted(report.rejections.items()))})'
             if rejected else '')
          + f'; TCP force condition number (median) {report.median_cond:.3g}')
    for event in report.collisions:
        print(f'collision at stamp {event["stamp"]} s: {event["force_N"]:.1f} N '
              f'(peak {event["peak_force_N"]:.1f} N)')
    if not report.collisions:
        print(f'no collision above {config.collision_force:g} N')
    print('wrote ' + ', '.join(str(path) for path in report.outputs))
    if report.error is not None:
        print(f'{PROG}: error: {report.error} (outputs hold what was read before)',
              file=sys.stderr)
        return ExitCode.CORRUPT
    return ExitCode.OK


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
