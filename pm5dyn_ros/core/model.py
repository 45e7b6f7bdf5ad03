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
"""The validated, immutable model of a 4-UPS-UPU machine (spec MECHANISM.md 2-4).

Parameters have dotted names (``model.platform.mass``), exactly the ROS 2 parameter names
the node declares and the keys of ``config/pm5dyn.yaml``. ``PARAMETERS`` holds every
parameter with its default (the paper's machine, spec 4), unit and lower bound; a
``Model`` is built from any subset of them (the rest keep their defaults), validated as a
whole, and never changes afterwards. Per-sample quantities live elsewhere.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import numpy as np
import yaml

from pm5dyn_ros.core.errors import ModelError

Vec3f = Tuple[float, float, float]
Inertia = Tuple[float, float, float, float, float, float]  # Ixx Iyy Izz Ixy Ixz Iyz

ParameterValue = Union[float, Tuple[float, ...]]

NUM_LEGS = 5


@dataclass(frozen=True)
class ParameterSpec:
    """One model parameter: default, shape, unit, meaning and lower bound."""

    name: str
    default: ParameterValue
    unit: str
    description: str
    minimum: Optional[float] = None      # inclusive lower bound of every element
    positive: bool = False               # strictly > 0

    @property
    def length(self) -> Optional[int]:
        """Array length, or None for a scalar."""
        return len(self.default) if isinstance(self.default, tuple) else None


def _ring(radius: float, degrees: Tuple[float, ...]) -> Tuple[float, ...]:
    """Flat x, y, z triples of points on a circle in the z = 0 plane (spec 2)."""
    out: list = []
    for deg in degrees:
        a = math.radians(deg)
        out += [radius * math.cos(a), radius * math.sin(a), 0.0]
    return tuple(out)


_EULER_AXIS_X = (1.0, 0.0, 0.0)


def _specs(*specs: ParameterSpec) -> Dict[str, ParameterSpec]:
    return {s.name: s for s in specs}


PARAMETERS: Dict[str, ParameterSpec] = _specs(
    ParameterSpec('model.gravity', (0.0, 0.0, -9.81), 'm/s^2', 'gravity in {A}'),
    ParameterSpec('model.geometry.base_joints', _ring(0.55, (0, 72, 144, -144, -72)), 'm',
                  'base joint centres A_1..A_5 in {A}, flat x,y,z triples'),
    ParameterSpec('model.geometry.platform_joints',
                  _ring(0.30, (0, 30, 110, -110, -30)), 'm',
                  'platform joint centres b_1..b_5 in {B}, flat x,y,z triples'),
    ParameterSpec('model.geometry.stroke_min', (0.90,) * NUM_LEGS, 'm',
                  'shortest leg length l_k', positive=True),
    ParameterSpec('model.geometry.stroke_max', (1.40,) * NUM_LEGS, 'm',
                  'longest leg length l_k', positive=True),
    ParameterSpec('model.geometry.upu_base_axis', _EULER_AXIS_X, '1',
                  'UPU base U joint outer axis u1 (unit) in {A}'),
    ParameterSpec('model.geometry.upu_platform_axis', _EULER_AXIS_X, '1',
                  'UPU platform U joint outer axis u5 (unit) in {B}'),
    ParameterSpec('model.geometry.home_pose', (0.0, 0.0, 0.98, 0.0, 0.0), 'm, rad',
                  'home pose (X, Y, Z, alpha, beta); must lie inside the strokes'),
    ParameterSpec('model.geometry.max_condition_number', 1000.0, '1',
                  '1-norm condition number of the 5x5 actuation Jacobian above which a '
                  'pose is near-singular', minimum=1.0),
    ParameterSpec('model.platform.mass', 105.85, 'kg', 'platform mass', positive=True),
    ParameterSpec('model.platform.inertia', (2.744, 1.920, 1.854, 0.0, 0.0, 0.0), 'kg*m^2',
                  'platform inertia about its CoM in {B}: Ixx Iyy Izz Ixy Ixz Iyz'),
    ParameterSpec('model.platform.com', (0.0, 0.0, 0.0), 'm', 'platform CoM in {B}'),
    ParameterSpec('model.ups_cylinder.mass', 26.0, 'kg', 'UPS cylinder (swing rod) mass',
                  positive=True),
    ParameterSpec('model.ups_cylinder.inertia', (1.255, 1.255, 0.033, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPS cylinder inertia, z along the leg (Ixx = Iyy)'),
    ParameterSpec('model.ups_cylinder.com_offset', 0.38, 'm',
                  'UPS cylinder CoM distance from A_k along n_k', minimum=0.0),
    ParameterSpec('model.ups_piston.mass', 8.45, 'kg', 'UPS piston (telescopic rod) mass',
                  positive=True),
    ParameterSpec('model.ups_piston.inertia', (0.528, 0.528, 0.0016, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPS piston inertia, z along the leg (Ixx = Iyy)'),
    ParameterSpec('model.ups_piston.com_offset', 0.44, 'm',
                  'UPS piston CoM distance from P_k back along n_k', minimum=0.0),
    ParameterSpec('model.upu_base_cross.mass', 0.77, 'kg', 'UPU base cross mass',
                  positive=True),
    ParameterSpec('model.upu_base_cross.inertia', (0.0038, 0.0029, 0.0011, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPU base cross inertia, frame x=u1, y=u2, z=u1 x u2'),
    ParameterSpec('model.upu_cylinder.mass', 26.0, 'kg', 'UPU cylinder mass', positive=True),
    ParameterSpec('model.upu_cylinder.inertia', (1.255, 1.255, 0.033, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPU cylinder inertia, frame x=u2 x s, y=u2, z=s'),
    ParameterSpec('model.upu_cylinder.com_offset', 0.38, 'm',
                  'UPU cylinder CoM distance from A_1 along s', minimum=0.0),
    ParameterSpec('model.upu_piston.mass', 9.6, 'kg', 'UPU piston mass', positive=True),
    ParameterSpec('model.upu_piston.inertia', (0.600, 0.600, 0.0018, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPU piston inertia, frame x=u2 x s, y=u2, z=s'),
    ParameterSpec('model.upu_piston.com_offset', 0.44, 'm',
                  'UPU piston CoM distance from P_1 back along s', minimum=0.0),
    ParameterSpec('model.upu_platform_cross.mass', 0.588, 'kg', 'UPU platform cross mass',
                  positive=True),
    ParameterSpec('model.upu_platform_cross.inertia',
                  (0.0029, 0.0022, 0.0008, 0.0, 0.0, 0.0), 'kg*m^2',
                  'UPU platform cross inertia, frame x=w, y=u2, z=w x u2'),
    ParameterSpec('model.upu_flange.mass', 0.28, 'kg', 'UPU flange mass (moves with {B})',
                  positive=True),
    ParameterSpec('model.upu_flange.inertia', (0.0002, 0.0002, 0.0002, 0.0, 0.0, 0.0),
                  'kg*m^2', 'UPU flange inertia about P_1 in {B}'),
    ParameterSpec('model.actuators.viscous', (0.0,) * NUM_LEGS, 'N*s/m',
                  'viscous friction per leg', minimum=0.0),
    ParameterSpec('model.actuators.coulomb', (0.0,) * NUM_LEGS, 'N',
                  'Coulomb friction per leg', minimum=0.0),
    ParameterSpec('model.actuators.coulomb_velocity', 0.001, 'm/s',
                  'tanh smoothing velocity of the Coulomb term', positive=True),
    ParameterSpec('model.actuators.rotor_inertia', (0.0,) * NUM_LEGS, 'kg*m^2',
                  'motor + screw inertia per leg', minimum=0.0),
    ParameterSpec('model.actuators.screw_lead', (0.01,) * NUM_LEGS, 'm',
                  'ball-screw lead per leg (m per revolution)', positive=True),
)

_UNIT_TOL = 1e-6


@dataclass(frozen=True)
class Body:
    """A rigid body: mass, inertia about its CoM in its body frame, CoM offset."""

    mass: float
    inertia: Inertia
    com_offset: float = 0.0


@dataclass(frozen=True)
class Model:
    """An immutable, validated 4-UPS-UPU model. Build it with a ``from_*`` method."""

    gravity: Vec3f
    base_joints: Tuple[Vec3f, ...]
    platform_joints: Tuple[Vec3f, ...]
    stroke_min: Tuple[float, ...]
    stroke_max: Tuple[float, ...]
    upu_base_axis: Vec3f
    upu_platform_axis: Vec3f
    home_pose: Tuple[float, ...]
    max_condition_number: float
    platform: Body
    platform_com: Vec3f
    ups_cylinder: Body
    ups_piston: Body
    upu_base_cross: Body
    upu_cylinder: Body
    upu_piston: Body
    upu_platform_cross: Body
    upu_flange: Body
    viscous: Tuple[float, ...]
    coulomb: Tuple[float, ...]
    coulomb_velocity: float
    reflected_mass: Tuple[float, ...]  # rotor_inertia * (2 pi / lead)^2, kg
    has_drive_terms: bool  # any friction or rotor inertia (skipped when all zero)
    platform_rotational_inertia: Inertia = field(repr=False)  # platform + flange, {B}
    upu_rod_inertia: Inertia = field(repr=False)  # UPU cylinder + piston, same frame
    ups_transverse_inertia: float = field(repr=False)  # UPS cylinder + piston Ixx
    parameters: Mapping[str, ParameterValue] = field(repr=False, compare=False)

    @classmethod
    def default(cls) -> 'Model':
        """Return the embedded default: the paper's machine (spec 2-4)."""
        return cls.from_parameters({})

    @classmethod
    def from_parameters(cls, overrides: Mapping[str, Any]) -> 'Model':
        """Build from dotted parameter names; missing ones keep their default.

        Raises ``ModelError`` naming the parameter and value for an unknown name, a wrong
        length, a non-finite number or a physically invalid value.
        """
        values: Dict[str, ParameterValue] = {n: s.default for n, s in PARAMETERS.items()}
        for name, raw in overrides.items():
            if name not in PARAMETERS:
                raise ModelError(name, raw, 'unknown parameter (typo?); known: '
                                 + ', '.join(sorted(PARAMETERS)))
            values[name] = _coerce(PARAMETERS[name], raw)
        return _build(values)

    @classmethod
    def from_yaml(cls, path: Union[str, Path], node_name: str = 'dynamics_node') -> 'Model':
        """Build from a ROS 2 parameters file (``<node>: ros__parameters: model: ...``).

        The node entry may be ``dynamics_node``, a namespaced ``/ns/dynamics_node``, or the
        wildcard ``/**``; only the ``model.*`` parameters are read.
        """
        path = Path(path)
        try:
            doc = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ModelError('file', str(path), f'cannot read parameters file: {exc}')
        params = ros_parameters_section(doc, node_name, str(path))
        flat = flatten_parameters(params)
        return cls.from_parameters({k: v for k, v in flat.items() if k.startswith('model.')})

    def to_parameters(self) -> Dict[str, ParameterValue]:
        """Return every model parameter under its dotted name."""
        return dict(self.parameters)

    @functools.cached_property
    def kernel_parameters(self) -> bytes:
        """Return the model packed for the compiled kernel (``kernel.PARAMETER_LAYOUT``)."""
        from pm5dyn_ros.core.kernel import pack_model

        return pack_model(self)


