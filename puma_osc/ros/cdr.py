"""The servo's messages in CDR, written and read without building rclpy message objects.

Converting a Python message to its wire form (and back) costs the servo more than its control
law: the /osc/state record is a Float64MultiArray whose 22-entry table of contents is a list of
MultiArrayDimension objects, and a JointState carries six name strings. Both have a constant
part. ``RecordWriter`` and ``JointStateCodec`` precompute it once and produce (or parse) the
serialized message, which rclpy publishes as is (``Publisher.publish(bytes)``) and delivers as
is to a raw subscription. test_cdr.py checks every byte against rclpy's own serializer.

Format: CDR version 1, little endian, as rmw_fastrtps writes it: a 4-byte encapsulation header
(0x00 0x01 0x00 0x00), then the fields in order, each aligned to its size counted from the end
of the header; a string is its length with the NUL (uint32), its bytes and the NUL; a sequence
is its length (uint32) and its elements (aligned only when there is at least one).
"""

import struct
import sys

import numpy as np

from puma_osc.core.errors import InvalidInputError

HEADER = b'\x00\x01\x00\x00'  # CDR_LE encapsulation
_LITTLE = sys.byteorder == 'little'


class _Buffer:
    """Bytes after the encapsulation header, with CDR alignment."""

    def __init__(self):
        self.parts = bytearray()
        self.padding = []  # offsets of the alignment bytes (after the encapsulation header)

    def align(self, n: int):
        pad = (-len(self.parts)) % n
        self.padding += range(len(self.parts), len(self.parts) + pad)
        self.parts += b'\x00' * pad

    def u32(self, v: int):
        self.align(4)
        self.parts += struct.pack('<I', v)

    def i32(self, v: int):
        self.align(4)
        self.parts += struct.pack('<i', v)

    def string(self, s: str):
        data = s.encode('utf-8') + b'\x00'
        self.u32(len(data))
        self.parts += data

    def doubles(self, values):
        self.u32(len(values))
        if len(values):
            self.align(8)
            self.parts += np.asarray(values, dtype='<f8').tobytes()


class RecordWriter:
    """Serialized ``std_msgs/Float64MultiArray`` records of one constant table of contents.

    ``fields``: (name, size) in order, as ``puma_osc.ros.records.encode_record`` lays them out
    (label, size, stride = offset; data_offset 0). ``serialize(data)`` takes the concatenated
    values (the sum of the sizes, float64) and returns the message's bytes.
    """

    def __init__(self, fields):
        self.fields = tuple((str(n), int(s)) for n, s in fields)
        self.size = sum(s for _, s in self.fields)
        b = _Buffer()
        b.u32(len(self.fields))
        offset = 0
        for name, size in self.fields:
            b.string(name)
            b.u32(size)
            b.u32(offset)
            offset += size
        b.u32(0)  # data_offset
        b.u32(self.size)
        if self.size:
            b.align(8)
        self._prefix = HEADER + bytes(b.parts)
        self.padding = tuple(len(HEADER) + i for i in b.padding)  # offsets in the message
        self._buffer = np.empty(self.size)  # serialize_fields' values, field after field
        ends = np.cumsum([s for _, s in self.fields], dtype=int)
        self._slices = tuple(slice(int(e) - s, int(e)) for (_, s), e in zip(self.fields, ends,
                                                                              strict=True))

    @classmethod
    def like(cls, message) -> 'RecordWriter':
        """The writer of the records laid out as ``message``, a Float64MultiArray that
        ``puma_osc.ros.records.encode_record`` wrote: its labels and sizes, in order."""
        return cls((d.label, d.size) for d in message.layout.dim)

    def serialize(self, data: np.ndarray) -> bytes:
        if data.shape != (self.size,):
            raise InvalidInputError(f'record: expected {self.size} values, got {data.shape}')
        if data.dtype != np.float64:
            data = data.astype(np.float64)
        return self._prefix + (data.tobytes() if _LITTLE else data.astype('<f8').tobytes())

    def serialize_fields(self, values) -> bytes:
        """``serialize`` of the values given field by field, in the fields' order: one
        array-like (matrices row-major, a scalar for a field of size 1) per field."""
        buf = self._buffer
        for (name, size), sl, value in zip(self.fields, self._slices, values, strict=True):
            flat = np.ravel(value)
            if flat.shape != (size,):
                raise InvalidInputError(f'record field {name!r}: expected {size} values, '
                                        f'got {flat.size}')
            buf[sl] = flat
        return self.serialize(buf)


