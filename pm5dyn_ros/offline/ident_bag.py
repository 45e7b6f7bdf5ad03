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
import struct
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
from pm5dyn_ros.pipeline.compute import BatchOutcome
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


_U32 = struct.Struct('<I')
_HEAD = struct.Struct('<iII')  # stamp sec, nanosec, frame_id length


def _fast_joint_state(data: bytes) -> Tuple[int, Tuple[str, ...], List[np.ndarray]]:
    """
    Return (stamp ns, names, [position, velocity, effort]) of little-endian CDR bytes.

    The layout (offsets from byte 4, each field aligned to its size): stamp, frame_id,
    the names (count, then length-prefixed strings), three double sequences (count,
    then the values aligned to 8). Raises ValueError on other bytes.
    """
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        raise ValueError('not little-endian CDR')
    sec, nanosec, length = _HEAD.unpack_from(data, 4)
    pos = 16 + length
    pos += -(pos - 4) % 4
    (count,), pos = _U32.unpack_from(data, pos), pos + 4
    names = []
    for _ in range(count):
        pos += -(pos - 4) % 4
        (length,), pos = _U32.unpack_from(data, pos), pos + 4
        names.append(data[pos:pos + length - 1].decode())
        pos += length
    arrays = []
    for _ in range(3):
        pos += -(pos - 4) % 4
        (size,), pos = _U32.unpack_from(data, pos), pos + 4
        if size:
            pos += -(pos - 4) % 8
        arrays.append(np.frombuffer(data, '<f8', size, pos))
        pos += 8 * size
    if pos > len(data) or len(data) - pos >= 8:
        raise ValueError('trailing or missing bytes')
    return sec * NS_PER_S + nanosec, tuple(names), arrays


class _JointStates:
    """
    The measured joint states of a bag, in leg order, checked field by field.

    Messages are decoded by ``_fast_joint_state``, checked against rosbags on the first
    message; where the two differ (or the fast one fails) rosbags decodes.
    """

    def __init__(self, names: Tuple[str, ...], positions: bool, typestore: Any,
                 msgtype: str) -> None:
        self.names, self.positions = names, positions
        self.stamps: List[int] = []
        self.effort: List[np.ndarray] = []
        self.position: List[np.ndarray] = []
        self._order: Optional[List[int]] = None
        self._seen: Tuple[str, ...] = ()
        self._slow = lambda data: typestore.deserialize_cdr(data, msgtype)
        self._fast: Optional[bool] = None

    def _decode(self, data: bytes) -> Tuple[int, Tuple[str, ...], List[np.ndarray]]:
        if self._fast is not False:
            try:
                fast = _fast_joint_state(data)
            except (ValueError, struct.error, UnicodeDecodeError):
                fast = None
            if fast is not None and self._fast:
                return fast
        msg = self._slow(data)
        slow = (int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec),
                tuple(msg.name), [np.asarray(msg.position, dtype=np.float64),
                                  np.asarray(msg.velocity, dtype=np.float64),
                                  np.asarray(msg.effort, dtype=np.float64)])
        if self._fast is None:
            self._fast = fast is not None and fast[:2] == slow[:2] and all(
                np.array_equal(a, b, equal_nan=True) for a, b in zip(fast[2], slow[2]))
        return slow

    def add(self, data: bytes) -> None:
        stamp, names, (position, _, effort) = self._decode(data)
        if names != self._seen:
            missing = [n for n in self.names if n not in names]
            if missing:
                raise IdentificationError(
                    IdentificationErrorCode.BAD_INPUT,
                    f'{self._where(stamp)}: joints {missing} missing from name '
                    f'{list(names)} (set --joint-names to the five actuators, legs 1..5)')
            self._order, self._seen = [names.index(n) for n in self.names], names
        order = self._order
        self.effort.append(self._values(effort, 'effort', stamp, order, len(names)))
        if self.positions:
            self.position.append(self._values(position, 'position', stamp, order,
                                              len(names)))
        self.stamps.append(stamp)

    @staticmethod
    def _where(stamp: int) -> str:
        return f'{MEASURED_JOINT_STATE} at stamp {stamp / NS_PER_S:.9f} s'

    def _values(self, values: np.ndarray, what: str, stamp: int, order: List[int],
                count: int) -> np.ndarray:
        if values.shape != (count,):
            raise IdentificationError(
                IdentificationErrorCode.BAD_INPUT,
                f'{self._where(stamp)}: {what} has {values.size} values for {count} names')
        picked = values[order]
        if not np.isfinite(picked).all():
            k = int(np.flatnonzero(~np.isfinite(picked))[0])
            raise IdentificationError(
                IdentificationErrorCode.NAN_IN_DATA,
                f'{self._where(stamp)}: {what}[{order[k]}] ({self.names[k]}) = '
                f'{float(picked[k])!r}')
        return picked


