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
The digital twin's logic without ROS: the simulated machine driven by force commands.

``Twin`` wraps a ``SimulatedMachine`` (sim/machine.py) with the interface a drive
presents to a ros2_control controller: it takes actuator force commands (five forces,
as a forward_command_controller sends them) and an optional external wrench, holds the
last valid command for at most ``command_timeout`` (zero force after that), refuses a
command with the wrong length or a non-finite value with a named reason (counted), and
steps the machine at a fixed ``dt``; until the first valid command it is held at rest
(a drive's brake), while the time runs on. ``state`` gives what the twin publishes: leg
lengths, rates and applied forces, and the platform's pose and twist in {A}.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from pm5dyn_ros.core import Model, WrenchFrame
from pm5dyn_ros.core.kinematics import platform_rows_from_task
from pm5dyn_ros.core.parameters import ParameterSpec, spec_table
from pm5dyn_ros.sim.machine import MachineStatus, SimulatedMachine, Wrench

#: The twin's own parameters (the model's are MODEL_PARAMETERS, read from the same file).
TWIN_PARAMETERS: Dict[str, ParameterSpec] = spec_table(
    ParameterSpec('model_file', '', '', 'parameters file of the simulated machine (its '
                  'dynamics_node or /** section); empty: the model.* parameters',
                  read_only=True),
    ParameterSpec('rate', 1000.0, 'Hz', 'simulation steps per second', low=1.0,
                  high=20000.0, read_only=True),
    ParameterSpec('sim_clock', True, '', 'publish the simulation time on /clock (run the '
                  'other nodes with use_sim_time); false: stamp with the wall clock',
                  read_only=True),
    ParameterSpec('command_timeout', 0.05, 's', 'a command applies for at most this long '
                  '(simulation time) after it arrived; then zero force applies', low=0.0),
    ParameterSpec('lockstep', True, '', 'with sim_clock: take the next step when the '
                  'command that answers the last one arrives, so the loop through DDS has '
                  'one step of delay whatever the load (the simulation time then runs as '
                  'fast as the loop)', read_only=True),
    ParameterSpec('lockstep_wait', 0.1, 's', 'in lockstep, wait at most this long (wall '
                  'time) for the answer; then step with the held command (the brake '
                  'before the first one)', low=0.0, low_open=True, read_only=True),
    ParameterSpec('joint_names', ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5'), '',
                  'names of the five actuators in joint_states, legs 1..5', read_only=True),
    ParameterSpec('base_frame', 'base', '', 'frame_id of the platform pose and twist',
                  read_only=True),
    ParameterSpec('platform_frame', 'platform', '', 'frame_id of a platform-frame '
                  'external wrench', read_only=True),
    ParameterSpec('initial_pose', (0.0, 0.0, 0.98, 0.0, 0.0), 'm, rad', 'pose (X, Y, Z, '
                  'alpha, beta) the machine starts at, at rest', read_only=True),
)


@dataclass(frozen=True)
class TwinState:
    """
    What the twin publishes after a step.

    l, ld: leg lengths and rates (5,); f: the forces applied over the step (5,);
    position, orientation (x, y, z, w), velocity, omega: the platform in {A};
    status: the machine's flags (END_STOP, FAULT).
    """

    t: float
    l: np.ndarray  # noqa: E741 (the leg lengths' name in the docs)
    ld: np.ndarray
    f: np.ndarray
    position: Tuple[float, ...]
    orientation: Tuple[float, ...]
    velocity: Tuple[float, ...]
    omega: Tuple[float, ...]
    status: MachineStatus


class Twin:
    """The simulated machine behind a drive's interface (see the module docstring)."""

    def __init__(self, model: Model, dt: float, command_timeout: float,
                 x0: Optional[Sequence[float]] = None) -> None:
        """Start the machine at rest at ``x0`` (default: the model's home pose)."""
        self.machine = SimulatedMachine(model, x=None if x0 is None else np.asarray(x0),
                                        dt=dt)
        self.command_timeout = float(command_timeout)
        self._command = np.zeros(5)
        self._command_time = -math.inf
        self._wrench = Wrench()
        self.applied = np.zeros(5)
        self.commands = 0
        self.rejected: Dict[str, int] = {}
        self.timeouts = 0
        self.last_rejection = ''

    @property
    def t(self) -> float:
        """Return the simulation time (s)."""
        return self.machine.t

    def command(self, values: Sequence[float]) -> Optional[str]:
        """Take a force command, in N for legs 1..5; return why it was refused, or None."""
        v = np.asarray(values, dtype=np.float64).ravel()
        if v.shape != (5,):
            return self._refuse('wrong_length', f'commands.data has {v.size} values: '
                                'expected the five actuator forces, legs 1..5')
        if not np.isfinite(v).all():
            k = int(np.flatnonzero(~np.isfinite(v))[0])
            return self._refuse('invalid_input', f'commands.data[{k}] = {float(v[k])!r}: not a '
                                'finite number')
        self._command, self._command_time = v, self.machine.t
        self.commands += 1
        return None

    def _refuse(self, code: str, text: str) -> str:
        self.rejected[code] = self.rejected.get(code, 0) + 1
        self.last_rejection = text + ' (the last valid command is held)'
        return self.last_rejection

    def set_wrench(self, force: Sequence[float], moment: Sequence[float],
                   platform: bool) -> None:
        """Apply an external wrench (platform or base frame) from the next step on."""
        self._wrench = Wrench(tuple(map(float, force)), tuple(map(float, moment)),
                              WrenchFrame.PLATFORM if platform else WrenchFrame.BASE)

    def step(self) -> TwinState:
        """
        Advance by dt under the held command (zero once it is older than the timeout).

        Before the first command the brake holds the machine: only the time advances.
        """
        if self._command_time == -math.inf:
            self.machine.t += self.machine.dt
            return self.state()
        fresh = self.machine.t - self._command_time <= self.command_timeout
        if not fresh and self._command_time > -math.inf and self.applied.any():
            self.timeouts += 1
        self.applied = self._command if fresh else np.zeros(5)
        self.machine.step(self.applied, self._wrench)
        return self.state()

    def state(self) -> TwinState:
        """Return the current state as the twin publishes it."""
        m = self.machine
        l, ld = m.sense()
        row = platform_rows_from_task(m.model, m.x, m.xd, np.zeros(5))[0].tolist()
        return TwinState(m.t, l, ld, self.applied.copy(), tuple(row[0:3]), tuple(row[3:7]),
                         tuple(row[7:10]), tuple(row[10:13]), m.status)
