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
Closed-loop study: how much inverse-dynamics feedforward improves tracking (docs/twin.md).

For each of the paper's load cases (circle X = 0.15 cos 2t, Y = 0.15 sin 2t, Z = 0.98 m;
the external wrench acts on the simulated machine and is known to the feedforward) the
simulated machine (``SimulatedMachine``, the true model) tracks the circle under:

- ``pd``: joint-space PD alone;
- ``pd+ff``: PD plus feedforward from the exact model;
- ``pd+ff(mass xS, com +D mm)``: PD plus feedforward from a wrong model: every mass and
  inertia times S, the platform CoM moved by D (``ModelErrorSpec``; default S = 0.8 and
  1.2, 10 mm along x_B).

The machine starts on the trajectory's initial state. The controller runs at the
integration rate (1/dt), its force held over each step. Outputs in the folder:
``summary.json`` (per run: RMS and peak tracking error of the leg lengths and of the
platform position, RMS actuator force, end-stop events, status; per case: error ratios,
null where either run faulted; ``status`` FAULT and ``faulted_runs`` when any run did),
``tracking.csv`` (every sample of every run) and ``tracking.png`` (errors against time).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from pm5dyn_ros.core import (
    default_model, Model, model_from_parameters, MODEL_PARAMETERS, model_parameters,
    Pm5dynError,
)
from pm5dyn_ros.paper import circle_trajectory, DURATION, LOAD_CASES, sample_times
from pm5dyn_ros.sim.control import (
    DEFAULT_BANDWIDTH_HZ, default_gains, JointPDController, PDGains, plan, Reference,
)
from pm5dyn_ros.sim.machine import MachineStatus, SimulatedMachine, Wrench

#: Output file names in the study's folder.
OUTPUTS = ('summary.json', 'tracking.csv', 'tracking.png')
Progress = Callable[[str], None]


class StudyError(Pm5dynError, ValueError):
    """A bad study setting (model-error spec, cases, step)."""


class StudyOutputError(Pm5dynError, FileExistsError):
    """An output file exists (and overwriting was not asked for) or cannot be written."""


@dataclass(frozen=True)
class ModelErrorSpec:
    """
    The wrong feedforward models: masses and inertias x each scale, CoM moved by com.

    ``com`` is the shift of the platform CoM in {B} (m). One wrong model per scale.
    """

    scales: Tuple[float, ...] = (0.8, 1.2)
    com: Tuple[float, float, float] = (0.01, 0.0, 0.0)

    def label(self, scale: float) -> str:
        """Return the run name of the wrong model with this scale."""
        shift = math.sqrt(sum(c * c for c in self.com)) * 1000.0
        return f'pd+ff(mass x{scale:g}, com +{shift:g} mm)'


def parse_model_error(spec: Union[str, ModelErrorSpec, None]) -> ModelErrorSpec:
    """
    Parse 'mass=0.8,1.2;com=0.01' (com: a shift along x_B, or 'dx,dy,dz' in {B}).

    Either part may be left out (its default is kept); 'none' or '' means no wrong model.
    """
    if isinstance(spec, ModelErrorSpec):
        return spec
    if spec is None:
        return ModelErrorSpec()
    text = spec.strip().lower()
    if text in ('', 'none'):
        return ModelErrorSpec(scales=())
    scales, com = ModelErrorSpec().scales, ModelErrorSpec().com
    for part in filter(None, (p.strip() for p in text.split(';'))):
        key, sep, value = part.partition('=')
        try:
            numbers = tuple(float(v) for v in value.split(','))
        except ValueError:
            numbers = ()
        if not sep or not numbers or not all(math.isfinite(v) for v in numbers):
            raise StudyError(f'model error {part!r}: expected mass=S[,S...] or '
                             'com=D or com=DX,DY,DZ')
        if key.strip() == 'mass':
            if not all(v > 0.0 for v in numbers):
                raise StudyError(f'model error {part!r}: mass scales must be > 0')
            scales = numbers
        elif key.strip() == 'com':
            if len(numbers) not in (1, 3):
                raise StudyError(f'model error {part!r}: com takes 1 or 3 numbers (m)')
            com = (numbers[0], 0.0, 0.0) if len(numbers) == 1 else numbers  # type: ignore
        else:
            raise StudyError(f'model error {part!r}: unknown key {key.strip()!r} '
                             '(mass, com)')
    return ModelErrorSpec(scales=scales, com=com)


