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
"""Model building from parameters and YAML, and its validation messages."""

import math
import os

from pm5dyn_ros.core import (
    default_model, model_from_parameters, model_from_yaml, MODEL_PARAMETERS, model_parameters,
    ModelError,
)
from pm5dyn_ros.core.parameters import flatten_parameters
import pytest
import yaml

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'pm5dyn.yaml')


def test_config_file_equals_embedded_default() -> None:
    """config/pm5dyn.yaml holds exactly the embedded default, every parameter listed."""
    with open(CONFIG) as f:
        params = yaml.safe_load(f)['dynamics_node']['ros__parameters']
    flat = {k: v for k, v in flatten_parameters(params).items() if k.startswith('model.')}
    assert set(flat) == set(MODEL_PARAMETERS)
    for name, spec in MODEL_PARAMETERS.items():
        value = flat[name]
        expected = spec.default
        if isinstance(expected, tuple):
            assert all(isinstance(v, float) for v in value), f'{name}: write floats for ROS'
            assert tuple(value) == pytest.approx(expected, abs=1e-15), name
        else:
            assert isinstance(value, float), f'{name}: write a float for ROS'
            assert value == pytest.approx(expected, abs=1e-15), name
    assert model_from_yaml(CONFIG) == default_model()


def test_config_file_node_parameters_equal_the_node_defaults() -> None:
    """The node section of config/pm5dyn.yaml equals PipelineConfig's defaults, typed."""
    import dataclasses
    from pm5dyn_ros.pipeline import PipelineConfig
    with open(CONFIG) as f:
        params = yaml.safe_load(f)['dynamics_node']['ros__parameters']
    node_params = {k: v for k, v in params.items() if k != 'model'}
    defaults = dataclasses.asdict(PipelineConfig())
    assert list(node_params) == list(defaults)
    for name, value in defaults.items():
        got = node_params[name]
        assert (list(got) if isinstance(value, tuple) else got) == (
            list(value) if isinstance(value, tuple) else value), name
        assert type(got) is (list if isinstance(value, tuple) else type(value)), name


def test_config_file_and_readme_tables_are_generated_from_the_tables() -> None:
    """config/pm5dyn.yaml and the README tables are the generator's output, unedited."""
    import subprocess
    import sys
    root = os.path.join(os.path.dirname(CONFIG), '..')
    r = subprocess.run([sys.executable, os.path.join(root, 'tools', 'gen_params.py'),
                        '--check'], capture_output=True, text=True, cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr


def test_default_is_the_spec_machine() -> None:
    """Spot checks of the defaults of docs/model.md §12."""
    m = default_model()
    assert m.base_joints[1] == pytest.approx((0.55 * math.cos(math.radians(72)),
                                              0.55 * math.sin(math.radians(72)), 0.0))
    assert m.platform_joints[2] == pytest.approx((0.30 * math.cos(math.radians(110)),
                                                  0.30 * math.sin(math.radians(110)), 0.0))
    assert m.platform.mass == 105.85 and m.ups_piston.com_offset == 0.44
    assert m.upu_piston.inertia[:3] == (0.600, 0.600, 0.0018)
    assert m.gravity == (0.0, 0.0, -9.81)


def test_partial_override_and_round_trip() -> None:
    """Unlisted parameters keep their defaults; model_parameters round-trips."""
    m = model_from_parameters({'model.platform.mass': 120.0})
    assert m.platform.mass == 120.0 and m.ups_cylinder.mass == 26.0
    assert model_from_parameters(model_parameters(m)) == m


@pytest.mark.parametrize('key', ['dynamics_node', '/dynamics_node', '/**', '/ns/dynamics_node'])
def test_yaml_node_keys(tmp_path, key: str) -> None:
    """The parameters file may use the node name, a namespace or the wildcard."""
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({key: {'ros__parameters': {
        'model': {'platform': {'mass': 99.0}}, 'other_param': 3}}}))
    assert model_from_yaml(path).platform.mass == 99.0


