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
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Return the demo: dynamics.launch.py plus the trajectory publisher."""
    share = get_package_share_directory('pm5dyn_ros')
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
                              description='namespace of both nodes'),
    ]
    dynamics = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'dynamics.launch.py')),
        launch_arguments={'namespace': LaunchConfiguration('namespace')}.items())
    publisher = Node(
        package='pm5dyn_ros', executable='trajectory_publisher', name='trajectory_publisher',
        namespace=LaunchConfiguration('namespace'), output='screen',
        parameters=[{'load_case': LaunchConfiguration('load_case'),
                     'rate': LaunchConfiguration('rate'),
                     'mode': LaunchConfiguration('mode'),
                     'chunk_size': LaunchConfiguration('chunk_size')}])
    return LaunchDescription(args + [dynamics, publisher])
