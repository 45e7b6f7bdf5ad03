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
The drive limits (docs/limits.md): parameters, utilisation, RMS, time-scaling factor.

The factor is checked the way an integrator would: the trajectory slowed by it is
recomputed through the inverse dynamics (not through the scaling formula) and its
forces, speeds, accelerations, powers and RMS (by a brute-force integral) compared with
the limits; slowed a little less, it must exceed one.
"""

from typing import Dict, Tuple

from ident_cases import random_machine, random_multisine
import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics_batch, model_from_parameters, model_from_yaml,
    model_parameters, ModelError,
)
from pm5dyn_ros.core.limits import (
    DriveLimits, LimitStatus, peak_rms, Quantity, SlidingRms, utilisation, violations,
)
from pm5dyn_ros.core.timescale import slowed, split_forces
from pm5dyn_ros.offline.limits_report import check_trajectory
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
import pytest

RATE = 1000.0
T = np.arange(int(np.pi * RATE) + 1) / RATE  # one revolution of the paper's circle


def _stamps(t: np.ndarray) -> np.ndarray:
    return (1_000_000_000 + np.round(t * 1e9)).astype(np.int64)


def _with_limits(model, **limits) -> object:
    params = dict(model_parameters(model))
    params.update({f'model.limits.{k}': v for k, v in limits.items()})
    return model_from_parameters(params)


def _brute_rms(t: np.ndarray, f: np.ndarray, window: float) -> np.ndarray:
    """Largest RMS over full windows [t_i - W, t_i] of the backward-held f, per leg."""
    if window == 0.0:
        return np.sqrt((f[1:] ** 2 * np.diff(t)[:, None]).sum(axis=0) / (t[-1] - t[0]))
    a, b = t[:-1], t[1:]  # sample j + 1 holds over (t_j, t_j+1]
    best = np.zeros(f.shape[1])
    ends = np.flatnonzero(t - t[0] >= window - 1e-12)
    if ends.size == 0:
        return _brute_rms(t, f, 0.0)
    for i in ends:
        overlap = np.clip(np.minimum(b, t[i]) - np.maximum(a, t[i] - window), 0.0, None)
        best = np.maximum(best, np.sqrt((f[1:] ** 2 * overlap[:, None]).sum(axis=0)
                                        / window))
    return best


def _measure(model, motion, t, load) -> Dict[Quantity, np.ndarray]:
    """Recompute a motion at times t through the inverse dynamics: per-leg extremes."""
    x, xd, xdd = motion(t)
    n = len(t)
    res = inverse_dynamics_batch(model, x, xd, xdd, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)))
    assert res.valid.all()
    return {Quantity.PEAK_FORCE: np.abs(res.f).max(axis=0),
            Quantity.SPEED: np.abs(res.ld).max(axis=0),
            Quantity.ACCELERATION: np.abs(res.ldd).max(axis=0),
            Quantity.POWER: np.abs(res.f * res.ld).max(axis=0),
            Quantity.RMS_FORCE: _brute_rms(t, res.f, model.limits.rms_window)}


def _worst(model, measured) -> Tuple[float, Quantity]:
    ratios = {q: float(np.max(v / model.limits.bound(q))) for q, v in measured.items()}
    q = max(ratios, key=ratios.get)
    return ratios[q], q


# ---- parameters -------------------------------------------------------------------------

def test_defaults_have_no_limit_and_round_trip() -> None:
    model = default_model()
    assert not model.limits.active and model.limits == DriveLimits()
    one = _with_limits(model, peak_force=[5000], speed=[0.1, 0.2, 0.3, 0.4, 0.5],
                       rms_window=2)
    assert one.limits.peak_force == (5000.0,) * 5
    assert one.limits.speed == (0.1, 0.2, 0.3, 0.4, 0.5) and one.limits.rms_window == 2.0
    assert model_from_parameters(model_parameters(one)) == one
    # the dynamics do not read the limits
    assert one.kernel_parameters == model.kernel_parameters


def test_limits_from_a_parameters_file(tmp_path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    model:\n      limits:\n'
                    '        power: [400.0]\n        acceleration: [1, 2, 3, 4, 5]\n')
    limits = model_from_yaml(path).limits
    assert limits.power == (400.0,) * 5 and limits.acceleration == (1.0, 2.0, 3.0, 4.0, 5.0)


@pytest.mark.parametrize('name, value, reason', [
    ('peak_force', [1.0, 2.0], 'expected 1 (every leg) or 5 numbers, got 2'),
    ('rms_force', [], 'expected 1 (every leg) or 5 numbers, got 0'),
    ('speed', 0.5, 'expected a list of 1 (every leg) or 5 numbers'),
    ('acceleration', [-1.0], 'must be >= 0.0'),
    ('power', [1.0, 1.0, float('nan'), 1.0, 1.0], 'every element must be finite'),
    ('power', ['fast'], 'expected a list of 1 (every leg) or 5 numbers'),
    ('peak_force', [True], 'expected a list of 1 (every leg) or 5 numbers'),
    ('rms_window', -0.5, 'must be >= 0.0'),
    ('rms_window', float('inf'), 'must be finite'),
])
def test_bad_limits_are_refused_by_name(name, value, reason) -> None:
    with pytest.raises(ModelError) as err:
        model_from_parameters({f'model.limits.{name}': value})
    assert err.value.parameter == f'model.limits.{name}'
    assert reason in err.value.reason
    assert f'model.limits.{name}' in str(err.value)


# ---- utilisation and RMS ----------------------------------------------------------------

def test_utilisation_flags_and_violations() -> None:
    rng = np.random.default_rng(4)
    f, ld, ldd = rng.normal(0, 1000, (50, 5)), rng.normal(0, 0.1, (50, 5)), \
        rng.normal(0, 1, (50, 5))
    limits = DriveLimits(peak_force=(1500.0, 0.0, 1500.0, 1500.0, 1500.0),
                         speed=(0.15,) * 5, acceleration=(0.0,) * 5, power=(150.0,) * 5)
    u = utilisation(limits, f, ld, ldd)
    assert np.allclose(u.peak_force[:, 0], np.abs(f[:, 0]) / 1500.0)
    assert (u.peak_force[:, 1] == 0.0).all() and (u.acceleration == 0.0).all()
    assert np.allclose(u.power, np.abs(f * ld) / 150.0)
    for i in range(50):
        expected = ((LimitStatus.PEAK_FORCE if (np.abs(f[i, [0, 2, 3, 4]]) > 1500).any()
                     else 0) | (LimitStatus.SPEED if (np.abs(ld[i]) > 0.15).any() else 0)
                    | (LimitStatus.POWER if (np.abs(f[i] * ld[i]) > 150).any() else 0))
        assert int(u.status[i]) == int(expected)
        found = violations(limits, f[i], ld[i], ldd[i])
        assert {(v.quantity.flag, v.leg) for v in found} == {
            (q.flag, k + 1) for q, ratio in ((Quantity.PEAK_FORCE, u.peak_force[i]),
                                             (Quantity.SPEED, u.speed[i]),
                                             (Quantity.POWER, u.power[i]))
            for k in range(5) if ratio[k] > 1.0}
        assert all(v.ratio > 1.0 and f'leg {v.leg}' in v.text() for v in found)
    one = utilisation(limits, f[0], ld[0], ldd[0])
    assert one.worst.shape == () and np.isclose(one.worst, u.worst[0])


@pytest.mark.parametrize('window', [0.0, 0.05, 0.3137, 5.0])
def test_sliding_rms_matches_a_brute_force_integral(window) -> None:
    rng = np.random.default_rng(int(window * 1000))
    t = np.cumsum(rng.uniform(0.5e-3, 3e-3, 400))  # irregular stamps
    f = rng.normal(0.0, 100.0, (400, 5)) + 50.0
    stamps = _stamps(t)
    t = (stamps - stamps[0]) * 1e-9
    rms = SlidingRms(window)
    for part in np.array_split(np.arange(400), 7):  # chunk by chunk, as a replay feeds it
        rms.add(stamps[part], f[part])
    assert np.allclose(rms.rating(), _brute_rms(t, f, window), rtol=1e-10)
    assert np.allclose(peak_rms(window, stamps, f), rms.rating(), rtol=1e-12)


def test_sliding_rms_of_a_uniform_stream_is_the_mean_of_the_last_samples() -> None:
    f = np.random.default_rng(1).normal(0.0, 10.0, (1000, 5))
    stamps = _stamps(np.arange(1000) * 1e-3)
    out = SlidingRms(0.1).add(stamps, f)  # 100 intervals: samples i-99..i
    assert np.isnan(out[:100]).all()
    mean = np.array([np.sqrt((f[i - 99:i + 1] ** 2).mean(axis=0)) for i in range(100, 1000)])
    assert np.allclose(out[100:], mean, rtol=1e-9)


# ---- the time-scaling factor ------------------------------------------------------------

def test_split_static_part_is_the_dynamics_at_rest() -> None:
    model = random_machine(np.random.default_rng(3), drive=True)
    x, xd, xdd = circle_trajectory(T[::10])
    load = LOAD_CASES['b']
    n = len(x)
    force, moment = np.tile(load.force, (n, 1)), np.tile(load.moment, (n, 1))
    res = inverse_dynamics_batch(model, x, xd, xdd, force, moment)
    split = split_forces(model, x, xd, xdd, res.f_rigid, res.ld, res.ldd)
    rest = inverse_dynamics_batch(model, x, 0 * xd, 0 * xdd, force, moment)
    assert np.allclose(split.static, rest.f_rigid, rtol=0, atol=1e-9)
    # twice as fast: the inertial part four times (recomputed, not scaled)
    fast = inverse_dynamics_batch(model, x, 2 * xd, 4 * xdd, force, moment)
    assert np.allclose(fast.f_rigid - rest.f_rigid, 4 * (res.f_rigid - rest.f_rigid),
                       rtol=1e-9, atol=1e-9)


def _check_factor(model, motion, t, load, tight: bool = True) -> float:
    """Check the reported factor on a trajectory: inside when slowed by it, tight."""
    x, xd, xdd = motion(t)
    report = check_trajectory(model, _stamps(t), x, xd, xdd, load.force, load.moment)
    scale = report.scale
    assert scale.exists
    s = scale.factor
    ratio, _ = _worst(model, _measure(model, slowed(motion, s), t * s, load))
    assert ratio <= 1.0 + 1e-7, (s, ratio)
    assert report.inside == (s <= 1.0)
    if tight:
        faster = 0.999 * s
        ratio, q = _worst(model, _measure(model, slowed(motion, faster), t * faster, load))
        assert ratio > 1.0, (s, ratio)
        assert q is scale.quantity
    return s


@pytest.mark.parametrize('quantity', list(Quantity))
@pytest.mark.parametrize('case', ['a', 'b'])
def test_paper_circle_just_below_and_just_above_its_peaks(quantity, case) -> None:
    load = LOAD_CASES[case]
    base = default_model()
    window = 0.4 if quantity is Quantity.RMS_FORCE else 0.0
    measured = _measure(_with_limits(base, rms_window=window), circle_trajectory, T, load)
    peak = float(measured[quantity].max())
    for frac, inside in ((0.999, False), (1.001, True)):
        model = _with_limits(base, rms_window=window, **{quantity.value: [frac * peak]})
        x, xd, xdd = circle_trajectory(T)
        report = check_trajectory(model, _stamps(T), x, xd, xdd, load.force, load.moment)
        assert report.inside is inside
        assert report.scale.headroom is inside
        if not inside and quantity is not Quantity.RMS_FORCE:
            # the first violation is the first sample over the limit, independently
            res = inverse_dynamics_batch(model, x, xd, xdd, np.tile(load.force, (len(T), 1)),
                                         np.tile(load.moment, (len(T), 1)))
            value = {Quantity.PEAK_FORCE: res.f, Quantity.SPEED: res.ld,
                     Quantity.ACCELERATION: res.ldd, Quantity.POWER: res.f * res.ld}[quantity]
            over = np.flatnonzero((np.abs(value) > frac * peak).any(axis=1))
            assert report.first.stamp_ns == _stamps(T)[over[0]]
            assert np.allclose(report.first.x, x[over[0]])
            assert report.over == over.size
            assert report.worst.ratio == pytest.approx(1.0 / frac, rel=1e-9)
        _check_factor(model, circle_trajectory, T, load)


def test_gravity_alone_over_the_limit_has_no_factor() -> None:
    load = LOAD_CASES['b']
    x, xd, xdd = circle_trajectory(T)
    n = len(T)
    rest = inverse_dynamics_batch(default_model(), x, 0 * xd, 0 * xdd,
                                  np.tile(load.force, (n, 1)), np.tile(load.moment, (n, 1)))
    static = float(np.abs(rest.f).max())
    model = _with_limits(default_model(), peak_force=[0.99 * static])
    report = check_trajectory(model, _stamps(T), x, xd, xdd, load.force, load.moment)
    assert not report.inside and not report.scale.exists
    assert report.scale.quantity is Quantity.PEAK_FORCE
    assert 'no slowing' in report.scale.text()
    # slowing by 1000 still exceeds: recomputed
    ratio, _ = _worst(model, _measure(model, slowed(circle_trajectory, 1000.0), T * 1000.0,
                                      load))
    assert ratio > 1.0


@pytest.mark.parametrize('seed', range(4))
def test_random_machines_and_trajectories(seed) -> None:
    rng = np.random.default_rng(300 + seed)
    model = random_machine(rng, drive=bool(seed % 2))
    traj = random_multisine(rng, 2.0, int(rng.integers(3, 7)), model)
    t = np.arange(2001) / 1000.0
    load = LOAD_CASES['abc'[seed % 3]]
    unlimited = _with_limits(model, rms_window=float(rng.choice([0.0, 0.25])))
    measured = _measure(unlimited, traj.sample, t, load)
    picked = [q for q in Quantity if rng.random() < 0.6] or [Quantity.SPEED]
    limits = {q.value: list(measured[q] * rng.uniform(0.5, 1.5, 5)) for q in picked}
    # a force limit below the static part has no factor: keep it above
    x, xd, xdd = traj.sample(t)
    rest = inverse_dynamics_batch(model, x, 0 * xd, 0 * xdd, np.tile(load.force, (len(t), 1)),
                                  np.tile(load.moment, (len(t), 1)))
    static = np.abs(rest.f_rigid).max(axis=0)
    for q in (Quantity.PEAK_FORCE, Quantity.RMS_FORCE):
        if q.value in limits:
            limits[q.value] = list(np.maximum(limits[q.value], 1.2 * static
                                              + 2 * np.asarray(model.coulomb)))
    model = _with_limits(unlimited, **limits)
    _check_factor(model, traj.sample, t, load)
