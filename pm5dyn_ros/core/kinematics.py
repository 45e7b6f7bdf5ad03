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
Inverse kinematics of the 4-UPS-UPU machine to second order (docs/model.md §2-4; paper sec. 2).

Every function is generic over the scalar type (see ``vec3``): Python floats for one
sample, numpy arrays of shape (N,) for a batch. Task coordinates are
x = (X, Y, Z, alpha, beta); gamma is fixed by the UPU constraint.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
from typing import List, Sequence, Tuple, TYPE_CHECKING

import numpy as np
from pm5dyn_ros.core import kernel
from pm5dyn_ros.core.vec3 import add, cross, dot, Mat3, Scalar, sub, Vec3

if TYPE_CHECKING:  # pragma: no cover
    from pm5dyn_ros.core.model import Model

HALF_PI = 0.5 * math.pi
#: 1 - (u1 . s)^2 = sin^2(angle between u1 and the UPU leg) below sin^2(1 deg): the UPU
#: base U joint is at gimbal lock, where its joint rates grow as 1 / sin^2.
UPU_GIMBAL_TOL = math.sin(math.radians(1.0)) ** 2


def is_batch(x: Scalar) -> bool:
    """Return True for array scalars (a batch), False for Python floats."""
    return isinstance(x, np.ndarray)


def sin_cos(x: Scalar) -> Tuple[Scalar, Scalar]:
    """Return (sin x, cos x) with math for floats and numpy for arrays."""
    if is_batch(x):
        return np.sin(x), np.cos(x)
    return math.sin(x), math.cos(x)


def where(cond: Scalar, a: Scalar, b: Scalar) -> Scalar:
    """Return a where cond holds, else b (elementwise for arrays)."""
    if is_batch(cond):
        return np.where(cond, a, b)
    return a if cond else b


def tanh(x: Scalar) -> Scalar:
    """Return tanh x with math for floats and numpy for arrays."""
    return np.tanh(x) if is_batch(x) else math.tanh(x)


def euler_rotation(sa: Scalar, ca: Scalar, sb: Scalar, cb: Scalar,
                   sg: Scalar, cg: Scalar) -> Mat3:
    """Return R = Rx(alpha) Ry(beta) Rz(gamma) from sines and cosines (paper eq. 2)."""
    return ((cb * cg, -cb * sg, sb),
            (sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb),
            (-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb))


def euler_axes(sa: Scalar, ca: Scalar, sb: Scalar, cb: Scalar) -> Tuple[Vec3, Vec3, Vec3]:
    """
    Return the axes e1, e2, e3 with omega = alphadot e1 + betadot e2 + gammadot e3.

    e1 = x_A, e2 = Rx(alpha) y, e3 = R z = z_B (intrinsic X-Y'-Z'').
    """
    zero = 0.0 * sa
    return ((1.0 + zero, zero, zero), (zero, ca, sa), (sb, -sa * cb, ca * cb))


def solve_gamma(model: 'Model', p: Vec3, sa: Scalar, ca: Scalar, sb: Scalar,
                cb: Scalar) -> Tuple[Scalar, Scalar]:
    """
    Solve the UPU constraint (R u5) . (u1 x d_1) = 0 for gamma (docs/model.md §3).

    With R = R0 Rz(gamma), R0 = Rx(alpha) Ry(beta), and d_1 = p + R b_1 - A_1 the
    constraint is exactly A cos(gamma) + B sin(gamma) + C = 0, because
    (R u5) . (u1 x R b_1) = (R0^T u1) . Rz(gamma) (b_1 x u5). Its roots are
    gamma = phi +- acos(-C / rho), rho = hypot(A, B), phi = atan2(B, A); the one nearest
    0 is taken. Returns (gamma, ok) where ok is False when no root with
    |gamma| < pi/2 exists.
    """
    u1, u5 = model.upu_base_axis, model.upu_platform_axis
    k0 = cross(u1, sub(p, model.base_joints[0]))
    q = cross(model.platform_joints[0], u5)
    # R0 = Rx(alpha) Ry(beta); columns of R0 are the rows of R0^T.
    c0 = (cb, sa * sb, -ca * sb)
    c1 = (0.0 * sa, ca, sa)
    c2 = (sb, -sa * cb, ca * cb)
    v = (dot(c0, k0), dot(c1, k0), dot(c2, k0))
    m = (dot(c0, u1), dot(c1, u1), dot(c2, u1))
    a = v[0] * u5[0] + v[1] * u5[1] + m[0] * q[0] + m[1] * q[1]
    b = v[1] * u5[0] - v[0] * u5[1] + m[1] * q[0] - m[0] * q[1]
    c = v[2] * u5[2] + m[2] * q[2]
    rho = (a * a + b * b) ** 0.5
    if is_batch(rho):
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = -c / rho
        ok = np.abs(ratio) <= 1.0
        phi = np.arctan2(b, a)
        delta = np.arccos(np.clip(ratio, -1.0, 1.0))
    else:
        ratio = -c / rho if rho > 0.0 else math.inf
        ok = abs(ratio) <= 1.0
        phi = math.atan2(b, a)
        delta = math.acos(min(1.0, max(-1.0, ratio)))
    g1 = (phi + delta + math.pi) % (2.0 * math.pi) - math.pi
    g2 = (phi - delta + math.pi) % (2.0 * math.pi) - math.pi
    gamma = where(abs(g1) <= abs(g2), g1, g2)
    ok = ok & (abs(gamma) < HALF_PI)
    return gamma, ok


