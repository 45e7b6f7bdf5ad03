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
Replay a recorded bag through the node's pipeline: bag -> decode -> rules -> outputs.

Every message is decoded from its stored bytes (``codec``) and fed to the node's own
``DynamicsEngine`` in bag order (checks, pairing, the wrench rule); complete
three-topic samples are computed ``chunk`` at a time by its batch path
(``process_samples``: the node's rules and rejection codes, one kernel call) and
desired_trajectory messages one by one (``add_trajectory``). The outputs go to the output
bag (the node's output topics and types, header stamps preserved), the CSV and the plot
recorder, so memory stays bounded however long the bag is.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.values import StampedValues
from pm5dyn_ros.core import default_model, DynamicsResult, Model
from pm5dyn_ros.offline.bagio import (
    BagReader, BagWriter, CorruptBagError, make_folder, prepare_bag_output, prepare_output,
)
from pm5dyn_ros.offline.bagio import Storage
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.offline.csvout import CsvWriter
from pm5dyn_ros.offline.plots import plot_forces, plot_format, SeriesRecorder
from pm5dyn_ros.offline.rejections import Rejections
from pm5dyn_ros.offline.summary import ReplaySummary
from pm5dyn_ros.pipeline import BatchOutcome, Counters, PipelineConfig
from pm5dyn_ros.pipeline import TrajectoryOutcome
from pm5dyn_ros.pipeline.bytes_processor import BytesProcessor, Messages
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, Sample, TWIST
from pm5dyn_ros.pipeline.rules import result_rows
from pm5dyn_ros.pipeline.topics import (
    DESIRED_TRAJECTORY, EXTERNAL_WRENCH, MOTION_INPUTS, SAMPLE_OUTPUTS, TRAJECTORY_OUTPUTS,
)
from pm5dyn_ros.pipeline.wrench import WrenchLookup

#: Samples computed per batch.
CHUNK = 4096


@dataclass(frozen=True)
class ReplayOptions:
    """How to pair and compute: the model, bag topics and the node's own parameters."""

    model: Model = field(default_factory=default_model)
    topics: BagTopics = field(default_factory=BagTopics)
    config: PipelineConfig = field(default_factory=PipelineConfig)
    chunk: int = CHUNK


@dataclass(frozen=True)
class ReplayOutputs:
    """Where the results go; None skips that output."""

    bag: Optional[Path] = None
    csv: Optional[Path] = None
    plot: Optional[Path] = None
    storage: Optional[Storage] = None   # None: the input bag's storage
    title: Optional[str] = None         # plot title; None: described from the wrench
    rejections: Optional[Path] = None   # CSV of every rejected input (offline/rejections.py)
    force: bool = False


@dataclass
class _Pending:
    """Paired samples waiting for the next batch: the sample, its wrench, its bag time."""

    samples: List[Sample] = field(default_factory=list)
    wrenches: List[WrenchLookup] = field(default_factory=list)
    times: List[int] = field(default_factory=list)

    def clear(self) -> None:
        """Forget every pending sample."""
        self.samples.clear()
        self.wrenches.clear()
        self.times.clear()


class _Sinks:
    """The open outputs of one replay, fed batch by batch."""

    def __init__(self, options: ReplayOptions, outputs: ReplayOutputs,
                 bag: Optional[BagWriter], csv: Optional[CsvWriter], rejections: Rejections,
                 motion: bool, trajectory: bool) -> None:
        """Open the outputs: the three-topic outputs if ``motion``, trajectory ones if so."""
        self.bag = bag
        self.csv = csv
        self.rejections = rejections
        self.series = SeriesRecorder() if outputs.plot is not None else None
        cfg = options.config
        self.encoder = cdr.OutputEncoder(cfg.joint_names, cfg.base_frame, cfg.constraint_joint)
        self.topics = options.topics
        self.sample_topics = [options.topics[n] for n in SAMPLE_OUTPUTS]
        if bag is not None:
            names = (SAMPLE_OUTPUTS if motion else ()) + (TRAJECTORY_OUTPUTS if trajectory
                                                          else ())
            for name, msgtype in options.topics.types(names).items():
                bag.add_topic(name, msgtype)
        self.origin_ns: Optional[int] = None

    def write(self, outcome: BatchOutcome, times: np.ndarray, summary: ReplaySummary) -> None:
        """Write the accepted samples of one batch (bag times ``times``) everywhere."""
        for r in outcome.rejections:
            assert r.index is not None
            self.rejections.add(int(outcome.times_ns[r.index]), int(times[r.index]), 'sample',
                                r.code, r.message)
        self.rejections.flush()
        good = outcome.good
        stamps, times, x = outcome.times_ns[good], times[good], outcome.x[good]
        res = result_rows(outcome.computed.result(), good)
        self._record(stamps, x, res, summary, outcome.computed.task[good])
        if self.bag is not None and len(stamps):
            self.bag.write_rows(self.sample_topics, times, self.encoder.sample_records(
                stamps, res.f, res.l, res.ld, res.tau_c, res.tau_c_vec))

    def write_trajectory(self, outcome: TrajectoryOutcome, messages: Messages, time_ns: int,
                         summary: ReplaySummary) -> None:
        """Write what the node publishes for one desired_trajectory message (bag time)."""
        topic = self.topics[DESIRED_TRAJECTORY]
        for r in outcome.rejections:
            point = (outcome.point_times_ns[r.index] if r.index is not None
                     and r.index < len(outcome.point_times_ns) else outcome.stamp_ns)
            self.rejections.add(int(point), time_ns, topic, r.code, r.message)
        self.rejections.flush()
        if not outcome.published:
            return
        if self.bag is not None:
            for name, data in messages:
                self.bag.write_raw(self.topics[name], time_ns, data)
        rows = np.array(outcome.published, dtype=np.int64)
        assert outcome.x is not None
        assert outcome.computed is not None
        self._record(np.array(outcome.point_times_ns, dtype=np.int64)[rows], outcome.x[rows],
                     outcome.published_result(), summary, outcome.computed.task[rows])

    def _record(self, stamps: np.ndarray, x: np.ndarray, res: DynamicsResult,
                summary: ReplaySummary, task: np.ndarray) -> None:
        """Account for accepted samples (task rows ``task``) in summary, CSV and plot."""
        summary.add_results(stamps, res, task)
        if len(stamps) == 0:
            return
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        if self.csv is not None:
            self.csv.write(stamps, x, res)
        if self.series is not None:
            self.series.add((stamps - self.origin_ns) * 1e-9, res.f, res.tau_c)


def _compute(processor: BytesProcessor, pending: _Pending, sinks: _Sinks,
             summary: ReplaySummary) -> None:
    """Compute the pending samples with the node's batch path, write them, clear them."""
    if pending.samples:
        outcome = processor.process_samples(pending.samples, pending.wrenches)
        sinks.write(outcome, np.array(pending.times, dtype=np.int64), summary)
    pending.clear()


def describe_wrench(first: Optional[StampedValues], constant: bool) -> str:
    """Return a plot title fragment for the external load seen in a replay."""
    if first is None:
        return 'no external wrench'
    if not constant:
        return f'time-varying external wrench (frame {first.frame_id})'
    force = ', '.join(f'{v:g}' for v in first.values[0:3])
    torque = ', '.join(f'{v:g}' for v in first.values[3:6])
    return f'external wrench F = ({force}) N, M = ({torque}) N m in {first.frame_id}'


@dataclass
class _WrenchSeen:
    """The first accepted external wrench of a replay and whether every later one equals it."""

    first: Optional[StampedValues] = None
    constant: bool = True

    def add(self, wrench: StampedValues) -> None:
        """Take an accepted external wrench."""
        if self.first is None:
            self.first = wrench
        elif (wrench.values, wrench.frame_id) != (self.first.values, self.first.frame_id):
            self.constant = False


def replay(in_bag: Path, options: ReplayOptions, outputs: ReplayOutputs,
           progress: Optional[Callable[[int, int], None]] = None) -> ReplaySummary:
    """
    Replay ``in_bag``; return the summary.

    On a corrupt or truncated input, everything computed before the damage is written and
    closed properly, then ``CorruptBagError`` is raised with ``summary`` attached.
    """
    topics = options.topics
    if outputs.bag is not None:
        prepare_bag_output(outputs.bag, outputs.force)
    if outputs.plot is not None:
        plot_format(outputs.plot)  # a wrong suffix fails now, not after the computing
    for path in (outputs.csv, outputs.plot, outputs.rejections):
        if path is not None:
            prepare_output(path, outputs.force)
    summary = ReplaySummary.for_model(options.model)
    with BagReader(in_bag) as reader:
        have = reader.topics()
        motion = topics.types(MOTION_INPUTS)
        trajectory = topics[DESIRED_TRAJECTORY] in have
        if trajectory:  # then the three topics are optional
            motion = {name: msgtype for name, msgtype in motion.items() if name in have}
            reader.require(topics.types([DESIRED_TRAJECTORY]))
        reader.require(motion)
        wanted = dict(motion, **(topics.types([DESIRED_TRAJECTORY]) if trajectory else {}))
        if topics[EXTERNAL_WRENCH] in have:
            reader.require(topics.types([EXTERNAL_WRENCH]))
            wanted.update(topics.types([EXTERNAL_WRENCH]))
        total = reader.message_count(wanted)
        storage = outputs.storage or reader.storage
        for path in (outputs.csv, outputs.plot, outputs.rejections):
            if path is not None:  # checked above; made now that the input is good
                make_folder(path)
        error: Optional[CorruptBagError] = None
        seen = _WrenchSeen()
        with ExitStack() as stack:
            bag = (stack.enter_context(BagWriter(outputs.bag, storage, force=outputs.force))
                   if outputs.bag else None)
            csv = stack.enter_context(CsvWriter(outputs.csv)) if outputs.csv else None
            rejections = stack.enter_context(Rejections(outputs.rejections))
            summary.rejections = rejections
            sinks = _Sinks(options, outputs, bag, csv, rejections, len(motion) == 3,
                           trajectory)
            try:
                _run(reader, wanted, options, summary, sinks, seen, total, progress)
            except CorruptBagError as exc:
                summary.error = str(exc)
                error = exc
    if outputs.plot is not None and sinks.series is not None:
        t, f, tau = sinks.series.arrays()
        title = outputs.title or ('pm5dyn replay of ' + in_bag.name + ': '
                                  + describe_wrench(seen.first, seen.constant))
        plot_forces(outputs.plot, t, f, tau, title, summary.limits)
    if error is not None:
        error.summary = summary  # type: ignore[attr-defined]
        raise error
    return summary


def _run(reader: BagReader, wanted: Dict[str, str], options: ReplayOptions,
         summary: ReplaySummary, sinks: _Sinks, seen: _WrenchSeen, total: int,
         progress: Optional[Callable[[int, int], None]]) -> None:
    """Feed every message to the node's processor in bag order, computing chunk by chunk."""
    topics = options.topics
    kinds = {topics[name]: kind for name, kind in zip(MOTION_INPUTS, (POSE, TWIST, ACCEL))}
    wrench_topic = topics[EXTERNAL_WRENCH]
    wire = BytesProcessor(options.model, options.config)
    processor = wire
    pending = _Pending()
    counts = dict.fromkeys(wanted, 0)
    summary.messages = counts
    pair, add_wrench, take_wrench = wire.pair, wire.store_wrench, processor.take_wrench
    samples, wrenches, times = pending.samples, pending.wrenches, pending.times
    chunk = options.chunk
    counters = processor.counters
    try:
        for batch in reader.raw_batches(wanted):
            for topic, time_ns, data in batch:
                counts[topic] += 1
                kind = kinds.get(topic)
                if kind is not None:
                    noted = counters.rejections_noted
                    sample = pair(kind, data)
                    if sample is None:
                        if counters.rejections_noted != noted:  # bytes that do not decode
                            _note_last(sinks.rejections, counters, None, time_ns, topic)
                        continue
                    samples.append(sample)
                    wrenches.append(take_wrench(sample.stamp_ns))
                    times.append(time_ns)
                    if len(samples) >= chunk:
                        _compute(processor, pending, sinks, summary)
                        if progress is not None:
                            progress(sum(counts.values()), total)
                elif topic == wrench_topic:
                    wrench = add_wrench(data)
                    if wrench is not None:
                        seen.add(wrench)
                    else:
                        _note_last(sinks.rejections, counters, _wrench_stamp(data), time_ns,
                                   topic)
                else:  # the trajectory topic
                    _trajectory(wire, sinks, summary, data, time_ns)
    finally:
        processor.flush()
        _compute(processor, pending, sinks, summary)
        summary.counts = processor.stats()
        if progress is not None:
            progress(sum(counts.values()), total)


def _trajectory(wire: BytesProcessor, sinks: _Sinks, summary: ReplaySummary, data: bytes,
                time_ns: int) -> None:
    """Compute and write one desired_trajectory message (bag time ``time_ns``)."""
    outcome, messages = wire.add_trajectory(data)
    if outcome is None:  # bytes that do not decode: counted, and listed here
        _note_last(sinks.rejections, wire.counters, None, time_ns,
                   sinks.topics[DESIRED_TRAJECTORY])
        return
    sinks.write_trajectory(outcome, messages, time_ns, summary)


def _note_last(rejections: Rejections, counters: Counters, stamp_ns: Optional[int],
               time_ns: int, topic: str) -> None:
    """Record the rejection the counters noted last (a wrench, or bytes that lie)."""
    rejections.add(stamp_ns, time_ns, topic, counters.last_rejection_code,
                   counters.last_rejection)


def _wrench_stamp(data: bytes) -> Optional[int]:
    """Return a rejected wrench's header stamp, None when its bytes do not decode."""
    try:
        return cdr.decode_wrench_stamped(data).stamp_ns
    except cdr.CdrError:
        return None
