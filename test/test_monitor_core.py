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
The monitor's physics (docs/monitor.md), checked against what it did not make.

The loads go in through the kernel's own wrench input (``inverse_dynamics_batch`` with a
base-frame wrench) on random machines (``ident_cases.random_machine``), random poses and
random multi-sine trajectories (``ident_cases.random_multisine``); the monitor must get
them back from the forces alone.
"""

from conftest import random_valid_states
from ident_cases import random_machine, random_multisine
import numpy as np
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.core import fk_track, observer as ob, residual as rs
import pytest


def _tcp_load(model, x, tcp, force):
    """Return (force, moment about O_A) of forces at the TCP, from the kernel's R."""
    res = inverse_dynamics_batch(model, x, np.zeros_like(x), np.zeros_like(x))
    # R from the kernel's own kinematics: leg k's P_k - p = R b_k for three platform joints
    # would do; simpler and still independent: the TCP point of R = Rx Ry Rz(gamma).
    a, b, g = x[:, 3], x[:, 4], np.asarray(res.gamma)
    rot = _rx(a) @ _ry(b) @ _rz(g)
    point = x[:, :3] + np.einsum('nij,j->ni', rot, tcp)
    return force, np.cross(point, force)


def _rx(a):
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([i, o, o], -1), np.stack([o, c, -s], -1),
                     np.stack([o, s, c], -1)], -2)


def _ry(a):
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, o, s], -1), np.stack([o, i, o], -1),
                     np.stack([-s, o, c], -1)], -2)


def _rz(a):
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, o], -1), np.stack([s, c, o], -1),
                     np.stack([o, o, i], -1)], -2)


@pytest.mark.parametrize('seed', range(4))
def test_tcp_force_comes_back_from_the_kernels_forces(seed: int) -> None:
    """A force at a random TCP on a random machine: recovered from f(load) - f(0) alone."""
    rng = np.random.default_rng(seed)
    model = random_machine(rng)
    states = random_valid_states(model, seed, 60)
    x, xd, xdd = (np.array(v) for v in zip(*states))
    tcp = rng.uniform(-0.3, 0.3, 3)
    force = rng.normal(0.0, 800.0, (len(x), 3))
    f, m = _tcp_load(model, x, tcp, force)
    loaded = inverse_dynamics_batch(model, x, xd, xdd, f, m, WrenchFrame.BASE)
    free = inverse_dynamics_batch(model, x, xd, xdd)
    ok = (loaded.status == 0) & (free.status == 0)
    assert ok.sum() > 50
    pk = rs.pose_kinematics(model, list(x[ok].T))
    est, cond = rs.tcp_force(pk, tcp, loaded.f[ok] - free.f[ok])
    assert np.abs(est - force[ok]).max() < 1e-7 * np.abs(force).max()
    assert np.all(np.isfinite(cond)) and np.all(cond >= 1.0)
    # the same sample alone (leading shape ())
    one = rs.pose_kinematics(model, x[ok][0].tolist())
    alone, c1 = rs.tcp_force(one, tcp, loaded.f[ok][0] - free.f[ok][0])
    assert np.allclose(alone, est[0], atol=1e-8) and c1 == pytest.approx(cond[0])


@pytest.mark.parametrize('seed', range(3))
def test_observable_wrench_misses_only_the_constraint_screw(seed: int) -> None:
    """Any wrench: the estimate differs from it by the null screw, which moves no leg."""
    rng = np.random.default_rng(10 + seed)
    model = random_machine(rng)
    x, xd, xdd = (np.array(v) for v in zip(*random_valid_states(model, 10 + seed, 40)))
    force, moment = rng.normal(0, 500, (40, 3)), rng.normal(0, 150, (40, 3))
    loaded = inverse_dynamics_batch(model, x, xd, xdd, force, moment, WrenchFrame.BASE)
    free = inverse_dynamics_batch(model, x, xd, xdd)
    pk = rs.pose_kinematics(model, list(x.T))
    w = rs.observable_wrench(pk, loaded.f - free.f)
    true = np.concatenate([force, moment - np.cross(x[:, :3], force)], axis=1)  # about O_B
    null = rs.null_wrench(pk)
    diff = w - true
    k = np.einsum('ni,ni->n', diff[:, 3:], null[:, 3:])
    assert np.abs(diff - k[:, None] * null).max() < 1e-7 * np.abs(true).max()
    _, a, b = rs.generalized_rows(pk)
    assert np.abs(np.einsum('ni,ni->n', w[:, 3:], np.cross(a, b))).max() < 1e-9 * 150
    # the null screw, applied through the kernel, moves no actuator
    n_force, n_moment = 300.0 * null[:, :3], 300.0 * null[:, 3:]
    pushed = inverse_dynamics_batch(model, x, xd, xdd, n_force,
                                    n_moment + np.cross(x[:, :3], n_force), WrenchFrame.BASE)
    assert np.abs(pushed.f - free.f).max() < 1e-8 * 300.0