def _data_segments(body: bytes, padding, start: int = 0):
    """(start, end, bytes) of the runs of ``body`` from ``start`` on that are not padding: the
    bytes another writer must have written the same (it leaves its padding as it likes)."""
    pad = set(padding)
    segments, first = [], None
    for i in range(start, len(body) + 1):
        data = i < len(body) and i not in pad
        if data and first is None:
            first = i
        elif not data and first is not None:
            segments.append((first, i, body[first:i]))
            first = None
    return tuple(segments)


class RecordReader:
    """``std_msgs/Float64MultiArray`` records of one table of contents, read from CDR.

    ``read(raw)``: the values (float64, the sum of the sizes) of a message whose table of
    contents is exactly ``fields`` (labels, sizes, strides as RecordWriter writes them, data
    offset 0, padding aside); None for anything else, which the caller reads the slow way
    (deserialize_message and decode_record, with every check).
    """

    def __init__(self, fields):
        w = RecordWriter(fields)
        self.fields, self.size = w.fields, w.size
        self._segments = _data_segments(w._prefix, w.padding)
        self._data_at = len(w._prefix)
        self._length = self._data_at + 8 * self.size

    def read(self, raw: bytes):
        if len(raw) < self._length:
            return None
        view = memoryview(raw)
        for start, end, expected in self._segments:
            if view[start:end] != expected:
                return None
        return np.frombuffer(view, dtype='<f8', count=self.size, offset=self._data_at).copy()


_CLOCK = struct.Struct('<iI')


