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
Cost of the node's message path without rclpy: the objects path and the bytes path.

The paper's circle (load case b, the wrench on its own topic) goes through the node's
rules twice, timed per input in one run:

* the objects path: rosbags Jazzy message objects into ``MessageAdapter``, output
  message objects out (what the node cost when rclpy handed it objects);
* the bytes path: serialized CDR bytes into ``BytesProcessor.handle``, serialized output
  bytes out: exactly what the rclpy node runs per callback (decode, rules, kernel,
  encode), so the figure is the node's own cost above rclpy's raw transport; once with
  the fast lane (the node's), once without it (``fast=False``: the Python path, which
  answers what the lane declines and runs where no compiler built the lane).

Three inputs: a three-topic sample (wrench, pose, twist, accel in; four outputs), a
one-point desired_trajectory message (two outputs), and 100-point chunks (per point). A
second table times the bytes path with a drive limit set (never exceeded): the lane
encodes and Python counts its results (docs/limits.md §5).
Goals (docs/performance.md): three-topic <= 15 us p50, one point <= 12 us p50, chunk <= 1.5 us per
point. Run: ``python3 benchmarks/bench_pipeline.py [samples]``. Not a test.
"""

import sys
import time
from typing import Callable, List, Sequence

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec.builders import task_messages, task_trajectory_message, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import (
    default_model, kernel, Model, model_from_parameters, model_parameters,
)
from pm5dyn_ros.offline.bagio import jazzy_typestore
from pm5dyn_ros.pipeline import MessageAdapter, PipelineConfig, topics
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor

GOALS_US = {'three-topic sample': 15.0, 'one-point trajectory': 12.0, '100-point chunk': 1.5}
CHUNK = 100
TYPESTORE = jazzy_typestore()


def _bytes(msg) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def _time(calls: Sequence[Callable[[], object]], per: int = 1) -> np.ndarray:
    """Return the cost (us) of each call divided by ``per``, after 50 warm-up calls."""
    for call in calls[:50]:
        call()
    cost = np.empty(len(calls) - 50)
    for k, call in enumerate(calls[50:]):
        start = time.perf_counter_ns()
        call()
        cost[k] = (time.perf_counter_ns() - start) / 1e3 / per
    return cost


def _row(label: str, objects: np.ndarray, python: np.ndarray, wire: np.ndarray,
         unit: str = 'us') -> None:
    o50, o99 = np.percentile(objects, (50, 99))
    p50, p99 = np.percentile(python, (50, 99))
    w50, w99 = np.percentile(wire, (50, 99))
    goal = GOALS_US[label]
    print(f'| {label} | {o50:.2f} / {o99:.2f} | {p50:.2f} / {p99:.2f} | {w50:.2f} / {w99:.2f} '
          f'| {o50 / w50:.1f}x | {goal:g} {unit} p50: {"met" if w50 <= goal else "missed"} |')


def _limited(model: Model) -> Model:
    """Return ``model`` with a peak-force limit of 100 kN on every leg (never reached)."""
    params = dict(model_parameters(model))
    params['model.limits.peak_force'] = [100000.0]
    return model_from_parameters(params)


def _limits_table(model: Model, raw: List[tuple], point_raw: List[bytes]) -> None:
    """Print the bytes paths' cost with a drive limit set; check that the lane answered."""
    names = (topics.EXTERNAL_WRENCH,) + topics.MOTION_INPUTS
    print('\nWith a drive limit set (`model.limits.peak_force` 100 kN, never reached):\n')
    print('| input | bytes path, Python only (us) | bytes path (us) |')
    print('|---|---|---|')
    for label, config in (('three-topic sample', PipelineConfig()),
                          ('one-point trajectory', PipelineConfig(wrench_timeout=1e6))):
        costs = []
        for fast in (False, True):
            wire = BytesProcessor(_limited(model), config, fast=fast)
            if label == 'three-topic sample':
                calls = [lambda r=r: [wire.handle(nm, d) for nm, d in zip(names, r)]
                         for r in raw]
            else:
                wire.handle(topics.EXTERNAL_WRENCH, raw[0][0])
                calls = [lambda d=d: wire.handle(topics.DESIRED_TRAJECTORY, d)
                         for d in point_raw]
            costs.append(np.percentile(_time(calls), (50, 99)))
            answered = wire.stats().lane_computed
            if fast and wire.fast and answered != len(calls):
                raise AssertionError(f'{label}: the lane answered {answered} of {len(calls)}')
        (p50, p99), (w50, w99) = costs
        print(f'| {label} | {p50:.2f} / {p99:.2f} | {w50:.2f} / {w99:.2f} |')


