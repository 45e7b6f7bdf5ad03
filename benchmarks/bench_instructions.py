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
Instructions per sample of the hot paths, counted by valgrind (repeatable timing).

Wall-clock figures on a shared machine move by tens of percent between runs; instruction
counts from ``valgrind --tool=callgrind`` repeat exactly (with OPENBLAS_NUM_THREADS=1 and
PYTHONHASHSEED=0, both set here), so use this to judge a change to the hot path:

    python3 benchmarks/bench_instructions.py [--samples 300]

Each path runs twice in a child process, with N/3 and with N samples after the same setup
and with the garbage collector off; the difference divided by the 2N/3 samples between is
the marginal cost of one sample (of one 100-point chunk for the chunk paths, printed per
point). Counting from N/3 rather than 0 leaves out one-time costs (numpy's first call of a
ufunc for a dtype), which moved a 0-to-N figure by up to 15 k instructions per sample.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

#: Child program: setup, then ``n`` calls of one path. argv: path name, n, largest n.
CHILD = r"""
import gc
import sys
import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.pipeline import topics
from pm5dyn_ros.codec.builders import task_messages, task_trajectory_message, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import default_model, inverse_dynamics, inverse_dynamics_batch
from pm5dyn_ros.offline.bagio import jazzy_typestore
from pm5dyn_ros.pipeline import PipelineConfig
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor
path, n = sys.argv[1], int(sys.argv[2])
gc.disable()  # a collection falls where the allocation count says: noise, not cost
model = default_model()
x, xd, xdd = paper.circle_trajectory(np.arange(405) / 1000.0)
load = paper.LOAD_CASES['b']
store = jazzy_typestore()
types = MessageTypes.from_rosbags(store)
raw = lambda m: bytes(store.serialize_cdr(m, m.__msgtype__))
wrench = raw(wrench_message(types, 0, 'platform', load.force, load.moment))
if path == 'core':
    rows = [(model, x[i].tolist(), xd[i].tolist(), xdd[i].tolist(), load.force,
             load.moment) for i in range(305)]
    for i in range(n):
        inverse_dynamics(*rows[i])
elif path == 'core100':
    force, moment = np.tile(load.force, (100, 1)), np.tile(load.moment, (100, 1))
    for i in range(n + 1):
        inverse_dynamics_batch(model, x[:100], xd[:100], xdd[:100], force, moment)
elif path in ('point', 'chunk'):
    size = 1 if path == 'point' else 100
    tfs = np.arange(size) * 10**6
    msgs = [raw(task_trajectory_message(types, model, i * 10**8, 'base', 'platform', tfs,
                                        x[i:i + size], xd[i:i + size], xdd[i:i + size]))
            for i in range(int(sys.argv[3]) + 1)]  # the same setup for every n
    wire = BytesProcessor(model, PipelineConfig(wrench_timeout=1e6))
    wire.handle(topics.EXTERNAL_WRENCH, wrench)
    for msg in msgs[:n + 1]:  # the first one warms up (lazy imports, caches) in both runs
        wire.handle(topics.DESIRED_TRAJECTORY, msg)
else:  # 'pipeline': a wrench with every sample; 'expired': one at 0 s, too old from 10 ms
    expired = path == 'expired'
    names = (topics.EXTERNAL_WRENCH,) + topics.MOTION_INPUTS
    msgs = [(raw(wrench_message(types, i * 10**6, 'platform', load.force, load.moment)),)
            + tuple(map(raw, task_messages(types, model, i * 10**6, 'base', x[i], xd[i],
                                           xdd[i])))
            for i in range(305)]
    wire = BytesProcessor(model, PipelineConfig(wrench_timeout=0.01) if expired
                          else PipelineConfig(), log=lambda level, text: None)
    for i, sample in enumerate(msgs[:n]):
        for name, data in zip(names, sample):
            if not (expired and i and name == topics.EXTERNAL_WRENCH):
                wire.handle(name, data)
"""


def count(path: str, n: int, script: str, most: int) -> int:
    """Return the instructions valgrind counts for the child running ``n`` samples."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', PYTHONHASHSEED='0')
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    env['PYTHONPATH'] = root + os.pathsep + env.get('PYTHONPATH', '')
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            ['valgrind', '--tool=callgrind', f'--callgrind-out-file={tmp}/cg.out',
             os.path.realpath(sys.executable), script, path, str(n), str(most)],
            env=env, capture_output=True, text=True, check=True)
    match = re.search(r'Collected : (\d+)', proc.stderr)
    if not match:
        raise RuntimeError('valgrind printed no instruction count:\n' + proc.stderr)
    return int(match.group(1))


def main() -> int:
    """Count and print instructions per sample for the core and the node's path."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=300, help='samples per run (<= 300)')
    args = parser.parse_args()
    if shutil.which('valgrind') is None:
        print('valgrind is not installed (apt-get install valgrind)', file=sys.stderr)
        return 1
    n = min(args.samples, 300)
    with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as f:
        f.write(CHILD)
    try:
        for path, label, points in (
                ('core', 'core inverse_dynamics, one sample', 1),
                ('pipeline', 'node path, bytes in -> bytes out', 1),
                ('expired', 'node path, the wrench expired (zero, warned)', 1),
                ('point', 'one-point desired_trajectory message', 1),
                ('core100', 'core inverse_dynamics_batch(100), per point', 100),
                ('chunk', '100-point desired_trajectory, per point', 100)):
            runs = n if points == 1 else max(n // 30, 3)
            first = runs // 3
            cost = (count(path, runs, f.name, runs)
                    - count(path, first, f.name, runs)) / (runs - first) / points
            print(f'{label:46s} {cost / 1e3:8.1f} k instructions')
    finally:
        os.unlink(f.name)
    return 0


if __name__ == '__main__':
    sys.exit(main())
