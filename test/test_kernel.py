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
The compiled kernel against the Python implementation it transcribes.

Both run in one process: the Python one by setting ``kernel.COMPILED`` to None. Random
models (every parameter perturbed, drive terms on) and random states, valid or not, must
give the same status flags, the same NaN pattern and the same numbers to rounding.
"""

import os
import struct

from conftest import random_states
import numpy as np
from pm5dyn_ros.core import (
    default_model, inverse_dynamics, inverse_dynamics_batch, kernel, Model,
    model_from_parameters, MODEL_PARAMETERS, WrenchFrame,
)
from pm5dyn_ros.core.kinematics import task_from_platform, task_rows_from_platform
from pm5dyn_ros.pipeline import lane
import pytest

compiled = pytest.mark.skipif(kernel.COMPILED is None,
                              reason='the compiled kernel is not built or not selected')


def perturbed_model(rng: np.random.Generator) -> Model:
    """Return the default model with every physical parameter changed a little."""
    over = {}
    for name, spec in MODEL_PARAMETERS.items():
        if name.startswith('model.geometry') and not name.endswith('_joints'):
            continue
        value = np.atleast_1d(np.asarray(spec.default, dtype=float))
        if name.endswith('_joints'):
            value = value + rng.normal(0.0, 0.01, value.shape) * (np.arange(value.size) % 3
                                                                  != 2)
        elif name == 'model.gravity':
            value = value + rng.normal(0.0, 1.0, 3)
        elif name.endswith(('viscous', 'coulomb', 'rotor_inertia')):
            value = rng.uniform(0.0, 1.0, value.shape) * {
                'viscous': 500.0, 'coulomb': 50.0, 'rotor_inertia': 1e-4}[name.split('.')[-1]]
        elif name.endswith('.inertia'):
            # one common scale and changes small beside the smallest moment, so slender
            # rods stay rigid bodies (triangle inequality of principal moments)
            value = value * rng.uniform(0.8, 1.2)
            small = value[:3].min()
            value[:3] += rng.uniform(-0.04, 0.04, 3) * small
            value[3:] = rng.normal(0.0, 0.01 * small, 3)
            if 'ups_' in name:  # axisymmetric UPS bodies: Ixx = Iyy, no products
                value[1], value[3:] = value[0], 0.0
        elif name == 'model.platform.com':
            value = rng.normal(0.0, 0.02, 3)
        else:
            value = value * rng.uniform(0.8, 1.2, value.shape)
        over[name] = value.tolist() if value.size > 1 else float(value[0])
    return model_from_parameters(over)


def both(monkeypatch: pytest.MonkeyPatch, fn, *args, **kwargs):
    """Return fn(*args) with the compiled kernel, then with the Python implementation."""
    first = fn(*args, **kwargs)
    with monkeypatch.context() as m:
        m.setattr(kernel, 'COMPILED', None)
        second = fn(*args, **kwargs)
    return first, second


def assert_same(a, b) -> None:
    """Check: same status, same NaN pattern, numbers equal to 1e-9 of their scale."""
    np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status))
    for name in ('f', 'f_rigid', 'tau_c', 'tau_c_vec', 'upu_moment', 'gamma', 'gamma_d',
                 'gamma_dd', 'l', 'ld', 'ldd', 'cond', 'stroke_margin'):
        x, y = np.asarray(getattr(a, name), float), np.asarray(getattr(b, name), float)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        ok = np.isfinite(x) & np.isfinite(y)
        np.testing.assert_array_equal(x[~ok & ~np.isnan(x)], y[~ok & ~np.isnan(y)],
                                      err_msg=name)
        scale = 1.0 if name in ('gamma', 'gamma_d', 'gamma_dd') else max(
            1.0, float(np.abs(x[ok]).max(initial=0.0)))
        if name in ('tau_c', 'tau_c_vec', 'upu_moment'):  # moments of the forces
            scale = max(scale, 0.3 * float(np.nanmax(np.abs(np.asarray(a.f)), initial=1.0)))
        if name == 'cond':
            np.testing.assert_allclose(x[ok], y[ok], rtol=1e-9, err_msg=name)
        else:
            assert np.abs(x[ok] - y[ok]).max(initial=0.0) <= 1e-9 * scale, name


@compiled
def test_random_models_and_states_single(monkeypatch: pytest.MonkeyPatch) -> None:
    """One sample at a time: 20 random models x 40 random states, both wrench frames."""
    rng = np.random.default_rng(11)
    flags = set()
    for i in range(20):
        model = perturbed_model(rng)
        assert model.has_drive_terms
        for x, xd, xdd in random_states(100 + i, 40):
            force, moment = rng.normal(0, 300, 3), rng.normal(0, 60, 3)
            frame = WrenchFrame.PLATFORM if rng.random() < 0.5 else WrenchFrame.BASE
            a, b = both(monkeypatch, inverse_dynamics, model, x, xd, xdd, force, moment,
                        frame)
            assert_same(a, b)
            flags.add(int(a.status))
    assert 0 in flags and len(flags) > 1  # valid and invalid samples were both drawn


@compiled
def test_random_batch_with_mixed_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch of 3000 random states, wrench frame chosen per sample, bad inputs among them."""
    rng = np.random.default_rng(5)
    model = perturbed_model(rng)
    states = list(random_states(3, 3000))
    x, xd, xdd = (np.array([s[k] for s in states]) for k in range(3))
    x[::97, 2] = np.nan
    xdd[::89, 4] = np.inf
    force, moment = rng.normal(0, 300, (3000, 3)), rng.normal(0, 60, (3000, 3))
    frame = rng.random(3000) < 0.5
    a, b = both(monkeypatch, inverse_dynamics_batch, model, x, xd, xdd, force, moment,
                frame)
    assert_same(a, b)
    assert (a.status == 0).sum() > 100 and (a.status != 0).sum() > 100