@dataclass(slots=True)
class PlatformMotion:
    """
    Pose, twist and acceleration of the platform for task state (x, xd, xdd).

    ``gamma_rate_gain`` holds G_j with gammadot = sum_j G_j xd_j: the 5-vector that, with
    the Euler axes, gives the platform twist per unit task rate (the 6x5 map T).
    """

    p: Vec3
    rot: Mat3
    gamma: Scalar
    gamma_d: Scalar
    gamma_dd: Scalar
    vel: Vec3          # pdot, velocity of O_B in {A}
    omega: Vec3        # angular velocity in {A}
    acc: Vec3          # pddot
    omega_d: Vec3      # angular acceleration in {A}
    axes: Tuple[Vec3, Vec3, Vec3]
    gamma_rate_gain: Tuple[Scalar, ...]
    constraint_ok: Scalar
    w: Vec3            # R u5, UPU platform outer axis in {A}
    r1: Vec3           # R b_1


def platform_motion(model: 'Model', x: Sequence[Scalar], xd: Sequence[Scalar],
                    xdd: Sequence[Scalar]) -> PlatformMotion:
    """
    Return the platform's pose, twist and acceleration with gamma from the constraint.

    With c = w . (u1 x d_1) (w = R u5), the constraint's time derivative is linear in the
    platform twist: cdot = g_p . pdot + g_w . omega, g_p = w x u1,
    g_w = w x (u1 x d_1) + r_1 x g_p. Since omega = alphadot e1 + betadot e2 +
    gammadot e3, gammadot = -(g_p . pdot + g_w . (alphadot e1 + betadot e2)) / (g_w . e3).
    The second derivative is cddot = g . (pddot, omegadot) + h with
    h = (w x (w x ... )) terms below, which fixes gammaddot the same way (exact; the
    paper's second-order influence matrices, eqs. 5-8, in closed form).
    """
    p = (x[0], x[1], x[2])
    sa, ca = sin_cos(x[3])
    sb, cb = sin_cos(x[4])
    gamma, ok = solve_gamma(model, p, sa, ca, sb, cb)
    sg, cg = sin_cos(gamma)
    rot = euler_rotation(sa, ca, sb, cb, sg, cg)
    axes = euler_axes(sa, ca, sb, cb)
    e3x, e3y, e3z = axes[2]
    ux, uy, uz = model.upu_base_axis
    w = rotate(rot, model.upu_platform_axis)
    r1 = rotate(rot, model.platform_joints[0])
    wx, wy, wz = w
    rx, ry, rz = r1
    ax_, ay_, az_ = model.base_joints[0]
    dx, dy, dz = p[0] + rx - ax_, p[1] + ry - ay_, p[2] + rz - az_
    kx, ky, kz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx  # u1 x d_1
    gpx, gpy, gpz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux  # g_p = w x u1
    # g_w = w x k + r_1 x g_p
    gwx = wy * kz - wz * ky + ry * gpz - rz * gpy
    gwy = wz * kx - wx * kz + rz * gpx - rx * gpz
    gwz = wx * ky - wy * kx + rx * gpy - ry * gpx
    inv_dc = -1.0 / (gwx * e3x + gwy * e3y + gwz * e3z)  # -1 / (g_w . e3)
    gain = (gpx * inv_dc, gpy * inv_dc, gpz * inv_dc, gwx * inv_dc,
            (gwy * ca + gwz * sa) * inv_dc)  # e1 = x_A, e2 = (0, ca, sa)
    vx, vy, vz = vel = (xd[0], xd[1], xd[2])
    ad, bd = xd[3], xd[4]
    gamma_d = gain[0] * vx + gain[1] * vy + gain[2] * vz + gain[3] * ad + gain[4] * bd
    # omega_12 = alphadot e1 + betadot e2; omega = omega_12 + gammadot e3
    o1x, o1y, o1z = ad, bd * ca, bd * sa
    ox, oy, oz = o1x + gamma_d * e3x, o1y + gamma_d * e3y, o1z + gamma_d * e3z
    # omegadot = alphaddot e1 + betaddot e2 + gammaddot e3 + alphadot betadot e1 x e2
    #            + gammadot (alphadot e1 + betadot e2) x e3, with e1 x e2 = (0, -sa, ca)
    adb = ad * bd
    od0 = (xdd[3] + gamma_d * (o1y * e3z - o1z * e3y),
           xdd[4] * ca - adb * sa + gamma_d * (o1z * e3x - o1x * e3z),
           xdd[4] * sa + adb * ca + gamma_d * (o1x * e3y - o1y * e3x))
    acc = (xdd[0], xdd[1], xdd[2])
    # h = (omega x (omega x w)) . k + 2 (omega x w) . (u1 x d1dot)
    #     + w . (u1 x (omega x (omega x r1)))
    wdx, wdy, wdz = oy * wz - oz * wy, oz * wx - ox * wz, ox * wy - oy * wx  # omega x w
    cx, cy, cz = oy * rz - oz * ry, oz * rx - ox * rz, ox * ry - oy * rx  # omega x r_1
    ddx, ddy, ddz = vx + cx, vy + cy, vz + cz  # d1dot
    ccx, ccy, ccz = oy * cz - oz * cy, oz * cx - ox * cz, ox * cy - oy * cx
    h = ((oy * wdz - oz * wdy) * kx + (oz * wdx - ox * wdz) * ky + (ox * wdy - oy * wdx) * kz
         + 2.0 * (wdx * (uy * ddz - uz * ddy) + wdy * (uz * ddx - ux * ddz)
                  + wdz * (ux * ddy - uy * ddx))
         + gpx * ccx + gpy * ccy + gpz * ccz)  # w . (u1 x y) = (w x u1) . y
    gamma_dd = (gpx * acc[0] + gpy * acc[1] + gpz * acc[2] + gwx * od0[0] + gwy * od0[1]
                + gwz * od0[2] + h) * inv_dc
    omega = (ox, oy, oz)
    omega_d = (od0[0] + gamma_dd * e3x, od0[1] + gamma_dd * e3y, od0[2] + gamma_dd * e3z)
    return PlatformMotion(p, rot, gamma, gamma_d, gamma_dd, vel, omega, acc, omega_d,
                          axes, gain, ok, w, r1)


