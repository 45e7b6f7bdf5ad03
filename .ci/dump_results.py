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
Dump the core's results on fixed states, or compare two dumps.

CI compares numpy versions, and the kernel against the Python implementation.
"""

import argparse
import sys

import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics, inverse_dynamics_batch
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES

FIELDS = ('f', 'tau_c', 'upu_moment', 'gamma', 'gamma_d', 'gamma_dd', 'l', 'ld', 'ldd',
          'cond', 'status')


def dump(path: str) -> None:
    """Write batch and single-sample results of random and paper states to ``path``."""
    rng = np.random.default_rng(2013)
    n = 2000
    x = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n),
                         rng.uniform(0.85, 1.2, n), rng.uniform(-0.35, 0.35, (n, 2))])
    xd, xdd = rng.normal(0, 0.4, (n, 5)), rng.normal(0, 3.0, (n, 5))
    force, moment = rng.normal(0, 300, (n, 3)), rng.normal(0, 60, (n, 3))
    model = default_model()
    out = {}
    res = inverse_dynamics_batch(model, x, xd, xdd, force, moment)
    out.update({f'batch_{k}': np.asarray(getattr(res, k), dtype=float) for k in FIELDS})
    single = [inverse_dynamics(model, x[i], xd[i], xdd[i], force[i], moment[i])
              for i in range(0, n, 10)]
    for k in FIELDS:
        out[f'single_{k}'] = np.array([np.asarray(getattr(r, k), dtype=float)
                                       for r in single])
    load = LOAD_CASES['b']
    paper = inverse_dynamics_batch(model, *circle_trajectory(np.linspace(0, np.pi, 500)),
                                   np.tile(load.force, (500, 1)),
                                   np.tile(load.moment, (500, 1)))
    out['paper_f'], out['paper_tau_c'] = paper.f, paper.tau_c
    np.savez(path, **out)
    print(f'wrote {len(out)} arrays to {path} (numpy {np.__version__})')


def compare(a_path: str, b_path: str) -> int:
    """Return 0 when every array agrees to 1e-11 relative (NaN where NaN)."""
    a, b = np.load(a_path), np.load(b_path)
    worst = 0.0
    for key in sorted(a.files):
        x, y = a[key], b[key]
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            print(f'FAIL {key}: shapes or NaN pattern differ')
            return 1
        ok = ~np.isnan(x)
        scale = max(float(np.abs(x[ok]).max(initial=0.0)), 1.0)
        err = float(np.abs(x[ok] - y[ok]).max(initial=0.0)) / scale
        worst = max(worst, err)
        if err > 1e-11:
            print(f'FAIL {key}: relative difference {err:.3g}')
            return 1
    print(f'results agree: worst relative difference {worst:.3g} over {len(a.files)} '
          'arrays')
    return 0


def main() -> int:
    """Parse arguments and dump or compare."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--compare', nargs=2, metavar=('A', 'B'))
    parser.add_argument('out', nargs='?')
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    dump(args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