def test_yaml_errors(tmp_path) -> None:
    """Unreadable or wrong files get a ModelError naming the file."""
    with pytest.raises(ModelError, match='cannot read'):
        model_from_yaml(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('other_node:\n  ros__parameters: {}\n')
    with pytest.raises(ModelError, match='no "dynamics_node: ros__parameters:"'):
        model_from_yaml(bad)
    bad.write_text('[1, 2]')
    with pytest.raises(ModelError, match='not a ROS 2 parameters file'):
        model_from_yaml(bad)


I6 = 'model.platform.inertia'


@pytest.mark.parametrize('name, value, message', [
    ('model.platfrom.mass', 1.0, "unknown parameter; did you mean 'model.platform.mass'"),
    ('model.actuator.viscous', 1.0, "did you mean 'model.actuators.viscous'"),
    ('model.spindle.mass', 1.0, r'the known ones are model\.\*, model\.actuators\.\*'),
    ('model.platform.mass', 0.0, 'must be > 0'),
    ('model.platform.mass', -3.0, 'must be > 0'),
    ('model.platform.mass', math.nan, 'must be finite'),
    ('model.platform.mass', 'heavy', 'expected a number'),
    ('model.platform.mass', True, 'expected a number'),
    ('model.gravity', (0.0, -9.81), 'expected 3 numbers, got 2'),
    ('model.gravity', (0.0, math.inf, 0.0), 'finite'),
    ('model.gravity', 'down', 'expected a list of 3 numbers'),
    (I6, (1.0, 1.0, -1.0, 0.0, 0.0, 0.0), 'not positive definite'),
    (I6, (1.0, 1.0, 3.0, 0.0, 0.0, 0.0), 'triangle inequality'),
    (I6, (1.0, 1.0, 1.0, 2.0, 0.0, 0.0), 'not positive definite'),
    ('model.ups_cylinder.inertia', (1.2, 1.22, 0.05, 0.0, 0.0, 0.0), 'axisymmetric'),
    ('model.ups_piston.inertia', (0.5, 0.5, 0.05, 0.01, 0.0, 0.0), 'axisymmetric'),
    ('model.geometry.upu_base_axis', (0.0, 0.0, 0.0), 'unit vector'),
    ('model.geometry.upu_platform_axis', (1.0, 1.0, 0.0), 'unit vector'),
    ('model.geometry.stroke_min', (0.9, 0.9, 1.5, 0.9, 0.9), 'leg 3: stroke_min 1.5 >= '),
    ('model.geometry.stroke_max', (1.4, 1.4, 1.4, 1.4, 0.95), 'leg 5 length'),
    ('model.geometry.home_pose', (0.0, 0.0, 1.6, 0.0, 0.0), 'outside its stroke'),
    ('model.geometry.max_condition_number', 20.0, 'near-singular'),
    ('model.geometry.max_condition_number', 0.5, 'must be >= 1.0'),
    ('model.actuators.screw_lead', (0.01, 0.0, 0.01, 0.01, 0.01), 'must be > 0'),
    ('model.actuators.viscous', (0.0, -1.0, 0.0, 0.0, 0.0), 'must be >= 0.0'),
    ('model.ups_cylinder.com_offset', -0.1, 'must be >= 0.0'),
])
def test_invalid_parameters_are_rejected_with_name_and_value(name, value, message) -> None:
    """Each invalid parameter raises ModelError naming the parameter and the value."""
    with pytest.raises(ModelError, match=message) as err:
        model_from_parameters({name: value})
    assert err.value.parameter.startswith('model.')
    assert repr(err.value.parameter) in str(err.value)


def test_model_is_immutable() -> None:
    """The model cannot be changed after validation."""
    m = default_model()
    with pytest.raises(AttributeError):
        m.max_condition_number = 5.0  # type: ignore[misc]
    assert isinstance(m.base_joints, tuple) and isinstance(m.platform.inertia, tuple)


def test_every_parameter_is_documented() -> None:
    """Every parameter has a unit and a description (for the docs and ROS descriptors)."""
    for spec in MODEL_PARAMETERS.values():
        assert spec.unit and spec.description and spec.name.startswith('model.')
