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
"""``pm5dyn-trajectory``: write the paper's circular trajectory as an input bag."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import List, Optional, Sequence

from pm5dyn_ros.offline.bagio import Storage
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.cli.common import ExitCode, run
from pm5dyn_ros.offline.input_bag import (
    DEFAULT_START, MODES, TrajectoryOptions, write_trajectory_bag,
)
from pm5dyn_ros.offline.progress import Progress
from pm5dyn_ros.paper import DURATION, LOAD_CASES

PROG = 'pm5dyn-trajectory'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Write the paper's circular trajectory (X = 0.15 cos 2t, "
        "Y = 0.15 sin 2t, Z = 0.98 m) and a load case as the dynamics node's input topics "
        '(pose, twist, accel and wrench, or desired_trajectory and wrench) to a rosbag2 bag.')
    p.add_argument('out_bag', type=Path, metavar='OUT_BAG', help='bag folder to create')
    p.add_argument('--case', choices=sorted(LOAD_CASES), required=True,
                   help='load case: ' + '; '.join(f'{c.name} = {c.description}'
                                                  for c in LOAD_CASES.values()))
    p.add_argument('--rate', type=float, default=1000.0, help='sample rate in Hz (1000)')
    p.add_argument('--duration', type=float, default=DURATION,
                   help=f'duration in s (default {DURATION:.4f}: one revolution)')
    p.add_argument('--start', type=float, default=DEFAULT_START,
                   help=f'stamp of the first sample in s ({DEFAULT_START:g})')
    p.add_argument('--storage', choices=[s.value for s in Storage], default='mcap',
                   help='rosbag2 storage plugin (mcap)')
    p.add_argument('--base-frame', default=TrajectoryOptions.base_frame,
                   help='frame_id of pose, twist and accel (%(default)s)')
    p.add_argument('--platform-frame', default=TrajectoryOptions.platform_frame,
                   help='frame_id of the external wrench (%(default)s)')
    p.add_argument('--mode', choices=MODES, default='topics',
                   help='topics: desired_pose/twist/accel, one message each per sample; '
                   'trajectory: desired_trajectory (MultiDOFJointTrajectory) messages of '
                   '--chunk samples (default %(default)s)')
    p.add_argument('--chunk', type=int, default=1, metavar='N',
                   help='samples per desired_trajectory message with --mode trajectory (1)')
    p.add_argument('--topics', action='append', default=[], metavar='NAME:=/TOPIC',
                   help='bag topic for a node topic, e.g. desired_pose:=/robot/pose '
                   '(repeatable, or comma separated)')
    p.add_argument('--force', action='store_true', help='overwrite an existing OUT_BAG')
    return p


def main(argv: List[str]) -> int:
    """Parse ``argv`` and write the bag."""
    args = parser().parse_args(argv)
    options = TrajectoryOptions(case=args.case, rate=args.rate, duration=args.duration,
                                start=args.start, storage=Storage(args.storage),
                                base_frame=args.base_frame, platform_frame=args.platform_frame,
                                mode=args.mode, chunk=args.chunk)
    topics = BagTopics().remapped(args.topics)
    progress = Progress(sys.stderr, PROG)
    try:
        n = write_trajectory_bag(args.out_bag, options, topics, force=args.force,
                                 progress=progress.update)
    finally:
        progress.close()
    form = ('three topics' if args.mode == 'topics'
            else f'desired_trajectory, {args.chunk} per message')
    print(f'wrote {n} samples (load case {args.case}, {args.rate:g} Hz, {form}, '
          f'{options.storage.value}) to {args.out_bag}')
    return ExitCode.OK


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
