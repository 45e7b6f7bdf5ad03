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
Shared pieces of the CDR codec: the error, a checking reader and a template writer.

The wire format is XCDR1 ("classic" CDR) as ROS 2 uses it: a 4-byte encapsulation header
(``00 01 00 00`` little-endian, ``00 00 00 00`` big-endian), then the message. Every
primitive is aligned to its own size relative to the first byte after the header (byte 4
of the buffer): uint32/int32 to 4, float64 to 8. A string is a uint32 length that counts
the NUL terminator, then the UTF-8 bytes and the NUL; a sequence is a uint32 count, then
its elements. An empty sequence has no alignment padding after its count (the padding
belongs to the first element). builtin_interfaces Time and Duration are int32 sec,
uint32 nanosec.

``Reader`` walks a buffer field by field and raises ``CdrError`` with the byte offset
(counted from the start of the buffer, header included) of what is wrong; the decoders
use it for message headers, for ragged trajectories and to explain a fast path's failure.
``Template`` lays a message out once, at construction time of an encoder or decoder: the
constant bytes (lengths, strings, counts, padding) and the offsets of the numbers that
change ("slots"), from which the encoders take their constant pieces and numpy record
dtypes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import struct
from typing import Any, Dict, List, NoReturn, Optional, Sequence, Tuple, Union

import numpy as np

from pm5dyn_ros.codec.stamps import NS_PER_S
from pm5dyn_ros.core.errors import Pm5dynError

#: Anything the decoders accept: the serialized message as a bytes-like object.
Buffer = Union[bytes, bytearray, memoryview]

#: The encapsulation header of little-endian XCDR1 (CDR_LE, no options).
CDR_LE_HEADER = b'\x00\x01\x00\x00'

TRUNCATED = 'truncated_message'
MALFORMED = 'malformed_message'

INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
UINT32_MAX = 2 ** 32 - 1

U32 = struct.Struct('<I')
STAMP = struct.Struct('<iI')
_F8 = np.dtype('<f8')
_DOUBLES: Dict[int, struct.Struct] = {}


class CdrError(Pm5dynError, ValueError):
    """
    A serialized message cannot be decoded.

    ``msgtype`` is the ROS type name (``geometry_msgs/msg/PoseStamped``), ``offset`` the
    byte offset in the buffer (header included) where the problem is, ``reason`` what is
    wrong and ``code`` a short rejection key: ``truncated_message`` (the bytes end before
    the message does) or ``malformed_message`` (they cannot be a message of that type: a
    string or sequence longer than the rest of the buffer, a missing NUL terminator,
    invalid UTF-8, an unknown encapsulation). For a field that the bytes end before,
    ``offset`` is where the field starts: past the end if they end in the padding before
    it.
    """

    def __init__(self, msgtype: str, offset: int, reason: str,
                 code: str = MALFORMED) -> None:
        self.msgtype = msgtype
        self.offset = offset
        self.reason = reason
        self.code = code
        super().__init__(f'{msgtype} at byte {offset}: {reason} ({code})')


def doubles_struct(count: int) -> struct.Struct:
    """Return the cached ``struct.Struct`` of ``count`` little-endian float64."""
    s = _DOUBLES.get(count)
    if s is None:
        s = _DOUBLES[count] = struct.Struct(f'<{count}d')
    return s


def byte_buffer(data: Buffer) -> Buffer:
    """Return ``data`` as a contiguous buffer of bytes (a memoryview: cast or copied)."""
    if isinstance(data, memoryview):
        if not data.c_contiguous:
            return data.tobytes()
        if data.format != 'B' or data.ndim != 1:
            return data.cast('B')
    return data


def split_ns(ns: int, what: str = 'stamp') -> Tuple[int, int]:
    """
    Return integer nanoseconds as (sec, nanosec), 0 <= nanosec < 1e9, sec an int32.

    A stamp before the epoch has a negative sec (``-1 ns`` is ``(-1, 999999999)``).
    Raises ``ValueError`` when sec does not fit an int32.
    """
    sec, nanosec = divmod(int(ns), NS_PER_S)
    if not INT32_MIN <= sec <= INT32_MAX:
        raise ValueError(f'{what} {ns} ns is outside the int32 seconds of a ROS Time')
    return sec, nanosec


