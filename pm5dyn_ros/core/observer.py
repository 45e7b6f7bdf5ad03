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
The generalized-momentum observer in leg space, from measured joint states (docs/monitor.md).

In leg coordinates the machine obeys f + tau_e = M_l(l) l_ddot + h_l(l, l_dot), with f the
measured actuator forces, tau_e = J_x^-T T^T w the external load and M_l l_ddot + h_l the
model's force f_ID. De Luca & Mattone's observer (2005), with momentum p = M_l l_dot,

    r(t) = K [p(t) - p(0) - int_0^t (f + M_l_dot l_dot - h_l - r) ds],

gives r_dot = K (tau_e - r): a first-order low pass of the load with bandwidth K, from
positions and rates only. Over one sampling interval [t_{k-1}, t_k] (forces held, as a
drive applies them) the integral is exact to second order with the midpoint state, and
the update is

    e_k = f_k - f_ID(x_m, x_dot_m, (x_dot_k - x_dot_{k-1}) / dt),
    r_k = r_{k-1} + (1 - exp(-K dt)) (e_k - r_{k-1}),

x from forward kinematics (``fk_track``), x_dot = J_x^-1 l_dot, x_m, x_dot_m the means of
the two samples: the backward difference is the observer's p_dot, not a measured
acceleration, and no acceleration is ever measured. Here r is reported as the per-leg
force residual f - f_ID (= -tau_e, the force the load adds to each leg). The same update
runs on the sample's own estimates from e_k (the TCP force and the observable wrench of
``residual``): filtered in those coordinates, a load constant in {A} has no lag error
while the machine moves (the leg-space image of a constant force changes with the pose).

The first sample of a segment (at the start, or after a gap longer than ``max_gap``;
rejected samples count as missing) only gives the state; the next one seeds r = e;
samples count as settled ``SETTLE_TIME_CONSTANTS`` time constants after the seed.
``observe`` runs N samples at once and also one sample with the state carried over from
the previous call, as the live node does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import fk_track, residual as rs
from pm5dyn_ros.core.dynamics import inverse_dynamics_batch, Status, WrenchFrame
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.monitor_config import MonitorConfig, NS_PER_S

#: Why a sample has no estimate (the counted rejection codes; '' = accepted).
INVALID_INPUT = 'invalid_input'      # NaN/inf in a position, velocity or effort
STROKE_LIMIT = 'stroke_limit'        # a length outside [stroke_min, stroke_max]
FK_NO_CONVERGENCE = 'fk_no_convergence'
SINGULAR = 'singular'                # J_x condition number above the model's limit
STAMP_ORDER = 'stamp_not_increasing'
JUMP = 'inconsistent_motion'         # the length step disagrees with the rates
MODEL_INVALID = 'model_invalid'      # the inverse dynamics cannot compute the midpoint
REJECTION_CODES = (INVALID_INPUT, STROKE_LIMIT, STAMP_ORDER, JUMP, FK_NO_CONVERGENCE,
                   SINGULAR, MODEL_INVALID)


@dataclass
class MonitorState:
    """What one call leaves for the next: the last accepted sample and the detector."""

    stamp_ns: Optional[int] = None
    l: Optional[np.ndarray] = None  # noqa: E741 (the leg lengths' name in the docs)
    ld: Optional[np.ndarray] = None
    x: Optional[np.ndarray] = None
    xd: Optional[np.ndarray] = None
    r: Optional[np.ndarray] = None  # the filtered columns (_WIDTH) of the last sample
    seed_ns: Optional[int] = None
    above: bool = False


@dataclass(frozen=True)
class Collision:
    """A collision onset: stamp, estimated TCP force in {A} (N) and its magnitude."""

    stamp_ns: int
    force: Tuple[float, float, float]
    magnitude: float


@dataclass(eq=False)
class MonitorResult:
    """
    The monitor's outputs for N samples.

    code (N,): '' or the rejection code; valid (N,): an estimate that has settled;
    residual, raw (N, 5): filtered r and the unfiltered e (N, NaN without); x (N, 5);
    tcp_force (N, 3) in {A}, tcp_cond (N,): its condition number; wrench (N, 6): the
    observable wrench at O_B in {A}; collisions: the onsets; rejections: counts by code.
    """

    stamps_ns: np.ndarray
    code: np.ndarray
    valid: np.ndarray
    x: np.ndarray
    raw: np.ndarray
    residual: np.ndarray
    tcp_force: np.ndarray
    tcp_cond: np.ndarray
    wrench: np.ndarray
    collisions: List[Collision] = field(default_factory=list)
    rejections: Dict[str, int] = field(default_factory=dict)


