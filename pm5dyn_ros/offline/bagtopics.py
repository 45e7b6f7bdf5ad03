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
Topic names and types of the offline tools' bags, and ``--topics`` remapping.

The names are the node's relative topic names with a leading '/' (a bag stores absolute
names); ``name:=/other/name`` remaps one of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Dict, Iterable

from pm5dyn_ros.core.errors import Pm5dynError
from pm5dyn_ros.pipeline.topics import DIAGNOSTICS, TOOL_TOPICS, TOPICS

#: node topic name -> message type (every topic a bag of the offline tools may hold).
TOPIC_TYPES: Dict[str, str] = {name: topic.msgtype
                               for name, topic in {**TOPICS, **TOOL_TOPICS}.items()
                               if name != DIAGNOSTICS}


class RemapError(Pm5dynError, ValueError):
    """A ``--topics`` remap is malformed or names an unknown topic."""


@dataclass(frozen=True)
class BagTopics:
    """Bag topic name of each node topic (default: '/' + the node's name)."""

    names: Dict[str, str] = field(
        default_factory=lambda: {name: '/' + name for name in TOPIC_TYPES})

    def __getitem__(self, node_name: str) -> str:
        """Return the bag topic of a node topic name."""
        return self.names[node_name]

    def types(self, node_names: Iterable[str]) -> Dict[str, str]:
        """Return ``{bag topic: message type}`` for the given node topic names."""
        return {self.names[n]: TOPIC_TYPES[n] for n in node_names}

    def remapped(self, remaps: Iterable[str]) -> 'BagTopics':
        """Return a copy with ``name:=/bag/name`` remaps applied (several per comma)."""
        names = dict(self.names)
        for item in (r.strip() for text in remaps for r in text.split(',')):
            if not item:
                continue
            key, sep, value = item.partition(':=')
            key = key.strip().lstrip('/')
            value = value.strip()
            if not sep or not value:
                raise RemapError(f'bad topic remap {item!r}: expected NAME:=/bag/topic')
            if key not in names:
                raise RemapError(f'unknown topic {key!r} in remap {item!r}; known: '
                                 + ', '.join(sorted(names)))
            names[key] = value if value.startswith('/') else '/' + value
        if len(set(names.values())) != len(names):
            raise RemapError('topic remaps map two topics onto the same bag topic')
        return replace(self, names=names)