def float64_bytes(values: Any, count: int, what: str) -> bytes:
    """
    Return ``count`` numbers as little-endian float64 bytes (numpy arrays: no loop).

    ``values`` is a float64 numpy array of any shape holding ``count`` numbers, or any
    sequence of numbers. Raises ``ValueError`` when it holds another number of values.
    """
    if type(values) is not np.ndarray:  # a list or tuple (the node's rows): no numpy
        try:
            return doubles_struct(count).pack(*values)
        except (struct.error, TypeError):
            raise ValueError(f'{what}: expected {count} numbers, got {values!r}') from None
    dtype = values.dtype
    raw = values.tobytes() if dtype is _F8 else np.asarray(values, dtype=_F8).tobytes()
    if len(raw) != 8 * count:
        raise ValueError(f'{what}: expected {count} numbers, got shape '
                         f'{np.shape(values)}')
    return raw


def check_int_range(values: np.ndarray, low: int, high: int, what: str) -> None:
    """Raise ``ValueError`` unless every value of ``values`` is in [low, high]."""
    if values.size and (int(values.min()) < low or int(values.max()) > high):
        raise ValueError(f'{what} must be in [{low}, {high}]: got {values.min()} .. '
                         f'{values.max()}')


class Reader:
    """
    A checked walk over one serialized message (little-endian), field by field.

    ``pos`` is the absolute offset of the next unread byte. Every method aligns as CDR
    does, checks that the bytes are there and raises ``CdrError`` naming the field
    (``what``, optionally with an ``index``) and the offset otherwise.
    """

    __slots__ = ('data', 'size', 'pos', 'msgtype')

    def __init__(self, data: Buffer, msgtype: str) -> None:
        """Start after the encapsulation header (call ``encapsulation`` first)."""
        self.data = data
        self.size = len(data)
        self.pos = 4
        self.msgtype = msgtype

    def fail(self, offset: int, reason: str, code: str = MALFORMED) -> NoReturn:
        """Raise the ``CdrError`` of this message."""
        raise CdrError(self.msgtype, offset, reason, code)

    def encapsulation(self) -> bool:
        """Check the header; return True for little-endian, False for big-endian CDR."""
        if self.size < 4:
            self.fail(self.size, f'the message is {self.size} bytes long, shorter than its '
                      '4-byte encapsulation header', TRUNCATED)
        kind = bytes(self.data[0:2])
        if kind == b'\x00\x01':
            return True
        if kind == b'\x00\x00':
            return False
        self.fail(0, f'unknown or unsupported encapsulation id 0x{kind.hex()} (expected '
                  '0x0001 CDR_LE or 0x0000 CDR_BE)')

    def _name(self, what: str, index: Optional[int]) -> str:
        return what if index is None else what.replace('[]', f'[{index}]', 1)

    def need(self, nbytes: int, what: str, index: Optional[int] = None) -> int:
        """Return ``pos`` after checking that ``nbytes`` bytes follow it."""
        pos = self.pos
        if pos + nbytes > self.size:
            self.fail(pos, f'{self._name(what, index)} needs {nbytes} bytes but the message '
                      f'ends at byte {self.size}', TRUNCATED)
        return pos

    def align(self, n: int) -> None:
        """Skip the padding that aligns ``pos`` to ``n`` bytes (relative to byte 4)."""
        self.pos += (4 - self.pos) % n

    def u32(self, what: str, index: Optional[int] = None) -> int:
        """Read a uint32."""
        self.pos += (4 - self.pos) & 3
        pos = self.need(4, what, index)
        self.pos = pos + 4
        return U32.unpack_from(self.data, pos)[0]

    def time(self, what: str, index: Optional[int] = None) -> Tuple[int, int]:
        """Read a builtin_interfaces Time/Duration: (int32 sec, uint32 nanosec)."""
        self.pos += (4 - self.pos) & 3
        pos = self.need(8, what, index)
        self.pos = pos + 8
        return STAMP.unpack_from(self.data, pos)

    def count(self, what: str, min_size: int, index: Optional[int] = None) -> int:
        """
        Read a sequence count; reject one whose elements cannot fit in the rest.

        ``min_size`` is the smallest possible size of one element in bytes.
        """
        n = self.u32(f'{what} count', index)
        left = self.size - self.pos
        if n * min_size > left:
            self.fail(self.pos - 4, f'{self._name(what, index)} has count {n}: at least '
                      f'{n * min_size} bytes, but only {left} remain')
        return n

    def string(self, what: str, index: Optional[int] = None) -> str:
        """Read a string: uint32 length (with the NUL), the UTF-8 bytes, the NUL."""
        n = self.u32(f'{what} length', index)
        start = self.pos
        if n == 0:
            self.fail(start - 4, f'{self._name(what, index)} has length 0: a CDR string '
                      'counts its NUL terminator')
        if start + n > self.size:
            self.fail(start - 4, f'{self._name(what, index)} has length {n}, which runs '
                      f'past the end of the message (byte {self.size})')
        data = self.data
        if data[start + n - 1] != 0:
            self.fail(start + n - 1, f'{self._name(what, index)} has no NUL terminator')
        try:
            text = str(data[start:start + n - 1], 'utf-8')
        except UnicodeDecodeError as exc:
            self.fail(start + exc.start, f'{self._name(what, index)} is not UTF-8: '
                      f'{exc.reason}')
        self.pos = start + n
        return text

    def doubles(self, count: int, what: str, index: Optional[int] = None
                ) -> Tuple[float, ...]:
        """Read ``count`` float64 (aligned to 8)."""
        self.pos += (4 - self.pos) & 7
        pos = self.need(8 * count, what, index)
        self.pos = pos + 8 * count
        return doubles_struct(count).unpack_from(self.data, pos)

    def skip_doubles(self, count: int, what: str, index: Optional[int] = None) -> int:
        """Skip ``count`` float64 (aligned to 8, when count > 0); return their offset."""
        if not count:
            return self.pos
        self.pos += (4 - self.pos) & 7
        pos = self.need(8 * count, what, index)
        self.pos = pos + 8 * count
        return pos


