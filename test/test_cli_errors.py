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
"""Every user-error path of the offline commands: message, exit code, no traceback."""

import os
from pathlib import Path
import subprocess
import sys

from conftest import requires
from offline_helpers import check, run_module
from pm5dyn_ros.offline.bagio import BagWriter, Storage
from pm5dyn_ros.offline.cli.common import ExitCode
import pytest

pytestmark = requires('rosbags')  # the tools read and write bags


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp('bags') / 'good'
    r = run_module('trajectory', bag, '--case', 'a', '--rate', 50)
    assert r.returncode == 0, r.stderr
    return bag


def test_replay_missing_path(tmp_path: Path) -> None:
    check(run_module('replay', tmp_path / 'nope'), ExitCode.INPUT, 'does not exist')


def test_replay_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / 'notes.txt').write_text('hello')
    check(run_module('replay', tmp_path / 'notes.txt'), ExitCode.INPUT,
          'is not a rosbag2 bag')
    check(run_module('replay', tmp_path), ExitCode.INPUT, 'is not a rosbag2 bag')


def test_replay_corrupt_bag(tmp_path: Path, good_bag: Path) -> None:
    bag = tmp_path / 'corrupt'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text((good_bag / 'metadata.yaml').read_text())
    (bag / 'good.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\x00garbage' * 50)
    check(run_module('replay', bag, '--no-bag'), ExitCode.CORRUPT, 'corrupt or truncated')


def test_replay_missing_topic(tmp_path: Path) -> None:
    bag = tmp_path / 'pose_only'
    with BagWriter(bag, Storage.MCAP) as w:
        w.add_topic('/desired_pose', 'geometry_msgs/msg/PoseStamped')
    check(run_module('replay', bag, '--no-bag'), ExitCode.INPUT,
          'has no topic /desired_twist, /desired_accel', '/desired_pose')


def test_replay_wrong_message_type(tmp_path: Path) -> None:
    bag = tmp_path / 'wrong_type'
    with BagWriter(bag, Storage.SQLITE3) as w:
        w.add_topic('/desired_pose', 'geometry_msgs/msg/PoseStamped')
        w.add_topic('/desired_twist', 'geometry_msgs/msg/TwistStamped')
        w.add_topic('/desired_accel', 'geometry_msgs/msg/TwistStamped')
    check(run_module('replay', bag, '--no-bag'), ExitCode.INPUT,
          'topic /desired_accel has type geometry_msgs/msg/TwistStamped, '
          'expected geometry_msgs/msg/AccelStamped')


def test_replay_bad_remap(good_bag: Path) -> None:
    check(run_module('replay', good_bag, '--topics', 'desired_pose=/x'), ExitCode.USAGE,
          'expected NAME:=/bag/topic')
    check(run_module('replay', good_bag, '--topics', 'nope:=/x'), ExitCode.USAGE,
          "unknown topic 'nope'")
    check(run_module('replay', good_bag, '--topics', 'desired_accel:=/desired_twist'),
          ExitCode.USAGE, 'map two topics onto the same bag topic')


def test_replay_output_exists(tmp_path: Path, good_bag: Path) -> None:
    out = tmp_path / 'out'
    assert run_module('replay', good_bag, '-o', out).returncode == 0
    check(run_module('replay', good_bag, '-o', out), ExitCode.OUTPUT,
          'exists (use --force to overwrite)')
    csv = tmp_path / 'x.csv'
    csv.write_text('keep me')
    check(run_module('replay', good_bag, '--no-bag', '--csv', csv), ExitCode.OUTPUT,
          'exists')
    assert csv.read_text() == 'keep me'
    assert run_module('replay', good_bag, '-o', out, '--csv', csv,
                      '--force').returncode == 0
    assert csv.read_text().startswith('stamp_s,')


def test_force_never_removes_a_folder_that_is_not_a_bag(
        tmp_path: Path, good_bag: Path) -> None:
    folder = tmp_path / 'precious'
    folder.mkdir()
    (folder / 'thesis.tex').write_text('...')
    check(run_module('replay', good_bag, '-o', folder, '--force'), ExitCode.OUTPUT,
          'not a bag; not removing it')
    assert (folder / 'thesis.tex').exists()


def test_force_never_removes_a_file_in_place_of_a_bag(tmp_path: Path, good_bag: Path) -> None:
    """--force replaces only what the tool writes: a bag folder, not a plain file."""
    precious = tmp_path / 'precious.yaml'
    precious.write_text('model: 10 KB of hand-tuned values\n')
    check(run_module('replay', good_bag, '-o', precious, '--force'), ExitCode.OUTPUT,
          'is a file, not a bag folder; not removing it')
    check(run_module('trajectory', precious, '--case', 'a', '--rate', 10, '--force'),
          ExitCode.OUTPUT, 'is a file, not a bag folder; not removing it')
    assert precious.read_text() == 'model: 10 KB of hand-tuned values\n'


def test_force_never_removes_a_folder_in_place_of_a_file(
        tmp_path: Path, good_bag: Path) -> None:
    """A folder where the CSV or plot should go stays, even with --force."""
    folder = tmp_path / 'results.csv'
    folder.mkdir()
    (folder / 'keep.txt').write_text('...')
    check(run_module('replay', good_bag, '--no-bag', '--csv', folder, '--force'),
          ExitCode.OUTPUT, 'is a folder, not a file')
    assert (folder / 'keep.txt').exists()


