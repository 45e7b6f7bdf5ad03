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
The package's MCAP reader gives what rosbags' reader gives, in the same order.

Files are written by the ``mcap`` library (independent of both readers): chunks of
several sizes, uncompressed, zstd and lz4, messages in time order, shuffled (unsorted
chunks that overlap in time: the merge) and with many equal times (the tie rule); the
package's ``BagReader.raw_batches`` must yield exactly rosbags' ``Reader.messages``.
Damaged chunks raise ``CorruptBagError`` after what was intact, and a file without its
footer is still read by rosbags (the salvage path).
"""

from pathlib import Path
import random
import struct
from typing import List, Tuple

from pm5dyn_ros.offline import mcap_read
from pm5dyn_ros.offline.bagio import BagReader, CorruptBagError
import pytest

try:  # no module-level skip: under launch_testing's plugin it would end the collection
    from mcap import writer as mcap_writer
except ImportError:
    mcap_writer = None
try:
    from rosbags.rosbag2 import Reader
except ImportError:
    Reader = None
pytestmark = pytest.mark.skipif(
    mcap_writer is None or Reader is None,
    reason='needs the Python packages mcap and rosbags (requirements-test.txt)')
Message = Tuple[int, int, float]  # channel index, log time, value


def write(path: Path, messages: List[Message], compression: str, chunk_size: int) -> None:
    """Write a ros2-profile MCAP file of std_msgs/Float64 on three topics."""
    kind = getattr(mcap_writer.CompressionType, compression)
    with open(path, 'wb') as f:
        w = mcap_writer.Writer(f, chunk_size=chunk_size, compression=kind)
        w.start(profile='ros2', library='test')
        schema = w.register_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data')
        channels = [w.register_channel(f'/t{k}', 'cdr', schema, {'offered_qos_profiles': ''})
                    for k in range(3)]
        for k, t, v in messages:
            w.add_message(channels[k], log_time=t, publish_time=t,
                          data=b'\x00\x01\x00\x00' + struct.pack('<d', v))
        w.finish()


def rosbags_messages(path: Path, topics: List[str]) -> list:
    """Return (topic, time, bytes) as rosbags' reader yields them."""
    with Reader(path) as r:
        conns = [c for c in r.connections if c.topic in topics]
        return [(c.topic, t, bytes(d)) for c, t, d in r.messages(connections=conns)]


def our_messages(path: Path, topics: List[str]) -> list:
    """Return (topic, time, bytes) as BagReader.raw_batches yields them (indexed path)."""
    with BagReader(path) as b:
        assert b._indexed([c for c in b._connections() if c.topic in topics]) is not None
        return [(t, time, bytes(d)) for batch in b.raw_batches(topics)
                for t, time, d in batch]


def streams(order: str, n: int = 2000) -> List[Message]:
    """Return n messages on three channels: in time order, shuffled, or with equal times."""
    rng = random.Random(n)
    if order == 'sorted':
        return [(i % 3, 1000 * i, float(i)) for i in range(n)]
    if order == 'ties':
        return [(rng.randrange(3), 1000 * (i // 50), float(i)) for i in range(n)]
    return [(rng.randrange(3), rng.randrange(10 ** 6), float(i)) for i in range(n)]


@pytest.mark.parametrize('compression', ['NONE', 'ZSTD', 'LZ4'])
@pytest.mark.parametrize('chunk_size', [300, 5000, 10 ** 7])
@pytest.mark.parametrize('order', ['sorted', 'shuffled', 'ties'])
def test_same_messages_in_the_same_order_as_rosbags(
        tmp_path: Path, compression: str, chunk_size: int, order: str) -> None:
    """Every message, every time, every byte, in rosbags' order; and a subset of topics."""
    path = tmp_path / 'x.mcap'
    write(path, streams(order), compression, chunk_size)
    for topics in (['/t0', '/t1', '/t2'], ['/t1']):
        ref = rosbags_messages(path, topics)
        assert ref and our_messages(path, topics) == ref


def test_a_damaged_chunk_raises_after_the_intact_ones(tmp_path: Path) -> None:
    """A record running past its chunk: CorruptBagError, with what came before it."""
    path = tmp_path / 'x.mcap'
    write(path, streams('sorted'), 'NONE', 5000)
    intact = rosbags_messages(path, ['/t0', '/t1', '/t2'])
    index = mcap_read.open_indexed(path)
    assert index is not None and len(index.chunks) > 3
    third = index.chunks[2]
    index.close()
    raw = bytearray(path.read_bytes())
    first_record = third.offset + 9 + 28 + 4 + 8  # after the chunk's header fields
    raw[first_record + 1:first_record + 9] = struct.pack('<Q', 10 ** 9)  # its length
    path.write_bytes(bytes(raw))
    got: list = []
    with BagReader(path) as b, pytest.raises(CorruptBagError) as err:
        for batch in b.raw_batches(['/t0', '/t1', '/t2']):
            got += batch
    before = [m for m in intact if m[1] < third.start_time]  # the first two chunks
    assert [(t, time, bytes(d)) for t, time, d in got] == before
    assert err.value.messages_read == len(before) > 0
    assert err.value.last_time_ns == before[-1][1]


def test_no_footer_is_left_to_rosbags(tmp_path: Path) -> None:
    """A file cut off while recording has no index: open_indexed declines it."""
    path = tmp_path / 'x.mcap'
    write(path, streams('sorted'), 'NONE', 5000)
    raw = path.read_bytes()
    path.write_bytes(raw[:len(raw) // 2])
    assert mcap_read.open_indexed(path) is None


def test_a_long_merge_comes_in_several_lists(tmp_path: Path) -> None:
    """Overlapping chunks of 10 000 messages: lists of MERGED_BATCH, rosbags' order."""
    path = tmp_path / 'x.mcap'
    write(path, streams('shuffled', 10_000), 'NONE', 20_000)
    topics = ['/t0', '/t1', '/t2']
    with BagReader(path) as b:
        sizes = [len(batch) for batch in b.raw_batches(topics)]
    assert sizes[0] == mcap_read.MERGED_BATCH and sum(sizes) == 10_000 and len(sizes) == 3
    assert our_messages(path, topics) == rosbags_messages(path, topics)
