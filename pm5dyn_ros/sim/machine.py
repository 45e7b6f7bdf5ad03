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
The simulated machine: state, fixed-step integration, hard end stops (docs/twin.md).

``SimulatedMachine`` holds a (true) model, the state (x, x_dot) and the time, and advances
by one step of ``dt`` under actuator forces f held constant over the step (zero-order
hold, as a digital drive does) and an external wrench.

**End stops: hard, inelastic, unilateral.** A leg that reaches its stroke limit is held
there by a stop reaction lambda_k along the leg, which acts like an extra actuator force:

    A x_ddot + b = f + sum_{k in S} lambda_k e_k,   J_x,k x_ddot + c_k = 0 (k in S),

so l_ddot_k = 0 for every leg k of the active set S (one square (5 + |S|) solve). The
stop can only push: lambda_k >= 0 at stroke_min, <= 0 at stroke_max; a leg whose
lambda_k would pull is released. On arrival (a leg found beyond its limit after a step)
the position is projected back onto l_k = limit and the velocity by the inelastic
impact x_dot+ = x_dot + A^-1 E_S Lambda with (J_S A^-1 E_S) Lambda = -J_S x_dot, the
M_x-orthogonal projection (since M_x^-1 J_x^T = A^-1), which zeroes l_dot_k and loses the
kinetic energy of the stopped leg's motion, as a real stop does. The same projections
remove the drift of legs held at a stop after every step.

To keep the dynamics defined during the step that reaches a stop, the machine evaluates
them on a copy of the model whose strokes are widened by ``overtravel`` (default 20 mm;
the inverse dynamics flags a pose outside the strokes and gives NaN forces); the true
strokes are enforced by the stops. If a step still fails (overtravel exceeded, a
singularity), it is retried as two half steps, down to dt / 64; then the machine stops
in a FAULT state and keeps its last valid state. No NaN ever enters the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import Model, model_from_parameters, model_parameters, Status, WrenchFrame
from pm5dyn_ros.core.forward import dynamics_terms, DynamicsTerms, kinetic_energy, potential_energy
from pm5dyn_ros.sim.integrator import get_method

#: Default overtravel (m) of the model the dynamics are evaluated on (see module doc).
OVERTRAVEL = 0.02
#: Retry a failed step as halves at most this many times (dt / 2^6).
MAX_HALVINGS = 6
#: Position projection onto a stop: Newton iterations and tolerance (m).
_PROJECTION_ITERATIONS = 4
_PROJECTION_TOL = 1e-13


class Side(enum.IntEnum):
    """Where a leg is: free, or held at its lower / upper stroke limit."""

    FREE = 0
    MIN = -1
    MAX = 1


class MachineStatus(enum.IntFlag):
    """The machine's state flags (0 = free motion)."""

    OK = 0
    END_STOP = 1   # at least one leg is held at a stroke limit
    FAULT = 2      # a step could not be computed; the machine is frozen


@dataclass(frozen=True)
class Wrench:
    """An external wrench on the platform: force, moment about the frame's origin."""

    force: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    moment: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: WrenchFrame = WrenchFrame.PLATFORM


NO_WRENCH = Wrench()


@dataclass(frozen=True)
class StopEvent:
    """
    A leg reached (``arrived``) or left a stroke limit at time t.

    leg is 1-based, side 'min' or 'max', speed the leg rate l_dot (m/s) just before the
    impact (0 for a release).
    """

    t: float
    leg: int
    side: str
    arrived: bool
    speed: float


@dataclass
class _Stage:
    """The dynamics terms of one state (sample 0 of a DynamicsTerms) as plain arrays."""

    a: np.ndarray
    b: np.ndarray
    jac: np.ndarray
    c: np.ndarray
    length: np.ndarray
    rate: np.ndarray
    status: int

    @classmethod
    def of(cls, terms: DynamicsTerms) -> '_Stage':
        return cls(terms.A[0], terms.b[0], terms.J[0], terms.c[0], terms.l[0], terms.ld[0],
                   int(terms.status[0]))


