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
The model of a 4-UPS-UPU machine: immutable data, no behaviour (docs/model.md 2-4).

A ``Model`` holds the machine's parameters in structured form (vectors as tuples, rigid
bodies as ``Body``) plus the values derived from them once (summed inertias, reflected
rotor masses, the kernel's packed parameter vector). It is built and validated by
``pm5dyn_ros.core.build`` (``default_model``, ``model_from_parameters``,
``model_from_yaml``); the algorithms (``kinematics``, ``dynamics``) are free functions
that take it, as in Pinocchio. Per-sample quantities never live here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Tuple

from pm5dyn_ros.core import kernel
from pm5dyn_ros.core.limits import DriveLimits

Vec3f = Tuple[float, float, float]
Inertia = Tuple[float, float, float, float, float, float]  # Ixx Iyy Izz Ixy Ixz Iyz


@dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg), inertia about its CoM in its body frame, CoM offset (m)."""

    mass: float
    inertia: Inertia
    com_offset: float = 0.0


def _sum_inertia(a: Inertia, b: Inertia) -> Inertia:
    return tuple(x + y for x, y in zip(a, b))  # type: ignore[return-value]


@dataclass(frozen=True)
class Model:
    """
    An immutable 4-UPS-UPU model; leg 1 is the UPU leg, legs 2..5 the UPS legs.

    The derived fields (``init=False``) are computed from the others on construction:
    ``reflected_mass`` = rotor_inertia (2 pi / screw_lead)^2 (kg), ``has_drive_terms``
    (any friction or rotor inertia), ``platform_rotational_inertia`` (platform + flange,
    both fixed to {B}), ``upu_rod_inertia`` (UPU cylinder + piston, one frame and motion),
    ``ups_transverse_inertia`` (UPS cylinder + piston Ixx) and ``kernel_parameters`` (the
    values packed for the compiled kernel, ``kernel.PARAMETER_LAYOUT``). ``limits`` are the
    drives' limits (``core.limits``, docs/limits.md); the dynamics do not read them.
    """

    gravity: Vec3f
    base_joints: Tuple[Vec3f, ...]
    platform_joints: Tuple[Vec3f, ...]
    stroke_min: Tuple[float, ...]
    stroke_max: Tuple[float, ...]
    upu_base_axis: Vec3f
    upu_platform_axis: Vec3f
    home_pose: Tuple[float, ...]
    max_condition_number: float
    platform: Body
    platform_com: Vec3f
    ups_cylinder: Body
    ups_piston: Body
    upu_base_cross: Body
    upu_cylinder: Body
    upu_piston: Body
    upu_platform_cross: Body
    upu_flange: Body
    viscous: Tuple[float, ...]
    coulomb: Tuple[float, ...]
    coulomb_velocity: float
    rotor_inertia: Tuple[float, ...]
    screw_lead: Tuple[float, ...]
    limits: DriveLimits = field(default_factory=DriveLimits)
    reflected_mass: Tuple[float, ...] = field(init=False, repr=False, compare=False)
    has_drive_terms: bool = field(init=False, repr=False, compare=False)
    platform_rotational_inertia: Inertia = field(init=False, repr=False, compare=False)
    upu_rod_inertia: Inertia = field(init=False, repr=False, compare=False)
    ups_transverse_inertia: float = field(init=False, repr=False, compare=False)
    kernel_parameters: bytes = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Compute the derived fields (the dataclass is frozen: set them once here)."""
        derived = {
            'reflected_mass': tuple(j * (2.0 * math.pi / lead) ** 2
                                    for j, lead in zip(self.rotor_inertia, self.screw_lead)),
            'has_drive_terms': any(v != 0.0 for v in
                                   self.viscous + self.coulomb + self.rotor_inertia),
            'platform_rotational_inertia': _sum_inertia(self.platform.inertia,
                                                        self.upu_flange.inertia),
            'upu_rod_inertia': _sum_inertia(self.upu_cylinder.inertia,
                                            self.upu_piston.inertia),
            'ups_transverse_inertia': self.ups_cylinder.inertia[0] + self.ups_piston.inertia[0],
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'kernel_parameters', kernel.pack_model(self))