def perturbed_model(model: Model, scale: float,
                    com: Sequence[float] = (0.0, 0.0, 0.0)) -> Model:
    """Return ``model`` with every body's mass and inertia x scale, platform CoM + com."""
    params = dict(model_parameters(model))
    for name in MODEL_PARAMETERS:
        if name.endswith('.mass'):
            params[name] = params[name] * scale  # type: ignore[operator]
        elif name.endswith('.inertia'):
            params[name] = tuple(v * scale for v in params[name])  # type: ignore[union-attr]
    params['model.platform.com'] = tuple(
        c + d for c, d in zip(params['model.platform.com'], com))  # type: ignore[arg-type]
    return model_from_parameters(params)


@dataclass
class Run:
    """One simulated run: samples at t (N,) of leg / position errors and forces."""

    case: str
    name: str
    t: np.ndarray
    leg_error: np.ndarray       # l_des - l (N, 5), m
    position_error: np.ndarray  # p_des - p (N, 3), m
    angle_error: np.ndarray     # (alpha, beta)_des - (alpha, beta) (N, 2), rad
    force: np.ndarray           # actuator forces (N, 5), N
    status: MachineStatus
    events: List[str] = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def faulted(self) -> bool:
        """Whether the simulation stopped early because a step could not be computed."""
        return bool(self.status & MachineStatus.FAULT)

    @property
    def status_name(self) -> str:
        """Return the final machine status: 'OK', 'END_STOP', 'FAULT' or both joined."""
        return self.status.name if self.status else 'OK'  # type: ignore[return-value]

    def summary(self) -> Dict[str, object]:
        """Return the run's figures for summary.json."""
        pos = np.linalg.norm(self.position_error, axis=1)
        late = self.t >= 0.5 * (self.t[0] + self.t[-1])  # after the start transient
        return {
            'case': self.case, 'run': self.name,
            'leg_error_rms_m': _rms(self.leg_error),
            'leg_error_peak_m': float(np.abs(self.leg_error).max()),
            'leg_error_rms_per_leg_m': np.sqrt(np.mean(self.leg_error ** 2, axis=0)).tolist(),
            'position_error_rms_m': _rms(pos),
            'position_error_peak_m': float(pos.max()),
            'leg_error_rms_second_half_m': _rms(self.leg_error[late]),
            'position_error_rms_second_half_m': _rms(pos[late]),
            'angle_error_rms_rad': _rms(self.angle_error),
            'force_rms_N': _rms(self.force),
            'force_rms_per_leg_N': np.sqrt(np.mean(self.force ** 2, axis=0)).tolist(),
            'force_peak_N': float(np.abs(self.force).max()),
            'samples': int(self.t.size),
            'status': self.status_name,
            'end_stop_events': self.events,
            'wall_time_s': self.wall_time,
        }


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def simulate_run(machine: SimulatedMachine, controller: JointPDController,
                 reference: Reference, wrench: Wrench, case: str, name: str,
                 use_feedforward: bool) -> Run:
    """Track ``reference`` with ``controller`` on ``machine`` (one step per sample)."""
    n = reference.t.size
    leg_error = np.empty((n, 5))
    pos_error = np.empty((n, 3))
    ang_error = np.empty((n, 2))
    forces = np.empty((n, 5))
    start = time.perf_counter()
    last = n
    for i in range(n):
        length, rate = machine.sense()
        f = controller.force(length, rate, reference.l[i], reference.ld[i],
                             reference.f_ff[i] if use_feedforward else None)
        leg_error[i] = reference.l[i] - length
        pos_error[i] = reference.x[i, :3] - machine.x[:3]
        ang_error[i] = reference.x[i, 3:] - machine.x[3:]
        forces[i] = f
        if i + 1 < n and machine.step(f, wrench) & MachineStatus.FAULT:
            last = i + 1
            break
    wall = time.perf_counter() - start
    events = [f't={e.t:.4f} s leg {e.leg} {"at" if e.arrived else "left"} {e.side}'
              for e in machine.events]
    return Run(case, name, reference.t[:last], leg_error[:last], pos_error[:last],
               ang_error[:last], forces[:last], machine.status, events, wall)