def test_replay_bad_params(tmp_path: Path, good_bag: Path) -> None:
    params = tmp_path / 'p.yaml'
    params.write_text('dynamics_node:\n  ros__parameters:\n    model:\n'
                      '      platform:\n        mass: -1.0\n')
    check(run_module('replay', good_bag, '--no-bag', '--params', params),
          ExitCode.PARAMETERS, 'model.platform.mass')
    check(run_module('replay', good_bag, '--no-bag', '--params', tmp_path / 'none.yaml'),
          ExitCode.PARAMETERS, 'cannot read parameters file')


def test_replay_bad_option_values(good_bag: Path) -> None:
    check(run_module('replay', good_bag, '--wrench-timeout', '-1'), ExitCode.USAGE,
          'wrench_timeout')
    check(run_module('replay', good_bag, '--base-frame', 'platform'), ExitCode.USAGE,
          'must differ from base_frame')
    check(run_module('replay'), ExitCode.USAGE, 'IN_BAG')


def test_trajectory_errors(tmp_path: Path) -> None:
    check(run_module('trajectory', tmp_path / 'b', '--case', 'z'), ExitCode.USAGE,
          'invalid choice')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--rate', '0'),
          ExitCode.USAGE, 'rate must be > 0')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--start', '-1'),
          ExitCode.USAGE, 'start must be')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--mode', 'poses'),
          ExitCode.USAGE, 'invalid choice')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--mode', 'trajectory',
                     '--chunk', '0'), ExitCode.USAGE, 'chunk must be an integer >= 1')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--chunk', 'x'),
          ExitCode.USAGE, "invalid int value: 'x'")
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--chunk', '10'),
          ExitCode.USAGE, 'needs mode trajectory')
    assert not (tmp_path / 'b').exists()
    assert run_module('trajectory', tmp_path / 'b', '--case', 'a',
                      '--rate', 10).returncode == 0
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a'), ExitCode.OUTPUT,
          'exists (use --force to overwrite)')
    check(run_module('trajectory', tmp_path / 'missing' / 'deep' / 'b', '--case', 'a',
                     '--rate', 10), ExitCode.OK)


def test_contradicting_or_ignored_options_are_refused(tmp_path: Path, good_bag: Path) -> None:
    """An option that would be silently ignored, or a rate that would exhaust memory."""
    check(run_module('replay', good_bag, '--no-bag', '-o', tmp_path / 'x'), ExitCode.USAGE,
          'contradict')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--noise', '5'),
          ExitCode.USAGE, '--noise 5 acts on the measured forces: give --measured')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--rate', '1e9'),
          ExitCode.USAGE, 'samples; at most')
    check(run_module('trajectory', tmp_path / 'b', '--case', 'a', '--mode', 'trajectory',
                     '--chunk', '9000'), ExitCode.USAGE, 'use a chunk of at most 6400')
    check(run_module('closedloop', '--out', tmp_path / 'c', '--dt', '1e-9'), ExitCode.USAGE,
          'samples; at most')
    assert not (tmp_path / 'b').exists() and not (tmp_path / 'c').exists()


def test_outputs_in_missing_folders_are_made(tmp_path: Path, good_bag: Path) -> None:
    csv, plot = tmp_path / 'a' / 'b' / 'o.csv', tmp_path / 'c' / 'o.png'
    assert run_module('replay', good_bag, '--no-bag', '--csv', csv, '--plot',
                      plot).returncode == 0
    assert csv.read_text().startswith('stamp_s,') and plot.read_bytes()[:4] == b'\x89PNG'


def test_paper_errors(tmp_path: Path) -> None:
    check(run_module('paper', '--out', tmp_path, '--cases', 'ax'), ExitCode.USAGE,
          "unknown load case(s) 'x'")
    (tmp_path / 'paper_a.png').write_bytes(b'old')
    check(run_module('paper', '--out', tmp_path, '--cases', 'a', '--rate', 20),
          ExitCode.OUTPUT, 'paper_a.png')
    assert (tmp_path / 'paper_a.png').read_bytes() == b'old'
    assert not (tmp_path / 'paper_a.csv').exists()


def test_plot_to_unwritable_place(good_bag: Path) -> None:
    check(run_module('replay', good_bag, '--no-bag', '--plot', '/proc/x/y.png'),
          ExitCode.OUTPUT, 'y.png')


def test_missing_rosbags_is_one_line_with_the_fix(tmp_path: Path) -> None:
    """Without rosbags the offline tools say in one line what to install and how."""
    blocker = tmp_path / 'sitecustomize.py'
    blocker.write_text('import sys\nsys.modules["rosbags"] = None  # as if not installed\n')
    path = os.environ.get('PYTHONPATH', '')
    env = dict(os.environ, PYTHONPATH=f'{tmp_path}{os.pathsep}{path}')
    for tool, args in (('replay', [tmp_path / 'in']),
                       ('trajectory', [tmp_path / 'b', '--case', 'a'])):
        r = subprocess.run([sys.executable, '-m', f'pm5dyn_ros.offline.cli.{tool}',
                            *map(str, args)], capture_output=True, text=True, timeout=120,
                           env=env)
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert r.returncode == ExitCode.DEPENDENCY, r.stderr
        assert len(lines) == 1 and 'pip install rosbags' in lines[0], lines
        assert 'Traceback' not in r.stderr
    node = subprocess.run([sys.executable, '-c', 'import pm5dyn_ros.pipeline.bytes_processor'],
                          capture_output=True, text=True, timeout=60, env=env)
    assert node.returncode == 0, node.stderr  # the node's path needs no rosbags
