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
"""The live feedforward node: desired platform motion in, actuator forces out.

A thin rclpy shell around ``pipeline.DynamicsProcessor``: it declares the parameters (every
model parameter with a descriptor, plus the processing parameters), wires the topics with a
reliable keep-last QoS, publishes what the processor returns, logs rejections and warnings
throttled, and publishes ``/diagnostics`` about once a second. See docs/node.md.

Run: ``ros2 run pm5dyn_ros dynamics_node [--ros-args --params-file config/pm5dyn.yaml]``.
"""

from __future__ import annotations

import sys
from typing import Any, Dict, List, Optional

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult,
)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from pm5dyn_ros.core import kernel, model_from_parameters, MODEL_PARAMETERS, ModelError
from pm5dyn_ros.diagnostics import DiagnosticsReporter
from pm5dyn_ros.messages import diagnostic_array, MessageTypes
from pm5dyn_ros.pipeline import (
    apply_parameter_changes, CONFIG_SPECS, ConfigError, DynamicsProcessor, PipelineConfig,
    SampleOutcome,
)

#: Model parameters that describe the machine's build, fixed while it runs.
READ_ONLY_MODEL_PREFIX = 'model.geometry.'
RUNTIME_MODEL_PARAMETERS = ('model.geometry.max_condition_number',)
THROTTLE_S = 1.0
_RANGE_MAX = sys.float_info.max


def model_parameter_descriptor(name: str) -> ParameterDescriptor:
    """Return the descriptor of model parameter ``name`` (unit, bound, read-only)."""
    spec = MODEL_PARAMETERS[name]
    is_array = isinstance(spec.default, tuple)
    bound = ''
    ranges: List[FloatingPointRange] = []
    if spec.positive or spec.minimum is not None:
        low = 0.0 if spec.positive else float(spec.minimum)
        bound = ' (> 0)' if spec.positive else f' (>= {spec.minimum:g})'
        if not is_array:  # rclpy enforces ranges on scalars only; the model checks all
            ranges = [FloatingPointRange(from_value=low, to_value=_RANGE_MAX, step=0.0)]
    shape = f'{len(spec.default)} numbers, ' if is_array else ''
    return ParameterDescriptor(
        name=name,
        type=ParameterType.PARAMETER_DOUBLE_ARRAY if is_array else ParameterType.PARAMETER_DOUBLE,
        description=f'{spec.description} [{shape}{spec.unit}]{bound}',
        additional_constraints='the whole model is re-validated on every change',
        read_only=(name.startswith(READ_ONLY_MODEL_PREFIX)
                   and name not in RUNTIME_MODEL_PARAMETERS),
        floating_point_range=ranges)


def config_parameter_descriptor(name: str, default: Any) -> ParameterDescriptor:
    """Return the descriptor of processing parameter ``name`` with default ``default``."""
    spec = CONFIG_SPECS[name]
    unit = f' [{spec.unit}]' if spec.unit else ''
    kwargs: Dict[str, Any] = {}
    if isinstance(default, bool):
        ptype = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        ptype = ParameterType.PARAMETER_INTEGER
        kwargs['integer_range'] = [IntegerRange(from_value=1, to_value=1_000_000, step=1)]
    elif isinstance(default, float):
        ptype = ParameterType.PARAMETER_DOUBLE
        kwargs['floating_point_range'] = [
            FloatingPointRange(from_value=0.0, to_value=_RANGE_MAX, step=0.0)]
    elif isinstance(default, tuple):
        ptype = ParameterType.PARAMETER_STRING_ARRAY
    else:
        ptype = ParameterType.PARAMETER_STRING
    return ParameterDescriptor(name=name, type=ptype, description=spec.description + unit,
                               read_only=spec.read_only, **kwargs)


