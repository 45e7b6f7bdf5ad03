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
Benchmark pm5dyn-identify end to end on a 2-minute 1 kHz recording (600 000 equations).

Writes the recording (the node's three motion topics, the wrench and
measured_joint_state of a true machine 5-40 % off CAD, 5 N of noise, following 20
periods of an excitation), then runs the command on it as a user does, bag to
identified.yaml, and prints the wall time and the command's own step times
(report.json: regressor, WLS, consistent fit). The goal is 30 s on this machine.

    python3 benchmarks/bench_ident_speed.py [--minutes 2] [--rate 1000] [--keep DIR]
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from ident_cases import random_machine  # noqa: E402
import numpy as np  # noqa: E402
from pm5dyn_ros.core import default_model  # noqa: E402
from pm5dyn_ros.ident import design_excitation  # noqa: E402
from pm5dyn_ros.offline.input_bag import (  # noqa: E402
    MeasuredForces, TrajectoryOptions, write_trajectory_bag,
)


def main() -> None:
    """Write the recording, identify it, print the times."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=2.0)
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--keep', type=Path, help='folder for the bag and the outputs')
    args = parser.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp(prefix='bench_ident_speed_'))
    folder.mkdir(parents=True, exist_ok=True)
    bag = folder / 'recording'
    if not bag.exists():
        started = time.perf_counter()
        traj = design_excitation(default_model(), max_iterations=5)
        true = random_machine(np.random.default_rng(2026), drive=True)
        write_trajectory_bag(bag, TrajectoryOptions(rate=args.rate,
                                                    duration=60.0 * args.minutes),
                             motion=traj.sample, measured=MeasuredForces(true, 5.0, 1))
        print(f'wrote the recording in {time.perf_counter() - started:.0f} s')
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = folder / 'out'
    started = time.perf_counter()
    r = subprocess.run([sys.executable, '-m', 'pm5dyn_ros.offline.cli.identify', str(bag),
                        '--out', str(out), '--force'], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    wall = time.perf_counter() - started
    if r.returncode != 0:
        print(r.stdout[-2000:], r.stderr[-2000:])
        raise SystemExit(f'pm5dyn-identify exited {r.returncode}')
    report = json.loads((out / 'report.json').read_text())
    steps = ', '.join(f'{k} {v:.1f} s' for k, v in report['seconds'].items())
    print(f'{report["equations"]} equations: bag to identified.yaml in {wall:.1f} s '
          f'({steps}; the rest reading the bag, predicting and writing); load average '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')


if __name__ == '__main__':
    main()
