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
"""The vectorised output encoder gives exactly rosbags' bytes for every message."""

import numpy as np
import pytest

from pm5dyn_ros.bagio import jazzy_typestore
from pm5dyn_ros.cdrbatch import output_values, OUTPUT_TYPES, OutputEncoder
from pm5dyn_ros.core import default_model, inverse_dynamics_batch, WrenchFrame
from pm5dyn_ros.messages import MessageTypes, OutputBuilder
from pm5dyn_ros.paper import circle_trajectory, LOAD_CASES, sample_times
from pm5dyn_ros.pipeline import _result_row


@pytest.mark.parametrize('base_frame,joints', [
    ('base', ('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5')),
    ('b', ('a', 'bb', 'ccc', 'dddd', 'eeeee')),
    ('machine/base_link', ('x1', 'x2', 'x3', 'x4', 'long_actuator_name_5')),
])
def test_encoder_equals_serialize_cdr_byte_for_byte(base_frame, joints) -> None:
    typestore = jazzy_typestore()
    builder = OutputBuilder(MessageTypes.from_rosbags(typestore), joints, base_frame)
    encoder = OutputEncoder(typestore, builder)
    t = sample_times(50.0)
    n = len(t)
    load = LOAD_CASES['b']
    res = inverse_dynamics_batch(default_model(), *circle_trajectory(t),
                                 np.tile(load.force, (n, 1)), np.tile(load.moment, (n, 1)),
                                 WrenchFrame.PLATFORM)
    # stamps across second boundaries, zero, and before the epoch
    stamps = np.concatenate([np.array([0, 999_999_999, -1_500_000_000]),
                             1_000_000_000 + np.round(t[3:] * 1e9).astype(np.int64)])
    encoded = encoder.encode(stamps, output_values(res))
    assert [len(e) for e in encoded] == [n] * 4
    for i in range(n):
        out = builder.build(int(stamps[i]), _result_row(res, i))
        msgs = (out.forces, out.joint_state, out.constraint_torque,
                out.constraint_torque_scalar)
        for k, (msg, msgtype) in enumerate(zip(msgs, OUTPUT_TYPES)):
            assert encoded[k][i] == bytes(typestore.serialize_cdr(msg, msgtype)), (i, k)
