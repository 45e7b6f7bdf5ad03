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
The live monitor without ROS: one joint-state message in, one estimate out.

``LiveMonitor.joint_states`` takes messages' stamps, names and arrays (any joint order,
extra joints ignored), refuses one without the five joints (``MISSING_JOINTS``) or with
a position, velocity or effort count that is not the names' count (``MISSING_FIELDS``),
runs ``observer.observe`` on the others with the state the previous call left, and
keeps the counters, compute times (per message) and collisions that ``diagnostics``
reports (docs/monitor.md §8). ``joint_state`` is the same for one message.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import time
from typing import Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.monitor_config import MonitorConfig, NS_PER_S
from pm5dyn_ros.core.observer import Collision, MonitorState, observe

#: One message: stamp (ns), names, positions, velocities, efforts.
Message = Tuple[int, Sequence[str], Sequence[float], Sequence[float], Sequence[float]]
MISSING_JOINTS = 'missing_joints'
MISSING_FIELDS = 'missing_fields'
#: Diagnostic levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR).
OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class LiveSample:
    """One message's outcome: code ('' accepted), valid, and the estimates (NaN without)."""

    stamp_ns: int
    code: str
    valid: bool
    tcp_force: np.ndarray
    tcp_cond: float
    wrench: np.ndarray
    residual: np.ndarray
    collision: Optional[Collision]


class LiveMonitor:
    """The observer and detector on a stream of joint states (module docstring)."""

    def __init__(self, model: Model, config: MonitorConfig, joint_names: Sequence[str],
                 timing_window: int = 1000) -> None:
        """Start fresh: no state, no counts."""
        self.model, self.config = model, config
        self.joint_names = tuple(joint_names)
        self.state = MonitorState()
        self.samples = 0
        self.valid = 0
        self.rejections: Dict[str, int] = {}
        self.collisions: List[Collision] = []
        self.last_problem = ''
        self.last_cond = float('nan')
        self.times: Deque[float] = deque(maxlen=timing_window)
        self._order: Optional[List[int]] = None
        self._names: Tuple[str, ...] = ()

    def joint_state(self, stamp_ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], effort: Sequence[float]) -> LiveSample:
        """Return the estimate of one message (module docstring)."""
        return self.joint_states([(stamp_ns, names, position, velocity, effort)])[0]

    def joint_states(self, messages: Sequence[Message]) -> List[LiveSample]:
        """
        Return the estimates of messages in arrival order, computed together.

        A backlog (messages that queued while the last ones were computed) costs less
        per message than one at a time, so a monitor that falls behind catches up.
        """
        start = time.perf_counter()
        n = len(messages)
        self.samples += n
        stamps = np.array([m[0] for m in messages], dtype=np.int64)
        values = np.full((3, n, 5), np.nan)
        refused: Dict[int, str] = {}
        for k, (_, names, *arrays) in enumerate(messages):
            names = tuple(names)
            arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
            problem = self._problem(names, arrays)
            if problem is not None:
                refused[k] = problem
                self.rejections[problem] = self.rejections.get(problem, 0) + 1
                continue
            for j in range(3):
                values[j, k] = arrays[j][self._order]
        keep = np.array([k for k in range(n) if k not in refused], dtype=np.int64)
        samples: List[LiveSample] = [self._refused(int(stamps[k]), refused[k]) if k in refused
                                     else None for k in range(n)]  # type: ignore[misc]
        if keep.size:
            out, self.state = observe(self.model, self.config, stamps[keep],
                                      values[0, keep], values[1, keep], values[2, keep],
                                      self.state)
            onsets = {c.stamp_ns: c for c in out.collisions}
            self.collisions.extend(out.collisions)
            for j, k in enumerate(keep):
                code = str(out.code[j])
                if code:
                    self.rejections[code] = self.rejections.get(code, 0) + 1
                    self.last_problem = f'stamp {stamps[k] / NS_PER_S:.9f} s: {code}'
                valid = bool(out.valid[j])
                if valid:
                    self.valid += 1
                    self.last_cond = float(out.tcp_cond[j])
                samples[k] = LiveSample(int(stamps[k]), code, valid, out.tcp_force[j],
                                        float(out.tcp_cond[j]), out.wrench[j],
                                        out.residual[j],
                                        onsets.get(int(stamps[k])) if valid else None)
        elapsed = (time.perf_counter() - start) / n
        self.times.extend([elapsed] * n)
        return samples

    def _problem(self, names: Tuple[str, ...], arrays: List[np.ndarray]) -> Optional[str]:
        if names != self._names:
            missing = [n for n in self.joint_names if n not in names]
            if missing:
                self.last_problem = f'joints {missing} missing from name {list(names)}'
                return MISSING_JOINTS
            self._order, self._names = [names.index(n) for n in self.joint_names], names
        bad = [what for what, a in zip(('position', 'velocity', 'effort'), arrays)
               if a.shape != (len(names),)]
        if bad:
            self.last_problem = (f'{", ".join(bad)} with {[a.size for a in arrays]} values '
                                 f'for {len(names)} names')
            return MISSING_FIELDS
        return None

    @staticmethod
    def _refused(stamp_ns: int, code: str) -> LiveSample:
        nan = np.full(3, np.nan)
        return LiveSample(stamp_ns, code, False, nan, float('nan'), np.full(6, np.nan),
                          np.full(5, np.nan), None)

    def diagnostics(self) -> Tuple[int, str, List[Tuple[str, str]]]:
        """Return (level, message, key-values) for /diagnostics."""
        rejected = sum(self.rejections.values())
        values = [('joint states', str(self.samples)), ('estimates', str(self.valid)),
                  ('rejected', str(rejected))]
        values += [(f'rejected: {k}', str(v)) for k, v in sorted(self.rejections.items())]
        values += [('collisions', str(len(self.collisions))),
                   ('TCP force condition number', f'{self.last_cond:.4g}')]
        if self.times:
            p50, p99 = np.percentile(np.array(self.times) * 1e6, [50, 99])
            values += [('compute time p50 (us)', f'{p50:.0f}'),
                       ('compute time p99 (us)', f'{p99:.0f}')]
        if self.collisions:
            first = self.collisions[0]
            return ERROR, (f'collision: {first.magnitude:.1f} N at stamp '
                           f'{first.stamp_ns / NS_PER_S:.9f} s ({len(self.collisions)} '
                           'onset(s))'), values
        if rejected:
            values.append(('last rejection', self.last_problem))
            return WARN, f'{rejected} joint states rejected', values
        if self.samples == 0:
            return WARN, 'no joint states yet', values
        return OK, 'estimating', values
