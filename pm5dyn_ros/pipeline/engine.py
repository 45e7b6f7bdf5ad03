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
The dynamics node's rules on decoded inputs, without rclpy: decoded values in, results out.

``DynamicsEngine`` owns a ``Model``, a ``PipelineConfig`` and the ``Counters``. Its
``add_pose``, ``add_twist``, ``add_accel`` and ``add_wrench`` take decoded messages
(``codec.values.StampedValues``, from ``codec.cdr`` or ``codec.objects``): each part is
checked on arrival (``rules``), paired by stamp (``pairing``) and, once its sample is
complete, computed with the external wrench that applies (``wrench``) and judged
(``compute.compute_batch``, N = 1). ``add_trajectory`` takes a decoded desired_trajectory
message (``trajectory.compute_trajectory``). ``pair`` + ``take_wrench`` +
``process_samples`` is the batch form the replay and the identification use: the same
rules on many samples in one kernel call. What comes out are results, never messages:
``BytesProcessor`` encodes them to bytes, ``MessageAdapter`` to message objects.

The fast lane (``lane``) reaches the engine through one internal interface,
``LaneHooks`` (``lane_hooks``): each hook is a step the Python path takes too (pairing a
checked part, storing a checked wrench, the missing-message count and the wrench rule of
a message, the expired-wrench warning, counting an accepted sample or message), so a
message the lane answers is counted exactly as one the Python path answers.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec.stamps import seconds_to_ns
from pm5dyn_ros.codec.values import StampedValues, TrajectoryRows
from pm5dyn_ros.core import kernel, Model, WrenchFrame
from pm5dyn_ros.core.limit_monitor import LimitMonitor
from pm5dyn_ros.pipeline.compute import (
    BatchOutcome, compute_batch, count_limits, expired_notice, SampleOutcome,
)
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.counters import Counters, TimingWindow
from pm5dyn_ros.pipeline.gaps import StampGaps
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, Sample, StampSynchronizer, TWIST
from pm5dyn_ros.pipeline.rules import (
    checked_pose, checked_vectors, FieldNames, frame_error, MessageError, Rejection,
    SAMPLE_FIELDS, STAND_IN_ROW,
)
from pm5dyn_ros.pipeline.topics import (
    DESIRED_ACCEL, DESIRED_POSE, DESIRED_TRAJECTORY, DESIRED_TWIST, EXTERNAL_WRENCH,
)
from pm5dyn_ros.pipeline.trajectory import compute_trajectory, TrajectoryOutcome
from pm5dyn_ros.pipeline.wrench import (
    AppliedWrench, Load, WrenchBatch, WrenchLookup, WrenchTracker,
)

#: The node topic of each part kind.
PART_TOPICS: Dict[str, str] = {POSE: DESIRED_POSE, TWIST: DESIRED_TWIST, ACCEL: DESIRED_ACCEL}
_TWIST_PARTS = ('linear', 'angular')
_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing
Geometry = Tuple[Sequence[float], float]  # stroke margins (5), condition number


