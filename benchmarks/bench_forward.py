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
Benchmark the forward problems and the simulated machine (docs/twin.md).

Prints the cost of one forward-dynamics evaluation (single and per sample in a batch),
of forward kinematics (cold from home, warm along a trajectory), of one RK4 step (plain
integrator and SimulatedMachine), the real-time factor of one simulated second at 1 kHz
in closed loop (PD + feedforward, load case b), and the energy drift per dt of a free
fall (f = 0, 0.12 s from rest) for RK4 and the semi-implicit Euler.

    python3 benchmarks/bench_forward.py [--repeat 2000]
"""

import argparse
import gc
import platform
import time
from typing import Callable, Dict

import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, kernel
from pm5dyn_ros.core.forward import (
    forward_dynamics, forward_dynamics_batch, forward_kinematics, forward_kinematics_batch,
    kinetic_energy, potential_energy,
)
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES, sample_times
from pm5dyn_ros.sim import (
    default_gains, JointPDController, plan, simulate, SimulatedMachine, Wrench,
)

RAISED = np.array([0.02, -0.01, 1.15, 0.05, -0.03])


def per_call(fn: Callable[[], object], repeat: int) -> Dict[str, float]:
    """Return p50 / p99 / mean wall time (s) of ``fn()`` over ``repeat`` calls."""
    fn()
    times = np.empty(repeat)
    gc.disable()
    try:
        for i in range(repeat):
            t0 = time.perf_counter()
            fn()
            times[i] = time.perf_counter() - t0
    finally:
        gc.enable()
    return {'p50': float(np.median(times)), 'p99': float(np.percentile(times, 99)),
            'mean': float(times.mean())}


def show(name: str, t: Dict[str, float]) -> None:
    """Print one latency row in microseconds."""
    print(f'{name:<44} p50 {t["p50"] * 1e6:9.1f} us   p99 {t["p99"] * 1e6:9.1f} us')


def closed_loop_second(model: object, dt: float = 1e-3) -> float:
    """Return the wall time (s) of one simulated second, PD + exact FF, case b, 1 kHz."""
    t = sample_times(1.0 / dt, 1.0)
    x, xd, xdd = circle_trajectory(t)
    load = LOAD_CASES['b']
    ref = plan(model, t, x, xd, xdd, model, load.force, load.moment)
    machine = SimulatedMachine(model, x[0], xd[0], dt=dt)
    pd = JointPDController(default_gains(model))
    wrench = Wrench(load.force, load.moment)
    start = time.perf_counter()
    for i in range(t.size - 1):
        length, rate = machine.sense()
        machine.step(pd.force(length, rate, ref.l[i], ref.ld[i], ref.f_ff[i]), wrench)
    return time.perf_counter() - start


def energy_drift(model: object, method: str, dt: float) -> float:
    """Return max |E(t) - E(0)| (J) of a free fall from rest over 0.12 s."""
    tr = simulate(model, lambda t, x, v: np.zeros(5), RAISED, np.zeros(5), dt,
                  int(round(0.12 / dt)), method)
    e = np.array([kinetic_energy(model, a, b) + potential_energy(model, a)
                  for a, b in zip(tr.x, tr.xd)])
    return float(np.abs(e - e[0]).max())


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=2000, help='calls per latency row')
    parser.add_argument('--batch', type=int, default=10000, help='batch size N')
    args = parser.parse_args()
    model = default_model()
    print(f'pm5dyn_ros forward/sim benchmark: dynamics {kernel.backend()}, Python '
          f'{platform.python_version()}, numpy {np.__version__}, {platform.machine()}')
    rng = np.random.default_rng(3)
    x = np.array([0.05, -0.03, 1.0, 0.1, -0.05])
    xd = rng.normal(0, 0.3, 5)
    f = rng.normal(0, 500, 5)
    show('forward_dynamics (one state)',
         per_call(lambda: forward_dynamics(model, x, xd, f), args.repeat))
    n = args.batch
    xs = np.column_stack([rng.uniform(-0.1, 0.1, (n, 2)), rng.uniform(0.95, 1.05, n),
                          rng.uniform(-0.1, 0.1, (n, 2))])
    xds, fs = rng.normal(0, 0.3, (n, 5)), rng.normal(0, 500, (n, 5))
    t_batch = per_call(lambda: forward_dynamics_batch(model, xs, xds, fs), 5)
    print(f'{"forward_dynamics_batch, per sample (N=%d)" % n:<44} '
          f'{t_batch["p50"] / n * 1e6:9.2f} us')
    lengths = inverse_dynamics_batch(model, x[None], np.zeros((1, 5)),
                                     np.zeros((1, 5))).l[0]
    show('forward_kinematics (cold, from home)',
         per_call(lambda: forward_kinematics(model, lengths), max(args.repeat // 10, 50)))
    traj, _, _ = circle_trajectory(sample_times(1000.0))
    traj_l = inverse_dynamics_batch(model, traj, np.zeros_like(traj), np.zeros_like(traj)).l
    t_warm = per_call(lambda: forward_kinematics_batch(model, traj_l, traj[0],
                                                       warm_start=True), 3)
    print(f'{"forward_kinematics warm start, per sample":<44} '
          f'{t_warm["p50"] / traj.shape[0] * 1e6:9.1f} us')
    t_vec = per_call(lambda: forward_kinematics_batch(model, traj_l), 3)
    print(f'{"forward_kinematics vectorised, per sample":<44} '
          f'{t_vec["p50"] / traj.shape[0] * 1e6:9.2f} us')
    steps = 500
    t_sim = per_call(lambda: simulate(model, lambda t, a, b: np.zeros(5), RAISED,
                                      np.zeros(5), 1e-3, steps), 3)
    print(f'{"RK4 step, integrator.simulate (f = 0)":<44} '
          f'{t_sim["p50"] / steps * 1e6:9.1f} us')
    machine = SimulatedMachine(model, RAISED)
    show('RK4 step, SimulatedMachine.step (free)',
         per_call(lambda: machine.step(np.zeros(5)), 100))
    held = SimulatedMachine(model)
    for _ in range(250):
        held.step(np.zeros(5))
    show(f'RK4 step, SimulatedMachine.step ({int((held.stops != 0).sum())} legs held)',
         per_call(lambda: held.step(np.zeros(5)), 100))
    wall = min(closed_loop_second(model) for _ in range(2))
    print(f'{"closed loop, 1 s at 1 kHz (PD + FF, case b)":<44} {wall:9.3f} s   '
          f'real-time factor {1.0 / wall:.2f}')
    print('energy drift, free fall from rest, 0.12 s (max |E - E0|, J; E0 ~ 2e3 J):')
    for method in ('rk4', 'semi_implicit_euler'):
        drifts = [(dt, energy_drift(model, method, dt)) for dt in (8e-3, 4e-3, 2e-3, 1e-3)]
        cells = [f'dt {dt * 1e3:g} ms: {d:.3e}' for dt, d in drifts]
        print(f'  {method:<20} ' + '   '.join(cells))


if __name__ == '__main__':
    main()
