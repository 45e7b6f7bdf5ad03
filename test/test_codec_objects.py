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
"""Message objects (rosbags' Jazzy classes) read, checked by the rules, and built."""

import math

import numpy as np
from pm5dyn_ros.codec import cdr
from pm5dyn_ros.codec.builders import (
    diagnostic_array, header, motion_messages, OutputBuilder, wrench_message,
)
from pm5dyn_ros.codec.message_types import MessageTypes
from pm5dyn_ros.codec.objects import accel_values, pose_values, twist_values, wrench_values
from pm5dyn_ros.codec.stamps import ns_to_sec_nanosec, stamp_to_ns
from pm5dyn_ros.core import default_model, inverse_dynamics
from pm5dyn_ros.core.kinematics import euler_rotation, quaternion_from_matrix
from pm5dyn_ros.pipeline.rules import (
    checked_pose, checked_vectors, MessageError, normalized_quaternion,
)
import pytest
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = MessageTypes.from_rosbags(TYPESTORE)
JOINTS = ['leg1', 'leg2', 'leg3', 'leg4', 'leg5']


def pose_from_msg(msg, tolerance):
    """Read and check a PoseStamped as the pipeline does: (stamp, frame, 7 values)."""
    v = pose_values(msg)
    return v.stamp_ns, v.frame_id, checked_pose(v.values, tolerance)


def twist_from_msg(msg):
    """Read and check a TwistStamped as the pipeline does."""
    return checked_vectors(twist_values(msg).values, 'desired_twist.twist',
                           ('linear', 'angular'))


def accel_from_msg(msg):
    """Read and check an AccelStamped as the pipeline does."""
    return checked_vectors(accel_values(msg).values, 'desired_accel.accel',
                           ('linear', 'angular'))


def wrench_from_msg(msg):
    """Read and check a WrenchStamped as the pipeline does."""
    return checked_vectors(wrench_values(msg).values, 'external_wrench.wrench',
                           ('force', 'torque'))


def _motion(stamp_ns=1_500_000_123, q=(0.0, 0.0, 0.0, 1.0), p=(0.1, -0.05, 0.98)):
    return motion_messages(TYPES, stamp_ns, 'base', p, q, (0.1, 0.2, 0.3),
                           (0.01, 0.02, 0.03), (1.0, 2.0, 3.0), (0.4, 0.5, 0.6))


def test_stamps_round_trip_and_split():
    assert ns_to_sec_nanosec(3_000_000_007) == (3, 7)
    assert ns_to_sec_nanosec(-1) == (-1, 999_999_999)
    hdr = header(TYPES, 12_345_678_901, 'base')
    assert (hdr.stamp.sec, hdr.stamp.nanosec, hdr.frame_id) == (12, 345_678_901, 'base')
    assert stamp_to_ns(hdr.stamp) == 12_345_678_901