class DynamicsEngine:
    """Decoded messages in, results (or a named rejection) out; see the module docstring."""

    def __init__(self, model: Model, config: PipelineConfig = PipelineConfig()) -> None:
        """Create an engine for ``model`` with the node parameters ``config``."""
        self._model = model
        self._config = config.validate()
        self._counters = Counters()
        self._limits = LimitMonitor(model.limits)
        self._times = TimingWindow(config.timing_window)
        self._trajectory_times = TimingWindow(config.timing_window)
        self._sync = StampSynchronizer(seconds_to_ns(config.sync_tolerance),
                                       config.queue_size, self._counters)
        self._wrenches = WrenchTracker(seconds_to_ns(config.wrench_timeout))
        self._gaps = {topic: StampGaps() for topic in PART_TOPICS.values()}
        self._gaps[DESIRED_TRAJECTORY] = StampGaps()
        self._part_gaps = {kind: self._gaps[topic] for kind, topic in PART_TOPICS.items()}
        self._checks: Dict[str, Callable[[Tuple[float, ...]], Tuple[float, ...]]] = {
            POSE: lambda v: checked_pose(v, self._config.quaternion_tolerance),
            TWIST: lambda v: checked_vectors(v, f'{DESIRED_TWIST}.twist', _TWIST_PARTS),
            ACCEL: lambda v: checked_vectors(v, f'{DESIRED_ACCEL}.accel', _TWIST_PARTS)}
        #: The fast lane's way in (internal: ``BytesProcessor`` uses it).
        self.lane_hooks = LaneHooks(self)

    # ------------------------------------------------------------------ configuration

    @property
    def model(self) -> Model:
        """Return the model in use."""
        return self._model

    @property
    def config(self) -> PipelineConfig:
        """Return the node parameters in use."""
        return self._config

    def reconfigure(self, model: Model, config: PipelineConfig) -> None:
        """
        Use ``model`` and ``config`` (validated here) from the next input on.

        Pairing restarts (pending samples are dropped) if its parameters changed.
        """
        config.validate()
        old = self._config
        if (config.sync_tolerance, config.queue_size) != (old.sync_tolerance, old.queue_size):
            self._sync.flush()
            self._sync = StampSynchronizer(seconds_to_ns(config.sync_tolerance),
                                           config.queue_size, self._counters)
        if config.timing_window != old.timing_window:
            self._times = TimingWindow(config.timing_window)
            self._trajectory_times = TimingWindow(config.timing_window)
        self._wrenches.timeout_ns = seconds_to_ns(config.wrench_timeout)
        if model.limits != self._model.limits:
            self._limits = LimitMonitor(model.limits)  # its counts are those of its limits
        self._model = model
        self._config = config

    @property
    def counters(self) -> Counters:
        """Return the live counters, to read only (``stats`` is the snapshot)."""
        return self._counters

    def stats(self) -> Counters:
        """Return a snapshot of every counter, with the compute-time percentiles (us)."""
        snap = self._counters.snapshot()
        snap.compute_time_us = self._times.percentiles_us()
        snap.trajectory_time_us = self._trajectory_times.percentiles_us()
        if self._limits.active:
            snap.limits = tuple(self._limits.values())
        return snap

    # ------------------------------------------------------------------ inputs

    def add_pose(self, pose: StampedValues) -> Optional[SampleOutcome]:
        """Take a decoded PoseStamped; return the outcome of the sample it completes."""
        return self._add(POSE, pose)

    def add_twist(self, twist: StampedValues) -> Optional[SampleOutcome]:
        """Take a decoded TwistStamped; return the outcome of the sample it completes."""
        return self._add(TWIST, twist)

    def add_accel(self, accel: StampedValues) -> Optional[SampleOutcome]:
        """Take a decoded AccelStamped; return the outcome of the sample it completes."""
        return self._add(ACCEL, accel)

    def _add(self, kind: str, part: StampedValues) -> Optional[SampleOutcome]:
        sample = self.pair(kind, part)
        return None if sample is None else self.process(sample)

    def add_wrench(self, wrench: StampedValues) -> Optional[Rejection]:
        """Take a decoded WrenchStamped; return a rejection (bad number or frame) or None."""
        try:
            values = checked_vectors(wrench.values, f'{EXTERNAL_WRENCH}.wrench',
                                     ('force', 'torque'))
        except MessageError as exc:
            return self._reject_wrench(exc.code, str(exc))
        return self.lane_hooks.store_checked_wrench(wrench.stamp_ns, wrench.frame_id, values)

    def _reject_wrench(self, code: str, message: str) -> Rejection:
        self._counters.note_rejection(code, message, wrench=True)
        return Rejection(code, message)

    def add_trajectory(self, trajectory: TrajectoryRows) -> TrajectoryOutcome:
        """
        Take a decoded desired_trajectory message; return its outcome.

        See ``trajectory.compute_trajectory`` for the rules.
        """
        start = time.perf_counter_ns()
        n = len(trajectory)
        if n:
            tfs = trajectory.time_from_start_ns
            stamp = trajectory.stamp_ns
            self.lane_hooks.observe_trajectory(
                stamp + int(tfs[0]), stamp + int(tfs[1 if n > 1 else 0]), stamp + int(tfs[-1]))
        outcome = compute_trajectory(self._model, self._config, self._counters,
                                     self._wrenches, trajectory, self._limits)
        if outcome.published:
            self.lane_hooks.accepted_points(len(outcome.published), start)
        return outcome

    def add_undecodable(self, topic: str, code: str, text: str) -> Rejection:
        """Count an input message that could not be decoded at all (bytes that lie)."""
        rejection = Rejection(code, f'{topic}: {text}')
        self._count_rejection(rejection)
        return rejection

    def count_lost(self, topic: str, count: int) -> None:
        """Count ``count`` messages of ``topic`` that the middleware reported lost."""
        self._counters.count(self._counters.messages_lost, topic, count)

    def _count_rejection(self, rejection: Rejection) -> Rejection:
        """Count a sample's rejection by its code and keep its text."""
        self._counters.note_rejection(rejection.code, rejection.message)
        return rejection

    def flush(self) -> int:
        """Drop the pending incomplete samples (end of a bag); return how many."""
        return self._sync.flush()

    # ------------------------------------------------------------------ samples

    def pair(self, kind: str, part: StampedValues) -> Optional[Sample]:
        """
        Check and pair a pose/twist/accel (``kind`` POSE/TWIST/ACCEL), not computing.

        Returns the sample it completes, if any; each part is stored as (frame_id,
        checked values) or (frame_id, MessageError).
        """
        try:
            item: Any = self._checks[kind](part.values)
        except MessageError as exc:
            item = exc
        return self.lane_hooks.pair_checked(kind, part.stamp_ns, part.frame_id, item)

    def process(self, sample: Sample) -> SampleOutcome:
        """Compute one complete sample from ``pair``, with the wrench that applies now."""
        start = time.perf_counter_ns()
        stamp = sample.stamp_ns
        refused = self._part_rejection(sample)
        if refused is not None:
            return SampleOutcome(stamp, rejection=self._count_rejection(refused))
        out = compute_batch(self._model, self._config, self._counters,
                            np.array([_motion(sample)]), np.array([stamp]),
                            WrenchBatch.of([self._wrenches.take(stamp)]), {},
                            _sample_fields, self._limits)
        if out.rejections:
            first = out.rejections[0]
            return SampleOutcome(stamp, out.computed, self._count_rejection(
                Rejection(first.code, first.message)), out.notices)
        self.lane_hooks.accepted_sample(start)
        return SampleOutcome(stamp, out.computed, None, out.notices)

    def take_wrench(self, stamp_ns: int) -> WrenchLookup:
        """
        Return the wrench that applies to a sample completed now at ``stamp_ns``.

        For ``process_samples``: call it when ``pair`` returns the sample, before later
        wrenches arrive (the rule of a live sample). It forgets the older wrenches.
        """
        return self._wrenches.take(stamp_ns)

    def process_samples(self, samples: Sequence[Sample],
                        wrenches: Sequence[WrenchLookup]) -> BatchOutcome:
        """
        Compute N complete samples (from ``pair``) with one batch call.

        The rules, rejection codes and texts of ``process``; rejections and computed
        samples are counted as there.
        """
        n = len(samples)
        rows = []
        refused: Dict[int, Rejection] = {}
        for i, sample in enumerate(samples):
            rejection = self._part_rejection(sample)
            if rejection is None:
                rows.append(_motion(sample))
            else:
                refused[i] = Rejection(rejection.code, rejection.message, i)
                rows.append(STAND_IN_ROW)
        motions = np.array(rows, dtype=np.float64).reshape(n, len(STAND_IN_ROW))
        times = np.fromiter((s.stamp_ns for s in samples), dtype=np.int64, count=n)
        out = compute_batch(self._model, self._config, self._counters, motions, times,
                            WrenchBatch.of(wrenches), refused, _sample_fields, self._limits)
        for rejection in out.rejections:
            self._count_rejection(rejection)
        self._counters.computed += int(out.good.sum())
        return out

    def _part_rejection(self, sample: Sample) -> Optional[Rejection]:
        """Return why a complete sample's parts cannot be used (bad value, frame), if so."""
        base = self._config.base_frame
        pose, twist, accel = sample.pose, sample.twist, sample.accel
        if (pose[0] == base and twist[0] == base and accel[0] == base
                and pose[1].__class__ is twist[1].__class__ is accel[1].__class__ is tuple):
            return None  # the usual case: three checked parts (a MessageError is no tuple)
        for kind, (frame_id, item) in ((POSE, sample.pose), (TWIST, sample.twist),
                                       (ACCEL, sample.accel)):
            if isinstance(item, MessageError):
                return Rejection(item.code, str(item))
            if frame_id != base:
                return frame_error(PART_TOPICS[kind], frame_id, base)
        return None


