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
Identification data from a recorded bag: task states, measured forces, the wrench.

Two sources of the motion (docs/identification.md section 6):

- **motion topics** (default): ``desired_pose`` / ``desired_twist`` / ``desired_accel``,
  paired, checked and projected onto the task coordinates exactly as the dynamics node
  does (``pipeline.DynamicsEngine``: the same stamps rule, tolerance, frames, yaw
  rule; samples the node would reject are left out and counted by reason); each sample
  takes the ``measured_joint_state`` with the nearest stamp within ``sync_tolerance``.
- **joint positions** (``from_joint_positions``): only ``measured_joint_state``; x from
  forward kinematics of the positions, x_dot and x_ddot by zero-phase filtered
  differentiation (``ident.joint_data``).

``measured_joint_state`` is sensor_msgs/JointState with the joints of ``joint_names``
(any order, extra joints ignored): effort = the actuator force (N), position = the leg
length (m). An ``external_wrench`` applies by the node's rule (the latest at or before
the sample, until ``wrench_timeout``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.core import Model
from pm5dyn_ros.ident.joint_data import DifferentiationOptions, task_states_from_lengths
from pm5dyn_ros.ident.regressor import IdentificationError, IdentificationErrorCode
from pm5dyn_ros.offline.bagio import BagReader
from pm5dyn_ros.offline.bagtopics import BagTopics
from pm5dyn_ros.pipeline import DynamicsEngine, PipelineConfig
from pm5dyn_ros.pipeline.pairing import ACCEL, POSE, Sample, TWIST
from pm5dyn_ros.pipeline.topics import EXTERNAL_WRENCH, MEASURED_JOINT_STATE, MOTION_INPUTS
from pm5dyn_ros.pipeline.wrench import WrenchBatch, WrenchLookup

_DECODERS = {POSE: cdr.decode_pose_stamped, TWIST: cdr.decode_twist_stamped,
             ACCEL: cdr.decode_accel_stamped}


@dataclass(frozen=True)
class DataOptions:
    """Where the data are and how samples are formed (module docstring)."""

    topics: BagTopics = field(default_factory=BagTopics)
    config: PipelineConfig = field(default_factory=PipelineConfig)
    from_joint_positions: bool = False
    differentiation: DifferentiationOptions = field(default_factory=DifferentiationOptions)


@dataclass(frozen=True, eq=False)
class IdentificationData:
    """
    N samples for ``ident.identify``: stamps (N,) ns, x, xd, xdd, f (N, 5), the wrench.

    ``force`` / ``moment`` (N, 3) and ``in_platform`` (N,) as ``WrenchBatch`` (zero where
    none applies), ``loaded`` whether any wrench applied. ``dropped``: samples left out,
    by reason (count); ``messages``: messages read per bag topic; ``source`` the bag.
    """

    stamps_ns: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    f: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    in_platform: np.ndarray
    dropped: Dict[str, int]
    messages: Dict[str, int]
    source: str

    @property
    def loaded(self) -> bool:
        """Return whether an external wrench applied to any sample."""
        return bool(np.any(self.force) or np.any(self.moment))

    @property
    def samples(self) -> int:
        """Return N."""
        return int(self.stamps_ns.shape[0])


class _JointStates:
    """The measured joint states of a bag, in leg order, checked field by field."""

    def __init__(self, names: Tuple[str, ...], positions: bool) -> None:
        self.names, self.positions = names, positions
        self.stamps: List[int] = []
        self.effort: List[List[float]] = []
        self.position: List[List[float]] = []
        self._order: Optional[List[int]] = None
        self._seen: Tuple[str, ...] = ()

    def add(self, msg: Any) -> None:
        stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
        where = f'{MEASURED_JOINT_STATE} at stamp {stamp / NS_PER_S:.9f} s'
        names = tuple(msg.name)
        if names != self._seen:
            missing = [n for n in self.names if n not in names]
            if missing:
                raise IdentificationError(
                    IdentificationErrorCode.BAD_INPUT,
                    f'{where}: joints {missing} missing from name {list(names)} (set '
                    '--joint-names to the five actuators, legs 1..5)')
            self._order, self._seen = [names.index(n) for n in self.names], names
        order = self._order
        self.effort.append(self._values(msg.effort, 'effort', where, order, len(names)))
        if self.positions:
            self.position.append(self._values(msg.position, 'position', where, order,
                                              len(names)))
        self.stamps.append(stamp)

    def _values(self, array: Any, what: str, where: str, order: List[int],
                count: int) -> List[float]:
        values = np.asarray(array, dtype=np.float64)
        if values.shape != (count,):
            raise IdentificationError(
                IdentificationErrorCode.BAD_INPUT,
                f'{where}: {what} has {values.size} values for {count} names')
        picked = values[order]
        if not np.isfinite(picked).all():
            k = int(np.flatnonzero(~np.isfinite(picked))[0])
            raise IdentificationError(
                IdentificationErrorCode.NAN_IN_DATA,
                f'{where}: {what}[{order[k]}] ({self.names[k]}) = {float(picked[k])!r}')
        return picked.tolist()


