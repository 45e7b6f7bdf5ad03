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
config/controllers.yaml, the ros2_control example, agrees with the package it is fed by.

It is not run here (this project's Jazzy build has ros2_controllers 4.19, whose
joint_trajectory_controller refuses trajectories with effort; 4.22.0 adds them as feed-forward).
What can be checked without it is checked: the controller is a JTC on the effort interface
with position and velocity feedback, its joints are dynamics_node's joint_names in leg order,
its gains are the package's default joint PD (sim.control.default_gains), and the README's
command remaps onto that controller's topic.
"""

from pathlib import Path

from pm5dyn_ros.core import default_model
from pm5dyn_ros.pipeline import PipelineConfig
from pm5dyn_ros.sim.control import default_gains
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOC = yaml.safe_load((ROOT / 'config' / 'controllers.yaml').read_text())


def test_the_controller_is_feedback_plus_feedforward() -> None:
    manager = DOC['controller_manager']['ros__parameters']
    assert manager['leg_trajectory_controller']['type'] == \
        'joint_trajectory_controller/JointTrajectoryController'
    assert manager['joint_state_broadcaster']['type'] == \
        'joint_state_broadcaster/JointStateBroadcaster'
    jtc = DOC['leg_trajectory_controller']['ros__parameters']
    assert jtc['command_interfaces'] == ['effort']
    assert jtc['state_interfaces'] == ['position', 'velocity']
    assert jtc['allow_nonzero_velocity_at_trajectory_end'] is True
    assert jtc['joints'] == list(PipelineConfig().joint_names)


def test_the_gains_are_the_default_joint_pd() -> None:
    gains = default_gains(default_model(), 20.0)
    jtc = DOC['leg_trajectory_controller']['ros__parameters']
    for k, joint in enumerate(jtc['joints']):
        g = jtc['gains'][joint]
        assert g['p'] == pytest.approx(gains.kp[k], rel=1e-3)
        assert g['d'] == pytest.approx(gains.kd[k], rel=1e-3)
        assert g['i'] == 0.0 and g['ff_velocity_scale'] == 0.0


def test_the_readme_feeds_the_trajectory_topic_not_the_raw_forces() -> None:
    readme = (ROOT / 'README.md').read_text()
    assert '-r feedforward/joint_trajectory:=/leg_trajectory_controller/joint_trajectory' in readme
    assert 'feedforward/forces:=/effort_controller/commands' not in readme
    assert 'no position feedback' in readme
