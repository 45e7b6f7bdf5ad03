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
Inverse dynamics by the principle of virtual work (paper sec. 3-4, eqs. 31-50).

Every body's applied-plus-inertial wrench (gravity m g, d'Alembert force -m a_c, moment
-(I alpha + omega x I omega), eqs. 31-45) is mapped through the transpose of its velocity
map to the platform; with the external wrench this gives one wrench W at O_B. For every
admissible platform twist t = T xd the virtual power vanishes (eq. 49):
sum_k f_k ldot_k + W . t = 0, so J_x^T f = -T^T W (eq. 50). The UPU constraint torque then
follows from the platform's own equilibrium (docs/model.md §6).

``inverse_dynamics`` (one sample) and ``inverse_dynamics_batch`` (N samples) run the compiled
kernel when it is built (``kernel``; ``_kernel.c`` transcribes ``_solve``), else ``_solve``
on Python floats or numpy arrays; both give the same result rows (``kernel.OUTPUT_LAYOUT``).

Why one module of ~600 lines: ``_solve`` is the documented reference of the whole
derivation (the bodies' wrenches, eqs. 31-45, the virtual-power balance, eqs. 49-50, and
the constraint torque) and is read, and transcribed to C, top to bottom; the entry points
around it are short. The result type and its Status flags are in ``result``.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
from typing import Any, List, Optional, Sequence, Tuple, Union

import numpy as np
from pm5dyn_ros.core import kernel, kinematics as kin
from pm5dyn_ros.core.model import Body, Model
from pm5dyn_ros.core.result import DynamicsResult, package_row, package_rows, Status, WrenchFrame
from pm5dyn_ros.core.vec3 import add, add3, cross, dot, norm, Scalar, scale, sub, Vec3


#: Samples per pass of the batch path: (N,) temporaries of 64 KiB stay in cache, and
#: memory stays bounded for any N.
BATCH_CHUNK = 8192


def inverse_dynamics(model: Model, x: Sequence[float], xd: Sequence[float],
                     xdd: Sequence[float], force: Sequence[float] = (0.0, 0.0, 0.0),
                     moment: Sequence[float] = (0.0, 0.0, 0.0),
                     frame: WrenchFrame = WrenchFrame.PLATFORM) -> DynamicsResult:
    """
    Return the actuator forces and UPU constraint torque for one sample.

    x = (X, Y, Z, alpha, beta) (m, rad), xd and xdd its time derivatives; the external
    wrench (force, moment) acts on the platform, expressed in ``frame`` with the moment
    about that frame's origin. Never raises for bad numbers (NaN, inf, a pose outside the
    strokes): check ``result.status``. Raises ValueError naming the argument when one is not
    a sequence of 5 (x, xd, xdd) or 3 (force, moment) numbers.
    """
    flag = 1.0 if frame is WrenchFrame.PLATFORM else 0.0
    args = (x, xd, xdd, force, moment)
    try:  # the usual case: five flat sequences of the right lengths
        usual = tuple(map(len, args)) == _SAMPLE_LENGTHS and not any(
            getattr(a, 'ndim', 1) != 1 for a in args)
        values = [*map(float, x), *map(float, xd), *map(float, xdd), *map(float, force),
                  *map(float, moment), flag] if usual else []
    except (TypeError, ValueError):
        usual = False
    if not usual:
        values = [v for name, a, n in zip(('x', 'xd', 'xdd', 'force', 'moment'), args,
                                          _SAMPLE_LENGTHS)
                  for v in _sample_numbers(name, a, n)] + [flag]
    return package_row(solve_row(model, values))


_SAMPLE_LENGTHS = (5, 5, 5, 3, 3)


def _sample_numbers(name: str, value: Any, count: int) -> List[float]:
    """Return ``value`` as ``count`` floats; ValueError naming the argument otherwise."""
    shape = getattr(value, 'shape', None)
    if shape is not None and len(shape) != 1:
        raise ValueError(f'{name} must be {count} numbers (a 1-D sequence), got an array of '
                         f'shape {tuple(shape)}; for many samples use inverse_dynamics_batch')
    try:
        numbers = [float(v) for v in value]
    except TypeError:
        raise ValueError(f'{name} must be {count} numbers, got {value!r}') from None
    except ValueError as exc:
        raise ValueError(f'{name} must be {count} numbers, got {value!r} ({exc})') from None
    if len(numbers) != count:
        raise ValueError(f'{name} must be {count} numbers, got {len(numbers)}: {value!r}')
    return numbers


