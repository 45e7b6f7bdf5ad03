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
 * The node's fast lane: the common case of an input message, bytes to bytes in C.
 *
 * pm5dyn_ros/pipeline/lane.py builds a ``Lane`` and says what it accepts; the Python
 * path (codec.cdr, pipeline.rules, pipeline.compute, codec.encode_outputs) stays the
 * definition. A Lane only ever answers for a message on which every rule passes: a
 * little-endian desired_trajectory in the base frame that names the platform joint,
 * every point with an entry for it, finite numbers, quaternions within the
 * tolerance, time_from_start increasing, and results with no Status flag, no Euler
 * singularity and no yaw disagreement. For anything else it returns None and
 * changes nothing, and the caller runs the Python path on the same bytes, which
 * gives the named rejection or warning. test/test_lane.py checks that both paths
 * give the same bytes and counters, message for message.
 *
 * The physics comes from the kernel (core/_kernel.c) through its capsule; the
 * output layouts (template bytes and the offsets of the numbers) and every
 * tolerance come from Python, so nothing here restates a layout or a constant.
 * Plain C99 and the CPython buffer protocol: no numpy headers.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "../core/kernel_api.h"

#define PI 3.141592653589793
#define TWO_PI 6.283185307179586
#define NS_PER_S 1000000000LL
#define MAX_SLOTS 8

/* One output message (or a header, or one trajectory point): its constant bytes and
 * where the stamp, the time_from_start and the result numbers go. */
typedef struct {
  char *bytes;
  Py_ssize_t size, stamp_off, tfs_off;
  int nslots;
  Py_ssize_t slot_off[MAX_SLOTS];
  int slot_col[MAX_SLOTS], slot_count[MAX_SLOTS];
} piece_t;

/* The pieces, in the order lane.py passes them. */
enum { FORCES, JOINT_STATE, VECTOR, SCALAR, JT_HEAD, JT_FIRST, JT_NEXT, CT_HEAD,
       CT_FIRST, CT_NEXT, PIECE_COUNT };
/* Result and task columns, in the order lane.py passes them. */
enum { C_STATUS, C_GAMMA, C_GAMMA_D, C_MARGIN, C_COND, T_BETA, T_GAMMA, T_GAMMA_D,
       COLUMN_COUNT };

typedef struct {
  PyObject_HEAD
  const pm5dyn_kernel_api *api;
  double *params;
  char *base, *joint;
  Py_ssize_t base_len, joint_len;
  double quat_tol, zero_norm, beta_limit, yaw_tol, yaw_rate_tol;
  int col[COLUMN_COUNT];
  piece_t piece[PIECE_COUNT];
  /* the decoded message: stamp, points (motion rows, time_from_start), results */
  int64_t stamp;
  Py_ssize_t n, cap;
  double *motion, *task, *rows;
  int64_t *tfs;
  /* what the lane answered: messages decoded and checked, messages computed and encoded */
  long long decoded, answered;
  /* the results of the message last answered (Lane.results): how many rows (0: none),
   * whether they are the decoded points (at stamp + tfs) or a sample at result_stamp */
  Py_ssize_t result_n;
  int result_points;
  int64_t result_stamp;
} Lane;

static void lane_free_buffers(Lane *self) {
  PyMem_Free(self->motion);
  PyMem_Free(self->task);
  PyMem_Free(self->rows);
  PyMem_Free(self->tfs);
  self->motion = self->task = self->rows = NULL;
  self->tfs = NULL;
  self->cap = 0;
}

