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
The monitor's settings: the parameter table, its checked values, ``MonitorConfig``.

``MONITOR_PARAMETERS`` is the one definition of the monitor's parameters (the live node
declares them, ``pm5dyn-monitor`` reads them from a parameters file, docs/monitor.md §8);
``monitor_config`` turns checked values into the ``MonitorConfig`` the observer takes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Mapping, Tuple

from pm5dyn_ros.core.errors import ParameterError
from pm5dyn_ros.core.parameters import coerce, ParameterSpec, ParameterValue, spec_table

NS_PER_S = 1_000_000_000
#: Samples settle this many time constants 1/K after the observer's seed.
SETTLE_TIME_CONSTANTS = 3.0

#: The monitor's parameters (the model's are MODEL_PARAMETERS, read from the same file).
MONITOR_PARAMETERS: Dict[str, ParameterSpec] = spec_table(
    ParameterSpec('model_file', '', '', 'parameters file of the model to monitor with (its '
                  'dynamics_node or /** section, e.g. an identified.yaml); empty: the '
                  'model.* parameters', read_only=True),
    ParameterSpec('bandwidth', 50.0, 'Hz', 'observer bandwidth K / (2 pi): the residual is '
                  'the load through a first-order low pass of this corner (docs/monitor.md)',
                  low=0.0, low_open=True, high=10000.0),
    ParameterSpec('tcp', (0.0, 0.0, 0.0), 'm', 'tool centre point in the platform frame '
                  '{B}: where the estimated force acts'),
    ParameterSpec('collision_force', 1000.0, 'N', 'an estimated TCP force magnitude above '
                  'this is a collision onset', low=0.0, low_open=True),
    ParameterSpec('rearm_fraction', 0.8, '1', 'after an onset, the detector re-arms once '
                  'the force falls below this fraction of collision_force', low=0.0,
                  high=1.0, low_open=True),
    ParameterSpec('max_gap', 0.05, 's', 'a longer interval between accepted joint states '
                  'restarts the observer (no estimate across it)', low=0.0, low_open=True),
    ParameterSpec('jump_tolerance', 0.001, 'm', 'a sample whose length step from the last '
                  'accepted one differs from its rates (trapezoid) by more than this on a '
                  'leg is rejected: a position glitch would read as a huge acceleration',
                  low=0.0, low_open=True),
    ParameterSpec('joint_names', ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5'), '',
                  'names of the five actuators in joint_states, legs 1..5', read_only=True),
    ParameterSpec('base_frame', 'base', '', 'frame_id of the published wrench (the base '
                  'frame {A})', read_only=True),
    ParameterSpec('qos_depth', 100, 'messages', 'history depth of the reliable keep-last '
                  'QoS of joint_states and the outputs', low=1, high=10000, read_only=True),
    ParameterSpec('diagnostics_period', 1.0, 's', 'period of /diagnostics', low=0.01,
                  high=3600.0, read_only=True),
)


@dataclass(frozen=True)
class MonitorConfig:
    """The observer's and detector's settings (``MONITOR_PARAMETERS``)."""

    bandwidth: float = 50.0
    tcp: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    collision_force: float = 1000.0
    rearm_fraction: float = 0.8
    max_gap: float = 0.05
    jump_tolerance: float = 0.001

    @property
    def gain(self) -> float:
        """Return K = 2 pi bandwidth (1/s)."""
        return 2.0 * math.pi * self.bandwidth

    @property
    def settle_ns(self) -> int:
        """Return the settling time after a seed (ns)."""
        return int(round(SETTLE_TIME_CONSTANTS / self.gain * NS_PER_S))


class MonitorParameterError(ParameterError):
    """A monitor parameter is malformed or breaks its rule."""


def monitor_values(overrides: Mapping[str, Any]) -> Dict[str, ParameterValue]:
    """
    Return every MONITOR_PARAMETERS value: the checked overrides, else the default.

    Names that are not monitor parameters are ignored (a file also holds the model's).
    """
    values = {name: spec.default for name, spec in MONITOR_PARAMETERS.items()}
    for name, raw in overrides.items():
        if name in MONITOR_PARAMETERS:
            values[name] = coerce(MONITOR_PARAMETERS[name], raw, MonitorParameterError)
    return values


def monitor_config(values: Mapping[str, Any]) -> MonitorConfig:
    """Return the MonitorConfig of (checked) monitor parameter values."""
    v = monitor_values(values)
    return MonitorConfig(float(v['bandwidth']), tuple(v['tcp']),  # type: ignore[arg-type]
                         float(v['collision_force']), float(v['rearm_fraction']),
                         float(v['max_gap']), float(v['jump_tolerance']))
