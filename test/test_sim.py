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
"""The simulated machine: integrators, energy, end stops, PD + feedforward, the study."""

import csv
import json
from pathlib import Path
from typing import Callable

import numpy as np
from pm5dyn_ros.core import inverse_dynamics, Model, ModelError
from pm5dyn_ros.core.forward import forward_dynamics, kinetic_energy, potential_energy
from pm5dyn_ros.offline.cli.closedloop import main as cli_main
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES, sample_times
from pm5dyn_ros.sim import (
    ControlError, default_gains, effective_masses, IntegratorError, JointPDController,
    MachineStatus, PDGains, plan, rk4_step, semi_implicit_euler_step, Side, simulate,
    SimulatedMachine, Wrench,
)
from pm5dyn_ros.sim.closedloop import (
    ModelErrorSpec, parse_model_error, perturbed_model, run_study, StudyError,
    StudyOutputError,
)
import pytest

#: A pose with room below it (every leg ~0.2 m above stroke_min), slightly tilted.
RAISED = np.array([0.02, -0.01, 1.15, 0.05, -0.03])


def _energy(model: Model, x: np.ndarray, xd: np.ndarray) -> float:
    return kinetic_energy(model, x, xd) + potential_energy(model, x)


def _zero(t: float, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
    return np.zeros(5)


# --------------------------------------------------------------------------------------
# Integrators
# --------------------------------------------------------------------------------------
def test_integrator_orders_on_an_oscillator() -> None:
    """RK4's global error falls as dt^4, semi-implicit Euler's as dt (x'' = -x)."""
    def accel(t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return -x

    for step, order in ((rk4_step, 4), (semi_implicit_euler_step, 1)):
        errors = []
        for n in (50, 100, 200):
            dt = 2.0 / n
            x, v = np.array([1.0]), np.array([0.0])
            for i in range(n):
                x, v = step(accel, i * dt, x, v, dt)
            errors.append(abs(x[0] - np.cos(2.0)))
        rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert np.all(np.abs(rates - order) < 0.2), (step.__name__, rates)


def test_simulate_rejects_bad_settings(model: Model) -> None:
    """An unknown method or a non-positive step is an IntegratorError."""
    with pytest.raises(IntegratorError):
        simulate(model, _zero, model.home_pose, np.zeros(5), 1e-3, 1, method='euler')
    with pytest.raises(IntegratorError):
        simulate(model, _zero, model.home_pose, np.zeros(5), 0.0, 1)


# --------------------------------------------------------------------------------------
# (a) Energy
# --------------------------------------------------------------------------------------
def test_free_fall_conserves_energy_rk4_order_4(model: Model) -> None:
    """
    Gravity, no friction, f = 0, from rest: E_kin + V is constant; RK4 drift ~ dt^4.

    Drift |E(T) - E(0)| over T = 0.12 s (no leg reaches a stop) for dt = 8, 4, 2, 1 ms,
    with E_kin = 1/2 xd^T M_x xd (checked against the Newton-Euler reference in
    test_forward) and V = -g . sum m c.
    """
    drifts = {}
    for dt in (8e-3, 4e-3, 2e-3, 1e-3):
        tr = simulate(model, _zero, RAISED, np.zeros(5), dt, int(round(0.12 / dt)))
        assert tr.status == 0 and tr.t[-1] == pytest.approx(0.12)
        e = np.array([_energy(model, x, v) for x, v in zip(tr.x, tr.xd)])
        drifts[dt] = float(np.abs(e - e[0]).max())
        assert kinetic_energy(model, tr.x[-1], tr.xd[-1]) > 50.0  # it really moved
    print('rk4_energy_drift_J', drifts)  # the reported figures (pytest -s)
    values = [drifts[dt] for dt in sorted(drifts, reverse=True)]
    ratios = np.array(values[:-1]) / np.array(values[1:])
    assert np.all(ratios > 12.0), (drifts, ratios)       # 2^4 = 16 per halving
    assert drifts[1e-3] < 1e-10                          # J, of ~2000 J


def test_free_fall_semi_implicit_euler_first_order(model: Model) -> None:
    """The semi-implicit Euler's energy error is first order: it halves with dt."""
    drifts = {}
    for dt in (4e-3, 2e-3, 1e-3):
        tr = simulate(model, _zero, RAISED, np.zeros(5), dt, int(round(0.12 / dt)),
                      method='semi_implicit_euler')
        e = np.array([_energy(model, x, v) for x, v in zip(tr.x, tr.xd)])
        drifts[dt] = float(np.abs(e - e[0]).max())
    print('semi_implicit_euler_energy_drift_J', drifts)  # the reported figures (pytest -s)
    assert drifts[4e-3] / drifts[2e-3] == pytest.approx(2.0, rel=0.1)
    assert drifts[2e-3] / drifts[1e-3] == pytest.approx(2.0, rel=0.1)


def test_conservative_leg_forces_conserve_energy(model: Model) -> None:
    """
    Leg forces f0 - K (l - l0) conserve T + V + 1/2 sum K (l - l0)^2 - f0 . l.

    Checks the power of the actuator forces, sum f l_dot, in the forward dynamics: 1 s of
    oscillation about the home pose (f0 holds it against gravity; K from a 10 Hz
    bandwidth). RK4 is not symplectic: on an oscillation it loses ~(w dt)^6 / 72 of the
    energy per step, so the drift over 1 s falls as dt^5.
    """
    home = np.array(model.home_pose)
    rest = inverse_dynamics(model, home, np.zeros(5), np.zeros(5))
    l0, f0 = rest.l, rest.f
    k = np.array(default_gains(model, 10.0).kp)

    def lengths(x: np.ndarray) -> np.ndarray:
        return inverse_dynamics(model, x, np.zeros(5), np.zeros(5)).l

    def spring(t: float, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        return f0 - k * (lengths(x) - l0)

    drifts = {}
    for dt in (2e-3, 1e-3):
        tr = simulate(model, spring, home + np.array([0.01, 0.0, 0.02, 0.0, 0.01]),
                      np.zeros(5), dt, int(round(1.0 / dt)))
        assert tr.status == 0
        stored = [0.5 * np.sum(k * (lengths(x) - l0) ** 2) - f0 @ lengths(x) for x in tr.x]
        e = np.array([_energy(model, x, v) for x, v in zip(tr.x, tr.xd)]) + stored
        swing = np.ptp([kinetic_energy(model, x, v) for x, v in zip(tr.x, tr.xd)])
        assert swing > 10.0
        drifts[dt] = float(np.abs(e - e[0]).max())
    print('rk4_spring_energy_drift_J', drifts)  # the reported figures (pytest -s)
    assert drifts[1e-3] < 1e-5 * swing
    assert drifts[2e-3] / drifts[1e-3] > 16.0


# --------------------------------------------------------------------------------------
# (b) The first step of a fall
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize('method', ['rk4', 'semi_implicit_euler'])
def test_fall_from_home_starts_as_fd_predicts(model: Model, method: str) -> None:
    """
    x(dt) = x0 + 1/2 xdd0 dt^2 + O(dt^4), xd(dt) = xdd0 dt + O(dt^2), xdd0 = FD(home).

    From rest and without friction the jerk is zero (the velocity terms are quadratic in
    xd), so RK4's deviation from the parabola falls as dt^4. The semi-implicit Euler's
    first step is x0 + xdd0 dt^2 exactly (its known O(dt^2) position offset).
    """
    home = np.array(model.home_pose)
    xdd0 = forward_dynamics(model, home, np.zeros(5), np.zeros(5)).xdd
    errors = []
    for dt in (2e-3, 1e-3):
        machine = SimulatedMachine(model, dt=dt, method=method)
        assert machine.step(np.zeros(5)) == MachineStatus.OK
        assert np.abs(machine.xd - xdd0 * dt).max() <= 50.0 * dt ** 2
        if method == 'rk4':
            errors.append(np.abs(machine.x - home - 0.5 * xdd0 * dt ** 2).max())
        else:
            assert np.abs(machine.x - home - xdd0 * dt ** 2).max() <= 1e-15
    if errors:
        assert errors[1] <= 50.0 * 1e-3 ** 4
        assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.15)  # O(dt^4)


def test_machine_matches_simulate_in_free_motion(model: Model) -> None:
    """Without stops, the machine is the plain integrator (same RK4, same dynamics)."""
    tr = simulate(model, _zero, RAISED, np.zeros(5), 1e-3, 50)
    machine = SimulatedMachine(model, RAISED)
    for _ in range(50):
        machine.step(np.zeros(5))
    assert np.abs(machine.x - tr.x[-1]).max() <= 1e-13
    assert machine.t == pytest.approx(0.05)


# --------------------------------------------------------------------------------------
# (c) End stops
# --------------------------------------------------------------------------------------
def test_falling_onto_the_lower_stops(model: Model) -> None:
    """With f = 0 from home the legs hit stroke_min: flagged, held, pushed; never NaN."""
    machine = SimulatedMachine(model)
    energy = [sum(machine.energy())]
    held_lengths = []
    for _ in range(400):
        status = machine.step(np.zeros(5))
        assert np.isfinite(machine.x).all() and np.isfinite(machine.xd).all()
        energy.append(sum(machine.energy()))
        length, rate = machine.sense()
        for k in np.flatnonzero(machine.stops):
            held_lengths.append(length[k] - model.stroke_min[k])
            assert abs(rate[k]) < 1e-9
            assert machine.stop_force[k] >= 0.0  # a lower stop pushes (extends)
        assert np.all(length >= np.asarray(model.stroke_min) - 1e-12)
    assert status & MachineStatus.END_STOP and not status & MachineStatus.FAULT
    arrived = [e for e in machine.events if e.arrived]
    assert arrived and all(e.side == 'min' and e.speed < 0.0 for e in arrived)
    assert arrived[0].leg == 1 and 0.1 < arrived[0].t < 0.2
    assert set(np.flatnonzero(machine.stops == Side.MIN) + 1) <= {e.leg for e in arrived}
    assert np.abs(held_lengths).max() < 1e-12
    # Inelastic stops lose energy, never create it; held, the motion conserves it.
    e = np.array(energy)
    assert np.all(np.diff(e) < 1e-6)
    assert e[-1] < e[0] - 1.0


def test_pushing_into_the_upper_stops_and_back(model: Model) -> None:
    """Large forces drive the legs to stroke_max (held); pulling releases them."""
    machine = SimulatedMachine(model)
    up = inverse_dynamics(model, model.home_pose, np.zeros(5), np.zeros(5)).f + 3000.0
    for _ in range(600):
        machine.step(up)
        assert np.isfinite(machine.x).all()
    length, _ = machine.sense()
    at_max = np.flatnonzero(machine.stops == Side.MAX)
    assert at_max.size >= 1
    assert np.abs(length[at_max] - np.asarray(model.stroke_max)[at_max]).max() < 1e-12
    assert all(machine.stop_force[k] <= 0.0 for k in at_max)
    assert any(e.side == 'max' and e.arrived for e in machine.events)
    for _ in range(100):
        machine.step(-up)
    assert any(e.side == 'max' and not e.arrived for e in machine.events)
    assert not (machine.stops == Side.MAX).any()
    assert np.isfinite(machine.x).all()


def test_machine_input_checks(model: Model) -> None:
    """Bad forces or initial states are rejected with ValueError, not simulated."""
    machine = SimulatedMachine(model)
    with pytest.raises(ValueError):
        machine.step([np.nan] * 5)
    with pytest.raises(ValueError):
        SimulatedMachine(model, [0.0, 0.0, 1.5, 0.0, 0.0])
    with pytest.raises(ValueError):
        SimulatedMachine(model, dt=0.0)


# --------------------------------------------------------------------------------------
# Control
# --------------------------------------------------------------------------------------
def test_default_gains_follow_the_mass_matrix(model: Model) -> None:
    """Kp = m w^2, Kd = 2 zeta m w with m = 1 / (M_l^-1)_kk; the closed loop is stable."""
    m = effective_masses(model)
    assert np.all((m > 10.0) & (m < 100.0))
    gains = default_gains(model, 20.0, 1.0)
    w = 2.0 * np.pi * 20.0
    assert np.allclose(gains.kp, m * w * w) and np.allclose(gains.kd, 2.0 * m * w)
    with pytest.raises(ControlError):
        default_gains(model, -1.0)
    with pytest.raises(ControlError):
        PDGains((1.0,) * 4, (1.0,) * 5)
    pd = JointPDController(PDGains((2.0,) * 5, (3.0,) * 5))
    f = pd.force(np.ones(5), np.zeros(5), np.ones(5) * 1.5, np.ones(5), np.ones(5) * 10.0)
    assert np.allclose(f, 2.0 * 0.5 + 3.0 + 10.0)


def test_plan_rejects_an_unreachable_trajectory(model: Model) -> None:
    """A desired motion outside the strokes is a ControlError, not NaN forces."""
    t = np.array([0.0, 0.1])
    x = np.array([model.home_pose, [0.0, 0.0, 1.5, 0.0, 0.0]])
    with pytest.raises(ControlError):
        plan(model, t, x, np.zeros_like(x), np.zeros_like(x), model)


def _track(model: Model, model_ff, case: str, duration: float) -> float:
    t = sample_times(1000.0, duration)
    x, xd, xdd = circle_trajectory(t)
    load = LOAD_CASES[case]
    ref = plan(model, t, x, xd, xdd, model_ff, load.force, load.moment)
    machine = SimulatedMachine(model, x[0], xd[0])
    pd = JointPDController(default_gains(model))
    worst = 0.0
    for i in range(t.size - 1):
        length, rate = machine.sense()
        worst = max(worst, float(np.abs(ref.l[i] - length).max()))
        machine.step(pd.force(length, rate, ref.l[i], ref.ld[i],
                              ref.f_ff[i] if model_ff is not None else None),
                     Wrench(load.force, load.moment))
        assert not machine.status
    return worst


@pytest.mark.parametrize('case', ['b'])
def test_feedforward_improves_tracking(model: Model, case: str) -> None:
    """Exact feedforward cuts the PD error > 100x; a 20 % wrong model much less."""
    pd_alone = _track(model, None, case, 0.4)
    exact = _track(model, model, case, 0.4)
    wrong = _track(model, perturbed_model(model, 1.2, (0.01, 0.0, 0.0)), case, 0.4)
    assert pd_alone > 1e-3            # m: PD alone carries gravity as a position error
    assert exact < 1e-5
    assert pd_alone / exact > 100.0
    assert exact < wrong < pd_alone


def test_model_error_spec_and_perturbed_model(model: Model) -> None:
    """The spec text parses; the wrong model scales masses and inertias, moves the CoM."""
    assert parse_model_error('mass=0.8,1.2;com=0.01') == ModelErrorSpec((0.8, 1.2),
                                                                        (0.01, 0.0, 0.0))
    assert parse_model_error('com=0,0.005,0') == ModelErrorSpec((0.8, 1.2), (0.0, 0.005, 0.0))
    assert parse_model_error('none').scales == ()
    for bad in ('mass=', 'mass=-1', 'com=1,2', 'inertia=2', 'mass=nan'):
        with pytest.raises(StudyError):
            parse_model_error(bad)
    wrong = perturbed_model(model, 0.8, (0.01, 0.0, 0.0))
    assert wrong.platform.mass == pytest.approx(0.8 * model.platform.mass)
    assert wrong.ups_piston.inertia[0] == pytest.approx(0.8 * model.ups_piston.inertia[0])
    assert wrong.platform_com == pytest.approx((0.01, 0.0, 0.0))
    assert wrong.stroke_min == model.stroke_min and wrong.base_joints == model.base_joints


# --------------------------------------------------------------------------------------
# The study and its command line
# --------------------------------------------------------------------------------------
def test_run_study_writes_its_outputs(tmp_path: Path) -> None:
    """summary.json, tracking.csv and tracking.png, with the figures of every run."""
    out = tmp_path / 'study'
    lines = []
    summary = run_study(out, cases='ac', duration=0.2, progress=lines.append)
    assert len(lines) == 8
    doc = json.loads((out / 'summary.json').read_text())
    assert doc == json.loads(json.dumps(summary))
    names = [(r['case'], r['run']) for r in doc['runs']]
    assert ('a', 'pd') in names and ('c', 'pd+ff') in names
    assert ('a', 'pd+ff(mass x0.8, com +10 mm)') in names
    for r in doc['runs']:
        assert r['status'] == 'OK' and r['samples'] == 201
        for key in ('leg_error_rms_m', 'leg_error_peak_m', 'position_error_rms_m',
                    'position_error_peak_m', 'force_rms_N'):
            assert np.isfinite(r[key]) and r[key] >= 0.0
    assert doc['improvement_over_pd']['a']['pd+ff']['leg_error_rms'] > 100.0
    with open(out / 'tracking.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 * 201 and rows[0]['case'] == 'a'
    assert (out / 'tracking.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    with pytest.raises(StudyOutputError):
        run_study(out, cases='a', duration=0.01)
    run_study(out, cases='a', duration=0.01, model_error='none', overwrite=True)
    assert len(json.loads((out / 'summary.json').read_text())['runs']) == 2
    with pytest.raises(StudyError):
        run_study(tmp_path / 'x', cases='z', duration=0.01)


def test_cli_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """0 on success, 5 when outputs exist without --force, 2 for bad options."""
    run: Callable = cli_main
    args = ['--out', str(tmp_path), '--cases', 'c', '--duration', '0.02', '--quiet']
    assert run(args) == 0
    assert 'real-time factor' in capsys.readouterr().out
    assert run(args) == 5
    assert 'exists' in capsys.readouterr().err
    assert run(args + ['--force', '--kp', '1e5', '--kd', '2e3,2e3,2e3,2e3,2e3',
                       '--model-error', 'mass=0.9;com=0,0,0.01', '--method',
                       'semi_implicit_euler']) == 0
    doc = json.loads((tmp_path / 'summary.json').read_text())
    assert doc['settings']['kp_N_per_m'] == [1e5] * 5
    assert doc['settings']['method'] == 'semi_implicit_euler'
    for bad in (['--cases', 'x'], ['--model-error', 'mass=0'], ['--dt', '0'],
                ['--kp', '1,2'], ['--bandwidth', '-3']):
        with pytest.raises(SystemExit) as exc:
            run(['--out', str(tmp_path / 'y')] + bad)
        assert exc.value.code == 2


def test_a_faulted_study_is_no_success(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A 0.1 s step diverges: exit 11, FAULT in progress and summary, no ratio from it."""
    args = ['--out', str(tmp_path), '--cases', 'b', '--dt', '0.1', '--duration', '1.0']
    assert cli_main(args) == 11
    captured = capsys.readouterr()
    progress = [line for line in captured.err.splitlines() if '] case b' in line]
    assert len(progress) == 4 and all('status FAULT' in line for line in progress)
    assert 'error: faulted' in captured.err and 'status FAULT' in captured.out
    doc = json.loads((tmp_path / 'summary.json').read_text())
    assert doc['status'] == 'FAULT' and 'case b pd' in doc['faulted_runs']
    assert all(r['status'] == 'FAULT' and r['samples'] < 11 for r in doc['runs'])
    assert doc['improvement_over_pd']['b'] == dict.fromkeys(
        ('pd+ff', 'pd+ff(mass x0.8, com +10 mm)', 'pd+ff(mass x1.2, com +10 mm)'))


def test_a_sound_study_reports_ok(tmp_path: Path) -> None:
    """The same command at 1 ms: every run OK, the summary OK, ratios computed."""
    summary = run_study(tmp_path, cases='b', duration=0.05, model_error='none')
    assert summary['status'] == 'OK' and summary['faulted_runs'] == []
    assert summary['improvement_over_pd']['b']['pd+ff'] is not None  # type: ignore[index]


def test_machine_rejects_a_bad_overtravel(model: Model) -> None:
    """The overtravel is >= 0, and the widened plant model is validated (stroke_min > 0)."""
    with pytest.raises(ValueError):
        SimulatedMachine(model, overtravel=-0.01)
    with pytest.raises(ModelError):
        SimulatedMachine(model, overtravel=1.0)
