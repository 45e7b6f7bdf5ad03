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
Independent reference (test oracle) for the 4-UPS-UPU inverse dynamics.

This module deliberately shares no code with ``pm5dyn_ros``. It follows the contract in
docs/model.md and computes, for one sample (x, xd, xdd):

1. the kinematics of every body with exact first and second time derivatives, obtained by
   truncated Taylor ("jet") arithmetic: every quantity is carried as (value, d/dt, d2/dt2)
   and propagated through all operations, including the implicit solve for gamma;
2. the Newton-Euler equations of every moving body with all joint reactions and the five
   actuator forces as unknowns, assembled into one square linear system and solved;
3. kinetic energy, its exact time derivative, the power of gravity and of the external
   wrench (for a power-balance check that is independent of the Newton-Euler solve).

Conventions (docs/model.md §2-7, §12): R = Rx(alpha) Ry(beta) Rz(gamma); P_k = p + R b_k;
d_k = P_k - A_k; leg 1 is the UPU leg, legs 2..5 are UPS legs; f_k > 0 extends leg k.
Inertia lists are [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], used directly as the entries of the
symmetric inertia tensor (I[0, 1] = Ixy, ...), about the CoM in the body frame.
"""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import yaml

ArrayLike = Any


# --------------------------------------------------------------------------------------
# Second-order jet arithmetic
# --------------------------------------------------------------------------------------
class Jet:
    """A quantity with its first and second time derivatives (value, d, dd)."""

    __slots__ = ('v', 'd', 'dd')
    __array_ufunc__ = None   # make numpy defer to the Jet operators

    def __init__(self, v: ArrayLike, d: Optional[ArrayLike] = None,
                 dd: Optional[ArrayLike] = None) -> None:
        """Create a jet; missing derivatives are zero (a constant)."""
        self.v = np.asarray(v, dtype=float)
        self.d = np.zeros_like(self.v) if d is None else np.asarray(d, dtype=float)
        self.dd = np.zeros_like(self.v) if dd is None else np.asarray(dd, dtype=float)

    def __add__(self, o: Any) -> 'Jet':
        """Add."""
        o = lift(o)
        return Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)

    __radd__ = __add__

    def __neg__(self) -> 'Jet':
        """Negate."""
        return Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o: Any) -> 'Jet':
        """Subtract."""
        return self + (-lift(o))

    def __rsub__(self, o: Any) -> 'Jet':
        """Subtract from a constant."""
        return lift(o) + (-self)

    def __mul__(self, o: Any) -> 'Jet':
        """Multiply element-wise (numpy broadcasting)."""
        return bilinear(np.multiply, self, o)

    __rmul__ = __mul__

    def __matmul__(self, o: Any) -> 'Jet':
        """Matrix product."""
        return bilinear(np.matmul, self, o)

    def __rmatmul__(self, o: Any) -> 'Jet':
        """Matrix product with a constant on the left."""
        return bilinear(np.matmul, o, self)

    def __truediv__(self, o: Any) -> 'Jet':
        """Divide element-wise."""
        if isinstance(o, Jet):
            return self * reciprocal(o)
        return Jet(self.v / o, self.d / o, self.dd / o)

    def __getitem__(self, i: Any) -> 'Jet':
        """Index all three components alike."""
        return Jet(self.v[i], self.d[i], self.dd[i])

    @property
    def T(self) -> 'Jet':  # noqa: N802 - numpy-like name
        """Transpose."""
        return Jet(self.v.T, self.d.T, self.dd.T)


def lift(a: Any) -> Jet:
    """Turn a constant into a jet (jets pass through)."""
    return a if isinstance(a, Jet) else Jet(a)


def bilinear(f: Callable[[np.ndarray, np.ndarray], np.ndarray], a: Any, b: Any) -> Jet:
    """Apply a bilinear map with the product rule up to second order."""
    a = lift(a)
    b = lift(b)
    return Jet(f(a.v, b.v),
               f(a.d, b.v) + f(a.v, b.d),
               f(a.dd, b.v) + 2.0 * f(a.d, b.d) + f(a.v, b.dd))


def unary(a: Jet, f0: Callable, f1: Callable, f2: Callable) -> Jet:
    """Apply an element-wise function with derivatives f1 = f', f2 = f'' (chain rule)."""
    v = a.v
    g1 = f1(v)
    return Jet(f0(v), g1 * a.d, f2(v) * a.d * a.d + g1 * a.dd)