def run_study(out_dir: Union[str, Path], cases: str = 'abc',
              model_error: Union[str, ModelErrorSpec, None] = None,
              gains: Optional[PDGains] = None, dt: float = 1e-3,
              duration: float = DURATION, bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
              model: Optional[Model] = None, method: str = 'rk4', overwrite: bool = False,
              progress: Optional[Progress] = None) -> Dict[str, object]:
    """
    Run the study and write summary.json, tracking.csv, tracking.png in ``out_dir``.

    ``model`` is the true machine (default: the paper's); ``gains`` default to
    ``default_gains(model, bandwidth_hz)``; ``model_error`` is a ``ModelErrorSpec`` or
    its text form (``parse_model_error``). Returns the summary. Raises StudyError for a
    bad setting and StudyOutputError when an output exists and not ``overwrite``.
    """
    out = Path(out_dir)
    spec = parse_model_error(model_error)
    cases = _check_cases(cases)
    if not (dt > 0.0 and math.isfinite(dt)) or not (duration > 0.0 and math.isfinite(duration)):
        raise StudyError(f'dt and duration must be > 0 (got {dt}, {duration})')
    if out.exists() and not out.is_dir():
        raise StudyOutputError(f'{out}: exists and is not a folder')
    for name in OUTPUTS:
        if (out / name).exists() and not overwrite:
            raise StudyOutputError(f'{out / name}: exists (overwrite it with --force)')
    say = progress or (lambda text: None)
    true_model = default_model() if model is None else model
    gains = default_gains(true_model, bandwidth_hz) if gains is None else gains
    controller = JointPDController(gains)
    wrong = [(spec.label(s), perturbed_model(true_model, s, spec.com)) for s in spec.scales]
    feedforwards: List[Tuple[str, Optional[Model]]] = [('pd', None), ('pd+ff', true_model)]
    feedforwards += wrong
    try:
        t = sample_times(1.0 / dt, duration)
    except ValueError as exc:
        raise StudyError(f'--dt {dt:g} s over {duration:g} s: {exc}') from exc
    x, xd, xdd = circle_trajectory(t)
    runs: List[Run] = []
    started = time.perf_counter()
    total = len(cases) * len(feedforwards)
    for case in cases:
        load = LOAD_CASES[case]
        wrench = Wrench(load.force, load.moment)
        for name, model_ff in feedforwards:
            reference = plan(true_model, t, x, xd, xdd, model_ff,
                             load.force, load.moment)
            machine = SimulatedMachine(true_model, x[0], xd[0], t=float(t[0]), dt=dt,
                                       method=method)
            run = simulate_run(machine, controller, reference, wrench, case, name,
                               model_ff is not None)
            runs.append(run)
            say(f'[{len(runs)}/{total}] case {case} {name}: leg error rms '
                f'{_rms(run.leg_error) * 1e6:.2f} um, position rms '
                f'{_rms(np.linalg.norm(run.position_error, axis=1)) * 1e6:.2f} um, '
                f'status {run.status_name} ({run.t.size} of {t.size} samples, '
                f'{run.wall_time:.1f} s)')
    wall = time.perf_counter() - started
    summary = _summary(runs, cases, spec, gains, dt, duration, bandwidth_hz, method, wall)
    out.mkdir(parents=True, exist_ok=True)
    _write(out, runs, summary)
    return summary


def _check_cases(cases: str) -> str:
    unknown = sorted(set(cases) - set(LOAD_CASES))
    if unknown or not cases:
        raise StudyError(f'unknown load case(s) {"".join(unknown)!r}; choose from '
                         + ', '.join(sorted(LOAD_CASES)))
    return ''.join(sorted(set(cases)))


def _summary(runs: List[Run], cases: str, spec: ModelErrorSpec, gains: PDGains, dt: float,
             duration: float, bandwidth_hz: float, method: str,
             wall: float) -> Dict[str, object]:
    by = {(r.case, r.name): r.summary() for r in runs}
    faulted = {(r.case, r.name) for r in runs if r.faulted}
    ratios: Dict[str, Dict[str, Optional[Dict[str, Optional[float]]]]] = {}
    for case in cases:
        pd = by[(case, 'pd')]
        ratios[case] = {}
        for (c, name), s in by.items():
            if c != case or name == 'pd':
                continue
            if (case, 'pd') in faulted or (case, name) in faulted:
                ratios[case][name] = None  # no figure from a run that stopped early
                continue
            ratios[case][name] = {
                key: _ratio(pd[f'{key}_m'], s[f'{key}_m'])  # type: ignore[arg-type]
                for key in ('leg_error_rms', 'leg_error_peak', 'position_error_rms',
                            'position_error_peak', 'leg_error_rms_second_half',
                            'position_error_rms_second_half')}
    simulated = sum(float(r.t[-1] - r.t[0]) for r in runs)
    steps = sum(r.t.size - 1 for r in runs)
    return {
        'settings': {
            'cases': cases, 'dt_s': dt, 'duration_s': duration, 'method': method,
            'bandwidth_hz': bandwidth_hz, 'kp_N_per_m': list(gains.kp),
            'kd_Ns_per_m': list(gains.kd),
            'model_error': {'mass_inertia_scales': list(spec.scales),
                            'platform_com_shift_m': list(spec.com)},
            'trajectory': 'X = 0.15 cos 2t, Y = 0.15 sin 2t, Z = 0.98 m, alpha = beta = 0',
        },
        'status': 'FAULT' if faulted else 'OK',
        'faulted_runs': [f'case {c} {name}' for c, name in sorted(faulted)],
        'runs': list(by.values()),
        'improvement_over_pd': ratios,
        'timing': {'wall_time_s': wall, 'simulated_time_s': simulated, 'steps': steps,
                   'step_cost_s': wall / max(steps, 1),
                   'real_time_factor': simulated / wall if wall > 0 else None},
    }


