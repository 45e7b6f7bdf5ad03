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
Sweep the identification over random machines, trajectories, rates, lengths and noise.

Each case (``test/ident_cases.py``): a random true machine (every inertial parameter
5-40 % off CAD, random signs; CoMs moved up to 2 cm; drive terms on or off), one of three
trajectory kinds (the tool's designed excitation, a random multi-sine it did not
design, the paper's circle then a slow multi-sine), a rate of 100-1000 Hz, 10-120 s,
Gaussian force noise of 0-20 N. Printed per case: converged / not excited / failed, the
identification's wall time, the predicted error on the validation motion (``--predict``'s
figure: a converged case above ``--prediction-limit`` is "not excited for the motion"),
the validation RMS on an unseen trajectory (another
multi-sine and the circle, the identified model's forces minus the true ones) against
the noise sigma and against the CAD model's. The markdown table goes to --out.

    python3 benchmarks/bench_ident_sweep.py [--cases 54] [--seed 0] [--out sweep.md]
"""

import argparse
import os
import platform
import sys
import time


sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'test'))

from ident_cases import (  # noqa: E402
    KINDS, random_machine, run_case, trajectory, validation_states,
)
import numpy as np  # noqa: E402
from pm5dyn_ros.core import default_model, kernel  # noqa: E402
from pm5dyn_ros.ident import DEFAULT_PREDICTION_LIMIT, design_excitation  # noqa: E402

RATES = (100.0, 200.0, 500.0, 1000.0)


def main() -> None:
    """Run the sweep."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', type=int, default=54, help='number of cases (54)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the first case (0)')
    parser.add_argument('--out', help='write the markdown table here too')
    parser.add_argument('--prediction-limit', type=float, default=DEFAULT_PREDICTION_LIMIT,
                        help='predicted error (÷ σ) on the validation motion above which a '
                        'converged case is "not excited for the motion" (%(default)g)')
    args = parser.parse_args()
    print(f'{platform.processor() or platform.machine()}, python {platform.python_version()}'
          f', numpy {np.__version__}, dynamics: {kernel.backend()}', flush=True)
    started = time.perf_counter()
    excitations = (design_excitation(default_model(), seed=0),
                   design_excitation(default_model(), period=8.0, seed=1))
    print(f'designed 2 excitations in {time.perf_counter() - started:.0f} s', flush=True)
    head = ('| case | trajectory | rate (Hz) | length (s) | equations | noise σ (N) | drive '
            '| result | time (s) | predicted ÷ σ | validation RMS (N) | ÷ σ | CAD RMS (N) |')
    rows = [head, '|' + '---|' * 13]
    print(head, flush=True)
    outcomes = []
    for case in range(args.seed, args.seed + args.cases):
        rng = np.random.default_rng(case)
        kind = KINDS[case % len(KINDS)]
        drive = bool(rng.integers(2))
        true = random_machine(rng, drive)
        rate = RATES[int(rng.integers(len(RATES)))]
        duration = float(rng.uniform(10.0, 120.0))
        noise = 0.0 if rng.uniform() < 0.1 else float(rng.uniform(0.5, 20.0))
        states = trajectory(kind, rng, rate, duration, excitations)
        out = run_case(true, states, noise, rng, validation_states(rng))
        ratio = out.validation_rms / noise if noise > 0.0 else float('nan')
        # The tool's answer for the validation motion as the planned one (--predict):
        # converged, but not excited for that motion when the predicted error is too big.
        status = out.status
        if status == 'converged' and out.predicted > args.prediction_limit:
            status = 'not excited for the motion'
        row = (f'| {case} | {kind} | {rate:g} | {duration:.0f} | {5 * out.samples} | '
               f'{noise:.1f} | {"on" if drive else "off"} | {status} | '
               f'{out.seconds:.1f} | {out.predicted:.2f} | {out.validation_rms:.3g} | '
               f'{ratio:.2f} | {out.cad_rms:.3g} |')
        rows.append(row)
        outcomes.append((out, noise, status))
        print(row + (f'  {out.message[:160]}' if out.message else ''), flush=True)
    converged = [o for o, _, _ in outcomes if o.status == 'converged']
    adequate = [(o, n) for o, n, s in outcomes if s == 'converged' and n > 0.0]
    worst = max((o.validation_rms / n for o, n in adequate), default=float('nan'))
    exact = max((o.validation_rms for o, n, _ in outcomes
                 if o.status == 'converged' and n == 0.0), default=float('nan'))
    summary = [
        '', f'{len(converged)} of {len(outcomes)} converged; '
        + ', '.join(f'{s}: {sum(st == s for _, _, st in outcomes)}'
                    for s in sorted({st for _, _, st in outcomes} - {'converged'})),
        f'validation RMS / noise sigma where adequate for the validation motion (predicted '
        f'<= {args.prediction_limit:g} sigma): worst {worst:.3f}; noise-free cases: worst '
        f'{exact:.3g} N; identification time: median '
        f'{np.median([o.seconds for o in converged]):.1f} s, worst '
        f'{max(o.seconds for o in converged):.1f} s',
        f'total {time.perf_counter() - started:.0f} s']
    print('\n'.join(summary), flush=True)
    if args.out:
        with open(args.out, 'w') as f:
            f.write('\n'.join(rows + summary) + '\n')


if __name__ == '__main__':
    main()
