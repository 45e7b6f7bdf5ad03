# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""Replay a recorded bag through the dynamics: bag -> pairing -> batch core -> outputs.

Messages are converted and paired exactly as the live node does (``messages`` and
``pairing``, the node's own code, fed one message at a time in bag order); complete
samples are computed ``chunk`` at a time with ``inverse_dynamics_batch`` and written to
the output bag (the node's output topics and types, header stamps preserved), the CSV and
the plot recorder, so memory stays bounded however long the bag is.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional

import numpy as np

from pm5dyn_ros import messages
from pm5dyn_ros.bagio import BagReader, BagWriter, CorruptBagError, prepare_output, Storage
from pm5dyn_ros.bagtopics import BagTopics, INPUTS, OUTPUTS
from pm5dyn_ros.core import inverse_dynamics_batch, Model, WrenchFrame
from pm5dyn_ros.core.kinematics import task_from_platform
from pm5dyn_ros.csvout import CsvWriter
from pm5dyn_ros.pairing import ACCEL, POSE, Sample, StampSynchronizer, TWIST, WrenchTracker
from pm5dyn_ros.pipeline import PipelineConfig
from pm5dyn_ros.plots import plot_forces, SeriesRecorder
from pm5dyn_ros.summary import ReplaySummary, status_reasons

#: Samples computed per batch.
CHUNK = 4096


@dataclass(frozen=True)
class ReplayOptions:
    """How to pair and compute: the model, bag topics and the node's own parameters."""

    model: Model = field(default_factory=Model.default)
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


class _Row(NamedTuple):
    """One sample of a batch result, in the shape ``OutputBuilder.build`` reads."""

    f: np.ndarray
    l: np.ndarray  # noqa: E741 (the spec's name for leg lengths)
    ld: np.ndarray
    ldd: np.ndarray
    tau_c: float
    tau_c_vec: np.ndarray


@dataclass
class _Pending:
    """Paired samples waiting for the next batch."""

    samples: List[Sample] = field(default_factory=list)
    wrenches: List[Any] = field(default_factory=list)
    times: List[int] = field(default_factory=list)


class _Sinks:
    """The open outputs of one replay, fed chunk by chunk."""

    def __init__(self, options: ReplayOptions, outputs: ReplayOutputs,
                 bag: Optional[BagWriter], csv: Optional[CsvWriter]) -> None:
        self.options = options
        self.bag = bag
        self.csv = csv
        self.series = SeriesRecorder() if outputs.plot is not None else None
        self.builder = None
        if bag is not None:
            types = messages.MessageTypes.from_rosbags(bag.typestore)
            self.builder = messages.OutputBuilder(types, options.config.joint_names,
                                                  options.config.base_frame)
            self.out_topics = [options.topics[n] for n in OUTPUTS]
            for name, msgtype in options.topics.types(OUTPUTS).items():
                bag.add_topic(name, msgtype)
        self.origin_ns: Optional[int] = None

    def write(self, stamps: np.ndarray, times: np.ndarray, x: np.ndarray, res: Any) -> None:
        """Write one chunk of valid samples to every open output."""
        if len(stamps) == 0:
            return
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        if self.bag is not None:
            assert self.builder is not None
            topics = self.out_topics
            tau = np.asarray(res.tau_c)
            for i in range(len(stamps)):
                out = self.builder.build(int(stamps[i]), _Row(
                    res.f[i], res.l[i], res.ld[i], res.ldd[i], float(tau[i]),
                    res.tau_c_vec[i]))
                t = int(times[i])
                self.bag.write(topics[0], t, out.forces)
                self.bag.write(topics[1], t, out.joint_state)
                self.bag.write(topics[2], t, out.constraint_torque)
                self.bag.write(topics[3], t, out.constraint_torque_scalar)
        if self.csv is not None:
            self.csv.write(stamps, x, res)
        if self.series is not None:
            self.series.add((stamps - self.origin_ns) * 1e-9, res.f, res.tau_c)


def _subset(res: Any, keep: np.ndarray) -> Any:
    """Return the rows ``keep`` of a batch ``DynamicsResult``."""
    return type(res)(**{name: np.asarray(getattr(res, name))[keep]
                        for name in res.__dataclass_fields__})


class _Computer:
    """Turn paired samples into task states and wrenches, compute, and account for them.

    ADAPTER: the node's ``pipeline.DynamicsProcessor`` applies these rules (frame ids,
    wrench frame, yaw rule) one sample at a time with the single-sample core; until it
    offers a batch entry point, the replay applies the same rules, with the same
    ``PipelineConfig``, to a chunk computed with the batch core.
    """

    def __init__(self, options: ReplayOptions, summary: ReplaySummary, sinks: _Sinks) -> None:
        self.options = options
        self.summary = summary
        self.sinks = sinks
        self.frames = {options.config.base_frame: WrenchFrame.BASE,
                       options.config.platform_frame: WrenchFrame.PLATFORM}

    def compute(self, pending: _Pending) -> None:
        """Compute and write every pending sample, then clear ``pending``."""
        good: List[int] = []
        frames: List[WrenchFrame] = []
        for i, (sample, wrench) in enumerate(zip(pending.samples, pending.wrenches)):
            reason = self._reject_reason(sample, wrench)
            if reason is not None:
                self.summary.rejected[reason] += 1
                continue
            good.append(i)
            frames.append(WrenchFrame.BASE if wrench is None else self.frames[wrench.frame_id])
        n = len(good)
        if n:
            self._compute(pending, good, frames)
        pending.samples.clear()
        pending.wrenches.clear()
        pending.times.clear()

    def _reject_reason(self, sample: Sample, wrench: Any) -> Optional[str]:
        for part in (sample.pose, sample.twist, sample.accel):
            if isinstance(part, messages.MessageError):
                return part.code.replace('_', ' ')
            if part.frame_id != self.options.config.base_frame:
                return 'unknown frame_id'
        if wrench is not None and wrench.frame_id not in self.frames:
            return 'unknown wrench frame_id'
        return None

    def _compute(self, pending: _Pending, good: List[int], frames: List[WrenchFrame]) -> None:
        samples = [pending.samples[i] for i in good]
        stamps = np.array([s.stamp_ns for s in samples], dtype=np.int64)
        times = np.array([pending.times[i] for i in good], dtype=np.int64)
        pos = np.array([s.pose.position for s in samples])
        quat = np.array([s.pose.orientation for s in samples])
        vel = np.array([s.twist.linear for s in samples])
        omega = np.array([s.twist.angular for s in samples])
        acc = np.array([s.accel.linear for s in samples])
        omega_d = np.array([s.accel.angular for s in samples])
        wrenches = [pending.wrenches[i] for i in good]
        force = np.array([(0.0, 0.0, 0.0) if w is None else w.force for w in wrenches])
        moment = np.array([(0.0, 0.0, 0.0) if w is None else w.torque for w in wrenches])
        task = task_from_platform(tuple(pos.T), tuple(quat.T), tuple(vel.T), tuple(omega.T),
                                  tuple(acc.T), tuple(omega_d.T))
        x, xd, xdd = (np.column_stack(a) for a in (task.x, task.xd, task.xdd))
        frame_arr = np.array([f is WrenchFrame.PLATFORM for f in frames])
        status = np.zeros(len(samples), dtype=np.int64)
        results: Dict[bool, Any] = {}
        for platform in (False, True):
            sel = frame_arr == platform
            if sel.any():
                frame = WrenchFrame.PLATFORM if platform else WrenchFrame.BASE
                results[platform] = (sel, inverse_dynamics_batch(
                    self.options.model, x[sel], xd[sel], xdd[sel], force[sel], moment[sel],
                    frame))
        res = _merge(results, len(samples))
        status = np.asarray(res.status, dtype=np.int64)
        self.summary.rejected.update(status_reasons(status))
        ok = status == 0
        cfg = self.options.config
        d_gamma = (np.asarray(task.gamma_cmd) - res.gamma + np.pi) % (2.0 * np.pi) - np.pi
        d_rate = np.asarray(task.gamma_d_cmd) - res.gamma_d
        yaw_bad = ok & ((np.abs(d_gamma) > cfg.yaw_tolerance)
                        | (np.abs(d_rate) > cfg.yaw_rate_tolerance))
        if yaw_bad.any():
            if cfg.strict_yaw:
                self.summary.rejected['yaw disagrees with the UPU constraint (strict)'] += int(
                    yaw_bad.sum())
                ok &= ~yaw_bad
            else:
                self.summary.yaw_warnings += int(yaw_bad.sum())
        valid = _subset(res, ok)
        self.summary.add_results(stamps[ok], valid)
        self.sinks.write(stamps[ok], times[ok], x[ok], valid)


def _merge(results: Dict[bool, Any], n: int) -> Any:
    """Return one batch result from the per-wrench-frame batches, in sample order."""
    if len(results) == 1:
        return next(iter(results.values()))[1]
    parts = list(results.values())
    template = parts[0][1]
    merged = {}
    for name in template.__dataclass_fields__:
        first = np.asarray(getattr(template, name))
        out = np.empty((n,) + first.shape[1:], dtype=first.dtype)
        for sel, res in parts:
            out[sel] = np.asarray(getattr(res, name))
        merged[name] = out
    return type(template)(**merged)


def describe_wrench(first: Any, constant: bool) -> str:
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
    """The first external wrench of a replay and whether every later one equals it."""

    first: Any = None
    constant: bool = True

    def add(self, wrench: Any) -> None:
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
        required = topics.types(INPUTS[:3])
        reader.require(required)
        wanted = dict(required)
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
            sinks = _Sinks(options, outputs, bag, csv)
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
    """Feed every message to the pairing in bag order, computing chunk by chunk."""
    topics = options.topics
    kinds = {topics['desired_pose']: POSE, topics['desired_twist']: TWIST,
             topics['desired_accel']: ACCEL}
    wrench_topic = topics['external_wrench']
    cfg = options.config
    sync = StampSynchronizer(messages.seconds_to_ns(cfg.sync_tolerance), cfg.queue_size)
    tracker = WrenchTracker(messages.seconds_to_ns(cfg.wrench_timeout))
    computer = _Computer(options, summary, sinks)
    pending = _Pending()
    counts = {name: 0 for name in wanted}
    summary.messages = counts
    tol = cfg.quaternion_tolerance
    convert = {POSE: lambda m: messages.pose_from_msg(m, tol),
               TWIST: messages.twist_from_msg, ACCEL: messages.accel_from_msg}
    done = 0
    try:
        for item in reader.messages(wanted):
            counts[item.topic] += 1
            done += 1
            stamp = messages.stamp_to_ns(item.msg.header.stamp)
            if item.topic == wrench_topic:
                try:
                    wrench = messages.wrench_from_msg(item.msg)
                except messages.MessageError as exc:
                    summary.rejected['external wrench: ' + exc.code.replace('_', ' ')] += 1
                    continue
                seen.add(wrench)
                tracker.add(stamp, wrench)
                continue
            kind = kinds[item.topic]
            try:
                part: Any = convert[kind](item.msg)
            except messages.MessageError as exc:
                part = exc
            sample = sync.add(kind, stamp, part)
            if sample is None:
                continue
            lookup = tracker.lookup(sample.stamp_ns)
            pending.samples.append(sample)
            pending.wrenches.append(lookup.wrench)
            pending.times.append(item.time_ns)
            if len(pending.samples) >= options.chunk:
                computer.compute(pending)
                if progress is not None:
                    progress(done, total)
    finally:
        sync.flush()
        computer.compute(pending)
        c = sync.counters
        summary.paired = c.complete
        summary.dropped_incomplete = c.dropped_incomplete
        summary.duplicates = c.duplicates
        summary.out_of_order = c.out_of_order
        summary.expired_wrench = tracker.expired_lookups
        if progress is not None:
            progress(done, total)