def read_identification_data(path: Path, model: Model, options: DataOptions,
                             progress: Optional[Callable[[int, int], None]] = None,
                             planned: bool = False) -> IdentificationData:
    """
    Read one bag into identification samples; see the module docstring.

    ``planned``: a planned motion (``pm5dyn-identify --predict``): the motion topics and
    the wrench only, no joint states; ``f`` is NaN (nothing was measured).
    """
    topics, config = options.topics, options.config
    joint_topic, wrench_topic = topics[MEASURED_JOINT_STATE], topics[EXTERNAL_WRENCH]
    from_positions = options.from_joint_positions and not planned
    motion_topics = {} if from_positions else topics.types(MOTION_INPUTS)
    kinds = dict(zip(motion_topics, (POSE, TWIST, ACCEL)))
    processor = DynamicsEngine(model, config)
    samples: List[Sample] = []
    lookups: List[WrenchLookup] = []
    with BagReader(path) as reader:
        wanted = dict(motion_topics) if planned else dict(
            motion_topics, **topics.types([MEASURED_JOINT_STATE]))
        reader.require(wanted)
        if wrench_topic in reader.topics():
            wanted.update(topics.types([EXTERNAL_WRENCH]))
            reader.require(wanted)
        total = reader.message_count(wanted)
        counts = dict.fromkeys(wanted, 0)
        joints = _JointStates(tuple(config.joint_names), from_positions, reader.typestore,
                              topics.types([MEASURED_JOINT_STATE])[joint_topic])
        done = 0
        for batch in reader.raw_batches(wanted):
            for topic, _, data in batch:
                counts[topic] += 1
                if topic == joint_topic:
                    joints.add(data)
                    if from_positions:
                        lookups.append(processor.take_wrench(joints.stamps[-1]))
                elif topic == wrench_topic:
                    processor.add_wrench(cdr.decode_wrench_stamped(data))
                else:
                    sample = processor.pair(kinds[topic], _DECODERS[kinds[topic]](data))
                    if sample is not None:
                        samples.append(sample)
                        lookups.append(processor.take_wrench(sample.stamp_ns))
            done += len(batch)
            if progress is not None:
                progress(done, total)
        processor.flush()
    if progress is not None:
        progress(total, total)
    if planned:
        return _planned(path, processor, samples, lookups, counts)
    if not joints.stamps:
        raise IdentificationError(IdentificationErrorCode.TOO_FEW_SAMPLES,
                                  f'{path}: no {MEASURED_JOINT_STATE} messages')
    if from_positions:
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
    out, good, dropped = _accepted(path, processor, samples, lookups)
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
    effort = np.array(joints.effort)[order][nearest[matched]]
    return _samples(path, out, good[matched], lookups, effort, dropped, counts)


def _planned(path: Path, processor: DynamicsEngine, samples: List[Sample],
             lookups: List[WrenchLookup], counts: Dict[str, int]) -> IdentificationData:
    """Return the accepted motion samples of a planned motion, f NaN (not measured)."""
    out, good, dropped = _accepted(path, processor, samples, lookups)
    return _samples(path, out, good, lookups, np.full((good.size, 5), np.nan), dropped,
                    counts)


def _accepted(path: Path, processor: DynamicsEngine, samples: List[Sample],
              lookups: List[WrenchLookup]) -> Tuple[BatchOutcome, np.ndarray, Dict[str, int]]:
    """Compute the paired samples by the node's rules: (outcome, accepted, dropped by code)."""
    if not samples:
        raise IdentificationError(IdentificationErrorCode.TOO_FEW_SAMPLES,
                                  f'{path}: no complete motion sample (pose, twist and '
                                  'accel with one stamp)')
    out = processor.process_samples(samples, lookups)
    dropped: Dict[str, int] = {}
    for rejection in out.rejections:
        dropped[rejection.code] = dropped.get(rejection.code, 0) + 1
    return out, np.flatnonzero(out.good), dropped


def _samples(path: Path, out: BatchOutcome, rows: np.ndarray, lookups: List[WrenchLookup],
             f: np.ndarray, dropped: Dict[str, int], counts: Dict[str, int]
             ) -> IdentificationData:
    """Return the samples ``rows`` of ``out`` with their forces ``f`` and wrench."""
    task = out.computed.task[rows]
    wrench = WrenchBatch.of([lookups[i] for i in rows])
    return IdentificationData(out.times_ns[rows], task[:, 0:5], task[:, 5:10], task[:, 10:15],
                              f, wrench.force, wrench.moment, wrench.in_platform, dropped,
                              counts, str(path))


def _nearest(sorted_stamps: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Return the index in ``sorted_stamps`` nearest to each of ``stamps``."""
    right = np.clip(np.searchsorted(sorted_stamps, stamps), 0, sorted_stamps.shape[0] - 1)
    left = np.clip(right - 1, 0, None)
    closer_left = np.abs(sorted_stamps[left] - stamps) < np.abs(sorted_stamps[right] - stamps)
    return np.where(closer_left, left, right)
