"""The relay: rooms, one sender and many viewers each, with everything bounded.

A sender's messages (``shiwa.live.protocol``) are checked, then handed to every viewer of its
room through ONE latest-frame slot per viewer: a viewer that is slower than the stream skips
frames (counted as ``skipped``), it never grows a queue. Schema and end messages, which are
rare and must not be lost, go through a small control queue (4 entries). A viewer whose send
has not completed for ``viewer_stall_s`` (5 s: it has stopped reading) is closed and its slot
freed. Late joiners get the stream's schema and last frame at once.

Limits (``RelayLimits``): message size (4 KiB), the sender's rate (a token bucket), viewers per
room, rooms per relay. Refusals and closes carry WebSocket close codes:

    4401 no, malformed, tampered, expired or other room's token   4403 a viewer token used to send
    4400 a malformed message (the reason names the fault)         4409 the room already has a sender
    4429 the room is full                                         4408 a viewer stopped reading
    1009 a message over the size cap

With a ``fanout`` (``shiwa.live.fanout.RedisFanout``) a room spans several relay processes:
what a local sender sends is delivered locally AND published; what other relays publish is
delivered to the local viewers. A ``recorder`` (``shiwa.live.record.Recorder``) writes each
stream to a capture file.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from .protocol import END, FRAME, MAX_MESSAGE, SCHEMA, FrameMessage, ProtocolError, Schema, decode, peek
from .tokens import Refusal, verify_token

__all__ = ["RelayLimits", "Relay", "Room"]


@dataclass(frozen=True)
class RelayLimits:
    """The relay's bounds. Rates in messages per second, times in seconds."""

    max_message: int = MAX_MESSAGE
    sender_rate: float = 240.0
    sender_burst: float = 60.0
    max_viewers: int = 2000
    max_rooms: int = 1000
    viewer_stall_s: float = 5.0
    control_queue: int = 4


class _Viewer:
    """One viewer's delivery state: a control queue and the latest-frame slot."""

    __slots__ = ("ws", "control", "frame", "wake", "sending_since", "skipped", "sent", "task", "closed_reason", "close_code",
                 "busy", "finisher")

    def __init__(self, ws, limit: int):
        self.ws = ws
        self.control: collections.deque = collections.deque(maxlen=limit)
        self.frame: tuple[bytes, float] | None = None
        self.wake = asyncio.Event()
        self.sending_since = 0.0
        self.skipped = 0
        self.sent = 0
        self.task: asyncio.Task | None = None
        self.closed_reason: str | None = None
        self.close_code = 4408
        self.busy = False
        self.finisher: asyncio.Task | None = None


class _Resume:
    """Awaits the rest of a coroutine that was started by hand (``coro.send(None)``) and
    suspended on ``fut``: the relay sends to a viewer at once when its connection can take the
    bytes (no task switch per viewer), and only a send that has to wait becomes a task."""

    __slots__ = ("coro", "fut")

    def __init__(self, coro, fut):
        self.coro, self.fut = coro, fut

    def __await__(self):
        coro, fut = self.coro, self.fut
        while True:
            try:
                yield fut
            except BaseException as exc:  # cancelled while waiting: pass it into the coroutine
                try:
                    fut = coro.throw(exc)
                except StopIteration as stop:
                    return stop.value
                continue
            try:
                fut = coro.send(None)
            except StopIteration as stop:
                return stop.value


@dataclass
class _StreamStats:
    stream: int
    names: int
    started: float = field(default_factory=time.time)
    frames: int = 0
    rate_dropped: int = 0
    stale: int = 0
    skipped: int = 0
    recent: collections.deque = field(default_factory=lambda: collections.deque(maxlen=256))  # receive times
    relay_ms: collections.deque = field(default_factory=lambda: collections.deque(maxlen=4096))
    age_ms: collections.deque = field(default_factory=lambda: collections.deque(maxlen=512))

    def summary(self, now: float) -> dict:
        recent = [t for t in self.recent if now - t <= 2.0]
        fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        return {
            "stream": self.stream,
            "names": self.names,
            "frames": self.frames,
            "fps": round(fps, 2),
            "drops": {"rate": self.rate_dropped, "stale": self.stale, "skipped": self.skipped},
            "latency_ms": _percentiles(self.relay_ms),
            "capture_age_ms": _percentiles(self.age_ms),
        }