def clock_message(stamp_ns: int) -> bytes:
    """``rosgraph_msgs/Clock`` of ``stamp_ns`` [ns]."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return HEADER + _CLOCK.pack(sec, nanosec)


class JointStateCodec:
    """``sensor_msgs/JointState`` with a fixed list of names, in CDR.

    ``effort_message(stamp_ns, effort)``: a command (names, empty position and velocity, the
    efforts), as /joint_torques carries it. ``parse(raw)``: (stamp_ns, position, velocity) of a
    state whose frame_id is empty, names are exactly ``names`` in this order and position and
    velocity have one value each (what the sim publishes); None for any other layout, which
    the caller then reads the slow way (any order, with every check).
    """

    def __init__(self, names):
        self.names = tuple(names)
        n = len(self.names)
        # what follows the stamp up to the first sequence of values: frame_id '' and the names
        b = _Buffer()
        b.i32(0)
        b.u32(0)  # placeholder stamp: 8 bytes
        b.string('')
        b.u32(n)
        for name in self.names:
            b.string(name)
        body = bytes(b.parts)
        self._names_block = body[8:]  # frame_id and names, after the stamp
        self._names_end = len(body)
        # the data bytes of that block (a writer leaves its padding as it likes)
        self._names_segments = _data_segments(body, b.padding, 8)
        # a command: position and velocity empty, effort n values
        c = _Buffer()
        c.parts += body
        c.padding = list(b.padding)
        c.doubles([])
        c.doubles([])
        c.u32(n)
        c.align(8)
        self._command_tail = bytes(c.parts[len(body):])
        self.command_padding = tuple(len(HEADER) + i for i in c.padding)
        self._n = n
        # a state: the offsets of the position and velocity values
        s = _Buffer()
        s.parts += body
        s.align(4)
        self._pos_count_at = len(s.parts)  # the position sequence's length
        s.u32(n)
        s.align(8)
        self._pos_at = len(s.parts)
        s.parts += b'\x00' * (8 * n)
        s.u32(n)
        s.align(8)
        self._vel_at = len(s.parts)
        s.parts += b'\x00' * (8 * n)
        s.u32(0)  # effort length (the sim sends efforts: not needed by the servo)
        self._min_len = len(s.parts)
        self._count = struct.Struct('<I')
        self._stamp = struct.Struct('<iI')
        # a state as the sim writes it: position, velocity and effort, n values each (the
        # three sequences start 8-aligned, so their heads are constant)
        full = _Buffer()
        full.parts += body
        full.padding = list(b.padding)
        heads = []
        for _ in range(3):
            mark = len(full.parts)
            full.u32(n)
            full.align(8)
            heads.append(bytes(full.parts[mark:]))
            full.parts += b'\x00' * (8 * n)
        self._state_heads = tuple(heads)
        self.state_padding = tuple(len(HEADER) + i for i in full.padding)
        # a command as the servo writes it: position and velocity empty, effort n values
        self._effort_count_at = len(body) + (-len(body)) % 4 + 8  # after the two empty ones
        self._effort_at = len(body) + len(self._command_tail)
        self._command_len = self._effort_at + 8 * n

    def effort_message(self, stamp_ns: int, effort: np.ndarray) -> bytes:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        e = np.asarray(effort, dtype='<f8')
        if e.shape != (self._n,):
            raise InvalidInputError(f'effort: expected {self._n} values, got {e.shape}')
        return (HEADER + self._stamp.pack(sec, nanosec) + self._names_block
                + self._command_tail + e.tobytes())

    def state_message(self, stamp_ns: int, position, velocity, effort) -> bytes:
        """A joint state (names, then position, velocity and effort of n values each), as
        the sim publishes it."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        parts = [HEADER, self._stamp.pack(sec, nanosec), self._names_block]
        for head, values in zip(self._state_heads, (position, velocity, effort), strict=True):
            v = np.asarray(values, dtype='<f8')
            if v.shape != (self._n,):
                raise InvalidInputError(f'joint state: expected {self._n} values, got {v.shape}')
            parts += (head, v.tobytes())
        return b''.join(parts)

    def _body(self, raw: bytes, min_len: int):
        """The message after the CDR header when it has at least ``min_len`` bytes (rclpy may
        append some) and this codec's stamp-to-names prefix; else None."""
        if len(raw) < 4 + min_len or raw[:4] != HEADER:
            return None
        body = memoryview(raw)[4:]
        for start, end, expected in self._names_segments:
            if body[start:end] != expected:
                return None
        return body

    def parse_command(self, raw: bytes):
        """(stamp_ns, effort (n,)) of a command laid out as ``effort_message`` writes it (the
        names in this order, position and velocity empty, n efforts); None for any other
        layout, which the caller reads the slow way. The values are not checked here."""
        body = self._body(raw, self._command_len)
        if body is None:
            return None
        count = self._count.unpack_from
        at = self._effort_count_at
        if count(body, at - 8)[0] or count(body, at - 4)[0] or count(body, at)[0] != self._n:
            return None
        sec, nanosec = self._stamp.unpack_from(body, 0)
        effort = np.frombuffer(body, dtype='<f8', count=self._n, offset=self._effort_at).copy()
        return sec * 1_000_000_000 + nanosec, effort

    def parse(self, raw: bytes):
        """(stamp_ns, position (n,), velocity (n,)) or None (another layout)."""
        body = self._body(raw, self._min_len)
        if body is None:
            return None
        count = self._count.unpack_from
        if count(body, self._pos_count_at)[0] != self._n or \
                count(body, self._pos_at + 8 * self._n)[0] != self._n:
            return None
        sec, nanosec = self._stamp.unpack_from(body, 0)
        q = np.frombuffer(body, dtype='<f8', count=self._n, offset=self._pos_at).copy()
        qdot = np.frombuffer(body, dtype='<f8', count=self._n, offset=self._vel_at).copy()
        return sec * 1_000_000_000 + nanosec, q, qdot