def jsin(a: Jet) -> Jet:
    """Sine."""
    return unary(a, np.sin, np.cos, lambda v: -np.sin(v))


def jcos(a: Jet) -> Jet:
    """Cosine."""
    return unary(a, np.cos, lambda v: -np.sin(v), lambda v: -np.cos(v))


def jsqrt(a: Jet) -> Jet:
    """Square root."""
    return unary(a, np.sqrt, lambda v: 0.5 / np.sqrt(v), lambda v: -0.25 * v ** -1.5)


def reciprocal(a: Jet) -> Jet:
    """Return 1 / a."""
    return unary(a, lambda v: 1.0 / v, lambda v: -1.0 / v ** 2, lambda v: 2.0 / v ** 3)


def jdot(a: Any, b: Any) -> Jet:
    """Dot product of two 3-vectors."""
    return bilinear(np.dot, a, b)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (faster than np.cross for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def jcross(a: Any, b: Any) -> Jet:
    """Cross product of two 3-vectors."""
    return bilinear(cross3, a, b)


def jnorm(a: Jet) -> Jet:
    """Euclidean norm of a 3-vector."""
    return jsqrt(jdot(a, a))


def jnormalize(a: Jet) -> Jet:
    """Return the unit vector along a."""
    return a * reciprocal(jnorm(a))


def jstack(items: Sequence[Any], axis: int = 0) -> Jet:
    """Stack jets (or constants) along a new axis."""
    js = [lift(i) for i in items]
    return Jet(np.stack([j.v for j in js], axis=axis),
               np.stack([j.d for j in js], axis=axis),
               np.stack([j.dd for j in js], axis=axis))


def jderiv(a: Jet) -> Jet:
    """Shift a jet by one order (d/dt); the unknown second derivative becomes NaN."""
    return Jet(a.d, a.dd, np.full_like(a.v, np.nan))


def vee_skew(m: np.ndarray) -> np.ndarray:
    """Axial vector of the skew-symmetric part of a 3x3 matrix."""
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def jvee_skew(m: Jet) -> Jet:
    """Axial vector of the skew-symmetric part of a 3x3 jet matrix."""
    return 0.5 * jstack([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def skew(v: np.ndarray) -> np.ndarray:
    """Return the cross-product matrix S of v (S u = v x u)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rot_xyz(al: Jet, be: Jet, ga: Jet) -> Jet:
    """R = Rx(alpha) Ry(beta) Rz(gamma) as a jet matrix."""
    ca, sa, cb, sb, cg, sg = jcos(al), jsin(al), jcos(be), jsin(be), jcos(ga), jsin(ga)
    zero, one = Jet(0.0), Jet(1.0)
    rx = jstack([jstack([one, zero, zero]), jstack([zero, ca, -sa]),
                 jstack([zero, sa, ca])])
    ry = jstack([jstack([cb, zero, sb]), jstack([zero, one, zero]),
                 jstack([-sb, zero, cb])])
    rz = jstack([jstack([cg, -sg, zero]), jstack([sg, cg, zero]),
                 jstack([zero, zero, one])])
    return rx @ ry @ rz


# --------------------------------------------------------------------------------------
# Model
# --------------------------------------------------------------------------------------
def _inertia(lst: Sequence[float]) -> np.ndarray:
    """Build a symmetric 3x3 tensor from [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]."""
    ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in lst)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _unit(v: Sequence[float]) -> np.ndarray:
    """Normalize a 3-vector."""
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def model_from_dict(m: Dict[str, Any]) -> Dict[str, Any]:
    """Convert the YAML ``model`` mapping into the oracle's model dictionary."""
    geo = m['geometry']
    model: Dict[str, Any] = {
        'g': np.asarray(m['gravity'], dtype=float),
        'A': np.asarray(geo['base_joints'], dtype=float).reshape(5, 3),
        'b': np.asarray(geo['platform_joints'], dtype=float).reshape(5, 3),
        'u1': _unit(geo['upu_base_axis']),
        'u5': _unit(geo['upu_platform_axis']),
        'platform': {'m': float(m['platform']['mass']),
                     'I': _inertia(m['platform']['inertia']),
                     'com': np.asarray(m['platform'].get('com', [0, 0, 0]), dtype=float)},
    }
    for key in ('ups_cylinder', 'ups_piston'):
        inertia = _inertia(m[key]['inertia'])
        if (abs(inertia[0, 0] - inertia[1, 1]) > 1e-12
                or np.any(np.abs(inertia - np.diag(np.diag(inertia))) > 1e-12)):
            raise ValueError(f'{key}: a non-spinning UPS leg body needs Ixx == Iyy and '
                             'zero products of inertia')
        model[key] = {'m': float(m[key]['mass']), 'I': inertia,
                      'off': float(m[key]['com_offset'])}
    for key in ('upu_base_cross', 'upu_cylinder', 'upu_piston', 'upu_platform_cross',
                'upu_flange'):
        model[key] = {'m': float(m[key]['mass']), 'I': _inertia(m[key]['inertia']),
                      'off': float(m[key].get('com_offset', 0.0))}
    act = m.get('actuators', {})
    model['act'] = {
        'viscous': np.asarray(act.get('viscous', [0.0] * 5), dtype=float),
        'coulomb': np.asarray(act.get('coulomb', [0.0] * 5), dtype=float),
        'coulomb_velocity': float(act.get('coulomb_velocity', 1e-3)),
        'rotor_inertia': np.asarray(act.get('rotor_inertia', [0.0] * 5), dtype=float),
        'screw_lead': np.asarray(act.get('screw_lead', [0.01] * 5), dtype=float),
    }
    return model


def load_reference_model(path: str) -> Dict[str, Any]:
    """Parse a ROS 2 parameters YAML file (``dynamics_node.ros__parameters.model``)."""
    with open(path, 'r', encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    return model_from_dict(data['dynamics_node']['ros__parameters']['model'])


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------
def _constraint(model: Dict[str, Any], p: Jet, al: Jet, be: Jet, ga: Jet) -> Jet:
    """UPU constraint (R u5) . (u1 x d_1), docs/model.md §3."""
    rot = rot_xyz(al, be, ga)
    d1 = p + rot @ model['b'][0] - model['A'][0]
    return jdot(rot @ model['u5'], jcross(model['u1'], d1))


def _constraint_grid(model: Dict[str, Any], x: np.ndarray, gam: np.ndarray) -> np.ndarray:
    """Vectorized value of the constraint for many gamma values (plain numpy)."""
    al, be = x[3], x[4]
    rx = np.array([[1, 0, 0], [0, np.cos(al), -np.sin(al)], [0, np.sin(al), np.cos(al)]])
    ry = np.array([[np.cos(be), 0, np.sin(be)], [0, 1, 0], [-np.sin(be), 0, np.cos(be)]])
    c, s = np.cos(gam), np.sin(gam)
    rz = np.zeros((gam.size, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
    rot = (rx @ ry)[None] @ rz
    w = rot @ model['u5']
    d1 = x[:3] + rot @ model['b'][0] - model['A'][0]
    u1 = model['u1']
    ucd = np.stack([u1[1] * d1[:, 2] - u1[2] * d1[:, 1], u1[2] * d1[:, 0] - u1[0] * d1[:, 2],
                    u1[0] * d1[:, 1] - u1[1] * d1[:, 0]], axis=1)
    return np.einsum('ij,ij->i', w, ucd)


def solve_gamma_value(model: Dict[str, Any], x: Sequence[float]) -> float:
    """Root of the UPU constraint in gamma nearest to 0 with |gamma| < pi/2 (bracketing)."""
    x = np.asarray(x, dtype=float)
    grid = np.linspace(-np.pi / 2, np.pi / 2, 1441)
    vals = _constraint_grid(model, x, grid)
    roots: List[float] = []
    for i in np.nonzero(vals[:-1] * vals[1:] <= 0.0)[0]:
        lo, hi, flo = grid[i], grid[i + 1], vals[i]
        # Zoom into the bracket with vectorized sub-grids (each pass shrinks it 64x).
        for _ in range(12):
            if flo == 0.0 or hi - lo < 1e-15:
                break
            sub = np.linspace(lo, hi, 65)
            fs = _constraint_grid(model, x, sub)
            fs[0] = flo
            j = int(np.nonzero(fs[:-1] * fs[1:] <= 0.0)[0][0])
            lo, hi, flo = sub[j], sub[j + 1], fs[j]
        roots.append(lo if flo == 0.0 else 0.5 * (lo + hi))
    if not roots:
        raise ValueError('UPU constraint has no root with |gamma| < pi/2')
    return float(min(roots, key=abs))


def solve_gamma_jet(model: Dict[str, Any], q: Sequence[Jet]) -> Tuple[Jet, float]:
    """Solve the constraint for the gamma jet (Newton on jets); also return residual."""
    p = jstack(q[:3])
    g0 = solve_gamma_value(model, np.array([float(j.v) for j in q]))
    qc = [Jet(j.v) for j in q]
    # Exact partial derivative dc/dgamma at the root (seed gamma with d = 1).
    dcdg = float(_constraint(model, jstack(qc[:3]), qc[3], qc[4], Jet(g0, 1.0)).d)
    if abs(dcdg) < 1e-12:
        raise ValueError('UPU constraint is singular in gamma (double root)')
    gam = Jet(g0)
    # Each Newton step on jets makes one more Taylor order exact (value is already a
    # root; step 1 fixes gammad, step 2 gammadd, step 3 polishes rounding).
    for _ in range(3):
        c = _constraint(model, p, q[3], q[4], gam)
        gam = gam - c / dcdg
    c = _constraint(model, p, q[3], q[4], gam)
    scale = float(np.linalg.norm(model['A'][0])) + 1.0
    res = max(abs(float(c.v)), abs(float(c.d)), abs(float(c.dd))) / scale
    return gam, res


def _body(name: str, m: float, com: Jet, inertia_world: Jet, omega: Jet,
          omegad: np.ndarray) -> Dict[str, Any]:
    """Collect the kinematic and inertial data of one rigid body."""
    i_a = inertia_world.v
    w = omega.v
    hdot = i_a @ omegad + cross3(w, i_a @ w)
    vel = jderiv(com)
    ke = 0.5 * m * jdot(vel, vel) + 0.5 * jdot(omega, inertia_world @ omega)
    return {'name': name, 'm': m, 'c': com.v.copy(), 'v': com.d.copy(), 'a': com.dd.copy(),
            'omega': w.copy(), 'omegad': np.asarray(omegad, dtype=float), 'I_world': i_a,
            'hdot': hdot, 'ke': float(ke.v), 'ke_rate': float(ke.d)}


def _rigid_from_rotation(name: str, m: float, com: Jet, rot: Jet,
                         i_body: np.ndarray) -> Dict[str, Any]:
    """Body whose orientation is the jet matrix rot (columns = body axes in {A})."""
    omega = jvee_skew(jderiv(rot) @ rot.T)         # [w]x = Rdot R^T
    omegad = vee_skew(rot.dd @ rot.v.T)            # skew part of Rddot R^T
    return _body(name, m, com, rot @ i_body @ rot.T, omega, omegad)


def _nonspinning(name: str, m: float, com: Jet, n: Jet,
                 i_body: np.ndarray) -> Dict[str, Any]:
    """Axisymmetric leg body with axis n and no spin: omega = n x ndot."""
    it, iz = i_body[0, 0], i_body[2, 2]
    nn = bilinear(np.outer, n, n)
    inertia_world = it * (Jet(np.eye(3)) - nn) + iz * nn
    omega = jcross(n, jderiv(n))
    omegad = cross3(n.v, n.dd)
    return _body(name, m, com, inertia_world, omega, omegad)


def reference_kinematics(model: Dict[str, Any], x: ArrayLike, xd: ArrayLike,
                         xdd: ArrayLike) -> Dict[str, Any]:
    """Compute the exact kinematics (to 2nd order) of every body for one sample."""
    x, xd, xdd = (np.asarray(a, dtype=float).reshape(5) for a in (x, xd, xdd))
    q = [Jet(x[i], xd[i], xdd[i]) for i in range(5)]
    gam, cres = solve_gamma_jet(model, q)
    p = jstack(q[:3])
    rot = rot_xyz(q[3], q[4], gam)
    big_a, b = model['A'], model['b']
    legs = []
    for k in range(5):
        pk = p + rot @ b[k]
        dk = pk - big_a[k]
        lk = jnorm(dk)
        legs.append({'P': pk, 'd': dk, 'l': lk, 'n': dk * reciprocal(lk)})
    u1 = model['u1']
    s = legs[0]['n']
    u2 = jnormalize(jcross(legs[0]['d'], u1))
    w = rot @ model['u5']
    p1 = legs[0]['P']
    bodies: List[Dict[str, Any]] = []
    pl = model['platform']
    bodies.append(_rigid_from_rotation('platform', pl['m'], p + rot @ pl['com'], rot,
                                       pl['I']))
    fl = model['upu_flange']
    bodies.append(_rigid_from_rotation('upu_flange', fl['m'], p1, rot, fl['I']))
    for k in range(1, 5):
        n = legs[k]['n']
        cy, pi = model['ups_cylinder'], model['ups_piston']
        bodies.append(_nonspinning(f'ups{k + 1}_cylinder', cy['m'],
                                   big_a[k] + cy['off'] * n, n, cy['I']))
        bodies.append(_nonspinning(f'ups{k + 1}_piston', pi['m'],
                                   legs[k]['P'] - pi['off'] * n, n, pi['I']))
    r1 = jstack([u1, u2, jcross(u1, u2)], axis=1)
    r23 = jstack([jcross(u2, s), u2, s], axis=1)
    r4 = jstack([w, u2, jcross(w, u2)], axis=1)
    m1, m2, m3, m4 = (model[key] for key in ('upu_base_cross', 'upu_cylinder',
                                             'upu_piston', 'upu_platform_cross'))
    bodies.append(_rigid_from_rotation('upu_base_cross', m1['m'], Jet(big_a[0]), r1,
                                       m1['I']))
    bodies.append(_rigid_from_rotation('upu_cylinder', m2['m'], big_a[0] + m2['off'] * s,
                                       r23, m2['I']))
    bodies.append(_rigid_from_rotation('upu_piston', m3['m'], p1 - m3['off'] * s, r23,
                                       m3['I']))
    bodies.append(_rigid_from_rotation('upu_platform_cross', m4['m'], p1, r4, m4['I']))
    return {'q': q, 'gamma': gam, 'constraint_residual': cres, 'p': p, 'R': rot,
            'legs': legs, 'u1': u1, 'u2': u2, 's': s, 'w': w, 'bodies': bodies,
            'frames': {'upu_base_cross': r1, 'upu_cylinder': r23, 'upu_piston': r23,
                       'upu_platform_cross': r4, 'platform': rot}}


# --------------------------------------------------------------------------------------
# Newton-Euler with all joint reactions
# --------------------------------------------------------------------------------------
def _perp_basis(a: np.ndarray) -> np.ndarray:
    """Return a 3x2 orthonormal basis of the plane perpendicular to unit vector a."""
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = cross3(a, helper)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, cross3(a, e1)])


def reference_inverse_dynamics(model: Dict[str, Any], x: ArrayLike, xd: ArrayLike,
                               xdd: ArrayLike, force_b: ArrayLike = (0.0, 0.0, 0.0),
                               moment_b: ArrayLike = (0.0, 0.0, 0.0)) -> Dict[str, Any]:
    """
    Inverse dynamics of one sample by Newton-Euler of every body (docs/model.md §4-6).

    ``force_b`` / ``moment_b``: external wrench on the platform in {B}, moment about O_B.
    """
    kin = reference_kinematics(model, x, xd, xdd)
    g = model['g']
    rot = kin['R'].v
    p = kin['p'].v
    legs = kin['legs']
    u2 = kin['u2'].v
    w = kin['w'].v
    bodies = kin['bodies']
    bidx = {b['name']: i for i, b in enumerate(bodies)}
    # Equation nodes: the platform node is platform + flange (rigidly joined).
    node_of = {name: (0 if name in ('platform', 'upu_flange') else None) for name in bidx}
    node_names = ['platform']
    for name in bidx:
        if node_of[name] is None:
            node_of[name] = len(node_names)
            node_names.append(name)
    n_nodes = len(node_names)
    node = {nm: node_of[nm] for nm in bidx}
    node['ground'] = -1

    # Joints: (parent, child, point, force basis, moment basis, actuator leg or None).
    # The reaction (F, M about point) acts on the child; its opposite on the parent.
    # For prismatic joints the first force column is the actuator direction n.
    eye = np.eye(3)
    none = np.zeros((3, 0))
    joints: List[Tuple[str, str, np.ndarray, np.ndarray, np.ndarray, Optional[int]]] = []
    for k in range(1, 5):
        n = legs[k]['n'].v
        a_k = model['A'][k]
        cyl, pis = f'ups{k + 1}_cylinder', f'ups{k + 1}_piston'
        # Base U joint, no-spin convention: force + moment about the leg axis only.
        joints.append(('ground', cyl, a_k, eye, n.reshape(3, 1), None))
        joints.append((cyl, pis, a_k, np.column_stack([n, _perp_basis(n)]), eye, k))
        joints.append((pis, 'platform', legs[k]['P'].v, eye, none, None))
    s = kin['s'].v
    a1, p1 = model['A'][0], legs[0]['P'].v
    joints.append(('ground', 'upu_base_cross', a1, eye, _perp_basis(kin['u1']), None))
    joints.append(('upu_base_cross', 'upu_cylinder', a1, eye, _perp_basis(u2), None))
    joints.append(('upu_cylinder', 'upu_piston', a1, np.column_stack([s, _perp_basis(s)]),
                   eye, 0))
    joints.append(('upu_piston', 'upu_platform_cross', p1, eye, _perp_basis(u2), None))
    joints.append(('upu_platform_cross', 'platform', p1, eye, _perp_basis(w), None))

    n_unk = sum(jf.shape[1] + jm.shape[1] for (_, _, _, jf, jm, _) in joints)
    mat = np.zeros((6 * n_nodes, n_unk))
    col = 0
    act_col = [0] * 5
    m1_cols = None
    for parent, child, r, bf, bm, leg in joints:
        nf, nm = bf.shape[1], bm.shape[1]
        block = np.zeros((6, nf + nm))
        block[:3, :nf] = bf
        block[3:, :nf] = skew(r) @ bf            # moments about O_A
        block[3:, nf:] = bm
        for who, sign in ((child, 1.0), (parent, -1.0)):
            if node[who] >= 0:
                i = 6 * node[who]
                mat[i:i + 6, col:col + nf + nm] += sign * block
        if leg is not None:
            act_col[leg] = col
        if parent == 'upu_platform_cross' and child == 'platform':
            m1_cols = (col + nf, col + nf + nm, bm)
        col += nf + nm

    rhs = np.zeros(6 * n_nodes)
    for b in bodies:
        i = 6 * node[b['name']]
        fin = b['m'] * (b['a'] - g)             # inertial force minus gravity
        rhs[i:i + 3] += fin
        rhs[i + 3:i + 6] += cross3(b['c'], fin) + b['hdot']
    f_ext = rot @ np.asarray(force_b, dtype=float)
    m_ext = rot @ np.asarray(moment_b, dtype=float)   # about O_B
    rhs[0:3] -= f_ext
    rhs[3:6] -= cross3(p, f_ext) + m_ext

    sol, *_ = np.linalg.lstsq(mat, rhs, rcond=None)
    residual = float(np.linalg.norm(mat @ sol - rhs))
    sv = np.linalg.svd(mat, compute_uv=False)
    rank = int(np.sum(sv > sv[0] * 1e-12))
    f = np.array([sol[c] for c in act_col])
    assert m1_cols is not None
    moment_1 = m1_cols[2] @ sol[m1_cols[0]:m1_cols[1]]
    n_c = cross3(w, u2)
    n_c /= np.linalg.norm(n_c)
    tau_c = float(moment_1 @ n_c)

    omega_b = bodies[0]['omega']
    ke = sum(b['ke'] for b in bodies)
    ke_rate = sum(b['ke_rate'] for b in bodies)
    p_grav = sum(b['m'] * float(g @ b['v']) for b in bodies)
    p_ext = float(f_ext @ kin['p'].d + m_ext @ omega_b)
    ldot = np.array([float(leg['l'].d) for leg in legs])
    act = model['act']
    f_drive = (act['viscous'] * ldot
               + act['coulomb'] * np.tanh(ldot / act['coulomb_velocity'])
               + act['rotor_inertia'] * (2.0 * np.pi / act['screw_lead']) ** 2
               * np.array([float(leg['l'].dd) for leg in legs]))
    gam = kin['gamma']
    return {
        'f': f,
        'f_drive': f_drive,
        'f_total': f + f_drive,
        'M1': moment_1,
        'tau_c': tau_c,
        'n_c': n_c,
        'tau_c_vec': tau_c * n_c,
        'w': w.copy(),
        'u2': u2.copy(),
        's': s.copy(),
        'gamma': float(gam.v), 'gammad': float(gam.d), 'gammadd': float(gam.dd),
        'l': np.array([float(leg['l'].v) for leg in legs]),
        'ld': ldot,
        'ldd': np.array([float(leg['l'].dd) for leg in legs]),
        'p': p.copy(), 'pd': kin['p'].d.copy(), 'pdd': kin['p'].dd.copy(),
        'R': rot.copy(), 'omega': omega_b.copy(), 'omegad': bodies[0]['omegad'].copy(),
        'kinetic_energy': float(ke),
        'kinetic_energy_rate': float(ke_rate),
        'gravity_power': float(p_grav),
        'external_power': p_ext,
        'cross_hdot_u2': float(bodies[bidx['upu_platform_cross']]['hdot'] @ u2),
        'residual': residual,
        'rhs_norm': float(np.linalg.norm(rhs)),
        'rank': rank,
        'n_equations': int(mat.shape[0]),
        'n_unknowns': int(n_unk),
        'condition': float(sv[0] / sv[-1]),
        'constraint_residual': kin['constraint_residual'],
        'bodies': bodies,
        'frames': {k: v.v.copy() for k, v in kin['frames'].items()},
        'reactions': sol,
    }


def paper_trajectory(t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paper trajectory (docs/model.md §12): X = 0.15 cos 2t, Y = 0.15 sin 2t, Z = 0.98."""
    c, s = np.cos(2.0 * t), np.sin(2.0 * t)
    x = np.array([0.15 * c, 0.15 * s, 0.98, 0.0, 0.0])
    xd = np.array([-0.3 * s, 0.3 * c, 0.0, 0.0, 0.0])
    xdd = np.array([-0.6 * c, -0.6 * s, 0.0, 0.0, 0.0])
    return x, xd, xdd
