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
Reading and writing rosbag2 bags (sqlite3 and mcap) with ``rosbags``, without ROS.

Messages are typed with the ROS 2 Jazzy typestore and streamed one at a time, so memory
does not grow with the bag. Every failure is one of the typed ``BagError`` subclasses
below, worded for the command line.
"""

from __future__ import annotations

from contextlib import suppress
import enum
import functools
import os
from pathlib import Path
import shutil
from types import TracebackType
from typing import (
    Any, Dict, Iterable, Iterator, List, Mapping, NamedTuple, Optional, Sequence, Tuple,
    Type, TYPE_CHECKING,
)

import numpy as np
from pm5dyn_ros.core.errors import Pm5dynError
from pm5dyn_ros.offline import mcap_block, mcap_read
from pm5dyn_ros.offline.rosbags_api import rosbags

if TYPE_CHECKING:  # pragma: no cover
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

#: Messages per list of ``BagReader.raw_batches`` when rosbags reads.
BATCH = 4096
#: rosbag2 metadata version written (the one ROS 2 Jazzy writes).
BAG_VERSION = 9


class Storage(enum.Enum):
    """rosbag2 storage plugin of a bag."""

    MCAP = 'mcap'
    SQLITE3 = 'sqlite3'


class BagError(Pm5dynError):
    """Base class of the bag errors; the message is meant for the user."""


class NotABagError(BagError):
    """The path does not exist or is not a rosbag2 bag."""


class CorruptBagError(BagError):
    """The bag is damaged; ``messages_read`` messages were read before the damage."""

    def __init__(self, path: Path, reason: str, messages_read: int = 0,
                 last_time_ns: Optional[int] = None) -> None:
        """Record where the damage was found."""
        self.path = path
        self.reason = reason
        self.messages_read = messages_read
        self.last_time_ns = last_time_ns
        where = ('' if last_time_ns is None
                 else f', the last at bag time {last_time_ns * 1e-9:.9f} s')
        super().__init__(f'bag {str(path)!r} is corrupt or truncated ({reason}); '
                         f'{messages_read} messages were read before it{where}')


class MissingTopicError(BagError):
    """Required topics are not in the bag."""

    def __init__(self, path: Path, missing: List[str], available: Mapping[str, str]) -> None:
        """Record the missing topics and the bag's topics."""
        self.missing = missing
        self.available = dict(available)
        have = ', '.join(f'{t} ({m})' for t, m in sorted(available.items())) or 'none'
        super().__init__(f'bag {str(path)!r} has no topic {", ".join(missing)}; '
                         f'its topics: {have}')


class MessageTypeError(BagError):
    """A topic has another message type than required."""

    def __init__(self, topic: str, expected: str, found: str) -> None:
        """Record the topic, the type wanted and the type found."""
        self.topic = topic
        self.expected = expected
        self.found = found
        super().__init__(f'topic {topic} has type {found}, expected {expected}')


class OutputExistsError(BagError):
    """An output exists (and may not be replaced), or cannot be made where asked."""


def jazzy_typestore() -> 'Typestore':
    """Return a fresh ROS 2 Jazzy typestore (message classes and CDR codecs)."""
    rb = rosbags()
    return rb.get_typestore(rb.Stores.ROS2_JAZZY)


def prepare_output(path: Path, force: bool) -> None:
    """
    Make ``path`` free for a new output file (CSV, plot, YAML, JSON): remove it if ``force``.

    ``--force`` replaces only what the tool itself would write: a plain file (or a
    symbolic link, which is removed, not its target). A folder is never removed. A
    missing folder is fine when it can be made (the tool makes it when it writes), so a
    bad path fails here, before any computing.
    """
    if _exists(path, force):
        if path.is_dir() and not path.is_symlink():
            raise OutputExistsError(f'output {str(path)!r} is a folder, not a file; not '
                                    'removing it even with --force')
        path.unlink()
    folder = path.absolute().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent  # the nearest existing folder, where the rest is made
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise OutputExistsError(f'cannot write {str(path)!r}: {str(folder)!r} is not a '
                                'folder this user can write in')


