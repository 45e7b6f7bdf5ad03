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
Replay speed: a 1 kHz paper-trajectory bag (default 10 minutes, 600 000 samples).

Run from the repository root: ``python3 benchmarks/bench_replay.py [--duration 600]``
(``--duration 120``: the 2-minute bag of issue #12). Writing the input bag is not timed.
Timed: rosbags alone iterating the bag's raw messages (the issue's yardstick), the
package's own ``BagReader`` iterating them (``mcap_read``), then the replay with an
output bag, and with an output bag plus CSV; each replay's time is also given as a
multiple of rosbags' iteration. Prints samples, seconds, microseconds per sample,
sizes and the peak resident memory.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import resource
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pm5dyn_ros.offline.bagio import BagReader, Storage  # noqa: E402
from pm5dyn_ros.offline.input_bag import TrajectoryOptions, write_trajectory_bag  # noqa: E402
from pm5dyn_ros.offline.replay import replay, ReplayOptions, ReplayOutputs  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402


def size_mb(path: Path) -> float:
    """Return the size of a file or folder in MB."""
    files = [path] if path.is_file() else list(path.rglob('*'))
    return sum(f.stat().st_size for f in files if f.is_file()) / 1e6


def main() -> None:
    """Write the bag, time the replays and print the figures."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--duration', type=float, default=600.0, help='bag length in s (600)')
    p.add_argument('--storage', choices=[s.value for s in Storage], default='mcap')
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix='pm5dyn-bench-') as tmp:
        bag = Path(tmp) / 'in'
        t0 = time.perf_counter()
        n = write_trajectory_bag(bag, TrajectoryOptions(case='b', rate=1000.0,
                                                        duration=args.duration,
                                                        storage=Storage(args.storage)))
        print(f'input bag: {n} samples, {args.storage}, {size_mb(bag):.1f} MB, written in '
              f'{time.perf_counter() - t0:.1f} s (not timed below)')
        t0 = time.perf_counter()
        with Reader(bag) as reader:
            count = sum(1 for _ in reader.messages(connections=reader.connections))
        floor = time.perf_counter() - t0
        print(f'rosbags iterating the raw messages: {count} messages in {floor:.2f} s', flush=True)
        t0 = time.perf_counter()
        with BagReader(bag) as ours:
            count = sum(1 for _ in ours.messages(ours.topics(), raw=True))
        dt = time.perf_counter() - t0
        print(f'BagReader iterating them (mcap_read): {count} messages in {dt:.2f} s = '
              f'{dt / floor:.2f}x rosbags', flush=True)
        runs = [('output bag', ReplayOutputs(bag=Path(tmp) / 'out1')),
                ('output bag + CSV', ReplayOutputs(bag=Path(tmp) / 'out2',
                                                   csv=Path(tmp) / 'out2.csv'))]
        for label, outputs in runs:
            t0 = time.perf_counter()
            summary = replay(bag, ReplayOptions(), outputs)
            dt = time.perf_counter() - t0
            extra = f', CSV {size_mb(outputs.csv):.1f} MB' if outputs.csv else ''
            print(f'replay ({label}): {summary.counts.computed} samples in {dt:.1f} s = '
                  f'{dt / summary.counts.computed * 1e6:.1f} us/sample = {dt / floor:.1f}x '
                  f"rosbags' iteration; output bag {size_mb(outputs.bag):.1f} MB{extra}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f'peak resident memory: {peak:.0f} MB')


if __name__ == '__main__':
    main()
