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
Random identification cases for the sweep benchmark and its regression tests.

A case is a random "true" machine (``random_machine``: every inertial parameter off
CAD by 5-40 % with a random sign, CoMs moved up to 2 cm, drive terms on or off), a
trajectory of one of three kinds (the tool's designed excitation, a random multi-sine
it did not design, the paper's circle followed by a slow multi-sine), a rate, a
duration and a force noise. ``run_case`` identifies it and predicts an unseen
trajectory (another random multi-sine and the circle) without noise, so its RMS error
is the model's own, comparable to the noise sigma and to the CAD model's error.
"""

from dataclasses import dataclass
import time
from typing import Callable, Dict, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics_batch, Model, model_from_parameters, model_parameters,
    ModelError,
)
from pm5dyn_ros.ident import (
    ExcitationTrajectory, IdentificationError, identified_parameters, identify,
    predicted_error, trajectory_limits,
)
from pm5dyn_ros.paper import circle_trajectory

KINDS = ('excitation', 'multisine', 'circle+slow')
States = Tuple[np.ndarray, np.ndarray, np.ndarray]


def _off(rng: np.random.Generator) -> float:
    """Return a factor 1 +- U(0.05, 0.40), the sign random."""
    return 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.40)


def random_machine(rng: np.random.Generator, drive: Optional[bool] = None) -> Model:
    """
    Return a valid machine with every inertial parameter 5-40 % off CAD (random signs).

    Masses and each principal moment scale by their own factor (UPS bodies stay
    axisymmetric), products of inertia up to 10 % of the smallest moment; the platform
    CoM moves up to 2 cm, the rods' CoM offsets up to 2 cm. ``drive`` (random when
    None): viscous 50-500 N s/m, Coulomb 5-60 N, rotor 1e-6-1e-4 kg m^2 per leg.
    Resampled until valid.
    """
    cad = model_parameters(default_model())
    drive = bool(rng.integers(2)) if drive is None else drive
    while True:
        p: Dict[str, object] = dict(cad)
        for name, value in cad.items():
            if name.endswith('.mass'):
                p[name] = float(value) * _off(rng)
            elif name.endswith('.com_offset'):
                p[name] = float(value) + rng.uniform(-0.02, 0.02)
            elif name.endswith('.inertia'):
                i = np.array(value, dtype=np.float64)
                if 'ups_' in name:
                    i[0] = i[1] = i[0] * _off(rng)
                    i[2] *= _off(rng)
                else:
                    i[:3] *= [_off(rng) for _ in range(3)]
                    i[3:] = rng.uniform(-0.1, 0.1, 3) * i[:3].min()
                p[name] = tuple(i)
        p['model.platform.com'] = tuple(rng.uniform(-1.0, 1.0, 3) * 0.02 / np.sqrt(3.0))
        if drive:
            p['model.actuators.viscous'] = tuple(rng.uniform(50.0, 500.0, 5))
            p['model.actuators.coulomb'] = tuple(rng.uniform(5.0, 60.0, 5))
            p['model.actuators.rotor_inertia'] = tuple(10.0 ** rng.uniform(-6.0, -4.0, 5))
        try:
            return model_from_parameters(p)
        except ModelError:
            continue


def random_multisine(rng: np.random.Generator, period: float, harmonics: int,
                     model: Optional[Model] = None) -> ExcitationTrajectory:
    """
    Return a multi-sine in X, Y, Z, alpha, beta with random amplitudes and phases.

    Amplitudes fall as 1 / sqrt(harmonic); the whole is shrunk until it keeps 1 cm from
    the strokes, half the Jacobian condition limit, 0.4 m/s and 4 m/s^2 of leg motion.
    """
    model = model or default_model()
    scale = np.array([0.06, 0.06, 0.05, 0.12, 0.12])[:, None] / np.sqrt(
        np.arange(1, harmonics + 1))
    a, b = rng.normal(size=(2, 5, harmonics)) * scale
    for _ in range(60):
        traj = ExcitationTrajectory(period, tuple(model.home_pose), a, b)
        lim = trajectory_limits(model, traj, 4000)
        if (lim.solvable and lim.stroke_margin > 0.01 and lim.leg_speed < 0.4
                and lim.leg_acceleration < 4.0
                and lim.jacobian_condition < 0.5 * model.max_condition_number):
            return traj
        a, b = 0.85 * a, 0.85 * b
    raise AssertionError('no random multi-sine inside the limits')


def trajectory(kind: str, rng: np.random.Generator, rate: float, duration: float,
               excitations: Tuple[ExcitationTrajectory, ...]) -> States:
    """Return the states of a trajectory of ``kind`` (KINDS) at ``rate`` for ``duration``."""
    t = np.arange(int(round(rate * duration))) / rate
    if kind == 'excitation':
        return excitations[int(rng.integers(len(excitations)))].sample(t)
    if kind == 'multisine':
        return random_multisine(rng, duration, int(rng.integers(3, 11))).sample(t)
    circle = t[t < 0.5 * duration]
    slow = random_multisine(rng, duration, 3).sample(t[circle.size:])
    return tuple(np.concatenate([c, s]) for c, s in zip(circle_trajectory(circle), slow))


@dataclass(frozen=True)
class CaseResult:
    """One case's outcome: ``status`` converged / not_excited / failed and the figures."""

    status: str
    seconds: float
    samples: int
    validation_rms: float
    cad_rms: float
    message: str = ''
    predicted: float = float('nan')  # predicted error on the validation motion / sigma


def run_case(true: Model, states: States, noise: float, rng: np.random.Generator,
             validation: States, measure: Optional[Callable[..., np.ndarray]] = None
             ) -> CaseResult:
    """
    Identify ``true`` from ``states`` with Gaussian force noise; predict ``validation``.

    ``measure(model, x, xd, xdd)`` gives the "measured" forces (default: the kernel's
    inverse dynamics). The validation RMS is that of the identified model's forces
    minus the true ones on ``validation`` (no noise), over all legs.
    """
    cad = default_model()
    measure = measure or (lambda m, x, xd, xdd: inverse_dynamics_batch(m, x, xd, xdd).f)
    f = measure(true, *states)
    f = f + rng.normal(0.0, noise, f.shape)
    started = time.perf_counter()
    try:
        result = identify(cad, *states, f)
    except IdentificationError as exc:
        return CaseResult(exc.code.name.lower(), time.perf_counter() - started,
                          states[0].shape[0], np.nan, np.nan, str(exc))
    if result.consistent_error is not None:
        return CaseResult('failed', time.perf_counter() - started, states[0].shape[0],
                          np.nan, np.nan, str(result.consistent_error))
    model = identified_parameters(result, cad).model
    seconds = time.perf_counter() - started
    f_true = measure(true, *validation)

    def rms(m: Model) -> float:
        return float(np.sqrt(np.mean((inverse_dynamics_batch(m, *validation).f - f_true)
                                     ** 2)))

    predicted = predicted_error(result, cad, *validation)
    return CaseResult('converged', seconds, states[0].shape[0], rms(model), rms(cad),
                      predicted=predicted.overall)


def validation_states(rng: np.random.Generator) -> States:
    """Return the unseen trajectory: a 20 s random multi-sine and the circle, 100 Hz."""
    t = np.arange(2000) / 100.0
    a = random_multisine(rng, 20.0, 6).sample(t)
    b = circle_trajectory(np.arange(314) / 100.0)
    return tuple(np.concatenate([u, v]) for u, v in zip(a, b))
