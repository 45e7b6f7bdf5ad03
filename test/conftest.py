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
"""Shared fixtures: the default model, the independent reference, random valid states."""

import importlib
import os
from typing import Iterator, Tuple

import numpy as np
from pm5dyn_ros.core import default_model, kernel, Model
import pytest
import reference_dynamics

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, '..', 'config', 'pm5dyn.yaml')

State = Tuple[np.ndarray, np.ndarray, np.ndarray]

#: Test dependencies that test modules import at their top (requirements-test.txt). Without
#: one, pytest would stop at the first import error having collected nothing; this says
#: what to install instead. Optional ones (pinocchio, mcap, ROS) skip the tests they serve.
REQUIRED = ('hypothesis', 'rosbags', 'scipy')


def missing_requirements() -> Tuple[str, ...]:
    """Return the REQUIRED modules that cannot be imported."""
    missing = []
    for name in REQUIRED:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    return tuple(missing)


def pytest_configure(config: pytest.Config) -> None:
    """Stop with one line naming the missing test dependencies, before any collection."""
    missing = missing_requirements()
    if missing:
        raise pytest.UsageError(
            f'the tests need {", ".join(missing)}: python3 -m pip install -r '
            'requirements-test.txt (under ROS, in the venv the README describes)')


@pytest.fixture(scope='session')
def model() -> Model:
    """Return the embedded default: the paper's machine."""
    return default_model()


@pytest.fixture(scope='session')
def excitation(model: Model):
    """Return the designed excitation for identification (default settings, seed 0; ~10 s)."""
    from pm5dyn_ros.ident import design_excitation
    return design_excitation(model, seed=0)


@pytest.fixture(scope='session')
def ref_model() -> dict:
    """Return the independent reference's model, read from config/pm5dyn.yaml."""
    return reference_dynamics.load_reference_model(CONFIG)


def random_states(seed: int, count: int) -> Iterator[State]:
    """Yield random task states spread over the workspace (valid or not)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        x = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2),
                      rng.uniform(0.85, 1.2), rng.uniform(-0.35, 0.35),
                      rng.uniform(-0.35, 0.35)])
        xd = rng.normal(0.0, [0.3, 0.3, 0.2, 0.6, 0.6])
        xdd = rng.normal(0.0, [2.0, 2.0, 1.5, 4.0, 4.0])
        yield x, xd, xdd


def random_valid_states(model: Model, seed: int, count: int) -> list:
    """Return ``count`` random states that the core reports as valid."""
    from pm5dyn_ros.core import inverse_dynamics
    out = []
    for x, xd, xdd in random_states(seed, 20 * count):
        if inverse_dynamics(model, x, xd, xdd).valid:
            out.append((x, xd, xdd))
            if len(out) == count:
                return out
    raise AssertionError('could not draw enough valid random states')


def pytest_report_header() -> str:
    """Say which dynamics implementation the tests exercise (``PM5DYN_KERNEL``)."""
    where = kernel.COMPILED.__file__ if kernel.COMPILED is not None else kernel.__file__
    return f'pm5dyn_ros dynamics: {kernel.backend()} ({where})'
