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
"""The dynamics core: model, kinematics, inverse dynamics (numpy, optional C kernel; no ROS).

Build a ``Model`` once (``default_model``, ``model_from_yaml``, ``model_from_parameters``),
then call the algorithms on it: ``inverse_dynamics`` for one sample,
``inverse_dynamics_batch`` for N.
"""

from pm5dyn_ros.core.build import (
    default_model, model_from_parameters, model_from_yaml, model_parameters,
)
from pm5dyn_ros.core.dynamics import (
    DynamicsResult, inverse_dynamics, inverse_dynamics_batch, Status, WrenchFrame,
)
from pm5dyn_ros.core.errors import (
    ConstraintError, InvalidInputError, ModelError, ParameterError, Pm5dynError, SampleError,
    SingularityError, StrokeLimitError,
)
from pm5dyn_ros.core.model import Body, Model
from pm5dyn_ros.core.parameters import MODEL_PARAMETERS, ParameterSpec

__all__ = [
    'Body', 'ConstraintError', 'default_model', 'DynamicsResult', 'InvalidInputError',
    'inverse_dynamics', 'inverse_dynamics_batch', 'Model', 'MODEL_PARAMETERS', 'ModelError',
    'model_from_parameters', 'model_from_yaml', 'model_parameters', 'ParameterError',
    'ParameterSpec', 'Pm5dynError', 'SampleError', 'SingularityError', 'Status',
    'StrokeLimitError', 'WrenchFrame',
]
