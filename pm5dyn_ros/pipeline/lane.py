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
The fast lane: the common case of an input message, from bytes to bytes in C.

The Python path (``codec.cdr`` decodes, ``rules`` checks, ``compute`` computes and
judges, ``codec.encode_outputs`` encodes) is the definition of what the node does, and it
costs about 180 Python calls per message. ``_lane.c`` runs that path for a message on
which every rule passes, in one or two C calls:

* ``decode(data)``: a desired_trajectory (any number of points) that is little-endian,
  in the base frame, names the platform joint, has the joint's entries in every point,
  finite numbers, quaternions within ``quaternion_tolerance`` (normalised as
  ``rules.normalized_quaternion`` does) and increasing time_from_start. Returns (points,
  first, second and last point time in ns), else None.
* ``points(*load)``: computes the decoded points under one load (force, moment,
  platform-frame flag: what ``wrench.WrenchTracker.take_uniform`` gives) with the kernel's
  own functions and returns the joint_trajectory and constraint_trajectory bytes and
  the last point's geometry, or None when a sample rule objects (the Euler singularity,
  a Status flag, a yaw disagreement).
* ``sample(stamp_ns, tfs_ns, motion, load)``: the same for one checked three-topic sample:
  the forces, joint_state, constraint_torque and scalar bytes, and the joint_trajectory
  bytes when ``tfs_ns >= 0``.
* ``results()``: the times and result rows of the message last answered, as bytes (N
  int64, N × 44 float64 in ``kernel.OUTPUT_LAYOUT``). With drive limits set, the caller
  counts them (``compute.count_limits``, through ``engine.LaneHooks.count_limits``) as
  the Python path counts its own results: the lane encodes, Python counts.

None means "not the common case": nothing was changed, and the caller
(``bytes_processor.BytesProcessor``) runs the Python path on the same input, which gives the named
rejection, the warning, or the same answer. The counters are kept by the caller with the
processor's own methods. So the lane changes no rule; it only skips the Python calls
when no rule has anything to say. ``test/test_lane.py`` checks that the two paths give
the same bytes and the same counters, message for message, on valid and broken inputs.

The lane is used when both extensions are built and the compiled kernel is in use
(``PM5DYN_KERNEL`` is not ``python``); ``available()`` says whether it is. With
``PM5DYN_KERNEL=compiled`` (as CI runs) a lane that was not built is an ImportError, as
the kernel is.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, Dict, Optional, Tuple

from pm5dyn_ros.codec.cdr_format import Pattern
from pm5dyn_ros.codec.encode_outputs import OutputEncoder
from pm5dyn_ros.core import kernel, Model
from pm5dyn_ros.pipeline.config import PipelineConfig
from pm5dyn_ros.pipeline.rules import BETA_LIMIT, ZERO_QUATERNION_NORM

#: The task-row columns the sample rules read (``kinematics.task_rows_from_platform``).
TASK_BETA, TASK_GAMMA, TASK_GAMMA_D = 4, 15, 16
#: What fills each output slot: slot name -> ``kernel.OUTPUT_LAYOUT`` field.
SLOT_FIELDS = {'f': 'f', 'l': 'l', 'ld': 'ld', 'ldd': 'ldd', 'vec': 'tau_c_vec',
               'tau': 'tau_c'}
#: The output patterns in the order ``_lane.c`` takes them (its ``enum``).
PIECES = ('forces', 'joint_state', 'constraint_torque', 'constraint_torque_scalar',
          'joint_trajectory.head', 'joint_trajectory.first', 'joint_trajectory.next',
          'constraint_trajectory.head', 'constraint_trajectory.first',
          'constraint_trajectory.next')
Piece = Tuple[bytes, int, int, Tuple[Tuple[int, int, int], ...]]


def _load() -> Optional[ModuleType]:
    if kernel.COMPILED is None:
        return None
    try:
        return kernel.import_extension('pm5dyn_ros.pipeline._lane')
    except ImportError:
        if kernel.CHOICE == 'compiled':  # CI: a lane that did not build is a failure
            raise
        return None


_LANE = _load()


def available() -> bool:
    """Return True when the fast lane is built and the compiled kernel is in use."""
    return _LANE is not None


def _piece(name: str, pattern: Pattern) -> Piece:
    """Return a pattern as ``_lane.c`` takes it: bytes, stamp and tfs offsets, slots."""
    slots = pattern.slots
    if name.endswith('.head') and slots['points'][0] != len(pattern.data) - 4:
        raise AssertionError(f'{name}: the point count does not end the head')
    numbers = tuple((offset, kernel.COLUMN[SLOT_FIELDS[slot]], count)
                    for slot, (offset, count) in slots.items() if slot in SLOT_FIELDS)
    unknown = set(slots) - set(SLOT_FIELDS) - {'stamp', 'tfs', 'points'}
    if unknown:  # pragma: no cover - a new output field needs a column here
        raise AssertionError(f'{name}: slots {sorted(unknown)} have no result column')
    return (pattern.data, slots['stamp'][0] if 'stamp' in slots else -1,
            slots['tfs'][0] if 'tfs' in slots else -1, numbers)


def make_lane(model: Model, config: PipelineConfig, encoder: OutputEncoder) -> Any:
    """Return the ``_lane.Lane`` of a model, a config and its outputs (None: no lane)."""
    if _LANE is None or len(encoder.joint_names) != 5:
        return None
    patterns: Dict[str, Pattern] = encoder.patterns()
    c = kernel.COLUMN
    return _LANE.Lane(
        kernel.COMPILED._C_API, model.kernel_parameters,  # type: ignore[union-attr]
        config.base_frame.encode('utf-8'), config.platform_joint.encode('utf-8'),
        (config.quaternion_tolerance, ZERO_QUATERNION_NORM, BETA_LIMIT,
         config.yaw_tolerance, config.yaw_rate_tolerance),
        (c['status'], c['gamma'], c['gamma_d'], c['stroke_margin'], c['cond'],
         TASK_BETA, TASK_GAMMA, TASK_GAMMA_D),
        tuple(_piece(name, patterns[name]) for name in PIECES))
