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
ROS 2 parameter descriptors and declaration from the parameter tables.

Every parameter of the node and the model is defined once, in ``MODEL_PARAMETERS`` and
``NODE_PARAMETERS``; this module turns a ``ParameterSpec`` into a ``ParameterDescriptor``
(type, unit and rule in the description, range for scalars, read-only flag) and declares
a whole table. A value that rclpy's descriptor check refuses (wrong type, out of range)
is reported as our own ``ParameterError`` with the table's rule, so every bad value in a
parameters file ends in the same one-line message, whichever layer refuses it.

An integer given for a double parameter (``mass: 150`` in YAML, ``-p ...:=150``, ``ros2
param set ... 150``) is taken as that double, as the library and the offline tools take
it: ``widened`` turns it into a double before rclpy's type check, in the overrides when
``declare`` declares and in the pre-set callback of ``accept_integers`` at run time.
"""

from __future__ import annotations

import sys
from typing import Any, Dict, Mapping, Type

from pm5dyn_ros.core.errors import ParameterError
from pm5dyn_ros.core.parameters import coerce, ParameterSpec
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'double[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
    'string[]': ParameterType.PARAMETER_STRING_ARRAY,
}
_FLOAT_MAX = sys.float_info.max
_INT_MAX = 2 ** 63 - 1


def descriptor(spec: ParameterSpec, constraints: str = '') -> ParameterDescriptor:
    """
    Return the ROS 2 descriptor of one parameter.

    rclpy checks ranges of scalars only and inclusively; the table's rule (open bounds,
    array elements, whole-set rules) is checked by ``coerce`` and the model build.
    """
    kind = spec.kind
    count = f'1 or {spec.length}' if spec.per_leg else str(spec.length)
    shape = f'{count} numbers, ' if kind == 'double[]' else ''
    unit = f' [{shape}{spec.unit}]' if spec.unit else ''
    rules = '; '.join(r for r in (spec.range_text(), spec.rule) if r)
    kwargs: Dict[str, Any] = {}
    if kind == 'double' and (spec.low is not None or spec.high is not None):
        kwargs['floating_point_range'] = [FloatingPointRange(
            from_value=-_FLOAT_MAX if spec.low is None else float(spec.low),
            to_value=_FLOAT_MAX if spec.high is None else float(spec.high), step=0.0)]
    if kind == 'integer' and (spec.low is not None or spec.high is not None):
        kwargs['integer_range'] = [IntegerRange(
            from_value=-_INT_MAX if spec.low is None else int(spec.low),
            to_value=_INT_MAX if spec.high is None else int(spec.high), step=1)]
    return ParameterDescriptor(
        name=spec.name, type=_TYPES[kind],
        description=spec.description + unit + (f' ({rules})' if rules else ''),
        additional_constraints=constraints, read_only=spec.read_only, **kwargs)


def declare(node: Node, specs: Mapping[str, ParameterSpec], error: Type[ParameterError],
            constraints: str = '') -> Dict[str, Any]:
    """
    Declare every parameter of a table on ``node``; return {name: value}.

    The values are the overrides (a parameters file, ``-p``) or the defaults. A value
    rclpy refuses raises ``error`` naming the parameter, the value and the table's rule.
    """
    values: Dict[str, Any] = {}
    overrides: Dict[str, Parameter] = getattr(node, '_parameter_overrides', {})
    for name, spec in specs.items():
        if name in overrides:
            overrides[name] = widened(overrides[name], spec)
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        try:
            values[name] = node.declare_parameter(name, default,
                                                  descriptor(spec, constraints)).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise _refusal(node, spec, error, exc) from None
    return values


def accept_integers(node: Node, *tables: Mapping[str, ParameterSpec]) -> None:
    """
    Let ``ros2 param set`` give an integer for a double parameter of ``tables``.

    One pre-set callback for all the node's tables: rclpy concatenates the lists that its
    pre-set callbacks return, so each parameter must come back from exactly one.
    """
    specs = {name: spec for table in tables for name, spec in table.items()}
    node.add_pre_set_parameters_callback(
        lambda params: [widened(p, specs[p.name]) if p.name in specs else p for p in params])


def widened(param: Parameter, spec: ParameterSpec) -> Parameter:
    """Return an integer (array) value of a double (array) parameter as doubles."""
    if spec.kind == 'double' and param.type_ is Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if spec.kind == 'double[]' and param.type_ is Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in param.value])
    return param


def _refusal(node: Node, spec: ParameterSpec, error: Type[ParameterError],
             exc: Exception) -> ParameterError:
    """Return our error for a value rclpy refused (the override it came from, if known)."""
    override = getattr(node, '_parameter_overrides', {}).get(spec.name)
    if override is None:
        return error(spec.name, str(exc), f'refused by rclpy ({spec.kind})')
    value = override.value
    try:
        coerce(spec, list(value) if isinstance(value, (list, tuple)) or hasattr(
            value, 'tolist') else value, error)
    except ParameterError as ours:
        return ours
    return error(spec.name, value, f'expected {spec.kind} {spec.range_text()}'.rstrip())