@dataclass(frozen=True)
class Pattern:
    """
    A message's pattern (or one record's): its constant bytes and where its numbers go.

    (Not a *layout*: that word names the order of the numbers in a kernel row,
    ``core.kernel.OUTPUT_LAYOUT``.)

    ``slots`` maps a slot name to (offset in ``data``, number of values); a Time or
    Duration slot ``name`` covers 8 bytes (int32 sec, uint32 nanosec) and has count 1.
    """

    data: bytes
    slots: Dict[str, Tuple[int, int]]


class Template:
    """
    The CDR layout of a message (or of one record of it), written once.

    ``start`` is the absolute offset at which the bytes will sit in the message: the
    alignment depends on it. ``Template.message()`` starts a whole message with its
    encapsulation header. Fields are appended in wire order; a named field becomes a slot
    (name -> (offset in ``buf``, numpy format, shape)) whose bytes are zero in ``buf``.
    """

    def __init__(self, start: int = 4) -> None:
        """Start an empty template at absolute offset ``start``."""
        self.start = start
        self.buf = bytearray()
        self.slots: Dict[str, Tuple[int, str, Tuple[int, ...]]] = {}
        self.doubles_seen = False

    @classmethod
    def message(cls) -> 'Template':
        """Return a template of a whole message: the CDR_LE header, then the fields."""
        t = cls(0)
        t.buf += CDR_LE_HEADER
        return t

    @property
    def pos(self) -> int:
        """Return the absolute offset of the next byte."""
        return self.start + len(self.buf)

    def align(self, n: int) -> None:
        """Append the zero padding that aligns to ``n`` bytes (relative to byte 4)."""
        self.buf += bytes((4 - self.pos) % n)

    def _slot(self, name: Optional[str], fmt: str, shape: Tuple[int, ...],
              value: bytes) -> None:
        if name is not None:
            self.slots[name] = (len(self.buf), fmt, shape)
        self.buf += value

    def u32(self, value: int, name: Optional[str] = None) -> None:
        """Append a uint32 (a slot if ``name``)."""
        self.align(4)
        self._slot(name, '<u4', (), U32.pack(value))

    def stamp(self, name: str) -> None:
        """
        Append a Time/Duration: slots ``name + '_sec'`` (int32), ``name + '_nanosec'``.

        Slot ``name`` covers both (8 bytes, for ``pieces``; not a ``dtype`` field).
        """
        self.align(4)
        at = len(self.buf)
        self.slots[name] = (at, 'V8', ())
        self.slots[name + '_sec'] = (at, '<i4', ())
        self.slots[name + '_nanosec'] = (at + 4, '<u4', ())
        self.buf += bytes(8)

    def string(self, text: str) -> None:
        """Append a constant string."""
        raw = text.encode('utf-8')
        self.u32(len(raw) + 1)
        self.buf += raw + b'\x00'

    def strings(self, texts: Sequence[str]) -> None:
        """Append a constant sequence of strings."""
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def raw_doubles(self, name: str, shape: Tuple[int, ...]) -> None:
        """Append float64 values of ``shape`` (a fixed-size field, no count): a slot."""
        size = 8 * math.prod(shape)
        if size:
            self.align(8)
            self.doubles_seen = True
        self._slot(name, '<f8', shape, bytes(size))

    def sequence(self, name: str, count: int, shape: Tuple[int, ...],
                 count_name: Optional[str] = None) -> None:
        """
        Append a sequence of ``count`` elements of float64 values (``shape`` in all).

        The count is constant (a slot too if ``count_name``); the values are slot
        ``name`` (no slot when ``count`` is 0: an empty sequence has only its count).
        """
        self.u32(count, count_name)
        if count:
            self.raw_doubles(name, shape)

    def pieces(self, names: Sequence[str]) -> List[bytes]:
        """
        Return the constant bytes around the slots ``names`` (in offset order).

        ``len(names) + 1`` pieces: before the first slot, between slots, after the last.
        """
        out, at = [], 0
        for name in names:
            offset, fmt, shape = self.slots[name]
            if offset < at:
                raise AssertionError(f'slot {name} is out of order')
            out.append(bytes(self.buf[at:offset]))
            at = offset + np.dtype(fmt).itemsize * math.prod(shape)
        out.append(bytes(self.buf[at:]))
        return out

    def pattern(self) -> Pattern:
        """Return the constant bytes and the slots (stamps whole, not their halves)."""
        return Pattern(bytes(self.buf), {
            name: (offset, math.prod(shape)) for name, (offset, fmt, shape)
            in self.slots.items() if not name.endswith(('_sec', '_nanosec'))})

    def dtype(self) -> np.dtype:
        """Return a structured dtype: one field per slot, itemsize the template's size."""
        names = sorted((k for k in self.slots if self.slots[k][1] != 'V8'),
                       key=lambda k: self.slots[k][0])
        return np.dtype({'names': names,
                         'formats': [(self.slots[k][1], self.slots[k][2])
                                     if self.slots[k][2] else self.slots[k][1]
                                     for k in names],
                         'offsets': [self.slots[k][0] for k in names],
                         'itemsize': len(self.buf)})

    def struct_format(self, only: Optional[Sequence[str]] = None) -> str:
        """
        Return the ``struct`` format that reads the slots of the template, in order.

        Every slot, or those named in ``only``; the other bytes are skipped (``x``), so
        the format's size is the template's. uint32 slots read as ``I``, int32 as ``i``,
        float64 values as ``d`` (row-major).
        """
        codes = {'<u4': 'I', '<i4': 'i', '<f8': 'd'}
        fmt, at = ['<'], 0
        for name in sorted((k for k in self.slots if self.slots[k][1] != 'V8'
                            and (only is None or k in only)),
                           key=lambda k: self.slots[k][0]):
            offset, kind, shape = self.slots[name]
            fmt.append('x' * (offset - at))
            count = math.prod(shape)
            fmt.append(f'{count}{codes[kind]}' if shape else codes[kind])
            at = offset + np.dtype(kind).itemsize * count
        fmt.append('x' * (len(self.buf) - at))
        return ''.join(fmt)

    def tiles(self) -> bool:
        """
        Return True if copies of this record can follow each other with no padding.

        A record laid out at phase 0 (``start`` 8-aligned relative to byte 4) tiles if it
        ends 8-aligned too, or if it has no float64 (then only 4-alignment matters).
        """
        return ((self.pos - 4) % 8 == 0 or not self.doubles_seen) and self.pos % 4 == 0