def _sample_fields(index: int) -> FieldNames:
    """Name the fields of a three-topic sample (any index) in the texts."""
    return SAMPLE_FIELDS


def _motion(sample: Sample) -> Tuple[float, ...]:
    """Return the 19 checked numbers of a complete sample whose parts are good."""
    return sample.pose[1] + sample.twist[1] + sample.accel[1]


class LaneHooks:
    """
    The engine's steps that the fast lane takes too: its one way into the engine.

    Internal: ``BytesProcessor`` calls these for a message the lane decoded or computed,
    and the engine calls them itself on the Python path, so pairing, the wrench rule,
    the missing-message count and the counting of accepted samples exist once.
    """

    def __init__(self, engine: DynamicsEngine) -> None:
        """Serve ``engine``."""
        self._engine = engine
        #: (first_ns, last_ns) -> the one load of every stamp in between, if one applies
        #: (``WrenchTracker.take_uniform``: the engine keeps one tracker for good).
        self.uniform_load: Callable[[int, int], Optional[Load]] = \
            engine._wrenches.take_uniform
        #: (first_ns, last_ns) -> the expired wrench's lookup when zero applies to every
        #: stamp in between for its age (``WrenchTracker.take_expired``), else None.
        self.expired_lookup: Callable[[int, int], Optional[WrenchLookup]] = \
            engine._wrenches.take_expired

    def pair_checked(self, kind: str, stamp_ns: int, frame_id: str,
                     item: Any) -> Optional[Sample]:
        """Pair a checked part: ``item`` its values or its MessageError (``pair``)."""
        engine = self._engine
        missing = engine._part_gaps[kind].observe(stamp_ns)
        if missing:
            engine._counters.count(engine._counters.messages_missing, PART_TOPICS[kind],
                                   missing)
        return engine._sync.add(kind, stamp_ns, (frame_id, item))

    def store_checked_wrench(self, stamp_ns: int, frame_id: str,
                             values: Tuple[float, ...]) -> Optional[Rejection]:
        """Store a wrench of finite values: a rejection (not a known frame) or None."""
        engine = self._engine
        cfg = engine._config
        if frame_id == cfg.base_frame:
            frame = WrenchFrame.BASE
        elif frame_id == cfg.platform_frame:
            frame = WrenchFrame.PLATFORM
        else:
            return engine._reject_wrench('unknown_frame_id', (
                f'{EXTERNAL_WRENCH}.header.frame_id = {frame_id!r}: expected the base '
                f'frame {cfg.base_frame!r} or the platform frame {cfg.platform_frame!r}'))
        engine._wrenches.add(stamp_ns, _new(AppliedWrench, (frame, values[0:3], values[3:6])))
        return None

    def observe_trajectory(self, first_ns: int, second_ns: int, last_ns: int) -> None:
        """Count the desired_trajectory messages missing before one (its point times)."""
        engine = self._engine
        missing = engine._gaps[DESIRED_TRAJECTORY].observe_times((first_ns, second_ns,
                                                                  last_ns))
        if missing:
            engine._counters.count(engine._counters.messages_missing, DESIRED_TRAJECTORY,
                                   missing)

    def sample_motion(self, sample: Sample) -> Optional[Tuple[float, ...]]:
        """Return the 19 checked numbers of a complete sample, None if a part is bad."""
        return None if self._engine._part_rejection(sample) is not None else _motion(sample)

    def count_expired(self, first: WrenchLookup, stamp_ns: int, count: int) -> str:
        """
        Count a lane answer of ``count`` samples computed with zero for an expired wrench.

        ``first`` is ``expired_lookup``'s lookup at the first stamp, ``stamp_ns``; returns
        the warning's text, counted as ``compute_batch`` counts it (``expired_notice``).
        """
        engine = self._engine
        return expired_notice(engine._counters, engine._config, count, stamp_ns,
                              first).message

    def count_limits(self, times_ns: bytes, rows: bytes) -> None:
        """
        Count the drive limits of the samples or points the lane answered.

        ``Lane.results``: the N times (int64 bytes) and result rows (float64 bytes,
        ``kernel.OUTPUT_LAYOUT``) of its last answer, counted by ``compute.count_limits``
        as the Python path counts its own (every one is published).
        """
        engine = self._engine
        times = np.frombuffer(times_ns, dtype=np.int64)
        n = len(times)
        count_limits(engine._limits, engine._counters,
                     np.frombuffer(rows, dtype=np.float64).reshape(n, kernel.OUTPUT_WIDTH),
                     times, range(n))

    def accepted_points(self, count: int, start_ns: int,
                        geometry: Optional[Geometry] = None) -> None:
        """Count a published desired_trajectory of ``count`` points started at ``start_ns``."""
        counters = self._engine._counters
        if geometry is not None:  # the lane's: its last point's (margins, cond)
            counters.note_geometry(*geometry)
        counters.computed += count
        counters.trajectories_computed += 1
        self._engine._trajectory_times.add(time.perf_counter_ns() - start_ns)

    def accepted_sample(self, start_ns: int, geometry: Optional[Geometry] = None) -> None:
        """Count an accepted three-topic sample whose computation started at ``start_ns``."""
        counters = self._engine._counters
        if geometry is not None:  # the lane's
            counters.note_geometry(*geometry)
        counters.computed += 1
        self._engine._times.add(time.perf_counter_ns() - start_ns)
