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
ament_python build of pm5dyn_ros; also installs with plain ``pip install .``.

The dynamics kernel ``pm5dyn_ros/core/_kernel.c`` and the node's fast lane
``pm5dyn_ros/pipeline/_lane.c`` are optional C extensions: where no C compiler or Python
headers exist, the build goes on and the package runs the Python implementation
(``pm5dyn_ros.core.kernel.backend()`` and ``pm5dyn_ros.pipeline.lane.available()`` tell
which one runs).
"""

from glob import glob
import os

from setuptools import Extension, find_packages, setup

package_name = 'pm5dyn_ros'
# colcon builds outside the source tree: give the extension an absolute source path.
here = os.path.dirname(os.path.abspath(__file__))


def extension(name: str) -> Extension:
    """Return the optional C extension ``pm5dyn_ros.<name>`` built from ``<name>.c``."""
    parts = name.split('.')
    return Extension(
        'pm5dyn_ros.' + name,
        sources=[os.path.join(here, 'pm5dyn_ros', *parts[:-1], parts[-1] + '.c')],
        depends=[os.path.join(here, 'pm5dyn_ros', 'core', 'kernel_api.h')],
        extra_compile_args=['-O2', '-std=c99', '-fno-fast-math'],
        libraries=['m'],
        optional=True,
    )


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    ext_modules=[extension('core._kernel'), extension('pipeline._lane')],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'rosbags>=0.10', 'matplotlib', 'scipy',
                      'cvxpy>=1.5'],
    zip_safe=False,
    maintainer='pm5dyn_ros maintainers',
    maintainer_email='maintainers@pm5dyn-ros.invalid',
    description='Feedforward inverse dynamics of the 4-UPS-UPU 5-DOF parallel machine tool',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'pm5dyn-trajectory = pm5dyn_ros.offline.cli.trajectory:entry',
            'pm5dyn-replay = pm5dyn_ros.offline.cli.replay:entry',
            'pm5dyn-paper = pm5dyn_ros.offline.cli.paper:entry',
            'dynamics_node = pm5dyn_ros.node.dynamics_node:main',
            'pm5dyn-closedloop = pm5dyn_ros.offline.cli.closedloop:entry',
            'pm5dyn-identify = pm5dyn_ros.offline.cli.identify:entry',
            'pm5dyn-monitor = pm5dyn_ros.offline.cli.monitor:entry',
            'pd_node = pm5dyn_ros.node.pd_node:main',
            'trajectory_publisher = pm5dyn_ros.node.trajectory_publisher:main',
            'twin_node = pm5dyn_ros.node.twin_node:main',
            'monitor_node = pm5dyn_ros.node.monitor_node:main',
        ],
    },
)
