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
Small 3-vector algebra on component tuples, generic over the scalar type.

A vector is a tuple ``(x, y, z)`` whose components are either Python floats (one
sample: the node's hot path, where plain float arithmetic is ~20x cheaper than numpy
calls on 3-element arrays) or numpy arrays of shape ``(N,)`` (a batch of N samples,
vectorised). The same kinematics and dynamics code runs on both, so the single-sample
and batch entry points share one implementation.

Only arithmetic operators are used here, which floats and arrays both support.
"""

from __future__ import annotations

from typing import Tuple, Union

import numpy as np

Scalar = Union[float, np.ndarray]
Vec3 = Tuple[Scalar, Scalar, Scalar]
Mat3 = Tuple[Vec3, Vec3, Vec3]  # rows


# Unpacking (ax, ay, az = a) is cheaper than indexing in CPython; these run ~200 times
# per sample.


def add(a: Vec3, b: Vec3) -> Vec3:
    """Return a + b."""
    ax, ay, az = a
    bx, by, bz = b
    return (ax + bx, ay + by, az + bz)


def add3(a: Vec3, b: Vec3, c: Vec3) -> Vec3:
    """Return a + b + c."""
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    return (ax + bx + cx, ay + by + cy, az + bz + cz)


def sub(a: Vec3, b: Vec3) -> Vec3:
    """Return a - b."""
    ax, ay, az = a
    bx, by, bz = b
    return (ax - bx, ay - by, az - bz)


def scale(a: Vec3, s: Scalar) -> Vec3:
    """Return s * a."""
    ax, ay, az = a
    return (ax * s, ay * s, az * s)


def dot(a: Vec3, b: Vec3) -> Scalar:
    """Return a . b."""
    ax, ay, az = a
    bx, by, bz = b
    return ax * bx + ay * by + az * bz


def cross(a: Vec3, b: Vec3) -> Vec3:
    """Return a x b."""
    ax, ay, az = a
    bx, by, bz = b
    return (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)


def norm(a: Vec3) -> Scalar:
    """Return |a| (``** 0.5`` works on floats and arrays alike)."""
    ax, ay, az = a
    return (ax * ax + ay * ay + az * az) ** 0.5
