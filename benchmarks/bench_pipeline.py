# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""Per-sample cost of the node's path without rclpy: input messages -> output messages.

Feeds the paper's circle (load case b, wrench on its own topic) as rosbags Jazzy
messages through ``DynamicsProcessor`` -- conversion and validation of the three motion
messages and the wrench, stamp pairing, projection, yaw check, inverse dynamics, output
messages -- and prints p50/p99/max per sample, plus the core's ``inverse_dynamics`` alone
for comparison. Run: ``python3 benchmarks/bench_pipeline.py [samples]``. Not a test.
"""

import sys
import time

import numpy as np

from pm5dyn_ros import paper
from pm5dyn_ros.core import inverse_dynamics, Model
from pm5dyn_ros.messages import MessageTypes, task_messages, wrench_message
from pm5dyn_ros.pipeline import DynamicsProcessor, PipelineConfig

GOAL_P99_US = 150.0


def _percentiles(ns: np.ndarray) -> str:
    us = ns / 1e3
    p50, p99 = np.percentile(us, (50, 99))
    return f'p50 {p50:7.1f} us   p99 {p99:7.1f} us   max {us.max():8.1f} us'


def main(n: int = 5000) -> float:
    """Run the benchmark over ``n`` samples; print and return the pipeline's p99 (us)."""
    types = MessageTypes.from_rosbags()
    model = Model.default()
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
    return p99


if __name__ == '__main__':
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5000)
