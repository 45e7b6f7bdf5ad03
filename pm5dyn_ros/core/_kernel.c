/*
 * Copyright 2026 pm5dyn_ros contributors
 *
 * Licensed under the Apache License, Version 2.0 (the "License");
 * you may not use this file except in compliance with the License.
 * You may obtain a copy of the License at
 *
 *     http://www.apache.org/licenses/LICENSE-2.0
 *
 * Unless required by applicable law or agreed to in writing, software
 * distributed under the License is distributed on an "AS IS" BASIS,
 * WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
 * See the License for the specific language governing permissions and
 * limitations under the License.
 */

/*
 * Compiled kernel of the inverse dynamics: the same computation as
 * pm5dyn_ros/core/kinematics.py and dynamics.py (``_solve``), statement for
 * statement, in C doubles. The Python modules are the documented reference (they
 * give the equations and the paper's equation numbers); every block below names
 * the Python function it transcribes. test/test_kernel.py checks the two agree to
 * rounding on random models and states, and test_dynamics_vs_reference.py checks
 * the kernel against the independent Newton-Euler oracle.
 *
 * The model arrives packed as doubles (layout: pm5dyn_ros/core/kernel.py,
 * PARAMETER_LAYOUT, mirrored by the enum below), a sample as 22 doubles
 * (x[5], xd[5], xdd[5], force[3], moment[3], 1 if the wrench is in the platform
 * frame else 0), and the results leave as 44 doubles (kernel.py, OUTPUT_LAYOUT),
 * the Status flags included.
 * ``project`` transcribes kinematics.task_from_platform (19 doubles in, 17 out).
 * NaN-masking of invalid samples stays in Python (dynamics.py) for both paths.
 * Plain C99 and the CPython buffer protocol: no numpy headers.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "kernel_api.h"

enum {
  P_GRAVITY = 0, P_BASE_JOINTS = 3, P_PLATFORM_JOINTS = 18, P_STROKE_MIN = 33,
  P_STROKE_MAX = 38, P_U1 = 43, P_U5 = 46, P_PLATFORM_MASS = 49, P_PLATFORM_COM = 50,
  P_PLATFORM_INERTIA = 53, P_UPS_CYL_MASS = 59, P_UPS_CYL_COM = 60, P_UPS_PIS_MASS = 61,
  P_UPS_PIS_COM = 62, P_UPS_TRANSVERSE = 63, P_FLANGE_MASS = 64, P_UPU_BASE_IXX = 65,
  P_UPU_CYL_MASS = 66, P_UPU_CYL_COM = 67, P_UPU_PIS_MASS = 68, P_UPU_PIS_COM = 69,
  P_UPU_ROD_INERTIA = 70, P_UPU_CROSS_MASS = 76, P_UPU_CROSS_INERTIA = 77,
  P_VISCOUS = 83, P_COULOMB = 88, P_COULOMB_VEL = 93, P_REFLECTED = 94,
  P_HAS_DRIVE = 99, P_MAX_COND = 100, P_COUNT = 101
};

enum {
  O_F = 0, O_F_RIGID = 5, O_TAU_C_VEC = 10, O_UPU_MOMENT = 13, O_L = 16, O_LD = 21,
  O_LDD = 26, O_MARGIN = 31, O_TAU_C = 36, O_GAMMA = 37, O_GAMMA_D = 38,
  O_GAMMA_DD = 39, O_COND = 40, O_SOLVABLE = 41, O_FINITE = 42,
  O_STATUS = 43, O_COUNT = 44
};

enum { IN_COUNT = 22, MOTION_COUNT = 19, TASK_COUNT = 17 };

#define NUM_LEGS 5
#define HALF_PI 1.5707963267948966
#define PI 3.141592653589793
#define TWO_PI 6.283185307179586

/* kinematics.UPU_GIMBAL_TOL = sin(1 deg)^2, set in PyInit__kernel */
static double UPU_GIMBAL_TOL;

typedef struct { double x, y, z; } vec3;

