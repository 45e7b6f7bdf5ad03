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
"""Replay a recorded bag through the dynamics: bag -> pairing -> batch core -> outputs.

Messages go to the node's own ``pipeline.DynamicsProcessor`` one at a time in bag order
(conversion, pairing, the wrench rule); complete samples are computed ``chunk`` at a time
by its batch path (``process_samples``: the node's rules and rejection codes, one
``inverse_dynamics_batch`` call) and written to the output bag (the node's output topics
and types, header stamps preserved), the CSV and the plot recorder, so memory stays
bounded however long the bag is.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from pm5dyn_ros import messages
from pm5dyn_ros.bagio import BagReader, BagWriter, CorruptBagError, prepare_output, Storage
from pm5dyn_ros.bagtopics import (
    BagTopics, INPUTS, OUTPUTS, TRAJECTORY_INPUT, TRAJECTORY_OUTPUTS,
)
from pm5dyn_ros.cdrbatch import output_values, OutputEncoder
from pm5dyn_ros.core import default_model, Model
from pm5dyn_ros.csvout import CsvWriter
from pm5dyn_ros.pairing import ACCEL, POSE, Sample, TWIST, WrenchLookup
from pm5dyn_ros.pipeline import (
    BatchOutcome, DynamicsProcessor, PipelineConfig, TrajectoryOutcome,
)
from pm5dyn_ros.plots import plot_forces, SeriesRecorder
from pm5dyn_ros.summary import ReplaySummary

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
    """The open outputs of one replay, fed chunk by chunk."""

    def __init__(self, options: ReplayOptions, outputs: ReplayOutputs,
                 bag: Optional[BagWriter], csv: Optional[CsvWriter], motion: bool,
                 trajectory: bool) -> None:
        """Open the outputs: the three-topic outputs if ``motion``, trajectory ones if so."""
        self.options = options
        self.bag = bag
        self.csv = csv
        self.series = SeriesRecorder() if outputs.plot is not None else None
        self.encoder = None
        if bag is not None:
            types = messages.MessageTypes.from_rosbags(bag.typestore)
            self.encoder = OutputEncoder(bag.typestore, messages.OutputBuilder(
                types, options.config.joint_names, options.config.base_frame))
            self.out_topics = [options.topics[n] for n in OUTPUTS]
            self.trajectory_topics = [options.topics[n] for n in TRAJECTORY_OUTPUTS]
            names = (OUTPUTS if motion else ()) + (TRAJECTORY_OUTPUTS if trajectory else ())
            for name, msgtype in options.topics.types(names).items():
                bag.add_topic(name, msgtype)
        self.origin_ns: Optional[int] = None

    def write(self, outcome: BatchOutcome, times: np.ndarray, summary: ReplaySummary) -> None:
        """Write the accepted samples of one batch (bag times ``times``) everywhere."""
        good = outcome.good
        stamps, times, x = outcome.times_ns[good], times[good], outcome.x[good]
        res = _subset(outcome.result, good)
        self._record(stamps, x, res, summary)
        if self.bag is not None and len(stamps):
            assert self.encoder is not None
            encoded = self.encoder.encode(stamps, output_values(res))
            write = self.bag.write_raw
            for t, *raw in zip(times.tolist(), *encoded):
                for topic, data in zip(self.out_topics, raw):
                    write(topic, t, data)

    def write_trajectory(self, outcome: TrajectoryOutcome, time_ns: int,
                         summary: ReplaySummary) -> None:
        """Write what the node publishes for one desired_trajectory message (bag time)."""
        if outcome.outputs is None:
            return
        if self.bag is not None:
            self.bag.write(self.trajectory_topics[0], time_ns, outcome.outputs.joint_trajectory)
            self.bag.write(self.trajectory_topics[1], time_ns,
                           outcome.outputs.constraint_torque_trajectory)
        rows = np.array(outcome.published, dtype=np.int64)
        assert outcome.result is not None and outcome.x is not None
        res = outcome.result
        if np.ndim(res.tau_c) == 0:  # a one-point message: the one-sample result
            res = type(res)(**{name: np.asarray(getattr(res, name))[None]
                               for name in res.__dataclass_fields__})
        self._record(np.array(outcome.point_times_ns, dtype=np.int64)[rows], outcome.x[rows],
                     _subset(res, rows), summary)

    def _record(self, stamps: np.ndarray, x: np.ndarray, res: Any,
                summary: ReplaySummary) -> None:
        """Account for accepted samples in the summary, the CSV and the plot."""
        summary.add_results(stamps, res)
        if len(stamps) == 0:
            return
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        if self.csv is not None:
            self.csv.write(stamps, x, res)
        if self.series is not None:
            self.series.add((stamps - self.origin_ns) * 1e-9, res.f, res.tau_c)


def _subset(res: Any, keep: np.ndarray) -> Any:
    """Return the rows ``keep`` of a batch ``DynamicsResult``."""
    return type(res)(**{name: np.asarray(getattr(res, name))[keep]
                        for name in res.__dataclass_fields__})


def _compute(processor: DynamicsProcessor, pending: _Pending, sinks: _Sinks,
             summary: ReplaySummary) -> None:
    """Compute the pending samples with the node's batch path, write them, clear them."""
    if pending.samples:
        outcome = processor.process_samples(pending.samples,
                                            processor.wrench_batch(pending.wrenches))
        sinks.write(outcome, np.array(pending.times, dtype=np.int64), summary)
    pending.clear()


