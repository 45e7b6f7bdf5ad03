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
CDR codec speed: each decoder and encoder against rosbags' deserialize_cdr / serialize_cdr.

Run from the repository root: ``python3 benchmarks/bench_codec.py [--batches 300]``.
Each figure is the cost of one call (one message): calls are timed in batches of about
50 us (``time.perf_counter_ns`` around a batch, divided by its calls), and p50 / p99 are
over the batches. Trajectories have one joint (the platform) and 1, 4 and 100 points;
"per point" is the p50 divided by the point count. The rosbags column times
``serialize_cdr`` of a message object built beforehand (building it is not counted) and
``deserialize_cdr`` of the same bytes (the objects are rosbags' own decoding of our
bytes, which the tests show equal to what it serializes to them); ratio = rosbags p50
/ ours p50.
"""

from __future__ import annotations

import argparse
import gc
from pathlib import Path
import sys
import time
from typing import Any, Callable, List, Optional, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pm5dyn_ros.codec import cdr  # noqa: E402

NS = 1_000_000_000


def timed(fn: Callable[[], Any], batches: int) -> Tuple[float, float]:
    """Return (p50, p99) of the per-call time of ``fn`` in microseconds."""
    fn()
    t0 = time.perf_counter_ns()
    inner = 0
    while time.perf_counter_ns() - t0 < 50_000:
        fn()
        inner += 1
    inner = max(inner, 1)
    per_call = np.empty(batches)
    gc.disable()
    try:
        for b in range(batches):
            t0 = time.perf_counter_ns()
            for _ in range(inner):
                fn()
            per_call[b] = (time.perf_counter_ns() - t0) / inner / 1e3
    finally:
        gc.enable()
    return float(np.percentile(per_call, 50)), float(np.percentile(per_call, 99))


class Table:
    """Rows of figures, printed as a table."""

    def __init__(self, batches: int) -> None:
        self.batches = batches
        self.rows: List[Tuple[str, str, int, float, float, Optional[float]]] = []

    def add(self, name: str, what: str, points: int, ours: Callable[[], Any],
            theirs: Optional[Callable[[], Any]]) -> None:
        """Time ``ours`` and (if given) rosbags' ``theirs``; add a row."""
        p50, p99 = timed(ours, self.batches)
        ref = timed(theirs, max(self.batches // 3, 20))[0] if theirs else None
        self.rows.append((name, what, points, p50, p99, ref))
        self.print_row(self.rows[-1])

    @staticmethod
    def header() -> None:
        """Print the column names."""
        print(f'{"message":34} {"op":6} {"points":>6} {"p50 us":>9} {"p99 us":>9} '
              f'{"us/point":>9} {"rosbags":>9} {"ratio":>6}')

    @staticmethod
    def print_row(row: Tuple[str, str, int, float, float, Optional[float]]) -> None:
        """Print one row."""
        name, what, points, p50, p99, ref = row
        per_point = f'{p50 / points:9.3f}' if points else f'{"":9}'
        rb = f'{ref:9.2f} {ref / p50:6.1f}' if ref else f'{"-":>9} {"-":>6}'
        print(f'{name:34} {what:6} {points or "":>6} {p50:9.3f} {p99:9.3f} {per_point} '
              f'{rb}', flush=True)


def main() -> None:
    """Build the messages, time every codec call and print the table."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--batches', type=int, default=300, help='timed batches per figure')
    args = p.parse_args()
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(0)
    joints = [f'leg_{i}' for i in range(1, 6)]
    base = 'base'
    stamp = 1_700_000_000 * NS + 123_456_789
    table = Table(args.batches)
    print(f'python {sys.version.split()[0]}, numpy {np.__version__}; p50/p99 over '
          f'{args.batches} batches of ~50 us')
    Table.header()

    # Stamped inputs.
    for kind, count, decode, encode, typename in (
            ('pose', 7, cdr.decode_pose_stamped, cdr.encode_pose_stamped, cdr.POSE_STAMPED),
            ('twist', 6, cdr.decode_twist_stamped, cdr.encode_twist_stamped,
             cdr.TWIST_STAMPED),
            ('accel', 6, cdr.decode_accel_stamped, cdr.encode_accel_stamped,
             cdr.ACCEL_STAMPED),
            ('wrench', 6, cdr.decode_wrench_stamped, cdr.encode_wrench_stamped,
             cdr.WRENCH_STAMPED)):
        values = rng.normal(size=count)
        raw = encode(stamp, base, values)
        msg = ts.deserialize_cdr(raw, typename)
        short = typename.split('/')[-1]
        table.add(short, 'decode', 0, lambda d=decode, r=raw: d(r),
                  lambda r=raw, t=typename: ts.deserialize_cdr(r, t))
        table.add(short, 'encode', 0, lambda e=encode, v=values: e(stamp, base, v),
                  lambda m=msg, t=typename: ts.serialize_cdr(m, t))

    # Per-sample outputs.
    enc = cdr.OutputEncoder(joints, base)
    f, lengths, rates = (rng.normal(size=5) for _ in range(3))
    tau, vec = float(rng.normal()), rng.normal(size=3)
    for name, ours, typename in (
            ('Float64MultiArray (forces)', lambda: enc.forces(f),
             'std_msgs/msg/Float64MultiArray'),
            ('JointState', lambda: enc.joint_state(stamp, lengths, rates, f),
             'sensor_msgs/msg/JointState'),
            ('Vector3Stamped (torque)', lambda: enc.constraint_torque(stamp, vec),
             'geometry_msgs/msg/Vector3Stamped'),
            ('Float64 (torque scalar)', lambda: enc.constraint_torque_scalar(tau),
             'std_msgs/msg/Float64')):
        msg = ts.deserialize_cdr(ours(), typename)
        table.add(name, 'encode', 0, ours, lambda m=msg, t=typename: ts.serialize_cdr(m, t))
    n = 1000
    arrays = [rng.normal(size=(n, 5)) for _ in range(3)]
    stamps = stamp + np.arange(n) * 1_000_000
    taus, vecs = rng.normal(size=n), rng.normal(size=(n, 3))
    batch = enc.encode_samples(stamps, *arrays, taus, vecs)
    msgs = [(ts.deserialize_cdr(raws[0], t), t) for raws, t in zip(batch, (
        'std_msgs/msg/Float64MultiArray', 'sensor_msgs/msg/JointState',
        'geometry_msgs/msg/Vector3Stamped', 'std_msgs/msg/Float64'))]
    p50, p99 = timed(lambda: enc.encode_samples(stamps, *arrays, taus, vecs), 30)
    ref = timed(lambda: [ts.serialize_cdr(m, t) for m, t in msgs], 100)[0]
    table.rows.append((f'encode_samples (4 msgs, N={n})', 'encode', 0, p50 / n, p99 / n,
                       ref))
    Table.print_row(table.rows[-1])

    # Trajectories.
    for points in (1, 4, 100):
        rows = rng.normal(size=(points, 19))
        tfs = np.arange(points, dtype=np.int64) * 1_000_000
        sec, nanosec = np.divmod(tfs, NS)
        raw = cdr.encode_multidof_trajectory(stamp, base, ['platform'], rows, sec, nanosec)
        msg = ts.deserialize_cdr(raw, cdr.MULTIDOF_TRAJECTORY)
        name = 'MultiDOFJointTrajectory'
        table.add(name, 'decode', points,
                  lambda r=raw: cdr.decode_multidof_trajectory(r, 'platform'),
                  lambda r=raw: ts.deserialize_cdr(r, cdr.MULTIDOF_TRAJECTORY))
        table.add(name, 'encode', points,
                  lambda r=rows, s=sec, ns=nanosec: cdr.encode_multidof_trajectory(
                      stamp, base, ['platform'], r, s, ns),
                  lambda m=msg: ts.serialize_cdr(m, cdr.MULTIDOF_TRAJECTORY))
        legs = [rng.normal(size=(points, 5)) for _ in range(4)]  # l, ld, ldd, f
        tau = rng.normal(size=points)
        jt = 'trajectory_msgs/msg/JointTrajectory'
        forces = ts.deserialize_cdr(enc.joint_trajectory(stamp, sec, nanosec, *legs), jt)
        torques = ts.deserialize_cdr(enc.constraint_trajectory(stamp, sec, nanosec, tau), jt)
        table.add('JointTrajectory (forces)', 'encode', points,
                  lambda s=sec, ns=nanosec, a=legs: enc.joint_trajectory(
                      stamp, s, ns, *a),
                  lambda m=forces: ts.serialize_cdr(m, jt))
        table.add('JointTrajectory (constraint)', 'encode', points,
                  lambda s=sec, ns=nanosec, t=tau: enc.constraint_trajectory(stamp, s, ns, t),
                  lambda m=torques: ts.serialize_cdr(m, jt))
        if points == 1:
            table.add('JointTrajectory (forces, 1-D args)', 'encode', 1,
                      lambda a=[x[0] for x in legs]: enc.joint_trajectory(
                          stamp, 0, 0, *a), None)
            table.add('JointTrajectory (constraint, float)', 'encode', 1,
                      lambda t=float(tau[0]): enc.constraint_trajectory(stamp, 0, 0, t), None)


if __name__ == '__main__':
    main()