def read_identification_data(path: Path, model: Model, options: DataOptions,
                             progress: Optional[Callable[[int, int], None]] = None
                             ) -> IdentificationData:
    """Read one bag into identification samples; see the module docstring."""
    topics, config = options.topics, options.config
    joint_topic, wrench_topic = topics[MEASURED_JOINT_STATE], topics[EXTERNAL_WRENCH]
    motion_topics = {} if options.from_joint_positions else topics.types(MOTION_INPUTS)
    kinds = dict(zip(motion_topics, (POSE, TWIST, ACCEL)))
    processor = DynamicsEngine(model, config)
    joints = _JointStates(tuple(config.joint_names), options.from_joint_positions)
    samples: List[Sample] = []
    lookups: List[WrenchLookup] = []
    with BagReader(path) as reader:
        wanted = dict(motion_topics, **topics.types([MEASURED_JOINT_STATE]))
        reader.require(wanted)
        if wrench_topic in reader.topics():
            wanted.update(topics.types([EXTERNAL_WRENCH]))
            reader.require(wanted)
        total = reader.message_count(wanted)
        counts = dict.fromkeys(wanted, 0)
        joint_type = wanted[joint_topic]
        for done, item in enumerate(reader.messages(wanted, raw=True), 1):
            topic = item.topic
            counts[topic] += 1
            if topic == joint_topic:
                joints.add(reader.typestore.deserialize_cdr(item.msg, joint_type))
                if options.from_joint_positions:
                    lookups.append(processor.take_wrench(joints.stamps[-1]))
            elif topic == wrench_topic:
                processor.add_wrench(cdr.decode_wrench_stamped(item.msg))
            else:
                sample = processor.pair(kinds[topic], _DECODERS[kinds[topic]](item.msg))
                if sample is not None:
                    samples.append(sample)
                    lookups.append(processor.take_wrench(sample.stamp_ns))
            if progress is not None and done % 4096 == 0:
                progress(done, total)
        processor.flush()
    if progress is not None:
        progress(total, total)
    if not joints.stamps:
        raise IdentificationError(IdentificationErrorCode.TOO_FEW_SAMPLES,
                                  f'{path}: no {MEASURED_JOINT_STATE} messages')
    if options.from_joint_positions:
        return _from_positions(path, model, options, joints, lookups, counts)
    return _from_motion(path, options, processor, joints, samples, lookups, counts)


def _from_positions(path: Path, model: Model, options: DataOptions, joints: _JointStates,
                    lookups: List[WrenchLookup], counts: Dict[str, int]
                    ) -> IdentificationData:
    stamps = np.array(joints.stamps, dtype=np.int64)
    order = np.argsort(stamps, kind='stable')
    stamps = stamps[order]
    x, xd, xdd, keep = task_states_from_lengths(
        model, stamps, np.array(joints.position)[order], options.differentiation)
    wrench = WrenchBatch.of([lookups[i] for i in order[keep]])
    trimmed = stamps.shape[0] - x.shape[0]
    return IdentificationData(stamps[keep], x, xd, xdd, np.array(joints.effort)[order][keep],
                              wrench.force, wrench.moment, wrench.in_platform,
                              {'filter_edges': trimmed} if trimmed else {}, counts, str(path))


def _from_motion(path: Path, options: DataOptions, processor: DynamicsEngine,
                 joints: _JointStates, samples: List[Sample], lookups: List[WrenchLookup],
                 counts: Dict[str, int]) -> IdentificationData:
    dropped: Dict[str, int] = {}
    if not samples:
        raise IdentificationError(IdentificationErrorCode.TOO_FEW_SAMPLES,
                                  f'{path}: no complete motion sample (pose, twist and '
                                  'accel with one stamp)')
    out = processor.process_samples(samples, lookups)
    for rejection in out.rejections:
        dropped[rejection.code] = dropped.get(rejection.code, 0) + 1
    good = np.flatnonzero(out.good)
    stamps = out.times_ns[good]
    measured = np.array(joints.stamps, dtype=np.int64)
    order = np.argsort(measured, kind='stable')
    measured = measured[order]
    nearest = _nearest(measured, stamps)
    tolerance = int(round(options.config.sync_tolerance * NS_PER_S))
    matched = np.abs(measured[nearest] - stamps) <= tolerance
    if not matched.all():
        dropped['no_measured_joint_state'] = int((~matched).sum())
    if not matched.any():
        raise IdentificationError(
            IdentificationErrorCode.TOO_FEW_SAMPLES,
            f'{path}: no {MEASURED_JOINT_STATE} stamp within {options.config.sync_tolerance:g}'
            f' s of a motion sample (first motion stamp {stamps[0] / NS_PER_S:.9f} s, first '
            f'joint state {measured[0] / NS_PER_S:.9f} s); set --sync-tolerance')
    rows = good[matched]
    task = out.computed.task[rows]
    wrench = WrenchBatch.of([lookups[i] for i in rows])
    effort = np.array(joints.effort)[order][nearest[matched]]
    return IdentificationData(stamps[matched], task[:, 0:5], task[:, 5:10], task[:, 10:15],
                              effort, wrench.force, wrench.moment, wrench.in_platform,
                              dropped, counts, str(path))


def _nearest(sorted_stamps: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Return the index in ``sorted_stamps`` nearest to each of ``stamps``."""
    right = np.clip(np.searchsorted(sorted_stamps, stamps), 0, sorted_stamps.shape[0] - 1)
    left = np.clip(right - 1, 0, None)
    closer_left = np.abs(sorted_stamps[left] - stamps) < np.abs(sorted_stamps[right] - stamps)
    return np.where(closer_left, left, right)
