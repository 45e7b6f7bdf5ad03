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
The bytes codec against rclpy's own serialization (the real ROS 2 type support).

``cdr.OutputEncoder`` must produce exactly what ``rclpy.serialization`` produces from the
message objects ``OutputBuilder`` builds with rclpy's classes, and the decoders must read
what rclpy serializes. Skips without rclpy.
"""

import numpy as np
from pm5dyn_ros import paper
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.builders import (
    OutputBuilder, task_messages, task_trajectory_message, wrench_message,
)
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.objects import trajectory_rows
from pm5dyn_ros.core import default_model, inverse_dynamics_batch
import pytest

try:  # no module-level skip: under launch_testing's plugin it would end the collection
    from rclpy.serialization import serialize_message as serialize
    TYPES = MessageTypes.from_ros()
except ImportError:
    serialize = TYPES = None
pytestmark = pytest.mark.skipif(TYPES is None, reason='needs rclpy and the ROS 2 messages')
MODEL = default_model()
NS = 1_000_000_000


@pytest.mark.parametrize('joints,base,constraint', [
    (('leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5'), 'base', 'leg_1_upu_constraint'),
    (('a', 'bb', 'ccc', 'dddd', 'eeeee'), 'machine/base_link', 'c'),
])
def test_outputs_equal_rclpy_serialization(joints, base, constraint) -> None:
    times = paper.sample_times(20.0)[:9]
    res = inverse_dynamics_batch(MODEL, *paper.circle_trajectory(times))
    builder = OutputBuilder(TYPES, joints, base, constraint)
    encoder = cdr.OutputEncoder(joints, base, constraint)
    stamps = [NS + int(round(t * NS)) for t in times]
    for i, stamp in enumerate(stamps):
        row = type(res)(**{name: np.asarray(getattr(res, name))[i]
                           for name in res.__dataclass_fields__})
        msgs = builder.sample(stamp, row)
        assert encoder.forces(res.f[i]) == serialize(msgs.forces)
        assert encoder.joint_state(stamp, res.l[i], res.ld[i], res.f[i]) == \
            serialize(msgs.joint_state)
        assert encoder.constraint_torque(stamp, res.tau_c_vec[i]) == \
            serialize(msgs.constraint_torque)
        assert encoder.constraint_torque_scalar(float(res.tau_c[i])) == \
            serialize(msgs.constraint_torque_scalar)
    tfs = np.arange(len(times), dtype=np.int64) * 1_000_000 + 5
    traj = builder.trajectory(stamps[0], res, tfs)
    sec, nanosec = np.divmod(tfs, NS)
    assert encoder.joint_trajectory(stamps[0], sec, nanosec, res.l, res.ld, res.ldd,
                                    res.f) == serialize(traj.joint_trajectory)
    assert encoder.constraint_trajectory(stamps[0], sec, nanosec, res.tau_c) == \
        serialize(traj.constraint_torque_trajectory)


def test_decoders_read_rclpy_serialization() -> None:
    x, xd, xdd = paper.circle_trajectory(np.array([0.1, 0.2, 0.3]))
    stamp = 3 * NS + 7
    pose, twist, accel = task_messages(TYPES, MODEL, stamp, 'base', x[0], xd[0], xdd[0])
    p = cdr.decode_pose_stamped(serialize(pose))
    assert (p.stamp_ns, p.frame_id) == (stamp, 'base')
    assert p.values == (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z,
                        pose.pose.orientation.x, pose.pose.orientation.y,
                        pose.pose.orientation.z, pose.pose.orientation.w)
    t = cdr.decode_twist_stamped(serialize(twist)).values
    assert t[3:6] == (twist.twist.angular.x, twist.twist.angular.y, twist.twist.angular.z)
    a = cdr.decode_accel_stamped(serialize(accel)).values
    assert a[0:3] == (accel.accel.linear.x, accel.accel.linear.y, accel.accel.linear.z)
    w = wrench_message(TYPES, stamp, 'platform', (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert cdr.decode_wrench_stamped(serialize(w)).values == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    msg = task_trajectory_message(TYPES, MODEL, stamp, 'base', 'platform', [0, 10, 20], x, xd,
                                  xdd)
    decoded = cdr.decode_multidof_trajectory(serialize(msg), 'platform')
    np.testing.assert_array_equal(decoded.rows, trajectory_rows(msg, 'platform').rows)
    np.testing.assert_array_equal(decoded.time_from_start_ns, [0, 10, 20])
