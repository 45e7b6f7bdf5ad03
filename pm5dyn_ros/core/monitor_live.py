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

``LiveMonitor.joint_state`` takes a message's stamp, names and arrays (any joint order,
extra joints ignored), refuses one without the five joints (``MISSING_JOINTS``) or with
a position, velocity or effort count that is not the names' count (``MISSING_FIELDS``),
runs ``observer.observe`` on it with the state of the previous message, and keeps the
counters, compute times and collisions that ``diagnostics`` reports (docs/monitor.md §8).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import time
from typing import Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core.model import Model
from pm5dyn_ros.core.observer import Collision, MonitorConfig, MonitorState, NS_PER_S, observe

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
        start = time.perf_counter()
        self.samples += 1
        names = tuple(names)
        arrays = [np.asarray(a, dtype=np.float64) for a in (position, velocity, effort)]
        problem = self._problem(names, arrays)
        if problem is not None:
            return self._refuse(stamp_ns, problem)
        order = self._order
        out, self.state = observe(self.model, self.config, np.array([stamp_ns]),
                                  arrays[0][order], arrays[1][order], arrays[2][order],
                                  self.state)
        code = str(out.code[0])
        if code:
            self.rejections[code] = self.rejections.get(code, 0) + 1
            self.last_problem = f'stamp {stamp_ns / NS_PER_S:.9f} s: {code}'
        valid = bool(out.valid[0])
        if valid:
            self.valid += 1
            self.last_cond = float(out.tcp_cond[0])
        collision = out.collisions[0] if out.collisions else None
        if collision is not None:
            self.collisions.append(collision)
        self.times.append(time.perf_counter() - start)
        return LiveSample(stamp_ns, code, valid, out.tcp_force[0], float(out.tcp_cond[0]),
                          out.wrench[0], out.residual[0], collision)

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

    def _refuse(self, stamp_ns: int, code: str) -> LiveSample:
        self.rejections[code] = self.rejections.get(code, 0) + 1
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
