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
The whole chain: the paper's circle (trajectory_publisher) into the dynamics node.

``ros2 launch pm5dyn_ros demo.launch.py load_case:=b rate:=1000.0``
(``mode:=trajectory chunk_size:=10`` streams MultiDOFJointTrajectory chunks instead); watch
``ros2 topic echo /feedforward/forces`` and ``ros2 topic echo /diagnostics``.

``twin:=true`` closes the loop on the simulated machine, on its simulation time: the
twin (``twin_node``, the machine of ``twin_params_file``) takes the commands of a PD
controller (``pd_node``) that adds the dynamics node's forces (``feedforward:=false``:
PD alone); compare ``/joint_states`` with ``/feedforward/joint_state``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the demo: dynamics.launch.py, the trajectory publisher, optionally the twin."""
    share = get_package_share_directory('pm5dyn_ros')
    params = os.path.join(share, 'config', 'pm5dyn.yaml')
    ns, twin = LaunchConfiguration('namespace'), LaunchConfiguration('twin')
    sim_time = twin  # the twin publishes /clock: with it, every node runs on it
    args = [
        DeclareLaunchArgument('load_case', default_value='a',
                              description='paper load case a, b or c'),
        DeclareLaunchArgument('rate', default_value='1000.0',
                              description='trajectory sample rate [Hz]'),
        DeclareLaunchArgument('mode', default_value='three_topics',
                              description='three_topics or trajectory'),
        DeclareLaunchArgument('chunk_size', default_value='1',
                              description='points per desired_trajectory message'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes'),
        DeclareLaunchArgument('twin', default_value='false',
                              description='true: the digital twin and a PD controller, on '
                                          'simulation time'),
        DeclareLaunchArgument('twin_params_file', default_value=params,
                              description='parameters file of the simulated (true) machine'),
        DeclareLaunchArgument('twin_rate', default_value=LaunchConfiguration('rate'),
                              description='simulation steps per second [Hz] (default: '
                                          'rate, so every step has its desired state)'),
        DeclareLaunchArgument('feedforward', default_value='true',
                              description='false: the PD controller without the forces'),
        DeclareLaunchArgument('pd_bandwidth', default_value='20.0',
                              description='bandwidth of the PD gains [Hz]'),
    ]
    dynamics = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'dynamics.launch.py')),
        launch_arguments={'namespace': ns, 'use_sim_time': sim_time}.items())
    publisher = Node(
        package='pm5dyn_ros', executable='trajectory_publisher', name='trajectory_publisher',
        namespace=ns, output='screen',
        parameters=[{'load_case': LaunchConfiguration('load_case'),
                     'rate': LaunchConfiguration('rate'),
                     'mode': LaunchConfiguration('mode'),
                     'chunk_size': LaunchConfiguration('chunk_size'),
                     'use_sim_time': sim_time}])
    twin_node = Node(
        package='pm5dyn_ros', executable='twin_node', name='twin_node', namespace=ns,
        output='screen', condition=IfCondition(twin),
        parameters=[{'model_file': LaunchConfiguration('twin_params_file'),
                     'rate': LaunchConfiguration('twin_rate'),
                     'initial_pose': [0.15, 0.0, 0.98, 0.0, 0.0]}])  # the circle's start
    controller = Node(
        package='pm5dyn_ros', executable='pd_node', name='pd_node', namespace=ns,
        output='screen', condition=IfCondition(twin),
        parameters=[{'feedforward': LaunchConfiguration('feedforward'),
                     'bandwidth': LaunchConfiguration('pd_bandwidth'), 'use_sim_time': True}])
    return LaunchDescription(args + [dynamics, publisher, twin_node, controller])
