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
The live feedforward node: desired platform motion in, actuator forces out.

A thin rclpy shell around ``pipeline.BytesProcessor``. It declares the parameters
(``node.parameters``, from the two tables), subscribes to the inputs as serialized bytes
and publishes the serialized outputs the processor returns (``codec.cdr``; the
bytes equal what rclpy would serialize), so rclpy builds no message objects on the 1 kHz
path. Rejections and warnings are logged, throttled before rclpy is called
(``node.throttled_log``: rclpy's own throttle costs ~290 us a call); lost input messages (the
middleware's ``message_lost`` event) are counted and logged; ``/diagnostics`` is
published every ``diagnostics_period``. See docs/node.md.

Run: ``ros2 run pm5dyn_ros dynamics_node [--ros-args --params-file config/pm5dyn.yaml]``.
"""

from __future__ import annotations

import functools
import importlib
from typing import Any, List, Optional

from pm5dyn_ros.codec.builders import diagnostic_array
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import kernel, model_from_parameters, MODEL_PARAMETERS, ModelError
from pm5dyn_ros.core.errors import ParameterError
from pm5dyn_ros.node.parameters import accept_integers, declare
from pm5dyn_ros.node.run import run
from pm5dyn_ros.node.throttled_log import ThrottledLog
from pm5dyn_ros.pipeline import (
    apply_parameter_changes, BytesProcessor, ConfigError, NODE_PARAMETERS, PipelineConfig, topics,
)
from pm5dyn_ros.pipeline.bytes_processor import ERROR
from pm5dyn_ros.pipeline.diagnostics import DiagnosticsReporter, WARN
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

THROTTLE_S = 1.0


def message_class(topic: str) -> Any:
    """Return the rclpy message class of node topic ``topic`` (``pipeline.topics``)."""
    package, _, name = topics.msgtype(topic).split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class DynamicsNode(Node):
    """Subscribe to the desired motion and external wrench, publish the feedforward."""

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare the parameters, build the model and wire the topics.

        Raises ``ModelError`` / ``ConfigError`` (both ``ParameterError``) when the
        parameters (e.g. from a params file) do not make a valid model or configuration.
        """
        super().__init__('dynamics_node', **kwargs)
        model = model_from_parameters(declare(
            self, MODEL_PARAMETERS, ModelError, 'the whole model is re-validated on change'))
        config = PipelineConfig().updated(declare(self, NODE_PARAMETERS, ConfigError))
        accept_integers(self, MODEL_PARAMETERS, NODE_PARAMETERS)
        self._throttled = ThrottledLog(self.get_logger(), THROTTLE_S)
        self._wire = BytesProcessor(model, config, self._log)
        self._types = MessageTypes.from_ros()
        self._reporter = DiagnosticsReporter()
        qos = QoSProfile(depth=config.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._pub = {name: self.create_publisher(message_class(name), name, qos)
                     for name in topics.SAMPLE_OUTPUTS + topics.TRAJECTORY_OUTPUTS}
        self._diagnostics = self.create_publisher(message_class(topics.DIAGNOSTICS),
                                                  topics.DIAGNOSTICS, 10)
        for name in topics.INPUTS + (topics.DESIRED_TRAJECTORY,):
            self.create_subscription(
                message_class(name), name, functools.partial(self._on_message, name), qos,
                raw=True, event_callbacks=SubscriptionEventCallbacks(
                    message_lost=functools.partial(self._on_lost, name)))
        self.create_timer(config.diagnostics_period, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'ready: model with platform mass {model.platform.mass:g} kg, frames '
            f'{config.base_frame!r}/{config.platform_frame!r}, QoS reliable depth '
            f'{config.qos_depth}, dynamics: {kernel.backend()}, fast lane: '
            f'{"on" if self._wire.fast else "off"}')
        if kernel.backend() == 'python':
            self.get_logger().warning(
                'the compiled dynamics kernel is not built: the Python implementation runs, '
                'about 10x slower per sample (install a C compiler and rebuild)')

    @property
    def processor(self) -> BytesProcessor:
        """Return the processor in use: model, config and counters (``stats``)."""
        return self._wire

    def _on_message(self, topic: str, data: bytes) -> None:
        for name, raw in self._wire.handle(topic, data):
            self._pub[name].publish(raw)

    def _log(self, level: int, text: str) -> None:
        log = self._throttled  # one line a second per level, as one rclpy call site gave
        (log.error if level == ERROR else log.warning)(level, text)

    def _on_lost(self, topic: str, info: QoSMessageLostInfo) -> None:
        self.processor.count_lost(topic, int(info.total_count_change))
        self._throttled.warning('lost', f'{topic}: {info.total_count_change} message(s) lost '
                                f'by the middleware ({info.total_count} in total)')

    def _publish_diagnostics(self) -> None:
        report = self._reporter.report(self.processor.stats())
        if report.level >= WARN and 'input messages' in report.message:
            self.get_logger().warning(report.message)  # lost or missing inputs: say so
        self._diagnostics.publish(diagnostic_array(
            self._types, self.get_clock().now().nanoseconds, report.level,
            f'{self.get_name()}: feedforward dynamics', report.message, 'pm5dyn_ros',
            report.values))

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params
                   if p.name in MODEL_PARAMETERS or p.name in NODE_PARAMETERS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            model, config = apply_parameter_changes(self.processor.model,
                                                    self.processor.config, changes)
        except ParameterError as exc:
            self.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        self._wire.reconfigure(model, config)
        self.get_logger().info('parameters changed: ' + ', '.join(sorted(changes)))
        return SetParametersResult(successful=True)


def main(args: Optional[List[str]] = None) -> None:
    """Run the node until Ctrl-C (exit 0); exit 1 with one line on invalid parameters."""
    run(DynamicsNode, 'dynamics_node', args)


if __name__ == '__main__':
    main()
