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
The messages of a complete, indexed MCAP file, in the order rosbags' reader gives them.

rosbags' ``McapReader`` spends about 2 us per message (a ``BytesIO`` and a named tuple
per record, a sort and a ``heapq.merge`` with tuple comparisons), which made reading
the replay's input its largest cost. This reader walks each chunk's records with one
``struct`` call per message and yields (channel, log time, data), in rosbags' order:

* within a chunk, the messages stably sorted by log time;
* across chunks, merged by log time, the earlier chunk first for equal times: the chunks
  one after the other when none starts before an earlier one ends (the usual bag), a
  ``heapq.merge`` otherwise.

It reads only what the file's summary indexes (https://mcap.dev/spec): the footer, the
channels and the chunk indexes; chunks are decompressed with rosbags' own
``decompress`` (none, lz4, zstd; the CRC checked when there is one). ``open_indexed``
returns None for anything else (no footer, as in a file cut off while recording; no
summary or chunk index), and the caller reads with rosbags. ``test/test_bag_roundtrip.py``
checks that both give the same messages, in the same order.
"""

from __future__ import annotations

import heapq
import operator
from pathlib import Path
import struct
from typing import Any, BinaryIO, Dict, Iterator, List, Mapping, NamedTuple, Optional, Tuple

MAGIC = b'\x89MCAP0\r\n'
#: Messages per list when chunks overlap in time and are merged.
MERGED_BATCH = 4096
FOOTER, CHANNEL, MESSAGE, CHUNK_INDEX = 0x02, 0x04, 0x05, 0x08
_RECORD = struct.Struct('<BQ')
_FOOTER = struct.Struct('<BQQQI')
_MESSAGE = struct.Struct('<BQHIQQ')  # opcode, length, channel, sequence, log, publish
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_STAND_IN = object()  # a chunk's place in the merge before it is read
_TIME = operator.itemgetter(1)


class ChunkIndex(NamedTuple):
    """Where a chunk is and what it holds (an MCAP Chunk Index record)."""

    start_time: int
    end_time: int
    offset: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    channels: Tuple[int, ...]


def _string(data: bytes, pos: int) -> Tuple[str, int]:
    n = _U32.unpack_from(data, pos)[0]
    return data[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _chunk_index(body: bytes) -> ChunkIndex:
    start, end, offset, _length = struct.unpack_from('<QQQQ', body, 0)
    n = _U32.unpack_from(body, 32)[0]
    channels = tuple(_U16.unpack_from(body, 36 + k)[0] for k in range(0, n, 10))
    pos = 36 + n + 8  # after the message index offsets and their length
    compression, pos = _string(body, pos)
    compressed, uncompressed = struct.unpack_from('<QQ', body, pos)
    return ChunkIndex(start, end, offset, compression, compressed, uncompressed, channels)


class IndexedMcap:
    """An open MCAP file's summary: channel topics and chunk indexes (``open_indexed``)."""

    def __init__(self, f: BinaryIO, topics: Dict[int, str], chunks: List[ChunkIndex]) -> None:
        """Keep the open file, ``{channel id: topic}`` and the chunks in file order."""
        self.file = f
        self.topics = topics
        self.chunks = sorted(chunks, key=lambda c: c.offset)

    def close(self) -> None:
        """Close the file."""
        self.file.close()

    def batches(self, channels: Mapping[int, Any]) -> Iterator[List[Tuple[Any, int, bytes]]]:
        """
        Yield (``channels[id]``, log time, data) of the ``channels`` in rosbags' order.

        In lists, one per chunk read, or of ``MERGED_BATCH`` when chunks overlap (so the
        caller's loop is the only one per message); ``channels`` maps a channel id to what
        stands for it (its topic).
        """
        chunks = [c for c in self.chunks if not channels.keys().isdisjoint(c.channels)]
        latest = -1
        in_order = True
        for c in chunks:
            in_order &= c.start_time >= latest
            latest = max(latest, c.end_time)
        if in_order:
            for c in chunks:
                yield self._chunk(c, channels)
            return
        # heapq.merge keeps the order of its inputs for equal times: the earlier chunk first
        merged = heapq.merge(*(self._lazy(c, channels) for c in chunks), key=_TIME)
        batch: List[Tuple[Any, int, bytes]] = []
        for m in merged:  # in lists of MERGED_BATCH: memory stays that of a few chunks
            if m[0] is not _STAND_IN:
                batch.append(m)
                if len(batch) == MERGED_BATCH:
                    yield batch
                    batch = []
        if batch:
            yield batch

    def _lazy(self, c: ChunkIndex, channels: Mapping[int, Any]
              ) -> Iterator[Tuple[Any, int, bytes]]:
        """Yield a chunk's messages for the merge, after a stand-in at its start time."""
        yield _STAND_IN, c.start_time, b''  # so that no chunk is read before its turn
        yield from self._chunk(c, channels)

    def _chunk(self, c: ChunkIndex, channels: Mapping[int, Any]) -> List[Tuple[Any, int, bytes]]:
        """Return the messages of ``channels`` in chunk ``c``, stably sorted by log time."""
        from rosbags.rosbag2.storage_mcap import decompress  # rosbags' own, with the CRC
        f = self.file
        f.seek(c.offset)
        head = f.read(9 + 28)
        opcode, _length, _start, _end, size, crc = struct.unpack_from('<BQQQQI', head, 0)
        if opcode != 0x06 or size != c.uncompressed_size:
            raise ValueError(f'no chunk at offset {c.offset}')
        f.seek(c.offset + 9 + 28 + 4 + len(c.compression.encode()) + 8)
        data = decompress(f.read(c.compressed_size), c.compression, size, crc)
        out: List[Tuple[Any, int, bytes]] = []
        pos, end = 0, len(data)
        unpack, record = _MESSAGE.unpack_from, _RECORD.unpack_from
        last, ordered = -1, True
        while pos < end:
            if data[pos] == MESSAGE:
                _, length, cid, _, log, _ = unpack(data, pos)
                channel = channels.get(cid)
                if channel is not None:
                    out.append((channel, log, data[pos + 31:pos + 9 + length]))
                    ordered &= log >= last
                    last = log
            else:
                length = record(data, pos)[1]
            pos += 9 + length
        if pos != end:
            raise ValueError(f'chunk at offset {c.offset}: a record runs past its end')
        if not ordered:
            out.sort(key=lambda m: m[1])
        return out


