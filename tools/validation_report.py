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
Measure the core's agreement with the independent reference (docs/validation.md).

    python3 tools/validation_report.py [--states 500]

Prints the worst relative differences of f, tau_c and M_1 against the Newton-Euler
reference over random valid states with random wrenches and over the paper's three load
cases, the power-balance residual, the body-equilibrium identities and the paper's example
(docs/model.md §12).
"""

import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))

from pm5dyn_ros.core import default_model, inverse_dynamics, Model  # noqa: E402
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES  # noqa: E402
import reference_dynamics as rd  # noqa: E402

CONFIG = os.path.join(HERE, '..', 'config', 'pm5dyn.yaml')


def random_states(model: Model, count: int, seed: int = 5):
    """Yield (x, xd, xdd, force, moment) of valid random states."""
    rng = np.random.default_rng(seed)
    found = 0
    while found < count:
        x = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.85, 1.2),
                      rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35)])
        xd = rng.normal(0.0, [0.3, 0.3, 0.2, 0.6, 0.6])
        xdd = rng.normal(0.0, [2.0, 2.0, 1.5, 4.0, 4.0])
        force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
        if inverse_dynamics(model, x, xd, xdd).valid:
            found += 1
            yield x, xd, xdd, force, moment


def main() -> None:
    """Compute and print the agreement figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--states', type=int, default=500)
    args = parser.parse_args()
    model, ref_model = default_model(), rd.load_reference_model(CONFIG)
    worst = {'f': 0.0, 'tau_c': 0.0, 'M1': 0.0, 'power': 0.0, 'M1.w': 0.0, 'M1.u2': 0.0}
    cases = [(s, 'random') for s in random_states(model, args.states)]
    t = np.linspace(0.0, math.pi, 60)
    for name, load in LOAD_CASES.items():
        for x, xd, xdd in zip(*circle_trajectory(t)):
            cases.append(((x, xd, xdd, np.array(load.force), np.array(load.moment)), name))
    for (x, xd, xdd, force, moment), _ in cases:
        res = inverse_dynamics(model, x, xd, xdd, force, moment)
        ref = rd.reference_inverse_dynamics(ref_model, x, xd, xdd, force, moment)
        f_scale = np.abs(ref['f']).max()
        m_scale = max(np.abs(ref['M1']).max(), 0.3 * f_scale)
        worst['f'] = max(worst['f'], np.abs(res.f - ref['f']).max() / f_scale)
        worst['tau_c'] = max(worst['tau_c'], abs(res.tau_c - ref['tau_c']) / m_scale)
        worst['M1'] = max(worst['M1'], np.abs(res.upu_moment - ref['M1']).max() / m_scale)
        power = res.f @ res.ld + ref['external_power'] + ref['gravity_power']
        scale = np.abs(res.f * res.ld).sum() + abs(ref['gravity_power']) + 1.0
        worst['power'] = max(worst['power'], abs(power - ref['kinetic_energy_rate']) / scale)
        worst['M1.w'] = max(worst['M1.w'], abs(res.upu_moment @ ref['w']) / m_scale)
        worst['M1.u2'] = max(worst['M1.u2'], abs(res.upu_moment @ ref['u2']
                                                 + ref['cross_hdot_u2']) / m_scale)
    print(f'{len(cases)} samples ({args.states} random with random wrenches, '
          f'{len(cases) - args.states} on the paper trajectory, cases a, b, c)')
    for key, label in (('f', 'max |f - f_ref| / max |f_ref|'),
                       ('tau_c', 'max |tau_c - ref| / moment scale'),
                       ('M1', 'max |M_1 - ref| / moment scale'),
                       ('power', 'power-balance residual / power scale'),
                       ('M1.w', '|M_1 . w| / moment scale'),
                       ('M1.u2', '|M_1 . u2 + dH/dt . u2| / moment scale')):
        print(f'  {label:45s} {worst[key]:.2e}')
    print("the paper's example (docs/model.md §12):")
    for case, tt in (('a', 0.0), ('a', math.pi / 4), ('b', math.pi / 4)):
        load = LOAD_CASES[case]
        x, xd, xdd = (a[0] for a in circle_trajectory(np.array([tt])))
        res = inverse_dynamics(model, x, xd, xdd, load.force, load.moment)
        print(f'  {case} t={tt:.4f}: f = {np.round(res.f, 4).tolist()}, '
              f'tau_c = {res.tau_c:.4f}')


if __name__ == '__main__':
    main()