def test_motion_messages_convert_back_exactly():
    pose, twist, accel = _motion()
    stamp, frame, values = pose_from_msg(pose, 1e-6)
    assert stamp == 1_500_000_123 and frame == 'base'
    assert values == (0.1, -0.05, 0.98, 0.0, 0.0, 0.0, 1.0)
    assert twist_from_msg(twist) == (0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
    assert accel_from_msg(accel) == (1.0, 2.0, 3.0, 0.4, 0.5, 0.6)
    assert twist_values(twist).stamp_ns == accel_values(accel).stamp_ns == stamp


def test_wrench_round_trip():
    msg = wrench_message(TYPES, 7, 'platform', (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    ws = wrench_values(msg)
    assert (ws.stamp_ns, ws.frame_id, wrench_from_msg(msg)) == (
        7, 'platform', (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))


@pytest.mark.parametrize('axis', ['x', 'y', 'z'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_fields_are_named(axis, bad):
    pose, twist, accel = _motion()
    setattr(pose.pose.position, axis, bad)
    with pytest.raises(MessageError) as err:
        pose_from_msg(pose, 1e-3)
    assert err.value.field == f'desired_pose.pose.position.{axis}'
    assert err.value.code == 'invalid_input'
    assert f'desired_pose.pose.position.{axis}' in str(err.value)
    setattr(twist.twist.angular, axis, bad)
    with pytest.raises(MessageError, match=f'desired_twist.twist.angular.{axis}'):
        twist_from_msg(twist)
    setattr(accel.accel.linear, axis, bad)
    with pytest.raises(MessageError, match=f'desired_accel.accel.linear.{axis}'):
        accel_from_msg(accel)
    wrench = wrench_message(TYPES, 0, 'base', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    setattr(wrench.wrench.torque, axis, bad)
    with pytest.raises(MessageError, match=f'external_wrench.wrench.torque.{axis}'):
        wrench_from_msg(wrench)


def test_quaternion_nan_named():
    with pytest.raises(MessageError) as err:
        normalized_quaternion((0.0, 0.0, 0.0, math.nan), 'q', 1e-3)
    assert err.value.field == 'q.w'


def test_zero_quaternion_rejected():
    with pytest.raises(MessageError) as err:
        normalized_quaternion((0.0, 0.0, 0.0, 0.0), 'q', 1e-3)
    assert err.value.code == 'zero_quaternion'
    assert 'zero quaternion' in str(err.value)


def test_slightly_unnormalized_quaternion_is_normalized():
    q = normalized_quaternion((0.0, 0.0, 0.0, 1.0005), 'q', 1e-3)
    assert q == (0.0, 0.0, 0.0, 1.0)
    s = math.sqrt(0.5) * (1 - 4e-4)
    q = normalized_quaternion((s, 0.0, 0.0, s), 'q', 1e-3)
    assert math.isclose(math.hypot(q[0], q[3]), 1.0, rel_tol=1e-15)


def test_unnormalized_quaternion_beyond_tolerance_rejected():
    with pytest.raises(MessageError) as err:
        normalized_quaternion((0.0, 0.0, 0.0, 1.01), 'q', 1e-3)
    assert err.value.code == 'unnormalized_quaternion'
    assert '1.01' in str(err.value)


@pytest.mark.parametrize('angles', [(0.0, 0.0, 0.0), (0.3, -0.2, 0.1), (3.0, 0.1, -2.9),
                                    (0.1, 1.5, 0.2), (-2.0, -1.0, 3.1)])
def test_quaternion_from_matrix(angles):
    rot = euler_rotation(*(f(a) for a in angles for f in (math.sin, math.cos)))
    qx, qy, qz, qw = quaternion_from_matrix(rot)
    back = np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
    np.testing.assert_allclose(back, np.array(rot), atol=1e-14)
    assert qw >= 0.0


def _result():
    model = default_model()
    return inverse_dynamics(model, (0.1, 0.05, 0.98, 0.02, -0.01), (0.1, 0.2, 0.0, 0.1, 0.0),
                            (1.0, -1.0, 0.5, 0.0, 0.2))


def test_output_builder_fields_equal_result():
    res = _result()
    builder = OutputBuilder(TYPES, JOINTS, 'base')
    out = builder.sample(5_000_000_001, res, trajectory_time_from_start_ns=2_000_000)
    np.testing.assert_array_equal(out.forces.data, res.f)
    assert out.forces.layout.dim[0].size == 5
    js = out.joint_state
    assert stamp_to_ns(js.header.stamp) == 5_000_000_001 and js.name == JOINTS
    np.testing.assert_array_equal(js.position, res.l)
    np.testing.assert_array_equal(js.velocity, res.ld)
    np.testing.assert_array_equal(js.effort, res.f)
    vec = out.constraint_torque
    assert vec.header.frame_id == 'base'
    np.testing.assert_array_equal([vec.vector.x, vec.vector.y, vec.vector.z], res.tau_c_vec)
    assert out.constraint_torque_scalar.data == res.tau_c
    traj = out.joint_trajectory
    assert traj.joint_names == JOINTS and len(traj.points) == 1
    point = traj.points[0]
    np.testing.assert_array_equal(point.positions, res.l)
    np.testing.assert_array_equal(point.velocities, res.ld)
    np.testing.assert_array_equal(point.accelerations, res.ldd)
    np.testing.assert_array_equal(point.effort, res.f)
    assert stamp_to_ns(point.time_from_start) == 2_000_000
    # the objects are what the node's encoder writes as bytes, byte for byte
    enc = cdr.OutputEncoder(JOINTS, 'base')  # the builder's default constraint joint too
    stamp = 5_000_000_001
    assert bytes(TYPESTORE.serialize_cdr(out.forces, out.forces.__msgtype__)) == enc.forces(res.f)
    assert bytes(TYPESTORE.serialize_cdr(js, js.__msgtype__)) == enc.joint_state(
        stamp, res.l, res.ld, res.f)
    assert bytes(TYPESTORE.serialize_cdr(vec, vec.__msgtype__)) == enc.constraint_torque(
        stamp, res.tau_c_vec)


def test_output_builder_without_trajectory_and_independent_arrays():
    res = _result()
    builder = OutputBuilder(TYPES, JOINTS, 'base')
    out = builder.sample(0, res)
    assert out.joint_trajectory is None
    out.forces.data[0] = 12345.0
    assert res.f[0] != 12345.0 and out.joint_state.effort[0] == res.f[0]


def test_diagnostic_array():
    msg = diagnostic_array(TYPES, 10, 1, 'pm5dyn: dynamics', 'dropped samples', 'pm5',
                           [('computed', '3'), ('dropped', '1')])
    status = msg.status[0]
    assert status.level == 1 and status.name == 'pm5dyn: dynamics'
    assert [(kv.key, kv.value) for kv in status.values] == [('computed', '3'), ('dropped', '1')]
    raw = TYPESTORE.serialize_cdr(msg, msg.__msgtype__)
    assert TYPESTORE.deserialize_cdr(raw, msg.__msgtype__).status[0].message == 'dropped samples'