static inline vec3 v3(double x, double y, double z) { vec3 r = {x, y, z}; return r; }
static inline vec3 vadd(vec3 a, vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline vec3 vsub(vec3 a, vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline vec3 vscale(vec3 a, double s) { return v3(a.x * s, a.y * s, a.z * s); }
static inline double vdot(vec3 a, vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline vec3 vcross(vec3 a, vec3 b) {
  return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline vec3 vload(const double *p) { return v3(p[0], p[1], p[2]); }
static inline void vstore(double *p, vec3 a) { p[0] = a.x; p[1] = a.y; p[2] = a.z; }

/* Rows of R; rotate(R, v) = R v. */
typedef struct { vec3 r0, r1, r2; } mat3;

static inline vec3 rotate(const mat3 *m, vec3 v) {
  return v3(vdot(m->r0, v), vdot(m->r1, v), vdot(m->r2, v));
}

/* Python's min(a, b) for two floats: a unless b < a. */
static inline double py_min(double a, double b) { return b < a ? b : a; }

typedef struct {
  vec3 p, vel, acc, omega, omega_d, e3, w, r1;
  mat3 rot;
  double ca, sa, gamma, gamma_d, gamma_dd, gain[5];
  int ok;
} motion_t;

typedef struct {
  vec3 r, n, v_p, a_p, n_d, n_dd;
  double length, length_d, length_dd;
} leg_t;

/* kinematics.solve_gamma */
static double solve_gamma(const double *P, vec3 p, double sa, double ca, double sb,
                          double cb, int *ok) {
  vec3 u1 = vload(P + P_U1), u5 = vload(P + P_U5);
  vec3 k0 = vcross(u1, vsub(p, vload(P + P_BASE_JOINTS)));
  vec3 q = vcross(vload(P + P_PLATFORM_JOINTS), u5);
  vec3 c0 = v3(cb, sa * sb, -ca * sb), c1 = v3(0.0, ca, sa), c2 = v3(sb, -sa * cb, ca * cb);
  double v0 = vdot(c0, k0), v1 = vdot(c1, k0), v2 = vdot(c2, k0);
  double m0 = vdot(c0, u1), m1 = vdot(c1, u1), m2 = vdot(c2, u1);
  double a = v0 * u5.x + v1 * u5.y + m0 * q.x + m1 * q.y;
  double b = v1 * u5.x - v0 * u5.y + m1 * q.x - m0 * q.y;
  double c = v2 * u5.z + m2 * q.z;
  double rho = sqrt(a * a + b * b);
  double ratio = rho > 0.0 ? -c / rho : INFINITY;
  int good = fabs(ratio) <= 1.0;
  double phi = atan2(b, a);
  double lo = ratio > -1.0 ? ratio : -1.0;  /* min(1, max(-1, ratio)) as Python */
  double delta = acos(lo < 1.0 ? lo : 1.0);
  double g1 = pm5dyn_py_mod(phi + delta + PI, TWO_PI) - PI;
  double g2 = pm5dyn_py_mod(phi - delta + PI, TWO_PI) - PI;
  double gamma = fabs(g1) <= fabs(g2) ? g1 : g2;
  *ok = good && fabs(gamma) < HALF_PI;
  return gamma;
}

/* kinematics.platform_motion */
static void platform_motion(const double *P, const double *x, const double *xd,
                            const double *xdd, motion_t *m) {
  vec3 p = v3(x[0], x[1], x[2]);
  double sa = sin(x[3]), ca = cos(x[3]), sb = sin(x[4]), cb = cos(x[4]);
  double gamma = solve_gamma(P, p, sa, ca, sb, cb, &m->ok);
  double sg = sin(gamma), cg = cos(gamma);
  m->rot.r0 = v3(cb * cg, -cb * sg, sb);
  m->rot.r1 = v3(sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb);
  m->rot.r2 = v3(-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb);
  vec3 e3 = v3(sb, -sa * cb, ca * cb);
  vec3 u = vload(P + P_U1);
  vec3 w = rotate(&m->rot, vload(P + P_U5));
  vec3 r1 = rotate(&m->rot, vload(P + P_PLATFORM_JOINTS));
  vec3 d = vsub(vadd(p, r1), vload(P + P_BASE_JOINTS));
  vec3 k = vcross(u, d);   /* u1 x d_1 */
  vec3 gp = vcross(w, u);  /* g_p = w x u1 */
  vec3 gw = vadd(vcross(w, k), vcross(r1, gp));
  double inv_dc = -1.0 / vdot(gw, e3);
  double gain[5] = {gp.x * inv_dc, gp.y * inv_dc, gp.z * inv_dc, gw.x * inv_dc,
                    (gw.y * ca + gw.z * sa) * inv_dc};
  vec3 vel = v3(xd[0], xd[1], xd[2]);
  double ad = xd[3], bd = xd[4];
  double gamma_d = gain[0] * vel.x + gain[1] * vel.y + gain[2] * vel.z + gain[3] * ad
                   + gain[4] * bd;
  vec3 o1 = v3(ad, bd * ca, bd * sa);
  vec3 om = vadd(o1, vscale(e3, gamma_d));
  double adb = ad * bd;
  vec3 od0 = v3(xdd[3] + gamma_d * (o1.y * e3.z - o1.z * e3.y),
                xdd[4] * ca - adb * sa + gamma_d * (o1.z * e3.x - o1.x * e3.z),
                xdd[4] * sa + adb * ca + gamma_d * (o1.x * e3.y - o1.y * e3.x));
  vec3 acc = v3(xdd[0], xdd[1], xdd[2]);
  vec3 wd = vcross(om, w);
  vec3 cr = vcross(om, r1);
  vec3 dd = vadd(vel, cr);
  vec3 cc = vcross(om, cr);
  double h = vdot(vcross(om, wd), k) + 2.0 * vdot(wd, vcross(u, dd)) + vdot(gp, cc);
  double gamma_dd = (vdot(gp, acc) + vdot(gw, od0) + h) * inv_dc;
  m->p = p; m->vel = vel; m->acc = acc; m->omega = om;
  m->omega_d = vadd(od0, vscale(e3, gamma_dd));
  m->e3 = e3; m->w = w; m->r1 = r1; m->sa = sa; m->ca = ca;
  m->gamma = gamma; m->gamma_d = gamma_d; m->gamma_dd = gamma_dd;
  for (int j = 0; j < 5; ++j) m->gain[j] = gain[j];
}

/* kinematics.leg_kinematics */
static void leg_kinematics(const double *P, const motion_t *m, leg_t *legs) {
  for (int k = 0; k < NUM_LEGS; ++k) {
    leg_t *g = &legs[k];
    vec3 r = rotate(&m->rot, vload(P + P_PLATFORM_JOINTS + 3 * k));
    vec3 d = vsub(vadd(m->p, r), vload(P + P_BASE_JOINTS + 3 * k));
    double length = sqrt(vdot(d, d));
    double inv_l = 1.0 / length;
    vec3 n = vscale(d, inv_l);
    vec3 c = vcross(m->omega, r);
    vec3 up = vadd(m->vel, c);
    vec3 ap = vadd(vadd(m->acc, vcross(m->omega_d, r)), vcross(m->omega, c));
    double ld = vdot(n, up);
    double ldd = vdot(n, ap) + (vdot(up, up) - ld * ld) * inv_l;
    vec3 nd = vscale(vsub(up, vscale(n, ld)), inv_l);
    double two_ld = 2.0 * ld;
    g->r = r; g->n = n; g->length = length; g->length_d = ld; g->length_dd = ldd;
    g->v_p = up; g->a_p = ap; g->n_d = nd;
    g->n_dd = vscale(vsub(vsub(ap, vscale(n, ldd)), vscale(nd, two_ld)), inv_l);
  }
}

/* dynamics._inertial_moment: -(I omegadot + omega x I omega) in body axes (cx, cy, cz). */
static vec3 inertial_moment(vec3 cx, vec3 cy, vec3 cz, const double *inertia, vec3 w,
                            vec3 a) {
  double ixx = inertia[0], iyy = inertia[1], izz = inertia[2];
  double ixy = inertia[3], ixz = inertia[4], iyz = inertia[5];
  vec3 b = v3(vdot(cx, w), vdot(cy, w), vdot(cz, w));
  vec3 c = v3(vdot(cx, a), vdot(cy, a), vdot(cz, a));
  vec3 l = v3(ixx * b.x + ixy * b.y + ixz * b.z, ixy * b.x + iyy * b.y + iyz * b.z,
              ixz * b.x + iyz * b.y + izz * b.z);
  double mx = ixx * c.x + ixy * c.y + ixz * c.z + b.y * l.z - b.z * l.y;
  double my = ixy * c.x + iyy * c.y + iyz * c.z + b.z * l.x - b.x * l.z;
  double mz = ixz * c.x + iyz * c.y + izz * c.z + b.x * l.y - b.y * l.x;
  return v3(-(cx.x * mx + cy.x * my + cz.x * mz), -(cx.y * mx + cy.y * my + cz.y * mz),
            -(cx.z * mx + cy.z * my + cz.z * mz));
}

/* m (g - a): dynamics._body_force */
static inline vec3 body_force(double mass, vec3 g, vec3 acc) {
  return vscale(vsub(g, acc), mass);
}

/* dynamics._ups_leg_force */
static vec3 ups_leg_force(const double *P, const leg_t *leg) {
  vec3 g = vload(P + P_GRAVITY), n = leg->n, h = leg->n_dd;
  double inv_l = 1.0 / leg->length;
  double mc = P[P_UPS_CYL_MASS], lu = P[P_UPS_CYL_COM];
  double ms = P[P_UPS_PIS_MASS], lsc = P[P_UPS_PIS_COM];
  vec3 fc = vscale(vsub(g, vscale(h, lu)), mc);
  vec3 fs = vscale(vadd(vsub(g, leg->a_p), vscale(h, lsc)), ms);
  double wc = lu * inv_l, ws = 1.0 - lsc * inv_l, wi = P[P_UPS_TRANSVERSE] * inv_l;
  vec3 gg = vsub(vadd(vscale(fc, wc), vscale(fs, ws)), vscale(h, wi));
  double sigma = vdot(n, vsub(gg, fs));
  return vsub(gg, vscale(n, sigma));
}

/* dynamics._upu_leg_wrench: force at P_1, moment, and u2. */
static void upu_leg_wrench(const double *P, const motion_t *m, const leg_t *leg,
                           vec3 *force, vec3 *moment, vec3 *u2_out) {
  double length = leg->length, inv_l = 1.0 / length;
  vec3 u = vload(P + P_U1), s = leg->n, v = leg->v_p, a = leg->a_p;
  vec3 pr = vcross(u, s);
  double c = sqrt(vdot(pr, pr));
  double inv_c = 1.0 / c;
  vec3 u2 = vscale(pr, -inv_c);
  double cs = vdot(u, s);
  vec3 wv = vscale(vsub(s, vscale(u, cs)), inv_c);
  vec3 t = vcross(u2, s);
  double th1_d = -vdot(v, u2) * inv_l * inv_c;
  double th2_d = vdot(v, t) * inv_l;
  vec3 o2 = vadd(vscale(u, th1_d), vscale(u2, th2_d));
  vec3 sd = vcross(o2, s);
  vec3 cc = vcross(o2, sd);
  double ldd = leg->length_dd, two_ld = 2.0 * leg->length_d;
  vec3 q = vsub(vscale(vsub(vsub(a, vscale(s, ldd)), vscale(sd, two_ld)), inv_l), cc);
  double th2_dd = vdot(q, t);
  double th12 = th1_d * th2_d;
  double th1_dd = (th12 * cs - vdot(q, u2)) * inv_c;
  vec3 a2 = vadd(vadd(vscale(u, th1_dd), vscale(u2, th2_dd)), vscale(wv, th12));
  vec3 sdd = vadd(vcross(a2, s), cc);
  vec3 w = m->w, ob = m->omega;
  vec3 rr = vsub(ob, o2);
  double th3_d = vdot(rr, u2), th4_d = vdot(rr, w);
  vec3 omega4 = vsub(ob, vscale(w, th4_d));
  vec3 bd = m->omega_d;
  vec3 ow = vcross(ob, w);
  double th3_dd = vdot(vsub(vsub(bd, a2), vscale(ow, th4_d)), u2);
  vec3 alpha4 = vadd(vadd(a2, vscale(u2, th3_dd)), vscale(vcross(o2, u2), th3_d));
  vec3 m23 = inertial_moment(t, u2, s, P + P_UPU_ROD_INERTIA, o2, a2);
  vec3 m4 = inertial_moment(w, u2, vcross(w, u2), P + P_UPU_CROSS_INERTIA, omega4, alpha4);
  vec3 g = vload(P + P_GRAVITY);
  double lu = P[P_UPU_CYL_COM], ls = P[P_UPU_PIS_COM];
  double m2 = P[P_UPU_CYL_MASS], m3 = P[P_UPU_PIS_MASS], mm4 = P[P_UPU_CROSS_MASS];
  vec3 f2 = vscale(vsub(g, vscale(sdd, lu)), m2);
  vec3 f3 = vscale(vadd(vsub(g, a), vscale(sdd, ls)), m3);
  vec3 f4 = vscale(vsub(g, a), mm4);
  double arm = length - ls;
  vec3 lever = vadd(vadd(vscale(f2, lu), vscale(f3, arm)), vscale(f4, length));
  vec3 hh = vadd(vadd(vcross(s, lever), m23), m4);
  double tau1 = vdot(hh, u) - P[P_UPU_BASE_IXX] * th1_dd;
  double tau2 = vdot(hh, u2);
  double tau3 = vdot(m4, u2);
  double tau_l = vdot(s, vadd(f3, f4));
  double k1 = -tau1 * inv_l * inv_c, k2 = (tau2 - tau3) * inv_l;
  *force = vadd(vadd(vscale(u2, k1), vscale(t, k2)), vscale(s, tau_l));
  *moment = vscale(u2, tau3);
  *u2_out = u2;
}

/* dynamics._solve_transposed: f = -J^-T q and the 1-norm condition number of J.
 * Gauss-Jordan with partial pivoting; a zero pivot or a non-finite entry means
 * singular (f = NaN, cond = inf), as LAPACK's getrf in np.linalg.inv. */
static double solve_transposed(double jac[5][5], const double q[5], double f[5]) {
  double a[5][5], inv[5][5];
  int finite = 1;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) {
      a[i][j] = jac[i][j];
      inv[i][j] = i == j ? 1.0 : 0.0;
      finite &= isfinite(jac[i][j]) != 0;
    }
  int singular = !finite;
  for (int col = 0; col < 5 && !singular; ++col) {
    int piv = col;
    for (int i = col + 1; i < 5; ++i)
      if (fabs(a[i][col]) > fabs(a[piv][col])) piv = i;
    if (a[piv][col] == 0.0) { singular = 1; break; }
    if (piv != col)
      for (int j = 0; j < 5; ++j) {
        double t = a[col][j]; a[col][j] = a[piv][j]; a[piv][j] = t;
        t = inv[col][j]; inv[col][j] = inv[piv][j]; inv[piv][j] = t;
      }
    double d = 1.0 / a[col][col];
    for (int j = 0; j < 5; ++j) { a[col][j] *= d; inv[col][j] *= d; }
    for (int i = 0; i < 5; ++i) {
      if (i == col) continue;
      double e = a[i][col];
      if (e == 0.0) continue;
      for (int j = 0; j < 5; ++j) { a[i][j] -= e * a[col][j]; inv[i][j] -= e * inv[col][j]; }
    }
  }
  if (singular) {
    for (int k = 0; k < 5; ++k) f[k] = NAN;
    return INFINITY;
  }
  double n_j = 0.0, n_inv = 0.0;
  for (int k = 0; k < 5; ++k) {
    double s = 0.0, sj = 0.0, si = 0.0;
    for (int j = 0; j < 5; ++j) {
      s += q[j] * inv[j][k];
      sj += fabs(jac[j][k]);
      si += fabs(inv[j][k]);
    }
    f[k] = -s;
    if (sj > n_j) n_j = sj;
    if (si > n_inv) n_inv = si;
  }
  double cond = n_j * n_inv;
  return isfinite(cond) ? cond : INFINITY;
}

/* True when every output the ``finite`` flag covers (f .. stroke_margin, gamma_dd) is. */
static int outputs_finite(const double *out) {
  int all_finite = isfinite(out[O_GAMMA_DD]) != 0;
  for (int i = 0; i < O_TAU_C; ++i) all_finite &= isfinite(out[i]) != 0;
  return all_finite;
}

/* dynamics._solve: one sample in (IN_COUNT doubles), OUT_COUNT doubles out. */
static void solve_sample(const double *P, const double *in, double *out) {
  motion_t m;
  leg_t legs[NUM_LEGS];
  platform_motion(P, in, in + 5, in + 10, &m);
  leg_kinematics(P, &m, legs);
  vec3 g = vload(P + P_GRAVITY);
  vec3 rc = rotate(&m.rot, vload(P + P_PLATFORM_COM));
  vec3 a_c = vadd(vadd(m.acc, vcross(m.omega_d, rc)), vcross(m.omega, vcross(m.omega, rc)));
  vec3 f_plat = body_force(P[P_PLATFORM_MASS], g, a_c);
  vec3 f_flange = body_force(P[P_FLANGE_MASS], g, legs[0].a_p);
  vec3 force = vload(in + 15), moment = vload(in + 18), f_ext, m_ext;
  if (in[21] != 0.0) {  /* dynamics._external_wrench */
    f_ext = rotate(&m.rot, force);
    m_ext = rotate(&m.rot, moment);
  } else {
    f_ext = force;
    m_ext = vsub(moment, vcross(m.p, force));
  }
  vec3 bx = v3(m.rot.r0.x, m.rot.r1.x, m.rot.r2.x);
  vec3 by = v3(m.rot.r0.y, m.rot.r1.y, m.rot.r2.y);
  vec3 bz = v3(m.rot.r0.z, m.rot.r1.z, m.rot.r2.z);
  vec3 m_inert = inertial_moment(bx, by, bz, P + P_PLATFORM_INERTIA, m.omega, m.omega_d);
  vec3 wf = vadd(vadd(f_plat, f_flange), f_ext);
  vec3 wm = vadd(vadd(vadd(vcross(rc, f_plat), vcross(legs[0].r, f_flange)), m_inert),
                 m_ext);
  vec3 leg_forces[NUM_LEGS], upu_moment, u2;
  upu_leg_wrench(P, &m, &legs[0], &leg_forces[0], &upu_moment, &u2);
  for (int k = 1; k < NUM_LEGS; ++k) leg_forces[k] = ups_leg_force(P, &legs[k]);
  vec3 tf = wf, tm = vadd(wm, upu_moment);
  for (int k = 0; k < NUM_LEGS; ++k) {
    tf = vadd(tf, leg_forces[k]);
    tm = vadd(tm, vcross(legs[k].r, leg_forces[k]));
  }
  /* Q = T^T W; J_x (kinematics.actuation_jacobian) */
  double e2y = m.ca, e2z = m.sa;
  const double *gn = m.gain;
  double m3 = vdot(tm, m.e3);
  double q[5] = {tf.x + gn[0] * m3, tf.y + gn[1] * m3, tf.z + gn[2] * m3,
                 tm.x + gn[3] * m3, tm.y * e2y + tm.z * e2z + gn[4] * m3};
  double jac[5][5];
  for (int k = 0; k < NUM_LEGS; ++k) {
    vec3 n = legs[k].n, mk = vcross(legs[k].r, n);
    double mk3 = vdot(mk, m.e3);
    jac[k][0] = n.x + gn[0] * mk3;
    jac[k][1] = n.y + gn[1] * mk3;
    jac[k][2] = n.z + gn[2] * mk3;
    jac[k][3] = mk.x + gn[3] * mk3;
    jac[k][4] = mk.y * e2y + mk.z * e2z + gn[4] * mk3;
  }
  double f_rigid[5];
  double cond = solve_transposed(jac, q, f_rigid);
  /* Platform equilibrium about P_1 gives M_1 (docs/model.md §6). */
  vec3 r1 = legs[0].r;
  vec3 m1 = vsub(vcross(r1, wf), wm);
  for (int k = 1; k < NUM_LEGS; ++k) {
    vec3 fk = vadd(leg_forces[k], vscale(legs[k].n, f_rigid[k]));
    m1 = vsub(m1, vcross(vsub(legs[k].r, r1), fk));
  }
  vec3 n_c = vcross(m.w, u2);
  n_c = vscale(n_c, 1.0 / sqrt(vdot(n_c, n_c)));
  double tau_c = vdot(m1, n_c);
  for (int k = 0; k < NUM_LEGS; ++k) {
    const leg_t *leg = &legs[k];
    double fk = f_rigid[k];
    if (P[P_HAS_DRIVE] != 0.0)
      fk = fk + P[P_VISCOUS + k] * leg->length_d + P[P_REFLECTED + k] * leg->length_dd
           + P[P_COULOMB + k] * tanh(leg->length_d / P[P_COULOMB_VEL]);
    out[O_F + k] = fk;
    out[O_F_RIGID + k] = f_rigid[k];
    out[O_L + k] = leg->length;
    out[O_LD + k] = leg->length_d;
    out[O_LDD + k] = leg->length_dd;
    out[O_MARGIN + k] = py_min(leg->length - P[P_STROKE_MIN + k],
                               P[P_STROKE_MAX + k] - leg->length);
  }
  vstore(out + O_TAU_C_VEC, vscale(n_c, tau_c));
  vstore(out + O_UPU_MOMENT, m1);
  out[O_TAU_C] = tau_c;
  out[O_GAMMA] = m.gamma;
  out[O_GAMMA_D] = m.gamma_d;
  out[O_GAMMA_DD] = m.gamma_dd;
  out[O_COND] = cond;
  double cu = vdot(vload(P + P_U1), legs[0].n);  /* kinematics.upu_gimbal_ok */
  out[O_SOLVABLE] = (m.ok && 1.0 - cu * cu > UPU_GIMBAL_TOL) ? 1.0 : 0.0;
  out[O_FINITE] = outputs_finite(out) ? 1.0 : 0.0;
}

/* kinematics.task_from_platform: a commanded platform motion (p, quaternion x y z w, pdot,
 * omega, pddot, omegadot: MOTION_COUNT doubles) onto x, xd, xdd, gamma_cmd, gamma_d_cmd. */
static void project_sample(const double *in, double *out) {
  double qx = in[3], qy = in[4], qz = in[5], qw = in[6];
  double r02 = 2.0 * (qx * qz + qy * qw);
  double r12 = 2.0 * (qy * qz - qx * qw);
  double r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
  double r01 = 2.0 * (qx * qy - qz * qw);
  double r00 = 1.0 - 2.0 * (qy * qy + qz * qz);
  double alpha = atan2(-r12, r22);
  double lo = r02 > -1.0 ? r02 : -1.0;  /* min(1, max(-1, r02)) as Python */
  double beta = asin(lo < 1.0 ? lo : 1.0);
  double gamma = atan2(-r01, r00);
  double sa = sin(alpha), ca = cos(alpha), sb = sin(beta), cb = cos(beta);
  double wx = in[10], wy = in[11], wz = in[12];
  double gd = (ca * wz - sa * wy) / cb;
  double ad = wx - gd * sb, bd = ca * wy + sa * wz;
  double o1y = bd * ca, o1z = bd * sa;
  double e3x = sb, e3y = -sa * cb, e3z = ca * cb;
  double adb = ad * bd;
  double dx = in[16], dy = in[17], dz = in[18];
  double ux = dx - gd * (o1y * e3z - o1z * e3y);
  double uy = dy + adb * sa - gd * (o1z * e3x - ad * e3z);
  double uz = dz - adb * ca - gd * (ad * e3y - o1y * e3x);
  double gdd_cb = ca * uz - sa * uy;
  double x[17] = {in[0], in[1], in[2], alpha, beta, in[7], in[8], in[9], ad, bd,
                  in[13], in[14], in[15], ux - gdd_cb / cb * sb, ca * uy + sa * uz,
                  gamma, gd};
  for (int i = 0; i < TASK_COUNT; ++i) out[i] = x[i];
}

/* dynamics.Status flags */
enum { S_INVALID_INPUT = 1, S_CONSTRAINT_UNSOLVABLE = 2, S_STROKE_LIMIT = 4, S_SINGULAR = 8,
       S_NON_FINITE_OUTPUT = 16 };

/* dynamics._status of one result row (the smallest margin is NaN if any margin is). */
static int status_code(const double *P, const double *out) {
  if (out[O_SOLVABLE] == 0.0) return S_CONSTRAINT_UNSOLVABLE;
  double worst = out[O_MARGIN];
  for (int k = 1; k < NUM_LEGS; ++k) {
    double m = out[O_MARGIN + k];
    if (isnan(m) || m < worst) worst = m;
    if (isnan(worst)) break;
  }
  return (worst < 0.0 ? S_STROKE_LIMIT : 0) | (out[O_COND] > P[P_MAX_COND] ? S_SINGULAR : 0)
         | (out[O_FINITE] != 0.0 ? 0 : S_NON_FINITE_OUTPUT);
}

/* One sample with its status; a non-finite input gives NaN outputs and INVALID_INPUT
 * (as dynamics.inverse_dynamics_batch's stand-in and masking). */
static void solve_checked(const double *P, const double *in, double *out) {
  int finite = 1;
  for (int i = 0; i < IN_COUNT - 1; ++i) finite &= isfinite(in[i]) != 0;
  if (!finite) {
    for (int k = 0; k < O_COUNT; ++k) out[k] = NAN;
    out[O_SOLVABLE] = out[O_FINITE] = 0.0;
    out[O_STATUS] = S_INVALID_INPUT;
    return;
  }
  solve_sample(P, in, out);
  out[O_STATUS] = status_code(P, out);
}

/* Release the GIL for batches above this size: the loop touches no Python object. */
#define GIL_RELEASE_SAMPLES 64

static int get_params(Py_buffer *buf) {
  if (buf->len != (Py_ssize_t)(P_COUNT * sizeof(double))) {
    PyErr_Format(PyExc_ValueError, "model parameters: need %d doubles, got %zd bytes",
                 P_COUNT, buf->len);
    return -1;
  }
  return 0;
}

/* Return the number of rows of ``in`` (in_width doubles each) after checking that
 * ``out`` holds out_width doubles per row; -1 with a ValueError otherwise. */
static Py_ssize_t row_count(const Py_buffer *in, int in_width, const Py_buffer *out,
                            int out_width, const char *name, const char *rows) {
  Py_ssize_t row_in = in_width * (Py_ssize_t)sizeof(double);
  if (in->len % row_in != 0) {
    PyErr_Format(PyExc_ValueError, "%s: need a multiple of %d doubles, got %zd bytes", name,
                 in_width, in->len);
    return -1;
  }
  Py_ssize_t n = in->len / row_in;
  if (out->len != n * out_width * (Py_ssize_t)sizeof(double)) {
    PyErr_Format(PyExc_ValueError, "out: need %zd doubles for %zd %s, got %zd bytes",
                 n * out_width, n, rows, out->len);
    return -1;
  }
  return n;
}

static PyObject *kernel_solve(PyObject *self, PyObject *args) {
  Py_buffer params, inputs, out;
  (void)self;
  if (!PyArg_ParseTuple(args, "y*y*w*", &params, &inputs, &out)) return NULL;
  PyObject *result = NULL;
  if (get_params(&params) < 0) goto done;
  Py_ssize_t n = row_count(&inputs, IN_COUNT, &out, O_COUNT, "inputs", "samples");
  if (n < 0) goto done;
  const double *P = (const double *)params.buf, *in = (const double *)inputs.buf;
  double *o = (double *)out.buf;
  if (n > GIL_RELEASE_SAMPLES) {
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; ++i) solve_checked(P, in + i * IN_COUNT, o + i * O_COUNT);
    Py_END_ALLOW_THREADS
  } else {
    for (Py_ssize_t i = 0; i < n; ++i) solve_checked(P, in + i * IN_COUNT, o + i * O_COUNT);
  }
  Py_INCREF(Py_None);
  result = Py_None;
done:
  PyBuffer_Release(&params);
  PyBuffer_Release(&inputs);
  PyBuffer_Release(&out);
  return result;
}

static PyObject *kernel_project(PyObject *self, PyObject *args) {
  Py_buffer inputs, out;
  (void)self;
  if (!PyArg_ParseTuple(args, "y*w*", &inputs, &out)) return NULL;
  PyObject *result = NULL;
  Py_ssize_t n = row_count(&inputs, MOTION_COUNT, &out, TASK_COUNT, "motions", "motions");
  if (n < 0) goto done;
  const double *in = (const double *)inputs.buf;
  double *o = (double *)out.buf;
  for (Py_ssize_t i = 0; i < n; ++i) project_sample(in + i * MOTION_COUNT, o + i * TASK_COUNT);
  Py_INCREF(Py_None);
  result = Py_None;
done:
  PyBuffer_Release(&inputs);
  PyBuffer_Release(&out);
  return result;
}

/* The load part of an input row: force (3), moment (3), platform-frame flag. */
#define LOAD_COUNT (IN_COUNT - 15)

/* Project and solve N commanded motions: kinematics.task_rows_from_platform followed by
 * dynamics.solve_rows on the task rows with the loads, in one call (the node's hot path:
 * pipeline.compute). */
static PyObject *kernel_solve_motions(PyObject *self, PyObject *args) {
  Py_buffer params, motions, loads, task, out;
  (void)self;
  if (!PyArg_ParseTuple(args, "y*y*y*w*w*", &params, &motions, &loads, &task, &out))
    return NULL;
  PyObject *result = NULL;
  if (get_params(&params) < 0) goto done;
  Py_ssize_t n = row_count(&motions, MOTION_COUNT, &task, TASK_COUNT, "motions", "motions");
  if (n < 0) goto done;
  if (row_count(&loads, LOAD_COUNT, &out, O_COUNT, "loads", "samples") != n) {
    if (!PyErr_Occurred())
      PyErr_Format(PyExc_ValueError, "loads: need %zd rows of %d doubles", n, LOAD_COUNT);
    goto done;
  }
  const double *P = (const double *)params.buf, *m = (const double *)motions.buf;
  const double *w = (const double *)loads.buf;
  double *t = (double *)task.buf, *o = (double *)out.buf;
  double in[IN_COUNT];
  for (Py_ssize_t i = 0; i < n; ++i) {
    double *ti = t + i * TASK_COUNT;
    project_sample(m + i * MOTION_COUNT, ti);
    for (int k = 0; k < 15; ++k) in[k] = ti[k];
    for (int k = 0; k < LOAD_COUNT; ++k) in[15 + k] = w[i * LOAD_COUNT + k];
    solve_checked(P, in, o + i * O_COUNT);
  }
  Py_INCREF(Py_None);
  result = Py_None;
done:
  PyBuffer_Release(&params);
  PyBuffer_Release(&motions);
  PyBuffer_Release(&loads);
  PyBuffer_Release(&task);
  PyBuffer_Release(&out);
  return result;
}

/* The C interface for the lane (kernel_api.h). */
static const pm5dyn_kernel_api KERNEL_API = {
  PM5DYN_KERNEL_API_VERSION, P_COUNT, IN_COUNT, O_COUNT, MOTION_COUNT, TASK_COUNT,
  project_sample, solve_checked
};

static PyMethodDef kernel_methods[] = {
  {"solve", kernel_solve, METH_VARARGS,
   "solve(parameters, inputs, out)\n--\n\n"
   "Inverse dynamics of N samples: parameters holds PARAMETER_COUNT doubles, inputs\n"
   "N * INPUT_COUNT doubles (C order), out N * OUTPUT_COUNT writable doubles."},
  {"project", kernel_project, METH_VARARGS,
   "project(motions, out)\n--\n\n"
   "Project N commanded platform motions (N * MOTION_COUNT doubles: p, quaternion,\n"
   "pdot, omega, pddot, omegadot) onto task coordinates (N * TASK_COUNT doubles: x, xd,\n"
   "xdd, gamma_cmd, gamma_d_cmd), as kinematics.task_from_platform."},
  {"solve_motions", kernel_solve_motions, METH_VARARGS,
   "solve_motions(parameters, motions, loads, task, out)\n--\n\n"
   "project() then solve() of N motions: loads holds N * (INPUT_COUNT - 15) doubles\n"
   "(force, moment, platform-frame flag), task N * TASK_COUNT and out N * OUTPUT_COUNT\n"
   "writable doubles."},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef kernel_module = {
  PyModuleDef_HEAD_INIT, "_kernel",
  "Compiled inverse dynamics of the 4-UPS-UPU machine (see pm5dyn_ros.core.kernel).",
  -1, kernel_methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__kernel(void) {
  double s1 = sin(1.0 * (PI / 180.0));
  UPU_GIMBAL_TOL = s1 * s1;
  PyObject *mod = PyModule_Create(&kernel_module);
  if (mod == NULL) return NULL;
  if (PyModule_AddIntConstant(mod, "PARAMETER_COUNT", P_COUNT) < 0
      || PyModule_AddIntConstant(mod, "INPUT_COUNT", IN_COUNT) < 0
      || PyModule_AddIntConstant(mod, "OUTPUT_COUNT", O_COUNT) < 0
      || PyModule_AddIntConstant(mod, "MOTION_COUNT", MOTION_COUNT) < 0
      || PyModule_AddIntConstant(mod, "TASK_COUNT", TASK_COUNT) < 0
      || PyModule_AddObject(mod, "_C_API", PyCapsule_New((void *)&KERNEL_API,
                                                         PM5DYN_KERNEL_API_NAME, NULL)) < 0) {
    Py_DECREF(mod);
    return NULL;
  }
  return mod;
}
