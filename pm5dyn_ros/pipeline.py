# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""The whole message-to-force path of the dynamics node, without rclpy.

``DynamicsProcessor`` owns a ``Model`` and a ``PipelineConfig``. Its ``add_pose``,
``add_twist``, ``add_accel`` and ``add_wrench`` take input messages (rclpy or rosbags
classes); each pose/twist/accel is converted and validated on arrival, paired by stamp
(``pairing.StampSynchronizer``) and, once its sample is complete, ``process`` projects it
onto the task coordinates, applies the yaw rule, computes the inverse dynamics and builds
the output messages, or rejects the sample with a reason that names the field and value.
The node publishes what comes out; the replay tool writes it to a bag. Counters and
compute-time percentiles feed the diagnostics (``diagnostics.DiagnosticsReporter``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from pm5dyn_ros.core import inverse_dynamics, Model, SampleError, Status, WrenchFrame
from pm5dyn_ros.core.dynamics import DynamicsResult
from pm5dyn_ros.core.kinematics import task_from_platform
from pm5dyn_ros.messages import (
    accel_from_msg, MessageError, MessageTypes, NS_PER_S, OutputBuilder, Outputs,
    pose_from_msg, seconds_to_ns, stamp_to_ns, twist_from_msg, wrench_from_msg,
)
from pm5dyn_ros.pairing import (
    ACCEL, POSE, Sample, StampSynchronizer, TWIST, WrenchState, WrenchTracker,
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

    def validate(self) -> 'PipelineConfig':
        """Return self, or raise ``ConfigError`` for the first invalid parameter."""
        if not self.base_frame or not self.platform_frame:
            name = 'base_frame' if not self.base_frame else 'platform_frame'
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
)}


@dataclass(frozen=True)
class Rejection:
    """Why a sample or message was refused: ``code`` for counting, ``message`` for humans."""

    code: str
    message: str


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


_STATUS_CODES = (
    (Status.INVALID_INPUT, 'invalid_input'),
    (Status.CONSTRAINT_UNSOLVABLE, 'constraint_unsolvable'),
    (Status.STROKE_LIMIT, 'stroke_limit'),
    (Status.SINGULAR, 'singular'),
    (Status.NON_FINITE_OUTPUT, 'non_finite_output'),
)

#: |beta| above this (rad) is the X-Y'-Z'' Euler singularity (cos beta < 1e-6).
_BETA_LIMIT = math.pi / 2 - 1e-6

_TOPICS = {POSE: 'desired_pose', TWIST: 'desired_twist', ACCEL: 'desired_accel'}


