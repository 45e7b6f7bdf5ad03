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
Joint-space (actuator-space) PD control with optional inverse-dynamics feedforward.

Per leg k, with the desired leg motion (l_des, l_dot_des) from the inverse kinematics of
the desired platform motion:

    f_k = Kp_k (l_des,k - l_k) + Kd_k (l_dot_des,k - l_dot_k) + f_ff,k,
    f_ff = ID(model_ff, x_des, x_dot_des, x_ddot_des, wrench).f   (or 0 without it),

where ``model_ff`` may differ from the simulated machine (model error).

**Default gains** (``default_gains``): Kp_k = m_k w^2, Kd_k = 2 zeta m_k w with
w = 2 pi bandwidth, zeta = 1 and m_k = 1 / (M_l^-1)_kk at the home pose, the mass drive k
accelerates when the other drives add no force (M_l = A J_x^-1, the symmetric mass
matrix in actuator coordinates). Because trace(M_l^-1 Kd) = 2 zeta w * 5, every closed-
loop pole is bounded by |s| <= 10 zeta w, so the loop stays non-stiff: at 20 Hz the
fastest pole is ~560 rad/s, and the discrete loop (1 kHz, zero-order hold) and RK4 are
stable. The "locked" choice m_k = (M_l)_kk, classic for serial robots, is not usable
here: M_l's eigenvalues span 18..2800 kg at home, and those gains put a pole at
~8400 rad/s (10 Hz), unstable when sampled at 1 kHz. The price of a diagonal controller
on such an anisotropic mass matrix is that the heaviest mode is slower (~2.5 Hz, zeta
~0.13 at 20 Hz; docs/twin.md); feedforward removes most of what it would have to do.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import inverse_dynamics_batch, Model, Pm5dynError, Status, WrenchFrame
from pm5dyn_ros.core.forward import actuator_mass_matrix

#: Default position-loop bandwidth (Hz) and damping ratio.
DEFAULT_BANDWIDTH_HZ = 20.0
DEFAULT_DAMPING = 1.0


class ControlError(Pm5dynError, ValueError):
    """Bad gains, or a desired trajectory the (feedforward) model cannot compute."""


@dataclass(frozen=True)
class PDGains:
    """Per-leg gains: kp (N/m) and kd (N s/m), legs 1..5."""

    kp: Tuple[float, ...]
    kd: Tuple[float, ...]

    def __post_init__(self) -> None:
        """Check 5 finite, non-negative values each."""
        for name, v in (('kp', self.kp), ('kd', self.kd)):
            if len(v) != 5 or not all(math.isfinite(g) and g >= 0.0 for g in v):
                raise ControlError(f'{name} needs 5 finite values >= 0, got {v!r}')


def effective_masses(model: Model, x: Optional[Sequence[float]] = None) -> np.ndarray:
    """
    Return m_k = 1 / (M_l^-1)_kk (kg) at x (default: home): the mass drive k moves.

    M_l^-1 = J_x A^-1 maps leg forces to leg accelerations; its diagonal is the
    acceleration of leg k per unit force of leg k alone.
    """
    m_l = actuator_mass_matrix(model, np.asarray(model.home_pose if x is None else x,
                                                 dtype=np.float64))
    if not np.isfinite(m_l).all():
        raise ControlError(f'the mass matrix cannot be computed at x = {x!r}')
    return 1.0 / np.diag(np.linalg.inv(m_l))


def default_gains(model: Model, bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
                  damping: float = DEFAULT_DAMPING,
                  x: Optional[Sequence[float]] = None) -> PDGains:
    """Return Kp = m w^2, Kd = 2 zeta m w per leg, w = 2 pi bandwidth, m = effective_masses."""
    if not (bandwidth_hz > 0.0 and math.isfinite(bandwidth_hz)) or not damping >= 0.0:
        raise ControlError(f'bandwidth must be > 0 Hz and damping >= 0 (got {bandwidth_hz}, '
                           f'{damping})')
    m = effective_masses(model, x)
    w = 2.0 * math.pi * bandwidth_hz
    return PDGains(tuple((m * w * w).tolist()), tuple((2.0 * damping * m * w).tolist()))


@dataclass(frozen=True)
class Reference:
    """
    A desired motion sampled at times t (N,): task x, xd, xdd (N, 5), legs l, ld (N, 5).

    f_ff (N, 5) is the feedforward force (zeros when there is no feedforward).
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    l: np.ndarray
    ld: np.ndarray
    f_ff: np.ndarray


def plan(model: Model, t: np.ndarray, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray,
         model_ff: Optional[Model] = None, force: Sequence[float] = (0.0, 0.0, 0.0),
         moment: Sequence[float] = (0.0, 0.0, 0.0),
         frame: WrenchFrame = WrenchFrame.PLATFORM) -> Reference:
    """
    Return the reference: the desired leg motion and the feedforward force.

    l, l_dot from ``model`` (the controller's kinematics); f_ff = ID(model_ff, x, xd, xdd,
    wrench).f, zeros if model_ff is None. Raises ControlError if a sample is outside the
    strokes, singular or unsolvable.
    """
    n = np.asarray(x).shape[0]
    force_n = np.broadcast_to(np.asarray(force, dtype=np.float64), (n, 3))
    moment_n = np.broadcast_to(np.asarray(moment, dtype=np.float64), (n, 3))
    kin = inverse_dynamics_batch(model, x, xd, xdd, force_n, moment_n, frame)
    _check(kin.status, 'desired trajectory')
    f_ff = np.zeros((n, 5))
    if model_ff is not None:
        ff = inverse_dynamics_batch(model_ff, x, xd, xdd, force_n, moment_n, frame)
        _check(ff.status, 'feedforward')
        f_ff = np.array(ff.f)
    return Reference(np.asarray(t, dtype=np.float64), np.asarray(x), np.asarray(xd),
                     np.asarray(xdd), np.array(kin.l), np.array(kin.ld), f_ff)


def _check(status: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(status)
    if bad.size:
        i = int(bad[0])
        raise ControlError(f'{what}: sample {i} cannot be computed '
                           f'({Status(int(status[i]))!r}); {bad.size} bad samples')


@dataclass(frozen=True)
class JointPDController:
    """f = Kp (l_des - l) + Kd (l_dot_des - l_dot) + f_ff, per leg (see module doc)."""

    gains: PDGains

    def force(self, length: np.ndarray, rate: np.ndarray, l_des: np.ndarray,
              ld_des: np.ndarray, f_ff: Optional[np.ndarray] = None) -> np.ndarray:
        """Return the actuator forces (N) for measured l (``length``), l_dot (``rate``)."""
        f = (np.asarray(self.gains.kp) * (l_des - length)
             + np.asarray(self.gains.kd) * (ld_des - rate))
        return f if f_ff is None else f + f_ff