def _percentiles(samples) -> dict | None:
    if not samples:
        return None
    a = np.fromiter(samples, dtype=np.float64)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3)}


class Room:
    """A room's state on this relay: its viewers, its sender (if local), the stream's schema
    and last frame (for late joiners)."""

    def __init__(self, name: str):
        self.name = name
        self.viewers: set[_Viewer] = set()
        self.sender = None
        self.schema: bytes | None = None
        self.last_frame: bytes | None = None
        self.stream: int | None = None
        self.last_seq = -1
        self.stats: _StreamStats | None = None
        self.closed_slow = 0


class Relay:
    """The live link's relay. ``handle`` serves one WebSocket
    (starlette's ``WebSocket``, or anything with its ``accept/receive/send_bytes/close``)."""

    def __init__(self, secret: bytes, *, limits: RelayLimits | None = None, fanout=None, recorder=None):
        self.secret = secret
        self.limits = limits or RelayLimits()
        self.fanout = fanout
        self.recorder = recorder
        self.rooms: dict[str, Room] = {}
        self.refused: collections.Counter = collections.Counter()
        self.closed: collections.Counter = collections.Counter()
        self._watchdog: asyncio.Task | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    async def start(self) -> None:
        self._watchdog = asyncio.get_running_loop().create_task(self._watch())
        if self.fanout is not None:
            await self.fanout.start(self)

    async def stop(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self.fanout is not None:
            await self.fanout.stop()
        if self.recorder is not None:
            self.recorder.close_all()

    async def _watch(self) -> None:
        """Closes viewers whose send has hung for ``viewer_stall_s`` (they stopped reading)."""
        while True:
            await asyncio.sleep(min(1.0, self.limits.viewer_stall_s / 4))
            now = time.monotonic()
            for room in list(self.rooms.values()):
                for v in list(room.viewers):
                    if v.sending_since and now - v.sending_since > self.limits.viewer_stall_s and v.task is not None:
                        v.closed_reason = "not-reading"
                        room.closed_slow += 1
                        self.closed["not-reading"] += 1
                        v.task.cancel()
                        if v.finisher is not None:
                            v.finisher.cancel()

    def _room(self, name: str, *, create: bool) -> Room | None:
        room = self.rooms.get(name)
        if room is None and create:
            if len(self.rooms) >= self.limits.max_rooms:
                self._gc_rooms()
                if len(self.rooms) >= self.limits.max_rooms:
                    return None
            room = self.rooms[name] = Room(name)
        return room

    def _gc_rooms(self) -> None:
        for name, r in list(self.rooms.items()):
            if not r.viewers and r.sender is None:
                del self.rooms[name]

    async def _refuse(self, ws, code: int, reason: str) -> None:
        self.refused[reason] += 1
        with contextlib.suppress(Exception):
            await ws.close(code, reason)

    async def handle(self, ws, room_name: str, token) -> None:
        """One WebSocket at ``/live/ROOM?token=T``: the token's role decides whether it sends
        or watches (a viewer that sends anything is refused with 4403)."""
        await ws.accept()
        try:
            role = verify_token(self.secret, room_name, token, role="viewer")
        except Refusal as r:
            return await self._refuse(ws, r.code, r.reason)
        if role == "sender":
            await self._serve_sender(ws, room_name)
        else:
            await self._serve_viewer(ws, room_name)

    # -- senders -----------------------------------------------------------------------------
    async def _serve_sender(self, ws, room_name: str) -> None:
        room = self._room(room_name, create=True)
        if room is None:
            return await self._refuse(ws, 4429, "too-many-rooms")
        if room.sender is not None:
            return await self._refuse(ws, 4409, "room-has-a-sender")
        room.sender = ws
        lim = self.limits
        tokens, last = lim.sender_burst, time.monotonic()
        schema = None
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                data = msg.get("bytes")
                if data is None:
                    await self._refuse(ws, 4400, "expected binary messages")
                    break
                if len(data) > lim.max_message:
                    await self._refuse(ws, 1009, "message-too-big")
                    break
                t_recv = time.monotonic()
                try:
                    m = decode(data)
                    kind = SCHEMA if isinstance(m, Schema) else FRAME if isinstance(m, FrameMessage) else END
                    if kind == FRAME:
                        if schema is None:
                            raise ProtocolError("frame: expected a schema message first")
                        if m.stream != schema.stream or m.flags != schema.flags or m.values.size != len(schema.names):
                            raise ProtocolError(
                                f"frame: expected stream {schema.stream} with {len(schema.names)} values and flags "
                                f"{schema.flags:#x}, got stream {m.stream} with {m.values.size} values and flags {m.flags:#x}"
                            )
                    elif kind == SCHEMA:
                        schema = m
                except ProtocolError as e:
                    self.refused["protocol"] += 1
                    with contextlib.suppress(Exception):
                        await ws.close(4400, str(e)[:120])
                    break
                if kind == FRAME:
                    tokens = min(lim.sender_burst, tokens + (t_recv - last) * lim.sender_rate)
                    last = t_recv
                    if tokens < 1.0:
                        if room.stats is not None:
                            room.stats.rate_dropped += 1
                        continue
                    tokens -= 1.0
                    if room.stats is not None:  # meaningful where the sender's clock is this machine's
                        room.stats.age_ms.append(max(0.0, time.time() * 1e3 - m.time_us / 1e3))
                self.dispatch(room, data, t_recv, origin=True)
                if kind == END:
                    schema = None
                # frames that arrived back to back: let the viewers' writers take this one first
                await asyncio.sleep(0)
        finally:
            room.sender = None
            if self.recorder is not None and room.stream is not None:
                self.recorder.end(room.name, room.stream)

    # -- delivery ----------------------------------------------------------------------------
    def dispatch(self, room: Room, data: bytes, t_recv: float, *, origin: bool) -> None:
        """Deliver one checked message to ``room``'s local viewers (and publish it when it came
        from a local sender)."""
        try:
            kind, _flags, stream = peek(data)
        except ProtocolError:
            self.refused["protocol"] += 1
            return
        if kind == FRAME:
            seq = int.from_bytes(data[8:12], "little")
            if stream != room.stream:
                return  # a frame of a stream whose schema this relay has not seen
            if seq <= room.last_seq:
                room.stats.stale += 1
                return
            room.last_seq = seq
            room.last_frame = data
            st = room.stats
            st.frames += 1
            st.recent.append(time.time())
            item = (data, t_recv)
            for v in room.viewers:
                if v.busy or v.control or v.frame is not None:  # its writer has it in hand: the slot
                    if v.frame is not None:
                        v.skipped += 1
                        st.skipped += 1
                    v.frame = item
                    v.wake.set()
                else:
                    self._send_now(v, data)
            st.relay_ms.append((time.monotonic() - t_recv) * 1e3)
        else:
            if kind == SCHEMA:
                if stream != room.stream or room.schema != data:
                    room.last_seq = -1
                room.schema, room.stream, room.last_frame = data, stream, None
                if room.stats is None or room.stats.stream != stream:
                    room.stats = _StreamStats(stream, int.from_bytes(data[8:10], "little"))
            else:
                room.last_frame = None
            for v in room.viewers:
                v.frame = None
                v.control.append(data)
                v.wake.set()
        if self.recorder is not None:
            self.recorder.write(room.name, data)
        if origin and self.fanout is not None:
            self.fanout.publish(room.name, data)

    def _send_now(self, v: _Viewer, data: bytes) -> None:
        """Send ``data`` to ``v`` without a task switch when its connection takes it at once;
        otherwise the send goes on in a task and ``v`` is busy until it completes."""
        coro = v.ws.send_bytes(data)
        try:
            fut = coro.send(None)
        except StopIteration:
            v.sent += 1
            return
        except Exception:  # the connection is gone: its handler cleans up
            coro.close()
            if v.task is not None:
                v.task.cancel()
            return
        v.busy = True
        v.sending_since = time.monotonic()
        v.finisher = asyncio.get_running_loop().create_task(self._finish(v, coro, fut))

    async def _finish(self, v: _Viewer, coro, fut) -> None:
        try:
            await _Resume(coro, fut)
            v.sent += 1
        except Exception:
            if v.task is not None:
                v.task.cancel()
            return
        finally:
            v.busy = False
            v.sending_since = 0.0
            v.finisher = None
        if v.frame is not None or v.control:
            v.wake.set()

    def deliver_remote(self, room_name: str, data: bytes) -> None:
        """A message another relay published (through the fan-out)."""
        room = self.rooms.get(room_name)
        if room is not None and room.sender is None:
            self.dispatch(room, data, time.monotonic(), origin=False)

    # -- viewers -----------------------------------------------------------------------------
    async def _serve_viewer(self, ws, room_name: str) -> None:
        room = self._room(room_name, create=True)
        if room is None:
            return await self._refuse(ws, 4429, "too-many-rooms")
        if len(room.viewers) >= self.limits.max_viewers:
            return await self._refuse(ws, 4429, "room-full")
        v = _Viewer(ws, self.limits.control_queue)
        if room.schema is None and self.fanout is not None:
            schema, last = await self.fanout.state(room_name)
            if schema is not None and room.schema is None:
                self.dispatch(room, schema, time.monotonic(), origin=False)
                if last is not None:
                    self.dispatch(room, last, time.monotonic(), origin=False)
        if room.schema is not None:
            v.control.append(room.schema)
            if room.last_frame is not None:
                v.frame = (room.last_frame, time.monotonic())
            v.wake.set()
        room.viewers.add(v)
        if self.fanout is not None and len(room.viewers) == 1:
            self.fanout.subscribe(room_name)
        loop = asyncio.get_running_loop()
        v.task = loop.create_task(self._write(v, room))
        reader = loop.create_task(self._read(ws, v))
        try:
            await asyncio.wait({v.task, reader}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            room.viewers.discard(v)
            v.task.cancel()
            if v.finisher is not None:
                v.finisher.cancel()
            reader.cancel()
            if v.closed_reason is not None:
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(ws.close(v.close_code, v.closed_reason), 1.0)
            if self.fanout is not None and not room.viewers:
                self.fanout.unsubscribe(room_name)

    async def _read(self, ws, v: _Viewer) -> None:
        """Waits for the viewer to go; a viewer that sends is refused (4403, its token is a
        viewer's)."""
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            self.refused["wrong-role"] += 1
            v.close_code, v.closed_reason = 4403, "wrong-role"
            return

    async def _write(self, v: _Viewer, room: Room) -> None:
        """The viewer's writer: its control queue, then the latest frame of its slot."""
        send = v.ws.send_bytes
        try:
            while True:
                await v.wake.wait()
                v.wake.clear()
                if v.busy:
                    continue  # a send in flight; it wakes this writer when it is done
                v.busy = True
                try:
                    while v.control:
                        data = v.control.popleft()
                        v.sending_since = time.monotonic()
                        await send(data)
                    item = v.frame
                    if item is not None:
                        v.frame = None
                        v.sending_since = time.monotonic()
                        await send(item[0])
                        v.sent += 1
                        if room.stats is not None:
                            room.stats.relay_ms.append((time.monotonic() - item[1]) * 1e3)
                finally:
                    v.busy = False
                    v.sending_since = 0.0
                if v.frame is not None or v.control:
                    v.wake.set()
        except (asyncio.CancelledError, Exception):
            return

    # -- stats -------------------------------------------------------------------------------
    def stats(self, room_name: str) -> dict:
        """``/live/stats``: the room's stream (fps, drops, latency) and viewers."""
        room = self.rooms.get(room_name)
        out = {"room": room_name, "viewers": 0, "sender": False, "stream": None, "closed_not_reading": 0}
        if room is not None:
            out.update(
                viewers=len(room.viewers),
                sender=room.sender is not None,
                stream=room.stats.summary(time.time()) if room.stats is not None else None,
                closed_not_reading=room.closed_slow,
            )
        out["refused"] = dict(self.refused)
        if self.fanout is not None:
            out["fanout"] = self.fanout.status()
        return out