@compiled
def test_batch_equals_single_with_the_kernel() -> None:
    """The kernel's batch and one-sample entry points give identical rows."""
    model = default_model()
    states = list(random_states(8, 200))
    x, xd, xdd = (np.array([s[k] for s in states]) for k in range(3))
    batch = inverse_dynamics_batch(model, x, xd, xdd)
    for i in range(200):
        single = inverse_dynamics(model, x[i], xd[i], xdd[i])
        assert int(single.status) == int(batch.status[i])
        np.testing.assert_array_equal(single.f, batch.f[i])
        assert single.tau_c == batch.tau_c[i] or np.isnan(single.tau_c)


@compiled
def test_projection_matches_the_python_projection(monkeypatch: pytest.MonkeyPatch) -> None:
    """
    The kernel's projection equals task_from_platform, one sample at a time and batched.

    Random unit quaternions and rates, some with the pitch beta near +-90 degrees, where
    the Euler rates grow as 1 / cos(beta).
    """
    rng = np.random.default_rng(21)
    n = 2000
    quat = rng.normal(size=(n, 4))
    quat[::50] = [0.0, np.sin(np.pi / 4 - 1e-7), 0.0, np.cos(np.pi / 4 - 1e-7)]
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    motions = np.hstack([rng.normal(0, 0.3, (n, 3)), quat, rng.normal(0, 1.0, (n, 12))])
    rows, python_rows = both(monkeypatch, task_rows_from_platform, motions)
    assert rows.shape == (n, kernel.TASK_WIDTH)
    scale = np.maximum(1.0, np.abs(python_rows))
    assert (np.abs(rows - python_rows) <= 1e-9 * scale).all()
    for i in range(0, n, 97):
        m = motions[i].tolist()
        task = task_from_platform(m[0:3], tuple(m[3:7]), m[7:10], m[10:13], m[13:16],
                                  m[16:19])
        single = [*task.x, *task.xd, *task.xdd, task.gamma_cmd, task.gamma_d_cmd]
        np.testing.assert_allclose(rows[i], single, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match=r'motions must have shape \(N, 19\)'):
        task_rows_from_platform(motions[:, :18])


