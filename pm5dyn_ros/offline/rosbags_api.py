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
The rosbags library, imported on first use: a missing installation is one clear error.

The live node never needs rosbags; the offline tools do. Importing it lazily keeps the
package importable without it and turns its absence into a ``MissingDependencyError``
that the command-line tools print as one line (what to install, and how).
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

from pm5dyn_ros.core.errors import Pm5dynError

INSTALL_HINT = ('python3 -m pip install rosbags (on a system Python that refuses pip '
                '(PEP 668), inside a venv made with python3 -m venv --system-site-packages; '
                "see the README's ROS 2 section)")


class MissingDependencyError(Pm5dynError, ImportError):
    """A Python package the offline tools need is not installed."""


@functools.lru_cache(maxsize=None)
def rosbags() -> SimpleNamespace:
    """Return the rosbags names the package uses, or raise ``MissingDependencyError``."""
    try:
        from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
        from rosbags.rosbag2.storage_mcap import McapReader
        from rosbags.typesys import get_typestore, Stores
    except ImportError as exc:
        raise MissingDependencyError(
            f'reading and writing bags needs the Python package rosbags ({exc}): '
            + INSTALL_HINT) from None
    return SimpleNamespace(Reader=Reader, ReaderError=ReaderError, StoragePlugin=StoragePlugin,
                           Writer=Writer, WriterError=WriterError, McapReader=McapReader,
                           get_typestore=get_typestore, Stores=Stores)