def _wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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
        self._config = config
        self._sync = StampSynchronizer(seconds_to_ns(config.sync_tolerance), config.queue_size)
        self._wrenches = WrenchTracker(seconds_to_ns(config.wrench_timeout))
        self._builder = self._make_builder(config)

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
        self._wrenches.timeout_ns = seconds_to_ns(config.wrench_timeout)
        self._builder = self._make_builder(config)
        self._config = config

    def _make_builder(self, config: PipelineConfig) -> OutputBuilder:
        return OutputBuilder(self._types, config.joint_names, config.base_frame,
                             config.publish_joint_trajectory,
                             seconds_to_ns(config.trajectory_time_from_start))

    # ------------------------------------------------------------------ input

    def add_pose(self, msg: Any) -> Optional[SampleOutcome]:
        """Take a PoseStamped; return the outcome of the sample it completes, if any."""
        try:
            item: Any = pose_from_msg(msg, self._config.quaternion_tolerance)
        except MessageError as exc:
            item = exc
        return self._add(POSE, msg, item)

    def add_twist(self, msg: Any) -> Optional[SampleOutcome]:
        """Take a TwistStamped; return the outcome of the sample it completes, if any."""
        try:
            item: Any = twist_from_msg(msg)
        except MessageError as exc:
            item = exc
        return self._add(TWIST, msg, item)

    def add_accel(self, msg: Any) -> Optional[SampleOutcome]:
        """Take an AccelStamped; return the outcome of the sample it completes, if any."""
        try:
            item: Any = accel_from_msg(msg)
        except MessageError as exc:
            item = exc
        return self._add(ACCEL, msg, item)

    def _add(self, kind: str, msg: Any, item: Any) -> Optional[SampleOutcome]:
        part = (msg.header.frame_id, item)
        sample = self._sync.add(kind, stamp_to_ns(msg.header.stamp), part)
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
        cfg = self._config
        parts = {POSE: sample.pose, TWIST: sample.twist, ACCEL: sample.accel}
        for kind, (frame_id, item) in parts.items():
            if isinstance(item, MessageError):
                return self._reject(stamp, item.code, str(item))
            if frame_id != cfg.base_frame:
                return self._reject(stamp, 'unknown_frame_id', (
                    f'{_TOPICS[kind]}.header.frame_id = {frame_id!r}: expected the base '
                    f'frame {cfg.base_frame!r}'))
        pose, twist, accel = sample.pose[1], sample.twist[1], sample.accel[1]
        warnings: List[Notice] = []
        force, moment, frame = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), WrenchFrame.PLATFORM
        look = self._wrenches.lookup(stamp)
        if look.state is WrenchState.FRESH:
            frame, force, moment = look.wrench
        elif look.state is WrenchState.EXPIRED:
            self._counters.wrench_expired += 1
            warnings.append(self._warn('wrench_expired', (
                f'external_wrench: the latest wrench (stamp {look.stamp_ns} ns) is '
                f'{look.age_ns / NS_PER_S:.6g} s older than the sample (stamp {stamp} ns), '
                f'more than wrench_timeout {cfg.wrench_timeout:g} s: zero wrench applied')))
        try:
            task = task_from_platform(pose.position, pose.orientation, twist.linear,
                                      twist.angular, accel.linear, accel.angular)
            euler_singular = abs(task.x[4]) > _BETA_LIMIT
        except ZeroDivisionError:
            euler_singular = True
        if euler_singular:
            return self._reject(stamp, 'euler_singularity', (
                f'desired_pose.pose.orientation = {pose.orientation!r}: beta = +-90 deg, '
                'where the X-Y\'-Z\'\' angles (and their rates) are undefined'))
        res = inverse_dynamics(self._model, task.x, task.xd, task.xdd, force, moment, frame)
        self._note_geometry(res)
        if res.status:
            return self._reject(stamp, self._status_code(res.status),
                                f'desired_pose x = {_fmt(task.x)}: {self._status_text(res)}',
                                res)
        d_gamma = _wrap_angle(task.gamma_cmd - res.gamma)
        d_rate = task.gamma_d_cmd - res.gamma_d
        if abs(d_gamma) > cfg.yaw_tolerance or abs(d_rate) > cfg.yaw_rate_tolerance:
            text = (f'desired_pose.pose.orientation yaw = {task.gamma_cmd:.6g} rad and '
                    f'desired_twist.twist.angular yaw rate = {task.gamma_d_cmd:.6g} rad/s '
                    f'disagree with the UPU constraint (gamma = {res.gamma:.6g} rad, '
                    f'gamma_dot = {res.gamma_d:.6g} rad/s) by more than yaw_tolerance '
                    f'{cfg.yaw_tolerance:g} rad / yaw_rate_tolerance '
                    f'{cfg.yaw_rate_tolerance:g} rad/s')
            if cfg.strict_yaw:
                return self._reject(stamp, 'yaw_disagreement', text + ' (strict_yaw)', res)
            self._counters.yaw_warnings += 1
            warnings.append(self._warn('yaw_disagreement',
                                       text + ': the constrained values are used'))
        self._counters.computed += 1
        return SampleOutcome(stamp, self._builder.build(stamp, res), res, None,
                             tuple(warnings))

    def _reject(self, stamp: int, code: str, message: str,
                result: Optional[DynamicsResult] = None) -> SampleOutcome:
        c = self._counters.rejected
        c[code] = c.get(code, 0) + 1
        self._counters.last_rejection = message
        return SampleOutcome(stamp, None, result, Rejection(code, message))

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

    def _note_geometry(self, res: DynamicsResult) -> None:
        margin = res.stroke_margin
        leg = int(margin.argmin())  # the first NaN, if any: then not finite below
        smallest, cond = float(margin[leg]), float(res.cond)
        if math.isfinite(smallest) and math.isfinite(cond):
            c = self._counters
            c.last_condition_number = cond
            c.last_min_stroke_margin = smallest
            c.last_min_stroke_margin_leg = leg + 1

    def _record_time(self, ns: int) -> None:
        self._times[self._n_times % self._times.shape[0]] = ns
        self._n_times += 1

    # ------------------------------------------------------------------ statistics

    def stats(self) -> ProcessorStats:
        """Return a snapshot of every counter and the compute-time percentiles (us)."""
        n = min(self._n_times, self._times.shape[0])
        if n:
            p50, p99 = np.percentile(self._times[:n], (50.0, 99.0)) / 1e3
        else:
            p50 = p99 = math.nan
        c, s = self._counters, self._sync.counters
        return ProcessorStats(
            computed=c.computed, rejected=dict(c.rejected),
            wrench_rejected=dict(c.wrench_rejected), dropped_incomplete=s.dropped_incomplete,
            duplicates=s.duplicates, out_of_order=s.out_of_order, yaw_warnings=c.yaw_warnings,
            wrench_expired=c.wrench_expired, compute_time_p50_us=float(p50),
            compute_time_p99_us=float(p99), last_condition_number=c.last_condition_number,
            last_min_stroke_margin=c.last_min_stroke_margin,
            last_min_stroke_margin_leg=c.last_min_stroke_margin_leg,
            last_rejection=c.last_rejection, last_warning=c.last_warning)


def apply_parameter_changes(model: Model, config: PipelineConfig,
                            changes: Dict[str, Any]) -> Tuple[Model, PipelineConfig]:
    """Return the model and config with ROS parameter ``changes`` applied, all validated.

    ``model.*`` names are re-validated as a whole model (``Model.from_parameters`` of the
    running model's parameters plus the changes); the other names are ``PipelineConfig``
    fields. Raises ``ModelError`` or ``ConfigError`` naming the parameter and the reason;
    nothing is changed then (the caller keeps its running model and config).
    """
    model_changes = {k: v for k, v in changes.items() if k.startswith('model.')}
    config_changes = {k: v for k, v in changes.items() if not k.startswith('model.')}
    if model_changes:
        params = model.to_parameters()
        params.update(model_changes)
        model = Model.from_parameters(params)
    if config_changes:
        config = config.updated(config_changes)
    return model, config


def _fmt(x: Tuple[float, ...]) -> str:
    return '(' + ', '.join(f'{v + 0.0:.6g}' for v in x) + ')'  # + 0.0: no '-0'
