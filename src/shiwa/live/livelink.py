"""``shiwa send --live-link``: Epic's Live Link Face app over UDP, forwarded into a room.

The app streams one datagram per captured frame (version-6 packets, big-endian)::

    u8 version (6)
    u32 length + UTF-8 device id
    u32 length + UTF-8 subject name
    u32 frame number | f32 subframe | u32 rate numerator | u32 rate denominator   (frame time)
    u8 count (61) | 61 x f32: the 52 ARKit values in Unreal's order (LIVE_LINK_FACE_UDP_ORDER),
    head yaw, pitch, roll, left eye yaw, pitch, roll, right eye yaw, pitch, roll (radians)

A packet that ends after the subject name (header only) means the app lost the face.
Lengths are checked strictly: a packet shorter or longer than its fields say, a wrong version,
an oversized string, a count other than 61 or a non-finite value is a ``LiveLinkError`` and
is dropped (counted), never forwarded.

Forwarded as a stream of the 44 ARKit names other than ``eyeLook*`` plus head pose and eye
gaze (the angles carry the eyes, as ``shiwa.anim.capture`` reads the app's CSV takes).
"""

from __future__ import annotations

import asyncio
import math
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .client import LatestOnly

__all__ = ["LIVE_LINK_FACE_UDP_ORDER", "FORWARDED_NAMES", "LiveLinkError", "LiveLinkPacket", "parse_packet",
           "build_packet", "LiveLinkForwarder"]

VERSION = 6
COUNT = 61
MAX_STRING = 256


def _unreal_order() -> tuple[str, ...]:
    """ARKit's 52 names in the order of Unreal's EARKitBlendShape (the UDP packets' order):
    the CSV's columns, with JawLeft/JawRight and MouthLeft/MouthRight in ARKit's order."""
    from ..anim.capture import LIVE_LINK_FACE_COLUMNS

    cols = list(LIVE_LINK_FACE_COLUMNS[2:54])
    for a, b in (("JawRight", "JawLeft"), ("MouthRight", "MouthLeft")):
        i, j = cols.index(a), cols.index(b)
        cols[i], cols[j] = cols[j], cols[i]
    names = tuple(c[:1].lower() + c[1:] for c in cols)
    assert sorted(names) == sorted(ARKIT_BLENDSHAPES)
    return names


LIVE_LINK_FACE_UDP_ORDER: tuple[str, ...] = _unreal_order()
FORWARDED_NAMES: tuple[str, ...] = tuple(n for n in LIVE_LINK_FACE_UDP_ORDER if not n.startswith("eyeLook"))
_FORWARD_INDEX = np.array([LIVE_LINK_FACE_UDP_ORDER.index(n) for n in FORWARDED_NAMES])


class LiveLinkError(ShiwaError):
    """A Live Link Face packet is malformed (the message names the field)."""


@dataclass(frozen=True, eq=False)
class LiveLinkPacket:
    """One decoded packet. ``values`` (52,) in Unreal's order, ``head`` (yaw, pitch, roll),
    ``eyes`` (left yaw, pitch, roll, right yaw, pitch, roll), radians; all None when
    ``face_lost``."""

    device_id: str
    subject: str
    frame: int = 0
    subframe: float = 0.0
    rate: tuple[int, int] = (60, 1)
    values: np.ndarray | None = None
    head: tuple[float, float, float] | None = None
    eyes: tuple[float, ...] | None = None

    @property
    def face_lost(self) -> bool:
        return self.values is None

    @property
    def time_s(self) -> float:
        num, den = self.rate
        return (self.frame + self.subframe) * den / num


def _string(data: bytes, at: int, what: str) -> tuple[str, int]:
    if at + 4 > len(data):
        raise LiveLinkError(f"{what}: truncated, expected a 4-byte length at byte {at}, packet has {len(data)}")
    (n,) = struct.unpack_from(">I", data, at)
    at += 4
    if n > MAX_STRING:
        raise LiveLinkError(f"{what}: expected at most {MAX_STRING} bytes, got a length of {n}")
    if at + n > len(data):
        raise LiveLinkError(f"{what}: truncated, needs {n} bytes at {at}, packet has {len(data)}")
    try:
        return data[at : at + n].decode("utf-8"), at + n
    except UnicodeDecodeError:
        raise LiveLinkError(f"{what}: not UTF-8") from None


