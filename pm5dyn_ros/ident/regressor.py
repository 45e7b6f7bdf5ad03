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
The standard dynamic parameters and the regressor (docs/identification.md 1-2).

The actuator forces are linear in the inertial and drive parameters,

    f = Y(x, xd, xdd) pi + f_0(x, xd, xdd, wrench),

where ``pi`` (``STANDARD_PARAMETERS``, 63 values) holds, per rigid body, its mass, its
first moment ``m c`` about a body reference point and its inertia about that point
(``I_ref = I_com + m (|c|^2 E - c c^T)``), and per actuator k the viscous coefficient
b_k, the Coulomb level F_c,k (the tanh smoothing velocity stays fixed, so the force is
linear in F_c,k) and the rotor inertia J_k (the lead stays fixed: the reflected mass is
J_k (2 pi / lead_k)^2). ``f_0`` is the part that does not depend on ``pi``: the external
wrench mapped to the actuators. Gravity and the geometry are known.

Y is built from the kernel's own computation, column by column: f is affine in pi, so
``Y e_j = (f(pi_0 + delta_j e_j) - f(pi_0)) / delta_j`` exactly (up to rounding), with
f(pi) = ``inverse_dynamics_batch`` on a ``Model`` whose fields are converted from pi
(``model_with_parameters``: com_offset = (m l) / m, I_com = I_ref minus the
parallel-axis term). ``f_0`` is f(pi_0) minus the same forces without the wrench.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
import enum
import functools
import os
from typing import Dict, Optional, Sequence, Tuple, Union

import numpy as np
from pm5dyn_ros.core import (
    Body, default_model, inverse_dynamics_batch, kernel, Model, Pm5dynError, WrenchFrame,
)
from pm5dyn_ros.core.dynamics import solve_rows

NUM_LEGS = 5


class IdentificationErrorCode(enum.IntEnum):
    """Why an identification failed; the values are meant as process exit codes."""

    BAD_INPUT = 2            # wrong shapes or lengths of the arrays
    NAN_IN_DATA = 3          # NaN or inf in the states, forces or wrench
    INVALID_SAMPLES = 4      # samples the kernel flags (stroke, singular, unsolvable)
    TOO_FEW_SAMPLES = 5      # fewer equations than base parameters (plus margin)
    ILL_CONDITIONED = 6      # some base parameters are not excited by the data
    NOT_CONVERGED = 7        # the physically consistent fit failed
    INCONSISTENT_MODEL = 8   # the identified values do not give a valid Model
    MISSING_DEPENDENCY = 9   # the consistent fit's solver (cvxpy, Clarabel) is missing


class IdentificationError(Pm5dynError):
    """
    Identification is impossible with these data; ``code`` says why.

    ``parameters`` names the (base) parameters concerned, e.g. those the data do not
    excite; ``samples`` the indices of offending samples, when that applies.
    """

    def __init__(self, code: IdentificationErrorCode, message: str,
                 parameters: Sequence[str] = (), samples: Sequence[int] = ()) -> None:
        self.code = IdentificationErrorCode(code)
        self.parameters = tuple(parameters)
        self.samples = tuple(int(i) for i in samples)
        super().__init__(f'{self.code.name.lower()}: {message}')


@dataclass(frozen=True)
class StandardParameter:
    """One element of the standard parameter vector: name, unit, body, meaning."""

    name: str
    unit: str
    body: str
    description: str


_KG, _KGM, _KGM2 = 'kg', 'kg*m', 'kg*m^2'
_AXES6 = ('xx', 'yy', 'zz', 'xy', 'xz', 'yz')


def _rigid(body: str, point: str, frame: str, first_moment: Optional[str],
           inertia: Sequence[str] = _AXES6) -> Tuple[StandardParameter, ...]:
    """Return a body's parameters: m, its first moment(s), its inertia about ``point``."""
    out = [StandardParameter(f'{body}.m', _KG, body, f'{body} mass')]
    if first_moment == 'vector':
        out += [StandardParameter(f'{body}.mc_{a}', _KGM, body,
                                  f'{body} first moment m c_{a} about {point}, {frame}')
                for a in 'xyz']
    elif first_moment is not None:
        out.append(StandardParameter(f'{body}.ml', _KGM, body, first_moment))
    out += [StandardParameter(f'{body}.I_{a}', _KGM2, body,
                              f'{body} inertia I_{a} about {point}, {frame}')
            for a in inertia]
    return tuple(out)


