# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""Small 3-vector algebra on component tuples, generic over the scalar type.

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


def add(a: Vec3, b: Vec3) -> Vec3:
    """Return a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def add3(a: Vec3, b: Vec3, c: Vec3) -> Vec3:
    """Return a + b + c."""
    return (a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2])


def sub(a: Vec3, b: Vec3) -> Vec3:
    """Return a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec3, s: Scalar) -> Vec3:
    """Return s * a."""
    return (a[0] * s, a[1] * s, a[2] * s)


def axpy(s: Scalar, a: Vec3, b: Vec3) -> Vec3:
    """Return s * a + b."""
    return (a[0] * s + b[0], a[1] * s + b[1], a[2] * s + b[2])


def dot(a: Vec3, b: Vec3) -> Scalar:
    """Return a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec3, b: Vec3) -> Vec3:
    """Return a x b."""
    return (a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def norm(a: Vec3) -> Scalar:
    """Return |a| (``** 0.5`` works on floats and arrays alike)."""
    return (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) ** 0.5
