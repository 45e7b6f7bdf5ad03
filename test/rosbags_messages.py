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
Messages built and serialized by rosbags (the oracle), for the codec and lane tests.

The Jazzy typestore's own classes and ``serialize_cdr``: nothing of the package's codec,
so what the tests compare against is independent of it.
"""

from typing import Any, Sequence

import numpy as np
from rosbags.typesys import get_typestore, Stores

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
NS = 1_000_000_000
MULTIDOF = 'trajectory_msgs/msg/MultiDOFJointTrajectory'


def header(stamp_ns: int, frame_id: str) -> Any:
    """Return a rosbags std_msgs/Header."""
    sec, nanosec = divmod(stamp_ns, NS)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame_id)


def vec3(v: Sequence[float]) -> Any:
    """Return a rosbags Vector3."""
    return T['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def stamped_message(kind: str, stamp_ns: int, frame_id: str, v: Sequence[float]) -> Any:
    """Return a rosbags PoseStamped/TwistStamped/AccelStamped/WrenchStamped."""
    hdr = header(stamp_ns, frame_id)
    v = [float(x) for x in v]
    if kind == 'pose':
        return T['geometry_msgs/msg/PoseStamped'](header=hdr, pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=v[0], y=v[1], z=v[2]),
            orientation=T['geometry_msgs/msg/Quaternion'](x=v[3], y=v[4], z=v[5], w=v[6])))
    if kind == 'wrench':
        return T['geometry_msgs/msg/WrenchStamped'](header=hdr, wrench=T[
            'geometry_msgs/msg/Wrench'](force=vec3(v[0:3]), torque=vec3(v[3:6])))
    cls, inner = {'twist': ('TwistStamped', 'Twist'), 'accel': ('AccelStamped', 'Accel')}[kind]
    return T[f'geometry_msgs/msg/{cls}'](header=hdr, **{kind: T[f'geometry_msgs/msg/{inner}'](
        linear=vec3(v[0:3]), angular=vec3(v[3:6]))})


def serialize(msg: Any, typename: str, little_endian: bool = True) -> bytes:
    """Return rosbags' serialization as bytes."""
    return bytes(TS.serialize_cdr(msg, typename, little_endian=little_endian))


def transform(v: np.ndarray) -> Any:
    """Return a rosbags Transform of 7 numbers."""
    return T['geometry_msgs/msg/Transform'](translation=vec3(v[0:3]), rotation=T[
        'geometry_msgs/msg/Quaternion'](x=float(v[3]), y=float(v[4]), z=float(v[5]),
                                        w=float(v[6])))


def twist(v: np.ndarray) -> Any:
    """Return a rosbags Twist of 6 numbers."""
    return T['geometry_msgs/msg/Twist'](linear=vec3(v[0:3]), angular=vec3(v[3:6]))


def multidof_message(stamp_ns: int, frame_id: str, joint_names: Sequence[str],
                     values: np.ndarray, counts: np.ndarray, tfs_ns: Sequence[int]) -> Any:
    """
    Return a rosbags MultiDOFJointTrajectory.

    ``values`` (N, J', 19) holds enough entries for every point; point k has counts[k]
    = (transforms, velocities, accelerations) of them.
    """
    dur = T['builtin_interfaces/msg/Duration']
    points = []
    for k, (nt, nv, na) in enumerate(counts):
        sec, nanosec = divmod(int(tfs_ns[k]), NS)
        points.append(T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[transform(values[k, i, 0:7]) for i in range(nt)],
            velocities=[twist(values[k, i, 7:13]) for i in range(nv)],
            accelerations=[twist(values[k, i, 13:19]) for i in range(na)],
            time_from_start=dur(sec=sec, nanosec=nanosec)))
    return T[MULTIDOF](header=header(stamp_ns, frame_id), joint_names=list(joint_names),
                       points=points)