def parse_packet(data: bytes) -> LiveLinkPacket:
    """A Live Link Face version-6 packet (module docstring); ``LiveLinkError`` otherwise."""
    if not isinstance(data, (bytes, bytearray)) or len(data) < 1:
        raise LiveLinkError("packet: expected at least a version byte, got an empty packet")
    data = bytes(data)
    if data[0] != VERSION:
        raise LiveLinkError(f"version: expected {VERSION}, got {data[0]}")
    device, at = _string(data, 1, "device id")
    subject, at = _string(data, at, "subject name")
    if at == len(data):
        return LiveLinkPacket(device, subject)
    want = at + 16 + 1 + 4 * COUNT
    if len(data) != want:
        raise LiveLinkError(f"packet: expected {want} bytes (header {at} + frame time 16 + count 1 + {COUNT} floats), got {len(data)}")
    frame, subframe, num, den = struct.unpack_from(">IfII", data, at)
    at += 16
    if data[at] != COUNT:
        raise LiveLinkError(f"count: expected {COUNT} values, got {data[at]}")
    if num == 0 or den == 0 or not math.isfinite(subframe):
        raise LiveLinkError(f"frame time: expected a rate numerator/denominator > 0 and a finite subframe, got {num}/{den}, {subframe}")
    v = np.frombuffer(data, dtype=">f4", count=COUNT, offset=at + 1).astype(np.float64)
    if not np.isfinite(v).all():
        raise LiveLinkError(f"values: expected finite numbers, got {v[~np.isfinite(v)][0]} at index {int(np.flatnonzero(~np.isfinite(v))[0])}")
    angles = v[52:]
    if (np.abs(angles) > math.pi).any():
        raise LiveLinkError("angles: expected head and eye angles within [-pi, pi] radians")
    values = np.clip(v[:52], 0.0, 1.0)
    return LiveLinkPacket(device, subject, frame, subframe, (num, den), values, tuple(angles[:3]), tuple(angles[3:]))


def build_packet(device_id: str, subject: str, *, values=None, head=(0.0, 0.0, 0.0), eyes=(0.0,) * 6,
                 frame: int = 0, subframe: float = 0.0, rate: tuple[int, int] = (60, 1)) -> bytes:
    """The packet the app would send (``values`` None: header only, the face lost); for tests
    and for anything that speaks Live Link Face."""
    d, s = device_id.encode(), subject.encode()
    out = bytes([VERSION]) + struct.pack(">I", len(d)) + d + struct.pack(">I", len(s)) + s
    if values is None:
        return out
    v = np.concatenate([np.asarray(values, dtype=np.float64).reshape(52), np.asarray(head, float).reshape(3), np.asarray(eyes, float).reshape(6)])
    return out + struct.pack(">IfII", frame, subframe, *rate) + bytes([COUNT]) + v.astype(">f4").tobytes()


def packet_frame(p: LiveLinkPacket) -> tuple[np.ndarray, tuple, tuple]:
    """(values of FORWARDED_NAMES, head, gaze) of a packet with a face."""
    e = p.eyes
    # Live Link's eye angles as shiwa.anim.capture reads them: (left yaw, pitch, right yaw, pitch)
    return p.values[_FORWARD_INDEX], p.head, (e[0], e[1], e[3], e[4])


class LiveLinkForwarder(asyncio.DatagramProtocol):
    """Receives packets on a UDP socket and hands the latest face to ``sender`` (a started
    ``LiveSender`` with FORWARDED_NAMES, head and gaze). Counts ``received``, ``malformed``,
    ``face_lost`` and ``forwarded``. Packets are forwarded as they come (the app paces them);
    one pending send at a time, newer packets replace an unsent one."""

    def __init__(self, sender):
        self.sender = sender
        self.counts = {"received": 0, "malformed": 0, "face_lost": 0, "forwarded": 0}
        self.last_error: str | None = None

        async def send(p: LiveLinkPacket) -> bool:
            values, head, gaze = packet_frame(p)
            return await self.sender.send(values, head=head, gaze=gaze)

        self._latest = LatestOnly(send, self.counts)

    def datagram_received(self, data: bytes, addr) -> None:
        self.counts["received"] += 1
        try:
            p = parse_packet(data)
        except LiveLinkError as e:
            self.counts["malformed"] += 1
            self.last_error = str(e)
            return
        if p.face_lost:
            self.counts["face_lost"] += 1
            return
        self._latest.put(p)
