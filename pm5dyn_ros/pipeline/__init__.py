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
The ROS-free pipeline of the dynamics node: checks, pairing, wrench rule, computation.

Serialized messages go into the node's ``BytesProcessor`` (``bytes_processor``) and come
out as serialized messages; message objects go into a ``MessageAdapter`` and come out as
message objects. Both run the rules of one ``DynamicsEngine`` (decoded values in,
results or named rejections out), which the replay and the identification use too.
"""

from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor
from pm5dyn_ros.pipeline.compute import BatchOutcome, Computed, SampleOutcome
from pm5dyn_ros.pipeline.config import (
    apply_parameter_changes, ConfigError, NODE_PARAMETERS, PipelineConfig,
)
from pm5dyn_ros.pipeline.counters import Counters
from pm5dyn_ros.pipeline.engine import DynamicsEngine
from pm5dyn_ros.pipeline.message_adapter import MessageAdapter
from pm5dyn_ros.pipeline.rules import MessageError, Notice, Rejection, REJECTION_REASONS
from pm5dyn_ros.pipeline.trajectory import TrajectoryOutcome

__all__ = [
    'apply_parameter_changes', 'BatchOutcome', 'BytesProcessor', 'Computed', 'ConfigError',
    'Counters', 'DynamicsEngine', 'MessageAdapter', 'MessageError', 'NODE_PARAMETERS',
    'Notice', 'PipelineConfig', 'Rejection', 'REJECTION_REASONS', 'SampleOutcome',
    'TrajectoryOutcome',
]