def _nan(*shape: int) -> np.ndarray:
    return np.full(shape, np.nan)


def screen(model: Model, lengths: np.ndarray, rates: np.ndarray,
           forces: np.ndarray) -> np.ndarray:
    """Return the rejection code of each sample's numbers (N,), before FK ('' = usable)."""
    code = np.full(lengths.shape[0], '', dtype=object)
    finite = (np.isfinite(lengths).all(axis=1) & np.isfinite(rates).all(axis=1)
              & np.isfinite(forces).all(axis=1))
    with np.errstate(invalid='ignore'):
        inside = ((lengths >= np.asarray(model.stroke_min))
                  & (lengths <= np.asarray(model.stroke_max)))
    code[~inside.all(axis=1)] = STROKE_LIMIT
    code[~finite] = INVALID_INPUT
    return code


def observe(model: Model, config: MonitorConfig, stamps_ns: np.ndarray,
            lengths: np.ndarray, rates: np.ndarray, forces: np.ndarray,
            state: Optional[MonitorState] = None) -> Tuple[MonitorResult, MonitorState]:
    """
    Run the observer and the detector on N joint states.

    stamps (N,) ns; the measured leg lengths, rates and forces (N, 5) (JointState
    position, velocity, effort).

    ``state`` continues from an earlier call (default: a fresh start); the returned state
    continues this one. Never raises for bad numbers: each is a rejection code.
    """
    state = MonitorState() if state is None else state
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    lengths, rates, forces = (np.asarray(a, dtype=np.float64).reshape(-1, 5)
                              for a in (lengths, rates, forces))
    n = stamps.shape[0]
    code = screen(model, lengths, rates, forces)
    _stamp_order(code, stamps, state.stamp_ns)
    _jumps(config, code, stamps, lengths, rates, state)
    out = MonitorResult(stamps, code, np.zeros(n, dtype=bool), _nan(n, 5), _nan(n, 5),
                        _nan(n, 5), _nan(n, 3), _nan(n), _nan(n, 6))
    use = np.flatnonzero(code == '')
    guess = state.x
    if guess is not None and use.size:  # one step ahead of the last pose
        guess = guess + state.xd * (stamps[use[0]] - state.stamp_ns) * 1e-9
    poses = _poses(model, code, stamps, lengths, rates, use, guess) if use.size else None
    if poses is not None:
        use, x, xd, pk = poses
        out.x[use] = x
        e = _raw_residual(model, config, code, stamps, forces, use, x, xd, state)
        has_e = np.isfinite(e[:, 0])
        out.raw[use] = e
        r, seed = _estimates(config, out, stamps, use, e, has_e, np.ones_like(has_e), pk,
                             state)
        last = use[-1]
        state = MonitorState(int(stamps[last]), lengths[last].copy(), rates[last].copy(),
                             x[-1].copy(), xd[-1].copy(),
                             r[-1].copy() if has_e[-1] else None,
                             int(seed[-1]) if has_e[-1] else None, state.above)
    out.collisions, above = detect(config, stamps, out.tcp_force, out.valid, state.above)
    state.above = above
    out.rejections = _counts(code)
    return out, state


