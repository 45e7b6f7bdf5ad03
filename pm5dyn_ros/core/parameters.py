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
Parameter schemas: one ``ParameterSpec`` per parameter, and how raw values are checked.

A spec gives a parameter's dotted name (the ROS 2 parameter name and the key path in
``config/pm5dyn.yaml``), default, unit, meaning, bounds and whether it is read-only while
the node runs. The model's table is ``MODEL_PARAMETERS`` below; the node's own table is
``pm5dyn_ros.pipeline.config.NODE_PARAMETERS``. Everything else is derived from these two
tables: the checks (``coerce``), the ROS parameter descriptors, the README tables and the
commented parameters file (``pm5dyn_ros.pipeline.params_file``).

Reading a ROS 2 parameters file (``ros_parameters_section``, ``flatten_parameters``) is
here too, because the library and the node read the same file.
"""

from __future__ import annotations

from dataclasses import dataclass
import difflib
import math
from typing import Any, Dict, Mapping, Optional, Tuple, Type, Union

from pm5dyn_ros.core.errors import ModelError, ParameterError

ParameterValue = Union[bool, int, float, str, Tuple[float, ...], Tuple[str, ...]]

NUM_LEGS = 5


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter: default, unit, meaning, bounds and read-only flag.

    The type follows the default: float (double), int (integer), bool, str (string), a
    tuple of floats (double array of that length) or of strings (string array). Bounds
    apply to every element: ``low`` / ``high`` inclusive unless ``low_open`` /
    ``high_open``. ``rule`` describes a check made on the whole set (e.g. positive
    definite), ``default_text`` a readable form of a long default, for the docs. A
    ``per_leg`` array (one value per leg) also takes a list of one value, for every leg.
    """

    name: str
    default: ParameterValue
    unit: str
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    high_open: bool = False
    read_only: bool = False
    rule: str = ''
    default_text: str = ''
    per_leg: bool = False

    def __post_init__(self) -> None:
        """Reject a ``per_leg`` spec that is not a double array of one value per leg."""
        if self.per_leg and self.length != NUM_LEGS:
            raise ValueError(f'per-leg parameter {self.name!r} needs {NUM_LEGS} defaults')

    @property
    def length(self) -> Optional[int]:
        """Return the array length, or None for a scalar."""
        return len(self.default) if isinstance(self.default, tuple) else None

    @property
    def kind(self) -> str:
        """Return the ROS 2 parameter type: double, double[], integer, bool, string(s)."""
        d = self.default
        if isinstance(d, tuple):
            return 'string[]' if d and isinstance(d[0], str) else 'double[]'
        if isinstance(d, bool):
            return 'bool'
        if isinstance(d, int):
            return 'integer'
        return 'double' if isinstance(d, float) else 'string'

    def range_text(self) -> str:
        """Return the bounds as text: '> 0.0', '>= 1.0', '[1, 10000]', '' when unbounded."""
        integer = self.kind == 'integer'
        low, high = _fmt(self.low, integer), _fmt(self.high, integer)
        if self.low is not None and self.high is not None:
            return (f"{'(' if self.low_open else '['}{low}, {high}"
                    f"{')' if self.high_open else ']'}")
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {low}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {high}"
        return ''


def _fmt(v: Optional[float], integer: bool) -> str:
    if v is None:
        return ''
    return str(int(v)) if integer else repr(float(v))


def spec_table(*specs: ParameterSpec) -> Dict[str, ParameterSpec]:
    """Return the specs keyed by name (rejecting a name given twice)."""
    table: Dict[str, ParameterSpec] = {}
    for spec in specs:
        if spec.name in table:
            raise ValueError(f'parameter {spec.name!r} is defined twice')
        table[spec.name] = spec
    return table


