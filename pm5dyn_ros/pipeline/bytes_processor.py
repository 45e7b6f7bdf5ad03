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
The node's processor: serialized input bytes in, serialized output bytes out, no rclpy.

``BytesProcessor.handle(topic, data)`` decodes one input message (``codec.cdr``), feeds it
to its ``DynamicsEngine`` (the rules) and returns the output messages to publish as
(topic, bytes) pairs, encoded by ``cdr.OutputEncoder``: the bytes rclpy would have
produced from the same message objects. Undecodable bytes, rejections and warnings go to
the ``log`` callback (level, text) and the counters. The rclpy node publishes what comes
out; the benchmarks time it; the replay uses its batch form (``pair``, ``store_wrench``,
``take_wrench``, ``process_samples``, ``add_trajectory``).

A desired_trajectory message, each part of a three-topic sample and a completed sample
first try the fast lane (``lane``): when every rule passes it gives the same bytes in one
C call, and the engine counts the result through ``engine.LaneHooks``; otherwise the
Python path runs on the same input. A sample or message whose one wrench has expired at
every stamp is the lane's too: it computes with zero, and the hooks count and word the
warning as the Python path does.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.stamps import NS_PER_S, seconds_to_ns
from pm5dyn_ros.core import Model
from pm5dyn_ros.pipeline import topics
from pm5dyn_ros.pipeline.compute import BatchOutcome, SampleOutcome
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.counters import Counters
from pm5dyn_ros.pipeline.engine import DynamicsEngine
from pm5dyn_ros.pipeline.lane import make_lane
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, Sample, TWIST
from pm5dyn_ros.pipeline.trajectory import TrajectoryOutcome
from pm5dyn_ros.pipeline.wrench import NO_LOAD, WrenchLookup

#: ``log`` levels.
WARN, ERROR = 1, 2
Messages = List[Tuple[str, bytes]]
_NONE: Messages = []
#: Per part kind: its topic, its decoder and how many numbers it has.
_TOPICS = {POSE: topics.DESIRED_POSE, TWIST: topics.DESIRED_TWIST,
           ACCEL: topics.DESIRED_ACCEL}
_DECODERS: Dict[str, Callable[[bytes], cdr.StampedValues]] = {
    POSE: cdr.decode_pose_stamped, TWIST: cdr.decode_twist_stamped,
    ACCEL: cdr.decode_accel_stamped}
_COUNTS = {POSE: 7, TWIST: 6, ACCEL: 6}
_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing


