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
"""Per-sample cost of the node's path without rclpy: input messages -> output messages.

Feeds the paper's circle (load case b, wrench on its own topic) as rosbags Jazzy
messages through ``DynamicsProcessor`` -- conversion and validation of the three motion
messages and the wrench, stamp pairing, projection, yaw check, inverse dynamics, output
messages -- and prints p50/p99/max per sample, plus the core's ``inverse_dynamics`` alone
for comparison. Then the desired_trajectory input: one-point MultiDOFJointTrajectory
messages in -> JointTrajectory + constraint-torque trajectory out (p50/p99 per message,
goal <= 100 us p99), and 100-point chunks (one batch call; us per point, goal <= 3),
beside the core's ``inverse_dynamics_batch`` alone on the same 100 points; the
difference of the p50s estimates the part outside the core (conversion, validation,
projection, rules, output messages).
Run: ``python3 benchmarks/bench_pipeline.py [samples]``. Not a test.
"""

import sys
import time

import numpy as np

from pm5dyn_ros import paper
from pm5dyn_ros.core import default_model, inverse_dynamics, inverse_dynamics_batch, Model
from pm5dyn_ros.messages import (
    MessageTypes, task_messages, task_trajectory_message, wrench_message,
)
from pm5dyn_ros.pipeline import DynamicsProcessor, PipelineConfig

GOAL_P99_US = 150.0
GOAL_POINT_P99_US = 100.0
GOAL_CHUNK_US_PER_POINT = 3.0
CHUNK = 100


def _percentiles(ns: np.ndarray) -> str:
    us = ns / 1e3
    p50, p99 = np.percentile(us, (50, 99))
    return f'p50 {p50:7.1f} us   p99 {p99:7.1f} us   max {us.max():8.1f} us'


def main(n: int = 5000) -> float:
    """Run the benchmark over ``n`` samples; print and return the pipeline's p99 (us)."""
    types = MessageTypes.from_rosbags()
    model = default_model()
    times = np.arange(n) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    load = paper.LOAD_CASES['b']
    inputs = []
    for i, t in enumerate(times):
        stamp = int(round(t * 1e9))
        inputs.append((wrench_message(types, stamp, 'platform', load.force, load.moment),)
                      + task_messages(types, model, stamp, 'base', x[i], xd[i], xdd[i]))
    for trajectory in (False, True):
        proc = DynamicsProcessor(model, PipelineConfig(publish_joint_trajectory=trajectory),
                                 types)
        cost = np.empty(n, dtype=np.int64)
        for i, (wrench, pose, twist, accel) in enumerate(inputs):
            start = time.perf_counter_ns()
            proc.add_wrench(wrench)
            proc.add_pose(pose)
            proc.add_twist(twist)
            out = proc.add_accel(accel)
            cost[i] = time.perf_counter_ns() - start
            assert out is not None and out.outputs is not None, out
        label = 'messages -> outputs' + (' + joint_trajectory' if trajectory else '')
        print(f'{label:42s} {_percentiles(cost[100:])}')
        if not trajectory:
            p99 = float(np.percentile(cost[100:], 99)) / 1e3
    core = np.empty(n, dtype=np.int64)
    for i in range(n):
        start = time.perf_counter_ns()
        inverse_dynamics(model, x[i], xd[i], xdd[i], load.force, load.moment)
        core[i] = time.perf_counter_ns() - start
    print(f'{"core inverse_dynamics alone":42s} {_percentiles(core[100:])}')
    verdict = 'meets' if p99 <= GOAL_P99_US else 'misses'
    print(f'pipeline p99 {p99:.1f} us {verdict} the {GOAL_P99_US:g} us goal')
    bench_trajectory(types, model, n)
    return p99


