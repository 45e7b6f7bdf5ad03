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
Building and validating a ``Model`` from parameters (docs/model.md 2-4).

``model_from_parameters`` takes any subset of the dotted parameter names of
``MODEL_PARAMETERS`` (the rest keep their defaults: the paper's machine), checks every
value against its spec, then the rules that concern several values (inertia tensors,
unit axes, strokes) and finally that the home pose can be computed: inside the strokes,
the UPU constraint solvable, not near-singular. This last check runs the inverse
dynamics, which is why validation lives here and not in ``model``. Every failure is a
``ModelError`` naming the parameter, the value and the rule.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Mapping, Tuple, Union

import numpy as np
from pm5dyn_ros.core.dynamics import inverse_dynamics
from pm5dyn_ros.core.errors import ModelError
from pm5dyn_ros.core.limits import DriveLimits, Quantity
from pm5dyn_ros.core.model import Body, Inertia, Model, Vec3f
from pm5dyn_ros.core.parameters import (
    coerce, flatten_parameters, MODEL_PARAMETERS, NUM_LEGS, ParameterValue,
    ros_parameters_section, unknown_name,
)
from pm5dyn_ros.core.result import Status
import yaml

_UNIT_TOL = 1e-6
#: Parameter prefix of each body of the model (``Model`` field name -> prefix).
BODIES: Dict[str, str] = {
    'platform': 'model.platform', 'ups_cylinder': 'model.ups_cylinder',
    'ups_piston': 'model.ups_piston', 'upu_base_cross': 'model.upu_base_cross',
    'upu_cylinder': 'model.upu_cylinder', 'upu_piston': 'model.upu_piston',
    'upu_platform_cross': 'model.upu_platform_cross', 'upu_flange': 'model.upu_flange',
}
_AXISYMMETRIC_BODIES = ('ups_cylinder', 'ups_piston')
#: The vector and scalar fields of ``Model`` and their parameter names.
_FIELDS: Dict[str, str] = {
    'gravity': 'model.gravity', 'base_joints': 'model.geometry.base_joints',
    'platform_joints': 'model.geometry.platform_joints',
    'stroke_min': 'model.geometry.stroke_min', 'stroke_max': 'model.geometry.stroke_max',
    'upu_base_axis': 'model.geometry.upu_base_axis',
    'upu_platform_axis': 'model.geometry.upu_platform_axis',
    'home_pose': 'model.geometry.home_pose',
    'max_condition_number': 'model.geometry.max_condition_number',
    'platform_com': 'model.platform.com', 'viscous': 'model.actuators.viscous',
    'coulomb': 'model.actuators.coulomb',
    'coulomb_velocity': 'model.actuators.coulomb_velocity',
    'rotor_inertia': 'model.actuators.rotor_inertia',
    'screw_lead': 'model.actuators.screw_lead',
}
#: The drive limits' parameter names (``DriveLimits`` field -> name); 0 = no limit.
LIMITS: Dict[str, str] = {**{q.value: f'model.limits.{q.value}' for q in Quantity},
                          'rms_window': 'model.limits.rms_window'}
_TRIPLES = ('gravity', 'base_joints', 'platform_joints', 'platform_com')


def default_model() -> Model:
    """Return the embedded default: the paper's machine (docs/model.md 2-4)."""
    return model_from_parameters({})


def model_from_parameters(overrides: Mapping[str, Any]) -> Model:
    """
    Build a validated model from dotted parameter names; missing ones keep the default.

    Raises ``ModelError`` naming the parameter and value for an unknown name, a wrong
    type or length, a non-finite number or a physically invalid value.
    """
    for name, raw in overrides.items():
        if name not in MODEL_PARAMETERS:
            raise ModelError(name, raw, unknown_name(name, MODEL_PARAMETERS))
    values = {name: coerce(spec, overrides.get(name, spec.default))
              for name, spec in MODEL_PARAMETERS.items()}
    model = _assemble(values)
    check_home_pose(model)
    return model


def model_from_yaml(path: Union[str, Path], node_name: str = 'dynamics_node') -> Model:
    """
    Build a validated model from a ROS 2 parameters file (``model.*`` parameters).

    The node entry may be ``dynamics_node``, a namespaced ``/ns/dynamics_node``, or the
    wildcard ``/**``; other parameters in it are ignored.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ModelError('file', str(path), f'cannot read parameters file: {exc}')
    flat = flatten_parameters(ros_parameters_section(doc, node_name, str(path)))
    return model_from_parameters({k: v for k, v in flat.items() if k.startswith('model.')})


def model_parameters(model: Model) -> Dict[str, ParameterValue]:
    """Return every model parameter of ``model`` under its dotted name."""
    out: Dict[str, ParameterValue] = {}
    for attr, name in _FIELDS.items():
        value = getattr(model, attr)
        out[name] = (tuple(float(v) for v in np.ravel(value)) if isinstance(value, tuple)
                     else float(value))
    for attr, prefix in BODIES.items():
        body: Body = getattr(model, attr)
        out[f'{prefix}.mass'] = body.mass
        out[f'{prefix}.inertia'] = body.inertia
        if f'{prefix}.com_offset' in MODEL_PARAMETERS:
            out[f'{prefix}.com_offset'] = body.com_offset
    for attr, name in LIMITS.items():
        value = getattr(model.limits, attr)
        out[name] = tuple(map(float, value)) if isinstance(value, tuple) else float(value)
    return {name: out[name] for name in MODEL_PARAMETERS}


def _assemble(v: Dict[str, ParameterValue]) -> Model:
    """Check the rules that concern several values and construct the Model."""
    smin, smax = v['model.geometry.stroke_min'], v['model.geometry.stroke_max']
    for k in range(NUM_LEGS):
        if smin[k] >= smax[k]:  # type: ignore[index]
            raise ModelError('model.geometry.stroke_min', smin,
                             f'leg {k + 1}: stroke_min {smin[k]} >= '  # type: ignore[index]
                             f'stroke_max {smax[k]}')  # type: ignore[index]
    bodies = {attr: _body(v, prefix, attr in _AXISYMMETRIC_BODIES)
              for attr, prefix in BODIES.items()}
    fields: Dict[str, Any] = {}
    for attr, name in _FIELDS.items():
        value = v[name]
        if attr in ('upu_base_axis', 'upu_platform_axis'):
            value = _unit(name, value)  # type: ignore[arg-type]
        if attr in _TRIPLES:
            value = _triples(value)  # type: ignore[arg-type]
            value = value[0] if attr in ('gravity', 'platform_com') else value
        fields[attr] = value
    limits = DriveLimits(**{attr: v[name] for attr, name in LIMITS.items()})  # type: ignore
    return Model(**fields, **bodies, limits=limits)


def _body(v: Dict[str, ParameterValue], prefix: str, axisymmetric: bool) -> Body:
    inertia = check_inertia(f'{prefix}.inertia', v[f'{prefix}.inertia'],  # type: ignore
                            axisymmetric)
    return Body(float(v[f'{prefix}.mass']), inertia,  # type: ignore[arg-type]
                float(v.get(f'{prefix}.com_offset', 0.0)))  # type: ignore[arg-type]


def check_inertia(name: str, value: Tuple[float, ...], axisymmetric: bool = False) -> Inertia:
    """
    Return a valid inertia tensor: positive definite, triangle inequality, symmetry.

    ``axisymmetric`` bodies (the UPS leg bodies, which do not spin about their axis:
    docs/model.md section 4) also need Ixx == Iyy and no products of inertia.
    """
    ixx, iyy, izz, ixy, ixz, iyz = value
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] <= 0.0:
        raise ModelError(name, value, f'not positive definite (eigenvalues {eig.tolist()})')
    tol = 1e-9 * eig[-1]
    if eig[2] > eig[0] + eig[1] + tol:
        raise ModelError(name, value, 'violates the triangle inequality of principal moments'
                         f' ({eig[2]:.6g} > {eig[0]:.6g} + {eig[1]:.6g}): not a rigid body')
    if axisymmetric and (abs(ixx - iyy) > 1e-12 * max(ixx, iyy) or ixy or ixz or iyz):
        raise ModelError(name, value, 'a UPS leg body must be axisymmetric about its leg '
                         'axis: Ixx == Iyy and no products of inertia (legs do not spin, '
                         'so a transverse asymmetry cannot be modelled; docs/model.md 4)')
    return (ixx, iyy, izz, ixy, ixz, iyz)


def _unit(name: str, value: Tuple[float, ...]) -> Vec3f:
    n = float(np.sqrt(sum(v * v for v in value)))
    if abs(n - 1.0) > _UNIT_TOL:
        raise ModelError(name, value, f'must be a unit vector (norm is {n:.9g})')
    return (value[0], value[1], value[2])


def _triples(value: Tuple[float, ...]) -> Tuple[Vec3f, ...]:
    return tuple((value[i], value[i + 1], value[i + 2]) for i in range(0, len(value), 3))


def check_home_pose(model: Model) -> None:
    """Reject a model whose home pose is unsolvable, singular or outside the strokes."""
    home = model.home_pose
    res = inverse_dynamics(model, home, (0.0,) * 5, (0.0,) * 5)
    name = 'model.geometry.home_pose'
    if res.status & Status.CONSTRAINT_UNSOLVABLE:
        raise ModelError(name, home, 'the UPU constraint has no solution |gamma| < pi/2 here')
    if res.status & Status.STROKE_LIMIT:
        k = int(np.argmin(res.stroke_margin))
        raise ModelError(name, home, f'leg {k + 1} length {res.l[k]:.6g} m is outside its '
                         f'stroke [{model.stroke_min[k]}, {model.stroke_max[k]}] m')
    if res.status & Status.SINGULAR:
        raise ModelError(name, home, f'near-singular: condition number {res.cond:.6g} > '
                         f'model.geometry.max_condition_number {model.max_condition_number}')
    if res.status:
        raise ModelError(name, home, f'cannot be computed ({res.status!r}); check the '
                         'geometry and masses')
