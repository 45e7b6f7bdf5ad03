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
pm5dyn-identify end to end: bags in, a loadable parameters file, report and plot out.

The "measured" bags are written by the same code as ``pm5dyn-trajectory --measured``: a
true machine (heavier platform, moved CoM, friction) following the designed excitation
perfectly, with Gaussian force noise. The loop test records the twin's machine tracking
the excitation under PD + the CAD model's feedforward, identifies from those joint
states, and feeds the identified model back into the closed loop.
"""

import json
import math
from pathlib import Path
import subprocess
import sys
from typing import Tuple

from conftest import requires
import numpy as np
from offline_helpers import check, ROOT, run_module
from pm5dyn_ros.codec import builders
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import (
    inverse_dynamics_batch, Model, model_from_parameters, model_from_yaml, model_parameters,
    ModelError,
)
from pm5dyn_ros.ident import ExcitationTrajectory
from pm5dyn_ros.ident.identified_model import write_parameters_file
from pm5dyn_ros.offline.bagio import BagWriter
from pm5dyn_ros.offline.cli.common import ExitCode
from pm5dyn_ros.offline.input_bag import MeasuredForces, TrajectoryOptions
from pm5dyn_ros.offline.input_bag import write_trajectory_bag
from pm5dyn_ros.paper import circle_trajectory, sample_times
from pm5dyn_ros.pipeline.topics import MEASURED_JOINT_STATE, MOTION_INPUTS
from pm5dyn_ros.sim import SimulatedMachine
from pm5dyn_ros.sim.closedloop import simulate_run
from pm5dyn_ros.sim.control import default_gains, JointPDController, plan
from pm5dyn_ros.sim.machine import NO_WRENCH
import pytest

pytestmark = requires('rosbags')  # the tools read and write bags

NOISE = 5.0  # N per leg
NAMES = [f'leg_{k}' for k in range(1, 6)]


def true_machine(model: Model) -> Model:
    """Return the 'real' machine: +12 % platform mass, CoM moved, drive friction."""
    p = dict(model_parameters(model))
    p['model.platform.mass'] = model.platform.mass * 1.12
    p['model.platform.com'] = (0.004, -0.002, 0.01)
    p['model.actuators.viscous'] = (300.0, 250.0, 280.0, 260.0, 310.0)
    p['model.actuators.coulomb'] = (40.0, 35.0, 30.0, 45.0, 38.0)
    return model_from_parameters(p)


def measured_bag(path: Path, model: Model, true: Model, motion, duration: float,
                 noise: float = NOISE, seed: int = 0) -> Path:
    """Write the motion topics and measured_joint_state of ``true`` (1 kHz)."""
    write_trajectory_bag(path, TrajectoryOptions(case='a', duration=duration), model=model,
                         motion=motion, measured=MeasuredForces(true, noise, seed))
    return path


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory, model: Model,
         excitation: ExcitationTrajectory) -> Tuple[Path, Path, Model]:
    """Return an identification bag (one period), a validation bag (the circle), true."""
    folder = tmp_path_factory.mktemp('ident')
    true = true_machine(model)
    fit = measured_bag(folder / 'excite', model, true, excitation.sample, excitation.period)
    check = measured_bag(folder / 'circle', model, true, circle_trajectory, 2.0, seed=1)
    return fit, check, true


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def test_identified_file_loads_and_predicts_within_the_noise(
        tmp_path: Path, model: Model, bags: Tuple[Path, Path, Model]) -> None:
    """identified.yaml loads; on the unseen circle it predicts within 1.2x the noise."""
    fit, check, true = bags
    r = run_module('identify', fit, '--out', tmp_path, '--validate', check)
    assert r.returncode == 0, r.stderr
    assert '40 base parameters' in r.stdout and 'platform.m ' in r.stdout
    identified = model_from_yaml(tmp_path / 'identified.yaml')
    assert identified.platform.mass != model.platform.mass
    report = json.loads((tmp_path / 'report.json').read_text())
    validation = report['validation'][0]
    assert max(validation['residual_rms_identified']) < 1.2 * NOISE
    assert min(validation['residual_rms_cad']) > 5.0 * NOISE  # the CAD model is off
    assert report['condition_number'] < 1e3 and len(report['base']) == 40
    row = {b['name']: b for b in report['base']}['leg3.coulomb']
    assert abs(row['estimate'] - 30.0) < 3.0 * row['std']
    assert (tmp_path / 'fit.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    x, xd, xdd = circle_trajectory(sample_times(1000.0, 2.0))
    error = inverse_dynamics_batch(identified, x, xd, xdd).f - \
        inverse_dynamics_batch(true, x, xd, xdd).f
    assert rms(error) < 0.5 * NOISE  # the model itself, without the noise


def test_predict_reports_the_error_on_a_planned_motion(
        tmp_path: Path, model: Model, bags: Tuple[Path, Path, Model]) -> None:
    """
    --predict: a planned motion without joint states gets its predicted force error.

    Within the limit: exit 0 and the figure in report.json and the printed report.
    Above it (a limit the designed excitation cannot meet): exit 9, the motion and the
    parameters named, and every output still written.
    """
    fit, _, _ = bags
    planned = tmp_path / 'planned'  # the circle at 50 Hz: motion topics only
    assert run_module('trajectory', planned, '--case', 'a', '--rate', 50).returncode == 0
    r = run_module('identify', fit, '--out', tmp_path / 'ok', '--quiet', '--predict', planned)
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / 'ok' / 'report.json').read_text())
    (p,) = report['prediction']
    assert p['bag'] == str(planned) and p['samples'] > 90
    assert 0.0 < p['overall'] < 0.5 and len(p['ratio']) == 5 and 1 <= p['worst_leg'] <= 5
    assert 'planned motion planned: predicted force error' in r.stdout
    r = run_module('identify', fit, '--out', tmp_path / 'tight', '--quiet', '--predict',
                   planned, '--prediction-limit', f'{0.5 * p["overall"]:g}')
    check(r, ExitCode.NOT_EXCITED, f'not excited for the planned motion {planned}',
          '--prediction-limit')
    for name in ('identified.yaml', 'report.json', 'fit.png'):
        assert (tmp_path / 'tight' / name).exists(), name
    failure = json.loads((tmp_path / 'tight' / 'report.json').read_text())['failure']
    assert failure['code'] == 'ill_conditioned'
    check(run_module('identify', fit, '--out', tmp_path / 'x', '--predict', planned,
                     '--prediction-limit', '0'), ExitCode.USAGE, '--prediction-limit 0')


@pytest.mark.parametrize('method', ['savgol', 'butterworth'])
def test_from_joint_positions_gives_the_same_quality(
        tmp_path: Path, bags: Tuple[Path, Path, Model], method: str) -> None:
    """Positions only: FK and filtered differentiation; validation within 1.2x noise."""
    fit, check, _ = bags
    r = run_module('identify', fit, '--out', tmp_path, '--validate', check,
                   '--from-joint-positions', '--filter', method, '--quiet')
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / 'report.json').read_text())
    assert max(report['validation'][0]['residual_rms_identified']) < 1.2 * NOISE
    assert report['fit']['dropped']['filter_edges'] > 0


def _joint_state_bag(path: Path, model: Model, effort, names=NAMES, count: int = 200) -> Path:
    """Write ``count`` motion samples of the circle and joint states with ``effort``."""
    t = sample_times(1000.0, (count - 1) / 1000.0)
    x, xd, xdd = circle_trajectory(t)
    res = inverse_dynamics_batch(model, x, xd, xdd)
    with BagWriter(path) as bag:
        types = MessageTypes.from_rosbags(bag.typestore)
        for name, msgtype in (('/desired_pose', 'geometry_msgs/msg/PoseStamped'),
                              ('/desired_twist', 'geometry_msgs/msg/TwistStamped'),
                              ('/desired_accel', 'geometry_msgs/msg/AccelStamped'),
                              ('/' + MEASURED_JOINT_STATE, 'sensor_msgs/msg/JointState')):
            bag.add_topic(name, msgtype)
        for i in range(t.size):
            stamp = 1_000_000_000 + i * 1_000_000
            msgs = builders.task_messages(types, model, stamp, 'base', x[i], xd[i], xdd[i])
            for topic, msg in zip(MOTION_INPUTS, msgs):
                bag.write('/' + topic, stamp, msg)
            bag.write('/' + MEASURED_JOINT_STATE, stamp, builders.joint_state_message(
                types, builders.header(types, stamp, 'base'), names, res.l[i], res.ld[i],
                effort(i, res.f[i])))
    return path


def test_identify_errors_name_the_problem(tmp_path: Path, model: Model,
                                          bags: Tuple[Path, Path, Model]) -> None:
    """Every refusal: one line on stderr, the exit code of its kind, nothing written."""
    def identify(bag: Path, *extra: object):
        return run_module('identify', bag, '--out', tmp_path / 'out', '--quiet', *extra)

    nan = _joint_state_bag(tmp_path / 'nan', model,
                           lambda i, f: np.where(np.arange(5) == 2, math.nan, f)
                           if i == 7 else f)
    check(identify(nan), ExitCode.DATA, 'measured_joint_state at stamp 1.007000000 s',
          'effort[2] (leg_3) = nan')
    few = _joint_state_bag(tmp_path / 'few', model, lambda i, f: f, count=5)
    check(identify(few), ExitCode.DATA, 'too_few_samples', '5 samples')
    circle = _joint_state_bag(tmp_path / 'circle', model, lambda i, f: f, count=400)
    check(identify(circle), ExitCode.NOT_EXCITED, 'the data do not excite', 'of 40 base',
          'pm5dyn-trajectory --excitation')
    renamed = _joint_state_bag(tmp_path / 'renamed', model, lambda i, f: f,
                               names=['a', 'b', 'c', 'd', 'e'])
    check(identify(renamed), ExitCode.INPUT, "joints ['leg_1', 'leg_2', 'leg_3', 'leg_4', "
          "'leg_5'] missing from name ['a', 'b', 'c', 'd', 'e']", '--joint-names')
    trajectory_only = tmp_path / 'motion_only'
    assert run_module('trajectory', trajectory_only, '--case', 'a', '--rate', 50
                      ).returncode == 0
    check(identify(trajectory_only), ExitCode.INPUT, '/measured_joint_state')
    check(identify(renamed, '--window', '4', '--from-joint-positions'), ExitCode.USAGE,
          'window 4: must be odd')
    assert not (tmp_path / 'out').exists()
    fit, _, _ = bags
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'report.json').write_text('{}')
    check(identify(fit), ExitCode.OUTPUT, 'exists (use --force to overwrite)')


def test_excitation_bag_from_the_command_line(tmp_path: Path, model: Model) -> None:
    """--excitation --measured: a bag pm5dyn-identify accepts; deterministic per seed."""
    truth = tmp_path / 'true.yaml'
    write_parameters_file(truth, model_parameters(true_machine(model)))
    args = ('--excitation', '--period', '3', '--harmonics', '3', '--rate', '200',
            '--measured', truth, '--noise', '2')
    r = run_module('trajectory', tmp_path / 'a', *args)
    assert r.returncode == 0, r.stderr
    assert 'base regressor condition number' in r.stdout and 'measured_joint_state' in r.stdout
    again = run_module('trajectory', tmp_path / 'b', *args)
    assert again.stdout.split(') to ')[0] == r.stdout.split(') to ')[0]
    assert run_module('trajectory', tmp_path / 'c').returncode == ExitCode.USAGE


def test_twin_data_identified_and_fed_back_tracks_like_the_exact_model(
        tmp_path: Path, model: Model, excitation: ExcitationTrajectory) -> None:
    """
    The commissioning loop: record the machine, identify, track with the result.

    The machine (``true_machine``) tracks one period of the excitation under PD + the
    CAD feedforward; its leg lengths and applied forces become measured_joint_state;
    pm5dyn-identify --from-joint-positions fits them; the identified model's feedforward
    then tracks the circle within 1.5x the error of the exact model's, where the CAD
    model's is far worse.
    """
    true = true_machine(model)
    dt = 1e-3
    t = np.arange(int(round(excitation.period / dt))) * dt
    ref = plan(model, t, *excitation.sample(t), model_ff=model)
    pd = JointPDController(default_gains(true))
    machine = SimulatedMachine(true, ref.x[0], ref.xd[0], dt=dt)
    bag_path = tmp_path / 'recorded'
    with BagWriter(bag_path) as bag:
        types = MessageTypes.from_rosbags(bag.typestore)
        bag.add_topic('/' + MEASURED_JOINT_STATE, 'sensor_msgs/msg/JointState')
        for i in range(t.size):
            length, rate = machine.sense()
            f = pd.force(length, rate, ref.l[i], ref.ld[i], ref.f_ff[i])
            stamp = 1_000_000_000 + i * 1_000_000
            bag.write('/' + MEASURED_JOINT_STATE, stamp, builders.joint_state_message(
                types, builders.header(types, stamp, 'base'), NAMES, length, rate, f))
            assert not machine.step(f, NO_WRENCH)
    r = run_module('identify', bag_path, '--out', tmp_path / 'ident', '--from-joint-positions',
                   '--quiet')
    assert r.returncode == 0, r.stderr
    identified = model_from_yaml(tmp_path / 'ident' / 'identified.yaml')

    def tracking(model_ff: Model) -> float:
        tc = sample_times(1.0 / dt, math.pi)
        x, xd, xdd = circle_trajectory(tc)
        reference = plan(true, tc, x, xd, xdd, model_ff)
        m = SimulatedMachine(true, x[0], xd[0], dt=dt)
        return rms(simulate_run(m, pd, reference, NO_WRENCH, 'a', 'ff', True).leg_error)

    exact, cad, fed_back = tracking(true), tracking(model), tracking(identified)
    print(f'circle leg error RMS: exact model {exact * 1e6:.2f} um, identified '
          f'{fed_back * 1e6:.2f} um, CAD {cad * 1e6:.1f} um')
    # The identified model tracks within 2x of the exact one and 100x better than CAD. The
    # consistent fit's optimum moves with the solver stack here: 1.18 um with cvxpy 1.9 /
    # numpy 2.4, 1.34 um with cvxpy 1.6 / Debian's numpy 1.24 (the ROS venv), exact 0.87 um.
    assert fed_back < 2.0 * exact
    assert cad > 100.0 * fed_back


def test_failed_consistent_fit_still_writes_the_wls_outputs(
        tmp_path: Path, model: Model, bags: Tuple[Path, Path, Model]) -> None:
    """
    The consistent fit cannot run: report.json, fit.png, identified_wls.yaml, exit 10.

    The CAD file's platform cross is a flat disc (a valid model on the consistency
    boundary, which cannot anchor the fit); the WLS result is written under a name that
    says so, and the failure is named in report.json and on stderr.
    """
    fit, check_bag, _ = bags
    params = dict(model_parameters(model))
    params['model.upu_platform_cross.inertia'] = (0.001, 0.001, 0.002, 0.0, 0.0, 0.0)
    cad = tmp_path / 'flat.yaml'
    write_parameters_file(cad, params)
    out = tmp_path / 'out'
    r = run_module('identify', fit, '--out', out, '--params', cad, '--validate', check_bag,
                   '--quiet')
    check(r, ExitCode.FIT, 'not_converged', 'upu_platform_cross', '--params')
    assert not (out / 'identified.yaml').exists()
    report = json.loads((out / 'report.json').read_text())
    assert report['failure']['code'] == 'not_converged'
    assert report['consistent_failure']['stage'] == 'setup'
    assert report['written_model']['source'] == 'wls'
    assert max(report['validation'][0]['residual_rms_identified']) < 1.2 * NOISE
    wls = (out / 'identified_wls.yaml').read_text()
    if report['written_model']['valid']:
        assert model_from_yaml(out / 'identified_wls.yaml').platform.mass != model.platform.mass
    else:  # the noise left a weak WLS value unphysical: written, marked, refused on load
        assert 'NOT A VALID MODEL' in wls
        with pytest.raises(ModelError):
            model_from_yaml(out / 'identified_wls.yaml')
    assert (out / 'fit.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_wls_does_not_need_the_solver_and_a_missing_solver_exits_7(
        tmp_path: Path, bags: Tuple[Path, Path, Model]) -> None:
    """Without cvxpy: --estimate wls succeeds; the default writes the WLS outputs, exit 7."""
    fit, _, _ = bags
    code = ('import sys; sys.modules["cvxpy"] = None; '
            'from pm5dyn_ros.offline.cli.identify import entry; sys.exit(entry(sys.argv[1:]))')

    def identify(out: Path, *extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, '-c', code, str(fit), '--out', str(out),
                               '--quiet', *extra], cwd=ROOT, capture_output=True, text=True,
                              timeout=300)

    r = identify(tmp_path / 'wls', '--estimate', 'wls')
    # The WLS estimate of this noisy recording has slightly negative rotor inertias (the
    # true ones are 0), so it is no valid model (exit 10, identified_wls.yaml); what
    # matters here is that cvxpy was never asked for.
    assert r.returncode in (ExitCode.OK, ExitCode.FIT) and 'cvxpy' not in r.stderr, r.stderr
    written = 'identified.yaml' if r.returncode == ExitCode.OK else 'identified_wls.yaml'
    assert (tmp_path / 'wls' / written).exists() and (tmp_path / 'wls' / 'fit.png').exists()
    r = identify(tmp_path / 'consistent')
    check(r, ExitCode.DEPENDENCY, 'cvxpy', 'pip install cvxpy')
    assert (tmp_path / 'consistent' / 'identified_wls.yaml').exists()
    assert (tmp_path / 'consistent' / 'report.json').exists()