def bench_trajectory(types: MessageTypes, model: Model, n: int) -> None:
    """Time the desired_trajectory input: one-point messages and 100-point chunks."""
    load = paper.LOAD_CASES['b']
    times = np.arange(n) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    stamps = np.round(times * 1e9).astype(np.int64)
    points = [task_trajectory_message(types, model, int(stamps[i]), 'base', 'platform', [0],
                                      x[i:i + 1], xd[i:i + 1], xdd[i:i + 1])
              for i in range(n)]
    proc = DynamicsProcessor(model, PipelineConfig(), types)
    proc.add_wrench(wrench_message(types, 0, 'platform', load.force, load.moment))
    cost = np.empty(n, dtype=np.int64)
    for i, msg in enumerate(points):
        if i % 50 == 0:  # keep the wrench fresh, as a live wrench stream would
            proc.add_wrench(wrench_message(types, int(stamps[i]), 'platform', load.force,
                                           load.moment))
        start = time.perf_counter_ns()
        out = proc.add_trajectory(msg)
        cost[i] = time.perf_counter_ns() - start
        assert out.outputs is not None, out.rejections
    p99 = float(np.percentile(cost[100:], 99)) / 1e3
    print(f'{"one-point trajectory -> outputs":42s} {_percentiles(cost[100:])}')
    core = np.empty(n, dtype=np.int64)
    for i in range(n):
        start = time.perf_counter_ns()
        inverse_dynamics(model, x[i], xd[i], xdd[i], load.force, load.moment)
        core[i] = time.perf_counter_ns() - start
    outside = (np.percentile(cost[100:], 50) - np.percentile(core[100:], 50)) / 1e3
    print(f'{"  outside the core (p50 difference)":42s} p50 {outside:7.1f} us')
    chunks = max(n // CHUNK, 2)
    times = np.arange(CHUNK * chunks) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    tfs = (np.arange(CHUNK * chunks) % CHUNK).astype(np.int64) * 1_000_000
    msgs = [task_trajectory_message(types, model, k * CHUNK * 1_000_000, 'base', 'platform',
                                    tfs[k * CHUNK:(k + 1) * CHUNK], x[k * CHUNK:(k + 1) * CHUNK],
                                    xd[k * CHUNK:(k + 1) * CHUNK],
                                    xdd[k * CHUNK:(k + 1) * CHUNK])
            for k in range(chunks)]
    proc = DynamicsProcessor(model, PipelineConfig(wrench_timeout=1e6), types)
    proc.add_wrench(wrench_message(types, 0, 'platform', load.force, load.moment))
    per_point = np.empty(chunks)
    core = np.empty(chunks)
    force, moment = np.tile(load.force, (CHUNK, 1)), np.tile(load.moment, (CHUNK, 1))
    for k, msg in enumerate(msgs):
        start = time.perf_counter_ns()
        out = proc.add_trajectory(msg)
        per_point[k] = (time.perf_counter_ns() - start) / 1e3 / CHUNK
        assert out.outputs is not None and len(out.published) == CHUNK, out.rejections
        rows = slice(k * CHUNK, (k + 1) * CHUNK)
        start = time.perf_counter_ns()
        inverse_dynamics_batch(model, x[rows], xd[rows], xdd[rows], force, moment)
        core[k] = (time.perf_counter_ns() - start) / 1e3 / CHUNK
    c50, cmin = np.percentile(per_point, 50), per_point.min()
    print(f'{f"{CHUNK}-point chunk -> outputs":42s} p50 {c50:7.2f} us/point   '
          f'min {cmin:7.2f} us/point   ({chunks} chunks)')
    print(f'{f"core inverse_dynamics_batch({CHUNK}) alone":42s} '
          f'p50 {np.percentile(core, 50):7.2f} us/point   min {core.min():7.2f} us/point')
    print(f'{"  outside the core (p50 difference)":42s} '
          f'p50 {c50 - np.percentile(core, 50):7.2f} us/point')
    for label, value, goal, unit in (('one-point p99', p99, GOAL_POINT_P99_US, 'us'),
                                     ('chunk p50', c50, GOAL_CHUNK_US_PER_POINT, 'us/point')):
        verdict = 'meets' if value <= goal else 'misses'
        print(f'{label} {value:.2f} {unit} {verdict} the {goal:g} {unit} goal')


if __name__ == '__main__':
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5000)
