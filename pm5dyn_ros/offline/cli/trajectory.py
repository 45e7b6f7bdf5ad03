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
"""``pm5dyn-trajectory``: write the paper's circle, or an excitation, as an input bag."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import List, Optional, Sequence

from pm5dyn_ros.core import Model, model_from_yaml, WrenchFrame
from pm5dyn_ros.core.timescale import slowed
from pm5dyn_ros.ident.excitation import DEFAULT_HARMONICS, DEFAULT_PERIOD
from pm5dyn_ros.offline.bagio import Storage
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.cli.common import add_limit_options, limits_model, limits_verdict, run
from pm5dyn_ros.offline.input_bag import (
    DEFAULT_START, MeasuredForces, MODES, Motion, sample_stamps, TrajectoryOptions,
    write_trajectory_bag,
)
from pm5dyn_ros.offline.limits_report import check_trajectory, LimitsReport
from pm5dyn_ros.offline.progress import Progress
from pm5dyn_ros.paper import circle_trajectory, DURATION, LOAD_CASES, sample_times

PROG = 'pm5dyn-trajectory'


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Write the paper's circular trajectory (X = 0.15 cos 2t, "
        'Y = 0.15 sin 2t, Z = 0.98 m), or with --excitation an identification excitation, '
        "and a load case as the dynamics node's input topics (pose, twist, accel and "
        'wrench, or desired_trajectory and wrench) to a rosbag2 bag.')
    p.add_argument('out_bag', type=Path, metavar='OUT_BAG', help='bag folder to create')
    p.add_argument('--case', choices=sorted(LOAD_CASES),
                   help='load case: ' + '; '.join(f'{c.name} = {c.description}'
                                                  for c in LOAD_CASES.values())
                   + ' (required, but a with --excitation)')
    p.add_argument('--rate', type=float, default=1000.0, help='sample rate in Hz (1000)')
    p.add_argument('--duration', type=float,
                   help=f'duration in s (default {DURATION:.4f}: one revolution; with '
                   '--excitation one period)')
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
    p.add_argument('--excitation', action='store_true',
                   help='write a periodic multi-sine in X, Y, Z, alpha, beta that minimises the '
                   'condition number of the base regressor (for pm5dyn-identify) instead of '
                   'the circle; at rest at the start, inside the strokes')
    p.add_argument('--period', type=float, default=DEFAULT_PERIOD, metavar='S',
                   help='excitation period in s (%(default)g)')
    p.add_argument('--harmonics', type=int, default=DEFAULT_HARMONICS, metavar='H',
                   help='excitation harmonics (%(default)d)')
    p.add_argument('--seed', type=int, default=0,
                   help='seed of the excitation design and of the noise (%(default)d)')
    p.add_argument('--params', type=Path, metavar='pm5dyn.yaml',
                   help='parameters file of the model the trajectory is designed and '
                   'converted with (default: the embedded model); its model.limits are '
                   'checked on the trajectory (exit code 12 when exceeded)')
    p.add_argument('--time-scale', type=float, default=1.0, metavar='S',
                   help='slow the trajectory by S: x(t) -> x(t/S), e.g. the factor a limit '
                   'check reports (%(default)g; the default duration stretches with it)')
    add_limit_options(p)
    p.add_argument('--measured', type=Path, metavar='TRUE.yaml',
                   help='also write measured_joint_state: the lengths, rates and forces '
                   'this (true) model needs, as a machine that tracks perfectly would '
                   'record them')
    p.add_argument('--noise', type=float, default=0.0, metavar='N',
                   help='Gaussian noise on the measured forces, N per leg (%(default)g)')
    p.add_argument('--force', action='store_true', help='overwrite an existing OUT_BAG')
    return p


def main(argv: List[str]) -> int:
    """Parse ``argv`` and write the bag."""
    p = parser()
    args = p.parse_args(argv)
    if args.case is None and not args.excitation:
        p.error('the following arguments are required: --case (or give --excitation)')
    if args.noise and args.measured is None:
        p.error(f'--noise {args.noise:g} acts on the measured forces: give --measured '
                'TRUE.yaml too (or drop --noise)')
    if not (args.time_scale > 0.0 and args.time_scale < float('inf')):
        p.error(f'--time-scale {args.time_scale!r}: must be a finite factor > 0')
    case = args.case or 'a'
    model = limits_model(p, args.params, args.rms_window)
    motion: Motion = circle_trajectory
    duration = DURATION * args.time_scale if args.duration is None else args.duration
    if args.excitation:
        from pm5dyn_ros.ident import design_excitation
        print(f'designing the excitation (period {args.period:g} s, {args.harmonics} '
              f'harmonics, seed {args.seed}) ...', file=sys.stderr)
        bar = Progress(sys.stderr, f'{PROG}: design iterations')
        try:
            design = design_excitation(model, period=args.period, harmonics=args.harmonics,
                                       seed=args.seed, progress=bar.update)
        except ValueError as exc:
            p.error(str(exc))
        finally:
            bar.close()
        motion = design.sample
        duration = (design.period * args.time_scale if args.duration is None
                    else args.duration)
        lim = design.limits
        print(f'excitation: base regressor condition number {design.condition_number:.4g}; '
              f'stroke margin '
              f'{lim.stroke_margin * 1e3:.1f} mm, largest Jacobian condition '
              f'{lim.jacobian_condition:.4g}, leg speed {lim.leg_speed:.3g} m/s, leg '
              f'acceleration {lim.leg_acceleration:.3g} m/s^2')
    if args.time_scale != 1.0:
        motion = slowed(motion, args.time_scale)
    measured = None
    if args.measured is not None:
        measured = MeasuredForces(model_from_yaml(args.measured), args.noise, args.seed)
    options = TrajectoryOptions(case=case, rate=args.rate, duration=duration,
                                start=args.start, storage=Storage(args.storage),
                                base_frame=args.base_frame, platform_frame=args.platform_frame,
                                mode=args.mode, chunk=args.chunk)
    topics = BagTopics().remapped(args.topics)
    progress = Progress(sys.stderr, PROG)
    try:
        n = write_trajectory_bag(args.out_bag, options, topics, model, force=args.force,
                                 progress=progress.update, motion=motion, measured=measured)
    finally:
        progress.close()
    form = ('three topics' if args.mode == 'topics'
            else f'desired_trajectory, {args.chunk} per message')
    what = 'excitation' if args.excitation else 'circle'
    extra = '' if measured is None else f', measured_joint_state (noise {args.noise:g} N)'
    print(f'wrote {n} samples ({what}, load case {case}, {args.rate:g} Hz, {form}{extra}, '
          f'{options.storage.value}) to {args.out_bag}')
    report = check_limits(model, options, motion) if model.limits.active else None
    if report is not None:
        print(report.text())
    return limits_verdict(PROG, report, sys.stderr)


def check_limits(model: Model, options: TrajectoryOptions, motion: Motion) -> LimitsReport:
    """Return the drive limits' report on the samples the bag holds (stamps, load)."""
    times = sample_times(options.rate, options.duration)
    stamps = sample_stamps(options, times)
    load = LOAD_CASES[options.case]
    return check_trajectory(model, stamps, *motion(times), load.force, load.moment,
                            WrenchFrame.PLATFORM)


def entry(argv: Optional[Sequence[str]] = None) -> int:
    """Console-script entry point."""
    return run(PROG, main, argv)


if __name__ == '__main__':
    sys.exit(entry())