def observe_desired(model: Model, config: MonitorConfig, stamps_ns: np.ndarray,
                    x: np.ndarray, xd: np.ndarray, xdd: np.ndarray, forces: np.ndarray,
                    state: Optional[MonitorState] = None
                    ) -> Tuple[MonitorResult, MonitorState]:
    """
    Run the same update with the desired motion instead of the measured one.

    e_k = f_k - f_ID(x_k, x_dot_k, x_ddot_k) of the commanded task states (N, 5) and
    the measured forces (N, 5): no FK, no differencing, but the tracking error's force
    (the controller's correction) counts as load, and after a crash, when the machine no
    longer follows the command, so does everything else (docs/monitor.md §5). The
    filter, estimates and detector are ``observe``'s; a gap above ``max_gap`` reseeds.
    """
    state = MonitorState() if state is None else state
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    x, xd, xdd, forces = (np.asarray(a, dtype=np.float64).reshape(-1, 5)
                          for a in (x, xd, xdd, forces))
    n = stamps.shape[0]
    code = np.full(n, '', dtype=object)
    finite = (np.isfinite(x).all(1) & np.isfinite(xd).all(1) & np.isfinite(xdd).all(1)
              & np.isfinite(forces).all(1))
    code[~finite] = INVALID_INPUT
    _stamp_order(code, stamps, state.stamp_ns)
    out = MonitorResult(stamps, code, np.zeros(n, dtype=bool), _nan(n, 5), _nan(n, 5),
                        _nan(n, 5), _nan(n, 3), _nan(n), _nan(n, 6))
    use = np.flatnonzero(code == '')
    if use.size:
        res = inverse_dynamics_batch(model, x[use], xd[use], xdd[use])
        status = np.asarray(res.status)
        code[use[(status & int(Status.SINGULAR)) != 0]] = SINGULAR
        code[use[(status != 0) & ((status & int(Status.SINGULAR)) == 0)]] = MODEL_INVALID
        good = status == 0
        use, e = use[good], forces[use[good]] - res.f[good]
    if use.size:
        out.x[use] = x[use]
        pk = rs.pose_kinematics(model, list(x[use].T))
        t = stamps[use]
        previous = _shifted(t, t[0] if state.stamp_ns is None else state.stamp_ns)
        linked = (t - previous) * 1e-9 <= config.max_gap
        if state.stamp_ns is None:
            linked[0] = False
        has_e = np.ones(use.size, dtype=bool)
        out.raw[use] = e
        r, seed = _estimates(config, out, stamps, use, e, has_e, linked, pk, state)
        state = MonitorState(int(t[-1]), None, None, x[use[-1]].copy(), xd[use[-1]].copy(),
                             r[-1].copy(), int(seed[-1]), state.above)
    out.collisions, state.above = detect(config, stamps, out.tcp_force, out.valid,
                                         state.above)
    out.rejections = _counts(code)
    return out, state


def _estimates(config: MonitorConfig, out: MonitorResult, stamps: np.ndarray,
               use: np.ndarray, e: np.ndarray, has_e: np.ndarray, linked: np.ndarray,
               pk: rs.PoseKinematics, state: MonitorState) -> Tuple[np.ndarray, np.ndarray]:
    """
    Fill ``out`` for the samples ``use`` from their raw residuals e; return (r, seeds).

    Each sample's instantaneous estimates (e, the TCP force, the observable wrench) are
    filtered in their own coordinates; ``linked``: the predecessor is within max_gap.
    """
    raw = np.full((use.size, _WIDTH), np.nan)
    est = np.flatnonzero(has_e)
    if est.size:
        sub = _subset(pk, est, has_e.size)
        raw[est, 0:5] = e[est]
        raw[est, 5:8], out.tcp_cond[use[est]] = rs.tcp_force(sub, config.tcp, e[est])
        raw[est, 8:14] = rs.observable_wrench(sub, e[est])
    r, seed = _filter(config, stamps[use], raw, has_e, linked, state)
    out.residual[use], out.tcp_force[use], out.wrench[use] = r[:, 0:5], r[:, 5:8], r[:, 8:]
    out.valid[use] = has_e & (stamps[use] - seed >= config.settle_ns)
    return r, seed


_PK_FIELDS = ('l', 'J', 'rot', 'gain', 'e2', 'e3', 'ok')
#: Up to this many samples a call solves FK sample by sample (a live backlog), above
#: it ``fk_track.track_batch``.
FEW = 32
#: Columns the filter runs on: leg residual (5), TCP force (3), observable wrench (6).
_WIDTH = 14


def _subset(pk: rs.PoseKinematics, idx: np.ndarray, n: int) -> rs.PoseKinematics:
    """Return the kinematics of samples ``idx`` of n (the same object if all)."""
    if idx.size == n:
        return pk
    return rs.PoseKinematics(*(getattr(pk, k)[idx] for k in _PK_FIELDS))


def _shifted(a: np.ndarray, first: Any) -> np.ndarray:
    """Return a shifted one place later, ``first`` in front (a[k - 1] at k)."""
    out = np.empty_like(a)
    out[0] = first
    out[1:] = a[:-1]
    return out


def _counts(code: np.ndarray) -> Dict[str, int]:
    if code.size == 1:
        return {str(code[0]): 1} if code[0] else {}
    names, counts = np.unique(code[code != ''], return_counts=True)
    return {str(k): int(c) for k, c in zip(names, counts)}


