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
The node's rules for input values and computed samples, each written once.

Input checks (finite numbers, the quaternion rule, trajectory structure) turn decoded
values (``codec.values``) into validated numbers or a ``MessageError`` that names the
field, the value and the reason. Sample rules (the X-Y'-Z'' Euler singularity, the core's
status flags, the yaw rule) give a ``Rejection`` or a ``Notice`` with the same texts for
a three-topic sample and for a point of a desired_trajectory message. Each rule is
written once, on arrays of N samples; one sample is N = 1. The field by field functions
beside them (``normalized_quaternion``, ``point_error``) give the texts.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec.values import MOTION_COLUMNS, ORIENTATION, TrajectoryRows
from pm5dyn_ros.core import DynamicsResult, Model, SampleError, Status
from pm5dyn_ros.core.errors import Pm5dynError
from pm5dyn_ros.pipeline.topics import DESIRED_POSE, DESIRED_TRAJECTORY, DESIRED_TWIST

Quat = Tuple[float, float, float, float]

#: Quaternions whose norm is below this are "zero" (no orientation at all).
ZERO_QUATERNION_NORM = 1e-9
#: |beta| above this (rad) is the X-Y'-Z'' Euler singularity (cos beta < 1e-6).
BETA_LIMIT = math.pi / 2 - 1e-6
_TWO_PI = 2.0 * math.pi
#: The numbers of a point or sample that failed validation: zeros, identity orientation.
STAND_IN_ROW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) + (0.0,) * 12


class MessageError(Pm5dynError, ValueError):
    """
    An input message holds a value that cannot be used.

    ``field`` is the dotted field path including the topic (``desired_pose.pose.position.x``),
    ``value`` the offending value, ``code`` a short reason key for the counters.
    """

    def __init__(self, field: str, value: object, reason: str, code: str = 'invalid_input'):
        """Record the field, value, reason and code."""
        self.field = field
        self.value = value
        self.reason = reason
        self.code = code
        super().__init__(f'{field} = {value!r}: {reason}')


@dataclass(frozen=True)
class Rejection:
    """
    Why a sample or message was refused: ``code`` for counting, ``message`` for humans.

    ``index`` is the point's index for a point of a desired_trajectory message (None for a
    three-topic sample or a problem of the whole message).
    """

    code: str
    message: str
    index: Optional[int] = None


@dataclass(frozen=True)
class Notice:
    """A warning about an accepted sample (yaw disagreement, expired wrench)."""

    code: str
    message: str


#: What each rejection code means (summaries print it beside the code, the counters' key).
REJECTION_REASONS: Dict[str, str] = {
    'invalid_input': 'NaN or inf in a field, or a missing entry',
    'zero_quaternion': 'zero orientation quaternion',
    'unnormalized_quaternion': 'quaternion norm off 1 by more than quaternion_tolerance',
    'unknown_frame_id': 'frame_id is not the base (wrench: nor the platform) frame',
    'euler_singularity': "beta = +-90 deg, X-Y'-Z'' angles undefined",
    'stroke_limit': 'leg outside its stroke',
    'singular': 'near-singular pose (condition number above the limit)',
    'constraint_unsolvable': 'UPU constraint unsolvable',
    'non_finite_output': 'the computation overflowed',
    'yaw_disagreement': 'yaw disagrees with the UPU constraint (strict_yaw)',
    'time_not_increasing': 'time_from_start not later than the previous point',
    'unknown_joint': 'platform_joint not in joint_names',
    'empty_trajectory': 'trajectory without points',
    'truncated_message': 'serialized message shorter than its content',
    'malformed_message': 'serialized message that is not of its type',
}

_STATUS_CODES = (
    (Status.INVALID_INPUT, 'invalid_input'),
    (Status.CONSTRAINT_UNSOLVABLE, 'constraint_unsolvable'),
    (Status.STROKE_LIMIT, 'stroke_limit'),
    (Status.SINGULAR, 'singular'),
    (Status.NON_FINITE_OUTPUT, 'non_finite_output'),
)

# --------------------------------------------------------------------------- input values


def _non_finite(values: Sequence[float], fields: Sequence[str]) -> None:
    """Raise ``MessageError`` for the first non-finite value (named by ``fields``)."""
    if math.isfinite(sum(values)):  # a finite sum proves every value finite
        return
    for name, v in zip(fields, values):
        if not math.isfinite(v):
            raise MessageError(name, v, 'not a finite number')