_ROD = 'x=u2 x s, y=u2, z=s'
#: The standard parameter vector pi, in order (docs/identification.md section 1).
STANDARD_PARAMETERS: Tuple[StandardParameter, ...] = (
    *_rigid('platform', 'O_B', '{B}', 'vector'),
    *_rigid('upu_flange', 'P_1 (its CoM)', '{B}', None),
    *_rigid('ups_cylinder', 'A_k', 'transverse to n_k',
            'UPS cylinder m l_U (CoM l_U from A_k along n_k)', ('t',)),
    *_rigid('ups_piston', 'P_k', 'transverse to n_k',
            'UPS piston m l_S (CoM l_S from P_k back along n_k)', ('t',)),
    *_rigid('upu_cylinder', 'A_1', _ROD, 'UPU cylinder m l_U (CoM l_U from A_1 along s)'),
    *_rigid('upu_piston', 'P_1', _ROD, 'UPU piston m l_S (CoM l_S from P_1 back along s)'),
    *_rigid('upu_base_cross', 'A_1 (its CoM)', 'x=u1', None, ('xx',)),
    *_rigid('upu_platform_cross', 'P_1 (its CoM)', 'x=w, y=u2, z=w x u2', None),
    *(StandardParameter(f'leg{k + 1}.viscous', 'N*s/m', 'actuators',
                        f'leg {k + 1} viscous friction b (f += b ldot)')
      for k in range(NUM_LEGS)),
    *(StandardParameter(f'leg{k + 1}.coulomb', 'N', 'actuators',
                        f'leg {k + 1} Coulomb friction F_c (f += F_c tanh(ldot / v_c))')
      for k in range(NUM_LEGS)),
    *(StandardParameter(f'leg{k + 1}.rotor_inertia', _KGM2, 'actuators',
                        f'leg {k + 1} rotor inertia J (f += J (2 pi / lead)^2 lddot)')
      for k in range(NUM_LEGS)),
)
PARAMETER_NAMES: Tuple[str, ...] = tuple(p.name for p in STANDARD_PARAMETERS)
NUM_STANDARD = len(STANDARD_PARAMETERS)
#: Index of each standard parameter by name.
INDEX: Dict[str, int] = {name: i for i, name in enumerate(PARAMETER_NAMES)}

#: Typical magnitude per unit, for step sizes and scaling when a value is 0.
_UNIT_FLOOR = {_KG: 0.1, _KGM: 0.01, _KGM2: 1e-3, 'N*s/m': 10.0, 'N': 1.0}


def parameter_floor(index: int) -> float:
    """
    Return a typical magnitude of standard parameter ``index`` (its unit's floor).

    The rotor inertia's floor is 1e-6 kg m^2 (about 0.4 kg of reflected mass with a
    10 mm lead), not the bodies' 1e-3.
    """
    p = STANDARD_PARAMETERS[index]
    if p.name.endswith('rotor_inertia'):
        return 1e-6
    return _UNIT_FLOOR[p.unit]


def parameter_scale(pi: np.ndarray) -> np.ndarray:
    """Return max(|pi_j|, floor_j): a nonzero magnitude per standard parameter."""
    floors = np.array([parameter_floor(i) for i in range(NUM_STANDARD)])
    return np.maximum(np.abs(np.asarray(pi, dtype=np.float64)), floors)


def _sym(i6: Sequence[float]) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = i6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=np.float64)


def _six(t: np.ndarray) -> Tuple[float, float, float, float, float, float]:
    return (float(t[0, 0]), float(t[1, 1]), float(t[2, 2]), float(t[0, 1]), float(t[0, 2]),
            float(t[1, 2]))


def _steiner(h: np.ndarray, m: float) -> np.ndarray:
    """Return the parallel-axis term (|h|^2 E - h h^T) / m of first moment h = m c."""
    return (float(h @ h) * np.eye(3) - np.outer(h, h)) / m


def standard_parameters(model: Model) -> np.ndarray:
    """
    Return the standard parameter vector pi (``STANDARD_PARAMETERS``) of ``model``.

    Platform (reference O_B, {B}): m, h = m c, I_O = I_com + m (|c|^2 E - c c^T).
    Rod bodies (CoM at distance l on the leg axis from the reference point):
    m, m l, I_ref = I_com + m l^2 diag(1, 1, 0) (the UPS bodies: the transverse
    element only). Bodies whose CoM is the reference point: m, I_com.
    """
    pi = np.zeros(NUM_STANDARD)

    def put(name: str, values: Sequence[float]) -> None:
        i = INDEX[name]
        pi[i:i + len(values)] = values

    plat = model.platform
    h = plat.mass * np.asarray(model.platform_com, dtype=np.float64)
    put('platform.m', [plat.mass, *h, *_six(_sym(plat.inertia) + _steiner(h, plat.mass))])
    put('upu_flange.m', [model.upu_flange.mass, *model.upu_flange.inertia])
    for name in ('ups_cylinder', 'ups_piston'):
        b: Body = getattr(model, name)
        put(f'{name}.m', [b.mass, b.mass * b.com_offset,
                          b.inertia[0] + b.mass * b.com_offset ** 2])
    for name in ('upu_cylinder', 'upu_piston'):
        b = getattr(model, name)
        ref = list(b.inertia)
        ref[0] += b.mass * b.com_offset ** 2
        ref[1] += b.mass * b.com_offset ** 2
        put(f'{name}.m', [b.mass, b.mass * b.com_offset, *ref])
    put('upu_base_cross.m', [model.upu_base_cross.mass, model.upu_base_cross.inertia[0]])
    cross = model.upu_platform_cross
    put('upu_platform_cross.m', [cross.mass, *cross.inertia])
    put('leg1.viscous', [*model.viscous, *model.coulomb, *model.rotor_inertia])
    return pi