@dataclass
class SimulatedMachine:
    """
    A simulated 4-UPS-UPU machine: model, state (x, xd), time, end stops.

    ``step(f, wrench)`` advances by ``dt`` with f (5,) held; ``sense()`` returns the leg
    lengths and rates the drives measure. ``stops`` holds each leg's Side, ``events`` the
    arrivals at and releases from the stops, ``stop_force`` the stop reactions lambda
    (N) of the last step, ``status`` the MachineStatus flags and ``fault`` the dynamics
    Status of a failed step.
    """

    model: Model
    x: np.ndarray = None  # type: ignore[assignment]
    xd: np.ndarray = None  # type: ignore[assignment]
    t: float = 0.0
    dt: float = 1e-3
    method: str = 'rk4'
    overtravel: float = OVERTRAVEL
    stops: np.ndarray = field(default_factory=lambda: np.zeros(5, dtype=np.int64))
    events: List[StopEvent] = field(default_factory=list)
    stop_force: np.ndarray = field(default_factory=lambda: np.zeros(5))
    fault: Status = Status.OK
    steps: int = 0

    def __post_init__(self) -> None:
        """Check the state, build the widened dynamics model and the step method."""
        self.x = np.array(self.model.home_pose if self.x is None else self.x, dtype=float)
        self.xd = np.zeros(5) if self.xd is None else np.array(self.xd, dtype=float)
        if self.x.shape != (5,) or self.xd.shape != (5,):
            raise ValueError('x and xd need 5 numbers each')
        if not self.dt > 0.0:
            raise ValueError(f'dt must be > 0, got {self.dt}')
        if not self.overtravel >= 0.0:
            raise ValueError(f'overtravel must be >= 0 m, got {self.overtravel}')
        self._step = get_method(self.method)
        params = dict(model_parameters(self.model))
        params['model.geometry.stroke_min'] = tuple(
            v - self.overtravel for v in self.model.stroke_min)
        params['model.geometry.stroke_max'] = tuple(
            v + self.overtravel for v in self.model.stroke_max)
        self._plant = model_from_parameters(params)
        self._lmin = np.asarray(self.model.stroke_min)
        self._lmax = np.asarray(self.model.stroke_max)
        self._cache: Optional[Tuple[Wrench, _Stage]] = None
        self._wrench = NO_WRENCH   # the last wrench stepped with (sensing reuses its terms)
        self._last_failure = Status.OK
        start = self._terms(self.x, self.xd, NO_WRENCH)
        if start.status:
            raise ValueError(f'the initial state cannot be simulated: {Status(start.status)!r}')
        margin = np.minimum(start.length - self._lmin, self._lmax - start.length)
        if (margin < -1e-9).any():
            k = int(np.argmin(margin))
            raise ValueError(f'the initial state has leg {k + 1} outside its stroke '
                             f'({start.length[k]:.6f} m)')

    # ----------------------------------------------------------------------------------
    @property
    def status(self) -> MachineStatus:
        """Return the MachineStatus flags."""
        flags = MachineStatus.OK
        if self.stops.any():
            flags |= MachineStatus.END_STOP
        if self.fault:
            flags |= MachineStatus.FAULT
        return flags

    def sense(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the leg lengths l (m) and rates l_dot (m/s) of the current state."""
        stage = self._current(self._wrench)
        return stage.length.copy(), stage.rate.copy()

    def energy(self) -> Tuple[float, float]:
        """Return the kinetic and potential energies of the current state (J)."""
        return (float(kinetic_energy(self._plant, self.x, self.xd)),
                float(potential_energy(self.model, self.x)))

    def step(self, f: Sequence[float], wrench: Optional[Wrench] = None) -> MachineStatus:
        """
        Advance by dt under actuator forces f (N, held) and ``wrench``; return status.

        A frozen (FAULT) machine does not move.
        """
        if self.fault:
            return self.status
        wrench = NO_WRENCH if wrench is None else wrench
        self._wrench = wrench
        f = np.asarray(f, dtype=np.float64)
        if f.shape != (5,) or not np.isfinite(f).all():
            raise ValueError(f'f must be 5 finite forces, got {f!r}')
        try:
            active = self._settle(self._current(wrench), f)
            result = self._advance(self.x, self.xd, self.t, self.dt, f, wrench, active, 0)
        except np.linalg.LinAlgError:  # the held legs' constraints are singular
            self._last_failure, result = Status.SINGULAR, None
        if result is None:
            self.fault = self._last_failure or Status.NON_FINITE_OUTPUT
            return self.status
        x, xd, active = result
        self.x, self.xd = x, xd
        self.t += self.dt
        self.steps += 1
        self._cache = None
        try:
            self._arrivals(active, wrench)
        except np.linalg.LinAlgError:  # cannot project onto the stops: keep x, freeze
            self.fault = Status.SINGULAR
        return self.status

    # ----------------------------------------------------------------------------------
    def _terms(self, x: np.ndarray, xd: np.ndarray, wrench: Wrench) -> _Stage:
        terms = dynamics_terms(self._plant, x[None, :], xd[None, :],
                               np.asarray(wrench.force), np.asarray(wrench.moment),
                               wrench.frame)
        return _Stage.of(terms)

    def _current(self, wrench: Wrench) -> _Stage:
        if self._cache is None or self._cache[0] != wrench:
            self._cache = (wrench, self._terms(self.x, self.xd, wrench))
        return self._cache[1]

    def _solve(self, stage: _Stage, f: np.ndarray,
               active: Dict[int, int]) -> Tuple[np.ndarray, np.ndarray]:
        """Return (x_ddot, lambda) with the legs of ``active`` held (l_ddot_k = 0)."""
        lam = np.zeros(5)
        if not active:
            return np.linalg.solve(stage.a, f - stage.b), lam
        legs = sorted(active)
        m = len(legs)
        kkt = np.zeros((5 + m, 5 + m))
        kkt[:5, :5] = stage.a
        rhs = np.empty(5 + m)
        rhs[:5] = f - stage.b
        for i, k in enumerate(legs):
            kkt[k, 5 + i] = -1.0
            kkt[5 + i, :5] = stage.jac[k]
            rhs[5 + i] = -stage.c[k]
        sol = np.linalg.solve(kkt, rhs)
        lam[legs] = sol[5:]
        return sol[:5], lam

    def _settle(self, stage: _Stage, f: np.ndarray) -> Dict[int, int]:
        """Return the active set at the current state: release stops that would pull."""
        active = {int(k): int(self.stops[k]) for k in np.flatnonzero(self.stops)}
        while active:
            _, lam = self._solve(stage, f, active)
            pull = {k: side * lam[k] for k, side in active.items() if side * lam[k] > 0.0}
            if not pull:
                break
            k = max(pull, key=pull.get)  # type: ignore[arg-type]
            side = active.pop(k)
            self.stops[k] = Side.FREE
            self.events.append(StopEvent(self.t, k + 1, Side(side).name.lower(), False, 0.0))
        return active

    def _advance(self, x: np.ndarray, xd: np.ndarray, t: float, dt: float, f: np.ndarray,
                 wrench: Wrench, active: Dict[int, int], depth: int
                 ) -> Optional[Tuple[np.ndarray, np.ndarray, Dict[int, int]]]:
        """Integrate [t, t + dt] with the active set fixed; halve the step on failure."""
        first = self._current(wrench) if depth == 0 else None
        failed: List[int] = []
        lam_out: List[np.ndarray] = []

        def accel(tt: float, xx: np.ndarray, vv: np.ndarray) -> np.ndarray:
            if first is not None and not lam_out and xx is x and vv is xd:
                stage = first
            else:
                stage = self._terms(xx, vv, wrench)
            if stage.status:
                failed.append(stage.status)
                return np.full(5, np.nan)
            xdd, lam = self._solve(stage, f, active)
            lam_out.append(lam)
            return xdd

        try:
            x_new, xd_new = self._step(accel, t, x, xd, dt)
        except np.linalg.LinAlgError:
            failed.append(int(Status.SINGULAR))
            x_new = xd_new = np.full(5, np.nan)
        ok = not failed and np.isfinite(x_new).all() and np.isfinite(xd_new).all()
        if ok:
            self.stop_force = lam_out[0]
            return x_new, xd_new, active
        self._last_failure = Status(failed[0]) if failed else Status.NON_FINITE_OUTPUT
        if depth >= MAX_HALVINGS:
            return None
        half = self._advance(x, xd, t, 0.5 * dt, f, wrench, active, depth + 1)
        if half is None:
            return None
        x_mid, xd_mid, _ = half
        x_mid, xd_mid = self._hold(x_mid, xd_mid, active, wrench)
        return self._advance(x_mid, xd_mid, t + 0.5 * dt, 0.5 * dt, f, wrench, active,
                             depth + 1)

    def _arrivals(self, active: Dict[int, int], wrench: Wrench) -> None:
        """Detect legs beyond a limit, add them to the stops, project the state."""
        stage = self._current(wrench)
        length, rate = stage.length, stage.rate
        new = {}
        for k in range(5):
            if k in active or not np.isfinite(length[k]):
                continue
            if length[k] < self._lmin[k]:
                new[k] = int(Side.MIN)
            elif length[k] > self._lmax[k]:
                new[k] = int(Side.MAX)
        if not new and not active:
            return
        held = dict(active)
        held.update(new)
        x, xd = self._hold(self.x, self.xd, held, wrench, stage)
        self.x, self.xd = x, xd
        self._cache = None
        for k, side in sorted(new.items()):
            self.stops[k] = side
            self.events.append(StopEvent(self.t, k + 1, Side(side).name.lower(), True,
                                         float(rate[k])))

    def _limits(self, legs: List[int], sides: List[int]) -> np.ndarray:
        return np.array([self._lmin[k] if s == Side.MIN else self._lmax[k]
                         for k, s in zip(legs, sides)])

    def _hold(self, x: np.ndarray, xd: np.ndarray, held: Dict[int, int], wrench: Wrench,
              stage: Optional[_Stage] = None) -> Tuple[np.ndarray, np.ndarray]:
        """
        Project (x, xd) onto l_k = limit_k, l_dot_k = 0 for the legs of ``held``.

        Position: Newton steps x += A^-1 E_S mu, (J_S A^-1 E_S) mu = -(l_S - limit_S);
        velocity: the inelastic impact x_dot += A^-1 E_S Lambda,
        (J_S A^-1 E_S) Lambda = -J_S x_dot (M_x-orthogonal projection).
        """
        if not held:
            return x, xd
        legs = sorted(held)
        target = self._limits(legs, [held[k] for k in legs])
        stage = self._terms(x, xd, wrench) if stage is None else stage
        for _ in range(_PROJECTION_ITERATIONS):
            if stage.status:
                break
            error = stage.length[legs] - target
            if np.abs(error).max() <= _PROJECTION_TOL:
                break
            ainv_e = np.linalg.solve(stage.a, np.eye(5)[:, legs])
            mu = np.linalg.solve(stage.jac[legs] @ ainv_e, -error)
            x = x + ainv_e @ mu
            stage = self._terms(x, xd, wrench)
        if stage.status:
            return x, xd
        ainv_e = np.linalg.solve(stage.a, np.eye(5)[:, legs])
        impulse = np.linalg.solve(stage.jac[legs] @ ainv_e, -(stage.jac[legs] @ xd))
        return x, xd + ainv_e @ impulse
