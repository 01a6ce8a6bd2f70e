"""Clients of the relay: ``LiveSender`` (one stream into a room) and ``watch`` (a viewer).

Both reconnect with jittered exponential backoff (0.1 s doubling to 0.5 s, times 0.5-1.5) and stop for good on
a refusal (close codes 4400-4499: a bad token, a malformed message, a full room), which they
raise as ``LiveError``. The sender re-sends its schema on every (re)connection and keeps its
stream id and sequence numbers, so viewers see one continuing stream.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import random
import time
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

from ..errors import ShiwaError
from .protocol import End, FrameMessage, Schema, encode_end, encode_frame, encode_schema

__all__ = ["LiveError", "LiveSender", "LatestOnly", "with_token", "watch", "now_us"]


class LiveError(ShiwaError):
    """The relay refused a client (the message gives the close code and reason), or an URL
    is malformed."""


class LatestOnly:
    """Hands what a sender adapter receives to ``send`` (an ``async`` function returning True
    when it went out), one send at a time: an item arriving while a send is in flight replaces
    the unsent one, so a slow link skips frames instead of queueing them. Each send that went
    out counts in ``counts["forwarded"]``. A send that raises a ``ShiwaError`` (the relay's
    refusal) ends the forwarding: the error is kept in ``error`` for the owner to raise, and
    later items are dropped."""

    def __init__(self, send, counts: dict):
        self._send, self.counts = send, counts
        self._pending = None
        self._busy = False
        self.error: ShiwaError | None = None

    @property
    def busy(self) -> bool:
        """Whether an item is still being sent (or waits to be)."""
        return self._busy

    def put(self, item) -> None:
        """Queue ``item`` (from the event loop's thread), replacing an unsent one."""
        if self.error is not None:
            return
        self._pending = item
        if not self._busy:
            self._busy = True
            asyncio.get_running_loop().create_task(self._flush())

    async def _flush(self) -> None:
        try:
            while self._pending is not None:
                item, self._pending = self._pending, None
                try:
                    went = await self._send(item)
                except ShiwaError as exc:
                    self.error, self._pending = exc, None
                    return
                if went:
                    self.counts["forwarded"] += 1
        finally:
            self._busy = False


def now_us() -> int:
    """Wall-clock microseconds (the capture clock of live senders)."""
    return time.time_ns() // 1000


def with_token(url: str, token: str | None) -> str:
    """``url`` with ``?token=`` set (a ws:// or wss:// URL of a room)."""
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.netloc or not parts.path.startswith("/live/"):
        raise LiveError(f"--url: expected ws://HOST:PORT/live/ROOM (or wss://), got {url!r}")
    q = [(k, v) for k, v in parse_qsl(parts.query) if k != "token"]
    if token:
        q.append(("token", token))
    return urlunsplit(parts._replace(query=urlencode(q)))


def _refusal(exc) -> LiveError | None:
    rcvd = getattr(exc, "rcvd", None)
    if rcvd is not None and 4400 <= rcvd.code < 4500:
        return LiveError(f"the relay refused the connection: {rcvd.code} {rcvd.reason}")
    return None


class LiveSender:
    """Sends one stream: ``await start()``, then ``send(values, ...)`` per frame, ``close()``.

    names : the control names, in the order of ``values``
    head, gaze : whether frames carry head pose (yaw, pitch, roll) / eye gaze (4 angles)
    """

    def __init__(self, url: str, token: str | None, names, *, head: bool = False, gaze: bool = False, stream: int | None = None):
        self.url = with_token(url, token)
        self.schema = Schema(int.from_bytes(os.urandom(4), "little") if stream is None else stream, tuple(names), head=head, gaze=gaze)
        self._schema_bytes = encode_schema(self.schema)
        self.seq = 0
        self.sent = 0
        self.dropped = 0
        self.connects = 0
        self.error: LiveError | None = None
        self._ws = None
        self._task: asyncio.Task | None = None
        self._closing = False
        self._up = asyncio.Event()

    async def start(self, *, wait: float | None = 5.0) -> None:
        """Connect in the background; wait up to ``wait`` seconds for the first connection."""
        self._task = asyncio.get_running_loop().create_task(self._run())
        if wait:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._up.wait(), wait)
        if self.error is not None:
            raise self.error

    async def _run(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        delay = 0.1
        while not self._closing:
            try:
                async with connect(self.url, max_size=2**16, open_timeout=10, ping_interval=10) as ws:
                    await self._hello(ws)
                    self._ws = ws
                    self.connects += 1
                    self._up.set()
                    delay = 0.1
                    with contextlib.suppress(ConnectionClosed):
                        async for _ in ws:  # the relay sends nothing to senders; this waits for the close
                            pass
                    if ws.protocol.close_exc is not None:
                        raise ws.protocol.close_exc
            except asyncio.CancelledError:
                raise
            except Exception as e:
                # the relay's refusal can surface anywhere: in the schema's send (its close came
                # first on a loaded machine), in the ping, or after frames went out
                err = _refusal(e)
                if err is not None:
                    self.error = err
                    self._up.set()
                    return
            finally:
                self._ws = None
            if self._closing:
                return
            await asyncio.sleep(delay * (0.5 + random.random()))
            delay = min(0.5, delay * 2)

    async def _hello(self, ws) -> None:
        """The schema, then a ping: the relay checks the token before anything else, so a
        refusal comes before the pong. (10 s: a relay on a loaded machine can take seconds to
        answer, and a timeout here is taken for a lost connection, not a refusal.)"""
        await ws.send(self._schema_bytes)
        await asyncio.wait_for(await ws.ping(), 10)

    @property
    def connected(self) -> bool:
        return self._ws is not None

    async def settle(self, wait: float = 15.0) -> None:
        """Raise the relay's refusal, waiting up to ``wait`` seconds for the first connection's
        outcome if there is none yet (a refusal can come after a short stream has ended)."""
        if self.error is None and self._task is not None and not self._up.is_set():
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._up.wait(), wait)
        if self.error is not None:
            raise self.error

    async def send(self, values, *, time_us: int | None = None, head=None, gaze=None) -> bool:
        """Send one frame (values in [0, 1], one per name). False when not connected (the
        frame is dropped and counted: a live stream does not queue)."""
        if self.error is not None:
            raise self.error
        self.seq += 1
        frame = FrameMessage(self.schema.stream, self.seq, now_us() if time_us is None else time_us, values,
                             head=head if self.schema.head else None, gaze=gaze if self.schema.gaze else None)
        data = encode_frame(frame)
        ws = self._ws
        if ws is None:
            self.dropped += 1
            return False
        try:
            await ws.send(data)
        except Exception:
            self.dropped += 1
            return False
        self.sent += 1
        return True

    async def close(self, *, end: bool = True) -> None:
        self._closing = True
        ws = self._ws
        if ws is not None:
            with contextlib.suppress(Exception):
                if end:
                    await ws.send(encode_end(End(self.schema.stream)))
                await ws.close()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(BaseException):
                await self._task