def solve_row(model: Model, inputs: Sequence[float]) -> np.ndarray:
    """
    Return one sample's result row (``kernel.OUTPUT_LAYOUT``) of its input row.

    ``inputs``: the ``kernel.INPUT_WIDTH`` values x, xd, xdd, force, moment and the
    platform-frame flag. Runs the compiled kernel when built, else ``_solve`` on floats.
    """
    row = np.empty(kernel.OUTPUT_WIDTH)
    if kernel.COMPILED is not None:
        kernel.COMPILED.solve(model.kernel_parameters, array.array('d', inputs), row)
        return row
    values = [float(v) for v in inputs]
    # A finite sum proves every value finite (the cheap test); else check one by one.
    if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
        row[:] = math.nan
        row[kernel.COLUMN['status']] = int(Status.INVALID_INPUT)
        return row
    frame = WrenchFrame.PLATFORM if values[21] != 0.0 else WrenchFrame.BASE
    try:
        out = _solve(model, values[0:5], values[5:10], values[10:15],
                     values[15:18], values[18:21], frame)
    except (ZeroDivisionError, ValueError, OverflowError):
        # A degenerate pose (e.g. gimbal lock): IEEE arithmetic in the array path flags
        # it exactly as a batch would.
        with np.errstate(all='ignore'):
            return _solve_rows(model, np.array(values)[None, :])[0]
    items = _row_items(out)
    checked = items[:kernel.CHECKED_COLUMNS] + [out.gamma_dd]
    # A finite sum proves every output finite (the cheap test); else check one by one.
    finite = math.isfinite(sum(checked)) or all(map(math.isfinite, checked))
    margins = out.stroke_margin
    worst = math.nan if any(m != m for m in margins) else min(margins)
    items += [finite, _status(model, out.solvable, worst, out.cond, finite)]
    row[:] = items
    return row


def solve_rows(model: Model, inputs: np.ndarray) -> np.ndarray:
    """
    Return the (N, OUTPUT_WIDTH) result rows of N (N, INPUT_WIDTH) input rows.

    The compiled kernel in one call when built; else ``solve_row`` for one sample and the
    vectorised ``_solve`` in chunks of ``BATCH_CHUNK`` samples for more.
    """
    if kernel.COMPILED is not None:
        return kernel.solve(model.kernel_parameters, inputs)
    n = inputs.shape[0]
    if n == 1:
        return solve_row(model, inputs[0].tolist())[None, :]
    rows = np.empty((n, kernel.OUTPUT_WIDTH))
    with np.errstate(all='ignore'):
        for start in range(0, n, BATCH_CHUNK):
            part = slice(start, start + BATCH_CHUNK)
            rows[part] = _solve_rows(model, inputs[part])
    return rows


def inverse_dynamics_batch(model: Model, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray,
                           force: Optional[np.ndarray] = None,
                           moment: Optional[np.ndarray] = None,
                           frame: Union[WrenchFrame, np.ndarray] = WrenchFrame.PLATFORM,
                           ) -> DynamicsResult:
    """
    Return the results for N samples at once: x, xd, xdd (N, 5); force, moment (N, 3).

    The same computation as ``inverse_dynamics``, vectorised over samples; invalid
    samples are flagged in ``status`` and their outputs are NaN. ``frame`` is one
    WrenchFrame for all samples, or a boolean array (N,) that is True where a sample's
    wrench is given in the platform frame and False where in the base frame.
    """
    x, xd, xdd = (_as_batch(a, 5, name) for a, name in ((x, 'x'), (xd, 'xd'), (xdd, 'xdd')))
    n = x.shape[0]
    if xd.shape[0] != n or xdd.shape[0] != n:
        raise ValueError(f'x, xd, xdd must have the same length ({n}, {xd.shape[0]}, '
                         f'{xdd.shape[0]})')
    if not isinstance(frame, WrenchFrame):
        frame = np.asarray(frame)
        if frame.shape != (n,) or frame.dtype != bool:
            raise ValueError(f'frame must be a WrenchFrame or a bool array of shape ({n},), '
                             f'got {frame.dtype} {frame.shape}')
    # One (N, INPUT_WIDTH) array holds every input, in the kernel's layout.
    inputs = np.empty((n, kernel.INPUT_WIDTH))
    inputs[:, 0:5], inputs[:, 5:10], inputs[:, 10:15] = x, xd, xdd
    inputs[:, 15:18] = 0.0 if force is None else _as_batch(force, 3, 'force', n)
    inputs[:, 18:21] = 0.0 if moment is None else _as_batch(moment, 3, 'moment', n)
    inputs[:, 21] = (frame is WrenchFrame.PLATFORM if isinstance(frame, WrenchFrame)
                     else frame)
    return package_rows(solve_rows(model, inputs))


