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
The monitor's proof on the simulated machine (docs/monitor.md §7): the figures of the docs.

The real machine is ``monitor_study.true_machine`` (CAD plus a 12 kg spindle, friction
and rotor inertia); the monitor runs with CAD, with CAD's masses and inertias 20 % high,
and with a model identified (``ident.identify``) from a recording of the real machine
on an excitation (perfect tracking, 5 N of noise). Runs: the paper's circle under the
cutting profile with a 1500 N crash, (a) followed perfectly, (b) on the twin closed by
PD + CAD feedforward; (c) ``--minutes`` of cutting below the threshold, followed
perfectly, for false alarms; (d) the circle without load, for the residual the model
error leaves. Prints JSON; ``--figure`` draws the twin run with the identified model.

    python3 benchmarks/bench_monitor_twin.py [--minutes 10] [--seconds 6] [--figure F.png]
"""

import argparse
import json
import time

import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics_batch
from pm5dyn_ros.core.observer import MonitorConfig, NS_PER_S, observe
from pm5dyn_ros.ident import design_excitation, identified_parameters, identify
from pm5dyn_ros.paper import circle_trajectory
from pm5dyn_ros.sim import monitor_study as ms
from pm5dyn_ros.sim.closedloop import perturbed_model

NOISE = 5.0


def identified(true, cad):
    """Return the model identified from 2 periods of an excitation on the real machine."""
    ex = design_excitation(cad, period=4.0, harmonics=3, max_iterations=2, seed=0)
    t = ex.times(1000.0, periods=2)
    x, xd, xdd = ex.sample(t)
    res = inverse_dynamics_batch(true, x, xd, xdd)
    f = res.f + np.random.default_rng(7).normal(0.0, NOISE, res.f.shape)
    return identified_parameters(identify(cad, x, xd, xdd, f), cad).model


def main() -> None:
    """Run the study and print the figures."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--seconds', type=float, default=6.0)
    p.add_argument('--minutes', type=float, default=10.0)
    p.add_argument('--figure', default='')
    args = p.parse_args()
    cad = default_model()
    true = ms.true_machine(cad)
    models = {'true': true, 'identified': identified(true, cad), 'cad': cad,
              'cad_masses_+20%': perturbed_model(cad, 1.2)}
    config = MonitorConfig(tcp=ms.STUDY_TCP)
    crash = args.seconds - 1.0
    t = np.arange(int(args.seconds * 1000)) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    profile = ms.CuttingProfile(crash_time=crash)
    report = {'tcp_m': ms.STUDY_TCP, 'bandwidth_hz': config.bandwidth, 'noise_N': NOISE,
              'crash_N': list(profile.crash), 'threshold_N': config.collision_force}
    start = time.perf_counter()
    runs = {'perfect': ms.perfect_joint_states(true, t, x, xd, xdd, profile, NOISE),
            'twin': ms.twin_joint_states(true, cad, t, x, xd, xdd, profile, NOISE)}
    report['twin_seconds'] = round(time.perf_counter() - start, 1)
    kept = {}
    for run, data in runs.items():
        for name, model in models.items():
            out, _ = observe(model, config, data.stamps_ns, data.l, data.ld, data.f)
            report[f'{run}/{name}'] = ms.score(config, data, out, crash)
            kept[(run, name)] = out
    long_t = np.arange(int(args.minutes * 60_000)) / 1000.0
    lx, lxd, lxdd = circle_trajectory(long_t)
    cutting = ms.perfect_joint_states(true, long_t, lx, lxd, lxdd, ms.CuttingProfile(),
                                      NOISE, seed=3)
    peak = float(np.linalg.norm(cutting.applied, axis=1).max())
    for name, model in models.items():
        out, _ = observe(model, config, cutting.stamps_ns, cutting.l, cutting.ld, cutting.f)
        est = np.linalg.norm(out.tcp_force[out.valid], axis=1)
        report[f'long/{name}'] = {'minutes': args.minutes, 'false_alarms': len(out.collisions),
                                  'applied_peak_N': round(peak, 1),
                                  'estimate_peak_N': round(float(est.max()), 1)}
    idle = ms.perfect_joint_states(true, t, x, xd, xdd, ms.CuttingProfile(mean=(0, 0, 0),
                                   ripple=(0, 0, 0)), 0.0)
    for name, model in models.items():
        out, _ = observe(model, config, idle.stamps_ns, idle.l, idle.ld, idle.f)
        report[f'no_load_residual_rms_N/{name}'] = np.sqrt(
            np.mean(out.residual[out.valid] ** 2, axis=0)).round(2).tolist()
    print(json.dumps(report, indent=1))
    if args.figure:
        figure(args.figure, runs['twin'], kept[('twin', 'identified')],
               kept[('twin', 'cad')], crash, config)


def figure(path, data, ident, cad, crash, config) -> None:
    """Draw |F| applied and estimated over the run and around the crash."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from pm5dyn_ros.offline.plots import save_figure

    t = (data.stamps_ns - data.stamps_ns[0]) / NS_PER_S
    fig = Figure(figsize=(10.0, 6.5), dpi=100)
    FigureCanvasAgg(fig)
    ax, zoom = fig.subplots(1, 2, gridspec_kw={'width_ratios': [2, 1]})
    for a in (ax, zoom):
        a.plot(t, np.linalg.norm(data.applied, axis=1), color='black', linewidth=2.0,
               label='applied |F|')
        for out, name, style in ((cad, 'CAD model', ':'), (ident, 'identified model', '-')):
            est = np.where(out.valid, np.linalg.norm(out.tcp_force, axis=1), np.nan)
            a.plot(t, est, linestyle=style, linewidth=1.2, label=f'estimate, {name}')
        a.axhline(config.collision_force, color='red', linestyle='--', linewidth=1.0,
                  label='threshold')
        for c in ident.collisions:
            a.axvline((c.stamp_ns - data.stamps_ns[0]) / NS_PER_S, color='red', alpha=0.5)
        a.grid(True, alpha=0.3)
        a.set_xlabel('time (s)')
    ax.set_ylabel('TCP force magnitude (N)')
    zoom.set_xlim(crash - 0.01, crash + 0.03)
    zoom.set_title('the crash (onset marked)')
    ax.legend(loc='upper left')
    fig.suptitle('Twin, PD + CAD feedforward: cutting force, then a 1500 N crash; 5 N noise '
                 'per leg, observer 50 Hz')
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.1, wspace=0.2)
    save_figure(fig, path)


if __name__ == '__main__':
    main()
