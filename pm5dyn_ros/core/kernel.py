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
The compiled kernel's data layout, and which implementation ``dynamics`` runs.

``_kernel.c`` is a transcription of ``kinematics`` and ``dynamics._solve`` into C, built
as an optional extension by ``setup.py``. Both implementations write one sample's results
as one row of ``OUTPUT_WIDTH`` doubles laid out by ``OUTPUT_LAYOUT``, status flags
included, so the packaging and NaN-masking in ``dynamics`` are shared. The environment
variable ``PM5DYN_KERNEL`` chooses: ``auto`` (default: compiled when built, else
Python), ``python`` (the Python reference implementation), ``compiled`` (the kernel, and
an ImportError if it was not built; the fast lane too, ``pipeline.lane``). It is read
once, at import (``CHOICE``).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import struct
import sys
from types import ModuleType
from typing import Any, Dict, Optional, Tuple

import numpy as np

#: Model values in the order of the ``P_*`` offsets in ``_kernel.c``: (name, doubles).
PARAMETER_LAYOUT: Tuple[Tuple[str, int], ...] = (
    ('gravity', 3), ('base_joints', 15), ('platform_joints', 15), ('stroke_min', 5),
    ('stroke_max', 5), ('upu_base_axis', 3), ('upu_platform_axis', 3),
    ('platform.mass', 1), ('platform_com', 3), ('platform_rotational_inertia', 6),
    ('ups_cylinder.mass', 1), ('ups_cylinder.com_offset', 1), ('ups_piston.mass', 1),
    ('ups_piston.com_offset', 1), ('ups_transverse_inertia', 1), ('upu_flange.mass', 1),
    ('upu_base_cross.inertia.xx', 1), ('upu_cylinder.mass', 1),
    ('upu_cylinder.com_offset', 1), ('upu_piston.mass', 1), ('upu_piston.com_offset', 1),
    ('upu_rod_inertia', 6), ('upu_platform_cross.mass', 1),
    ('upu_platform_cross.inertia', 6), ('viscous', 5), ('coulomb', 5),
    ('coulomb_velocity', 1), ('reflected_mass', 5), ('has_drive_terms', 1),
    ('max_condition_number', 1),
)
PARAMETER_COUNT = sum(size for _, size in PARAMETER_LAYOUT)

#: A sample's input row: x (5), xd (5), xdd (5), force (3), moment (3), platform frame
#: flag (1.0: the wrench is in {B}; 0.0: in {A}).
INPUT_WIDTH = 22

#: One sample's results: (name, first column, width); the ``DynamicsResult`` fields plus
#: ``solvable`` (1.0 where the UPU constraint and chain are regular), ``finite`` (1.0
#: where every force, torque, leg and margin output and gamma_dd are finite) and
#: ``status`` (the ``result.Status`` flags).
OUTPUT_LAYOUT: Tuple[Tuple[str, int, int], ...] = (
    ('f', 0, 5), ('f_rigid', 5, 5), ('tau_c_vec', 10, 3), ('upu_moment', 13, 3),
    ('l', 16, 5), ('ld', 21, 5), ('ldd', 26, 5), ('stroke_margin', 31, 5),
    ('tau_c', 36, 1), ('gamma', 37, 1), ('gamma_d', 38, 1), ('gamma_dd', 39, 1),
    ('cond', 40, 1), ('solvable', 41, 1), ('finite', 42, 1), ('status', 43, 1),
)
OUTPUT_WIDTH = 44
#: Columns the ``finite`` flag covers: f .. stroke_margin, and gamma_dd.
CHECKED_COLUMNS = 36
COLUMN: Dict[str, int] = {name: start for name, start, _ in OUTPUT_LAYOUT}
#: A commanded platform motion row (``project``): p (3), quaternion x y z w (4), pdot (3),
#: omega (3), pddot (3), omegadot (3); and its task row: x (5), xd (5), xdd (5),
#: gamma_cmd, gamma_d_cmd.
MOTION_WIDTH = 19
TASK_WIDTH = 17