async def watch(url: str, token: str | None, on_message, *, reconnect: bool = True, stop: asyncio.Event | None = None) -> None:
    """Watch a room: ``on_message(bytes)`` for every message received (schema first), until
    ``stop`` is set (or the connection ends, without ``reconnect``)."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    full = with_token(url, token)
    delay = 0.1
    while stop is None or not stop.is_set():
        try:
            async with connect(full, max_size=2**16, open_timeout=3) as ws:
                delay = 0.1
                reader = asyncio.ensure_future(_pump(ws, on_message))
                waiter = asyncio.ensure_future(stop.wait()) if stop is not None else None
                done, _ = await asyncio.wait({reader} | ({waiter} if waiter else set()), return_when=asyncio.FIRST_COMPLETED)
                for t in (reader, waiter):
                    if t is not None and t not in done:
                        t.cancel()
                if reader in done and isinstance(reader.exception(), ConnectionClosed):
                    err = _refusal(reader.exception())
                    if err is not None:
                        raise err
        except LiveError:
            raise
        except asyncio.CancelledError:
            raise
        except Exception:
            pass
        if not reconnect or (stop is not None and stop.is_set()):
            return
        await asyncio.sleep(delay * (0.5 + random.random()))
        delay = min(0.5, delay * 2)


async def _pump(ws, on_message) -> None:
    while True:
        data = await ws.recv()
        if isinstance(data, bytes):
            on_message(data)
