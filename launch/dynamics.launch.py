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
Launch the dynamics node with a params file, a namespace and the forces remap.

``forces_topic`` remaps feedforward/forces for a consumer that adds the feedforward to
its own position feedback. Never remap it onto an effort controller's ``~/commands`` alone:
that drives the machine with no position feedback (README, "Feeding a ros2_control
controller": a joint_trajectory_controller with effort, or ``pd_node``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the launch description (see the launch arguments for the options)."""
    default_params = os.path.join(get_package_share_directory('pm5dyn_ros'), 'config',
                                  'pm5dyn.yaml')
    args = [
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameters file with the model'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its relative topics'),
        DeclareLaunchArgument('forces_topic', default_value='feedforward/forces',
                              description='remap of feedforward/forces, for a consumer '
                                          'that adds it to position feedback'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='log level of the node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true: run on /clock (e.g. the digital twin)'),
    ]
    node = Node(
        package='pm5dyn_ros', executable='dynamics_node', name='dynamics_node',
        namespace=LaunchConfiguration('namespace'), output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    {'use_sim_time': LaunchConfiguration('use_sim_time')}],
        remappings=[('feedforward/forces', LaunchConfiguration('forces_topic'))],
        arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')])
    return LaunchDescription(args + [node])
