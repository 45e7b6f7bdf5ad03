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
The dynamics core: model, kinematics, inverse and forward dynamics (no ROS).

Build a ``Model`` once (``default_model``, ``model_from_yaml``, ``model_from_parameters``),
then call the algorithms on it: ``inverse_dynamics`` for one sample,
``inverse_dynamics_batch`` for N; ``forward_kinematics`` (leg lengths to pose),
``forward_dynamics`` (forces to accelerations) and the mass matrices; the drives'
limits (``DriveLimits``, ``utilisation``, ``LimitMonitor``; ``timescale.time_scale``).
The numbers come from the compiled kernel when it is built (``kernel.backend()``), else
numpy.
"""

from pm5dyn_ros.core.build import (
    default_model, model_from_parameters, model_from_yaml, model_parameters,
)
from pm5dyn_ros.core.dynamics import inverse_dynamics, inverse_dynamics_batch
from pm5dyn_ros.core.errors import (
    ConstraintError, InvalidInputError, ModelError, ParameterError, Pm5dynError, SampleError,
    SingularityError, StrokeLimitError,
)
from pm5dyn_ros.core.forward import (
    actuator_mass_matrix, dynamics_terms, DynamicsTerms, FKStatus, forward_dynamics,
    forward_dynamics_batch, forward_kinematics, forward_kinematics_batch,
    ForwardDynamicsResult, ForwardKinematicsResult, kinetic_energy, mass_matrix,
    potential_energy, solve_terms, task_mass_matrix,
)
from pm5dyn_ros.core.limit_monitor import LimitMonitor
from pm5dyn_ros.core.limits import DriveLimits, LimitStatus, Quantity, utilisation
from pm5dyn_ros.core.model import Body, Model
from pm5dyn_ros.core.parameters import MODEL_PARAMETERS, ParameterSpec
from pm5dyn_ros.core.result import DynamicsResult, Status, WrenchFrame

__all__ = [
    'actuator_mass_matrix', 'Body', 'ConstraintError', 'default_model', 'DriveLimits',
    'dynamics_terms', 'DynamicsResult', 'DynamicsTerms', 'FKStatus', 'forward_dynamics',
    'forward_dynamics_batch', 'forward_kinematics', 'forward_kinematics_batch',
    'ForwardDynamicsResult', 'ForwardKinematicsResult', 'InvalidInputError',
    'inverse_dynamics', 'inverse_dynamics_batch', 'kinetic_energy', 'LimitMonitor',
    'LimitStatus', 'mass_matrix', 'Model', 'model_from_parameters', 'model_from_yaml',
    'MODEL_PARAMETERS', 'model_parameters', 'ModelError', 'ParameterError', 'ParameterSpec',
    'Pm5dynError', 'potential_energy', 'Quantity', 'SampleError', 'SingularityError',
    'solve_terms', 'Status', 'StrokeLimitError', 'task_mass_matrix', 'utilisation',
    'WrenchFrame',
]
