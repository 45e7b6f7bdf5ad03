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
Property test of the node's message path: no input kills it or yields a bad force.

Arbitrary numbers (NaN, inf, 1e300, valid ones), frame ids and stamps are fed as real
Jazzy messages (rosbags typestore) into ``MessageAdapter``, in any order.
"""

from hypothesis import given, settings, strategies as st
import numpy as np
from pm5dyn_ros.codec.builders import motion_messages, wrench_message
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.core import default_model, inverse_dynamics
from pm5dyn_ros.pipeline import MessageAdapter, PipelineConfig

TYPES = MessageTypes.from_rosbags()
MODEL = default_model()
number = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-2.0, 2.0), st.just(0.0))
vec = st.tuples(number, number, number)
pose_position = st.one_of(vec, st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2),
                                         st.floats(0.8, 1.3)))
quat = st.one_of(st.tuples(number, number, number, number),
                 st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0)))
frame = st.sampled_from(['base', 'platform', 'world', ''])
small = st.tuples(*[st.floats(-0.5, 0.5)] * 3)
garbage = st.tuples(st.integers(0, 20), frame, pose_position, quat, vec, vec, vec, vec,
                    st.permutations([0, 1, 2]))
plausible = st.tuples(st.integers(0, 20), st.just('base'),
                      st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2),
                                st.floats(0.85, 1.2)),
                      st.just((0.0, 0.0, 0.0, 1.0)), small, small, small, small,
                      st.permutations([0, 1, 2]))
sample = st.one_of(plausible, garbage)
wrench = st.tuples(st.integers(0, 20), frame, vec, vec)


@settings(max_examples=150, deadline=None)
@given(samples=st.lists(sample, max_size=6), wrenches=st.lists(wrench, max_size=3))
def test_no_input_raises_or_publishes_a_bad_force(samples, wrenches) -> None:
    """Every published force is finite and equals the core's result for that sample."""
    proc = MessageAdapter(MODEL, PipelineConfig(), TYPES)
    for stamp, fid, force, torque in wrenches:
        proc.add_wrench(wrench_message(TYPES, stamp * 1_000_000, fid, force, torque))
    published = rejected = 0
    for stamp, fid, p, q, v, w, a, wd, order in samples:
        msgs = motion_messages(TYPES, stamp * 1_000_000, fid, p, q, v, w, a, wd)
        adders = (proc.add_pose, proc.add_twist, proc.add_accel)
        for i in order:
            out = adders[i](msgs[i])
            if out is None:
                continue
            if out.outputs is None:
                assert out.rejection is not None and out.rejection.message
                rejected += 1
                continue
            published += 1
            forces = np.asarray(out.outputs.forces.data)
            assert forces.shape == (5,) and np.isfinite(forces).all()
            assert out.result is not None and out.result.valid
            np.testing.assert_array_equal(forces, out.result.f)
            effort = np.asarray(out.outputs.joint_state.effort)
            np.testing.assert_array_equal(effort, forces)
    stats = proc.stats()  # the counters tell what the outputs showed, sample for sample
    assert stats.computed == published
    assert sum(stats.rejected.values()) == rejected
    assert stats.paired == published + rejected


def test_a_valid_sample_among_garbage_is_computed_exactly() -> None:
    """A good sample after rejected ones is computed as the core computes it."""
    proc = MessageAdapter(MODEL, PipelineConfig(), TYPES)
    bad = motion_messages(TYPES, 1, 'base', (np.nan, 0, 1), (0, 0, 0, 1), (0, 0, 0),
                          (0, 0, 0), (0, 0, 0), (0, 0, 0))
    for m, add in zip(bad, (proc.add_pose, proc.add_twist, proc.add_accel)):
        out = add(m)
    assert out is not None and out.outputs is None
    good = motion_messages(TYPES, 2, 'base', (0.1, 0.0, 0.98), (0, 0, 0, 1), (0, 0.3, 0),
                           (0, 0, 0), (-0.6, 0, 0), (0, 0, 0))
    for m, add in zip(good, (proc.add_pose, proc.add_twist, proc.add_accel)):
        out = add(m)
    ref = inverse_dynamics(MODEL, (0.1, 0.0, 0.98, 0.0, 0.0), (0, 0.3, 0, 0, 0),
                           (-0.6, 0, 0, 0, 0))
    np.testing.assert_allclose(np.asarray(out.outputs.forces.data), ref.f, rtol=1e-12)