def rotate(rot: Mat3, v: Sequence[float]) -> Vec3:
    """Return R v for a constant vector v (rows of R times v)."""
    return (rot[0][0] * v[0] + rot[0][1] * v[1] + rot[0][2] * v[2],
            rot[1][0] * v[0] + rot[1][1] * v[1] + rot[1][2] * v[2],
            rot[2][0] * v[0] + rot[2][1] * v[1] + rot[2][2] * v[2])


def point_motion(motion: PlatformMotion, r: Vec3) -> Tuple[Vec3, Vec3]:
    """
    Return velocity and acceleration of the platform point p + r (r in {A}).

    v = pdot + omega x r, a = pddot + omegadot x r + omega x (omega x r).
    """
    om = motion.omega
    vel = add(motion.vel, cross(om, r))
    acc = add(add(motion.acc, cross(motion.omega_d, r)), cross(om, cross(om, r)))
    return vel, acc


@dataclass(slots=True)
class Leg:
    """
    Kinematics of one leg k: P_k = p + r, d = P_k - A_k = l n (docs/model.md §4).

    ldot = n . v_P (paper eq. 12-13); lddot = n . a_P + (|v_P|^2 - ldot^2) / l (eq. 14);
    ndot = (v_P - ldot n) / l; nddot = (a_P - lddot n - 2 ldot ndot) / l.
    """

    r: Vec3
    n: Vec3
    length: Scalar
    length_d: Scalar
    length_dd: Scalar
    v_p: Vec3
    a_p: Vec3
    n_d: Vec3
    n_dd: Vec3


