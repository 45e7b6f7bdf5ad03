# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""The dynamics core: model, kinematics and inverse dynamics (numpy only, no ROS)."""

from pm5dyn_ros.core.dynamics import (
    DynamicsResult, inverse_dynamics, inverse_dynamics_batch, Status, WrenchFrame,
)
from pm5dyn_ros.core.errors import (
    ConstraintError, InvalidInputError, ModelError, Pm5dynError, SampleError,
    SingularityError, StrokeLimitError,
)
from pm5dyn_ros.core.model import Model, PARAMETERS, ParameterSpec

__all__ = [
    'ConstraintError', 'DynamicsResult', 'InvalidInputError', 'inverse_dynamics',
    'inverse_dynamics_batch', 'Model', 'ModelError', 'PARAMETERS', 'ParameterSpec',
    'Pm5dynError', 'SampleError', 'SingularityError', 'Status', 'StrokeLimitError',
    'WrenchFrame',
]
