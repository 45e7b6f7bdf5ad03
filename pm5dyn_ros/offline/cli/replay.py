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
"""``pm5dyn-replay``: compute the feedforward of a recorded bag offline."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import List, Optional, Sequence

from pm5dyn_ros.offline.bagio import CorruptBagError, Storage
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.cli.common import (
    add_limit_options, add_pairing_options, limits_model, limits_verdict, pairing_config,
    run,
)
from pm5dyn_ros.offline.progress import Progress
from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs

PROG = 'pm5dyn-replay'
#: Suffix of the default output bag name (next to the input).
DEFAULT_SUFFIX = '_feedforward'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Read the dynamics node's input topics from a rosbag2 bag, "
        'pair them as the node does, compute the actuator forces and the UPU constraint '
        "torque, and write the node's output topics to a new bag (plus CSV and plot).")
    p.add_argument('in_bag', type=Path, metavar='IN_BAG',
                   help='input bag folder (or a .mcap/.db3 file)')
    p.add_argument('-o', '--output', type=Path, metavar='OUT_BAG',
                   help=f'output bag (default: IN_BAG{DEFAULT_SUFFIX})')
    p.add_argument('--no-bag', action='store_true', help='write no output bag')
    p.add_argument('--csv', type=Path, metavar='FILE', help='also write a CSV of the samples')
    p.add_argument('--plot', type=Path, metavar='FILE.png', help='also draw the forces and '
                   'tau_c against time (.png, .svg, .pdf or .jpg)')
    p.add_argument('--title', help='plot title (default: describes the external wrench)')
    p.add_argument('--rejections', type=Path, metavar='FILE.csv',
                   help='also write every rejected input (stamp, topic, code, field, value '
                   'and rule) to a CSV; the summary lists the first few')
    p.add_argument('--params', type=Path, metavar='pm5dyn.yaml',
                   help='ROS 2 parameters file of the model (default: the embedded model); '
                   'its model.limits are checked (exit code 12 when exceeded)')
    add_limit_options(p)
    p.add_argument('--topics', action='append', default=[], metavar='NAME:=/TOPIC',
                   help='bag topic of a node topic, e.g. desired_pose:=/robot/pose '
                   '(repeatable, or comma separated)')
    p.add_argument('--storage', choices=[s.value for s in Storage],
                   help='storage of the output bag (default: that of IN_BAG)')
    add_pairing_options(p, 'pose, twist and accel')
    p.add_argument('--strict-yaw', action='store_true',
                   help='reject samples whose yaw disagrees with the UPU constraint')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    return p


def main(argv: List[str]) -> int:
    """Parse ``argv``, replay the bag and print the summary."""
    p = parser()
    args = p.parse_args(argv)
    if args.no_bag and args.output is not None:
        p.error(f'-o/--output {args.output} and --no-bag contradict each other: drop one')
    config = pairing_config(p, args, strict_yaw=args.strict_yaw)
    model = limits_model(p, args.params, args.rms_window)
    options = ReplayOptions(model=model, topics=BagTopics().remapped(args.topics),
                            config=config)
    bag = None
    if not args.no_bag:
        bag = args.output or args.in_bag.with_name(args.in_bag.name + DEFAULT_SUFFIX)
    outputs = ReplayOutputs(bag=bag, csv=args.csv, plot=args.plot,
                            storage=Storage(args.storage) if args.storage else None,
                            title=args.title, rejections=args.rejections, force=args.force)
    progress = Progress(sys.stderr, PROG)
    try:
        summary = replay(args.in_bag, options, outputs, progress.update)
    except CorruptBagError as exc:
        progress.close()
        partial = getattr(exc, 'summary', None)
        if partial is not None:
            print(partial.text())
        raise
    progress.close()
    print(summary.text())
    written = [str(p) for p in (bag, args.csv, args.plot, args.rejections) if p is not None]
    if written:
        print('wrote ' + ', '.join(written))
    return limits_verdict(PROG, summary.limits, sys.stderr)


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
