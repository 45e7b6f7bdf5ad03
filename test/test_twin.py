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
"""The digital twin without ROS: the brake, command checks, the timeout, what it reports."""

import math

import numpy as np
from pm5dyn_ros.core import inverse_dynamics, Model
from pm5dyn_ros.core.forward import forward_kinematics
from pm5dyn_ros.core.parameters import coerce
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES
from pm5dyn_ros.pipeline import ConfigError
from pm5dyn_ros.sim.control import default_gains, JointPDController
from pm5dyn_ros.sim.machine import MachineStatus
from pm5dyn_ros.sim.twin import Twin, TWIN_PARAMETERS
import pytest

DT = 1e-3
START = (0.15, 0.0, 0.98, 0.0, 0.0)  # the paper circle's first pose


def test_brake_holds_the_machine_until_the_first_command(model: Model) -> None:
    """Before any command the time runs on and nothing moves, gravity notwithstanding."""
    twin = Twin(model, DT, 0.05, START)
    l0 = twin.state().l
    for _ in range(200):
        state = twin.step()
    assert state.t == pytest.approx(200 * DT)
    np.testing.assert_array_equal(state.l, l0)
    np.testing.assert_array_equal(state.ld, np.zeros(5))
    np.testing.assert_array_equal(state.f, np.zeros(5))
    assert state.status == MachineStatus.OK


@pytest.mark.parametrize('values,code,words', [
    ([1.0, 2.0, 3.0, 4.0], 'wrong_length', 'commands.data has 4 values'),
    ([1.0, 2.0, math.nan, 4.0, 5.0], 'invalid_input', 'commands.data[2] = nan'),
    ([1.0, 2.0, 3.0, 4.0, math.inf], 'invalid_input', 'commands.data[4] = inf'),
])
def test_bad_commands_are_refused_named_counted_and_the_last_one_held(
        model: Model, values: list, code: str, words: str) -> None:
    """A refused command names the field and value; the last valid command stays."""
    twin = Twin(model, DT, 0.05, START)
    good = inverse_dynamics(model, START, np.zeros(5), np.zeros(5)).f  # holds it at rest
    assert twin.command(good) is None
    reason = twin.command(values)
    assert reason is not None and words in reason and 'held' in reason
    assert twin.rejected == {code: 1} and twin.commands == 1
    state = twin.step()
    np.testing.assert_array_equal(state.f, good)


def test_static_forces_hold_the_pose_and_the_timeout_lets_it_fall(model: Model) -> None:
    """The static forces of ID keep the platform still; once stale, zero force: it falls."""
    twin = Twin(model, DT, 0.02, START)
    hold = inverse_dynamics(model, START, np.zeros(5), np.zeros(5)).f
    twin.command(hold)
    for _ in range(20):
        state = twin.step()
    np.testing.assert_allclose(state.position, START[0:3], atol=1e-9)
    np.testing.assert_allclose(state.f, hold)
    assert twin.timeouts == 0
    for _ in range(30):
        state = twin.step()
    assert twin.timeouts == 1
    np.testing.assert_array_equal(state.f, np.zeros(5))
    assert state.velocity[2] < -0.05  # falling (about g * 29 ms)


def test_reported_state_is_the_machine_state(model: Model) -> None:
    """Leg lengths give back the pose by forward kinematics; the quaternion is unit."""
    twin = Twin(model, DT, 0.05, START)
    twin.command(inverse_dynamics(model, START, np.zeros(5), np.zeros(5)).f * 1.01)
    for _ in range(50):
        state = twin.step()
    fk = forward_kinematics(model, state.l, guess=START)
    np.testing.assert_allclose(fk.x[0:3], state.position, atol=1e-9)
    assert np.linalg.norm(state.orientation) == pytest.approx(1.0)
    assert state.velocity[2] > 0.0  # 1 % more than the static forces lifts it


def test_platform_wrench_enters_the_motion(model: Model) -> None:
    """With the load of case b applied, ID's forces of that load keep the platform still."""
    load = LOAD_CASES['b']
    twin = Twin(model, DT, 0.05, START)
    twin.set_wrench(load.force, load.moment, platform=True)
    twin.command(inverse_dynamics(model, START, np.zeros(5), np.zeros(5),
                                  load.force, load.moment).f)
    for _ in range(20):
        state = twin.step()
    np.testing.assert_allclose(state.position, START[0:3], atol=1e-9)
    unloaded = Twin(model, DT, 0.05, START)
    unloaded.command(inverse_dynamics(model, START, np.zeros(5), np.zeros(5)).f)
    unloaded.set_wrench(load.force, load.moment, platform=True)
    for _ in range(20):
        moved = unloaded.step()
    assert np.abs(np.subtract(moved.position, START[0:3])).max() > 1e-5


def test_pd_with_feedforward_tracks_the_circle(model: Model) -> None:
    """
    The loop the twin node runs in lockstep: from rest, the error settles to microns.

    The joint PD's gains are per leg; one mode of the coupled machine settles in about
    0.2 s at 20 Hz (docs/twin.md), hence the 1.5 s.
    """
    load = LOAD_CASES['b']
    twin = Twin(model, DT, 0.05, START)
    twin.set_wrench(load.force, load.moment, platform=True)
    pd = JointPDController(default_gains(model, 20.0))
    errors = []
    for _ in range(1500):
        x, xd, xdd = (a[0] for a in circle_trajectory(np.array([twin.t])))
        desired = inverse_dynamics(model, x, xd, xdd, load.force, load.moment)
        state = twin.state()
        errors.append(np.abs(state.l - desired.l).max())
        twin.command(pd.force(state.l, state.ld, desired.l, desired.ld, desired.f))
        assert twin.step().status == MachineStatus.OK
    assert max(errors[:100]) > 1e-3  # starting at rest on a moving trajectory
    assert max(errors[1200:]) < 1e-5


def test_twin_parameters_have_valid_defaults() -> None:
    """Every default passes its own check, and a bad rate is refused by name."""
    for name, spec in TWIN_PARAMETERS.items():
        assert coerce(spec, spec.default, ConfigError) == spec.default, name
    with pytest.raises(ConfigError, match="'rate' = 0.0: must be in \\[1.0, 20000.0\\]"):
        coerce(TWIN_PARAMETERS['rate'], 0.0, ConfigError)
    with pytest.raises(ConfigError, match="'lockstep_wait' = 0.0: must be > 0.0"):
        coerce(TWIN_PARAMETERS['lockstep_wait'], 0.0, ConfigError)
