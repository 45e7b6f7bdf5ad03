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
A trajectory and a load case as a bag of the node's input topics.

The motion is the paper's circle, or any ``Motion`` (t -> x, xd, xdd), e.g. an
identification excitation (``ident.ExcitationTrajectory.sample``). With ``measured``
the bag also holds ``measured_joint_state`` per sample: the leg lengths, rates and the
forces a given (true) model needs for the motion and the load, plus Gaussian noise of
``noise`` N per leg: the recording of a machine that tracks perfectly, for trying
``pm5dyn-identify`` without a machine.

Mode ``topics``: each sample time t gets a WrenchStamped (the load case, in the platform
frame), then the PoseStamped, TwistStamped and AccelStamped of the commanded platform
motion, all stamped ``start + t`` and written at that bag time. Mode ``trajectory``: every
``chunk`` samples are one MultiDOFJointTrajectory on ``desired_trajectory``
(``builders.task_trajectory_message``), stamped with the chunk's first sample and written
at that bag time, point j with time_from_start = its sample's stamp minus that (as the
live ``trajectory_publisher`` sends them). Before it come the chunk's WrenchStamped: one
stamped at its first sample and, for a chunk longer than the node's ``wrench_timeout``,
one more every ``wrench_timeout`` of points (``_wrench_spacing``), so no point's load
expires. The platform
motion is the core's: gamma and its rates from the UPU constraint, the twist and
acceleration from the task rates (``platform_rows_from_task``), so the node's projection recovers
the task state exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.codec import builders
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.stamps import seconds_to_ns
from pm5dyn_ros.codec.values import ACCELERATION, OMEGA, OMEGA_DOT, ORIENTATION, POSITION, VELOCITY
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, Model, Pm5dynError, Status
from pm5dyn_ros.core.kinematics import platform_rows_from_task
from pm5dyn_ros.offline.bagio import BagWriter, Storage
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.paper import circle_trajectory, DURATION, LOAD_CASES, sample_times
from pm5dyn_ros.pipeline import PipelineConfig
from pm5dyn_ros.pipeline.topics import (
    DESIRED_TRAJECTORY, EXTERNAL_WRENCH, INPUTS, MEASURED_JOINT_STATE, MOTION_INPUTS,
)
from pm5dyn_ros.pipeline.wrench import DEFAULT_HISTORY

#: Default stamp of the first sample (s); a zero stamp means "unset" to many ROS tools.
DEFAULT_START = 1.0
#: Samples converted per step (bounds memory for long trajectories).
CHUNK = 4096
#: ``TrajectoryOptions.mode`` values: the three motion topics, or desired_trajectory.
MODES = ('topics', 'trajectory')
#: A motion: sample times t (N,) -> x, xd, xdd (N, 5).
Motion = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class MeasuredForces:
    """What ``measured_joint_state`` holds: ``model``'s forces plus noise (N, per leg)."""

    model: Model
    noise: float = 0.0
    seed: int = 0
    joint_names: Sequence[str] = PipelineConfig.joint_names


@dataclass(frozen=True)
class TrajectoryOptions:
    """What ``write_trajectory_bag`` writes."""

    case: str = 'a'
    rate: float = 1000.0
    duration: float = DURATION
    start: float = DEFAULT_START
    storage: Storage = Storage.MCAP
    base_frame: str = PipelineConfig.base_frame
    platform_frame: str = PipelineConfig.platform_frame
    mode: str = 'topics'
    chunk: int = 1  # samples per desired_trajectory message (mode trajectory)
    platform_joint: str = PipelineConfig.platform_joint


class TrajectoryError(Pm5dynError, ValueError):
    """The trajectory options are invalid (unknown case, bad rate or duration)."""


