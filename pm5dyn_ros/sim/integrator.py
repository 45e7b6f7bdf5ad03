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
Fixed-step integrators of the machine's state (x, x_dot) (docs/twin.md).

The equations of motion are second order, x_ddot = a(t, x, x_dot); with the forward
dynamics a = FD(model, x, x_dot, f(t, x, x_dot), wrench). Two one-step methods:

- ``rk4_step``: classical Runge-Kutta of order 4 on y = (x, v), y_dot = (v, a);
  local error O(dt^5), global O(dt^4); four evaluations of a per step.
- ``semi_implicit_euler_step``: v_{n+1} = v_n + dt a(t_n, x_n, v_n),
  x_{n+1} = x_n + dt v_{n+1} (symplectic Euler for separable Hamiltonians; order 1, one
  evaluation per step).

``simulate`` runs either one on the forward dynamics for a force function f(t, x, x_dot)
and stops at the first state the dynamics cannot evaluate (a stroke limit, a
singularity): end stops are the business of ``sim.machine``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import Model, Pm5dynError, Status, WrenchFrame
from pm5dyn_ros.core.forward import forward_dynamics

#: a(t, x, x_dot) -> x_ddot (5,)
Acceleration = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
#: f(t, x, x_dot) -> actuator forces (5,) (N)
ForceFunction = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
Step = Callable[[Acceleration, float, np.ndarray, np.ndarray, float],
                Tuple[np.ndarray, np.ndarray]]


class IntegratorError(Pm5dynError, ValueError):
    """An unknown integration method or a bad step size."""


def rk4_step(accel: Acceleration, t: float, x: np.ndarray, v: np.ndarray,
             dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (x, v) at t + dt by classical RK4 on y = (x, v), y_dot = (v, a(t, x, v)).

    k1 = (v, a(t, x, v)); k2 = (v + dt/2 a1, a(t + dt/2, x + dt/2 v, v + dt/2 a1));
    k3 likewise from k2; k4 at t + dt from k3;
    x+ = x + dt/6 (v + 2 v2 + 2 v3 + v4), v+ = v + dt/6 (a1 + 2 a2 + 2 a3 + a4).
    """
    h = 0.5 * dt
    a1 = accel(t, x, v)
    v2 = v + h * a1
    a2 = accel(t + h, x + h * v, v2)
    v3 = v + h * a2
    a3 = accel(t + h, x + h * v2, v3)
    v4 = v + dt * a3
    a4 = accel(t + dt, x + dt * v3, v4)
    sixth = dt / 6.0
    return (x + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4),
            v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


def semi_implicit_euler_step(accel: Acceleration, t: float, x: np.ndarray, v: np.ndarray,
                             dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return (x, v) at t + dt: v+ = v + dt a(t, x, v), then x+ = x + dt v+."""
    v_new = v + dt * accel(t, x, v)
    return x + dt * v_new, v_new


#: The methods by name ('symplectic_euler' is an alias of the semi-implicit Euler).
METHODS: Dict[str, Step] = {
    'rk4': rk4_step,
    'semi_implicit_euler': semi_implicit_euler_step,
    'symplectic_euler': semi_implicit_euler_step,
}
#: Acceleration evaluations per step of each method.
EVALUATIONS: Dict[str, int] = {'rk4': 4, 'semi_implicit_euler': 1, 'symplectic_euler': 1}


def get_method(name: str) -> Step:
    """Return the step function of a method name (``METHODS``)."""
    try:
        return METHODS[name]
    except KeyError:
        raise IntegratorError(f'unknown integration method {name!r}; choose from '
                              + ', '.join(sorted(METHODS))) from None


@dataclass
class Trajectory:
    """
    A simulated trajectory: t (N,), x, xd (N, 5), and why it stopped.

    ``status`` is the ``Status`` of the forward dynamics at the first state that could
    not be evaluated (0: all ``steps`` were taken); the arrays end at the last valid state.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    status: Status


def simulate(model: Model, force_fn: ForceFunction, x0: Sequence[float],
             xd0: Sequence[float], dt: float, steps: int, method: str = 'rk4',
             force: Sequence[float] = (0.0, 0.0, 0.0),
             moment: Sequence[float] = (0.0, 0.0, 0.0),
             frame: WrenchFrame = WrenchFrame.PLATFORM, t0: float = 0.0) -> Trajectory:
    """
    Integrate x_ddot = FD(model, x, x_dot, force_fn(t, x, x_dot), wrench) for ``steps``.

    Fixed step ``dt`` (s); ``method`` 'rk4' or 'semi_implicit_euler'. The external
    wrench (force, moment in ``frame``) is constant. Stops early, without NaN in the
    output, when a state leaves the domain of the dynamics (``Trajectory.status``).
    """
    if not dt > 0.0 or steps < 0:
        raise IntegratorError(f'dt must be > 0 and steps >= 0 (got {dt}, {steps})')
    step = get_method(method)
    failed: Dict[str, Status] = {}

    def accel(t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        res = forward_dynamics(model, x, v, force_fn(t, x, v), force, moment, frame)
        if res.status and 'status' not in failed:
            failed['status'] = res.status
        return res.xdd

    ts = [t0]
    xs = [np.asarray(x0, dtype=np.float64)]
    vs = [np.asarray(xd0, dtype=np.float64)]
    status: Optional[Status] = None
    for i in range(steps):
        x_new, v_new = step(accel, ts[-1], xs[-1], vs[-1], dt)
        if failed or not (np.isfinite(x_new).all() and np.isfinite(v_new).all()):
            status = failed.get('status', Status.NON_FINITE_OUTPUT)
            break
        ts.append(t0 + (i + 1) * dt)
        xs.append(x_new)
        vs.append(v_new)
    return Trajectory(np.asarray(ts), np.asarray(xs), np.asarray(vs),
                      Status.OK if status is None else Status(int(status)))