def test_parameter_layout_matches_the_model() -> None:
    """pack_model fills exactly PARAMETER_COUNT doubles, in PARAMETER_LAYOUT order."""
    model = default_model()
    packed = struct.unpack(f'{kernel.PARAMETER_COUNT}d', model.kernel_parameters)
    start = {}
    offset = 0
    for name, size in kernel.PARAMETER_LAYOUT:
        start[name] = offset
        offset += size
    assert offset == kernel.PARAMETER_COUNT == len(packed)
    assert packed[start['stroke_max']:start['stroke_max'] + 5] == model.stroke_max
    assert packed[start['upu_base_cross.inertia.xx']] == model.upu_base_cross.inertia[0]
    assert packed[start['has_drive_terms']] == 0.0
    assert packed[-7:-2] == model.reflected_mass
    assert packed[-1] == model.max_condition_number
    widths = [w for _, _, w in kernel.OUTPUT_LAYOUT]
    starts = [s for _, s, _ in kernel.OUTPUT_LAYOUT]
    assert starts == list(np.cumsum([0] + widths[:-1])) and sum(widths) == kernel.OUTPUT_WIDTH


@compiled
def test_kernel_rejects_wrong_buffer_sizes() -> None:
    """Wrong sizes raise ValueError naming what was expected, never write out of bounds."""
    params = default_model().kernel_parameters
    good_in = np.zeros((2, kernel.INPUT_WIDTH))
    need = kernel.PARAMETER_COUNT
    with pytest.raises(ValueError, match=f'model parameters: need {need} doubles'):
        kernel.COMPILED.solve(params[:-8], good_in, np.empty((2, kernel.OUTPUT_WIDTH)))
    with pytest.raises(ValueError, match='inputs: need a multiple of 22 doubles'):
        kernel.COMPILED.solve(params, np.zeros(23), np.empty(kernel.OUTPUT_WIDTH))
    need = 2 * kernel.OUTPUT_WIDTH
    with pytest.raises(ValueError, match=f'out: need {need} doubles for 2 samples'):
        kernel.COMPILED.solve(params, good_in, np.empty(kernel.OUTPUT_WIDTH))
    with pytest.raises(TypeError):
        kernel.COMPILED.solve(params, good_in, b'\0' * 8 * 2 * kernel.OUTPUT_WIDTH)
    with pytest.raises(ValueError, match='motions: need a multiple of 19 doubles'):
        kernel.COMPILED.project(np.zeros(20), np.empty(kernel.TASK_WIDTH))
    with pytest.raises(ValueError, match='out: need 34 doubles for 2 motions'):
        kernel.COMPILED.project(np.zeros(38), np.empty(kernel.TASK_WIDTH))


def test_backend_choice_is_reported() -> None:
    """backend() names the implementation; PM5DYN_KERNEL=compiled demands the kernel."""
    assert kernel.backend() == ('python' if kernel.COMPILED is None else 'compiled')
    if os.environ.get('PM5DYN_KERNEL') == 'compiled':
        assert kernel.COMPILED is not None
        assert lane.available(), 'PM5DYN_KERNEL=compiled: the fast lane must be built too'
    if os.environ.get('PM5DYN_KERNEL') == 'python':
        assert kernel.COMPILED is None
    with pytest.raises(ImportError, match='use auto, python or compiled'):
        kernel._load('fast')


def test_a_lane_that_did_not_build_fails_when_demanded(monkeypatch: pytest.MonkeyPatch) -> None:
    """PM5DYN_KERNEL=compiled turns a missing fast lane into an ImportError (CI's guard)."""
    if kernel.COMPILED is None:
        pytest.skip('the compiled kernel is not in use')

    def not_built(name: str) -> None:
        raise ImportError(f'{name} is not built')

    monkeypatch.setattr(kernel, 'import_extension', not_built)
    monkeypatch.setattr(kernel, 'CHOICE', 'auto')
    assert lane._load() is None  # auto: the Python path runs
    monkeypatch.setattr(kernel, 'CHOICE', 'compiled')
    with pytest.raises(ImportError, match='_lane is not built'):
        lane._load()
