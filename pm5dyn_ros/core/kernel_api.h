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
 * The kernel's C interface for other extensions (pipeline/_lane.c): the
 * ``_C_API`` capsule of pm5dyn_ros.core._kernel points to one of these. The
 * widths are the row layouts of pm5dyn_ros/core/kernel.py. Include after
 * <math.h>.
 */

#ifndef PM5DYN_KERNEL_API_H
#define PM5DYN_KERNEL_API_H

#define PM5DYN_KERNEL_API_NAME "pm5dyn_ros.core._kernel._C_API"
#define PM5DYN_KERNEL_API_VERSION 1

typedef struct {
  int version;
  int parameter_count, input_width, output_width, motion_width, task_width;
  /* kinematics.task_from_platform: motion_width doubles in, task_width out */
  void (*project)(const double *motion, double *task);
  /* one sample's results with their Status flags: parameter_count model values,
   * input_width inputs, output_width results */
  void (*solve)(const double *parameters, const double *input, double *output);
} pm5dyn_kernel_api;

/* Python's float % (floored: the result takes the divisor's sign), for the angle wraps
 * the kernel and the lane transcribe from Python. */
static inline double pm5dyn_py_mod(double a, double b) {
  double r = fmod(a, b);
  if (r != 0.0 && ((b < 0.0) != (r < 0.0))) r += b;
  return r;
}

#endif
