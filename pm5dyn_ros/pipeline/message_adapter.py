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
The adapter for message objects (rclpy's or rosbags' classes), for library users.

``MessageAdapter`` wraps a ``DynamicsEngine``: it reads each input message with
``codec.objects``, and builds the output messages of every accepted sample with
``codec.builders.OutputBuilder``. The rules, counters and results are the
``DynamicsEngine``'s own; the rclpy node does not use this class (it decodes and
encodes bytes), but publishes the same messages.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import functools
from typing import Any, Dict, Optional, Tuple

from pm5dyn_ros.codec import objects
from pm5dyn_ros.codec.builders import OutputBuilder, SampleMessages, TrajectoryMessages
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.stamps import seconds_to_ns
from pm5dyn_ros.core import Model
from pm5dyn_ros.pipeline.compute import SampleOutcome
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.counters import Counters
from pm5dyn_ros.pipeline.engine import DynamicsEngine
from pm5dyn_ros.pipeline.rules import Rejection
from pm5dyn_ros.pipeline.trajectory import TrajectoryOutcome


@dataclass(slots=True)
class SampleMessageOutcome(SampleOutcome):
    """A ``SampleOutcome`` with the output messages of an accepted sample."""

    outputs: Optional[SampleMessages] = None


@dataclass(slots=True)
class TrajectoryMessageOutcome(TrajectoryOutcome):
    """A ``TrajectoryOutcome`` with the two output messages when something is published."""

    outputs: Optional[TrajectoryMessages] = None


class MessageAdapter:
    """Input messages in, output messages (or a named rejection) out."""

    def __init__(self, model: Model, config: PipelineConfig = PipelineConfig(),
                 types: Optional[MessageTypes] = None) -> None:
        """Create the adapter; ``types`` defaults to the rosbags Jazzy classes."""
        self.types = types if types is not None else MessageTypes.from_rosbags()
        self.engine = DynamicsEngine(model, config)
        self._builder = self._output_builder()

    @property
    def model(self) -> Model:
        """Return the model in use."""
        return self.engine.model

    @property
    def config(self) -> PipelineConfig:
        """Return the node parameters in use."""
        return self.engine.config

    def reconfigure(self, model: Model, config: PipelineConfig) -> None:
        """Use ``model`` and ``config`` from now on (``DynamicsEngine.reconfigure``)."""
        self.engine.reconfigure(model, config)
        self._builder = self._output_builder()

    def stats(self) -> Counters:
        """Return a snapshot of the counters."""
        return self.engine.stats()

    def flush(self) -> int:
        """Drop the pending incomplete samples; return how many."""
        return self.engine.flush()

    def add_pose(self, msg: Any) -> Optional[SampleMessageOutcome]:
        """Take a PoseStamped; return the outcome of the sample it completes, if any."""
        return self._messages(self.engine.add_pose(objects.pose_values(msg)))

    def add_twist(self, msg: Any) -> Optional[SampleMessageOutcome]:
        """Take a TwistStamped; return the outcome of the sample it completes, if any."""
        return self._messages(self.engine.add_twist(objects.twist_values(msg)))

    def add_accel(self, msg: Any) -> Optional[SampleMessageOutcome]:
        """Take an AccelStamped; return the outcome of the sample it completes, if any."""
        return self._messages(self.engine.add_accel(objects.accel_values(msg)))

    def add_wrench(self, msg: Any) -> Optional[Rejection]:
        """Take a WrenchStamped; return a rejection (bad number or frame) or None."""
        return self.engine.add_wrench(objects.wrench_values(msg))

    def add_trajectory(self, msg: Any) -> TrajectoryMessageOutcome:
        """Take a MultiDOFJointTrajectory; return its outcome with the output messages."""
        out = self.engine.add_trajectory(
            objects.trajectory_rows(msg, self.config.platform_joint))
        outputs = None
        if out.published:
            outputs = self._builder.trajectory(out.stamp_ns, out.published_result(),
                                               out.published_time_from_start_ns())
        return TrajectoryMessageOutcome(**_fields(out), outputs=outputs)

    def _output_builder(self) -> OutputBuilder:
        """Return the builder of the config's outputs (made once: it holds messages)."""
        cfg = self.config
        return OutputBuilder(self.types, cfg.joint_names, cfg.base_frame, cfg.constraint_joint)

    def _messages(self, out: Optional[SampleOutcome]) -> Optional[SampleMessageOutcome]:
        if out is None:
            return None
        outputs = None
        if out.rejection is None and out.computed is not None:
            cfg = self.config
            tfs = (seconds_to_ns(cfg.trajectory_time_from_start)
                   if cfg.publish_joint_trajectory else None)
            outputs = self._builder.sample(out.stamp_ns, out.result, tfs)
        return SampleMessageOutcome(**_fields(out), outputs=outputs)


def _fields(outcome: object) -> Dict[str, Any]:
    """Return the fields of a (slots) dataclass outcome as a dict, values not copied."""
    return {name: getattr(outcome, name) for name in _field_names(type(outcome))}


@functools.lru_cache(maxsize=8)
def _field_names(cls: type) -> Tuple[str, ...]:
    """Return the field names of an outcome class (``dataclasses.fields`` once per class)."""
    return tuple(f.name for f in fields(cls))
