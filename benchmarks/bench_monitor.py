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
Benchmark the monitor (docs/monitor.md §9): batch, one sample, and a bag end to end.

Prints the samples per second of ``observe`` on N joint states (FK, rates, the observer,
the TCP force, the detector; best of ``--repeat``), the p50 / p99 of one sample with the
state carried (the live node's path without rclpy), and the wall time of
``pm5dyn-monitor``'s work (``run_monitor``) on a bag of ``--bag-seconds`` at 1 kHz with
its outputs, split into reading and the rest.

    python3 benchmarks/bench_monitor.py [--samples 100000] [--repeat 3] [--bag-seconds 120]
"""

import argparse
import gc
from pathlib import Path
import tempfile
import time

import numpy as np
from pm5dyn_ros.core import default_model, kernel
from pm5dyn_ros.core.monitor_config import MonitorConfig
from pm5dyn_ros.core.observer import observe
from pm5dyn_ros.offline.bagio import BagWriter
from pm5dyn_ros.offline.monitor import MonitorOptions, read_joint_states, run_monitor
from pm5dyn_ros.paper import circle_trajectory
from pm5dyn_ros.sim import monitor_study as ms


def joint_states(seconds: float):
    """Return the study's perfect-tracking joint states over ``seconds`` (cutting, a crash)."""
    model = default_model()
    t = np.arange(int(seconds * 1000)) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    profile = ms.CuttingProfile(crash_time=0.9 * seconds)
    return model, ms.perfect_joint_states(model, t, x, xd, xdd, profile, 5.0)


def write_bag(path: Path, data) -> None:
    """Write the joint states as sensor_msgs/JointState with rosbags (the bag's reader)."""
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    names = [f'leg_{k}' for k in range(1, 6)]
    with BagWriter(path) as bag:
        bag.add_topic('/measured_joint_state', 'sensor_msgs/msg/JointState')
        for k, s in enumerate(data.stamps_ns.tolist()):
            sec, nsec = divmod(s, 1_000_000_000)
            msg = t['sensor_msgs/msg/JointState'](
                header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
                    sec=sec, nanosec=nsec), frame_id='base'),
                name=names, position=data.l[k], velocity=data.ld[k], effort=data.f[k])
            bag.write('/measured_joint_state', s, msg)


def main() -> None:
    """Run the benchmarks and print the figures."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--samples', type=int, default=100_000)
    p.add_argument('--repeat', type=int, default=3)
    p.add_argument('--single', type=int, default=2000)
    p.add_argument('--bag-seconds', type=float, default=120.0)
    args = p.parse_args()
    print(f'kernel: {kernel.backend()}')
    model, data = joint_states(args.samples / 1000.0)
    config = MonitorConfig(tcp=ms.STUDY_TCP)
    best = np.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        out, _ = observe(model, config, data.stamps_ns, data.l, data.ld, data.f)
        best = min(best, time.perf_counter() - t0)
    print(f'observe, N = {args.samples}: {best:.3f} s, {args.samples / best:,.0f} samples/s '
          f'({out.valid.sum()} valid, {len(out.collisions)} onset(s))')
    times = np.empty(args.single)
    state = None
    gc.disable()
    try:
        for k in range(args.single):
            t0 = time.perf_counter()
            _, state = observe(model, config, data.stamps_ns[k:k + 1], data.l[k], data.ld[k],
                               data.f[k], state)
            times[k] = time.perf_counter() - t0
    finally:
        gc.enable()
    print(f'one sample (state carried): p50 {np.median(times) * 1e6:.0f} us, p99 '
          f'{np.percentile(times, 99) * 1e6:.0f} us')
    if args.bag_seconds > 0:
        _, long = joint_states(args.bag_seconds)
        with tempfile.TemporaryDirectory() as tmp:
            bag = Path(tmp) / 'in.bag'
            write_bag(bag, long)
            t0 = time.perf_counter()
            read_joint_states(bag, MonitorOptions())
            read = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_monitor(bag, Path(tmp) / 'out', model, MonitorOptions(config=config))
            total = time.perf_counter() - t0
        n = long.stamps_ns.size
        print(f'run_monitor on a {args.bag_seconds:g} s bag ({n} joint states, CSV, JSON, '
              f'PNG, output bag): {total:.2f} s ({n / total:,.0f} samples/s; reading alone '
              f'{read:.2f} s)')


if __name__ == '__main__':
    main()