def import_extension(name: str) -> ModuleType:
    """
    Import the compiled module ``name`` from this package, else from a copy on ``sys.path``.

    ``colcon test`` imports the package from its source tree, while ``colcon build``
    compiled the extensions into the install space; loading those means the tests
    exercise the code that ``ros2 run`` runs (the layout checks catch a copy built from
    other sources). Raises ImportError when it was not built.
    """
    try:
        return importlib.import_module(name)
    except ImportError:
        pass
    parts = name.split('.')
    for entry in sys.path:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(entry or os.curdir, *parts[:-1], parts[-1] + suffix)
            spec = importlib.util.spec_from_file_location(name, path)
            if spec is None or spec.loader is None or not os.path.isfile(path):
                continue
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            sys.modules[name] = module
            return module
    raise ImportError(f'{name} is not built (no C compiler at install time?)')


def _load(choice: str) -> Optional[ModuleType]:
    if choice not in ('auto', 'python', 'compiled'):
        raise ImportError(f'PM5DYN_KERNEL={choice!r}: use auto, python or compiled')
    if choice == 'python':
        return None
    try:
        _kernel = import_extension('pm5dyn_ros.core._kernel')
    except ImportError:
        if choice == 'compiled':
            raise
        return None
    counts = (_kernel.PARAMETER_COUNT, _kernel.INPUT_COUNT, _kernel.OUTPUT_COUNT,
              _kernel.MOTION_COUNT, _kernel.TASK_COUNT)
    expected = (PARAMETER_COUNT, INPUT_WIDTH, OUTPUT_WIDTH, MOTION_WIDTH, TASK_WIDTH)
    if counts != expected:
        raise ImportError(f'pm5dyn_ros.core._kernel layout {counts} does not match '
                          f'kernel.py {expected}: rebuild the package')
    return _kernel


#: ``PM5DYN_KERNEL`` as read at import: 'auto', 'python' or 'compiled'.
CHOICE = os.environ.get('PM5DYN_KERNEL', 'auto')
#: The compiled module, or None when the Python implementation runs.
COMPILED: Optional[ModuleType] = _load(CHOICE)


def backend() -> str:
    """Return the implementation ``dynamics`` runs: ``'compiled'`` or ``'python'``."""
    return 'python' if COMPILED is None else 'compiled'


def pack_model(model: Any) -> bytes:
    """
    Return a ``Model``'s values as PARAMETER_COUNT native doubles (PARAMETER_LAYOUT).

    ``Model`` calls this once, on construction (``Model.kernel_parameters``).
    """
    values = []
    for name, size in PARAMETER_LAYOUT:
        obj: object = model
        for part in name.split('.'):
            obj = obj[0] if part == 'xx' else getattr(obj, part)  # type: ignore[index]
        flat = np.ravel(np.asarray(obj, dtype=np.float64))
        if flat.size != size:  # pragma: no cover - the layout is fixed with the Model
            raise ValueError(f'kernel parameter {name}: {flat.size} values, layout {size}')
        values.extend(flat.tolist())
    return struct.pack(f'{PARAMETER_COUNT}d', *values)


def project(motions: np.ndarray) -> np.ndarray:
    """Run the kernel's projection on (N, MOTION_WIDTH) rows; return (N, TASK_WIDTH)."""
    if COMPILED is None:
        raise RuntimeError('the compiled kernel is not in use (kernel.backend() == python)')
    motions = np.ascontiguousarray(motions, dtype=np.float64)
    out = np.empty((motions.shape[0], TASK_WIDTH))
    COMPILED.project(motions, out)
    return out


def solve(parameters: bytes, inputs: np.ndarray) -> np.ndarray:
    """Run the compiled kernel on (N, INPUT_WIDTH) inputs; return (N, OUTPUT_WIDTH) rows."""
    if COMPILED is None:
        raise RuntimeError('the compiled kernel is not in use (kernel.backend() == python)')
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    out = np.empty((inputs.shape[0], OUTPUT_WIDTH))
    COMPILED.solve(parameters, inputs, out)
    return out