def coerce(spec: ParameterSpec, raw: Any,
           error: Type[ParameterError] = ModelError) -> ParameterValue:
    """
    Return ``raw`` converted to the spec's type, checked for shape, finiteness, bounds.

    Raises ``error`` (a ``ParameterError``) naming the parameter, the value and the rule.
    """
    kind = spec.kind
    if kind == 'double':
        value = _number(spec, raw, error)
        _check_bounds(spec, (value,), raw, error)
        return value
    if kind == 'double[]':
        items = _numbers(spec, raw, error)
        _check_bounds(spec, items, raw, error)
        return items
    if kind == 'integer':
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise error(spec.name, raw, 'expected an integer')
        _check_bounds(spec, (float(raw),), raw, error)
        return int(raw)
    if kind == 'bool':
        if not isinstance(raw, bool):
            raise error(spec.name, raw, 'expected true or false')
        return raw
    if kind == 'string':
        if not isinstance(raw, str):
            raise error(spec.name, raw, 'expected a string')
        return raw
    if isinstance(raw, str) or not all(isinstance(v, str) for v in _iterable(raw)):
        raise error(spec.name, raw, 'expected a list of strings')
    return tuple(raw)


def unknown_name(name: str, table: Mapping[str, ParameterSpec]) -> str:
    """Return why ``name`` is refused: not in ``table``, with the nearest names if any."""
    near = difflib.get_close_matches(name, list(table), n=3, cutoff=0.85)
    if near:
        return 'unknown parameter; did you mean ' + ' or '.join(map(repr, near)) + '?'
    groups = sorted({n.rsplit('.', 1)[0] + '.*' if '.' in n else n for n in table})
    return 'unknown parameter; the known ones are ' + ', '.join(groups)


def _iterable(raw: Any) -> Tuple[Any, ...]:
    try:
        return tuple(raw)
    except TypeError:
        return (None,)


def _number(spec: ParameterSpec, raw: Any, error: Type[ParameterError]) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) and not (
            hasattr(raw, 'dtype') and getattr(raw, 'shape', None) == ()):
        raise error(spec.name, raw, 'expected a number')
    value = float(raw)
    if not math.isfinite(value):
        raise error(spec.name, raw, 'must be finite')
    return value


def _numbers(spec: ParameterSpec, raw: Any, error: Type[ParameterError]) -> Tuple[float, ...]:
    want = spec.length
    try:
        items = [float(v) for v in raw if not isinstance(v, bool)]
        ok = not isinstance(raw, str) and len(items) == len(raw)
    except (TypeError, ValueError):
        ok = False
    counts = f'1 (every leg) or {want}' if spec.per_leg else f'{want}'
    if not ok:
        raise error(spec.name, raw, f'expected a list of {counts} numbers')
    if spec.per_leg and len(items) == 1:
        items = items * NUM_LEGS
    if len(items) != want:
        raise error(spec.name, raw, f'expected {counts} numbers, got {len(items)}')
    if not all(math.isfinite(v) for v in items):
        raise error(spec.name, raw, 'every element must be finite')
    return tuple(items)


def _check_bounds(spec: ParameterSpec, items: Tuple[float, ...], raw: Any,
                  error: Type[ParameterError]) -> None:
    both = spec.low is not None and spec.high is not None
    for v in items:
        if (spec.low is not None and (v <= spec.low if spec.low_open else v < spec.low)) or (
                spec.high is not None and (v >= spec.high if spec.high_open else v > spec.high)):
            raise error(spec.name, raw, f"must be {'in ' if both else ''}{spec.range_text()}")


def _ring(radius: float, degrees: Tuple[float, ...]) -> Tuple[float, ...]:
    """Flat x, y, z triples of points on a circle in the z = 0 plane (docs/model.md)."""
    out: list = []
    for deg in degrees:
        a = math.radians(deg)
        out += [radius * math.cos(a), radius * math.sin(a), 0.0]
    return tuple(out)


