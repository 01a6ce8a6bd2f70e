"""The live link's wire format: binary, versioned, little-endian (docs/live-protocol.md).

A stream is one sender's performance: a ``Schema`` message first (the control names in the
sender's order, and whether frames carry head pose and eye gaze), then ``FrameMessage``s
(sequence number, capture time, one value per name), then optionally an ``End``. Names, never
positions, carry meaning: a receiver maps the schema's names onto its own controls
(``shiwa.runtime.controls``); a name it does not know is ignored.

Every message starts with the same 8-byte header::

    u8 version (1) | u8 kind (1 schema, 2 frame, 3 end) | u16 flags | u32 stream id

Schema: ``u16 count`` then ``count`` names, each ``u8 length`` + UTF-8 bytes.
Frame: ``u32 seq | u64 capture time (microseconds) | u16 count | count x u16 value |``
``[3 x i16 head yaw, pitch, roll] | [4 x i16 gaze: left yaw, left pitch, right yaw, right pitch]``.
Values are quantized over [0, 1] (``q = round(v * 65535)``); angles over [-pi, pi] radians
(``q = round(a / pi * 32767)``, -32768 is out of range).

``decode`` rejects truncated, oversized, wrong-version, unknown-kind, unknown-flag and
out-of-range messages with a ``ProtocolError`` naming the fault; it raises nothing else.
The TypeScript twin is ``web/src/Protocol.ts``; both are held to ``web/test/fixtures/live-vectors.json``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError

__all__ = [
    "VERSION", "SCHEMA", "FRAME", "END", "FLAG_HEAD", "FLAG_GAZE", "MAX_MESSAGE", "MAX_NAMES",
    "MAX_NAME_BYTES", "MAX_FRAME_BYTES", "ProtocolError", "Schema", "FrameMessage", "End",
    "encode_schema", "encode_frame", "encode_end", "decode", "peek", "frame_size",
]

VERSION = 1
SCHEMA, FRAME, END = 1, 2, 3
FLAG_HEAD, FLAG_GAZE = 1, 2
_KNOWN_FLAGS = FLAG_HEAD | FLAG_GAZE
MAX_MESSAGE = 4096
"""Bytes: the largest message of any kind the relay accepts."""
MAX_NAMES = 256
MAX_NAME_BYTES = 64
_HEADER = struct.Struct("<BBHI")
_FRAME_HEAD = struct.Struct("<IQH")
_U16 = struct.Struct("<H")
_Q_VALUE = 65535.0
_Q_ANGLE = 32767.0
_MAX_TIME_US = 2**63 - 1


class ProtocolError(ShiwaError):
    """A live-link message is malformed: the message says which field and what came."""


def frame_size(count: int, *, head: bool, gaze: bool) -> int:
    """Bytes of a frame message with ``count`` values."""
    return _HEADER.size + _FRAME_HEAD.size + 2 * count + (6 if head else 0) + (8 if gaze else 0)


MAX_FRAME_BYTES = frame_size(MAX_NAMES, head=True, gaze=True)
"""1,058 bytes: the largest frame (under a 1,200-byte datagram)."""


@dataclass(frozen=True)
class Schema:
    """A stream's start: ``names`` in the sender's order, ``head``/``gaze``: whether its frames
    carry them. ``stream`` is the sender's id for the stream (u32)."""

    stream: int
    names: tuple[str, ...]
    head: bool = False
    gaze: bool = False

    @property
    def flags(self) -> int:
        return (FLAG_HEAD if self.head else 0) | (FLAG_GAZE if self.gaze else 0)


@dataclass(frozen=True, eq=False)
class FrameMessage:
    """One frame of a stream.

    seq : u32 sequence number (increasing within a stream)
    time_us : capture time, integer microseconds (the sender's clock)
    values : (count,) float64 in [0, 1], one per schema name (quantized on the wire)
    head : None or (yaw, pitch, roll) radians
    gaze : None or (left yaw, left pitch, right yaw, right pitch) radians
    """

    stream: int
    seq: int
    time_us: int
    values: np.ndarray
    head: tuple[float, float, float] | None = None
    gaze: tuple[float, float, float, float] | None = None

    @property
    def flags(self) -> int:
        return (FLAG_HEAD if self.head is not None else 0) | (FLAG_GAZE if self.gaze is not None else 0)


@dataclass(frozen=True)
class End:
    """A stream's end (the sender stopped on purpose)."""

    stream: int