def make_folder(path: Path) -> None:
    """Make the folder of an output file ``path``; OutputExistsError naming it if it fails."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputExistsError(f'cannot write {str(path)!r}: its folder cannot be made '
                                f'({exc.strerror or exc})') from exc


def prepare_bag_output(path: Path, force: bool) -> None:
    """
    Make ``path`` free for a new bag folder, removing an old one only when ``force``.

    ``--force`` replaces only what the tool itself would write: a bag folder (it holds
    metadata.yaml) or an empty folder. A plain file or any other folder is refused, so a
    mistyped ``-o precious.yaml --force`` never deletes unrelated data.
    """
    if not _exists(path, force):
        return
    if path.is_symlink():
        path.unlink()
    elif not path.is_dir():
        raise OutputExistsError(f'output {str(path)!r} is a file, not a bag folder; not '
                                'removing it even with --force')
    elif (path / 'metadata.yaml').exists() or not any(path.iterdir()):
        shutil.rmtree(path)
    else:
        raise OutputExistsError(f'output {str(path)!r} is a non-empty folder that is not '
                                'a bag; not removing it even with --force')


def _exists(path: Path, force: bool) -> bool:
    """Whether ``path`` exists (a dangling link too); raise when it does and not ``force``."""
    if not path.exists() and not path.is_symlink():
        return False
    if not force:
        raise OutputExistsError(f'output {str(path)!r} exists (use --force to overwrite)')
    return True


class BagMessage(NamedTuple):
    """One message: topic, bag (receive) time in ns, message object (or its bytes)."""

    topic: str
    time_ns: int
    msg: Any


@functools.lru_cache(maxsize=None)
def _salvage_reader() -> type:
    """
    Return the class of an mcap reader for files cut off before their footer.

    A recorder that crashed leaves such a file; the reader scans the records from the
    start, and the scan stops with ``ReaderError`` at the cut.
    """
    rb = rosbags()

    class SalvageMcapReader(rb.McapReader):  # type: ignore[misc, name-defined]

        def _open(self) -> None:
            assert self.bio
            if self.bio.read(8) != b'\x89MCAP0\r\n':
                raise rb.ReaderError('File magic is invalid.')
            self.data_start = 8
            self.data_end = self.bio.seek(0, 2)
            with suppress(rb.ReaderError, ValueError, TypeError, IndexError, EOFError):
                self.meta_scan()  # fills schemas/channels/connections up to the cut

        def messages(self, connections: Any, start: Optional[int] = None,
                     stop: Optional[int] = None) -> Iterator[Any]:
            return self.messages_scan(connections, start, stop)

    return SalvageMcapReader


class BagReader:
    """
    A rosbag2 bag opened for reading; use as a context manager.

    ``path`` is a bag folder (with metadata.yaml) or a bare .mcap/.db3 file. An mcap file
    cut off by a crash is read up to the cut, then ``CorruptBagError`` is raised.
    """

    def __init__(self, path: Path, typestore: Optional['Typestore'] = None) -> None:
        """Prepare to read ``path`` (opened by ``open`` or ``with``)."""
        self.path = Path(path)
        self.typestore = typestore or jazzy_typestore()
        self._reader: Any = None
        self.salvaged = False

    def __enter__(self) -> 'BagReader':
        """Open the bag."""
        self._open()
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Close the bag."""
        self.close()

    def _open(self) -> None:
        """Open the bag, mapping rosbags' failures to ``BagError`` types."""
        if not self.path.exists():
            raise NotABagError(f'{str(self.path)!r} does not exist')
        try:
            reader = rosbags().Reader(self.path)
        except (rosbags().ReaderError, FileNotFoundError) as exc:
            raise NotABagError(f'{str(self.path)!r} is not a rosbag2 bag ({_reason(exc)}); '
                               'expected a folder with metadata.yaml, or a .mcap/.db3 file')
        try:
            reader.open()
        except (rosbags().ReaderError, OSError, ValueError, KeyError) as exc:
            mcap = self._mcap_file()
            if mcap is None or not self._salvage(mcap):
                raise CorruptBagError(self.path, _reason(exc))
            return
        self._reader = reader

    def close(self) -> None:
        """Close the bag (idempotent)."""
        reader, self._reader = self._reader, None
        if reader is not None:
            with suppress(Exception):
                reader.close()

    @property
    def storage(self) -> Storage:
        """Storage plugin of the bag."""
        self._connections()  # raises when not open
        return Storage.MCAP if self._mcap_file() is not None else Storage.SQLITE3

    def topics(self) -> Dict[str, str]:
        """Return ``{topic: message type}`` of the bag."""
        return {c.topic: c.msgtype for c in self._connections()}

    def message_count(self, topics: Iterable[str]) -> int:
        """Return the number of messages on ``topics`` (0 when unknown)."""
        wanted = set(topics)
        return sum(c.msgcount for c in self._connections() if c.topic in wanted)

    def require(self, types: Mapping[str, str]) -> None:
        """Check that every ``{topic: message type}`` is in the bag with that type."""
        have = self.topics()
        missing = [t for t in types if t not in have]
        if missing:
            raise MissingTopicError(self.path, missing, have)
        for topic, msgtype in types.items():
            if have[topic] != msgtype:
                raise MessageTypeError(topic, msgtype, have[topic])

    def messages(self, topics: Iterable[str], raw: bool = False) -> Iterator[BagMessage]:
        """
        Yield the messages on ``topics`` in bag-time order, deserialised.

        With ``raw`` the message is the serialized CDR ``bytes`` as stored (the caller
        decodes it). Raises ``CorruptBagError`` (with the count read so far) when the
        data is damaged.
        """
        types = self.topics()
        deserialize = self.typestore.deserialize_cdr
        count, last = 0, None
        for batch in self.raw_batches(topics):
            for topic, time_ns, data in batch:
                if raw:
                    msg: Any = data
                else:
                    try:
                        msg = deserialize(data, types[topic])
                    except Exception as exc:  # bytes rosbags cannot decode: damage
                        raise CorruptBagError(self.path, _reason(exc), count, last)
                count, last = count + 1, time_ns
                yield _new(BagMessage, (topic, time_ns, msg))

    def raw_batches(self, topics: Iterable[str]) -> Iterator[List[Tuple[str, int, bytes]]]:
        """
        Yield the (topic, bag time, serialized bytes) on ``topics`` in bag-time order.

        In lists (an MCAP chunk, or ``BATCH`` messages), so that a long replay has one
        Python loop per message, its own. Raises ``CorruptBagError`` (with the count read
        so far) when the data is damaged, after yielding what was read before it.
        """
        wanted = set(topics)
        conns = [c for c in self._connections() if c.topic in wanted]
        count, last = 0, None
        failure: Optional[Exception] = None
        indexed = None if self.salvaged else self._indexed(conns)
        if indexed is not None:
            mcap, channels = indexed
            try:
                for batch in mcap.batches(channels):
                    yield batch
                    count, last = count + len(batch), batch[-1][1] if batch else last
            except Exception as exc:  # a chunk that cannot be read: damage
                failure = exc
            finally:
                mcap.close()
        else:
            batch = []
            try:
                for conn, time_ns, data in self._reader.messages(connections=conns):
                    batch.append((conn.topic, time_ns, data))
                    if len(batch) == BATCH:
                        yield batch
                        count, last, batch = count + BATCH, time_ns, []
            except Exception as exc:  # any decoding failure inside rosbags means damage
                failure = exc
            if batch:
                yield batch
                count, last = count + len(batch), batch[-1][1]
        if failure is not None:
            raise CorruptBagError(self.path, _reason(failure), count, last)
        if self.salvaged:
            raise CorruptBagError(self.path, 'the file ends without its mcap footer',
                                  count, last)

    def _indexed(self, conns: List['Connection']
                 ) -> Optional[Tuple[mcap_read.IndexedMcap, Dict[int, str]]]:
        """
        Return a one-file indexed MCAP bag (``mcap_read``) and the topics of its channels.

        None (rosbags reads) for other bags: sqlite3, several files, a topic on no or
        several channels, no index.
        """
        storage = getattr(self._reader, 'storage', None)  # a folder's reader, or a file's
        storages = getattr(storage, 'storages', [storage])
        if len(storages) != 1 or type(storages[0]).__name__ != 'McapReader':
            return None
        mcap = mcap_read.open_indexed(Path(storages[0].path))
        if mcap is None:
            return None
        wanted = {c.topic for c in conns}
        channels = {cid: topic for cid, topic in mcap.topics.items() if topic in wanted}
        if len(channels) != len(wanted):  # a topic on no or several channels
            mcap.close()
            return None
        return mcap, channels

    def _connections(self) -> List['Connection']:
        if self._reader is None:
            raise BagError('bag is not open')
        return list(self._reader.connections)

    def _mcap_file(self) -> Optional[Path]:
        if self.path.is_file():
            return self.path if self.path.suffix == '.mcap' else None
        files = sorted(self.path.glob('*.mcap'))
        return files[0] if len(files) == 1 else None

    def _salvage(self, mcap: Path) -> bool:
        reader = _salvage_reader()(mcap)
        try:
            reader.open()
        except (rosbags().ReaderError, OSError):
            return False
        if not reader.connections:
            reader.close()
            return False
        self._reader, self.salvaged = reader, True
        return True


