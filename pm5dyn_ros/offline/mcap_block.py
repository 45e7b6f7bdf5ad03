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
Many fixed-size messages into an open rosbags MCAP bag at once: one chunk per block.

rosbags' ``McapWriter.write`` costs about as much per message as reading one (a few
``BytesIO`` writes and ``int.to_bytes`` calls each), which made writing the replay's
four outputs per sample cost more than reading its inputs. A block is N rows of K
messages (row i: one message of each of K channels, all at time ``times[i]``, each
channel's messages of one size, as the node's per-sample outputs are); it is written as
one MCAP chunk laid out with numpy, in the records rosbags' own ``close_chunk`` writes
(https://mcap.dev/spec):

* the chunk (opcode 0x06): start and end time, uncompressed size, CRC 0 (none), the
  writer's compression, then the message records (0x05: channel id, sequence 0, log
  and publish time = ``times[i]``, the data) row by row, so the bag is in time order;
* one message index (0x07) per channel: (log time, offset in the chunk) of each message;
* the chunk index, kept with rosbags' others for the summary it writes on close.

Everything else (schemas, channels, statistics, summary, metadata.yaml) stays rosbags',
whose counters are advanced as ``Writer.write`` would. This relies on the state of
rosbags' MCAP writer (0.10 and 0.11 have it); ``supports`` checks for it, and
``bagio.BagWriter.write_rows`` writes message by message when it is not there (another
rosbags, or sqlite3 storage). ``test/test_bag_roundtrip.py`` checks that both ways give
the same messages to rosbags' reader and to the ``mcap`` library's indexed reader.
"""

from __future__ import annotations

from io import BytesIO
import struct
from typing import Any, Sequence

import numpy as np

#: MCAP opcodes.
MESSAGE, CHUNK, MESSAGE_INDEX = 0x05, 0x06, 0x07
#: A message record's bytes before its data: opcode, record length, channel id,
#: sequence, log time, publish time.
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8
_U64 = struct.Struct('<Q')
_WRITER_STATE = ('counts', 'min_timestamp', 'max_timestamp', 'storage')
_STORAGE_STATE = ('bio', 'chunk', 'chunks', 'close_chunk', 'compressor', 'compression',
                  'message_start_time', 'message_end_time', 'channel_stats')


def supports(writer: Any) -> bool:
    """Return True if ``writer`` (an open ``rosbags.rosbag2.Writer``) takes blocks."""
    storage = getattr(writer, 'storage', None)
    mode = getattr(getattr(writer, 'compression_mode', None), 'name', None)
    return (type(storage).__name__ == 'McapWriter' and mode in ('NONE', 'STORAGE')
            and all(hasattr(writer, name) for name in _WRITER_STATE)
            and all(hasattr(storage, name) for name in _STORAGE_STATE)
            and hasattr(storage.chunk, 'bio'))


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack('<I', len(raw)) + raw


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + _U64.pack(len(body)) + body


def block_records(channel_ids: Sequence[int], times: np.ndarray,
                  messages: Sequence[np.ndarray]) -> np.ndarray:
    """
    Return the message records of a block: (N,) rows of one structured record each.

    ``messages[k]`` (N, size_k) uint8: channel k's serialized messages, row by row.
    """
    n = times.shape[0]
    names, formats, offsets = [], [], []
    at = 0
    for k, data in enumerate(messages):
        size = data.shape[1]
        for name, fmt, width in (('op', 'u1', 1), ('length', '<u8', 8), ('channel', '<u2', 2),
                                 ('sequence', '<u4', 4), ('log', '<u8', 8), ('publish', '<u8', 8),
                                 ('data', f'V{size}', size)):
            names.append(f'{name}{k}')
            formats.append(fmt)
            offsets.append(at)
            at += width
    rows = np.zeros(n, dtype=np.dtype({'names': names, 'formats': formats,
                                       'offsets': offsets, 'itemsize': at}))
    for k, (cid, data) in enumerate(zip(channel_ids, messages)):
        rows[f'op{k}'] = MESSAGE
        rows[f'length{k}'] = MESSAGE_HEADER - 9 + data.shape[1]
        rows[f'channel{k}'] = cid
        rows[f'log{k}'] = times
        rows[f'publish{k}'] = times
        rows[f'data{k}'] = np.ascontiguousarray(data).view(f'V{data.shape[1]}')[:, 0]
    return rows


def write_block(writer: Any, channel_ids: Sequence[int], times_ns: Any,
                messages: Sequence[np.ndarray]) -> None:
    """
    Write N rows of messages of the channels ``channel_ids`` as one MCAP chunk.

    ``times_ns`` (N,) the rows' bag times (non-decreasing, after what was written
    before); ``messages[k]`` (N, size_k) uint8. ``writer`` passes ``supports``.
    """
    times = np.asarray(times_ns, dtype=np.uint64)
    n = times.shape[0]
    if not n:
        return
    storage = writer.storage
    if storage.chunk.bio.tell():  # what rosbags holds (schemas, channels, messages) first
        storage.close_chunk()
    rows = block_records(channel_ids, times, messages)
    records = rows.tobytes()
    start, end = int(times[0]), int(times[-1])
    compressed = storage.compressor(records)
    compression = _string(storage.compression)
    out = storage.bio
    chunk_start = out.tell()
    out.write(_record(CHUNK, _U64.pack(start) + _U64.pack(end) + _U64.pack(len(records))
                      + struct.pack('<I', 0) + compression + _U64.pack(len(compressed))
                      + compressed))
    chunk_end = out.tell()
    index_offsets = []
    first = rows.dtype.fields
    for k, cid in enumerate(channel_ids):
        pairs = np.empty((n, 2), dtype='<u8')
        pairs[:, 0] = times
        pairs[:, 1] = np.arange(n, dtype=np.uint64) * rows.dtype.itemsize + first[f'op{k}'][1]
        index_offsets.append((cid, out.tell()))
        out.write(_record(MESSAGE_INDEX, struct.pack('<HI', cid, 16 * n) + pairs.tobytes()))
    index = BytesIO()  # the chunk index body, as rosbags' close_chunk keeps it
    index.write(_U64.pack(start) + _U64.pack(end) + _U64.pack(chunk_start)
                + _U64.pack(chunk_end - chunk_start)
                + struct.pack('<I', 10 * len(index_offsets))
                + b''.join(struct.pack('<HQ', cid, at) for cid, at in index_offsets)
                + _U64.pack(out.tell() - chunk_end) + compression
                + _U64.pack(len(compressed)) + _U64.pack(len(records)))
    storage.chunks.append(index)
    storage.message_start_time = min(start, storage.message_start_time)
    storage.message_end_time = max(end, storage.message_end_time)
    writer.min_timestamp = min(start, writer.min_timestamp)
    writer.max_timestamp = max(end, writer.max_timestamp)
    for cid in channel_ids:
        storage.channel_stats[cid] += n
        writer.counts[cid] += n