def quaternion_norm(qx: Any, qy: Any, qz: Any, qw: Any, sqrt: Any = math.sqrt) -> Any:
    """
    Return the norm of quaternions: the quaternion rule's norm, written once.

    Floats with ``math.sqrt``, arrays with ``np.sqrt``: the sum in the order x, y, z, w,
    so a point of a chunk, a one-point message and a pose are normalised to the same bits.
    """
    return sqrt(qx * qx + qy * qy + qz * qz + qw * qw)


def quaternion_usable(norm: Any, tolerance: float) -> Any:
    """
    Return True where a quaternion of norm ``norm`` is usable: the quaternion rule.

    Not zero (``ZERO_QUATERNION_NORM``) and off 1 by at most ``tolerance``; a usable
    quaternion is divided by its norm. Floats or arrays.
    """
    return (norm >= ZERO_QUATERNION_NORM) & (abs(norm - 1.0) <= tolerance)


def quaternions_ok(quats: np.ndarray, tolerance: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return (usable, norm) of N quaternions (N, 4) x, y, z, w: the rule on arrays."""
    q = quats
    with np.errstate(invalid='ignore', over='ignore'):
        norm = quaternion_norm(q[:, 0], q[:, 1], q[:, 2], q[:, 3], np.sqrt)
        return quaternion_usable(norm, tolerance), norm


def normalized_quaternion(q: Sequence[float], field: str, tolerance: float) -> Quat:
    """
    Return the unit quaternion (x, y, z, w) of one quaternion, or raise ``MessageError``.

    The quaternion rule for one quaternion, with the text: a non-finite, zero or further
    unnormalised quaternion raises, naming ``field``.
    """
    qx, qy, qz, qw = q
    norm = quaternion_norm(qx, qy, qz, qw)
    if not quaternion_usable(norm, tolerance):  # a NaN or infinity is not usable either
        value = qx, qy, qz, qw = tuple(map(float, q))
        _non_finite(value, _quaternion_fields(field))
        if norm < ZERO_QUATERNION_NORM:
            raise MessageError(field, value, 'zero quaternion (no orientation)',
                               'zero_quaternion')
        raise MessageError(field, value, f'quaternion norm {norm:.9g} differs from 1 by more '
                           f'than the tolerance {tolerance:g}', 'unnormalized_quaternion')
    return qx / norm, qy / norm, qz / norm, qw / norm


@functools.lru_cache(maxsize=256)
def _quaternion_fields(field: str) -> Tuple[str, ...]:
    return tuple(f'{field}.{axis}' for axis in 'xyzw')


@functools.lru_cache(maxsize=64)
def _vector_fields(prefix: str, names: Tuple[str, ...]) -> Tuple[str, ...]:
    return tuple(f'{prefix}.{name}.{axis}' for name in names for axis in 'xyz')


def checked_pose(values: Sequence[float], tolerance: float,
                 topic: str = DESIRED_POSE) -> Tuple[float, ...]:
    """Return a PoseStamped's position and unit quaternion, or raise ``MessageError``."""
    v = tuple(values)
    if not math.isfinite(v[0] + v[1] + v[2]):
        _non_finite(v[0:3], _pose_fields(topic)[0])
    return v[0:3] + normalized_quaternion(v[3:7], _pose_fields(topic)[1], tolerance)


@functools.lru_cache(maxsize=16)
def _pose_fields(topic: str) -> Tuple[Tuple[str, ...], str]:
    return _vector_fields(f'{topic}.pose', ('position',)), f'{topic}.pose.orientation'


def checked_vectors(values: Sequence[float], prefix: str,
                    names: Tuple[str, str]) -> Tuple[float, ...]:
    """
    Return two 3-vectors (a twist, accel or wrench), or raise ``MessageError``.

    ``prefix`` is e.g. ``desired_twist.twist`` and ``names`` ('linear', 'angular').
    """
    v = tuple(values)
    if not math.isfinite(sum(v)):
        _non_finite(v, _vector_fields(prefix, names))
    return v


@functools.lru_cache(maxsize=256)
def _point_fields(topic: str, index: int, joint: int) -> Tuple[str, str, Tuple[str, ...]]:
    """Return point ``index``'s field, its rotation's field and its 19 values' fields."""
    p = f'{topic}.points[{index}]'
    rotation = f'{p}.transforms[{joint}].rotation'
    return p, rotation, (_vector_fields(f'{p}.transforms[{joint}]', ('translation',))
                         + _quaternion_fields(rotation)
                         + _vector_fields(f'{p}.velocities[{joint}]', ('linear', 'angular'))
                         + _vector_fields(f'{p}.accelerations[{joint}]', ('linear', 'angular')))


def checked_point(rows: TrajectoryRows, index: int, tolerance: float,
                  topic: str = DESIRED_TRAJECTORY) -> List[float]:
    """
    Return point ``index``'s motion row (19 numbers, unit quaternion), or raise.

    The field by field form of ``checked_trajectory``'s array test, with the texts:
    entries for the platform joint, finite numbers, the quaternion rule.
    """
    joint = rows.joint_index
    field, rotation, names = _point_fields(topic, index, joint)
    for name, count in zip(('transforms', 'velocities', 'accelerations'),
                           rows.entries[index].tolist()):
        if count <= joint:
            raise MessageError(f'{field}.{name}', count,
                               f'needs an entry for the platform joint (index {joint})')
    v = rows.rows[index].tolist()
    _non_finite(v[0:3], names[0:3])
    v[ORIENTATION] = normalized_quaternion(v[ORIENTATION], rotation, tolerance)
    _non_finite(v[7:19], names[7:19])
    return v


def point_error(rows: TrajectoryRows, index: int, tolerance: float,
                topic: str = DESIRED_TRAJECTORY) -> Optional[MessageError]:
    """Return why point ``index`` of a trajectory cannot be used (None if it can)."""
    try:
        checked_point(rows, index, tolerance, topic)
    except MessageError as exc:
        return exc
    return None


def trajectory_error(rows: TrajectoryRows, base_frame: str,
                     topic: str = DESIRED_TRAJECTORY) -> Optional[MessageError]:
    """Return why a whole trajectory message cannot be used (joint, points, frame)."""
    if rows.joint_index < 0:
        return MessageError(f'{topic}.joint_names', list(rows.joint_names),
                            'does not name the platform joint', 'unknown_joint')
    if not len(rows):
        return MessageError(f'{topic}.points', [], 'no points', 'empty_trajectory')
    if rows.frame_id != base_frame:
        return MessageError(f'{topic}.header.frame_id', rows.frame_id,
                            f'expected the base frame {base_frame!r}', 'unknown_frame_id')
    return None


def checked_trajectory(rows: TrajectoryRows, tolerance: float,
                       topic: str = DESIRED_TRAJECTORY
                       ) -> Tuple[np.ndarray, Tuple[Tuple[int, MessageError], ...]]:
    """
    Return the validated motion rows (N, 19) of a trajectory and its bad points.

    Every point is tested on the whole array (finite, quaternion rule, entries for the
    platform joint, time_from_start increasing); a failing point's error comes from
    ``point_error`` (the same text as a one-point message) and its row holds
    ``STAND_IN_ROW``. Quaternions are normalised. One point is tested by ``checked_point``
    alone (its floats: the same tests, no array pass).
    """
    if len(rows) == 1:
        try:
            return np.array([checked_point(rows, 0, tolerance, topic)]), ()
        except MessageError as error:
            return np.array([STAND_IN_ROW]), ((0, error),)
    data = np.array(rows.rows, dtype=np.float64)
    with np.errstate(invalid='ignore'):
        good = np.isfinite(data).all(axis=1) & (rows.entries > rows.joint_index).all(axis=1)
    quat_ok, norm = quaternions_ok(data[:, ORIENTATION], tolerance)
    good &= quat_ok
    errors: List[Tuple[int, MessageError]] = []
    if not good.all():
        for i in np.flatnonzero(~good).tolist():
            error = point_error(rows, i, tolerance, topic)
            assert error is not None, f'point {i} failed the array test only'
            errors.append((i, error))
        data[~good] = STAND_IN_ROW
        norm[~good] = 1.0
    tfs = rows.time_from_start_ns
    later = np.flatnonzero(tfs[1:] <= tfs[:-1])
    if later.size:
        bad = {i for i, _ in errors}
        for i in (later + 1).tolist():
            if i not in bad:
                errors.append((i, MessageError(
                    f'{topic}.points[{i}].time_from_start', int(tfs[i]),
                    f"not later than the previous point's ({int(tfs[i - 1])} ns)",
                    'time_not_increasing')))
        errors.sort(key=lambda e: e[0])
    data[:, ORIENTATION] /= norm[:, None]
    return data, tuple(errors)


def frame_error(topic: str, frame_id: str, base_frame: str) -> Optional[Rejection]:
    """Return the rejection of a motion part given in another frame than the base frame."""
    if frame_id == base_frame:
        return None
    return Rejection('unknown_frame_id', f'{topic}.header.frame_id = {frame_id!r}: '
                     f'expected the base frame {base_frame!r}')


# --------------------------------------------------------------------------- sample rules


@dataclass(frozen=True)
class FieldNames:
    """How the rejection and warning texts name a sample's fields."""

    state: str        # '<state> x = (...)': the pose the core saw
    orientation: str  # the commanded orientation (yaw)
    angular: str      # the commanded angular velocity (yaw rate)


SAMPLE_FIELDS = FieldNames(DESIRED_POSE, f'{DESIRED_POSE}.pose.orientation',
                           f'{DESIRED_TWIST}.twist.angular')


@functools.lru_cache(maxsize=256)  # the one-point path asks for (0, joint) every time
def point_fields(index: int, joint: int) -> FieldNames:
    """Return the field names of point ``index`` (platform joint ``joint``)."""
    point = f'{DESIRED_TRAJECTORY}.points[{index}]'
    return FieldNames(point, f'{point}.transforms[{joint}].rotation',
                      f'{point}.velocities[{joint}].angular')


def euler_defined(beta: Any) -> Any:
    """
    Return True where beta is off the X-Y'-Z'' singularity (|beta| = 90 deg): the rule.

    False for a beta that is not a number, too (so one comparison tests both).
    """
    return abs(beta) <= BETA_LIMIT


def euler_rejection(names: FieldNames, orientation: Sequence[float],
                    index: Optional[int] = None) -> Rejection:
    """Return the rejection of a commanded orientation at the Euler singularity."""
    q = tuple(float(v) for v in orientation)
    return Rejection('euler_singularity', f'{names.orientation} = {q!r}: beta = +-90 deg, '
                     "where the X-Y'-Z'' angles (and their rates) are undefined", index)


def yaw_disagrees(yaw_tolerance: float, yaw_rate_tolerance: float, gamma_cmd: Any,
                  gamma_d_cmd: Any, gamma: Any, gamma_d: Any) -> Any:
    """
    Return True where the commanded yaw / yaw rate disagree with the constraint.

    The yaw difference is wrapped to [-pi, pi) first. Floats or arrays.
    """
    return ((abs((gamma_cmd - gamma + math.pi) % _TWO_PI - math.pi) > yaw_tolerance)
            | (abs(gamma_d_cmd - gamma_d) > yaw_rate_tolerance))


def yaw_text(names: FieldNames, yaw_tolerance: float, yaw_rate_tolerance: float,
             gamma_cmd: float, gamma_d_cmd: float, gamma: float, gamma_d: float) -> str:
    """Return the text of a yaw disagreement."""
    return (f'{names.orientation} yaw = {gamma_cmd:.6g} rad and '
            f'{names.angular} yaw rate = {gamma_d_cmd:.6g} rad/s '
            f'disagree with the UPU constraint (gamma = {gamma:.6g} rad, '
            f'gamma_dot = {gamma_d:.6g} rad/s) by more than yaw_tolerance '
            f'{yaw_tolerance:g} rad / yaw_rate_tolerance {yaw_rate_tolerance:g} rad/s')


def status_rejection(model: Model, names: FieldNames, x: Sequence[float],
                     result: DynamicsResult, index: Optional[int] = None) -> Rejection:
    """Return the rejection of a sample whose core result has Status flags set."""
    status = Status(int(result.status))
    code = next((c for flag, c in _STATUS_CODES if status & flag), 'invalid')
    try:
        result.raise_for_status(model)
        text = repr(status)
    except SampleError as exc:
        text = str(exc)
    return Rejection(code, f'{names.state} x = {fmt(x)}: {text}', index)


def fmt(x: Sequence[float]) -> str:
    """Return numbers as '(a, b, ...)' with 6 significant digits (no '-0')."""
    return '(' + ', '.join(f'{float(v) + 0.0:.6g}' for v in x) + ')'


def result_row(res: DynamicsResult, i: int) -> DynamicsResult:
    """Return sample ``i`` of a batch result as a one-sample result."""
    values = {name: getattr(res, name)[i] for name in res.__dataclass_fields__
              if name != 'status'}
    for name in ('tau_c', 'gamma', 'gamma_d', 'gamma_dd', 'cond'):
        values[name] = float(values[name])
    return DynamicsResult(**values, status=Status(int(res.status[i])))


def result_rows(res: DynamicsResult, keep: np.ndarray) -> DynamicsResult:
    """Return the samples ``keep`` (indices or mask) of a batch result, as a batch."""
    return DynamicsResult(**{name: np.asarray(getattr(res, name))[keep]
                             for name in res.__dataclass_fields__})


assert len(STAND_IN_ROW) == MOTION_COLUMNS