def _stamp_order(code: np.ndarray, stamps: np.ndarray, last: Optional[int]) -> None:
    """Reject, in place, each usable sample whose stamp is not after every earlier one."""
    idx = np.flatnonzero(code == '')
    if idx.size == 0:
        return
    seen = np.maximum.accumulate(stamps[idx])
    before = _shifted(seen, np.iinfo(np.int64).min if last is None else last)
    code[idx[stamps[idx] <= before]] = STAMP_ORDER


def _jumps(config: MonitorConfig, code: np.ndarray, stamps: np.ndarray,
           lengths: np.ndarray, rates: np.ndarray, state: MonitorState) -> None:
    """
    Reject, in place, samples whose length step disagrees with their rates (JUMP).

    Against the last accepted sample within ``max_gap``: |l_k - l_j - dt (ld_k + ld_j) / 2|
    > jump_tolerance on a leg. A rejected sample is no one's predecessor, so the next
    compares with the one before it (repeated until no sample changes).
    """
    while True:
        idx = np.flatnonzero(code == '')
        if idx.size == 0:
            return
        pl, pld = np.empty((idx.size, 5)), np.empty((idx.size, 5))
        pt = np.empty(idx.size, dtype=np.int64)
        pl[1:], pld[1:], pt[1:] = lengths[idx[:-1]], rates[idx[:-1]], stamps[idx[:-1]]
        if state.stamp_ns is None:
            pt[0] = np.iinfo(np.int64).min // 2
            pl[0], pld[0] = lengths[idx[0]], rates[idx[0]]
        else:
            pt[0], pl[0], pld[0] = state.stamp_ns, state.l, state.ld
        dt = (stamps[idx] - pt) * 1e-9
        step = lengths[idx] - pl - 0.5 * dt[:, None] * (rates[idx] + pld)
        bad = (np.abs(step).max(axis=1) > config.jump_tolerance) & (dt <= config.max_gap)
        if not bad.any():
            return
        # only where the predecessor itself is fine: its own rejection may free this one
        first = bad & ~_shifted(bad, False)
        code[idx[first]] = JUMP


def _poses(model: Model, code: np.ndarray, stamps: np.ndarray, lengths: np.ndarray,
           rates: np.ndarray, use: np.ndarray, previous: Optional[np.ndarray]
           ) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray, rs.PoseKinematics]]:
    """
    Return (use, x, x_dot, kinematics) of the samples that pass FK (x_dot = J_x^-1 l_dot).

    The others get FK_NO_CONVERGENCE (or SINGULAR: J_x exactly singular) in ``code``;
    None if none passes. The condition number is judged at the midpoint (``_raw_residual``).
    """
    if use.size <= FEW:  # one by one, each from the last (extrapolated): one evaluation
        poses, kins, oks = [], [], []
        guess = previous
        for j, i in enumerate(use):
            x1, pk1, ok1 = fk_track.track_one(model, lengths[i], guess)
            poses.append(x1)
            kins.append(pk1)
            oks.append(ok1)
            if ok1:
                last = [p for p, o in zip(poses[:-1], oks[:-1]) if o][-1:]
                guess = 2.0 * x1 - last[0] if last else x1
        x = np.array(poses)
        pk = rs.PoseKinematics(*(np.array([getattr(k, f) for k in kins]) for f in _PK_FIELDS))
        ok = np.array(oks)
    else:
        x, pk, ok = fk_track.track_batch(model, lengths[use], stamps[use] * 1e-9, rates[use],
                                         guess=previous)
    code[use[~ok]] = FK_NO_CONVERGENCE
    keep = np.flatnonzero(ok)
    if keep.size == 0:
        return None
    pk = _subset(pk, keep, ok.size)
    try:
        xd = np.linalg.solve(pk.J, rates[use[keep]][..., None])[..., 0]
    except np.linalg.LinAlgError:  # an exactly singular J_x: reject those samples
        regular = np.abs(np.linalg.det(pk.J)) > 0.0
        code[use[keep[~regular]]] = SINGULAR
        keep = keep[regular]
        if keep.size == 0:
            return None
        pk = _subset(pk, np.flatnonzero(regular), regular.size)
        xd = np.linalg.solve(pk.J, rates[use[keep]][..., None])[..., 0]
    if keep.size < use.size:
        use, x = use[keep], x[keep]
    return use, x, xd, pk


