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
The node's own parameters: one table (``NODE_PARAMETERS``) and its typed view.

``NODE_PARAMETERS`` defines every parameter of the dynamics node that is not a model
parameter: default, unit, meaning, bounds, read-only flag. ``PipelineConfig`` is the
validated set of their values (field names = parameter names) that the processor, the
replay and the node use; its defaults and checks come from the table. The model's table
is ``pm5dyn_ros.core.parameters.MODEL_PARAMETERS``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Dict, Mapping, Tuple

from pm5dyn_ros.core import Model, model_from_parameters, model_parameters
from pm5dyn_ros.core.errors import ParameterError
from pm5dyn_ros.core.parameters import coerce, ParameterSpec, spec_table, unknown_name


class ConfigError(ParameterError):
    """A node (non-model) parameter is invalid; names the parameter and value."""


_S = 's'
NODE_PARAMETERS: Dict[str, ParameterSpec] = spec_table(
    ParameterSpec('base_frame', 'base', '', 'frame_id of the base frame {A}: the frame of '
                  'pose, twist and accel, and of a base-frame external wrench',
                  read_only=True, rule='not empty'),
    ParameterSpec('platform_frame', 'platform', '', 'frame_id of the platform frame {B} '
                  '(external wrench in {B}, moment about O_B)', read_only=True,
                  rule='not empty, differs from base_frame'),
    ParameterSpec('joint_names', ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5'), '',
                  'names of the five actuators, legs 1..5 (JointState, JointTrajectory)',
                  read_only=True, rule='5 distinct names'),
    ParameterSpec('quaternion_tolerance', 0.001, '1', 'a pose quaternion whose norm differs '
                  'from 1 by at most this is normalised, otherwise the sample is rejected',
                  low=0.0, high=1.0, high_open=True),
    ParameterSpec('yaw_tolerance', 0.001, 'rad', 'largest accepted difference between the '
                  'commanded yaw and the UPU-constrained gamma', low=0.0),
    ParameterSpec('yaw_rate_tolerance', 0.001, 'rad/s', 'largest accepted difference '
                  'between the commanded yaw rate and the constrained gamma rate', low=0.0),
    ParameterSpec('strict_yaw', False, '', 'reject (instead of warn and use the constrained '
                  'values) a sample whose yaw or yaw rate disagrees with the constraint'),
    ParameterSpec('wrench_timeout', 0.1, _S, 'an external wrench applies until its stamp is '
                  'older than the sample stamp by more than this; then zero applies',
                  low=0.0),
    ParameterSpec('sync_tolerance', 0.0, _S, 'largest stamp difference between pose, twist '
                  'and accel of one sample (0 = exact)', low=0.0, read_only=True),
    ParameterSpec('queue_size', 10, 'samples', 'incomplete samples kept while waiting for '
                  'their other parts', low=1, read_only=True),
    ParameterSpec('publish_joint_trajectory', False, '', 'also publish each three-topic '
                  'sample as a one-point feedforward/joint_trajectory', read_only=True),
    ParameterSpec('trajectory_time_from_start', 0.0, _S, 'time_from_start of that one-point '
                  'joint_trajectory', low=0.0),
    ParameterSpec('timing_window', 1000, 'samples', 'compute times kept for the p50/p99 in '
                  'the diagnostics', low=1, read_only=True),
    ParameterSpec('platform_joint', 'platform', '', 'name of the platform joint in '
                  'desired_trajectory joint_names (its transforms, velocities and '
                  'accelerations are used)', rule='not empty'),
    ParameterSpec('trajectory_partial_output', False, '', 'publish the good points of a '
                  'desired_trajectory message with rejected points (default: reject the whole '
                  'message, so a controller never gets a trajectory with holes)'),
    ParameterSpec('constraint_joint', 'leg_1_upu_constraint', '', 'joint name of the '
                  'one-joint feedforward/upu_constraint_torque_trajectory (effort = tau_c)',
                  read_only=True, rule='not empty'),
    ParameterSpec('qos_depth', 100, 'messages', 'history depth of the reliable keep-last QoS '
                  'of every topic (100 absorbs the start burst of ros2 bag play; docs/node.md)',
                  low=1, high=10000, read_only=True),
    ParameterSpec('diagnostics_period', 1.0, _S, 'period of /diagnostics', low=0.01,
                  high=3600.0, read_only=True),
)