def _ratio(a: float, b: float) -> Optional[float]:
    """Return a / b, or None (JSON null) when b is 0."""
    return a / b if b > 0.0 else None


def _write(out: Path, runs: List[Run], summary: Dict[str, object]) -> None:
    try:
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        with open(out / 'tracking.csv', 'w', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(['case', 'run', 't_s'] + [f'e_l{k}_m' for k in range(1, 6)]
                       + ['e_x_m', 'e_y_m', 'e_z_m', 'e_alpha_rad', 'e_beta_rad']
                       + [f'f{k}_N' for k in range(1, 6)])
            for r in runs:
                for i in range(r.t.size):
                    w.writerow([r.case, r.name, f'{r.t[i]:.6f}']
                               + [f'{v:.6e}' for v in r.leg_error[i]]
                               + [f'{v:.6e}' for v in r.position_error[i]]
                               + [f'{v:.6e}' for v in r.angle_error[i]]
                               + [f'{v:.3f}' for v in r.force[i]])
        plot_tracking(out / 'tracking.png', runs)
    except (OSError, ValueError) as exc:
        raise StudyOutputError(f'cannot write the study outputs in {out}: {exc}') from exc


def plot_tracking(path: Path, runs: List[Run]) -> None:
    """Draw |e_l|max and |e_p| against time, one row per case, one line per run."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cases = sorted({r.case for r in runs})
    fig = Figure(figsize=(11.0, 3.2 * len(cases) + 0.8), dpi=100)
    FigureCanvasAgg(fig)
    axes = np.atleast_2d(fig.subplots(len(cases), 2, sharex=True, squeeze=False))
    styles = ['-', '--', '-.', ':', (0, (5, 1, 1, 1))]
    for row, case in enumerate(cases):
        ax_l, ax_p = axes[row]
        lows = []
        for j, r in enumerate(run for run in runs if run.case == case):
            kw = {'linestyle': styles[j % len(styles)], 'linewidth': 1.4, 'label': r.name}
            e_l = np.abs(r.leg_error).max(axis=1)
            e_p = np.linalg.norm(r.position_error, axis=1)
            ax_l.semilogy(r.t, np.maximum(e_l, 1e-15), **kw)
            ax_p.semilogy(r.t, np.maximum(e_p, 1e-15), **kw)
            settled = r.t >= r.t[0] + 0.02 * (r.t[-1] - r.t[0])  # not the zero start
            if settled.any():
                lows += [e_l[settled].min(), e_p[settled].min()]
        low = min([v for v in lows if v > 0.0], default=1e-9)
        ax_l.set_ylabel(f'case ({case})\nmax_k |l_des - l| (m)')
        ax_p.set_ylabel('|p_des - p| (m)')
        for ax in (ax_l, ax_p):
            ax.set_ylim(bottom=10.0 ** math.floor(math.log10(low)))
            ax.grid(True, which='both', alpha=0.3)
    axes[0][1].legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                      fontsize='small')
    for ax in axes[-1]:
        ax.set_xlabel('time t (s)')
    fig.suptitle('Closed-loop tracking of the circle: joint PD, with and without '
                 'inverse-dynamics feedforward')
    height = fig.get_figheight()  # margins in inches, so one case has room for the labels
    fig.subplots_adjust(left=0.09, right=0.78, top=1.0 - 0.45 / height, bottom=0.55 / height,
                        hspace=0.12, wspace=0.28)
    fig.savefig(str(path), format='png', metadata={'Software': None})