class BagWriter:
    """
    A new rosbag2 bag with standard metadata.yaml; use as a context manager.

    The bag is closed properly even when the ``with`` block raises, so what was written
    before an error stays readable (``ros2 bag info`` / ``play`` work on it).
    """

    def __init__(self, path: Path, storage: Storage = Storage.MCAP,
                 typestore: Optional['Typestore'] = None, force: bool = False) -> None:
        """Prepare a new bag at ``path``; an existing one is replaced only when ``force``."""
        self.path = Path(path)
        self.typestore = typestore or jazzy_typestore()
        prepare_bag_output(self.path, force)
        rb = rosbags()
        plugin = rb.StoragePlugin.MCAP if storage is Storage.MCAP else rb.StoragePlugin.SQLITE3
        self._writer = rb.Writer(self.path, version=BAG_VERSION, storage_plugin=plugin)
        self._connections: Dict[str, 'Connection'] = {}
        self.count = 0

    def __enter__(self) -> 'BagWriter':
        """Create the bag."""
        try:
            self._writer.open()
        except (rosbags().WriterError, OSError) as exc:
            raise OutputExistsError(f'cannot create bag {str(self.path)!r}: {_reason(exc)}')
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Close the bag, writing metadata.yaml."""
        self._writer.close()

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic with its message type (e.g. ``geometry_msgs/msg/PoseStamped``)."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore)

    def write(self, topic: str, time_ns: int, msg: Any) -> None:
        """Serialise ``msg`` and write it on ``topic`` at bag time ``time_ns``."""
        conn = self._connections[topic]
        self.write_raw(topic, time_ns, self.typestore.serialize_cdr(msg, conn.msgtype))

    def write_raw(self, topic: str, time_ns: int, data: bytes) -> None:
        """Write an already serialised (CDR) message on ``topic`` at bag time ``time_ns``."""
        self._writer.write(self._connections[topic], int(time_ns), data)
        self.count += 1

    def write_rows(self, topics: Sequence[str], times_ns: np.ndarray,
                   messages: Sequence[np.ndarray]) -> None:
        """
        Write N rows of serialised messages: row i has one on each topic, at ``times_ns[i]``.

        ``messages[k]`` (N, size_k) uint8 holds topic k's messages (each of one size).
        An MCAP bag takes them as one chunk (``mcap_block``), any other message by message.
        """
        conns = [self._connections[topic] for topic in topics]
        n = len(times_ns)
        if mcap_block.supports(self._writer):
            mcap_block.write_block(self._writer, [c.id for c in conns], times_ns, messages)
        else:
            write = self._writer.write
            for i, t in enumerate(np.asarray(times_ns, dtype=np.int64).tolist()):
                for conn, data in zip(conns, messages):
                    write(conn, t, data[i].tobytes())
        self.count += n * len(conns)


_new = tuple.__new__  # a NamedTuple of a tuple, without its __new__'s argument parsing


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().rstrip('.')
    return text or type(exc).__name__