def _multisine_states(seed: int, seconds: float, rate: float = 1000.0, drive=None):
    rng = np.random.default_rng(seed)
    model = random_machine(rng, drive)
    traj = random_multisine(rng, seconds, int(rng.integers(3, 8)), model)
    t = np.arange(int(seconds * rate)) / rate
    return model, t, traj.sample(t)


@pytest.mark.parametrize('seed', range(3))
def test_fk_along_a_random_trajectory(seed: int) -> None:
    """Poses from lengths: batch (seeded, Hermite) and sample by sample, within 1e-8 m."""
    model, t, (x, xd, xdd) = _multisine_states(seed, 2.0)
    res = inverse_dynamics_batch(model, x, xd, xdd)
    got, pk, ok = fk_track.track_batch(model, res.l, t, res.ld)
    assert ok.all() and np.abs(got - x).max() < 1e-8
    assert np.abs(pk.l - res.l).max() <= fk_track.FINAL
    lin, _, ok2 = fk_track.track_batch(model, res.l)  # no rates: linear guesses
    assert ok2.all() and np.abs(lin - x).max() < 1e-8
    prev = None
    for k in range(0, 200, 7):
        one, _, ok1 = fk_track.track_one(model, res.l[k], prev)
        assert ok1 and np.abs(one - x[k]).max() < 1e-8
        prev = one


def _perfect(model, t, x, xd, xdd, tcp, force, noise=0.0, seed=0):
    f, m = _tcp_load(model, x, tcp, force)
    res = inverse_dynamics_batch(model, x, xd, xdd, f, m, WrenchFrame.BASE)
    assert np.all(res.status == 0)
    rng = np.random.default_rng(seed)
    stamps = np.round((1.0 + t) * 1e9).astype(np.int64)
    return stamps, res.l, res.ld, res.f + rng.normal(0.0, noise, res.f.shape)


@pytest.mark.parametrize('seed', range(3))
def test_observer_step_response_is_the_first_order_low_pass(seed: int) -> None:
    """
    No noise, exact model: the estimate of a load step follows 1 - exp(-K t).

    Without Coulomb friction: where a leg's rate reverses within a sample, the sampled
    forces of ``_perfect`` (at the instants) and the observer's midpoint differ by a
    sizeable part of the Coulomb force for one sample (docs/monitor.md §5).
    """
    model, t, (x, xd, xdd) = _multisine_states(20 + seed, 1.5, drive=False)
    rng = np.random.default_rng(seed)
    tcp = rng.uniform(-0.25, 0.25, 3)
    step = rng.normal(0.0, 600.0, 3)
    force = np.where((t >= 0.8)[:, None], step, 0.0) + rng.normal(0, 200, 3)
    config = ob.MonitorConfig(bandwidth=float(rng.uniform(20, 80)), tcp=tuple(tcp))
    stamps, l, ld, f = _perfect(model, t, x, xd, xdd, tcp, force)
    out, _ = ob.observe(model, config, stamps, l, ld, f)
    assert out.rejections == {} and out.valid[int(0.1 * t.size):].all()
    # expected: the applied force through the same discrete low pass, seeded at sample 1
    c = np.exp(-config.gain * 1e-3)
    expect = np.empty_like(force)
    expect[1] = force[1]
    for k in range(2, t.size):
        expect[k] = c * expect[k - 1] + (1 - c) * force[k]
    v = out.valid
    scale = np.abs(force).max()
    # the sampled forces are instantaneous, the update's model the interval's midpoint:
    # half a sample of force change apart (~ f_dot dt / 2, 1-3 N here)
    assert np.abs(out.tcp_force[v] - expect[v]).max() < 0.01 * scale
    mid = np.flatnonzero(v & (t > 0.8))[:5]  # the step's first samples: 600 N to follow
    assert np.abs(out.tcp_force[mid] - expect[mid]).max() < 0.01 * scale