class DynamicsNode(Node):
    """Subscribe to the desired motion and external wrench, publish the feedforward."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, build the model and wire the topics.

        Raises ``ModelError`` / ``ConfigError`` when the parameters (e.g. from a params
        file) do not make a valid model or configuration.
        """
        super().__init__('dynamics_node', **kwargs)
        types = MessageTypes.from_ros()
        self._types = types
        model = model_from_parameters(self._declare_model_parameters())
        config = PipelineConfig().updated(self._declare_config_parameters())
        depth = self.declare_parameter('qos_depth', 10, ParameterDescriptor(
            name='qos_depth', type=ParameterType.PARAMETER_INTEGER, read_only=True,
            description='history depth of the reliable keep-last QoS of every input and '
                        'output topic [messages]',
            integer_range=[IntegerRange(from_value=1, to_value=10_000, step=1)])).value
        period = self.declare_parameter('diagnostics_period', 1.0, ParameterDescriptor(
            name='diagnostics_period', type=ParameterType.PARAMETER_DOUBLE, read_only=True,
            description='period of the /diagnostics status [s]',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=3600.0,
                                                     step=0.0)])).value
        self._processor = DynamicsProcessor(model, config, types)
        self._reporter = DiagnosticsReporter()
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._pub_forces = self.create_publisher(types.Float64MultiArray,
                                                 'feedforward/forces', qos)
        self._pub_joint_state = self.create_publisher(types.JointState,
                                                      'feedforward/joint_state', qos)
        self._pub_torque = self.create_publisher(
            types.Vector3Stamped, 'feedforward/upu_constraint_torque', qos)
        self._pub_torque_scalar = self.create_publisher(
            types.Float64, 'feedforward/upu_constraint_torque_scalar', qos)
        # Always: the output of desired_trajectory; three-topic samples only with
        # publish_joint_trajectory.
        self._pub_trajectory = self.create_publisher(
            types.JointTrajectory, 'feedforward/joint_trajectory', qos)
        self._pub_torque_trajectory = self.create_publisher(
            types.JointTrajectory, 'feedforward/upu_constraint_torque_trajectory', qos)
        self._pub_diagnostics = self.create_publisher(types.DiagnosticArray, '/diagnostics',
                                                      10)
        self.create_subscription(types.PoseStamped, 'desired_pose', self._on_pose, qos)
        self.create_subscription(types.TwistStamped, 'desired_twist', self._on_twist, qos)
        self.create_subscription(types.AccelStamped, 'desired_accel', self._on_accel, qos)
        self.create_subscription(types.WrenchStamped, 'external_wrench', self._on_wrench, qos)
        self.create_subscription(types.MultiDOFJointTrajectory, 'desired_trajectory',
                                 self._on_trajectory, qos)
        self.create_timer(period, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'ready: model with platform mass {model.platform.mass:g} kg, frames '
            f'{config.base_frame!r}/{config.platform_frame!r}, QoS reliable depth {depth}, '
            f'dynamics: {kernel.backend()}')
        if kernel.backend() == 'python':
            self.get_logger().warning(
                'the compiled dynamics kernel is not built: the Python implementation runs, '
                'about 10x slower per sample (install a C compiler and rebuild)')

    @property
    def processor(self) -> DynamicsProcessor:
        """Return the DynamicsProcessor in use: model, config and statistics."""
        return self._processor

    def _declare_model_parameters(self) -> Dict[str, Any]:
        values = {}
        for name, spec in MODEL_PARAMETERS.items():
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            param = self.declare_parameter(name, default, model_parameter_descriptor(name))
            values[name] = param.value
        return values

    def _declare_config_parameters(self) -> Dict[str, Any]:
        defaults = PipelineConfig()
        values = {}
        for name in CONFIG_SPECS:
            default = getattr(defaults, name)
            value = list(default) if isinstance(default, tuple) else default
            param = self.declare_parameter(name, value,
                                           config_parameter_descriptor(name, default))
            values[name] = param.value
        return values

    # ------------------------------------------------------------------ callbacks

    def _on_pose(self, msg: Any) -> None:
        self._publish(self._processor.add_pose(msg))

    def _on_twist(self, msg: Any) -> None:
        self._publish(self._processor.add_twist(msg))

    def _on_accel(self, msg: Any) -> None:
        self._publish(self._processor.add_accel(msg))

    def _on_wrench(self, msg: Any) -> None:
        rejection = self._processor.add_wrench(msg)
        if rejection is not None:
            self.get_logger().error(f'external wrench ignored: {rejection.message}',
                                    throttle_duration_sec=THROTTLE_S)

    def _publish(self, outcome: Optional[SampleOutcome]) -> None:
        if outcome is None:
            return
        if outcome.rejection is not None:
            self.get_logger().error(f'sample {outcome.stamp_ns} ns rejected: '
                                    f'{outcome.rejection.message}',
                                    throttle_duration_sec=THROTTLE_S)
            return
        for notice in outcome.warnings:
            self.get_logger().warning(notice.message, throttle_duration_sec=THROTTLE_S)
        out = outcome.outputs
        self._pub_forces.publish(out.forces)
        self._pub_joint_state.publish(out.joint_state)
        self._pub_torque.publish(out.constraint_torque)
        self._pub_torque_scalar.publish(out.constraint_torque_scalar)
        if out.joint_trajectory is not None:
            self._pub_trajectory.publish(out.joint_trajectory)

    def _on_trajectory(self, msg: Any) -> None:
        outcome = self._processor.add_trajectory(msg)
        if outcome.outputs is not None:
            self._pub_trajectory.publish(outcome.outputs.joint_trajectory)
            self._pub_torque_trajectory.publish(outcome.outputs.constraint_torque_trajectory)
        log = self.get_logger()
        if outcome.rejections:
            first = outcome.rejections[0]
            what = ('published without them' if outcome.outputs is not None
                    else 'message not published')
            log.error(f'desired_trajectory {outcome.stamp_ns} ns: {len(outcome.rejections)} '
                      f'point(s) rejected ({what}); first: {first.message}',
                      throttle_duration_sec=THROTTLE_S)
        for notice in outcome.warnings:
            log.warning(notice.message, throttle_duration_sec=THROTTLE_S)

    def _publish_diagnostics(self) -> None:
        report = self._reporter.report(self._processor.stats())
        msg = diagnostic_array(self._types, self.get_clock().now().nanoseconds, report.level,
                               f'{self.get_name()}: feedforward dynamics', report.message,
                               'pm5dyn_ros', report.values)
        self._pub_diagnostics.publish(msg)

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params
                   if p.name in MODEL_PARAMETERS or p.name in CONFIG_SPECS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            model, config = apply_parameter_changes(self._processor.model,
                                                    self._processor.config, changes)
        except (ModelError, ConfigError) as exc:
            self.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        self._processor.set_model(model)
        self._processor.set_config(config)
        self.get_logger().info('parameters changed: ' + ', '.join(sorted(changes)))
        return SetParametersResult(successful=True)


def main(args: Optional[List[str]] = None) -> None:
    """Run the node until Ctrl-C (no traceback); exit 1 on invalid parameters."""
    rclpy.init(args=args)
    node = None
    try:
        node = DynamicsNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ModelError, ConfigError) as exc:
        print(f'dynamics_node: invalid parameters: {exc}', file=sys.stderr)
        sys.exit(1)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