def open_indexed(path: Path) -> Optional[IndexedMcap]:
    """Return the summary of a complete, indexed MCAP file, or None (read it otherwise)."""
    f = open(path, 'rb')
    try:
        f.seek(0, 2)
        size = f.tell()
        if size < 2 * len(MAGIC) + _FOOTER.size:
            raise ValueError
        f.seek(size - len(MAGIC) - _FOOTER.size)
        tail = f.read()
        opcode, length, summary, _offsets, _crc = _FOOTER.unpack_from(tail, 0)
        if tail[-len(MAGIC):] != MAGIC or opcode != FOOTER or length != 20 or not summary:
            raise ValueError
        f.seek(summary)
        body = f.read(size - len(MAGIC) - _FOOTER.size - summary)
        topics: Dict[int, str] = {}
        chunks: List[ChunkIndex] = []
        pos = 0
        while pos < len(body):
            opcode, length = _RECORD.unpack_from(body, pos)
            record = body[pos + 9:pos + 9 + length]
            if opcode == CHANNEL:
                topics[_U16.unpack_from(record, 0)[0]] = _string(record, 4)[0]
            elif opcode == CHUNK_INDEX:
                chunks.append(_chunk_index(record))
            pos += 9 + length
        if not chunks or pos != len(body):
            raise ValueError
    except (ValueError, struct.error, UnicodeDecodeError, OSError):
        f.close()
        return None
    return IndexedMcap(f, topics, chunks)