def ros_parameters_section(doc: Any, node_name: str, source: str) -> Dict[str, Any]:
    """Return the ``ros__parameters`` mapping for ``node_name`` in a parameters file."""
    if not isinstance(doc, dict):
        raise ModelError('file', source, 'not a ROS 2 parameters file (no mapping at top)')
    for key in (node_name, '/' + node_name, '/**'):
        if isinstance(doc.get(key), dict) and 'ros__parameters' in doc[key]:
            return doc[key]['ros__parameters'] or {}
    for key, entry in doc.items():
        if (str(key).endswith('/' + node_name) and isinstance(entry, dict)
                and 'ros__parameters' in entry):
            return entry['ros__parameters'] or {}
    raise ModelError('file', source,
                     f'no "{node_name}: ros__parameters:" (nor "/**") entry in the file')


def flatten_parameters(tree: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    """Flatten nested parameter mappings into dotted names, as ROS 2 does."""
    flat: Dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _coerce(spec: ParameterSpec, raw: Any) -> ParameterValue:
    """Convert a raw value to the parameter's shape, checking length and finiteness."""
    want = spec.length
    if want is None:
        if isinstance(raw, bool) or not isinstance(raw, (int, float, np.floating, np.integer)):
            raise ModelError(spec.name, raw, 'expected a number')
        value = float(raw)
        if not math.isfinite(value):
            raise ModelError(spec.name, raw, 'must be finite')
        return value
    try:
        items = [float(v) for v in raw if not isinstance(v, bool)]
        ok = len(items) == len(raw)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ModelError(spec.name, raw, f'expected a list of {want} numbers')
    if len(items) != want:
        raise ModelError(spec.name, raw, f'expected {want} numbers, got {len(items)}')
    bad = [v for v in items if not math.isfinite(v)]
    if bad:
        raise ModelError(spec.name, raw, 'every element must be finite')
    return tuple(items)


def _check_bounds(spec: ParameterSpec, value: ParameterValue) -> None:
    items = value if isinstance(value, tuple) else (value,)
    for v in items:
        if spec.positive and not v > 0.0:
            raise ModelError(spec.name, value, 'must be > 0')
        if spec.minimum is not None and v < spec.minimum:
            raise ModelError(spec.name, value, f'must be >= {spec.minimum}')


def _inertia(name: str, value: Tuple[float, ...], axisymmetric: bool = False) -> Inertia:
    """Validate an inertia tensor: positive definite, triangle inequality, symmetry."""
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
                         'axis: Ixx == Iyy and no products of inertia (spec 4: legs do not '
                         'spin, so a transverse asymmetry cannot be modelled)')
    return (ixx, iyy, izz, ixy, ixz, iyz)