#: Width of the load part of an input row: force (3), moment (3), platform-frame flag.
LOAD_WIDTH = kernel.INPUT_WIDTH - 15


def solve_motions(model: Model, motions: np.ndarray,
                  loads: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Project N commanded motions and solve them: return (task rows, result rows).

    ``motions`` (N, 19) as ``kinematics.task_rows_from_platform`` takes them, ``loads``
    (N, 7): force, moment and the platform-frame flag of each sample's wrench. The task
    rows (N, 17) are that projection, the result rows (N, 44) ``solve_rows`` of the task
    states with the loads; one kernel call when the kernel is built.
    """
    motions = np.ascontiguousarray(motions, dtype=np.float64)
    loads = np.ascontiguousarray(loads, dtype=np.float64)
    n = motions.shape[0]
    if kernel.COMPILED is not None:
        task, rows = np.empty((n, kernel.TASK_WIDTH)), np.empty((n, kernel.OUTPUT_WIDTH))
        kernel.COMPILED.solve_motions(model.kernel_parameters, motions, loads, task, rows)
        return task, rows
    task = kin.task_rows_from_platform(motions)
    return task, solve_rows(model, np.concatenate((task[:, 0:15], loads), axis=1))


def _as_batch(a: np.ndarray, width: int, name: str, n: Optional[int] = None) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == width and n is not None:
        arr = np.broadcast_to(arr, (n, width))
    if arr.ndim != 2 or arr.shape[1] != width or (n is not None and arr.shape[0] != n):
        want = f'({n if n is not None else "N"}, {width})'
        raise ValueError(f'{name} must have shape {want}, got {arr.shape}')
    return arr


def _external_wrench(motion: kin.PlatformMotion, force: Vec3, moment: Vec3,
                     frame: Union[WrenchFrame, np.ndarray]) -> Tuple[Vec3, Vec3]:
    """
    Return the external wrench in {A} with its moment about O_B (paper eqs. 34-35).

    ``frame`` is a WrenchFrame, or (batch) a boolean array: True where the sample's wrench
    is in {B}.
    """
    if frame is WrenchFrame.PLATFORM:
        rot = motion.rot
        return kin.rotate(rot, force), kin.rotate(rot, moment)
    base = (force, sub(moment, cross(motion.p, force)))
    if frame is WrenchFrame.BASE:
        return base
    rot = motion.rot
    platform = (kin.rotate(rot, force), kin.rotate(rot, moment))
    return tuple(tuple(np.where(frame, pc, bc) for pc, bc in zip(pv, bv))  # type: ignore
                 for pv, bv in zip(platform, base))


def _inertial_moment(frame: kin.Mat3, inertia: Tuple[float, ...], omega: Vec3,
                     omega_d: Vec3) -> Vec3:
    """
    Return -(I omegadot + omega x I omega) (paper eqs. 32, 37, 41; docs/model.md §5).

    Evaluated in the body frame, where I is constant: with C = [x_b y_b z_b] (``frame``
    holds its columns), M = -C (I C^T omegadot + C^T omega x I C^T omega).
    """
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = frame
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    wx, wy, wz = omega
    ax, ay, az = omega_d
    bx, by, bz = xx * wx + xy * wy + xz * wz, yx * wx + yy * wy + yz * wz, \
        zx * wx + zy * wy + zz * wz
    cx, cy, cz = xx * ax + xy * ay + xz * az, yx * ax + yy * ay + yz * az, \
        zx * ax + zy * ay + zz * az
    lx, ly, lz = ixx * bx + ixy * by + ixz * bz, ixy * bx + iyy * by + iyz * bz, \
        ixz * bx + iyz * by + izz * bz
    mx = ixx * cx + ixy * cy + ixz * cz + by * lz - bz * ly
    my = ixy * cx + iyy * cy + iyz * cz + bz * lx - bx * lz
    mz = ixz * cx + iyz * cy + izz * cz + bx * ly - by * lx
    return (-(xx * mx + yx * my + zx * mz), -(xy * mx + yy * my + zy * mz),
            -(xz * mx + yz * my + zz * mz))


def _body_force(body: Body, gravity: Vec3, acc: Vec3) -> Vec3:
    """Return m (g - a_c): gravity plus d'Alembert force (paper eqs. 31, 33, 36, 38)."""
    m = body.mass
    return ((gravity[0] - acc[0]) * m, (gravity[1] - acc[1]) * m, (gravity[2] - acc[2]) * m)


def _ups_leg_force(model: Model, leg: kin.Leg) -> Vec3:
    """
    Return the force at P_k equivalent to UPS leg k's two bodies (paper eqs. 40-48).

    The leg does not spin (docs/model.md §4): omega_k = n x ndot, alpha_k = n x nddot, both
    perpendicular to n, so for an axisymmetric body I omega = I_t omega and the
    gyroscopic term vanishes (eqs. 41, 44): the moment is -I_t alpha_k. The cylinder CoM
    moves as l_U ndot, the piston CoM as v_P - l_S ndot, and omega_k = n x v_P / l, so by
    the transposed velocity map the equivalent force is
    (l_U / l) F_c_perp + (1 - l_S / l) F_s_perp + (n . F_s) n + (M_c + M_s) x n / l,
    where (M_c + M_s) x n = -(I_tc + I_ts) nddot_perp. Written as G - (n . G - n . F_s) n
    with G = (l_U / l) F_c + (1 - l_S / l) F_s - (I_t / l) nddot.
    """
    cyl, pis = model.ups_cylinder, model.ups_piston
    gx, gy, gz = model.gravity
    nx, ny, nz = leg.n
    hx, hy, hz = leg.n_dd
    apx, apy, apz = leg.a_p
    inv_l = 1.0 / leg.length
    mc, lu = cyl.mass, cyl.com_offset
    ms, lsc = pis.mass, pis.com_offset
    fcx, fcy, fcz = mc * (gx - lu * hx), mc * (gy - lu * hy), mc * (gz - lu * hz)
    fsx = ms * (gx - apx + lsc * hx)
    fsy = ms * (gy - apy + lsc * hy)
    fsz = ms * (gz - apz + lsc * hz)
    wc, ws, wi = lu * inv_l, 1.0 - lsc * inv_l, model.ups_transverse_inertia * inv_l
    gx_, gy_, gz_ = (wc * fcx + ws * fsx - wi * hx, wc * fcy + ws * fsy - wi * hy,
                     wc * fcz + ws * fsz - wi * hz)
    sigma = nx * (gx_ - fsx) + ny * (gy_ - fsy) + nz * (gz_ - fsz)
    return (gx_ - sigma * nx, gy_ - sigma * ny, gz_ - sigma * nz)


def _upu_leg_wrench(model: Model, motion: kin.PlatformMotion,
                    leg: kin.Leg) -> Tuple[Vec3, Vec3, Vec3]:
    """
    Return (force at P_1, moment) on the platform equivalent to UPU bodies 1-4, and u2.

    Joint chain U1(theta1 about u1, theta2 about u2) - P(l along s) - U2(theta3 about u2,
    theta4 about w) (docs/model.md §3). From Pdot_1 = ldot s + l omega2 x s with
    omega2 = theta1dot u1 + theta2dot u2:
    theta1dot = Pdot_1 . (u1 x s) / (l c^2), theta2dot = Pdot_1 . (u2 x s) / l,
    c^2 = 1 - (u1 . s)^2, and theta3dot = u2 . omega_B - theta2dot. The accelerations
    follow from Pddot_1 the same way: with q = alpha2 x s,
    theta2ddot = q . (u2 x s), theta1ddot = (q . (u1 x s)
    + theta1dot theta2dot (u1 . s) s . (u1 x u2)) / c^2. The bodies' generalized
    forces tau_1, tau_2, tau_3, tau_l (paper eq. 47) map back through these rates.
    """
    length, inv_l = leg.length, 1.0 / leg.length
    ux, uy, uz = model.upu_base_axis
    sx, sy, sz = leg.n
    vx, vy, vz = leg.v_p
    ax, ay, az = leg.a_p
    # u1 x s = -c u2 with c = |u1 x s| = sqrt(1 - (u1 . s)^2), since u2 = normalize(s x u1);
    # and u1 x u2 = (s - (u1 . s) u1) / c, so s . (u1 x u2) = c.
    px, py, pz = uy * sz - uz * sy, uz * sx - ux * sz, ux * sy - uy * sx  # u1 x s
    c = (px * px + py * py + pz * pz) ** 0.5
    inv_c = 1.0 / c
    u2x, u2y, u2z = -px * inv_c, -py * inv_c, -pz * inv_c
    cs = ux * sx + uy * sy + uz * sz
    wx_, wy_, wz_ = (sx - cs * ux) * inv_c, (sy - cs * uy) * inv_c, (sz - cs * uz) * inv_c
    tx, ty, tz = u2y * sz - u2z * sy, u2z * sx - u2x * sz, u2x * sy - u2y * sx  # u2 x s
    # Joint rates and the angular velocity / acceleration of the leg (bodies 2, 3).
    th1_d = -(vx * u2x + vy * u2y + vz * u2z) * inv_l * inv_c
    th2_d = (vx * tx + vy * ty + vz * tz) * inv_l
    o2x, o2y, o2z = th1_d * ux + th2_d * u2x, th1_d * uy + th2_d * u2y, th1_d * uz + th2_d * u2z
    sdx, sdy, sdz = o2y * sz - o2z * sy, o2z * sx - o2x * sz, o2x * sy - o2y * sx  # sdot
    cx, cy, cz = o2y * sdz - o2z * sdy, o2z * sdx - o2x * sdz, o2x * sdy - o2y * sdx
    # q = alpha2 x s = (a_P1 - lddot s - 2 ldot omega2 x s) / l - omega2 x (omega2 x s)
    ldd, two_ld = leg.length_dd, 2.0 * leg.length_d
    qx = (ax - ldd * sx - two_ld * sdx) * inv_l - cx
    qy = (ay - ldd * sy - two_ld * sdy) * inv_l - cy
    qz = (az - ldd * sz - two_ld * sdz) * inv_l - cz
    # alpha2 = theta1ddot u1 + theta2ddot u2 + theta1dot theta2dot u1 x u2; its part
    # normal to s is s x q. Projected on u2 (normal to s and u1) and on u1:
    th2_dd = qx * tx + qy * ty + qz * tz
    th12 = th1_d * th2_d
    th1_dd = (th12 * cs - (qx * u2x + qy * u2y + qz * u2z)) * inv_c
    a2x = th1_dd * ux + th2_dd * u2x + th12 * wx_
    a2y = th1_dd * uy + th2_dd * u2y + th12 * wy_
    a2z = th1_dd * uz + th2_dd * u2z + th12 * wz_
    sddx = a2y * sz - a2z * sy + cx  # sddot = alpha2 x s + omega2 x (omega2 x s)
    sddy = a2z * sx - a2x * sz + cy
    sddz = a2x * sy - a2y * sx + cz
    # Platform U joint: omega_B = omega2 + theta3dot u2 + theta4dot w.
    w = motion.w
    wx, wy, wz = w
    obx, oby, obz = motion.omega
    rx, ry, rz = obx - o2x, oby - o2y, obz - o2z
    th3_d, th4_d = rx * u2x + ry * u2y + rz * u2z, rx * wx + ry * wy + rz * wz
    omega4 = (obx - th4_d * wx, oby - th4_d * wy, obz - th4_d * wz)
    bdx, bdy, bdz = motion.omega_d
    owx, owy, owz = oby * wz - obz * wy, obz * wx - obx * wz, obx * wy - oby * wx  # w_B x w
    th3_dd = ((bdx - a2x - th4_d * owx) * u2x + (bdy - a2y - th4_d * owy) * u2y
              + (bdz - a2z - th4_d * owz) * u2z)
    # alpha4 = alpha2 + theta3ddot u2 + theta3dot omega2 x u2
    alpha4 = (a2x + th3_dd * u2x + th3_d * (o2y * u2z - o2z * u2y),
              a2y + th3_dd * u2y + th3_d * (o2z * u2x - o2x * u2z),
              a2z + th3_dd * u2z + th3_d * (o2x * u2y - o2y * u2x))
    # Body wrenches (gravity + inertia) about their CoMs. Bodies 2 and 3 share frame and
    # motion, so their moments use the summed inertia. Body 1 turns about u1 only (its
    # body x axis), so its share of tau_1 is -(I alpha_1 + omega_1 x I omega_1) . u1
    # = -Ixx theta1ddot.
    u2 = (u2x, u2y, u2z)
    s = (sx, sy, sz)
    b2, b3, b4 = model.upu_cylinder, model.upu_piston, model.upu_platform_cross
    m23 = _inertial_moment(((tx, ty, tz), u2, s), model.upu_rod_inertia, (o2x, o2y, o2z),
                           (a2x, a2y, a2z))
    m4x, m4y, m4z = _inertial_moment((w, u2, cross(w, u2)), b4.inertia, omega4, alpha4)
    # Forces m (g - a_c): cylinder CoM at l_U s (a = l_U sddot), piston at (l - l_S) s
    # (a = a_P1 - l_S sddot), platform cross at P_1 (a = a_P1); all on the leg axis, so the
    # moment about A_1 is s x lever with lever = l_U F2 + (l - l_S) F3 + l F4.
    gx, gy, gz = model.gravity
    lu, ls = b2.com_offset, b3.com_offset
    m2, m3, m4 = b2.mass, b3.mass, b4.mass
    f2x, f2y, f2z = m2 * (gx - lu * sddx), m2 * (gy - lu * sddy), m2 * (gz - lu * sddz)
    f3x, f3y, f3z = (m3 * (gx - ax + ls * sddx), m3 * (gy - ay + ls * sddy),
                     m3 * (gz - az + ls * sddz))
    f4x, f4y, f4z = m4 * (gx - ax), m4 * (gy - ay), m4 * (gz - az)
    arm = length - ls
    lx = lu * f2x + arm * f3x + length * f4x
    ly = lu * f2y + arm * f3y + length * f4y
    lz = lu * f2z + arm * f3z + length * f4z
    hx = sy * lz - sz * ly + m23[0] + m4x
    hy = sz * lx - sx * lz + m23[1] + m4y
    hz = sx * ly - sy * lx + m23[2] + m4z
    tau1 = hx * ux + hy * uy + hz * uz - model.upu_base_cross.inertia[0] * th1_dd
    tau2 = hx * u2x + hy * u2y + hz * u2z
    tau3 = m4x * u2x + m4y * u2y + m4z * u2z
    tau_l = sx * (f3x + f4x) + sy * (f3y + f4y) + sz * (f3z + f4z)
    k1, k2 = -tau1 * inv_l * inv_c, (tau2 - tau3) * inv_l
    force = (k1 * u2x + k2 * tx + tau_l * sx, k1 * u2y + k2 * ty + tau_l * sy,
             k1 * u2z + k2 * tz + tau_l * sz)
    return force, (tau3 * u2x, tau3 * u2y, tau3 * u2z), u2


@dataclass(slots=True)
class _Outputs:
    """The per-sample outputs as generic scalars (floats or (N,) arrays)."""

    f: List[Scalar]
    f_rigid: List[Scalar]
    tau_c: Scalar
    tau_c_vec: Vec3
    upu_moment: Vec3
    gamma: Scalar
    gamma_d: Scalar
    gamma_dd: Scalar
    l: List[Scalar]
    ld: List[Scalar]
    ldd: List[Scalar]
    cond: Scalar
    stroke_margin: List[Scalar]
    solvable: Scalar  # the UPU constraint and chain are regular here


def _solve(model: Model, x: Sequence[Scalar], xd: Sequence[Scalar], xdd: Sequence[Scalar],
           force: Vec3, moment: Vec3, frame: Union[WrenchFrame, np.ndarray]) -> _Outputs:
    """Run kinematics, virtual work and platform equilibrium on floats or arrays."""
    motion = kin.platform_motion(model, x, xd, xdd)
    legs = kin.leg_kinematics(model, motion)
    g = model.gravity
    # Platform (with the UPU flange, body 5): wrench at O_B, moment about O_B (eqs. 31-35).
    rc = kin.rotate(motion.rot, model.platform_com)
    _, a_c = kin.point_motion(motion, rc)
    f_plat = _body_force(model.platform, g, a_c)
    f_flange = _body_force(model.upu_flange, g, legs[0].a_p)
    f_ext, m_ext = _external_wrench(motion, force, moment, frame)
    rot = motion.rot
    body_axes = ((rot[0][0], rot[1][0], rot[2][0]), (rot[0][1], rot[1][1], rot[2][1]),
                 (rot[0][2], rot[1][2], rot[2][2]))
    m_inert = _inertial_moment(body_axes, model.platform_rotational_inertia, motion.omega,
                               motion.omega_d)
    wf = add3(f_plat, f_flange, f_ext)
    wm = add3(add(cross(rc, f_plat), cross(legs[0].r, f_flange)), m_inert, m_ext)
    # Legs: equivalent forces at P_k and their moments about O_B (eqs. 46-48).
    upu_force, upu_moment, u2 = _upu_leg_wrench(model, motion, legs[0])
    leg_forces = [upu_force] + [_ups_leg_force(model, leg) for leg in legs[1:]]
    tfx, tfy, tfz = wf
    tmx, tmy, tmz = add(wm, upu_moment)
    for leg, (fx, fy, fz) in zip(legs, leg_forces):
        rx, ry, rz = leg.r
        tfx, tfy, tfz = tfx + fx, tfy + fy, tfz + fz
        tmx, tmy, tmz = (tmx + ry * fz - rz * fy, tmy + rz * fx - rx * fz,
                         tmz + rx * fy - ry * fx)
    # Generalized forces Q = T^T W and the virtual-work solve J_x^T f = -Q (eqs. 49-50);
    # T's rotational columns are e1 = x_A, e2 = (0, ca, sa) and G_j e3.
    _, (_, e2y, e2z), (e3x, e3y, e3z) = motion.axes
    g0, g1, g2, g3, g4 = motion.gamma_rate_gain
    m3 = tmx * e3x + tmy * e3y + tmz * e3z
    q = [tfx + g0 * m3, tfy + g1 * m3, tfz + g2 * m3, tmx + g3 * m3,
         tmy * e2y + tmz * e2z + g4 * m3]
    f_rigid, cond = _solve_transposed(kin.actuation_jacobian(motion, legs), q)
    # Platform equilibrium about P_1 gives M_1 (docs/model.md §6): UPS leg k acts on the platform
    # with its equivalent force plus f_k n_k at P_k; the platform's own wrench is (wf, wm).
    r1x, r1y, r1z = legs[0].r
    m1x, m1y, m1z = sub(cross(legs[0].r, wf), wm)
    for k in range(1, 5):
        (nx, ny, nz), (fx, fy, fz), fk = legs[k].n, leg_forces[k], f_rigid[k]
        fx, fy, fz = fx + fk * nx, fy + fk * ny, fz + fk * nz
        rx, ry, rz = legs[k].r[0] - r1x, legs[k].r[1] - r1y, legs[k].r[2] - r1z
        m1x, m1y, m1z = (m1x - ry * fz + rz * fy, m1y - rz * fx + rx * fz,
                         m1z - rx * fy + ry * fx)
    m1 = (m1x, m1y, m1z)
    n_c = cross(motion.w, u2)
    n_c = scale(n_c, 1.0 / norm(n_c))
    tau_c = dot(m1, n_c)
    f = list(f_rigid)
    if model.has_drive_terms:
        for k, leg in enumerate(legs):
            f[k] = (f[k] + model.viscous[k] * leg.length_d + model.reflected_mass[k]
                    * leg.length_dd + model.coulomb[k]
                    * kin.tanh(leg.length_d / model.coulomb_velocity))
    lower = np.minimum if kin.is_batch(motion.gamma) else min
    margin = [lower(leg.length - lo, hi - leg.length)
              for leg, lo, hi in zip(legs, model.stroke_min, model.stroke_max)]
    return _Outputs(
        f=f, f_rigid=f_rigid, tau_c=tau_c, tau_c_vec=scale(n_c, tau_c), upu_moment=m1,
        gamma=motion.gamma, gamma_d=motion.gamma_d, gamma_dd=motion.gamma_dd,
        l=[leg.length for leg in legs], ld=[leg.length_d for leg in legs],
        ldd=[leg.length_dd for leg in legs], cond=cond, stroke_margin=margin,
        solvable=motion.constraint_ok & kin.upu_gimbal_ok(model, legs[0]))


def _solve_transposed(jac: List[List[Scalar]],
                      q: List[Scalar]) -> Tuple[List[Scalar], Scalar]:
    """Return f = -J^-T q and the 1-norm condition number of J (inf if singular)."""
    if not kin.is_batch(q[0]):
        try:
            inv = np.linalg.inv(np.array(jac)).tolist()
        except np.linalg.LinAlgError:
            return [math.nan] * 5, math.inf
        # f_k = -sum_j inv[j][k] q_j; 1-norms are the largest column sums of |.|.
        f = [-(q[0] * inv[0][k] + q[1] * inv[1][k] + q[2] * inv[2][k] + q[3] * inv[3][k]
               + q[4] * inv[4][k]) for k in range(5)]
        cond = _norm1(jac) * _norm1(inv)
        return f, cond if math.isfinite(cond) else math.inf
    mat = np.stack([np.stack(row, axis=-1) for row in jac], axis=-2)  # (N, 5, 5)
    finite = np.isfinite(mat).all(axis=(1, 2))
    safe = np.where(finite[:, None, None], mat, np.eye(5))
    try:
        inv = np.linalg.inv(safe)
        singular = ~finite
    except np.linalg.LinAlgError:
        inv, singular = _inv_each(safe)
        singular |= ~finite
    f = -np.einsum('njk,nj->nk', inv, np.stack(q, axis=-1))
    f[singular] = np.nan  # as the float path: no force from a singular Jacobian
    cond = np.abs(mat).sum(axis=1).max(axis=1) * np.abs(inv).sum(axis=1).max(axis=1)
    cond = np.where(singular | ~np.isfinite(cond), np.inf, cond)
    return list(f.T), cond


def _norm1(m: List[List[float]]) -> float:
    """Return the 1-norm (largest absolute column sum) of a 5x5 nested list."""
    return max([abs(m[0][k]) + abs(m[1][k]) + abs(m[2][k]) + abs(m[3][k]) + abs(m[4][k])
                for k in range(5)])


def _inv_each(mats: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Invert matrix by matrix, marking the singular ones (rare path)."""
    out = np.empty_like(mats)
    singular = np.zeros(mats.shape[0], dtype=bool)
    for i, m in enumerate(mats):
        try:
            out[i] = np.linalg.inv(m)
        except np.linalg.LinAlgError:
            out[i] = np.eye(5)
            singular[i] = True
    return out, singular


def _solve_rows(model: Model, inputs: np.ndarray) -> np.ndarray:
    """
    Return the result rows of N input rows with the vectorised Python ``_solve``.

    A sample with a non-finite input gets the INVALID_INPUT status (its outputs are then
    masked), as in the kernel, which checks each row: here such rows are computed on a
    harmless stand-in (the home pose at rest) and flagged.
    """
    bad_input = ~np.isfinite(inputs).all(axis=1)
    if bad_input.any():
        inputs = inputs.copy()
        inputs[bad_input, 0:21] = (*model.home_pose, *(0.0,) * 16)
    cols = list(np.ascontiguousarray(inputs.T))
    frame = inputs[:, 21] != 0.0
    out = _solve(model, cols[0:5], cols[5:10], cols[10:15], cols[15:18], cols[18:21],
                 WrenchFrame.PLATFORM if frame.all() else
                 WrenchFrame.BASE if not frame.any() else frame)
    col = kernel.COLUMN
    n = inputs.shape[0]
    rows = np.stack(np.broadcast_arrays(*_row_items(out), np.empty(n), np.empty(n)), axis=-1)
    finite = (np.isfinite(rows[:, :kernel.CHECKED_COLUMNS]).all(axis=1)
              & np.isfinite(rows[:, col['gamma_dd']]))
    rows[:, col['finite']] = finite
    rows[:, col['status']] = np.where(
        bad_input, int(Status.INVALID_INPUT),
        _status(model, out.solvable, rows[:, 31:36].min(axis=1), rows[:, col['cond']], finite))
    return rows


def _row_items(out: _Outputs) -> List[Scalar]:
    """Return the outputs in ``kernel.OUTPUT_LAYOUT`` order, but ``finite`` and ``status``."""
    return [*out.f, *out.f_rigid, *out.tau_c_vec, *out.upu_moment, *out.l, *out.ld,
            *out.ldd, *out.stroke_margin, out.tau_c, out.gamma, out.gamma_d, out.gamma_dd,
            out.cond, out.solvable]


def _status(model: Model, solvable: Scalar, worst_margin: Scalar, cond: Scalar,
            finite: Scalar) -> Scalar:
    """
    Return the Status flags of every sample as ints (float path) or an int array.

    Where the UPU chain is not solvable every other output is meaningless, so that flag
    stands alone.
    """
    if kin.is_batch(cond):
        code = (np.where(worst_margin < 0.0, int(Status.STROKE_LIMIT), 0)
                | np.where(cond > model.max_condition_number, int(Status.SINGULAR), 0)
                | np.where(finite, 0, int(Status.NON_FINITE_OUTPUT)))
        return np.where(solvable, code, int(Status.CONSTRAINT_UNSOLVABLE))
    if not solvable:
        return int(Status.CONSTRAINT_UNSOLVABLE)
    return ((int(Status.STROKE_LIMIT) if worst_margin < 0.0 else 0)
            | (int(Status.SINGULAR) if cond > model.max_condition_number else 0)
            | (0 if finite else int(Status.NON_FINITE_OUTPUT)))