def main(n: int = 3000) -> None:
    """Time ``n`` samples of each input on both paths and print a Markdown table."""
    types = MessageTypes.from_rosbags(TYPESTORE)
    model = default_model()
    load = paper.LOAD_CASES['b']
    times = np.arange(n + 50) / 1000.0
    x, xd, xdd = paper.circle_trajectory(times)
    stamps = np.round(times * 1e9).astype(np.int64)
    samples: List[tuple] = []
    for i, stamp in enumerate(stamps.tolist()):
        samples.append((wrench_message(types, stamp, 'platform', load.force, load.moment),)
                       + task_messages(types, model, stamp, 'base', x[i], xd[i], xdd[i]))
    raw = [tuple(_bytes(m) for m in s) for s in samples]
    names = (topics.EXTERNAL_WRENCH,) + topics.MOTION_INPUTS

    proc = MessageAdapter(model, PipelineConfig(), types)

    def objects_sample(s: tuple) -> None:
        proc.add_wrench(s[0])
        proc.add_pose(s[1])
        proc.add_twist(s[2])
        assert proc.add_accel(s[3]).outputs is not None

    def wire_sample(wire: BytesProcessor, r: tuple) -> None:
        for name, data in zip(names, r):
            out = wire.handle(name, data)
        assert len(out) == 4

    print(f'dynamics: {kernel.backend()}; {n} samples per input; cost p50 / p99\n')
    print('| input | objects path (us) | bytes path, Python only (us) | bytes path (us) | ratio '
          '| goal |')
    print('|---|---|---|---|---|---|')
    python, wire = (BytesProcessor(model, PipelineConfig(), fast=fast) for fast in (False, True))
    _row('three-topic sample', _time([lambda s=s: objects_sample(s) for s in samples]),
         _time([lambda r=r: wire_sample(python, r) for r in raw]),
         _time([lambda r=r: wire_sample(wire, r) for r in raw]))

    point_msgs = [task_trajectory_message(types, model, int(stamps[i]), 'base', 'platform',
                                          [0], x[i:i + 1], xd[i:i + 1], xdd[i:i + 1])
                  for i in range(n + 50)]
    config = PipelineConfig(wrench_timeout=1e6)
    proc = MessageAdapter(model, config, types)
    proc.add_wrench(samples[0][0])
    python, wire = (BytesProcessor(model, config, fast=fast) for fast in (False, True))
    for processor in (python, wire):
        processor.handle(topics.EXTERNAL_WRENCH, raw[0][0])
    point_raw = [_bytes(m) for m in point_msgs]
    _row('one-point trajectory',
         _time([lambda m=m: proc.add_trajectory(m) for m in point_msgs]),
         _time([lambda d=d: python.handle(topics.DESIRED_TRAJECTORY, d) for d in point_raw]),
         _time([lambda d=d: wire.handle(topics.DESIRED_TRAJECTORY, d) for d in point_raw]))

    chunks = max(n // 20, 60)
    t = np.arange(CHUNK) / 1000.0
    tfs = np.round(t * 1e9).astype(np.int64)
    chunk_msgs = []
    for k in range(chunks):
        cx, cxd, cxdd = paper.circle_trajectory(t + k * CHUNK / 1000.0)
        chunk_msgs.append(task_trajectory_message(types, model, k * CHUNK * 1_000_000, 'base',
                                                  'platform', tfs, cx, cxd, cxdd))
    chunk_raw = [_bytes(m) for m in chunk_msgs]
    _row('100-point chunk',
         _time([lambda m=m: proc.add_trajectory(m) for m in chunk_msgs], CHUNK),
         _time([lambda d=d: python.handle(topics.DESIRED_TRAJECTORY, d) for d in chunk_raw],
               CHUNK),
         _time([lambda d=d: wire.handle(topics.DESIRED_TRAJECTORY, d) for d in chunk_raw],
               CHUNK), 'us/point')
    _limits_table(model, raw, point_raw)


if __name__ == '__main__':
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3000)