def _raw_residual(model: Model, config: MonitorConfig, code: np.ndarray,
                  stamps: np.ndarray, forces: np.ndarray, use: np.ndarray, x: np.ndarray,
                  xd: np.ndarray, state: MonitorState) -> np.ndarray:
    """
    Return e (M, 5) = f - f_ID(midpoint) of the M accepted samples (NaN without one).

    A sample has one when its predecessor (the previous accepted sample, or the last of
    the previous call) is at most ``max_gap`` before it; a midpoint the inverse dynamics
    flags is rejected: SINGULAR (J_x's condition number above the model's limit) or
    MODEL_INVALID (any other flag).
    """
    m = use.size
    t = stamps[use]
    px, pxd = np.empty((m, 5)), np.empty((m, 5))
    px[1:], pxd[1:] = x[:-1], xd[:-1]
    pt = np.empty(m, dtype=np.int64)
    pt[1:] = t[:-1]
    if state.stamp_ns is not None:
        px[0], pxd[0], pt[0] = state.x, state.xd, state.stamp_ns
    else:
        pt[0] = t[0] - int(2 * config.max_gap * NS_PER_S) - 1
    dt = (t - pt) * 1e-9
    linked = np.flatnonzero(dt <= config.max_gap)
    e = _nan(m, 5)
    if linked.size:
        res = inverse_dynamics_batch(
            model, 0.5 * (x[linked] + px[linked]), 0.5 * (xd[linked] + pxd[linked]),
            (xd[linked] - pxd[linked]) / dt[linked, None], frame=WrenchFrame.PLATFORM)
        status = np.asarray(res.status)
        good = status == 0
        e[linked[good]] = forces[use[linked[good]]] - res.f[good]
        singular = (status & int(Status.SINGULAR)) != 0
        code[use[linked[~good & ~singular]]] = MODEL_INVALID
        code[use[linked[~good & singular]]] = SINGULAR
    return e


def _filter(config: MonitorConfig, t: np.ndarray, e: np.ndarray, has_e: np.ndarray,
            linked: np.ndarray, state: MonitorState) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the filtered (M, W) of raw (M, W) and the seed stamp of each sample (M,).

    r_k = c_k r_{k-1} + (1 - c_k) e_k with c_k = exp(-K dt_k), c_k = 0 (a seed) where the
    predecessor has no r or is not ``linked`` (more than max_gap before); solved for all
    k at once by a parallel prefix scan of the affine maps (log2 M passes; products of c
    in [0, 1), so it is stable).
    """
    m = t.size
    prev_has = _shifted(has_e, state.r is not None) & linked
    dt = (t - _shifted(t, t[0] if state.stamp_ns is None else state.stamp_ns)) * 1e-9
    c = np.where(prev_has & has_e, np.exp(-config.gain * dt), 0.0)
    d = np.where(has_e[:, None], (1.0 - c)[:, None] * e, 0.0)
    if prev_has[0] and has_e[0]:
        d[0] += c[0] * state.r
    c = np.where(has_e, c, 0.0)[:, None].copy()
    shift = 1
    while shift < m:  # Hillis-Steele scan: (c, d)_k <- (c_k c_{k-s}, c_k d_{k-s} + d_k)
        d[shift:] += c[shift:] * d[:-shift]
        c[shift:] *= c[:-shift]
        shift *= 2
    r = np.where(has_e[:, None], d, np.nan)
    seeds = np.flatnonzero(has_e & ~prev_has)
    marker = np.full(m, -1)
    marker[seeds] = seeds
    marker = np.maximum.accumulate(marker)
    first = state.seed_ns if state.seed_ns is not None else np.iinfo(np.int64).max
    seed = np.where(marker >= 0, t[np.maximum(marker, 0)], first)
    return r, seed


def detect(config: MonitorConfig, stamps: np.ndarray, force: np.ndarray, valid: np.ndarray,
           above: bool) -> Tuple[List[Collision], bool]:
    """
    Return the collision onsets and the final detector state (True: above, not re-armed).

    On valid samples only: |F| > collision_force is an onset when armed; the detector
    re-arms where |F| < rearm_fraction collision_force; other samples hold the state.
    """
    with np.errstate(invalid='ignore'):
        mag = np.linalg.norm(force, axis=1)
        high = valid & (mag > config.collision_force)
        low = valid & (mag < config.rearm_fraction * config.collision_force)
    decisive = np.flatnonzero(high | low)
    if decisive.size == 0:
        return [], above
    level = high[decisive]
    before = _shifted(level, above)
    onsets = decisive[level & ~before]
    events = [Collision(int(stamps[i]), tuple(float(v) for v in force[i]), float(mag[i]))
              for i in onsets]
    return events, bool(level[-1])
