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
"""Exception types of the dynamics core."""

from __future__ import annotations


class Pm5dynError(Exception):
    """Base class of every error the package raises on purpose."""


class ParameterError(Pm5dynError, ValueError):
    """
    A parameter value is malformed or breaks its rule.

    ``parameter`` is the dotted parameter name (as in the ROS parameters file),
    ``value`` the offending value and ``reason`` the rule it breaks.
    """

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        self.parameter = parameter
        self.value = value
        self.reason = reason
        super().__init__(f'parameter {parameter!r} = {value!r}: {reason}')


class ModelError(ParameterError):
    """A model parameter (``model.*``) is missing, malformed or physically invalid."""


class SampleError(Pm5dynError, ValueError):
    """A sample cannot be computed (raised by ``DynamicsResult.raise_for_status``)."""

    def __init__(self, message: str, index: int | None = None) -> None:
        self.index = index
        where = '' if index is None else f'sample {index}: '
        super().__init__(where + message)


class InvalidInputError(SampleError):
    """The sample holds NaN/inf or otherwise unusable numbers."""


class ConstraintError(SampleError):
    """The UPU constraint has no solution with |gamma| < pi/2 (chart singularity)."""


class StrokeLimitError(SampleError):
    """A leg length is outside its stroke; ``leg`` is 1-based, ``excess`` in m."""

    def __init__(self, message: str, leg: int, excess: float,
                 index: int | None = None) -> None:
        self.leg = leg
        self.excess = excess
        super().__init__(message, index)


class SingularityError(SampleError):
    """The actuation Jacobian is singular or its condition number is above the limit."""

    def __init__(self, message: str, condition_number: float,
                 index: int | None = None) -> None:
        self.condition_number = condition_number
        super().__init__(message, index)
