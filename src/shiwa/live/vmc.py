"""The VMC protocol (OSC over UDP), both ways, with ``python-osc``.

``shiwa send --vmc``: VTuber tools send ``/VMC/Ext/Blend/Val <name> <value>`` for each
blendshape, then ``/VMC/Ext/Blend/Apply``; on Apply the values gathered so far become one
frame. Names are ARKit "perfect sync" names matched case-insensitively (``BrowInnerUp``,
``browinnerup``); other names (a VRM's ``Joy``, ``A``) are ignored and counted. The stream
carries the 52 ARKit names in ARKit's order. Malformed datagrams (not OSC, wrong argument
types, a non-finite value) are dropped and counted; values are clipped to [0, 1].

``shiwa relay-vmc ROOM --to HOST:PORT``: the other way. It watches a room and sends each
frame as one OSC bundle (a Val per perfect-sync name, then Apply) to any VMC-speaking avatar
app; a stream's gaze angles become the ``eyeLook*`` values (30 degrees = 1).
"""

from __future__ import annotations

import asyncio
import math

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .client import LatestOnly
from .protocol import FrameMessage, ProtocolError, Schema, decode

__all__ = ["VAL", "APPLY", "VmcError", "VmcForwarder", "perfect_sync_name", "VmcRelay", "build_bundle"]

VAL = "/VMC/Ext/Blend/Val"
APPLY = "/VMC/Ext/Blend/Apply"
_BY_LOWER = {n.lower(): i for i, n in enumerate(ARKIT_BLENDSHAPES)}
_GAZE_MAX = math.radians(30.0)


class VmcError(ShiwaError):
    """A VMC/OSC datagram or destination is malformed."""


def perfect_sync_name(name: str) -> str | None:
    """The perfect-sync spelling (``BrowInnerUp``) of an ARKit name in any case, or None."""
    i = _BY_LOWER.get(name.lower()) if isinstance(name, str) else None
    if i is None:
        return None
    n = ARKIT_BLENDSHAPES[i]
    return n[:1].upper() + n[1:]


class VmcForwarder(asyncio.DatagramProtocol):
    """Receives VMC datagrams; on each Apply hands the 52 ARKit values to ``sender`` (a
    started ``LiveSender`` whose names are ``ARKIT_BLENDSHAPES``)."""

    def __init__(self, sender):
        self.sender = sender
        self.values = np.zeros(len(ARKIT_BLENDSHAPES))
        self.counts = {"datagrams": 0, "malformed": 0, "ignored_names": 0, "applied": 0, "forwarded": 0}
        self.ignored: set[str] = set()
        self._latest = LatestOnly(self.sender.send, self.counts)

    def datagram_received(self, data: bytes, addr) -> None:
        from pythonosc.osc_packet import OscPacket, ParseError

        self.counts["datagrams"] += 1
        try:
            messages = [m.message for m in OscPacket(data).messages]
        except (ParseError, Exception):
            self.counts["malformed"] += 1
            return
        for m in messages:
            self.message(m.address, list(m.params))

    def message(self, address: str, args: list) -> None:
        """One OSC message (address and arguments)."""
        if address == VAL:
            if len(args) != 2 or not isinstance(args[0], str) or isinstance(args[1], bool) or not isinstance(args[1], (int, float)):
                self.counts["malformed"] += 1
                return
            x = float(args[1])
            if not math.isfinite(x):
                self.counts["malformed"] += 1
                return
            i = _BY_LOWER.get(args[0].lower())
            if i is None:
                self.counts["ignored_names"] += 1
                if len(self.ignored) < 64:
                    self.ignored.add(args[0])
                return
            self.values[i] = min(1.0, max(0.0, x))
        elif address == APPLY:
            self.counts["applied"] += 1
            self._latest.put(self.values.copy())


def build_bundle(values: dict[str, float]) -> bytes:
    """One VMC bundle: a Val message per (name, value), then Apply."""
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscBundleBuilder(IMMEDIATELY)
    for name, v in values.items():
        m = OscMessageBuilder(VAL)
        m.add_arg(name, "s")
        m.add_arg(float(v), "f")
        b.add_content(m.build())
    b.add_content(OscMessageBuilder(APPLY).build())
    return b.build().dgram


class VmcRelay:
    """Turns a room's messages into VMC bundles: ``message(bytes)`` -> a datagram or None."""

    def __init__(self):
        self.schema: Schema | None = None
        self._map: list[tuple[int, str]] = []
        self.counts = {"frames": 0, "sent": 0, "unmapped_names": 0, "malformed": 0}

    def message(self, data: bytes) -> bytes | None:
        try:
            m = decode(data)
        except ProtocolError:
            self.counts["malformed"] += 1
            return None
        if isinstance(m, Schema):
            self.schema = m
            self._map = [(i, p) for i, n in enumerate(m.names) if (p := perfect_sync_name(n)) is not None]
            self.counts["unmapped_names"] = len(m.names) - len(self._map)
            return None
        if not isinstance(m, FrameMessage) or self.schema is None or m.stream != self.schema.stream:
            return None
        self.counts["frames"] += 1
        out = {p: float(m.values[i]) for i, p in self._map}
        if m.gaze is not None:
            yl, pl, yr, pr = m.gaze
            out.update({
                "EyeLookOutLeft": min(1.0, max(0.0, yl) / _GAZE_MAX), "EyeLookInLeft": min(1.0, max(0.0, -yl) / _GAZE_MAX),
                "EyeLookInRight": min(1.0, max(0.0, yr) / _GAZE_MAX), "EyeLookOutRight": min(1.0, max(0.0, -yr) / _GAZE_MAX),
                "EyeLookDownLeft": min(1.0, max(0.0, pl) / _GAZE_MAX), "EyeLookUpLeft": min(1.0, max(0.0, -pl) / _GAZE_MAX),
                "EyeLookDownRight": min(1.0, max(0.0, pr) / _GAZE_MAX), "EyeLookUpRight": min(1.0, max(0.0, -pr) / _GAZE_MAX),
            })
        if not out:
            return None
        self.counts["sent"] += 1
        return build_bundle(out)


def parse_destination(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port)."""
    host, _, port = str(text).rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise VmcError(f"--to: expected HOST:PORT (for example 127.0.0.1:39539), got {text!r}")
    return host.strip("[]"), int(port)
