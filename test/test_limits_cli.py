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
"""The drive limits on the command line: the report, exit code 12, the reported factor."""

from pathlib import Path
import re

from conftest import requires
import numpy as np
from offline_helpers import check, run_module
from pm5dyn_ros.core import default_model, inverse_dynamics_batch
from pm5dyn_ros.offline.cli.common import ExitCode
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
import pytest

pytestmark = requires('rosbags')  # the tools read and write bags


def _params(path: Path, **limits: object) -> Path:
    lines = ['dynamics_node:', '  ros__parameters:', '    model:', '      limits:']
    lines += [f'        {k}: {v}' for k, v in limits.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _peak_force(case: str) -> float:
    t = np.arange(3142) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    load = LOAD_CASES[case]
    res = inverse_dynamics_batch(default_model(), x, xd, xdd, np.tile(load.force, (3142, 1)),
                                 np.tile(load.moment, (3142, 1)))
    return float(np.abs(res.f).max())


def _factor(stderr: str) -> float:
    match = re.search(r'time-scaling factor: s (?:=|<=) ([0-9.e+-]+)', stderr)
    assert match, stderr
    return float(match.group(1))


def test_limits_gate_the_exit_code_and_the_factor_brings_the_run_inside(tmp_path) -> None:
    peak = _peak_force('b')
    below = _params(tmp_path / 'below.yaml', peak_force=[0.999 * peak], speed=[0.105])
    bag = tmp_path / 'circle'
    r = run_module('trajectory', bag, '--case', 'b', '--params', below)
    check(r, ExitCode.LIMITS, 'a drive limit is exceeded (exit code 12)')
    assert (bag / 'metadata.yaml').exists()  # the bag is written all the same
    assert 'LIMIT EXCEEDED' in r.stdout and 'first violation' in r.stdout
    s = _factor(r.stderr)
    assert s > 1.0
    r = run_module('replay', bag, '--no-bag', '--params', below, '--plot', tmp_path / 'p.png')
    check(r, ExitCode.LIMITS, 'a drive limit is exceeded')
    assert _factor(r.stderr) == pytest.approx(s, rel=1e-9)
    assert 'worst violation' in r.stdout and (tmp_path / 'p.png').stat().st_size > 0
    # slowed by the reported factor (printed to 9 digits, rounded up here): inside
    slow = tmp_path / 'slow'
    r = run_module('trajectory', slow, '--case', 'b', '--params', below,
                   '--time-scale', f'{s * (1 + 1e-8):.12g}')
    check(r, ExitCode.OK)
    assert 'inside every limit' in r.stdout
    r = run_module('replay', slow, '--no-bag', '--params', below)
    check(r, ExitCode.OK)
    assert 'inside every limit' in r.stdout


def test_limits_above_the_peaks_exit_0_with_headroom(tmp_path) -> None:
    above = _params(tmp_path / 'above.yaml', peak_force=[1.001 * _peak_force('a')],
                    rms_force=[5000.0], rms_window=0.5)
    bag = tmp_path / 'circle'
    r = run_module('trajectory', bag, '--case', 'a', '--params', above, '--rms-window', '1')
    check(r, ExitCode.OK)
    assert 'headroom' in r.stdout and 'RMS force (1 s window)' in r.stdout
    r = run_module('replay', bag, '--no-bag', '--params', above)
    check(r, ExitCode.OK)
    assert 'RMS force (0.5 s window)' in r.stdout


def test_no_limits_no_report(tmp_path) -> None:
    bag = tmp_path / 'circle'
    r = run_module('trajectory', bag, '--case', 'a', '--duration', '0.1')
    check(r, ExitCode.OK)
    assert 'drive limits' not in r.stdout
    r = run_module('replay', bag, '--no-bag')
    check(r, ExitCode.OK)
    assert 'drive limits' not in r.stdout


def test_bad_limit_options_and_values(tmp_path) -> None:
    bag = tmp_path / 'circle'
    r = run_module('trajectory', bag, '--case', 'a', '--rms-window', '-1')
    check(r, ExitCode.USAGE, '--rms-window -1.0: must be a finite time >= 0 s')
    r = run_module('trajectory', bag, '--case', 'a', '--time-scale', '0')
    check(r, ExitCode.USAGE, '--time-scale 0.0: must be a finite factor > 0')
    bad = _params(tmp_path / 'bad.yaml', power=[1.0, 2.0])
    r = run_module('replay', bag, '--params', bad)
    check(r, ExitCode.PARAMETERS, "'model.limits.power'", 'expected 1 (every leg) or 5 numbers')


def test_trajectory_input_bags_are_judged_too(tmp_path) -> None:
    below = _params(tmp_path / 'below.yaml', speed=[0.1])
    bag = tmp_path / 'chunks'
    r = run_module('trajectory', bag, '--case', 'c', '--mode', 'trajectory', '--chunk', '50')
    check(r, ExitCode.OK)
    r = run_module('replay', bag, '--no-bag', '--params', below)
    check(r, ExitCode.LIMITS, 'a drive limit is exceeded')
    assert 'samples judged' in r.stdout and 'speed' in r.stdout


def test_the_plot_shades_where_a_limit_is_exceeded(tmp_path) -> None:
    import matplotlib.image
    from pm5dyn_ros.core import model_from_parameters
    from pm5dyn_ros.offline.limits_report import check_trajectory
    from pm5dyn_ros.offline.plots import plot_forces
    t = np.arange(3142) / 1000.0
    x, xd, xdd = circle_trajectory(t)
    stamps = (t * 1e9).astype(np.int64)
    res = inverse_dynamics_batch(default_model(), x, xd, xdd)
    shaded = {}
    for name, speed in (('inside', 1.0), ('over', 0.1)):
        model = model_from_parameters({'model.limits.speed': [speed]})
        report = check_trajectory(model, stamps, x, xd, xdd)
        assert bool(report.spans) is (name == 'over')
        plot_forces(tmp_path / f'{name}.png', t, res.f, res.tau_c, name, report)
        rgb = matplotlib.image.imread(str(tmp_path / f'{name}.png'))[..., :3]
        pink = (rgb[..., 0] > 0.95) & (np.abs(rgb[..., 1] - 0.8) < 0.05) \
            & (np.abs(rgb[..., 2] - 0.8) < 0.05)  # red at alpha 0.2 on white
        shaded[name] = int(pink.sum())
    # a few hundred antialiased edge pixels of the red f4 curve; the spans fill areas
    assert shaded['inside'] < 500 and shaded['over'] > 20 * shaded['inside'] + 10_000, shaded
