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
The monitor's proof on the simulated machine: a cutting force, then a crash (docs/monitor.md §7).

A ``CuttingProfile`` is a force on the tool centre point (TCP), in {A}: a mean cutting
force engaging over a ramp, ripple at a few hertz, and optionally a crash, a step added
at ``crash_time``. Joint states (lengths, rates, measured forces with Gaussian noise
per leg) come from two sources:

- ``perfect_joint_states``: a machine that follows the motion perfectly; its forces
  are the inverse dynamics of the true machine with the load (the wrench at O_A of the
  TCP force, an independent path through the kernel's wrench input);
- ``twin_joint_states``: the digital twin (``sim.twin.Twin``) closed by the joint PD
  with feedforward (``sim.control``), the load applied as the twin's external wrench
  at every step; at the crash the machine deflects, as a real one does.

``score`` compares the monitor's estimate with the applied force: RMS error per axis
(against the force and against the force through the observer's own low pass, which
leaves the noise), the delay from the crash to the first onset, and false alarms.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import inverse_dynamics_batch, Model, WrenchFrame
from pm5dyn_ros.core.build import model_from_parameters, model_parameters
from pm5dyn_ros.core.monitor_config import MonitorConfig, NS_PER_S
from pm5dyn_ros.core.observer import MonitorResult
from pm5dyn_ros.core.residual import pose_kinematics
from pm5dyn_ros.sim.control import default_gains, JointPDController, plan
from pm5dyn_ros.sim.twin import Twin

#: The study's TCP in {B} (m): a tool 0.2 m below the platform centre.
STUDY_TCP = (0.0, 0.0, -0.2)
#: Joint states start at this stamp (s).
START = 1.0


@dataclass(frozen=True)
class CuttingProfile:
    """
    Force at the TCP in {A} (N) against time (module docstring).

    F(t) = ramp(t) (mean + ripple sin(2 pi freq t + phase)) + crash step, where ramp
    rises linearly from 0 at ``engage`` to 1 at ``engage + ramp``.
    """

    mean: Tuple[float, float, float] = (350.0, -220.0, 160.0)
    ripple: Tuple[float, float, float] = (80.0, 60.0, 40.0)
    frequency: Tuple[float, float, float] = (3.0, 5.0, 2.0)
    phase: Tuple[float, float, float] = (0.0, 1.0, 2.0)
    engage: float = 0.3
    ramp: float = 0.2
    crash_time: Optional[float] = None
    crash: Tuple[float, float, float] = (1500.0, 0.0, 0.0)

    def force(self, t: np.ndarray) -> np.ndarray:
        """Return F (N, 3) at times t (s, from the start of the run)."""
        t = np.asarray(t, dtype=np.float64)
        ramp = np.clip((t - self.engage) / self.ramp, 0.0, 1.0)[:, None]
        wave = np.sin(2.0 * np.pi * np.outer(t, self.frequency) + np.asarray(self.phase))
        f = ramp * (np.asarray(self.mean) + np.asarray(self.ripple) * wave)
        if self.crash_time is not None:
            f = f + (t >= self.crash_time)[:, None] * np.asarray(self.crash)
        return f


@dataclass(frozen=True)
class JointStates:
    """Recorded joint states: stamps (N,) ns, l, ld, f (N, 5), the applied TCP force (N, 3)."""

    stamps_ns: np.ndarray
    l: np.ndarray  # noqa: E741 (the leg lengths' name in the docs)
    ld: np.ndarray
    f: np.ndarray
    applied: np.ndarray


def true_machine(cad: Model) -> Model:
    """
    Return the study's real machine: CAD plus what CAD leaves out.

    A spindle of 12 kg on the platform (its CoM 0.1 m below O_B), viscous friction
    300 N s/m and Coulomb friction 40 N per leg, and 2e-5 kg m^2 of rotor inertia
    (7.9 kg reflected through a 10 mm lead).
    """
    p = dict(model_parameters(cad))
    mass = float(p['model.platform.mass'])  # type: ignore[arg-type]
    com = np.asarray(p['model.platform.com'], dtype=np.float64)
    spindle, at = 12.0, np.array([0.0, 0.0, -0.1])
    p['model.platform.mass'] = mass + spindle
    p['model.platform.com'] = tuple(((mass * com + spindle * at) / (mass + spindle)).tolist())
    p['model.actuators.viscous'] = (300.0,) * 5
    p['model.actuators.coulomb'] = (40.0,) * 5
    p['model.actuators.rotor_inertia'] = (2e-5,) * 5
    return model_from_parameters(p)


def tcp_wrench_base(model: Model, x: np.ndarray, tcp: Sequence[float],
                    force: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return (force, moment about O_A) in {A} of forces (N, 3) at the TCP of poses x."""
    pk = pose_kinematics(model, list(np.asarray(x, dtype=np.float64).T))
    point = x[:, 0:3] + np.einsum('nij,j->ni', pk.rot, np.asarray(tcp, dtype=np.float64))
    return force, np.cross(point, force)


def perfect_joint_states(machine: Model, t: np.ndarray, x: np.ndarray, xd: np.ndarray,
                         xdd: np.ndarray, profile: CuttingProfile, noise: float,
                         seed: int = 0, tcp: Sequence[float] = STUDY_TCP) -> JointStates:
    """Return the joint states of a machine that follows (x, xd, xdd) exactly under the load."""
    applied = profile.force(t)
    force, moment = tcp_wrench_base(machine, x, tcp, applied)
    res = inverse_dynamics_batch(machine, x, xd, xdd, force, moment, WrenchFrame.BASE)
    if not np.all(res.status == 0):
        raise ValueError('the study trajectory leaves the valid workspace')
    rng = np.random.default_rng(seed)
    f = res.f + rng.normal(0.0, noise, res.f.shape)
    stamps = np.round((START + t) * NS_PER_S).astype(np.int64)
    return JointStates(stamps, np.array(res.l), np.array(res.ld), f, applied)


def twin_joint_states(machine: Model, feedforward: Model, t: np.ndarray, x: np.ndarray,
                      xd: np.ndarray, xdd: np.ndarray, profile: CuttingProfile,
                      noise: float, seed: int = 0, tcp: Sequence[float] = STUDY_TCP,
                      bandwidth_hz: float = 20.0) -> JointStates:
    """
    Return the twin's joint states tracking (x, xd, xdd) under the load, one per step.

    The controller is the joint PD (``bandwidth_hz``) plus the feedforward of
    ``feedforward`` without the load (it does not know the cutting force); the step is
    t[1] - t[0]. Each state is the one after a step, with the force applied over it
    (plus the noise), as the twin publishes them.
    """
    dt = float(t[1] - t[0])
    ref = plan(machine, t, x, xd, xdd, model_ff=feedforward)
    pd = JointPDController(default_gains(machine, bandwidth_hz))
    twin = Twin(machine, dt, command_timeout=10.0 * dt, x0=x[0])
    twin.machine.xd = np.array(xd[0], dtype=np.float64)
    n = t.size
    out_l, out_ld, out_f = np.empty((n, 5)), np.empty((n, 5)), np.empty((n, 5))
    applied = profile.force(t + dt)  # the force over step k acts until t[k] + dt
    tcp_b = np.asarray(tcp, dtype=np.float64)
    for k in range(n):
        state = twin.state()
        twin.command(pd.force(state.l, state.ld, ref.l[k], ref.ld[k], ref.f_ff[k]))
        rot = pose_kinematics(machine, twin.machine.x.tolist()).rot
        point = twin.machine.x[0:3] + rot @ tcp_b
        twin.set_wrench(applied[k], np.cross(point, applied[k]), platform=False)
        after = twin.step()
        out_l[k], out_ld[k], out_f[k] = after.l, after.ld, after.f
    rng = np.random.default_rng(seed)
    stamps = np.round((START + t + dt) * NS_PER_S).astype(np.int64)
    return JointStates(stamps, out_l, out_ld, out_f + rng.normal(0.0, noise, out_f.shape),
                       applied)


def low_pass(config: MonitorConfig, stamps_ns: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Return the applied force through the observer's first-order low pass (seeded)."""
    out = np.empty_like(force)
    out[0] = force[0]
    c = np.exp(-config.gain * np.diff(stamps_ns) / NS_PER_S)
    for k in range(1, force.shape[0]):
        out[k] = c[k - 1] * out[k - 1] + (1.0 - c[k - 1]) * force[k]
    return out


def score(config: MonitorConfig, data: JointStates, result: MonitorResult,
          crash_time: Optional[float] = None) -> Dict[str, object]:
    """
    Return the figures of one run (module docstring).

    RMS errors are over valid samples before the crash (or all); ``delay_ms`` is the
    first onset at or after the crash minus the crash; ``false_alarms`` counts onsets
    before it (all onsets without a crash).
    """
    t = (data.stamps_ns - data.stamps_ns[0]) / NS_PER_S
    cut = result.valid.copy()
    crash_ns = None
    if crash_time is not None:
        crash_ns = int(round((START + crash_time) * NS_PER_S))
        cut &= data.stamps_ns < crash_ns
    err = result.tcp_force[cut] - data.applied[cut]
    filtered = low_pass(config, data.stamps_ns, data.applied)
    noise_err = result.tcp_force[cut] - filtered[cut]
    onsets = [c.stamp_ns for c in result.collisions]
    false = [s for s in onsets if crash_ns is None or s < crash_ns]
    after = [s for s in onsets if crash_ns is not None and s >= crash_ns]
    return {
        'samples': int(t.size), 'valid': int(result.valid.sum()),
        'rms_error_N': np.sqrt(np.mean(err ** 2, axis=0)).round(2).tolist(),
        'rms_error_vs_filtered_N': np.sqrt(np.mean(noise_err ** 2, axis=0)).round(2).tolist(),
        'max_error_N': float(np.abs(err).max()) if err.size else math.nan,
        'false_alarms': len(false),
        'delay_ms': (after[0] - crash_ns) / 1e6 if after else None,
        'median_cond': float(np.median(result.tcp_cond[result.valid])),
    }