def describe_wrench(first: Optional[messages.WrenchSample], constant: bool) -> str:
    """Return a plot title fragment for the external load seen in a replay."""
    if first is None:
        return 'no external wrench'
    if not constant:
        return f'time-varying external wrench (frame {first.frame_id})'
    force = ', '.join(f'{v:g}' for v in first.force)
    torque = ', '.join(f'{v:g}' for v in first.torque)
    return f'external wrench F = ({force}) N, M = ({torque}) N m in {first.frame_id}'


@dataclass
class _WrenchSeen:
    """The first accepted external wrench of a replay and whether every later one equals it."""

    first: Optional[messages.WrenchSample] = None
    constant: bool = True

    def add(self, msg: Any) -> None:
        """Take an accepted WrenchStamped message."""
        if self.first is not None and not self.constant:
            return
        wrench = messages.wrench_from_msg(msg)
        if self.first is None:
            self.first = wrench
        elif (wrench.force, wrench.torque, wrench.frame_id) != (
                self.first.force, self.first.torque, self.first.frame_id):
            self.constant = False


def replay(in_bag: Path, options: ReplayOptions, outputs: ReplayOutputs,
           progress: Optional[Callable[[int, int], None]] = None) -> ReplaySummary:
    """Replay ``in_bag``; return the summary.

    On a corrupt or truncated input, everything computed before the damage is written and
    closed properly, then ``CorruptBagError`` is raised with ``summary`` attached.
    """
    topics = options.topics
    for path in (outputs.bag, outputs.csv, outputs.plot):
        if path is not None:
            prepare_output(path, outputs.force)
    summary = ReplaySummary()
    with BagReader(in_bag) as reader:
        have = reader.topics()
        motion = topics.types(INPUTS[:3])
        trajectory = topics[TRAJECTORY_INPUT] in have
        if trajectory:  # then the three topics are optional
            motion = {name: msgtype for name, msgtype in motion.items() if name in have}
            reader.require(topics.types([TRAJECTORY_INPUT]))
        reader.require(motion)
        wanted = dict(motion, **(topics.types([TRAJECTORY_INPUT]) if trajectory else {}))
        wrench_topic = topics['external_wrench']
        if wrench_topic in reader.topics():
            reader.require(topics.types(['external_wrench']))
            wanted[wrench_topic] = topics.types(['external_wrench'])[wrench_topic]
        total = reader.message_count(wanted)
        storage = outputs.storage or reader.storage
        error: Optional[CorruptBagError] = None
        seen = _WrenchSeen()
        with ExitStack() as stack:
            bag = (stack.enter_context(BagWriter(outputs.bag, storage, force=outputs.force))
                   if outputs.bag else None)
            csv = stack.enter_context(CsvWriter(outputs.csv)) if outputs.csv else None
            sinks = _Sinks(options, outputs, bag, csv, len(motion) == 3, trajectory)
            try:
                _run(reader, wanted, options, summary, sinks, seen, total, progress)
            except CorruptBagError as exc:
                summary.error = str(exc)
                error = exc
    if outputs.plot is not None and sinks.series is not None:
        t, f, tau = sinks.series.arrays()
        title = outputs.title or ('pm5dyn replay of ' + in_bag.name + ': '
                                  + describe_wrench(seen.first, seen.constant))
        plot_forces(outputs.plot, t, f, tau, title)
    if error is not None:
        error.summary = summary  # type: ignore[attr-defined]
        raise error
    return summary


def _run(reader: BagReader, wanted: Dict[str, str], options: ReplayOptions,
         summary: ReplaySummary, sinks: _Sinks, seen: _WrenchSeen, total: int,
         progress: Optional[Callable[[int, int], None]]) -> None:
    """Feed every message to the node's processor in bag order, computing chunk by chunk."""
    topics = options.topics
    kinds = {topics['desired_pose']: POSE, topics['desired_twist']: TWIST,
             topics['desired_accel']: ACCEL}
    wrench_topic = topics['external_wrench']
    trajectory_topic = topics[TRAJECTORY_INPUT]
    processor = DynamicsProcessor(options.model, options.config,
                                  messages.MessageTypes.from_rosbags(reader.typestore))
    pending = _Pending()
    counts = {name: 0 for name in wanted}
    summary.messages = counts
    done = 0
    try:
        for item in reader.messages(wanted):
            counts[item.topic] += 1
            done += 1
            if item.topic == wrench_topic:
                if processor.add_wrench(item.msg) is None:
                    seen.add(item.msg)
                continue
            if item.topic == trajectory_topic:
                sinks.write_trajectory(processor.add_trajectory(item.msg), item.time_ns,
                                       summary)
                continue
            sample = processor.pair(kinds[item.topic], item.msg)
            if sample is None:
                continue
            pending.samples.append(sample)
            pending.wrenches.append(processor.wrench_for(sample.stamp_ns))
            pending.times.append(item.time_ns)
            if len(pending.samples) >= options.chunk:
                _compute(processor, pending, sinks, summary)
                if progress is not None:
                    progress(done, total)
    finally:
        processor.flush()
        _compute(processor, pending, sinks, summary)
        summary.take_counts(processor.stats())
        if progress is not None:
            progress(done, total)
