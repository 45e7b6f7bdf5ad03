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
Benchmark the identification: regressor, base parameters, estimation, excitation design.

Prints the wall time of each step on this machine for the default model, with N samples
of the designed excitation trajectory (200 Hz, two periods by default), and the recovery
figures of a synthetic identification (a machine perturbed by up to 30 %, 1 % noise).

    python3 benchmarks/bench_ident.py [--rate 200] [--periods 2] [--skip-design]
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'test'))

from pm5dyn_ros.core import (  # noqa: E402
    default_model, inverse_dynamics_batch, kernel,
)
from pm5dyn_ros.ident import (  # noqa: E402
    base_parameters, design_excitation, ExcitationTrajectory, identified_parameters, identify,
    regressor_batch, standard_parameters,
)
from pm5dyn_ros.ident.base import workspace_states  # noqa: E402
from test_ident import perturbed_model  # noqa: E402


def timed(label: str, fn, *args, **kwargs):
    """Run fn once, print its wall time, return its result."""
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    print(f'{label:<48} {time.perf_counter() - start:9.3f} s')
    return out


def main() -> None:
    """Run the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=200.0, help='sample rate (Hz)')
    parser.add_argument('--periods', type=float, default=2.0, help='periods of data')
    parser.add_argument('--skip-design', action='store_true',
                        help='use a random (shrunk) trajectory instead of designing one')
    args = parser.parse_args()
    print(f'{platform.processor() or platform.machine()}, python {platform.python_version()}'
          f', numpy {np.__version__}, dynamics: {kernel.backend()}')
    model = default_model()
    base = timed('base parameters (300 random states)', base_parameters, model, seed=1)
    print(f'  {base.count} base parameters')
    if args.skip_design:
        traj = timed('design_excitation (3 iterations)', design_excitation, model,
                     max_iterations=3)
    else:
        traj = timed('design_excitation (defaults)', design_excitation, model)
    assert isinstance(traj, ExcitationTrajectory)
    print(f'  condition number {traj.condition_number:.1f}, {traj.iterations} iterations, '
          f'limits {traj.limits}')
    x, xd, xdd = traj.sample(traj.times(args.rate, args.periods))
    n = x.shape[0]
    timed(f'regressor_batch, all 63 columns, N = {n}', regressor_batch, model, x, xd, xdd)
    timed(f'regressor_batch, {base.count} base columns, N = {n}', regressor_batch, model,
          x, xd, xdd, columns=base.independent)
    rng = np.random.default_rng(0)
    true = perturbed_model(rng)
    f = inverse_dynamics_batch(true, x, xd, xdd).f
    sigma = 0.01 * np.sqrt(np.mean(f ** 2, axis=0))
    measured = f + rng.normal(0.0, 1.0, f.shape) * sigma
    timed('identify, WLS only', identify, model, x, xd, xdd, measured, consistent=False)
    result = timed('identify, WLS + physically consistent', identify, model, x, xd, xdd,
                   measured)
    ident = timed('identified_parameters (validated model)', identified_parameters, result,
                  model)
    truth = result.base.values(standard_parameters(true))
    z = np.abs(result.estimate - truth) / result.std
    print(f'  max |estimate - truth| / sigma = {z.max():.2f} ({result.names[int(np.argmax(z))]})'
          f', condition number {result.condition_number:.1f}')
    print('  residual RMS per leg (N): CAD', np.round(result.residual_rms_cad, 1), 'WLS',
          np.round(result.residual_rms, 2), 'noise', np.round(sigma, 2))
    xv, xdv, xddv = workspace_states(model, 500, seed=3)
    fv = inverse_dynamics_batch(true, xv, xdv, xddv).f
    err = np.sqrt(np.mean((inverse_dynamics_batch(ident.model, xv, xdv, xddv).f - fv) ** 2,
                          axis=0))
    print('  prediction error on 500 random states / noise sigma:', np.round(err / sigma, 3))


if __name__ == '__main__':
    main()