def leg_kinematics(model: 'Model', motion: PlatformMotion) -> List[Leg]:
    """
    Return the five legs' kinematics (leg 1 is the UPU leg).

    Written out component by component: this is the per-sample hot path, and explicit
    scalar arithmetic costs a fraction of tuple helpers (same formulas as ``Leg``:
    v_P = pdot + omega x r, a_P = pddot + omegadot x r + omega x (omega x r)).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = motion.rot
    px, py, pz = motion.p
    vx, vy, vz = motion.vel
    ax, ay, az = motion.acc
    wx, wy, wz = motion.omega
    ex, ey, ez = motion.omega_d
    legs = []
    for (bx, by, bz), (qx, qy, qz) in zip(model.platform_joints, model.base_joints):
        rx = r00 * bx + r01 * by + r02 * bz
        ry = r10 * bx + r11 * by + r12 * bz
        rz = r20 * bx + r21 * by + r22 * bz
        dx, dy, dz = px + rx - qx, py + ry - qy, pz + rz - qz
        length = (dx * dx + dy * dy + dz * dz) ** 0.5
        inv_l = 1.0 / length
        nx, ny, nz = dx * inv_l, dy * inv_l, dz * inv_l
        cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # omega x r
        upx, upy, upz = vx + cx, vy + cy, vz + cz
        apx = ax + ey * rz - ez * ry + wy * cz - wz * cy
        apy = ay + ez * rx - ex * rz + wz * cx - wx * cz
        apz = az + ex * ry - ey * rx + wx * cy - wy * cx
        ld = nx * upx + ny * upy + nz * upz
        ldd = (nx * apx + ny * apy + nz * apz
               + (upx * upx + upy * upy + upz * upz - ld * ld) * inv_l)
        ndx, ndy, ndz = (upx - nx * ld) * inv_l, (upy - ny * ld) * inv_l, (upz - nz * ld) * inv_l
        two_ld = 2.0 * ld
        legs.append(Leg((rx, ry, rz), (nx, ny, nz), length, ld, ldd, (upx, upy, upz),
                        (apx, apy, apz), (ndx, ndy, ndz),
                        ((apx - ldd * nx - two_ld * ndx) * inv_l,
                         (apy - ldd * ny - two_ld * ndy) * inv_l,
                         (apz - ldd * nz - two_ld * ndz) * inv_l)))
    return legs


def actuation_jacobian(motion: PlatformMotion, legs: List[Leg]) -> List[List[Scalar]]:
    """
    Return J_x (5x5, rows = legs) with ldot = J_x xd (paper eq. 27, J'_A).

    Row k of the twist Jacobian is (n_k, r_k x n_k) (eq. 13); the twist per unit task
    rate j is (E_j, e-axis_j) + G_j (0, e3), so J_x[k][j] = n_k . dp_j + m_k . domega_j.
    """
    _, (_, e2y, e2z), (e3x, e3y, e3z) = motion.axes  # e1 = x_A, e2 = (0, ca, sa)
    g0, g1, g2, g3, g4 = motion.gamma_rate_gain
    rows = []
    for leg in legs:
        rx, ry, rz = leg.r
        nx, ny, nz = leg.n
        mx, my, mz = ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx  # r x n
        m3 = mx * e3x + my * e3y + mz * e3z
        rows.append([nx + g0 * m3, ny + g1 * m3, nz + g2 * m3, mx + g3 * m3,
                     my * e2y + mz * e2z + g4 * m3])
    return rows


def upu_gimbal_ok(model: 'Model', leg1: Leg) -> Scalar:
    """Return False where the UPU base U joint is at gimbal lock (u1 parallel to s)."""
    cs = dot(model.upu_base_axis, leg1.n)
    return 1.0 - cs * cs > UPU_GIMBAL_TOL


def _atan2(y: Scalar, x: Scalar) -> Scalar:
    return np.arctan2(y, x) if is_batch(y) or is_batch(x) else math.atan2(y, x)


def _asin(x: Scalar) -> Scalar:
    if is_batch(x):
        return np.arcsin(np.clip(x, -1.0, 1.0))
    return math.asin(min(1.0, max(-1.0, x)))


@dataclass(slots=True)
class TaskState:
    """
    Task coordinates and their derivatives projected from a platform motion.

    ``gamma_cmd`` and ``gamma_d_cmd`` are the commanded yaw and yaw rate, to be compared
    with the constrained values the dynamics uses.
    """

    x: Tuple[Scalar, ...]
    xd: Tuple[Scalar, ...]
    xdd: Tuple[Scalar, ...]
    gamma_cmd: Scalar
    gamma_d_cmd: Scalar


def task_from_platform(p: Vec3, quat: Tuple[Scalar, Scalar, Scalar, Scalar], vel: Vec3,
                       omega: Vec3, acc: Vec3, omega_d: Vec3) -> TaskState:
    """
    Project a commanded platform motion onto the 5 task coordinates (docs/model.md §8).

    ``quat`` is a unit quaternion (x, y, z, w) of {B} in {A}; vel, omega, acc, omega_d are
    pdot, omega, pddot, omegadot in {A}. With R = Rx(alpha) Ry(beta) Rz(gamma):
    beta = asin R02, alpha = atan2(-R12, R22), gamma = atan2(-R01, R00); the Euler rates
    solve omega = E (alphadot, betadot, gammadot) (E = [e1 e2 e3], ``euler_axes``):
    betadot = ca wy + sa wz, gammadot cb = -sa wy + ca wz, alphadot = wx - gammadot sb,
    and the same inverse applied to omegadot minus the velocity-product terms of
    ``platform_motion`` gives alphaddot, betaddot.
    """
    qx, qy, qz, qw = quat
    r02 = 2.0 * (qx * qz + qy * qw)
    r12 = 2.0 * (qy * qz - qx * qw)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r01 = 2.0 * (qx * qy - qz * qw)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    alpha = _atan2(-r12, r22)
    beta = _asin(r02)
    gamma = _atan2(-r01, r00)
    sa, ca = sin_cos(alpha)
    sb, cb = sin_cos(beta)
    wx, wy, wz = omega
    gd = (ca * wz - sa * wy) / cb
    ad, bd = wx - gd * sb, ca * wy + sa * wz
    # omegadot - (alphadot betadot e1 x e2 + gammadot (alphadot e1 + betadot e2) x e3),
    # with e1 x e2 = (0, -sa, ca), e2 = (0, ca, sa), e3 = (sb, -sa cb, ca cb).
    o1y, o1z = bd * ca, bd * sa
    e3x, e3y, e3z = sb, -sa * cb, ca * cb
    adb = ad * bd
    dx, dy, dz = omega_d
    ux = dx - gd * (o1y * e3z - o1z * e3y)
    uy = dy + adb * sa - gd * (o1z * e3x - ad * e3z)
    uz = dz - adb * ca - gd * (ad * e3y - o1y * e3x)
    gdd_cb = ca * uz - sa * uy
    add_, bdd = ux - gdd_cb / cb * sb, ca * uy + sa * uz
    return TaskState((p[0], p[1], p[2], alpha, beta), (vel[0], vel[1], vel[2], ad, bd),
                     (acc[0], acc[1], acc[2], add_, bdd), gamma, gd)


def task_row_from_platform(motion: Sequence[float]) -> List[float]:
    """
    Project one commanded platform motion (19 values) onto its task row (17 values).

    The one-sample form of ``task_rows_from_platform`` (same columns), on Python floats:
    the compiled kernel when it is in use, else ``task_from_platform``. An exact Euler
    singularity (cos beta = 0) gives inf or NaN rates, as in the array form.
    """
    if kernel.COMPILED is not None:
        out = array.array('d', bytes(8 * kernel.TASK_WIDTH))
        kernel.COMPILED.project(array.array('d', motion), out)
        return out.tolist()
    return task_rows_from_platform(np.array([motion], dtype=np.float64))[0].tolist()


def task_rows_from_platform(motions: np.ndarray) -> np.ndarray:
    """
    Project N commanded platform motions at once (``task_from_platform`` on a batch).

    ``motions`` is (N, 19): p, unit quaternion (x, y, z, w), pdot, omega, pddot, omegadot,
    all in {A}. Returns (N, 17): x (5), xd (5), xdd (5), gamma_cmd, gamma_d_cmd. Runs the
    compiled kernel when it is in use (one call), else ``task_from_platform`` on columns.
    """
    motions = np.asarray(motions, dtype=np.float64)
    if motions.ndim != 2 or motions.shape[1] != kernel.MOTION_WIDTH:
        raise ValueError(f'motions must have shape (N, {kernel.MOTION_WIDTH}), '
                         f'got {motions.shape}')
    if kernel.COMPILED is not None:
        return kernel.project(motions)
    if motions.shape[0] == 1:  # one sample: float arithmetic (an exact singular pose
        try:                   # divides by zero there: the array path flags it)
            v = motions[0].tolist()
            task = task_from_platform(v[0:3], v[3:7], v[7:10], v[10:13], v[13:16], v[16:19])
            return np.array([[*task.x, *task.xd, *task.xdd, task.gamma_cmd,
                              task.gamma_d_cmd]])
        except (ZeroDivisionError, ValueError, OverflowError):
            pass
    c = list(np.ascontiguousarray(motions.T))
    with np.errstate(all='ignore'):
        task = task_from_platform(c[0:3], c[3:7], c[7:10], c[10:13], c[13:16], c[16:19])
    return np.stack([*task.x, *task.xd, *task.xdd, task.gamma_cmd, task.gamma_d_cmd],
                    axis=-1)


def quaternions_from_rotations(rot: np.ndarray) -> np.ndarray:
    """
    Return the unit quaternions (x, y, z, w), w >= 0, of rotation matrices (N, 3, 3).

    Shepperd's method: from the trace when it is positive, else from the largest
    diagonal element, so the square root never takes a small argument.
    """
    m = np.asarray(rot, dtype=np.float64).reshape(-1, 3, 3)
    n = m.shape[0]
    q = np.empty((n, 4))
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=-1)
    big = np.argmax(diag, axis=1)
    with np.errstate(invalid='ignore', divide='ignore'):
        for branch in range(-1, 3):
            rows = (trace > 0.0) if branch < 0 else (trace <= 0.0) & (big == branch)
            if not rows.any():
                continue
            r = m[rows]
            if branch < 0:
                s = 2.0 * np.sqrt(1.0 + trace[rows])
                q[rows] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                                    (r[:, 1, 0] - r[:, 0, 1]) / s, s / 4], axis=-1)
                continue
            i, j, k = branch, (branch + 1) % 3, (branch + 2) % 3
            s = 2.0 * np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k])
            v = np.empty((r.shape[0], 4))
            v[:, i] = s / 4
            v[:, j] = (r[:, j, i] + r[:, i, j]) / s
            v[:, k] = (r[:, k, i] + r[:, i, k]) / s
            v[:, 3] = (r[:, k, j] - r[:, j, k]) / s
            q[rows] = v
    q[q[:, 3] < 0.0] *= -1.0
    return q


def platform_rows_from_task(model: 'Model', x: np.ndarray, xd: np.ndarray,
                            xdd: np.ndarray) -> np.ndarray:
    """
    Return the commanded platform motions (N, 19) of task states x, xd, xdd (N, 5).

    The inverse of ``task_rows_from_platform``: gamma and its rates come from the UPU
    constraint (``platform_motion``), so projecting the rows back gives (x, xd, xdd)
    with no yaw disagreement. Columns: p, quaternion (x, y, z, w), pdot, omega, pddot,
    omegadot, all in {A}.
    """
    x, xd, xdd = (np.asarray(a, dtype=np.float64).reshape(-1, 5) for a in (x, xd, xdd))
    m = platform_motion(model, list(x.T), list(xd.T), list(xdd.T))
    rot = np.array(m.rot, dtype=np.float64).transpose(2, 0, 1)
    return np.column_stack([*m.p, quaternions_from_rotations(rot), *m.vel, *m.omega, *m.acc,
                            *m.omega_d])


def quaternion_from_matrix(rot: Sequence[Sequence[float]]) -> Tuple[float, float, float, float]:
    """Return the unit quaternion (x, y, z, w), w >= 0, of one rotation matrix (rows)."""
    return tuple(quaternions_from_rotations(np.asarray(rot))[0].tolist())  # type: ignore
