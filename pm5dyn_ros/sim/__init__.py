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
The simulated machine (digital twin): integrators, end stops, PD + feedforward, study.

ROS-free, on numpy and the dynamics core (``pm5dyn_ros.core.forward``); docs/twin.md.
"""

from pm5dyn_ros.sim.control import (
    ControlError, default_gains, effective_masses, JointPDController, PDGains, plan, Reference,
)
from pm5dyn_ros.sim.integrator import (
    IntegratorError, rk4_step, semi_implicit_euler_step, simulate, Trajectory,
)
from pm5dyn_ros.sim.machine import MachineStatus, Side, SimulatedMachine, StopEvent, Wrench

__all__ = [
    'ControlError', 'default_gains', 'effective_masses', 'IntegratorError',
    'JointPDController', 'MachineStatus', 'PDGains', 'plan', 'Reference', 'rk4_step',
    'semi_implicit_euler_step', 'Side', 'SimulatedMachine', 'simulate', 'StopEvent',
    'Trajectory', 'Wrench',
]