def test_batch_and_sample_by_sample_agree_with_rejections() -> None:
    """The live path (one sample per call, state carried) gives the batch's outputs."""
    model, t, (x, xd, xdd) = _multisine_states(31, 0.6)
    rng = np.random.default_rng(2)
    stamps, l, ld, f = _perfect(model, t, x, xd, xdd, (0, 0, -0.2), rng.normal(0, 300, 3),
                                noise=5.0)
    l, ld, f = l.copy(), ld.copy(), f.copy()
    f[50, 2] = np.nan
    ld[120, 0] = np.inf
    l[200, 3] = model.stroke_max[3] + 0.01
    stamps = stamps.copy()
    stamps[300] = stamps[299]
    keep = np.r_[0:400, 480:t.size]  # a gap of 80 ms (> max_gap): the observer restarts
    stamps, l, ld, f = stamps[keep], l[keep], ld[keep], f[keep]
    config = ob.MonitorConfig(tcp=(0.0, 0.0, -0.2))
    batch, _ = ob.observe(model, config, stamps, l, ld, f)
    assert batch.rejections == {ob.INVALID_INPUT: 2, ob.STROKE_LIMIT: 1, ob.STAMP_ORDER: 1}
    assert not batch.valid[400:400 + 5].any()  # restarted after the gap
    state = None
    for k in range(stamps.size):
        one, state = ob.observe(model, config, stamps[k:k + 1], l[k], ld[k], f[k], state)
        assert one.code[0] == batch.code[k] and one.valid[0] == batch.valid[k]
        if batch.valid[k]:  # FK's last Newton step from other guesses: 1e-3 N apart
            assert np.allclose(one.tcp_force[0], batch.tcp_force[k], rtol=0, atol=0.01)
            assert np.allclose(one.residual[0], batch.residual[k], rtol=0, atol=0.01)
    # and in uneven chunks
    state, parts = None, []
    for a, b in ((0, 3), (3, 150), (150, 151), (151, stamps.size)):
        part, state = ob.observe(model, config, stamps[a:b], l[a:b], ld[a:b], f[a:b], state)
        parts.append(part.tcp_force)
    assert np.allclose(np.concatenate(parts)[batch.valid], batch.tcp_force[batch.valid],
                       rtol=0, atol=0.01)


def test_bad_input_is_counted_and_never_an_alarm() -> None:
    """NaN, jumps FK cannot follow, stroke violations: counted, no onset, no exception."""
    model = default_model()
    t = np.arange(3000) / 1000.0
    x = np.tile(model.home_pose, (t.size, 1))
    zeros = np.zeros_like(x)
    stamps, l, ld, f = _perfect(model, t, x, zeros, zeros, (0, 0, 0),
                                np.tile([500.0, 300.0, 200.0], (t.size, 1)), noise=5.0)
    l, ld, f = l.copy(), ld.copy(), f.copy()
    rng = np.random.default_rng(4)
    bad = rng.choice(np.arange(100, t.size), 300, replace=False)
    kinds = np.arange(bad.size) % 4
    f[bad[kinds == 0], 1] = np.nan
    l[bad[kinds == 1], 0] = model.stroke_min[0] - 0.05
    glitch = np.clip(l[bad[kinds == 2]] + rng.choice([-0.15, 0.15], ((kinds == 2).sum(), 5)),
                     0.92, 1.38)
    l[bad[kinds == 2]] = glitch  # inside the strokes, and FK finds a pose: far away
    ld[bad[kinds == 3], 4] = -np.inf
    stamps = stamps.copy()
    stamps[2500] = stamps[2400]  # back in time
    config = ob.MonitorConfig(collision_force=800.0)  # 640 N applied: close, below
    out, _ = ob.observe(model, config, stamps, l, ld, f)
    counts = out.rejections
    assert counts == {ob.INVALID_INPUT: (kinds == 0).sum() + (kinds == 3).sum(),
                      ob.STROKE_LIMIT: (kinds == 1).sum(), ob.JUMP: (kinds == 2).sum(),
                      ob.STAMP_ORDER: 1}
    assert out.valid.sum() > 2500
    assert np.all(np.isnan(out.tcp_force[out.code != '']))
    assert out.collisions == []
    # without the jump rule a glitch would read as an acceleration: a false alarm
    loose, _ = ob.observe(model, ob.MonitorConfig(collision_force=800.0, jump_tolerance=1.0),
                          stamps, l, ld, f)
    assert loose.collisions


def test_desired_motion_option_recovers_the_load() -> None:
    """With the commanded motion (followed exactly) the estimate is the low-passed load."""
    model, t, (x, xd, xdd) = _multisine_states(41, 1.0)
    rng = np.random.default_rng(9)
    tcp = rng.uniform(-0.2, 0.2, 3)
    force = np.tile(rng.normal(0, 400, 3), (t.size, 1))
    stamps, _, _, f = _perfect(model, t, x, xd, xdd, tcp, force)
    f = f.copy()
    f[100, 0] = np.nan
    keep = np.r_[0:500, 600:t.size]  # a 100 ms gap: reseeded
    config = ob.MonitorConfig(tcp=tuple(tcp))
    out, _ = ob.observe_desired(model, config, stamps[keep], x[keep], xd[keep], xdd[keep],
                                f[keep])
    assert out.rejections == {ob.INVALID_INPUT: 1}
    assert not out.valid[500:505].any() and out.valid[520:].all()
    assert np.abs(out.tcp_force[out.valid] - force[keep][out.valid]).max() < 1e-6 * 400