def write_trajectory_bag(path: Path, options: TrajectoryOptions,
                         topics: Optional[BagTopics] = None, model: Optional[Model] = None,
                         force: bool = False,
                         progress: Optional[Callable[[int, int], None]] = None,
                         motion: Motion = circle_trajectory,
                         measured: Optional[MeasuredForces] = None) -> int:
    """
    Write the trajectory bag at ``path``; return the number of samples.

    ``motion`` gives the task states (default: the paper's circle); ``measured`` adds
    ``measured_joint_state`` (module docstring). ``progress(done, total)`` is called
    after each chunk of samples.
    """
    if options.case not in LOAD_CASES:
        raise TrajectoryError(f'unknown load case {options.case!r}; choose from '
                              + ', '.join(sorted(LOAD_CASES)))
    try:
        times = sample_times(options.rate, options.duration)
    except ValueError as exc:
        raise TrajectoryError(str(exc))
    if not np.isfinite(options.start) or options.start < 0.0:
        raise TrajectoryError(f'start must be a finite time >= 0 s, got {options.start}')
    if options.mode not in MODES:
        raise TrajectoryError(f'unknown mode {options.mode!r}; choose from ' + ', '.join(MODES))
    if isinstance(options.chunk, bool) or not isinstance(options.chunk, int) \
            or options.chunk < 1:
        raise TrajectoryError(f'chunk must be an integer >= 1 sample, got {options.chunk!r}')
    if options.mode == 'topics' and options.chunk != 1:
        raise TrajectoryError(f'chunk ({options.chunk}) needs mode trajectory: the three '
                              'topics carry one sample per message')
    _wrench_spacing(options)  # refuses a chunk whose load the node could not apply
    all_stamps = sample_stamps(options, times)
    if measured is not None and not (np.isfinite(measured.noise) and measured.noise >= 0.0):
        raise TrajectoryError(f'noise must be a finite force >= 0 N, got {measured.noise}')
    topics = topics or BagTopics()
    model = model or default_model()
    with BagWriter(path, options.storage, force=force) as bag:
        types = MessageTypes.from_rosbags(bag.typestore)
        names = INPUTS if options.mode == 'topics' else (EXTERNAL_WRENCH, DESIRED_TRAJECTORY)
        if measured is not None:
            names = names + (MEASURED_JOINT_STATE,)
        for name, msgtype in topics.types(names).items():
            bag.add_topic(name, msgtype)
        write = _write_topics if options.mode == 'topics' else _write_trajectory
        step = CHUNK if options.mode == 'topics' else options.chunk * max(
            1, CHUNK // options.chunk)
        noise = None if measured is None else np.random.default_rng(measured.seed)
        for first in range(0, times.size, step):
            t = times[first:first + step]
            stamps = all_stamps[first:first + step]
            states = motion(t)
            write(bag, types, model, topics, options, stamps, states)
            if measured is not None:
                _write_measured(bag, types, topics, options, measured, noise, stamps, states)
            if progress is not None:
                progress(min(first + step, times.size), times.size)
    return int(times.size)


def sample_stamps(options: TrajectoryOptions, times: np.ndarray) -> np.ndarray:
    """Return the header stamps (ns) of samples at ``times`` (s): start + t, exact ns."""
    start_ns = seconds_to_ns(options.start)
    return start_ns + np.array([seconds_to_ns(float(v)) for v in times], dtype=np.int64)


def _write_topics(bag: BagWriter, types: MessageTypes, model: Model,
                  topics: BagTopics, options: TrajectoryOptions, stamps: np.ndarray,
                  states: Tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Write the samples' task states (stamps ``stamps``) as wrench, pose, twist, accel."""
    load = LOAD_CASES[options.case]
    wrench_topic = topics[EXTERNAL_WRENCH]
    motion_topics = [topics[n] for n in MOTION_INPUTS]
    rows = platform_rows_from_task(model, *states)
    for i in range(stamps.size):
        stamp = int(stamps[i])
        r = rows[i]
        parts = builders.motion_messages(
            types, stamp, options.base_frame, r[POSITION], r[ORIENTATION], r[VELOCITY],
            r[OMEGA], r[ACCELERATION], r[OMEGA_DOT])
        wrench = builders.wrench_message(types, stamp, options.platform_frame,
                                         load.force, load.moment)
        bag.write(wrench_topic, stamp, wrench)  # first: it applies to this sample
        for name, msg in zip(motion_topics, parts):
            bag.write(name, stamp, msg)


def _wrench_spacing(options: TrajectoryOptions) -> int:
    """
    Return every how many points of a chunk an external wrench is stamped.

    The node applies a wrench to a point for ``wrench_timeout`` (default 0.1 s) after its
    stamp, and keeps ``WrenchTracker.history`` wrenches stamped ahead. So a chunk longer
    than the timeout carries one wrench per ``timeout * rate`` points, all written before
    its message; a chunk that would need more than the history holds is refused.
    """
    timeout = PipelineConfig.wrench_timeout
    every = max(1, int(math.floor(timeout * options.rate + 1e-9)))
    needed = -(-options.chunk // every)
    if options.mode == 'trajectory' and needed > DEFAULT_HISTORY:
        raise TrajectoryError(
            f'chunk {options.chunk} spans {options.chunk / options.rate:g} s: its constant '
            f'load needs a wrench every {timeout:g} s (the wrench_timeout of the node), '
            f'{needed} per message, and the node keeps {DEFAULT_HISTORY} ahead; use a '
            f'chunk of at most {DEFAULT_HISTORY * every} samples')
    return every


def _write_trajectory(bag: BagWriter, types: MessageTypes, model: Model,
                      topics: BagTopics, options: TrajectoryOptions, stamps: np.ndarray,
                      states: Tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Write the samples as desired_trajectory messages of ``chunk`` points."""
    load = LOAD_CASES[options.case]
    x, xd, xdd = states
    every = _wrench_spacing(options)
    for first in range(0, stamps.size, options.chunk):
        part = slice(first, first + options.chunk)
        stamp = int(stamps[first])
        for k in range(first, min(first + options.chunk, stamps.size), every):
            bag.write(topics[EXTERNAL_WRENCH], stamp, builders.wrench_message(
                types, int(stamps[k]), options.platform_frame, load.force, load.moment))
        bag.write(topics[DESIRED_TRAJECTORY], stamp, builders.task_trajectory_message(
            types, model, stamp, options.base_frame, options.platform_joint,
            stamps[part] - stamp, x[part], xd[part], xdd[part]))


def _write_measured(bag: BagWriter, types: MessageTypes, topics: BagTopics,
                    options: TrajectoryOptions, measured: MeasuredForces,
                    rng: np.random.Generator, stamps: np.ndarray,
                    states: Tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Write measured_joint_state: the true model's lengths, rates and noisy forces."""
    load = LOAD_CASES[options.case]
    n = stamps.size
    res = inverse_dynamics_batch(measured.model, *states, np.tile(load.force, (n, 1)),
                                 np.tile(load.moment, (n, 1)))
    if not res.valid.all():
        k = int(np.flatnonzero(~res.valid)[0])
        raise TrajectoryError(f'the measured model cannot follow the motion at stamp '
                              f'{stamps[k] * 1e-9:.6f} s ({Status(int(res.status[k]))!r})')
    f = res.f + rng.normal(0.0, measured.noise, res.f.shape) if measured.noise else res.f
    topic = topics[MEASURED_JOINT_STATE]
    for i in range(n):
        stamp = int(stamps[i])
        bag.write(topic, stamp, builders.joint_state_message(
            types, builders.header(types, stamp, options.base_frame), measured.joint_names,
            res.l[i], res.ld[i], f[i]))