_X_AXIS = (1.0, 0.0, 0.0)
_INERTIA = 'kg*m^2'
_PD = 'positive definite, triangle inequality'
_AXISYMMETRIC = 'axisymmetric (Ixx = Iyy, no products)'
_GEOMETRY = 'model.geometry.'


def _body(prefix: str, what: str, mass: float, inertia: Tuple[float, ...], frame: str,
          rule: str = _PD, com: Optional[Tuple[float, str]] = None) -> Tuple[ParameterSpec, ...]:
    """Return the mass, inertia (and CoM offset) specs of one rigid body."""
    specs = (
        ParameterSpec(f'{prefix}.mass', mass, 'kg', f'{what} mass', low=0.0, low_open=True),
        ParameterSpec(f'{prefix}.inertia', inertia, _INERTIA,
                      f'{what} inertia about its CoM, frame {frame}: Ixx Iyy Izz Ixy Ixz Iyz',
                      rule=rule),
    )
    if com is not None:
        specs += (ParameterSpec(f'{prefix}.com_offset', com[0], 'm', com[1], low=0.0),)
    return specs


_LIMITS = 'model.limits.'


def _limit(name: str, unit: str, what: str) -> ParameterSpec:
    """Return the spec of one drive limit: per leg, 0 = no limit (docs/limits.md)."""
    return ParameterSpec(_LIMITS + name, (0.0,) * NUM_LEGS, unit,
                         f'drive limit: {what}, legs 1..5 (0 = no limit)', low=0.0,
                         rule='one value for every leg, or 5', per_leg=True)


