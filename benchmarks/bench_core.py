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
Benchmark the dynamics core against the independent reference, side by side.

Prints single-sample latency (p50/p99) and batch throughput for the core
(``inverse_dynamics`` and ``inverse_dynamics_batch``) and for the Newton-Euler reference
used by the tests (test/reference_dynamics.py), in one run on this machine.

    python3 benchmarks/bench_core.py [--samples 20000] [--batch 100000]
"""

import argparse
import gc
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'test'))

from pm5dyn_ros.core import (  # noqa: E402
    default_model, inverse_dynamics, inverse_dynamics_batch, kernel,
)
import reference_dynamics as rd  # noqa: E402

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'pm5dyn.yaml')


def states(n: int, seed: int = 1) -> tuple:
    """Return n random states of the working range with loads (x, xd, xdd, F, M)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.15, 0.15, n),
                         rng.uniform(0.9, 1.1, n), rng.uniform(-0.2, 0.2, (n, 2))])
    return (x, rng.normal(0, 0.3, (n, 5)), rng.normal(0, 2.0, (n, 5)),
            rng.normal(0, 300, (n, 3)), rng.normal(0, 60, (n, 3)))


def latency(fn, args: list, repeat: int = 1) -> np.ndarray:
    """Return per-call wall times (s) of fn(*a) for a in args."""
    times = np.empty(len(args) * repeat)
    i = 0
    gc.disable()
    try:
        for _ in range(repeat):
            for a in args:
                t0 = time.perf_counter()
                fn(*a)
                times[i] = time.perf_counter() - t0
                i += 1
    finally:
        gc.enable()
    return times


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=20000, help='single-sample calls')
    parser.add_argument('--batch', type=int, default=100000, help='batch size N')
    parser.add_argument('--reference-samples', type=int, default=200)
    args = parser.parse_args()
    model = default_model()
    x, xd, xdd, force, moment = states(args.samples)
    rows = [(model, x[i].tolist(), xd[i].tolist(), xdd[i].tolist(), force[i].tolist(),
             moment[i].tolist()) for i in range(args.samples)]
    latency(inverse_dynamics, rows[:2000])  # warm-up
    t_single = latency(inverse_dynamics, rows)
    bx, bxd, bxdd, bf, bm = states(args.batch, seed=2)
    inverse_dynamics_batch(model, bx[:1000], bxd[:1000], bxdd[:1000], bf[:1000], bm[:1000])
    t_batch = []
    for _ in range(3):
        t0 = time.perf_counter()
        inverse_dynamics_batch(model, bx, bxd, bxdd, bf, bm)
        t_batch.append(time.perf_counter() - t0)
    ref_model = rd.load_reference_model(CONFIG)
    n_ref = args.reference_samples
    ref_rows = [(ref_model, x[i], xd[i], xdd[i], force[i], moment[i]) for i in range(n_ref)]
    t_ref = latency(rd.reference_inverse_dynamics, ref_rows)

    def us(t: np.ndarray, q: float) -> str:
        return f'{np.percentile(t, q) * 1e6:10.1f}'

    print(f'pm5dyn_ros core benchmark: Python {platform.python_version()}, numpy '
          f'{np.__version__}, {os.cpu_count()} cores, {platform.processor() or "cpu"}, '
          f'dynamics: {kernel.backend()} (PM5DYN_KERNEL=python for the Python one)')
    print(f'{"":34s}{"p50 us":>10s}{"p99 us":>10s}{"samples/s":>14s}')
    print(f'{"core, one sample (hot path)":34s}{us(t_single, 50)}{us(t_single, 99)}'
          f'{1.0 / np.median(t_single):14,.0f}')
    print(f'{"core, batch N=" + str(args.batch):34s}{"":>10s}{"":>10s}'
          f'{args.batch / min(t_batch):14,.0f}')
    print(f'{"reference (Newton-Euler), one":34s}{us(t_ref, 50)}{us(t_ref, 99)}'
          f'{1.0 / np.median(t_ref):14,.0f}')
    print(f'speed-up of the core over the reference: {np.median(t_ref) / np.median(t_single):.0f}x'
          ' (one sample), '
          f'{(args.batch / min(t_batch)) * np.median(t_ref):.0f}x (batch)')


if __name__ == '__main__':
    main()