def _default(name: str) -> Any:
    return NODE_PARAMETERS[name].default


@dataclass(frozen=True)
class PipelineConfig:
    """The node's parameters (``NODE_PARAMETERS``), validated by ``validate``."""

    base_frame: str = _default('base_frame')
    platform_frame: str = _default('platform_frame')
    joint_names: Tuple[str, ...] = _default('joint_names')
    quaternion_tolerance: float = _default('quaternion_tolerance')
    yaw_tolerance: float = _default('yaw_tolerance')
    yaw_rate_tolerance: float = _default('yaw_rate_tolerance')
    strict_yaw: bool = _default('strict_yaw')
    wrench_timeout: float = _default('wrench_timeout')
    sync_tolerance: float = _default('sync_tolerance')
    queue_size: int = _default('queue_size')
    publish_joint_trajectory: bool = _default('publish_joint_trajectory')
    trajectory_time_from_start: float = _default('trajectory_time_from_start')
    timing_window: int = _default('timing_window')
    platform_joint: str = _default('platform_joint')
    trajectory_partial_output: bool = _default('trajectory_partial_output')
    constraint_joint: str = _default('constraint_joint')
    qos_depth: int = _default('qos_depth')
    diagnostics_period: float = _default('diagnostics_period')

    def validate(self) -> 'PipelineConfig':
        """
        Return self, or raise ``ConfigError`` for the first invalid parameter.

        Each value is checked against its spec (type, finiteness, bounds), then the rules
        that concern several values or the content of strings.
        """
        for f in fields(self):
            coerce(NODE_PARAMETERS[f.name], getattr(self, f.name), ConfigError)
        for name in ('base_frame', 'platform_frame', 'platform_joint', 'constraint_joint'):
            if not getattr(self, name):
                raise ConfigError(name, '', 'must not be empty')
        if self.base_frame == self.platform_frame:
            raise ConfigError('platform_frame', self.platform_frame,
                              'must differ from base_frame')
        names = self.joint_names
        if len(names) != 5 or len(set(names)) != 5 or not all(names):
            raise ConfigError('joint_names', list(names),
                              'need 5 distinct, non-empty actuator names (legs 1..5)')
        return self

    def updated(self, values: Mapping[str, Any]) -> 'PipelineConfig':
        """Return a validated copy with ``values`` (parameter name -> value) applied."""
        for name, value in values.items():
            if name not in NODE_PARAMETERS:
                raise ConfigError(name, value, unknown_name(name, NODE_PARAMETERS))
        coerced = {name: coerce(NODE_PARAMETERS[name], value, ConfigError)
                   for name, value in values.items()}
        return replace(self, **coerced).validate()


def apply_parameter_changes(model: Model, config: PipelineConfig,
                            changes: Mapping[str, Any]) -> Tuple[Model, PipelineConfig]:
    """
    Return the model and config with ROS parameter ``changes`` applied, all validated.

    ``model.*`` names are re-validated as a whole model (``model_from_parameters`` of the
    running model's parameters plus the changes); the other names are node parameters.
    Raises ``ModelError`` or ``ConfigError`` naming the parameter and the reason; nothing
    is changed then (the caller keeps its running model and config).
    """
    model_changes = {k: v for k, v in changes.items() if k.startswith('model.')}
    config_changes = {k: v for k, v in changes.items() if not k.startswith('model.')}
    if model_changes:
        params: Dict[str, Any] = dict(model_parameters(model))
        params.update(model_changes)
        model = model_from_parameters(params)
    if config_changes:
        config = config.updated(config_changes)
    return model, config