# -- encoding --------------------------------------------------------------------------------
def _u32(x, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or not 0 <= int(x) < 2**32:
        raise ProtocolError(f"{what}: expected an integer in [0, 2^32), got {x!r}")
    return int(x)


def _angles(a, n: int, what: str) -> list[int]:
    try:
        v = [float(x) for x in a]
    except (TypeError, ValueError):
        raise ProtocolError(f"{what}: expected {n} angles in radians, got {a!r}") from None
    if len(v) != n:
        raise ProtocolError(f"{what}: expected {n} angles in radians, got {len(v)}")
    for x in v:
        if not math.isfinite(x) or abs(x) > math.pi:
            raise ProtocolError(f"{what}: expected angles in [-pi, pi] radians, got {x!r}")
    return [int(round(x / math.pi * _Q_ANGLE)) for x in v]


def encode_schema(schema: Schema) -> bytes:
    """The schema message's bytes."""
    stream = _u32(schema.stream, "stream")
    names = list(schema.names)
    if not 0 < len(names) <= MAX_NAMES:
        raise ProtocolError(f"names: expected 1 to {MAX_NAMES} control names, got {len(names)}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ProtocolError(f"names: expected each name once, got duplicates {dup[:5]}")
    parts = [_HEADER.pack(VERSION, SCHEMA, schema.flags, stream), _U16.pack(len(names))]
    for n in names:
        _check_name(n)
        b = n.encode("utf-8")
        parts.append(bytes([len(b)]) + b)
    out = b"".join(parts)
    if len(out) > MAX_MESSAGE:
        raise ProtocolError(f"schema: expected at most {MAX_MESSAGE} bytes, got {len(out)} (shorter or fewer names)")
    return out


def _check_name(n) -> None:
    if not isinstance(n, str) or not n or not n.isprintable() or n.strip() != n:
        raise ProtocolError(f"names: expected non-empty printable names without outer spaces, got {n!r}")
    if len(n.encode("utf-8")) > MAX_NAME_BYTES:
        raise ProtocolError(f"names: expected names of at most {MAX_NAME_BYTES} UTF-8 bytes, got {n[:20]!r}...")


def encode_frame(frame: FrameMessage) -> bytes:
    """The frame message's bytes; values outside [0, 1] or NaN are an error (not clipped)."""
    stream = _u32(frame.stream, "stream")
    seq = _u32(frame.seq, "seq")
    t = frame.time_us
    if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or not 0 <= int(t) <= _MAX_TIME_US:
        raise ProtocolError(f"time_us: expected integer microseconds in [0, 2^63), got {t!r}")
    v = np.asarray(frame.values, dtype=np.float64).reshape(-1)
    if not 0 < v.size <= MAX_NAMES:
        raise ProtocolError(f"values: expected 1 to {MAX_NAMES} values, got {v.size}")
    bad = ~((v >= 0.0) & (v <= 1.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ProtocolError(f"values[{i}]: expected a value in [0, 1], got {float(v[i])!r}")
    q = np.rint(v * _Q_VALUE).astype("<u2")
    parts = [_HEADER.pack(VERSION, FRAME, frame.flags, stream), _FRAME_HEAD.pack(seq, int(t), v.size), q.tobytes()]
    if frame.head is not None:
        parts.append(struct.pack("<3h", *_angles(frame.head, 3, "head")))
    if frame.gaze is not None:
        parts.append(struct.pack("<4h", *_angles(frame.gaze, 4, "gaze")))
    return b"".join(parts)


def encode_end(end: End) -> bytes:
    return _HEADER.pack(VERSION, END, 0, _u32(end.stream, "stream"))


# -- decoding --------------------------------------------------------------------------------
def peek(data) -> tuple[int, int, int]:
    """``(kind, flags, stream)`` of a message after checking its header only (the relay's
    fast path); ``decode`` checks the rest."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"message: expected bytes, got {type(data).__name__}")
    n = len(data)
    if n < _HEADER.size:
        raise ProtocolError(f"message: truncated, expected at least {_HEADER.size} header bytes, got {n}")
    if n > MAX_MESSAGE:
        raise ProtocolError(f"message: oversized, expected at most {MAX_MESSAGE} bytes, got {n}")
    version, kind, flags, stream = _HEADER.unpack_from(data, 0)
    if version != VERSION:
        raise ProtocolError(f"version: expected {VERSION}, got {version}")
    if kind not in (SCHEMA, FRAME, END):
        raise ProtocolError(f"kind: expected 1 (schema), 2 (frame) or 3 (end), got {kind}")
    if flags & ~_KNOWN_FLAGS:
        raise ProtocolError(f"flags: expected only bits {_KNOWN_FLAGS:#x} (head, gaze), got {flags:#06x}")
    if kind == END and flags:
        raise ProtocolError(f"flags: expected 0 on an end message, got {flags:#06x}")
    return kind, flags, stream


def decode(data) -> Schema | FrameMessage | End:
    """The message in ``data`` (bytes); a ``ProtocolError`` naming the fault otherwise."""
    kind, flags, stream = peek(data)
    data = bytes(data)
    if kind == SCHEMA:
        return _decode_schema(data, flags, stream)
    if kind == FRAME:
        return _decode_frame(data, flags, stream)
    if len(data) != _HEADER.size:
        raise ProtocolError(f"end: expected {_HEADER.size} bytes, got {len(data)}")
    return End(stream)


def _decode_schema(data: bytes, flags: int, stream: int) -> Schema:
    at = _HEADER.size
    if len(data) < at + 2:
        raise ProtocolError(f"schema: truncated, expected a name count at byte {at}, got {len(data)} bytes")
    (count,) = _U16.unpack_from(data, at)
    at += 2
    if not 0 < count <= MAX_NAMES:
        raise ProtocolError(f"schema: expected 1 to {MAX_NAMES} names, got a count of {count}")
    names = []
    for i in range(count):
        if at >= len(data):
            raise ProtocolError(f"schema: truncated at name {i} of {count} (byte {at})")
        size = data[at]
        at += 1
        if not 0 < size <= MAX_NAME_BYTES:
            raise ProtocolError(f"schema: name {i}: expected 1 to {MAX_NAME_BYTES} bytes, got a length of {size}")
        if at + size > len(data):
            raise ProtocolError(f"schema: truncated inside name {i} (needs {size} bytes at {at}, message has {len(data)})")
        try:
            name = data[at : at + size].decode("utf-8")
        except UnicodeDecodeError:
            raise ProtocolError(f"schema: name {i} is not UTF-8") from None
        if not name.isprintable() or name.strip() != name:
            raise ProtocolError(f"schema: name {i}: expected a printable name without outer spaces, got {name!r}")
        names.append(name)
        at += size
    if at != len(data):
        raise ProtocolError(f"schema: expected {at} bytes for {count} names, got {len(data)} (trailing bytes)")
    if len(set(names)) != count:
        raise ProtocolError("schema: expected each name once, got a duplicate")
    return Schema(stream, tuple(names), head=bool(flags & FLAG_HEAD), gaze=bool(flags & FLAG_GAZE))


def _decode_frame(data: bytes, flags: int, stream: int) -> FrameMessage:
    at = _HEADER.size
    if len(data) < at + _FRAME_HEAD.size:
        raise ProtocolError(f"frame: truncated, expected at least {at + _FRAME_HEAD.size} bytes, got {len(data)}")
    seq, t, count = _FRAME_HEAD.unpack_from(data, at)
    head, gaze = bool(flags & FLAG_HEAD), bool(flags & FLAG_GAZE)
    if not 0 < count <= MAX_NAMES:
        raise ProtocolError(f"frame: expected 1 to {MAX_NAMES} values, got a count of {count}")
    if t > _MAX_TIME_US:
        raise ProtocolError(f"frame: capture time out of range: {t} us (expected < 2^63)")
    want = frame_size(count, head=head, gaze=gaze)
    if len(data) != want:
        what = "truncated" if len(data) < want else "trailing bytes"
        raise ProtocolError(f"frame: {what}: expected {want} bytes for {count} values (flags {flags:#x}), got {len(data)}")
    at += _FRAME_HEAD.size
    values = np.frombuffer(data, dtype="<u2", count=count, offset=at) / _Q_VALUE
    at += 2 * count
    h = g = None
    if head:
        h = _read_angles(data, at, 3, "head")
        at += 6
    if gaze:
        g = _read_angles(data, at, 4, "gaze")
    return FrameMessage(stream, seq, t, values, head=h, gaze=g)


def _read_angles(data: bytes, at: int, n: int, what: str):
    q = struct.unpack_from(f"<{n}h", data, at)
    if -32768 in q:
        raise ProtocolError(f"frame: {what} angle out of range (-32768; angles are within +-32767 = +-pi)")
    return tuple(x / _Q_ANGLE * math.pi for x in q)