def model_with_parameters(model: Model, pi: np.ndarray) -> Model:
    """
    Return ``model`` with its inertial and drive fields converted from ``pi``.

    The inverse of ``standard_parameters``: l = (m l) / m, c = h / m,
    I_com = I_ref - parallel-axis term. The elements that have no effect on the forces
    and are not in pi (the UPS bodies' I_zz, the base cross's inertia but I_xx) keep
    ``model``'s values. The result is constructed directly and NOT validated (the
    regressor evaluates it at arbitrary pi); use ``model_from_parameters`` for a checked
    model. Every mass in pi must be nonzero.
    """
    pi = np.asarray(pi, dtype=np.float64)
    if pi.shape != (NUM_STANDARD,):
        raise ValueError(f'pi must have shape ({NUM_STANDARD},), got {pi.shape}')

    def get(name: str, count: int = 1) -> np.ndarray:
        i = INDEX[name]
        return pi[i:i + count]

    m, h, i_o = float(get('platform.m')[0]), get('platform.mc_x', 3), get('platform.I_xx', 6)
    fields: Dict[str, object] = {
        'platform': Body(m, _six(_sym(i_o) - _steiner(h, m))),
        'platform_com': tuple(float(v) for v in h / m),
        'upu_flange': Body(float(get('upu_flange.m')[0]),
                           tuple(float(v) for v in get('upu_flange.I_xx', 6))),
    }
    for name in ('ups_cylinder', 'ups_piston'):
        mass, ml, i_t = (float(v) for v in get(f'{name}.m', 3))
        old: Body = getattr(model, name)
        i_c = i_t - ml * ml / mass
        fields[name] = Body(mass, (i_c, i_c, old.inertia[2], 0.0, 0.0, 0.0), ml / mass)
    mass, i_xx = (float(v) for v in get('upu_base_cross.m', 2))
    fields['upu_base_cross'] = Body(mass, (i_xx, *model.upu_base_cross.inertia[1:]))
    for name in ('upu_cylinder', 'upu_piston'):
        mass, ml = (float(v) for v in get(f'{name}.m', 2))
        ref = [float(v) for v in get(f'{name}.I_xx', 6)]
        ref[0] -= ml * ml / mass
        ref[1] -= ml * ml / mass
        fields[name] = Body(mass, tuple(ref), ml / mass)
    fields['upu_platform_cross'] = Body(
        float(get('upu_platform_cross.m')[0]),
        tuple(float(v) for v in get('upu_platform_cross.I_xx', 6)))
    drive = [float(v) for v in get('leg1.viscous', 3 * NUM_LEGS)]
    fields['viscous'] = tuple(drive[0:5])
    fields['coulomb'] = tuple(drive[5:10])
    fields['rotor_inertia'] = tuple(drive[10:15])
    return replace(model, **fields)  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class Regressor:
    """
    The stacked regressor of N samples: f (stacked) = Y pi + offset.

    ``Y`` is (5 N, len(columns)): row 5 i + k is leg k + 1 of sample i, column c the
    standard parameter ``columns[c]``. ``offset`` (5 N,) is f_0, the forces that do not
    depend on pi (the external wrench). ``status`` (N,) holds the kernel's ``Status``
    flags; the rows of flagged samples are NaN.
    """

    Y: np.ndarray
    offset: np.ndarray
    status: np.ndarray
    columns: Tuple[int, ...]

    @property
    def names(self) -> Tuple[str, ...]:
        """Return the standard parameter names of the columns."""
        return tuple(PARAMETER_NAMES[j] for j in self.columns)

    @property
    def valid(self) -> np.ndarray:
        """Return the (N,) mask of samples the kernel computed (status 0)."""
        return self.status == 0