static void lane_dealloc(Lane *self) {
  lane_free_buffers(self);
  PyMem_Free(self->params);
  PyMem_Free(self->base);
  PyMem_Free(self->joint);
  for (int i = 0; i < PIECE_COUNT; ++i) PyMem_Free(self->piece[i].bytes);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static char *copy_bytes(PyObject *obj, Py_ssize_t *size, const char *what) {
  if (!PyBytes_Check(obj)) {
    PyErr_Format(PyExc_TypeError, "%s: expected bytes", what);
    return NULL;
  }
  *size = PyBytes_GET_SIZE(obj);
  char *out = PyMem_Malloc(*size > 0 ? (size_t)*size : 1);
  if (out == NULL) {
    PyErr_NoMemory();
    return NULL;
  }
  memcpy(out, PyBytes_AS_STRING(obj), (size_t)*size);
  return out;
}

/* (bytes, stamp offset, tfs offset, ((offset, column, count), ...)); offsets -1: none. */
static int parse_piece(Lane *self, PyObject *spec, piece_t *p) {
  PyObject *raw, *slots;
  if (!PyArg_ParseTuple(spec, "OnnO!", &raw, &p->stamp_off, &p->tfs_off, &PyTuple_Type,
                        &slots))
    return -1;
  p->bytes = copy_bytes(raw, &p->size, "piece");
  if (p->bytes == NULL) return -1;
  Py_ssize_t n = PyTuple_GET_SIZE(slots);
  if (n > MAX_SLOTS) {
    PyErr_SetString(PyExc_ValueError, "piece: too many slots");
    return -1;
  }
  p->nslots = (int)n;
  for (Py_ssize_t i = 0; i < n; ++i) {
    if (!PyArg_ParseTuple(PyTuple_GET_ITEM(slots, i), "nii", &p->slot_off[i],
                          &p->slot_col[i], &p->slot_count[i]))
      return -1;
    if (p->slot_off[i] < 0 || p->slot_off[i] + 8 * (Py_ssize_t)p->slot_count[i] > p->size
        || p->slot_col[i] < 0 || p->slot_col[i] + p->slot_count[i] > self->api->output_width) {
      PyErr_SetString(PyExc_ValueError, "piece: a slot outside the bytes or the result row");
      return -1;
    }
  }
  if (p->stamp_off + 8 > p->size || p->tfs_off + 8 > p->size) {
    PyErr_SetString(PyExc_ValueError, "piece: a stamp outside the bytes");
    return -1;
  }
  return 0;
}

static int lane_init(Lane *self, PyObject *args, PyObject *kwds) {
  PyObject *capsule, *params, *base, *joint, *pieces;
  (void)kwds;
  if (!PyArg_ParseTuple(args, "OO!O!O!(ddddd)(iiiiiiii)O!", &capsule, &PyBytes_Type, &params,
                        &PyBytes_Type, &base, &PyBytes_Type, &joint, &self->quat_tol,
                        &self->zero_norm, &self->beta_limit, &self->yaw_tol,
                        &self->yaw_rate_tol, &self->col[0], &self->col[1], &self->col[2],
                        &self->col[3], &self->col[4], &self->col[5], &self->col[6],
                        &self->col[7], &PyTuple_Type, &pieces))
    return -1;
  if (self->params != NULL) {
    PyErr_SetString(PyExc_RuntimeError, "Lane is initialised once");
    return -1;
  }
  self->api = PyCapsule_GetPointer(capsule, PM5DYN_KERNEL_API_NAME);
  if (self->api == NULL) return -1;
  if (self->api->version != PM5DYN_KERNEL_API_VERSION) {
    PyErr_Format(PyExc_ImportError, "kernel API version %d, the lane needs %d",
                 self->api->version, PM5DYN_KERNEL_API_VERSION);
    return -1;
  }
  Py_ssize_t size;
  self->params = (double *)copy_bytes(params, &size, "parameters");
  if (self->params == NULL) return -1;
  if (size != (Py_ssize_t)(self->api->parameter_count * sizeof(double))) {
    PyErr_Format(PyExc_ValueError, "parameters: need %d doubles", self->api->parameter_count);
    return -1;
  }
  if ((self->base = copy_bytes(base, &self->base_len, "base_frame")) == NULL) return -1;
  if ((self->joint = copy_bytes(joint, &self->joint_len, "platform_joint")) == NULL) return -1;
  for (int i = 0; i < COLUMN_COUNT; ++i) {
    int width = i < T_BETA ? self->api->output_width : self->api->task_width;
    int span = i == C_MARGIN ? 5 : 1;
    if (self->col[i] < 0 || self->col[i] + span > width) {
      PyErr_SetString(PyExc_ValueError, "columns: outside the result or task row");
      return -1;
    }
  }
  if (PyTuple_GET_SIZE(pieces) != PIECE_COUNT) {
    PyErr_Format(PyExc_ValueError, "pieces: need %d", PIECE_COUNT);
    return -1;
  }
  for (int i = 0; i < PIECE_COUNT; ++i)
    if (parse_piece(self, PyTuple_GET_ITEM(pieces, i), &self->piece[i]) < 0) return -1;
  return 0;
}

/* ------------------------------------------------------------------ decoding */

static inline uint32_t rd_u32(const unsigned char *d) {
  uint32_t v;
  memcpy(&v, d, 4);
  return v;
}

static inline int32_t rd_i32(const unsigned char *d) {
  int32_t v;
  memcpy(&v, d, 4);
  return v;
}

/* Align an absolute offset to n bytes relative to byte 4 (the CDR origin). */
static inline Py_ssize_t align(Py_ssize_t pos, Py_ssize_t n) {
  return pos + ((4 - pos) & (n - 1));
}

static int reserve(Lane *self, Py_ssize_t n) {
  if (n <= self->cap) return 0;
  Py_ssize_t cap = n < 16 ? 16 : n;
  lane_free_buffers(self);
  self->motion = PyMem_Malloc((size_t)cap * (size_t)self->api->motion_width * sizeof(double));
  self->task = PyMem_Malloc((size_t)cap * (size_t)self->api->task_width * sizeof(double));
  self->rows = PyMem_Malloc((size_t)cap * (size_t)self->api->output_width * sizeof(double));
  self->tfs = PyMem_Malloc((size_t)cap * sizeof(int64_t));
  if (!self->motion || !self->task || !self->rows || !self->tfs) {
    lane_free_buffers(self);
    PyErr_NoMemory();
    return -1;
  }
  self->cap = cap;
  return 0;
}

/* A string at *pos: 1 and *pos past it if it is there, NUL-terminated and (when
 * ascii) plain ASCII; ``text``/``len`` give its bytes without the NUL. */
static int read_string(const unsigned char *d, Py_ssize_t size, Py_ssize_t *pos,
                       const unsigned char **text, Py_ssize_t *len) {
  Py_ssize_t at = align(*pos, 4);
  if (at + 4 > size) return 0;
  uint32_t n = rd_u32(d + at);
  at += 4;
  if (n == 0 || (Py_ssize_t)n > size - at || d[at + n - 1] != 0) return 0;
  *text = d + at;
  *len = (Py_ssize_t)n - 1;
  *pos = at + n;
  return 1;
}

static int ascii(const unsigned char *text, Py_ssize_t len) {
  for (Py_ssize_t i = 0; i < len; ++i)
    if (text[i] & 0x80) return 0;
  return 1;
}

/* Read a sequence of `count` elements of `width` doubles; copy element `pick` (if it
 * exists) to out. 0 when the bytes end first or the element is missing. */
static int read_sequence(const unsigned char *d, Py_ssize_t size, Py_ssize_t *pos,
                         int width, Py_ssize_t pick, double *out) {
  Py_ssize_t at = align(*pos, 4);
  if (at + 4 > size) return 0;
  uint32_t count = rd_u32(d + at);
  at += 4;
  if ((Py_ssize_t)count <= pick) return 0;
  at = align(at, 8);
  Py_ssize_t bytes = (Py_ssize_t)count * width * 8;
  if (bytes > size - at) return 0;
  memcpy(out, d + at + pick * width * 8, (size_t)width * 8);
  *pos = at + bytes;
  return 1;
}

/* The quaternion rule (rules.normalized_quaternion) and finiteness of a motion row:
 * 1, with the quaternion normalised, if it passes. */
static int checked_motion(const Lane *self, double *m, int width) {
  for (int k = 0; k < width; ++k)
    if (!isfinite(m[k])) return 0;
  double qx = m[3], qy = m[4], qz = m[5], qw = m[6];
  double norm = sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
  if (!(norm >= self->zero_norm) || !(fabs(norm - 1.0) <= self->quat_tol)) return 0;
  m[3] = qx / norm;
  m[4] = qy / norm;
  m[5] = qz / norm;
  m[6] = qw / norm;
  return 1;
}

/* Decode a desired_trajectory (trajectory_msgs/MultiDOFJointTrajectory, CDR_LE) into
 * the lane's rows: 1 if every input rule passes, 0 otherwise (-1: out of memory). */
static int decode_trajectory(Lane *self, const unsigned char *d, Py_ssize_t size) {
  if (size < 16 || d[0] != 0 || d[1] != 1) return 0;
  self->stamp = (int64_t)rd_i32(d + 4) * NS_PER_S + (int64_t)rd_u32(d + 8);
  Py_ssize_t pos = 12;
  const unsigned char *text;
  Py_ssize_t len;
  if (!read_string(d, size, &pos, &text, &len)) return 0;
  if (len != self->base_len || memcmp(text, self->base, (size_t)len) != 0) return 0;
  pos = align(pos, 4);
  if (pos + 4 > size) return 0;
  uint32_t names = rd_u32(d + pos);
  pos += 4;
  Py_ssize_t joint = -1;
  for (uint32_t i = 0; i < names; ++i) {
    if (!read_string(d, size, &pos, &text, &len)) return 0;
    if (joint < 0 && len == self->joint_len && memcmp(text, self->joint, (size_t)len) == 0)
      joint = (Py_ssize_t)i;
    else if (!ascii(text, len))
      return 0;  /* rare: let the Python decoder judge the UTF-8 */
  }
  if (joint < 0) return 0;
  pos = align(pos, 4);
  if (pos + 4 > size) return 0;
  uint32_t points = rd_u32(d + pos);
  pos += 4;
  if (points == 0 || (Py_ssize_t)points > (size - pos) / 20) return 0;
  if (reserve(self, (Py_ssize_t)points) < 0) return -1;
  const int width = self->api->motion_width;
  for (uint32_t k = 0; k < points; ++k) {
    double *m = self->motion + (Py_ssize_t)k * width;
    if (!read_sequence(d, size, &pos, 7, joint, m)
        || !read_sequence(d, size, &pos, 6, joint, m + 7)
        || !read_sequence(d, size, &pos, 6, joint, m + 13))
      return 0;
    pos = align(pos, 4);
    if (pos + 8 > size) return 0;
    int64_t tfs = (int64_t)rd_i32(d + pos) * NS_PER_S + (int64_t)rd_u32(d + pos + 4);
    pos += 8;
    if ((k > 0 && tfs <= self->tfs[k - 1]) || !checked_motion(self, m, width)) return 0;
    self->tfs[k] = tfs;
  }
  self->n = (Py_ssize_t)points;
  return 1;
}

/* ------------------------------------------------------------------ computing */

/* Project and solve row k under the load; 1 if no sample rule objects (compute.judge:
 * the Euler singularity, the Status flags, the yaw rule). */
static int solve_row(Lane *self, Py_ssize_t k, const double *load) {
  const pm5dyn_kernel_api *api = self->api;
  double *task = self->task + k * api->task_width;
  double *row = self->rows + k * api->output_width;
  double in[64];
  api->project(self->motion + k * api->motion_width, task);
  for (int i = 0; i < 15; ++i) in[i] = task[i];
  for (int i = 0; i < api->input_width - 15; ++i) in[15 + i] = load[i];
  api->solve(self->params, in, row);
  double beta = task[self->col[T_BETA]];
  if (!(fabs(beta) <= self->beta_limit) || row[self->col[C_STATUS]] != 0.0) return 0;
  double dyaw = pm5dyn_py_mod(task[self->col[T_GAMMA]] - row[self->col[C_GAMMA]] + PI, TWO_PI) - PI;
  double drate = task[self->col[T_GAMMA_D]] - row[self->col[C_GAMMA_D]];
  return !(fabs(dyaw) > self->yaw_tol || fabs(drate) > self->yaw_rate_tol);
}

/* ------------------------------------------------------------------ encoding */

/* Write a Time/Duration of ns at out: 0 if its seconds do not fit an int32. */
static int put_time(char *out, int64_t ns) {
  int64_t sec = ns / NS_PER_S, nanosec = ns % NS_PER_S;
  if (nanosec < 0) {
    nanosec += NS_PER_S;
    sec -= 1;
  }
  if (sec < INT32_MIN || sec > INT32_MAX) return 0;
  int32_t s = (int32_t)sec;
  uint32_t n = (uint32_t)nanosec;
  memcpy(out, &s, 4);
  memcpy(out + 4, &n, 4);
  return 1;
}

/* Copy a piece to out and fill its numbers from row; 0 if a time does not fit. */
static int put_piece(const piece_t *p, char *out, const double *row, int64_t stamp,
                     int64_t tfs) {
  memcpy(out, p->bytes, (size_t)p->size);
  for (int i = 0; i < p->nslots; ++i)
    memcpy(out + p->slot_off[i], row + p->slot_col[i], (size_t)p->slot_count[i] * 8);
  if (p->stamp_off >= 0 && !put_time(out + p->stamp_off, stamp)) return 0;
  if (p->tfs_off >= 0 && !put_time(out + p->tfs_off, tfs)) return 0;
  return 1;
}

/* A trajectory of the lane's n points from its head, first and next pieces; Py_None
 * (a new reference) if a time does not fit, NULL on error. */
static PyObject *put_trajectory(Lane *self, int head) {
  const piece_t *h = &self->piece[head], *first = &self->piece[head + 1],
                *next = &self->piece[head + 2];
  Py_ssize_t n = self->n;
  PyObject *out = PyBytes_FromStringAndSize(NULL, h->size + first->size + (n - 1) * next->size);
  if (out == NULL) return NULL;
  char *buf = PyBytes_AS_STRING(out);
  const int width = self->api->output_width;
  int ok = put_piece(h, buf, self->rows, self->stamp, 0);
  uint32_t count = (uint32_t)n;
  memcpy(buf + h->size - 4, &count, 4);  /* the point count ends the head */
  buf += h->size;
  for (Py_ssize_t k = 0; ok && k < n; ++k) {
    const piece_t *p = k ? next : first;
    ok = put_piece(p, buf, self->rows + k * width, 0, self->tfs[k]);
    buf += p->size;
  }
  if (!ok) {
    Py_DECREF(out);
    Py_RETURN_NONE;
  }
  return out;
}

static PyObject *put_message(Lane *self, int which, const double *row, int64_t stamp,
                             int64_t tfs, int *ok) {
  const piece_t *p = &self->piece[which];
  PyObject *out = PyBytes_FromStringAndSize(NULL, p->size);
  if (out != NULL && !put_piece(p, PyBytes_AS_STRING(out), row, stamp, tfs)) *ok = 0;
  return out;
}

/* (margins, cond) of a result row, for Counters.note_geometry. */
static PyObject *geometry(const Lane *self, const double *row) {
  const double *m = row + self->col[C_MARGIN];
  return Py_BuildValue("(ddddd)d", m[0], m[1], m[2], m[3], m[4], row[self->col[C_COND]]);
}

/* ------------------------------------------------------------------ methods */

static PyObject *lane_decode(Lane *self, PyObject *arg) {
  Py_buffer data;
  if (PyObject_GetBuffer(arg, &data, PyBUF_SIMPLE) < 0) return NULL;
  self->result_n = 0;  /* the buffers are about to hold another message */
  int ok = decode_trajectory(self, (const unsigned char *)data.buf, data.len);
  PyBuffer_Release(&data);
  if (ok < 0) return NULL;
  if (!ok) {
    self->n = 0;
    Py_RETURN_NONE;
  }
  Py_ssize_t n = self->n;
  int64_t s = self->stamp;
  ++self->decoded;
  return Py_BuildValue("nLLL", n, (long long)(s + self->tfs[0]),
                       (long long)(s + self->tfs[n > 1 ? 1 : 0]),
                       (long long)(s + self->tfs[n - 1]));
}

/* A stamped message of `count` float64 after its header (PoseStamped: 7, with the
 * quaternion rule; TwistStamped, AccelStamped, WrenchStamped: 6), as
 * codec.decode's stamped decoders and rules.checked_pose / checked_vectors read
 * it: (stamp_ns, frame_id, checked values), or None. */
static PyObject *lane_part(Lane *self, PyObject *args) {
  Py_buffer data;
  int count;
  if (!PyArg_ParseTuple(args, "y*i", &data, &count)) return NULL;
  const unsigned char *d = (const unsigned char *)data.buf;
  Py_ssize_t size = data.len, pos = 12, len;
  const unsigned char *text;
  double v[7];
  int ok = (count == 6 || count == 7) && size >= 16 && d[0] == 0 && d[1] == 1
      && read_string(d, size, &pos, &text, &len) && ascii(text, len);
  if (ok) {
    pos = align(pos, 8);
    ok = pos + 8 * count <= size;
  }
  if (ok) {
    memcpy(v, d + pos, (size_t)count * 8);
    if (count == 7) {
      ok = checked_motion(self, v, 7);
    } else {
      for (int k = 0; k < count; ++k) ok &= isfinite(v[k]) != 0;
    }
  }
  PyObject *result = NULL;
  if (ok) {
    int64_t stamp = (int64_t)rd_i32(d + 4) * NS_PER_S + (int64_t)rd_u32(d + 8);
    PyObject *values = PyTuple_New(count);
    for (int k = 0; values != NULL && k < count; ++k) {
      PyObject *f = PyFloat_FromDouble(v[k]);
      if (f == NULL) Py_CLEAR(values);
      else PyTuple_SET_ITEM(values, k, f);
    }
    if (values != NULL)
      result = Py_BuildValue("Ls#N", (long long)stamp, (const char *)text, len, values);
    if (result != NULL) ++self->decoded;
  } else {
    Py_INCREF(Py_None);
    result = Py_None;
  }
  PyBuffer_Release(&data);
  return result;
}

static int parse_load(PyObject *args, double *load, int count) {
  if (PyTuple_GET_SIZE(args) != count) {
    PyErr_Format(PyExc_TypeError, "expected the %d numbers of a load", count);
    return -1;
  }
  for (int i = 0; i < count; ++i) {
    load[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(args, i));
    if (load[i] == -1.0 && PyErr_Occurred()) return -1;
  }
  return 0;
}

static PyObject *lane_points(Lane *self, PyObject *args) {
  double load[16];
  const int loads = self->api->input_width - 15;
  if (parse_load(args, load, loads) < 0) return NULL;
  if (self->n == 0) {
    PyErr_SetString(PyExc_RuntimeError, "Lane.points: no decoded message");
    return NULL;
  }
  self->result_n = 0;
  for (Py_ssize_t k = 0; k < self->n; ++k)
    if (!solve_row(self, k, load)) Py_RETURN_NONE;
  PyObject *jt = put_trajectory(self, JT_HEAD);
  PyObject *ct = jt == NULL || jt == Py_None ? NULL : put_trajectory(self, CT_HEAD);
  const Py_ssize_t n = self->n;
  PyObject *geo = ct == NULL || ct == Py_None
      ? NULL : geometry(self, self->rows + (n - 1) * self->api->output_width);
  self->n = 0;
  if (geo == NULL) {
    Py_XDECREF(jt);
    Py_XDECREF(ct);
    if (PyErr_Occurred()) return NULL;
    Py_RETURN_NONE;
  }
  ++self->answered;
  self->result_n = n;
  self->result_points = 1;
  return Py_BuildValue("NNN", jt, ct, geo);
}

static PyObject *lane_sample(Lane *self, PyObject *args) {
  long long stamp, tfs;
  PyObject *motion, *load_args;
  if (!PyArg_ParseTuple(args, "LLOO!", &stamp, &tfs, &motion, &PyTuple_Type, &load_args))
    return NULL;
  double load[16];
  const int width = self->api->motion_width, loads = self->api->input_width - 15;
  if (parse_load(load_args, load, loads) < 0 || reserve(self, 1) < 0) return NULL;
  if (!PyTuple_Check(motion) || PyTuple_GET_SIZE(motion) != width) {
    PyErr_Format(PyExc_TypeError, "Lane.sample: motion must be a tuple of %d numbers", width);
    return NULL;
  }
  for (int i = 0; i < width; ++i) {
    self->motion[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(motion, i));
    if (self->motion[i] == -1.0 && PyErr_Occurred()) return NULL;
  }
  self->n = 0;
  self->result_n = 0;
  if (!solve_row(self, 0, load)) Py_RETURN_NONE;
  const double *row = self->rows;
  int ok = 1;
  PyObject *out[5] = {
    put_message(self, FORCES, row, stamp, 0, &ok),
    put_message(self, JOINT_STATE, row, stamp, 0, &ok),
    put_message(self, VECTOR, row, stamp, 0, &ok),
    put_message(self, SCALAR, row, stamp, 0, &ok), NULL};
  if (tfs >= 0 && ok) {
    self->n = 1;
    self->stamp = stamp;
    self->tfs[0] = tfs;
    out[4] = put_trajectory(self, JT_HEAD);
    self->n = 0;
    if (out[4] == Py_None) {
      ok = 0;
      Py_CLEAR(out[4]);
    }
  } else {
    Py_INCREF(Py_None);
    out[4] = Py_None;
  }
  PyObject *result = NULL;
  if (out[0] && out[1] && out[2] && out[3] && out[4] && ok) {
    PyObject *geo = geometry(self, row);
    if (geo != NULL) {
      ++self->answered;
      self->result_n = 1;
      self->result_points = 0;
      self->result_stamp = stamp;
      return Py_BuildValue("NNNNNN", out[0], out[1], out[2], out[3], out[4], geo);
    }
  } else if (!PyErr_Occurred()) {
    Py_INCREF(Py_None);
    result = Py_None;
  }
  for (int i = 0; i < 5; ++i) Py_XDECREF(out[i]);
  return result;
}

/* (times_ns int64 bytes, result rows float64 bytes) of the message last answered. */
static PyObject *lane_results(Lane *self, PyObject *Py_UNUSED(ignored)) {
  const Py_ssize_t n = self->result_n, width = self->api->output_width;
  if (n == 0) {
    PyErr_SetString(PyExc_RuntimeError, "Lane.results: the last message was not answered");
    return NULL;
  }
  PyObject *times = PyBytes_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
  if (times == NULL) return NULL;
  int64_t *t = (int64_t *)PyBytes_AS_STRING(times);
  for (Py_ssize_t k = 0; k < n; ++k)
    t[k] = self->result_points ? self->stamp + self->tfs[k] : self->result_stamp;
  return Py_BuildValue("NN", times, PyBytes_FromStringAndSize(
      (const char *)self->rows, n * width * (Py_ssize_t)sizeof(double)));
}

static PyMethodDef lane_methods[] = {
  {"decode", (PyCFunction)lane_decode, METH_O,
   "decode(data)\n--\n\n"
   "Decode a desired_trajectory's bytes: (points, first, second, last point time in ns)\n"
   "if every input rule passes, else None (then the Python path decides)."},
  {"part", (PyCFunction)lane_part, METH_VARARGS,
   "part(data, count)\n--\n\n"
   "Decode and check a stamped message of count float64 (7: a PoseStamped, with the\n"
   "quaternion rule; 6: a twist, accel or wrench): (stamp_ns, frame_id, values), or\n"
   "None (then the Python path decides)."},
  {"points", (PyCFunction)lane_points, METH_VARARGS,
   "points(fx, fy, fz, mx, my, mz, in_platform)\n--\n\n"
   "Compute the decoded points under one load: (joint_trajectory bytes,\n"
   "constraint_trajectory bytes, (margins, cond) of the last point), or None when a\n"
   "sample rule objects."},
  {"sample", (PyCFunction)lane_sample, METH_VARARGS,
   "sample(stamp_ns, tfs_ns, motion, load)\n--\n\n"
   "Compute one validated three-topic sample (motion: 19 floats; load: 7): (forces,\n"
   "joint_state, constraint_torque, scalar, joint_trajectory or None, (margins, cond)),\n"
   "or None when a sample rule objects. tfs_ns < 0: no joint_trajectory."},
  {"results", (PyCFunction)lane_results, METH_NOARGS,
   "results()\n--\n\n"
   "The results of the message last answered (points or sample): (times_ns, rows),\n"
   "bytes of N int64 sample times and of N result rows (kernel.OUTPUT_LAYOUT float64),\n"
   "for counting the drive limits (compute.count_limits). RuntimeError if the last\n"
   "points or sample call was not answered."},
  {NULL, NULL, 0, NULL}
};

static PyMemberDef lane_members[] = {
  {"decoded", T_LONGLONG, offsetof(Lane, decoded), READONLY,
   "messages decoded and checked (decode, part answered)"},
  {"answered", T_LONGLONG, offsetof(Lane, answered), READONLY,
   "messages computed and encoded (points, sample answered)"},
  {NULL, 0, 0, 0, NULL}
};

static PyTypeObject LaneType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "pm5dyn_ros.pipeline._lane.Lane",
  .tp_doc = "Lane(kernel_api, parameters, base_frame, platform_joint, limits, columns,"
            " pieces): see pm5dyn_ros.pipeline.lane.",
  .tp_basicsize = sizeof(Lane),
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_new = PyType_GenericNew,
  .tp_init = (initproc)lane_init,
  .tp_dealloc = (destructor)lane_dealloc,
  .tp_methods = lane_methods,
  .tp_members = lane_members,
};

static struct PyModuleDef lane_module = {
  PyModuleDef_HEAD_INIT, "_lane",
  "The node's fast lane: common-case messages bytes to bytes (see pm5dyn_ros.pipeline.lane).",
  -1, NULL, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__lane(void) {
  if (PyType_Ready(&LaneType) < 0) return NULL;
  PyObject *mod = PyModule_Create(&lane_module);
  if (mod == NULL) return NULL;
  Py_INCREF(&LaneType);
  if (PyModule_AddObject(mod, "Lane", (PyObject *)&LaneType) < 0) {
    Py_DECREF(&LaneType);
    Py_DECREF(mod);
    return NULL;
  }
  return mod;
}