def _unit(name: str, value: Tuple[float, ...]) -> Vec3f:
    n = math.sqrt(sum(v * v for v in value))
    if abs(n - 1.0) > _UNIT_TOL:
        raise ModelError(name, value, f'must be a unit vector (norm is {n:.9g})')
    return (value[0], value[1], value[2])


def _triples(value: Tuple[float, ...]) -> Tuple[Vec3f, ...]:
    return tuple((value[i], value[i + 1], value[i + 2]) for i in range(0, len(value), 3))


def _sum_inertia(a: Inertia, b: Inertia) -> Inertia:
    return tuple(x + y for x, y in zip(a, b))  # type: ignore[return-value]


def _build(values: Dict[str, ParameterValue]) -> Model:
    """Validate the complete parameter set and construct the Model."""
    for name, spec in PARAMETERS.items():
        _check_bounds(spec, values[name])
    v = values

    def body(prefix: str, axisymmetric: bool = False) -> Body:
        inertia = _inertia(f'{prefix}.inertia', v[f'{prefix}.inertia'], axisymmetric)
        offset = v.get(f'{prefix}.com_offset', 0.0)
        return Body(float(v[f'{prefix}.mass']), inertia, float(offset))

    smin, smax = v['model.geometry.stroke_min'], v['model.geometry.stroke_max']
    for k in range(NUM_LEGS):
        if smin[k] >= smax[k]:
            raise ModelError('model.geometry.stroke_min', smin,
                             f'leg {k + 1}: stroke_min {smin[k]} >= stroke_max {smax[k]}')
    lead = v['model.actuators.screw_lead']
    rotor = v['model.actuators.rotor_inertia']
    platform = body('model.platform')
    flange = body('model.upu_flange')
    cylinder, piston = body('model.upu_cylinder'), body('model.upu_piston')
    ups_cylinder = body('model.ups_cylinder', axisymmetric=True)
    ups_piston = body('model.ups_piston', axisymmetric=True)
    model = Model(
        gravity=_triples(v['model.gravity'])[0],
        base_joints=_triples(v['model.geometry.base_joints']),
        platform_joints=_triples(v['model.geometry.platform_joints']),
        stroke_min=smin,
        stroke_max=smax,
        upu_base_axis=_unit('model.geometry.upu_base_axis',
                            v['model.geometry.upu_base_axis']),
        upu_platform_axis=_unit('model.geometry.upu_platform_axis',
                                v['model.geometry.upu_platform_axis']),
        home_pose=v['model.geometry.home_pose'],
        max_condition_number=float(v['model.geometry.max_condition_number']),
        platform=platform,
        platform_com=_triples(v['model.platform.com'])[0],
        ups_cylinder=ups_cylinder,
        ups_piston=ups_piston,
        upu_base_cross=body('model.upu_base_cross'),
        upu_cylinder=cylinder,
        upu_piston=piston,
        upu_platform_cross=body('model.upu_platform_cross'),
        upu_flange=flange,
        viscous=v['model.actuators.viscous'],
        coulomb=v['model.actuators.coulomb'],
        coulomb_velocity=float(v['model.actuators.coulomb_velocity']),
        reflected_mass=tuple(j * (2.0 * math.pi / p) ** 2 for j, p in zip(rotor, lead)),
        has_drive_terms=any(v[f'model.actuators.{n}'][k] != 0.0 for k in range(NUM_LEGS)
                            for n in ('viscous', 'coulomb', 'rotor_inertia')),
        platform_rotational_inertia=_sum_inertia(platform.inertia, flange.inertia),
        upu_rod_inertia=_sum_inertia(cylinder.inertia, piston.inertia),
        ups_transverse_inertia=ups_cylinder.inertia[0] + ups_piston.inertia[0],
        parameters=dict(values),
    )
    _check_home_pose(model)
    return model


def _check_home_pose(model: Model) -> None:
    """Reject a model whose home pose is unsolvable, singular or outside the strokes."""
    from pm5dyn_ros.core.dynamics import Status, inverse_dynamics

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