def _reference_pi(model: Model) -> np.ndarray:
    """Return pi_0: the model's own standard parameters, with every mass nonzero."""
    pi = standard_parameters(model)
    masses = [INDEX[p.name] for p in STANDARD_PARAMETERS if p.name.endswith('.m')]
    if not all(np.isfinite(pi)) or any(pi[i] <= 0.0 for i in masses):
        default = standard_parameters(default_model())
        pi = np.where(np.isfinite(pi), pi, default)
        pi[masses] = np.where(pi[masses] > 0.0, pi[masses], default[masses])
    return pi


@functools.lru_cache(maxsize=8)
def _column_models(model: Model) -> Tuple[np.ndarray, np.ndarray, Model, Tuple[Model, ...]]:
    """
    Return pi_0, delta, the model of pi_0 and those of pi_0 + delta_j e_j (cached).

    Building a Model (packing its kernel parameters) costs more than a short batch, and
    these models depend on ``model`` only.
    """
    pi0 = _reference_pi(model)
    scale = parameter_scale(pi0)
    perturbed = []
    for j in range(NUM_STANDARD):
        pi = pi0.copy()
        pi[j] += scale[j]
        perturbed.append(model_with_parameters(model, pi))
    return pi0, scale, model_with_parameters(model, pi0), tuple(perturbed)


def regressor_batch(model: Model, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray,
                    force: Optional[np.ndarray] = None, moment: Optional[np.ndarray] = None,
                    frame: Union[WrenchFrame, np.ndarray] = WrenchFrame.PLATFORM,
                    columns: Optional[Sequence[int]] = None) -> Regressor:
    """
    Return the regressor of N samples: x, xd, xdd (N, 5); force, moment (N, 3).

    Column j is (f(pi_0 + delta_j e_j) - f(pi_0)) / delta_j with f = the stacked
    ``inverse_dynamics_batch`` forces of ``model_with_parameters(model, pi)``, pi_0 the
    model's own parameters and delta_j = max(|pi_0,j|, floor_j): exact because f is
    affine in pi. ``columns`` selects standard parameters (default: all). The wrench
    arguments are those of ``inverse_dynamics_batch``; the offset f_0 is the forces of
    ``model`` with the wrench minus those without it (zero when no wrench is given).
    """
    cols = tuple(range(NUM_STANDARD)) if columns is None else tuple(int(c) for c in columns)
    pi0, scale, reference, perturbed = _column_models(model)
    res = inverse_dynamics_batch(reference, x, xd, xdd, force, moment, frame)
    f0, status = res.f.reshape(-1), np.asarray(res.status)
    # The columns need only the forces: the kernel's rows of one input array, computed
    # in threads (the compiled kernel releases the GIL).
    n = f0.shape[0] // NUM_LEGS
    inputs = np.zeros((n, kernel.INPUT_WIDTH))
    inputs[:, 0:5], inputs[:, 5:10], inputs[:, 10:15] = x, xd, xdd
    if force is not None:
        inputs[:, 15:18] = force
    if moment is not None:
        inputs[:, 18:21] = moment
    inputs[:, 21] = (frame is WrenchFrame.PLATFORM if isinstance(frame, WrenchFrame)
                     else np.asarray(frame, dtype=bool))
    y = np.empty((f0.shape[0], len(cols)))

    def column(c: int) -> None:
        j = cols[c]
        y[:, c] = solve_rows(perturbed[j], inputs)[:, 0:NUM_LEGS].reshape(-1)
        y[:, c] -= f0
        y[:, c] /= scale[j]

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(column, range(len(cols))))
    y[np.repeat(status != 0, NUM_LEGS)] = np.nan
    # f_0 is the external wrench's share: the same model with and without the wrench.
    if force is None and moment is None:
        offset = np.zeros_like(f0)
    else:
        unloaded = inverse_dynamics_batch(reference, x, xd, xdd)
        offset = f0 - unloaded.f.reshape(-1)
    return Regressor(y, offset, status.astype(np.int64), cols)


def regressor(model: Model, x: Sequence[float], xd: Sequence[float], xdd: Sequence[float],
              force: Sequence[float] = (0.0, 0.0, 0.0),
              moment: Sequence[float] = (0.0, 0.0, 0.0),
              frame: WrenchFrame = WrenchFrame.PLATFORM) -> Tuple[np.ndarray, np.ndarray]:
    """Return (Y (5, P), f_0 (5,)) of one sample: f = Y pi + f_0."""
    reg = regressor_batch(model, np.atleast_2d(x), np.atleast_2d(xd), np.atleast_2d(xdd),
                          np.atleast_2d(force), np.atleast_2d(moment), frame)
    return reg.Y, reg.offset
