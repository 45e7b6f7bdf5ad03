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
The node's path from serialized input bytes to serialized output bytes, without rclpy.

``WireProcessor.handle(topic, data)`` decodes one input message (``codec.cdr``), feeds it
to the ``DynamicsProcessor`` and returns the output messages to publish as
(topic, bytes) pairs, encoded by ``cdr.OutputEncoder``: the bytes rclpy would have
produced from the same message objects. Undecodable bytes, rejections and warnings go to
the ``log`` callback (level, text) and the counters. The rclpy node publishes what comes
out; the replay writes it to a bag; the benchmarks time it.

A desired_trajectory message and a completed three-topic sample first try the fast lane
(``lane``): when every rule passes it gives the same bytes in one C call, and the
processor counts the result; otherwise the Python path below runs on the same input.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from pm5dyn_ros.codec import cdr, topics
from pm5dyn_ros.codec.stamps import NS_PER_S, seconds_to_ns
from pm5dyn_ros.core import Model
from pm5dyn_ros.pipeline.compute import SampleOutcome
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.lane import make_lane
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, Sample, TWIST
from pm5dyn_ros.pipeline.processor import DynamicsProcessor
from pm5dyn_ros.pipeline.trajectory import TrajectoryOutcome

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


class WireProcessor:
    """Serialized input messages in, serialized output messages out."""

    def __init__(self, model: Model, config: PipelineConfig = PipelineConfig(),
                 log: Optional[Callable[[int, str], None]] = None, fast: bool = True) -> None:
        """
        Create the processor; ``log(level, text)`` receives errors and warnings.

        ``fast`` uses the fast lane when it is built (False: the Python path only).
        """
        self.processor = DynamicsProcessor(model, config)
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
        self._lane: Any = make_lane(model, config, self._encoder) if self._fast else None

    @property
    def fast(self) -> bool:
        """Return True when the fast lane is in use."""
        return self._lane is not None

    def reconfigure(self, model: Model, config: PipelineConfig) -> None:
        """Use a new (validated) model and config from the next message on."""
        self.processor.set_model(model)
        self.processor.set_config(config)
        self._configure_outputs(model, config)

    def handle(self, topic: str, data: bytes) -> Messages:
        """Take the bytes of one input message on ``topic``; return the messages to publish."""
        return self._handlers[topic](data)

    # ------------------------------------------------------------------ inputs

    def _undecodable(self, topic: str, exc: cdr.CdrError) -> Messages:
        rejection = self.processor.reject_message(topic, exc.code, str(exc))
        self._log(ERROR, f'input ignored: {rejection.message}')
        return _NONE

    def pair(self, kind: str, data: bytes) -> Optional[Sample]:
        """
        Decode, check and pair the bytes of a pose, twist or accel (``kind``); no computing.

        Returns the sample it completes, if any (the replay computes samples in batches).
        """
        lane = self._lane
        if lane is not None:
            part = lane.part(data, _COUNTS[kind])
            if part is not None:
                self.processor.counters.lane_decoded += 1
                return self.processor.pair_checked(kind, *part)
        try:
            decoded = _DECODERS[kind](data)
        except cdr.CdrError as exc:
            self._undecodable(_TOPICS[kind], exc)
            return None
        return self.processor.pair(kind, decoded)

    def add_wrench(self, data: bytes) -> Optional[cdr.StampedValues]:
        """Take the bytes of an external wrench; return it if accepted (else it is logged)."""
        lane = self._lane
        part = None if lane is None else lane.part(data, 6)
        if part is not None:
            wrench = _new(cdr.StampedValues, part)
            self.processor.counters.lane_decoded += 1
            rejection = self.processor.add_checked_wrench(*part)
        else:
            try:
                wrench = cdr.decode_wrench_stamped(data)
            except cdr.CdrError as exc:
                self._undecodable(topics.EXTERNAL_WRENCH, exc)
                return None
            rejection = self.processor.add_wrench(wrench)
        if rejection is not None:
            self._log(ERROR, f'external wrench ignored: {rejection.message}')
            return None
        return wrench

    def _wrench(self, data: bytes) -> Messages:
        self.add_wrench(data)
        return _NONE

    def _trajectory(self, data: bytes) -> Messages:
        lane = self._lane
        if lane is not None:
            start = time.perf_counter_ns()
            decoded = lane.decode(data)
            if decoded is not None:
                count, first, second, last = decoded
                proc = self.processor
                proc.counters.lane_decoded += 1
                proc.observe_trajectory(first, second, last)
                load = proc.wrenches.take_uniform(first, last)
                out = None if load is None else lane.points(*load)
                if out is not None:
                    proc.accept_points(count, start, out[2])
                    proc.counters.lane_computed += 1
                    return [(topics.JOINT_TRAJECTORY, out[0]),
                            (topics.CONSTRAINT_TORQUE_TRAJECTORY, out[1])]
                return self.trajectory_messages(proc.process_trajectory(
                    self._decode_trajectory(data), start))
        try:
            rows = self._decode_trajectory(data)
        except cdr.CdrError as exc:
            return self._undecodable(topics.DESIRED_TRAJECTORY, exc)
        return self.trajectory_messages(self.processor.add_trajectory(rows))

    def _decode_trajectory(self, data: bytes) -> cdr.TrajectoryRows:
        return cdr.decode_multidof_trajectory(data, self.processor.config.platform_joint)

    def _complete(self, sample: Optional[Sample]) -> Messages:
        """Compute a sample that a part completed (the fast lane first)."""
        if sample is None:
            return _NONE
        lane = self._lane
        if lane is not None:
            start = time.perf_counter_ns()
            proc = self.processor
            motion = proc.motion(sample)
            stamp = sample.stamp_ns
            load = None if motion is None else proc.wrenches.take_uniform(stamp, stamp)
            out = None if load is None else lane.sample(stamp, self._sample_tfs_ns, motion,
                                                        load)
            if out is not None:
                proc.accept_sample(start, out[5])
                proc.counters.lane_computed += 1
                messages = [(topics.FORCES, out[0]), (topics.JOINT_STATE, out[1]),
                            (topics.CONSTRAINT_TORQUE, out[2]),
                            (topics.CONSTRAINT_TORQUE_SCALAR, out[3])]
                if out[4] is not None:
                    messages.append((topics.JOINT_TRAJECTORY, out[4]))
                return messages
        return self._sample(self.processor.process(sample))

    # ------------------------------------------------------------------ outputs

    def _sample(self, outcome: Optional[SampleOutcome]) -> Messages:
        """Return the four (five) messages of a computed three-topic sample."""
        if outcome is None:
            return _NONE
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
        cfg = self.processor.config
        if cfg.publish_joint_trajectory:
            sec, nanosec = divmod(seconds_to_ns(cfg.trajectory_time_from_start), NS_PER_S)
            out.append((topics.JOINT_TRAJECTORY, enc.joint_trajectory(
                stamp, [sec], [nanosec], [l], [ld], [row[26:31]], [f])))
        return out

    def trajectory_messages(self, outcome: TrajectoryOutcome) -> Messages:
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
