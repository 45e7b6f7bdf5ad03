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
import importlib.util
import os
from pathlib import Path
from typing import Iterator, Optional, Tuple

import numpy as np
from pm5dyn_ros.core import default_model, kernel, Model
from pm5dyn_ros.offline.rosbags_api import MissingDependencyError
import pytest
import reference_dynamics

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, '..', 'config', 'pm5dyn.yaml')

State = Tuple[np.ndarray, np.ndarray, np.ndarray]

#: Test dependencies that test modules import at their top (requirements-test.txt). A
#: module that cannot be imported without one is collected as one skipped test naming it
#: (``pytest_pycollect_makemodule``), and every other module still runs: under ROS's
#: system Python without the README's venv, ``colcon test`` runs what it can and says what
#: to install. Optional ones (pinocchio, mcap, ROS) skip inside their modules.
REQUIRED = ('hypothesis', 'rosbags', 'scipy')
INSTALL = ('python3 -m pip install -r requirements-test.txt (under ROS, in the venv the '
           'README describes)')


def missing_dependency(module: str) -> str:
    """
    Import the test module ``module``; return the REQUIRED package it lacks, or ''.

    Only a missing REQUIRED package (or rosbags as the package itself reports it) is an
    answer: any other import error propagates, so a broken module still fails.
    """
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        root = (exc.name or '').split('.')[0]
        if root not in REQUIRED:
            raise
        return root
    except MissingDependencyError:
        return 'rosbags'
    return ''


def requires(*packages: str) -> pytest.MarkDecorator:
    """Mark tests that need ``packages`` at run time (a tool's bags, the consistent fit)."""
    missing = [name for name in packages if importlib.util.find_spec(name) is None]
    return pytest.mark.skipif(bool(missing), reason=f'needs {", ".join(missing)}: {INSTALL}')


class MissingDependencyItem(pytest.Item):
    """The one test of a module that needs a missing package: skipped, naming it."""

    def __init__(self, *, package: str, **kwargs) -> None:
        """Stand for a module that needs ``package``."""
        super().__init__(**kwargs)
        self.package = package

    def runtest(self) -> None:
        """Skip, saying what to install."""
        pytest.skip(f'{self.path.name} needs {self.package}: {INSTALL}')

    def reportinfo(self) -> Tuple[str, int, str]:
        """Name the module."""
        return str(self.path), 0, self.name


class MissingDependencyModule(pytest.File):
    """A test module not imported because a REQUIRED package is missing."""

    def __init__(self, *, package: str, **kwargs) -> None:
        """Collect a module that needs ``package``."""
        super().__init__(**kwargs)
        self.package = package

    def collect(self) -> Iterator[pytest.Item]:
        """Yield the one skipped stand-in."""
        yield MissingDependencyItem.from_parent(self, name=f'needs_{self.package}',
                                                package=self.package)


@pytest.hookimpl(tryfirst=True)
def pytest_pycollect_makemodule(module_path: Path, parent: pytest.Collector
                                ) -> Optional[pytest.File]:
    """Collect a test module that lacks a REQUIRED package as one skip (``REQUIRED``)."""
    if module_path.parent != Path(HERE) or module_path.name == 'conftest.py':
        return None
    package = missing_dependency(module_path.stem)
    if not package:
        return None  # imported: pytest (or launch_testing) collects it as usual
    return MissingDependencyModule.from_parent(parent, path=module_path, package=package)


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
