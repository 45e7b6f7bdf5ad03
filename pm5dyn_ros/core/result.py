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
The result of the inverse dynamics: ``DynamicsResult``, its ``Status`` flags, the wrench frame.

Both implementations (``dynamics._solve`` and the compiled kernel) write one sample's
results as one row of ``kernel.OUTPUT_WIDTH`` doubles (``kernel.OUTPUT_LAYOUT``);
``package_row`` and ``package_rows`` turn rows into a ``DynamicsResult``, NaN where a
sample's Status makes an output meaningless.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import enum
from typing import Optional, Union

import numpy as np
from pm5dyn_ros.core import kernel
from pm5dyn_ros.core.errors import (
    ConstraintError, InvalidInputError, SingularityError, StrokeLimitError,
)
from pm5dyn_ros.core.model import Model


class WrenchFrame(enum.Enum):
    """Frame of the external wrench; the moment is about that frame's origin (docs/model.md §7)."""

    BASE = 'base'          # {A}, moment about O_A
    PLATFORM = 'platform'  # {B}, moment about O_B (the paper's eqs. 34-35)


class Status(enum.IntFlag):
    """Why a sample's result is not valid (0 = valid). Several flags may be set."""

    OK = 0
    INVALID_INPUT = 1          # NaN/inf in the state or wrench
    CONSTRAINT_UNSOLVABLE = 2  # no gamma with |gamma| < pi/2, or UPU gimbal lock
    STROKE_LIMIT = 4           # a leg outside [stroke_min, stroke_max]
    SINGULAR = 8               # J_x singular or condition number above the limit
    NON_FINITE_OUTPUT = 16     # the computation overflowed


ArrayOrFloat = Union[np.ndarray, float]
#: The flags under which no output of a sample means anything (not even its geometry:
#: a pose outside the strokes or near a singularity keeps its legs, margins and cond).
MEANINGLESS = int(Status.INVALID_INPUT | Status.CONSTRAINT_UNSOLVABLE | Status.NON_FINITE_OUTPUT)
_GEOMETRY_FIELDS = ('l', 'ld', 'ldd', 'stroke_margin', 'cond')


def status_ok(status: Union[Status, int, np.ndarray]) -> Union[bool, np.ndarray]:
    """Return True where a status (one, or an array of flags) is 0: the result is usable."""
    if isinstance(status, np.ndarray):
        return status == 0
    return status == Status.OK


@dataclass(slots=True)
class DynamicsResult:
    """
    Inverse-dynamics outputs; leading shape () for one sample, (N,) for a batch.

    f: actuator forces [f1..f5] (N), rigid-body part plus drive terms; f_rigid: the
    rigid-body part alone. tau_c: UPU constraint torque M_1 . n_c (N m); tau_c_vec:
    tau_c n_c in {A}; upu_moment: M_1 in {A} (docs/model.md §6). l, ld, ldd: leg lengths, rates,
    accelerations. cond: 1-norm condition number of J_x. stroke_margin: per leg
    min(l - l_min, l_max - l) (m, negative = violated). status: ``Status`` flags.
    """

    f: np.ndarray
    f_rigid: np.ndarray
    tau_c: ArrayOrFloat
    tau_c_vec: np.ndarray
    upu_moment: np.ndarray
    gamma: ArrayOrFloat
    gamma_d: ArrayOrFloat
    gamma_dd: ArrayOrFloat
    l: np.ndarray
    ld: np.ndarray
    ldd: np.ndarray
    cond: ArrayOrFloat
    stroke_margin: np.ndarray
    status: Union[Status, np.ndarray]

    @property
    def valid(self) -> Union[bool, np.ndarray]:
        """Return True where the status is 0, i.e. the outputs are usable."""
        return status_ok(self.status)

    def raise_for_status(self, model: Optional[Model] = None) -> None:
        """Raise the typed error of the first invalid sample, if any."""
        status = np.atleast_1d(np.asarray(self.status, dtype=np.int64))
        bad = np.flatnonzero(status)
        if bad.size == 0:
            return
        i = int(bad[0])
        index = i if isinstance(self.status, np.ndarray) else None
        flags = Status(int(status[i]))
        margin = np.atleast_2d(self.stroke_margin)[i]
        if flags & Status.INVALID_INPUT:
            raise InvalidInputError('non-finite value in the state or wrench', index)
        if flags & Status.CONSTRAINT_UNSOLVABLE:
            raise ConstraintError('UPU constraint has no solution with |gamma| < pi/2 '
                                  '(or the UPU base joint is at gimbal lock)', index)
        if flags & Status.STROKE_LIMIT:
            leg = int(np.argmin(margin))
            length = float(np.atleast_2d(self.l)[i][leg])
            raise StrokeLimitError(f'leg {leg + 1} length {length:.6f} m is outside its '
                                   f'stroke by {-margin[leg]:.6f} m', leg + 1,
                                   float(-margin[leg]), index)
        cond = float(np.atleast_1d(self.cond)[i])
        if flags & Status.SINGULAR:
            limit = '' if model is None else f' > {model.max_condition_number:g}'
            raise SingularityError(f'near-singular pose: condition number {cond:.6g}{limit}',
                                   cond, index)
        raise InvalidInputError('the computation overflowed (non-finite output)', index)


def package_row(row: np.ndarray) -> DynamicsResult:
    """Turn one result row into a DynamicsResult (array fields are views of ``row``)."""
    v = row.tolist()
    status = Status.OK if v[43] == 0.0 else Status(int(v[43]))
    res = DynamicsResult(
        f=row[0:5], f_rigid=row[5:10], tau_c=v[36], tau_c_vec=row[10:13],
        upu_moment=row[13:16], gamma=v[37], gamma_d=v[38], gamma_dd=v[39], l=row[16:21],
        ld=row[21:26], ldd=row[26:31], cond=v[40], stroke_margin=row[31:36], status=status)
    return res if status == Status.OK else _mask_invalid(res, np.asarray(int(status)))


def package_rows(rows: np.ndarray) -> DynamicsResult:
    """Turn (N, OUTPUT_WIDTH) rows into a DynamicsResult with per-sample Status flags."""
    status = rows[:, kernel.COLUMN['status']].astype(np.int64)
    fields = {name: rows[:, start] if width == 1 else rows[:, start:start + width]
              for name, start, width in kernel.OUTPUT_LAYOUT
              if name not in ('solvable', 'finite', 'status')}
    res = DynamicsResult(**fields, status=status)
    return _mask_invalid(res, status) if status.any() else res


def _mask_invalid(res: DynamicsResult, status: np.ndarray) -> DynamicsResult:
    """Return res with the status set and outputs of invalid samples replaced by NaN."""
    bad = status != 0
    status_out = Status(int(status)) if status.ndim == 0 else status
    # Leg lengths, margins and the condition number stay meaningful for a pose outside
    # the strokes or near a singularity; everything is garbage for the other flags.
    garbage = (status & MEANINGLESS) != 0

    def nan_where(a: ArrayOrFloat, mask: np.ndarray) -> ArrayOrFloat:
        arr = np.asarray(a, dtype=np.float64)
        out = np.where(mask.reshape(mask.shape + (1,) * (arr.ndim - mask.ndim)), np.nan, arr)
        return float(out) if out.ndim == 0 else out

    fields = {k: nan_where(v, garbage if k in _GEOMETRY_FIELDS else bad)
              for k, v in _fields_of(res).items() if k != 'status'}
    return DynamicsResult(**fields, status=status_out)


def _fields_of(res: DynamicsResult) -> dict:
    return {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