class BytesProcessor:
    """Serialized input messages in, serialized output messages out."""

    def __init__(self, model: Model, config: PipelineConfig = PipelineConfig(),
                 log: Optional[Callable[[int, str], None]] = None, fast: bool = True) -> None:
        """
        Create the processor; ``log(level, text)`` receives errors and warnings.

        ``fast`` uses the fast lane when it is built (False: the Python path only).
        """
        self._engine = DynamicsEngine(model, config)
        self._hooks = self._engine.lane_hooks
        self._lane: Any = None
        self._lane_counts = (0, 0)  # (decoded, answered) of the lanes before this one
        self._log = log if log is not None else (lambda level, text: None)
        self._fast = fast
        self._configure_outputs(model, config)
        self._handlers: Dict[str, Callable[[bytes], Messages]] = {
            topics.DESIRED_POSE: lambda data: self._complete(self.pair(POSE, data)),
            topics.DESIRED_TWIST: lambda data: self._complete(self.pair(TWIST, data)),
            topics.DESIRED_ACCEL: lambda data: self._complete(self.pair(ACCEL, data)),
            topics.EXTERNAL_WRENCH: self._wrench, topics.DESIRED_TRAJECTORY: self._trajectory}

    def _configure_outputs(self, model: Model, config: PipelineConfig) -> None:
        """Lay out the outputs and build the lane for a model and config."""
        self._encoder = cdr.OutputEncoder(config.joint_names, config.base_frame,
                                          config.constraint_joint)
        # a three-topic sample's joint_trajectory time_from_start for the lane (-1: none)
        self._sample_tfs_ns = (seconds_to_ns(config.trajectory_time_from_start)
                               if config.publish_joint_trajectory else -1)
        self._lane_counts = self._lane_answers()
        self._lane = make_lane(model, config, self._encoder) if self._fast else None
        self._lane_limits = model.limits.active  # the lane's answers are counted too

    def _lane_answers(self) -> Tuple[int, int]:
        """Return (decoded, answered): the messages the lanes so far answered (C counts)."""
        lane = self._lane
        decoded, answered = self._lane_counts
        if lane is None:
            return decoded, answered
        return decoded + lane.decoded, answered + lane.answered

    # ------------------------------------------------------------------ the narrow API

    @property
    def model(self) -> Model:
        """Return the model in use."""
        return self._engine.model

    @property
    def config(self) -> PipelineConfig:
        """Return the node parameters in use."""
        return self._engine.config

    @property
    def fast(self) -> bool:
        """Return True when the fast lane is in use."""
        return self._lane is not None

    def reconfigure(self, model: Model, config: PipelineConfig) -> None:
        """Use a new (validated) model and config from the next message on."""
        self._engine.reconfigure(model, config)
        self._configure_outputs(model, config)

    @property
    def counters(self) -> Counters:
        """
        Return the engine's live counters, to read only (``stats`` is the snapshot).

        The replay reads ``rejections_noted`` and the last rejection after each input.
        """
        return self._engine.counters

    def stats(self) -> Counters:
        """Return a snapshot of every counter (``DynamicsEngine.stats``) and the lane's."""
        snap = self._engine.stats()
        snap.lane_decoded, snap.lane_computed = self._lane_answers()
        return snap

    def handle(self, topic: str, data: bytes) -> Messages:
        """Take the bytes of one input message on ``topic``; return the messages to publish."""
        return self._handlers[topic](data)

    def count_lost(self, topic: str, count: int) -> None:
        """Count ``count`` messages of ``topic`` that the middleware reported lost."""
        self._engine.count_lost(topic, count)

    def flush(self) -> int:
        """Drop the pending incomplete samples (end of a bag); return how many."""
        return self._engine.flush()

    # ------------------------------------------------------------------ the batch form

    def pair(self, kind: str, data: bytes) -> Optional[Sample]:
        """
        Decode, check and pair the bytes of a pose, twist or accel (``kind``); no computing.

        Returns the sample it completes, if any (the replay computes samples in batches).
        """
        lane = self._lane
        if lane is not None:
            part = lane.part(data, _COUNTS[kind])
            if part is not None:
                return self._hooks.pair_checked(kind, *part)
        try:
            decoded = _DECODERS[kind](data)
        except cdr.CdrError as exc:
            self._undecodable(_TOPICS[kind], exc)
            return None
        return self._engine.pair(kind, decoded)

    def store_wrench(self, data: bytes) -> Optional[cdr.StampedValues]:
        """Take the bytes of an external wrench; return it if stored (else it is logged)."""
        lane = self._lane
        part = None if lane is None else lane.part(data, 6)
        if part is not None:
            wrench = _new(cdr.StampedValues, part)
            rejection = self._hooks.store_checked_wrench(*part)
        else:
            try:
                wrench = cdr.decode_wrench_stamped(data)
            except cdr.CdrError as exc:
                self._undecodable(topics.EXTERNAL_WRENCH, exc)
                return None
            rejection = self._engine.add_wrench(wrench)
        if rejection is not None:
            self._log(ERROR, f'external wrench ignored: {rejection.message}')
            return None
        return wrench

    def take_wrench(self, stamp_ns: int) -> WrenchLookup:
        """Return the wrench for a sample ``pair`` completed (``DynamicsEngine.take_wrench``)."""
        return self._engine.take_wrench(stamp_ns)

    def process_samples(self, samples: Sequence[Sample],
                        wrenches: Sequence[WrenchLookup]) -> BatchOutcome:
        """Compute N samples from ``pair`` in one call (``DynamicsEngine.process_samples``)."""
        return self._engine.process_samples(samples, wrenches)

    def add_trajectory(self, data: bytes) -> Tuple[Optional[TrajectoryOutcome], Messages]:
        """
        Take the bytes of a desired_trajectory by the Python path; return what became of it.

        (outcome, messages to publish); the outcome is None when the bytes could not be
        decoded (logged and counted). For the replay, which records every outcome.
        """
        try:
            rows = self._decode_trajectory(data)
        except cdr.CdrError as exc:
            return None, self._undecodable(topics.DESIRED_TRAJECTORY, exc)
        outcome = self._engine.add_trajectory(rows)
        return outcome, self._trajectory_messages(outcome)

    # ------------------------------------------------------------------ inputs

    def _undecodable(self, topic: str, exc: cdr.CdrError) -> Messages:
        rejection = self._engine.add_undecodable(topic, exc.code, str(exc))
        self._log(ERROR, f'input ignored: {rejection.message}')
        return _NONE

    def _wrench(self, data: bytes) -> Messages:
        self.store_wrench(data)
        return _NONE

    def _trajectory(self, data: bytes) -> Messages:
        lane = self._lane
        if lane is not None:
            start = time.perf_counter_ns()
            decoded = lane.decode(data)
            if decoded is not None:
                count, first, second, last = decoded
                hooks = self._hooks
                load = hooks.uniform_load(first, last)
                expired = None
                if load is None:  # the one wrench too old at every point: zero, warned
                    expired = hooks.expired_lookup(first, last)
                    load = None if expired is None else NO_LOAD
                out = None if load is None else lane.points(*load)
                if out is not None:
                    hooks.observe_trajectory(first, second, last)
                    if expired is not None:
                        self._log(WARN, hooks.count_expired(expired, first, count))
                    if self._lane_limits:
                        hooks.count_limits(*lane.results())
                    hooks.accepted_points(count, start, out[2])
                    return [(topics.JOINT_TRAJECTORY, out[0]),
                            (topics.CONSTRAINT_TORQUE_TRAJECTORY, out[1])]
        return self.add_trajectory(data)[1]  # the Python path: every rule, every text

    def _decode_trajectory(self, data: bytes) -> cdr.TrajectoryRows:
        return cdr.decode_multidof_trajectory(data, self._engine.config.platform_joint)

    def _complete(self, sample: Optional[Sample]) -> Messages:
        """Compute a sample that a part completed (the fast lane first)."""
        if sample is None:
            return _NONE
        lane = self._lane
        if lane is not None:
            start = time.perf_counter_ns()
            hooks = self._hooks
            motion = hooks.sample_motion(sample)
            stamp = sample.stamp_ns
            load = None if motion is None else hooks.uniform_load(stamp, stamp)
            expired = None
            if load is None and motion is not None:  # the wrench is too old: zero, warned
                expired = hooks.expired_lookup(stamp, stamp)
                load = None if expired is None else NO_LOAD
            out = None if load is None else lane.sample(stamp, self._sample_tfs_ns, motion,
                                                        load)
            if out is not None:
                if expired is not None:
                    self._log(WARN, hooks.count_expired(expired, stamp, 1))
                if self._lane_limits:
                    hooks.count_limits(*lane.results())
                hooks.accepted_sample(start, out[5])
                messages = [(topics.FORCES, out[0]), (topics.JOINT_STATE, out[1]),
                            (topics.CONSTRAINT_TORQUE, out[2]),
                            (topics.CONSTRAINT_TORQUE_SCALAR, out[3])]
                if out[4] is not None:
                    messages.append((topics.JOINT_TRAJECTORY, out[4]))
                return messages
        return self._sample(self._engine.process(sample))

    # ------------------------------------------------------------------ outputs

    def _sample(self, outcome: SampleOutcome) -> Messages:
        """Return the four (five) messages of a computed three-topic sample."""
        for notice in outcome.notices:
            self._log(WARN, notice.message)
        if outcome.rejection is not None:
            self._log(ERROR, f'sample {outcome.stamp_ns} ns rejected: '
                             f'{outcome.rejection.message}')
            return _NONE
        row = outcome.computed.rows[0].tolist()  # kernel.OUTPUT_LAYOUT
        stamp, enc = outcome.stamp_ns, self._encoder
        f, l, ld = row[0:5], row[16:21], row[21:26]
        out = [(topics.FORCES, enc.forces(f)),
               (topics.JOINT_STATE, enc.joint_state(stamp, l, ld, f)),
               (topics.CONSTRAINT_TORQUE, enc.constraint_torque(stamp, row[10:13])),
               (topics.CONSTRAINT_TORQUE_SCALAR, enc.constraint_torque_scalar(row[36]))]
        cfg = self._engine.config
        if cfg.publish_joint_trajectory:
            sec, nanosec = divmod(seconds_to_ns(cfg.trajectory_time_from_start), NS_PER_S)
            out.append((topics.JOINT_TRAJECTORY, enc.joint_trajectory(
                stamp, [sec], [nanosec], [l], [ld], [row[26:31]], [f])))
        return out

    def _trajectory_messages(self, outcome: TrajectoryOutcome) -> Messages:
        """Return the two messages of a desired_trajectory outcome (none if withheld)."""
        for notice in outcome.notices:
            self._log(WARN, notice.message)
        if outcome.rejections:
            first = outcome.rejections[0]
            what = 'published without them' if outcome.published else 'message not published'
            self._log(ERROR, f'desired_trajectory {outcome.stamp_ns} ns: '
                             f'{len(outcome.rejections)} point(s) rejected ({what}); '
                             f'first: {first.message}')
        if not outcome.published:
            return _NONE
        l, ld, ldd, f, tau_c = outcome.computed.outputs(outcome.published)
        sec, nanosec = divmod(outcome.published_time_from_start_ns(), NS_PER_S)
        enc, stamp = self._encoder, outcome.stamp_ns
        return [(topics.JOINT_TRAJECTORY,
                 enc.joint_trajectory(stamp, sec, nanosec, l, ld, ldd, f)),
                (topics.CONSTRAINT_TORQUE_TRAJECTORY, enc.constraint_trajectory(
                    stamp, sec, nanosec, tau_c))]
