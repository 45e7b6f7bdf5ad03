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
"""The whole message-to-force path of the dynamics node, without rclpy.

``DynamicsProcessor`` owns a ``Model`` and a ``PipelineConfig``. Its ``add_pose``,
``add_twist``, ``add_accel`` and ``add_wrench`` take input messages (rclpy or rosbags
classes); each pose/twist/accel is converted and validated on arrival, paired by stamp
(``pairing.StampSynchronizer``) and, once its sample is complete, ``process`` projects it
onto the task coordinates, applies the yaw rule, computes the inverse dynamics and builds
the output messages, or rejects the sample with a reason that names the field and value.
``add_trajectory`` takes a desired_trajectory MultiDOFJointTrajectory (one point: the
same float path; many: one batch call) and applies the same rules per point.
The node publishes what comes out; the replay tool writes it to a bag. Counters and
compute-time percentiles feed the diagnostics (``diagnostics.DiagnosticsReporter``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import functools
import math
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from pm5dyn_ros.core import (
    inverse_dynamics, inverse_dynamics_batch, Model, model_from_parameters, model_parameters,
    SampleError, Status, WrenchFrame,
)
from pm5dyn_ros.core.dynamics import DynamicsResult
from pm5dyn_ros.core.kinematics import task_from_platform, task_rows_from_platform
from pm5dyn_ros.messages import (
    accel_from_msg, MessageError, MessageTypes, MotionRows, NS_PER_S, OutputBuilder,
    Outputs, pose_from_msg, Quat, seconds_to_ns, STAND_IN_ROW, stamp_to_ns,
    trajectory_arrays, trajectory_joint_index, trajectory_point_values, TRAJECTORY_TOPIC,
    TrajectoryOutputs, twist_from_msg, Vec3, wrench_from_msg,
)
from pm5dyn_ros.pairing import (
    ACCEL, POSE, Sample, StampSynchronizer, TWIST, WRENCH_EXPIRED, WRENCH_FRESH,
    WrenchLookup, WrenchState, WrenchTracker,
)

DEFAULT_JOINT_NAMES = ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5')


class ConfigError(ValueError):
    """A node (non-model) parameter is invalid; names the parameter and value."""

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        self.parameter = parameter
        self.value = value
        self.reason = reason
        super().__init__(f'parameter {parameter!r} = {value!r}: {reason}')


@dataclass(frozen=True)
class PipelineConfig:
    """Processing parameters; the field names are the node's ROS parameter names."""

    base_frame: str = 'base'
    platform_frame: str = 'platform'
    joint_names: Tuple[str, ...] = DEFAULT_JOINT_NAMES
    quaternion_tolerance: float = 1e-3
    yaw_tolerance: float = 1e-3
    yaw_rate_tolerance: float = 1e-3
    strict_yaw: bool = False
    wrench_timeout: float = 0.1
    sync_tolerance: float = 0.0
    queue_size: int = 10
    publish_joint_trajectory: bool = False
    trajectory_time_from_start: float = 0.0
    timing_window: int = 1000
    platform_joint: str = 'platform'
    trajectory_partial_output: bool = False
    constraint_joint: str = 'leg_1_upu_constraint'

    def validate(self) -> 'PipelineConfig':
        """Return self, or raise ``ConfigError`` for the first invalid parameter."""
        if not self.base_frame or not self.platform_frame:
            name = 'base_frame' if not self.base_frame else 'platform_frame'
            raise ConfigError(name, '', 'must not be empty')
        for name in ('platform_joint', 'constraint_joint'):
            if not getattr(self, name):
                raise ConfigError(name, '', 'must not be empty')
        if self.base_frame == self.platform_frame:
            raise ConfigError('platform_frame', self.platform_frame,
                              'must differ from base_frame')
        if len(self.joint_names) != 5 or len(set(self.joint_names)) != 5 or not all(
                self.joint_names):
            raise ConfigError('joint_names', list(self.joint_names),
                              'need 5 distinct, non-empty actuator names (legs 1..5)')
        for name in ('quaternion_tolerance', 'yaw_tolerance', 'yaw_rate_tolerance',
                     'wrench_timeout', 'sync_tolerance', 'trajectory_time_from_start'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(name, value, 'must be a finite number >= 0')
        if self.quaternion_tolerance >= 1.0:
            raise ConfigError('quaternion_tolerance', self.quaternion_tolerance,
                              'must be < 1 (a larger one would accept a zero quaternion)')
        for name in ('queue_size', 'timing_window'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(name, value, 'must be an integer >= 1')
        return self

    def updated(self, values: Dict[str, Any]) -> 'PipelineConfig':
        """Return a validated copy with ``values`` (parameter name -> value) applied."""
        known = {f.name for f in fields(self)}
        for name in values:
            if name not in known:
                raise ConfigError(name, values[name], 'unknown parameter')
        coerced = {k: tuple(v) if k == 'joint_names' else v for k, v in values.items()}
        return replace(self, **coerced).validate()


@dataclass(frozen=True)
class ConfigSpec:
    """Documentation of one processing parameter (for ROS descriptors and the docs)."""

    name: str
    unit: str
    description: str
    read_only: bool


CONFIG_SPECS: Dict[str, ConfigSpec] = {s.name: s for s in (
    ConfigSpec('base_frame', '', 'frame_id of the base frame {A}: the frame of pose, twist '
               'and accel, and of a base-frame external wrench', True),
    ConfigSpec('platform_frame', '', 'frame_id of the platform frame {B} (external wrench '
               'in {B}, moment about O_B)', True),
    ConfigSpec('joint_names', '', 'names of the five actuators, legs 1..5 (JointState, '
               'JointTrajectory)', True),
    ConfigSpec('quaternion_tolerance', '1', 'a pose quaternion whose norm differs from 1 by '
               'at most this is normalised, otherwise the sample is rejected', False),
    ConfigSpec('yaw_tolerance', 'rad', 'largest accepted difference between the commanded '
               'yaw and the UPU-constrained gamma', False),
    ConfigSpec('yaw_rate_tolerance', 'rad/s', 'largest accepted difference between the '
               'commanded yaw rate and the constrained gamma rate', False),
    ConfigSpec('strict_yaw', '', 'reject (instead of warn and use the constrained values) a '
               'sample whose yaw or yaw rate disagrees with the constraint', False),
    ConfigSpec('wrench_timeout', 's', 'an external wrench applies until its stamp is older '
               'than the sample stamp by more than this; then zero applies', False),
    ConfigSpec('sync_tolerance', 's', 'largest stamp difference between pose, twist and '
               'accel of one sample (0 = exact)', True),
    ConfigSpec('queue_size', 'samples', 'incomplete samples kept while waiting for their '
               'other parts', True),
    ConfigSpec('publish_joint_trajectory', '', 'also publish each sample as a one-point '
               'feedforward/joint_trajectory', True),
    ConfigSpec('trajectory_time_from_start', 's', 'time_from_start of the one-point '
               'joint_trajectory', False),
    ConfigSpec('timing_window', 'samples', 'compute times kept for the p50/p99 in the '
               'diagnostics', True),
    ConfigSpec('platform_joint', '', 'name of the platform joint in desired_trajectory '
               'joint_names (its transforms/velocities/accelerations are used)', False),
    ConfigSpec('trajectory_partial_output', '', 'publish the good points of a '
               'desired_trajectory message with rejected points (default: reject the whole '
               'message, so a controller never gets a trajectory with holes)', False),
    ConfigSpec('constraint_joint', '', 'joint name of the one-joint '
               'feedforward/upu_constraint_torque_trajectory (effort = tau_c)', True),
)}


@dataclass(frozen=True)
class Rejection:
    """Why a sample or message was refused: ``code`` for counting, ``message`` for humans.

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


@dataclass(frozen=True)
class SampleOutcome:
    """What became of one complete sample: outputs, or a rejection, plus warnings."""

    stamp_ns: int
    outputs: Optional[Outputs] = None
    result: Optional[DynamicsResult] = None
    rejection: Optional[Rejection] = None
    warnings: Tuple[Notice, ...] = ()


@dataclass(frozen=True)
class TrajectoryOutcome:
    """What became of one desired_trajectory message.

    ``outputs`` is None when nothing is published (a rejected point without
    ``trajectory_partial_output``, or no good point); ``published`` holds the indices of
    the points that are in the outputs, ``rejections`` one ``Rejection`` per bad point
    (with its index) or one for the whole message; ``point_times_ns`` the point times
    (header stamp + time_from_start); ``result`` the (batch or one-sample) core result and
    ``x`` the task states it was computed from.
    """

    stamp_ns: int
    outputs: Optional[TrajectoryOutputs] = None
    result: Optional[DynamicsResult] = None
    rejections: Tuple[Rejection, ...] = ()
    warnings: Tuple[Notice, ...] = ()
    published: Tuple[int, ...] = ()
    point_times_ns: Tuple[int, ...] = ()
    x: Optional[np.ndarray] = None  # (N, 5) task states of the points (NaN: not projected)


@dataclass(frozen=True)
class BatchInput(MotionRows):
    """N validated samples, the input of ``DynamicsProcessor.process_batch``.

    ``rows`` as in ``MotionRows`` (pose, twist and accel in the base frame); ``times_ns``
    (N,) sample times (stamps). ``errors`` are the samples refused before computing (each
    ``Rejection`` with its index); their rows hold a harmless stand-in.
    """

    times_ns: np.ndarray
    errors: Tuple[Rejection, ...] = ()


@dataclass(frozen=True)
class WrenchBatch:
    """The external wrench that applies to each of N samples (the wrench rule's outcome).

    ``force``, ``moment`` (N, 3), zero where none applies; ``in_platform`` (N,) True where
    the wrench is in the platform frame; ``expired`` (N,) True where the latest wrench was
    too old (zero applied), with its ``wrench_stamp_ns`` and ``age_ns`` for the warning.
    """

    force: np.ndarray
    moment: np.ndarray
    in_platform: np.ndarray
    expired: np.ndarray
    wrench_stamp_ns: np.ndarray
    age_ns: np.ndarray


@dataclass(frozen=True)
class BatchOutcome:
    """What became of N samples computed together.

    ``x`` (N, 5) the task states the core saw; ``result`` the batch ``DynamicsResult``;
    ``good`` (N,) True for the accepted samples (the others are in ``rejections``, each
    with its index, in index order); ``warnings`` as for one sample.
    """

    times_ns: np.ndarray
    x: np.ndarray
    result: DynamicsResult
    good: np.ndarray
    rejections: Tuple[Rejection, ...]
    warnings: Tuple[Notice, ...]


@dataclass(frozen=True)
class ProcessorStats:
    """A snapshot of the processor's counters for the diagnostics (totals since start)."""

    computed: int
    rejected: Dict[str, int]
    wrench_rejected: Dict[str, int]
    dropped_incomplete: int
    duplicates: int
    out_of_order: int
    yaw_warnings: int
    wrench_expired: int
    compute_time_p50_us: float
    compute_time_p99_us: float
    last_condition_number: float
    last_min_stroke_margin: float
    last_min_stroke_margin_leg: int
    last_rejection: str
    last_warning: str
    trajectories_computed: int = 0
    trajectories_rejected: int = 0
    trajectories_partial: int = 0
    trajectory_points_withheld: int = 0
    trajectory_time_p50_us: float = math.nan
    trajectory_time_p99_us: float = math.nan
    paired: int = 0  # complete three-topic samples


@dataclass
class _Counters:
    computed: int = 0
    rejected: Dict[str, int] = field(default_factory=dict)
    wrench_rejected: Dict[str, int] = field(default_factory=dict)
    yaw_warnings: int = 0
    wrench_expired: int = 0
    last_condition_number: float = math.nan
    last_min_stroke_margin: float = math.nan
    last_min_stroke_margin_leg: int = 0
    last_rejection: str = ''
    last_warning: str = ''
    trajectories_computed: int = 0
    trajectories_rejected: int = 0
    trajectories_partial: int = 0
    trajectory_points_withheld: int = 0


_STATUS_CODES = (
    (Status.INVALID_INPUT, 'invalid_input'),
    (Status.CONSTRAINT_UNSOLVABLE, 'constraint_unsolvable'),
    (Status.STROKE_LIMIT, 'stroke_limit'),
    (Status.SINGULAR, 'singular'),
    (Status.NON_FINITE_OUTPUT, 'non_finite_output'),
)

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
}

#: |beta| above this (rad) is the X-Y'-Z'' Euler singularity (cos beta < 1e-6).
_BETA_LIMIT = math.pi / 2 - 1e-6

_TOPICS = {POSE: 'desired_pose', TWIST: 'desired_twist', ACCEL: 'desired_accel'}


def _wrap_angle(a: Any) -> Any:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class _Fields:
    """How the rejection and warning texts name a sample's fields."""

    state: str        # '<state> x = (...)': the pose the core saw
    orientation: str  # the commanded orientation (yaw)
    angular: str      # the commanded angular velocity (yaw rate)


_SAMPLE_FIELDS = _Fields('desired_pose', 'desired_pose.pose.orientation',
                         'desired_twist.twist.angular')


@functools.lru_cache(maxsize=256)  # the one-point path asks for (0, joint) every time
def _point_fields(index: int, joint: int) -> _Fields:
    point = f'{TRAJECTORY_TOPIC}.points[{index}]'
    return _Fields(point, f'{point}.transforms[{joint}].rotation',
                   f'{point}.velocities[{joint}].angular')


# The rules, written once for floats (one sample) and (N,) arrays (a trajectory chunk).

def _euler_singular(beta: Any) -> Any:
    """Return True where beta is at the X-Y'-Z'' singularity (|beta| = 90 deg)."""
    return abs(beta) > _BETA_LIMIT


def _yaw_disagrees(cfg: PipelineConfig, gamma_cmd: Any, gamma_d_cmd: Any, gamma: Any,
                   gamma_d: Any) -> Any:
    """Return True where the commanded yaw / yaw rate disagree with the constraint."""
    return ((abs(_wrap_angle(gamma_cmd - gamma)) > cfg.yaw_tolerance)
            | (abs(gamma_d_cmd - gamma_d) > cfg.yaw_rate_tolerance))


def _euler_text(fields: _Fields, orientation: Any) -> str:
    q = tuple(float(v) for v in orientation)
    return (f'{fields.orientation} = {q!r}: beta = +-90 deg, where the X-Y\'-Z\'\' angles '
            '(and their rates) are undefined')


def _yaw_text(fields: _Fields, cfg: PipelineConfig, gamma_cmd: float, gamma_d_cmd: float,
              gamma: float, gamma_d: float) -> str:
    return (f'{fields.orientation} yaw = {gamma_cmd:.6g} rad and '
            f'{fields.angular} yaw rate = {gamma_d_cmd:.6g} rad/s '
            f'disagree with the UPU constraint (gamma = {gamma:.6g} rad, '
            f'gamma_dot = {gamma_d:.6g} rad/s) by more than yaw_tolerance '
            f'{cfg.yaw_tolerance:g} rad / yaw_rate_tolerance '
            f'{cfg.yaw_rate_tolerance:g} rad/s')


def _result_row(res: DynamicsResult, i: int) -> DynamicsResult:
    """Return sample ``i`` of a batch result as a one-sample result."""
    values = {f.name: getattr(res, f.name)[i] for f in fields(res) if f.name != 'status'}
    for name in ('tau_c', 'gamma', 'gamma_d', 'gamma_dd', 'cond'):
        values[name] = float(values[name])
    return DynamicsResult(**values, status=Status(int(res.status[i])))


class DynamicsProcessor:
    """Messages in, output messages (or a named rejection) out; see the module docstring."""

    def __init__(self, model: Model, config: PipelineConfig = PipelineConfig(),
                 types: Optional[MessageTypes] = None) -> None:
        """Create a processor; ``types`` defaults to the rosbags Jazzy classes."""
        self._types = types if types is not None else MessageTypes.from_rosbags()
        self._model = model
        self._counters = _Counters()
        self._times = np.zeros(config.validate().timing_window, dtype=np.int64)
        self._n_times = 0
        self._trajectory_times = np.zeros(config.timing_window, dtype=np.int64)
        self._n_trajectory_times = 0
        self._config = config
        self._sync = StampSynchronizer(seconds_to_ns(config.sync_tolerance), config.queue_size)
        self._wrenches = WrenchTracker(seconds_to_ns(config.wrench_timeout))
        self._builder = self._make_builder(config)
        self._converters: Dict[str, Callable[[Any], Any]] = {
            POSE: lambda m: pose_from_msg(m, self._config.quaternion_tolerance),
            TWIST: twist_from_msg, ACCEL: accel_from_msg}

    # ------------------------------------------------------------------ configuration

    @property
    def model(self) -> Model:
        """The model in use."""
        return self._model

    def set_model(self, model: Model) -> None:
        """Use ``model`` (already validated: a ``Model`` always is) from the next sample."""
        self._model = model

    @property
    def config(self) -> PipelineConfig:
        """The processing parameters in use."""
        return self._config

    def set_config(self, config: PipelineConfig) -> None:
        """Use ``config`` (validated here); pairing restarts if its parameters changed."""
        config.validate()
        old = self._config
        if (config.sync_tolerance, config.queue_size) != (old.sync_tolerance,
                                                          old.queue_size):
            self._sync.flush()
            counters = self._sync.counters
            self._sync = StampSynchronizer(seconds_to_ns(config.sync_tolerance),
                                           config.queue_size)
            self._sync.counters = counters
        if config.timing_window != old.timing_window:
            self._times = np.zeros(config.timing_window, dtype=np.int64)
            self._n_times = 0
            self._trajectory_times = np.zeros(config.timing_window, dtype=np.int64)
            self._n_trajectory_times = 0
        self._wrenches.timeout_ns = seconds_to_ns(config.wrench_timeout)
        self._builder = self._make_builder(config)
        self._config = config

    def _make_builder(self, config: PipelineConfig) -> OutputBuilder:
        return OutputBuilder(self._types, config.joint_names, config.base_frame,
                             config.publish_joint_trajectory,
                             seconds_to_ns(config.trajectory_time_from_start),
                             config.constraint_joint)

    # ------------------------------------------------------------------ input

    def add_pose(self, msg: Any) -> Optional[SampleOutcome]:
        """Take a PoseStamped; return the outcome of the sample it completes, if any."""
        return self._add(POSE, msg)

    def add_twist(self, msg: Any) -> Optional[SampleOutcome]:
        """Take a TwistStamped; return the outcome of the sample it completes, if any."""
        return self._add(TWIST, msg)

    def add_accel(self, msg: Any) -> Optional[SampleOutcome]:
        """Take an AccelStamped; return the outcome of the sample it completes, if any."""
        return self._add(ACCEL, msg)

    def _add(self, kind: str, msg: Any) -> Optional[SampleOutcome]:
        sample = self.pair(kind, msg)
        return None if sample is None else self.process(sample)

    def add_wrench(self, msg: Any) -> Optional[Rejection]:
        """Take a WrenchStamped; return a rejection (bad number or frame) or None."""
        try:
            wrench = wrench_from_msg(msg)
        except MessageError as exc:
            return self._reject_wrench(exc.code, str(exc))
        cfg = self._config
        if wrench.frame_id == cfg.base_frame:
            frame = WrenchFrame.BASE
        elif wrench.frame_id == cfg.platform_frame:
            frame = WrenchFrame.PLATFORM
        else:
            return self._reject_wrench('unknown_frame_id', (
                f'external_wrench.header.frame_id = {wrench.frame_id!r}: expected the base '
                f'frame {cfg.base_frame!r} or the platform frame {cfg.platform_frame!r}'))
        self._wrenches.add(wrench.stamp_ns, (frame, wrench.force, wrench.torque))
        return None

    def _reject_wrench(self, code: str, message: str) -> Rejection:
        c = self._counters.wrench_rejected
        c[code] = c.get(code, 0) + 1
        self._counters.last_rejection = message
        return Rejection(code, message)

    def flush(self) -> int:
        """Drop the pending incomplete samples (end of a bag); return how many."""
        return self._sync.flush()

    # ------------------------------------------------------------------ trajectory input

    def add_trajectory(self, msg: Any) -> TrajectoryOutcome:
        """Take a desired_trajectory MultiDOFJointTrajectory; return its outcome.

        Point k's time is header.stamp + time_from_start; the external wrench is looked up
        at that time. One point: the float path (the same code as a three-topic sample);
        more: converted to arrays and computed with one ``inverse_dynamics_batch`` call.
        Every point goes through the same rules as a three-topic sample; a bad point is
        rejected with its reason and index, and then nothing is published unless
        ``trajectory_partial_output`` is set (the good points are published then).
        """
        start = time.perf_counter_ns()
        stamp = stamp_to_ns(msg.header.stamp)
        cfg = self._config
        try:
            joint = trajectory_joint_index(msg, cfg.platform_joint)
            if msg.header.frame_id != cfg.base_frame:
                raise MessageError(f'{TRAJECTORY_TOPIC}.header.frame_id',
                                   msg.header.frame_id,
                                   f'expected the base frame {cfg.base_frame!r}',
                                   'unknown_frame_id')
        except MessageError as exc:
            self._counters.trajectories_rejected += 1
            return TrajectoryOutcome(stamp, rejections=(self._count_rejection(
                Rejection(exc.code, str(exc))),))
        warnings: List[Notice] = []
        if len(msg.points) == 1:
            return self._trajectory_point(msg, joint, stamp, warnings, start)
        chunk = trajectory_arrays(msg, joint, cfg.quaternion_tolerance)
        tfs = chunk.time_from_start_ns
        times = tfs + stamp
        batch = BatchInput(chunk.rows, times,
                           tuple(Rejection(e.code, str(e), i) for i, e in chunk.errors))
        out = self.process_batch(batch, self.wrenches_at(times), joint)
        warnings.extend(out.warnings)
        x, res, rejections = out.x, out.result, out.rejections
        n = times.shape[0]
        for r in rejections:
            self._count_rejection(r)
        c = self._counters
        if rejections and (not cfg.trajectory_partial_output or len(rejections) == n):
            c.trajectories_rejected += 1
            c.trajectory_points_withheld += n - len(rejections)
            return TrajectoryOutcome(stamp, None, res, rejections, tuple(warnings),
                                     (), tuple(times.tolist()), x)
        if rejections:
            rows = np.flatnonzero(out.good)
            published = tuple(rows.tolist())
            c.trajectories_partial += 1
            outputs = self._builder.trajectory(stamp, res, tfs, rows, chunk.durations)
        else:
            published = tuple(range(n))
            outputs = self._builder.trajectory(stamp, res, tfs, None, chunk.durations)
        c.computed += len(published)
        c.trajectories_computed += 1
        self._record_trajectory_time(time.perf_counter_ns() - start)
        return TrajectoryOutcome(stamp, outputs, res, rejections, tuple(warnings),
                                 published, tuple(times.tolist()), x)

    def _trajectory_point(self, msg: Any, joint: int, stamp: int, warnings: List[Notice],
                          start: int) -> TrajectoryOutcome:
        """One-point message: the float path shared with the three-topic samples."""
        point = msg.points[0]
        d = point.time_from_start
        tfs = d.sec * NS_PER_S + d.nanosec
        t = stamp + tfs
        times = (t,)
        c = self._counters
        try:
            v = trajectory_point_values(point, joint, 0, self._config.quaternion_tolerance)
        except MessageError as exc:
            rejection: Optional[Rejection] = Rejection(exc.code, str(exc), 0)
            task_x, res = None, None
        else:
            task_x, res, rejection = self._compute(
                (v[0:3], v[3:7], v[7:10], v[10:13], v[13:16], v[16:19]),
                self._wrench_at(t, warnings), _point_fields(0, joint), warnings)
        x = (np.full((1, 5), math.nan) if task_x is None
             else np.array((task_x,), dtype=np.float64))
        if rejection is not None:
            rejections = (self._count_rejection(replace(rejection, index=0)),)
            c.trajectories_rejected += 1
            return TrajectoryOutcome(stamp, None, res, rejections, tuple(warnings), (),
                                     times, x)
        # The input's Duration is the output's time_from_start when it is normalised.
        durations = (d,) if 0 <= d.nanosec < NS_PER_S else None
        outputs = self._builder.trajectory(stamp, res, (tfs,), None, durations)
        c.computed += 1
        c.trajectories_computed += 1
        self._record_trajectory_time(time.perf_counter_ns() - start)
        return TrajectoryOutcome(stamp, outputs, res, (), tuple(warnings), (0,), times, x)

    # ------------------------------------------------------------------ batch path

    def pair(self, kind: str, msg: Any) -> Optional[Sample]:
        """Convert and pair a pose/twist/accel (``kind`` POSE/TWIST/ACCEL), not computing.

        Returns the sample it completes, if any, for ``process_samples`` (the replay);
        ``add_pose``/``add_twist``/``add_accel`` are this plus ``process``.
        """
        convert = self._converters[kind]
        try:
            item: Any = convert(msg)
        except MessageError as exc:
            item = exc
        return self._sync.add(kind, stamp_to_ns(msg.header.stamp),
                              (msg.header.frame_id, item))

    def wrench_for(self, stamp_ns: int) -> WrenchLookup:
        """Return the external wrench that applies to a sample completed now at ``stamp_ns``.

        The same rule as a live sample (the latest stored wrench not later than the
        stamp); call it when ``pair`` returns the sample, before later wrenches arrive.
        """
        return self._wrenches.lookup(stamp_ns)

    def wrenches_at(self, times_ns: np.ndarray) -> WrenchBatch:
        """Return the wrenches that apply at the N point times of one trajectory message.

        Non-destructive within the message; the wrenches older than the one that applies
        at the earliest time are forgotten afterwards.
        """
        times = np.asarray(times_ns, dtype=np.int64)
        n = times.shape[0]
        look = self._wrenches.lookup_many(times)
        fresh = look.state == WRENCH_FRESH
        index = look.index
        if n and fresh.all() and index.min() == index.max():  # one wrench for every point
            frame, one_force, one_moment = look.wrenches[int(index[0])]
            force, moment = np.empty((n, 3)), np.empty((n, 3))
            force[:], moment[:] = one_force, one_moment
            in_platform = np.full(n, frame is WrenchFrame.PLATFORM)
            expired = np.zeros(n, dtype=bool)
            wrench_stamps = np.zeros(n, dtype=np.int64)
        else:
            force, moment = np.zeros((n, 3)), np.zeros((n, 3))
            in_platform = np.ones(n, dtype=bool)  # zero wrench: the frame does not matter
            if fresh.any():
                table = look.wrenches
                forces = np.array([w[1] for w in table], dtype=np.float64)
                moments = np.array([w[2] for w in table], dtype=np.float64)
                platform = np.array([w[0] is WrenchFrame.PLATFORM for w in table])
                idx = index[fresh]
                force[fresh], moment[fresh], in_platform[fresh] = (forces[idx], moments[idx],
                                                                   platform[idx])
            expired = look.state == WRENCH_EXPIRED
            wrench_stamps = np.zeros(n, dtype=np.int64)
            if expired.any():
                wrench_stamps[expired] = look.wrench_stamps[index[expired]]
        if n:
            self._wrenches.forget_before(int(times.min()))
        return WrenchBatch(force, moment, in_platform, expired, wrench_stamps, look.age_ns)

    @staticmethod
    def wrench_batch(lookups: Sequence[WrenchLookup]) -> WrenchBatch:
        """Return the ``WrenchBatch`` of N ``wrench_for`` lookups (one per sample)."""
        n = len(lookups)
        force, moment = np.zeros((n, 3)), np.zeros((n, 3))
        in_platform = np.ones(n, dtype=bool)
        expired = np.zeros(n, dtype=bool)
        wrench_stamps, ages = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        for i, look in enumerate(lookups):
            if look.state is WrenchState.FRESH:
                frame, force[i], moment[i] = look.wrench
                in_platform[i] = frame is WrenchFrame.PLATFORM
            elif look.state is WrenchState.EXPIRED:
                expired[i], wrench_stamps[i], ages[i] = True, look.stamp_ns, look.age_ns
        return WrenchBatch(force, moment, in_platform, expired, wrench_stamps, ages)

    def process_samples(self, samples: Sequence[Sample],
                        wrenches: WrenchBatch) -> BatchOutcome:
        """Compute N complete three-topic samples (from ``pair``) with one batch call.

        The same rules, rejection codes and texts as ``process``, which does one sample;
        rejections and computed samples are counted as there.
        """
        n = len(samples)
        rows = np.empty((n, 19), dtype=np.float64)
        pre: List[Rejection] = []
        for i, sample in enumerate(samples):
            rejection = self._part_rejection(sample)
            if rejection is not None:
                pre.append(replace(rejection, index=i))
                rows[i] = STAND_IN_ROW
                continue
            pose, twist, accel = sample.pose[1], sample.twist[1], sample.accel[1]
            rows[i] = (pose.position + pose.orientation + twist.linear + twist.angular
                       + accel.linear + accel.angular)
        times = np.fromiter((s.stamp_ns for s in samples), dtype=np.int64, count=n)
        batch = BatchInput(rows, times, tuple(pre))
        out = self.process_batch(batch, wrenches)
        for r in out.rejections:
            self._count_rejection(r)
        self._counters.computed += int(out.good.sum())
        return out

    def process_batch(self, batch: BatchInput, wrenches: WrenchBatch,
                      joint: Optional[int] = None) -> BatchOutcome:
        """Project, compute (one ``inverse_dynamics_batch`` call) and apply the rules.

        The batch form of ``_compute``: the Euler singularity, the core's status codes and
        the yaw rule on arrays, with the texts of the one-sample path. ``joint`` is None for
        three-topic samples (texts name desired_pose/desired_twist), or the platform
        joint's index for the points of a desired_trajectory message. Yaw warnings and
        expired wrenches are counted here; the caller counts the rejections.
        """
        cfg = self._config
        n = batch.times_ns.shape[0]
        bad: Dict[int, Rejection] = {r.index: r for r in batch.errors}
        task = task_rows_from_platform(batch.rows)  # (N, 17): one kernel call
        x, xd, xdd = task[:, 0:5], task[:, 5:10], task[:, 10:15]
        gamma_cmd, gamma_d_cmd = task[:, 15], task[:, 16]
        res = inverse_dynamics_batch(self._model, x, xd, xdd, wrenches.force, wrenches.moment,
                                     wrenches.in_platform)
        status = np.asarray(res.status)
        euler = _euler_singular(x[:, 4])
        with np.errstate(invalid='ignore'):
            # where euler or status is set the yaw is not looked at (see the loop)
            issue = (euler | (status != 0)
                     | _yaw_disagrees(cfg, gamma_cmd, gamma_d_cmd, res.gamma, res.gamma_d))
        warnings: List[Notice] = []
        refused = None
        if bad:
            refused = np.zeros(n, dtype=bool)
            refused[list(bad)] = True
            issue &= ~refused
        for i in np.flatnonzero(issue).tolist():
            names = _SAMPLE_FIELDS if joint is None else _point_fields(i, joint)
            if euler[i]:
                bad[i] = Rejection('euler_singularity',
                                   _euler_text(names, batch.orientation[i]), i)
                continue
            row = _result_row(res, i)
            if status[i]:
                bad[i] = Rejection(self._status_code(row.status), f'{names.state} x = '
                                   f'{_fmt(tuple(x[i]))}: {self._status_text(row)}', i)
                continue
            text = _yaw_text(names, cfg, float(gamma_cmd[i]), float(gamma_d_cmd[i]),
                             row.gamma, row.gamma_d)
            if cfg.strict_yaw:
                bad[i] = Rejection('yaw_disagreement', text + ' (strict_yaw)', i)
            else:
                self._counters.yaw_warnings += 1
                warnings.append(self._warn('yaw_disagreement',
                                           text + ': the constrained values are used'))
        if wrenches.expired.any():
            expired = np.flatnonzero(wrenches.expired if refused is None
                                     else wrenches.expired & ~refused)
            if expired.size:
                self._counters.wrench_expired += int(expired.size)
                i = int(expired[0])
                warnings.append(self._expired_notice(int(batch.times_ns[i]),
                                                     int(wrenches.wrench_stamp_ns[i]),
                                                     int(wrenches.age_ns[i])))
        good = np.ones(n, dtype=bool)
        if bad:
            good[list(bad)] = False
            computed = np.flatnonzero(good)
            last = int(computed[-1]) if computed.size else -1
        else:
            last = n - 1
        if last >= 0:
            self._note_geometry(res.stroke_margin[last], res.cond[last])
        return BatchOutcome(batch.times_ns, x, res, good,
                            tuple(bad[i] for i in sorted(bad)), tuple(warnings))

    def _count_rejection(self, rejection: Rejection) -> Rejection:
        c = self._counters.rejected
        c[rejection.code] = c.get(rejection.code, 0) + 1
        self._counters.last_rejection = rejection.message
        return rejection

    # ------------------------------------------------------------------ processing

    def process(self, sample: Sample) -> SampleOutcome:
        """Compute one complete sample whose parts are (frame_id, converted or error)."""
        start = time.perf_counter_ns()
        outcome = self._process(sample)
        if outcome.outputs is not None:
            self._record_time(time.perf_counter_ns() - start)
        return outcome

    def _process(self, sample: Sample) -> SampleOutcome:
        stamp = sample.stamp_ns
        refused = self._part_rejection(sample)
        if refused is not None:
            return self._reject(stamp, refused.code, refused.message)
        warnings: List[Notice] = []
        wrench = self._wrench_at(stamp, warnings)
        pose, twist, accel = sample.pose[1], sample.twist[1], sample.accel[1]
        _, res, rejection = self._compute((pose.position, pose.orientation, twist.linear,
                                           twist.angular, accel.linear, accel.angular),
                                          wrench, _SAMPLE_FIELDS, warnings)
        if rejection is not None:
            return self._reject(stamp, rejection.code, rejection.message, res)
        self._counters.computed += 1
        return SampleOutcome(stamp, self._builder.build(stamp, res), res, None,
                             tuple(warnings))

    def _part_rejection(self, sample: Sample) -> Optional[Rejection]:
        """Return why a complete sample's parts cannot be used (bad value, frame), if so."""
        base = self._config.base_frame
        for kind, (frame_id, item) in ((POSE, sample.pose), (TWIST, sample.twist),
                                       (ACCEL, sample.accel)):
            if isinstance(item, MessageError):
                return Rejection(item.code, str(item))
            if frame_id != base:
                return Rejection('unknown_frame_id', (
                    f'{_TOPICS[kind]}.header.frame_id = {frame_id!r}: expected the base '
                    f'frame {base!r}'))
        return None

    def _wrench_at(self, stamp: int, warnings: List[Notice]) -> Tuple[Any, Any, Any]:
        """Return (force, moment, frame) for a sample at ``stamp`` (the wrench rule)."""
        look = self._wrenches.lookup(stamp)
        if look.state is WrenchState.FRESH:
            frame, force, moment = look.wrench
            return force, moment, frame
        if look.state is WrenchState.EXPIRED:
            self._counters.wrench_expired += 1
            warnings.append(self._expired_notice(stamp, look.stamp_ns, look.age_ns))
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), WrenchFrame.PLATFORM

    def _expired_notice(self, stamp: int, wrench_stamp: int, age_ns: int) -> Notice:
        return self._warn('wrench_expired', (
            f'external_wrench: the latest wrench (stamp {wrench_stamp} ns) is '
            f'{age_ns / NS_PER_S:.6g} s older than the sample (stamp {stamp} ns), '
            f'more than wrench_timeout {self._config.wrench_timeout:g} s: zero wrench '
            'applied'))

    def _compute(self, motion: Tuple[Vec3, Quat, Vec3, Vec3, Vec3, Vec3],
                 wrench: Tuple[Any, Any, Any], names: _Fields, warnings: List[Notice]
                 ) -> Tuple[Optional[Tuple[float, ...]], Optional[DynamicsResult],
                            Optional[Rejection]]:
        """Project, compute and apply the rules to one sample (float path).

        ``motion`` is (position, orientation, velocity, omega, acceleration, omega_dot) of
        the platform in the base frame. Returns (x, result, None) for a good sample (a yaw
        warning appended to ``warnings`` in warn mode) or (x or None, result or None,
        rejection); x is the task state the core saw.
        """
        cfg = self._config
        force, moment, frame = wrench
        try:
            task = task_from_platform(*motion)
            euler_singular = _euler_singular(task.x[4])
        except ZeroDivisionError:
            euler_singular = True
        if euler_singular:
            return None, None, Rejection('euler_singularity',
                                         _euler_text(names, motion[1]))
        res = inverse_dynamics(self._model, task.x, task.xd, task.xdd, force, moment, frame)
        self._note_geometry(res.stroke_margin, res.cond)
        if res.status:
            return task.x, res, Rejection(self._status_code(res.status),
                                          f'{names.state} x = {_fmt(task.x)}: '
                                          f'{self._status_text(res)}')
        if _yaw_disagrees(cfg, task.gamma_cmd, task.gamma_d_cmd, res.gamma, res.gamma_d):
            text = _yaw_text(names, cfg, task.gamma_cmd, task.gamma_d_cmd, res.gamma,
                             res.gamma_d)
            if cfg.strict_yaw:
                return task.x, res, Rejection('yaw_disagreement', text + ' (strict_yaw)')
            self._counters.yaw_warnings += 1
            warnings.append(self._warn('yaw_disagreement',
                                       text + ': the constrained values are used'))
        return task.x, res, None

    def _reject(self, stamp: int, code: str, message: str,
                result: Optional[DynamicsResult] = None) -> SampleOutcome:
        rejection = self._count_rejection(Rejection(code, message))
        return SampleOutcome(stamp, None, result, rejection)

    def _warn(self, code: str, message: str) -> Notice:
        self._counters.last_warning = message
        return Notice(code, message)

    @staticmethod
    def _status_code(status: Status) -> str:
        for flag, code in _STATUS_CODES:
            if status & flag:
                return code
        return 'invalid'

    def _status_text(self, res: DynamicsResult) -> str:
        try:
            res.raise_for_status(self._model)
        except SampleError as exc:
            return str(exc)
        return repr(res.status)

    def _note_geometry(self, margin: np.ndarray, cond: Any) -> None:
        """Keep a computed sample's stroke margins (5,) and condition number for stats."""
        leg = int(margin.argmin())  # the first NaN, if any: then not finite below
        smallest, cond = float(margin[leg]), float(cond)
        if math.isfinite(smallest) and math.isfinite(cond):
            c = self._counters
            c.last_condition_number = cond
            c.last_min_stroke_margin = smallest
            c.last_min_stroke_margin_leg = leg + 1

    def _record_time(self, ns: int) -> None:
        self._times[self._n_times % self._times.shape[0]] = ns
        self._n_times += 1

    def _record_trajectory_time(self, ns: int) -> None:
        buf = self._trajectory_times
        buf[self._n_trajectory_times % buf.shape[0]] = ns
        self._n_trajectory_times += 1

    # ------------------------------------------------------------------ statistics

    def stats(self) -> ProcessorStats:
        """Return a snapshot of every counter and the compute-time percentiles (us)."""
        p50, p99 = _percentiles_us(self._times, self._n_times)
        t50, t99 = _percentiles_us(self._trajectory_times, self._n_trajectory_times)
        c, s = self._counters, self._sync.counters
        return ProcessorStats(
            computed=c.computed, rejected=dict(c.rejected),
            wrench_rejected=dict(c.wrench_rejected), dropped_incomplete=s.dropped_incomplete,
            duplicates=s.duplicates, out_of_order=s.out_of_order, yaw_warnings=c.yaw_warnings,
            wrench_expired=c.wrench_expired, compute_time_p50_us=float(p50),
            compute_time_p99_us=float(p99), last_condition_number=c.last_condition_number,
            last_min_stroke_margin=c.last_min_stroke_margin,
            last_min_stroke_margin_leg=c.last_min_stroke_margin_leg,
            last_rejection=c.last_rejection, last_warning=c.last_warning,
            trajectories_computed=c.trajectories_computed,
            trajectories_rejected=c.trajectories_rejected,
            trajectories_partial=c.trajectories_partial,
            trajectory_points_withheld=c.trajectory_points_withheld,
            trajectory_time_p50_us=t50, trajectory_time_p99_us=t99, paired=s.complete)


def _percentiles_us(buf: np.ndarray, count: int) -> Tuple[float, float]:
    n = min(count, buf.shape[0])
    if not n:
        return math.nan, math.nan
    p50, p99 = np.percentile(buf[:n], (50.0, 99.0)) / 1e3
    return float(p50), float(p99)


def apply_parameter_changes(model: Model, config: PipelineConfig,
                            changes: Dict[str, Any]) -> Tuple[Model, PipelineConfig]:
    """Return the model and config with ROS parameter ``changes`` applied, all validated.

    ``model.*`` names are re-validated as a whole model (``model_from_parameters`` of the
    running model's parameters plus the changes); the other names are ``PipelineConfig``
    fields. Raises ``ModelError`` or ``ConfigError`` naming the parameter and the reason;
    nothing is changed then (the caller keeps its running model and config).
    """
    model_changes = {k: v for k, v in changes.items() if k.startswith('model.')}
    config_changes = {k: v for k, v in changes.items() if not k.startswith('model.')}
    if model_changes:
        params = model_parameters(model)
        params.update(model_changes)
        model = model_from_parameters(params)
    if config_changes:
        config = config.updated(config_changes)
    return model, config


def _fmt(x: Tuple[float, ...]) -> str:
    return '(' + ', '.join(f'{v + 0.0:.6g}' for v in x) + ')'  # + 0.0: no '-0'