#: Every model parameter; the defaults are the paper's machine (docs/model.md section 2).
MODEL_PARAMETERS: Dict[str, ParameterSpec] = spec_table(
    ParameterSpec('model.gravity', (0.0, 0.0, -9.81), 'm/s^2', 'gravity in {A}'),
    ParameterSpec(_GEOMETRY + 'base_joints', _ring(0.55, (0, 72, 144, -144, -72)), 'm',
                  'base joint centres A_1..A_5 in {A}, flat x,y,z triples', read_only=True,
                  default_text='0.55 (cos phi, sin phi, 0), phi = 0, 72, 144, -144, -72 deg'),
    ParameterSpec(_GEOMETRY + 'platform_joints', _ring(0.30, (0, 30, 110, -110, -30)), 'm',
                  'platform joint centres b_1..b_5 in {B}, flat x,y,z triples',
                  read_only=True,
                  default_text='0.30 (cos psi, sin psi, 0), psi = 0, 30, 110, -110, -30 deg'),
    ParameterSpec(_GEOMETRY + 'stroke_min', (0.90,) * NUM_LEGS, 'm',
                  'shortest leg length l_k, legs 1..5', low=0.0, low_open=True,
                  read_only=True, rule='< stroke_max'),
    ParameterSpec(_GEOMETRY + 'stroke_max', (1.40,) * NUM_LEGS, 'm',
                  'longest leg length l_k, legs 1..5', low=0.0, low_open=True,
                  read_only=True, rule='> stroke_min'),
    ParameterSpec(_GEOMETRY + 'upu_base_axis', _X_AXIS, '1',
                  'UPU base U joint outer axis u1 in {A}', read_only=True, rule='unit'),
    ParameterSpec(_GEOMETRY + 'upu_platform_axis', _X_AXIS, '1',
                  'UPU platform U joint outer axis u5 in {B}', read_only=True, rule='unit'),
    ParameterSpec(_GEOMETRY + 'home_pose', (0.0, 0.0, 0.98, 0.0, 0.0), 'm, rad',
                  'home pose (X, Y, Z, alpha, beta)', read_only=True,
                  rule='inside the strokes, regular'),
    ParameterSpec(_GEOMETRY + 'max_condition_number', 1000.0, '1',
                  '1-norm condition number of the 5x5 actuation Jacobian above which a '
                  'pose is near-singular', low=1.0),
    *_body('model.platform', 'platform', 105.85, (2.744, 1.920, 1.854, 0.0, 0.0, 0.0),
           '{B}'),
    ParameterSpec('model.platform.com', (0.0, 0.0, 0.0), 'm', 'platform CoM in {B}'),
    *_body('model.ups_cylinder', 'UPS cylinder (swing rod, legs 2..5)', 26.0,
           (1.255, 1.255, 0.033, 0.0, 0.0, 0.0), 'z along the leg', _AXISYMMETRIC,
           (0.38, 'UPS cylinder CoM distance from A_k along n_k')),
    *_body('model.ups_piston', 'UPS piston (telescopic rod, legs 2..5)', 8.45,
           (0.528, 0.528, 0.0016, 0.0, 0.0, 0.0), 'z along the leg', _AXISYMMETRIC,
           (0.44, 'UPS piston CoM distance from P_k back along n_k')),
    *_body('model.upu_base_cross', 'UPU base cross', 0.77,
           (0.0038, 0.0029, 0.0011, 0.0, 0.0, 0.0), 'x=u1, y=u2, z=u1 x u2'),
    *_body('model.upu_cylinder', 'UPU cylinder', 26.0, (1.255, 1.255, 0.033, 0.0, 0.0, 0.0),
           'x=u2 x s, y=u2, z=s', com=(0.38, 'UPU cylinder CoM distance from A_1 along s')),
    *_body('model.upu_piston', 'UPU piston', 9.6, (0.600, 0.600, 0.0018, 0.0, 0.0, 0.0),
           'x=u2 x s, y=u2, z=s', com=(0.44, 'UPU piston CoM distance from P_1 back along s')),
    *_body('model.upu_platform_cross', 'UPU platform cross', 0.588,
           (0.0029, 0.0022, 0.0008, 0.0, 0.0, 0.0), 'x=w, y=u2, z=w x u2'),
    *_body('model.upu_flange', 'UPU flange (moves with {B}, CoM at P_1)', 0.28,
           (0.0002, 0.0002, 0.0002, 0.0, 0.0, 0.0), '{B}'),
    ParameterSpec('model.actuators.viscous', (0.0,) * NUM_LEGS, 'N*s/m',
                  'viscous friction per leg', low=0.0),
    ParameterSpec('model.actuators.coulomb', (0.0,) * NUM_LEGS, 'N',
                  'Coulomb friction per leg', low=0.0),
    ParameterSpec('model.actuators.coulomb_velocity', 0.001, 'm/s',
                  'tanh smoothing velocity of the Coulomb term', low=0.0, low_open=True),
    ParameterSpec('model.actuators.rotor_inertia', (0.0,) * NUM_LEGS, _INERTIA,
                  'motor + screw inertia per leg', low=0.0),
    ParameterSpec('model.actuators.screw_lead', (0.01,) * NUM_LEGS, 'm',
                  'ball-screw lead per leg (m per revolution)', low=0.0, low_open=True),
    _limit('peak_force', 'N', 'peak actuator force |f|'),
    _limit('rms_force', 'N', 'continuous (RMS) actuator force over rms_window'),
    _limit('speed', 'm/s', 'leg speed |ldot|'),
    _limit('acceleration', 'm/s^2', 'leg acceleration |lddot|'),
    _limit('power', 'W', 'motor power |f ldot|'),
    ParameterSpec(_LIMITS + 'rms_window', 0.0, 's',
                  'window of the RMS force (0 = the whole trajectory, the duty cycle; '
                  'docs/limits.md)', low=0.0),
)


def ros_parameters_section(doc: Any, node_name: str, source: str) -> Dict[str, Any]:
    """
    Return the ``ros__parameters`` mapping for ``node_name`` in a parameters file.

    The node entry may be ``node_name``, ``/node_name``, a namespaced ``/ns/node_name``
    or the wildcard ``/**``.
    """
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
