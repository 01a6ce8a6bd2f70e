"""Fan-out past one process: rooms over Redis pub/sub, one channel per room.

Each relay publishes what its own senders send on ``shiwa:live:<room>`` (prefixed with the
relay's 8-byte id, so it skips its own echo) and keeps the stream's schema and last frame
under ``shiwa:live:<room>:schema`` / ``:last`` (with a time-to-live) for late joiners on other
relays. Each relay subscribes to the rooms it has viewers in.

Losing Redis never stops a relay: its own senders still reach its own viewers (local delivery
does not go through Redis), publishing drops what it cannot send (counted), and both the
publisher and the subscriber reconnect with backoff (0.1 s doubling to 1 s). On reconnecting,
the publisher re-sends the schemas of its live streams, so other relays resume at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import random

from .protocol import SCHEMA, ProtocolError, peek

__all__ = ["RedisFanout"]

_PREFIX = "shiwa:live:"
_IDLE_CHANNEL = _PREFIX + "-"


class RedisFanout:
    """``--redis URL``: a room's messages across relay processes. ``queue`` bounds what waits
    to be published (older messages are dropped when Redis is slow or away)."""

    def __init__(self, url: str, *, state_ttl_s: int = 86400, queue: int = 256):
        from ..errors import ShiwaError

        if not isinstance(url, str) or not url.startswith(("redis://", "rediss://", "unix://")):
            raise ShiwaError(f"--redis: expected a URL redis://HOST:PORT[/DB] (or rediss://, unix://), got {url!r}")
        self.url = url
        self.relay_id = os.urandom(8)
        self.state_ttl_s = state_ttl_s
        self._queue: asyncio.Queue | None = None
        self._queue_size = queue
        self._rooms: set[str] = set()
        self._changed: asyncio.Event | None = None
        self._tasks: list[asyncio.Task] = []
        self._relay = None
        self.counts = {"published": 0, "publish_dropped": 0, "received": 0, "reconnects": 0}
        self.connected = {"publisher": False, "subscriber": False}

    def status(self) -> dict:
        return {"redis": self.url.split("@")[-1], **self.counts, **{f"{k}_connected": v for k, v in self.connected.items()}}

    async def start(self, relay) -> None:
        self._relay = relay
        self._queue = asyncio.Queue(maxsize=self._queue_size)
        self._changed = asyncio.Event()
        loop = asyncio.get_running_loop()
        self._tasks = [loop.create_task(self._publisher()), loop.create_task(self._subscriber())]

    async def stop(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(BaseException):
                await t

    def _client(self):
        import redis.asyncio as aioredis

        return aioredis.Redis.from_url(self.url, socket_connect_timeout=1.0, socket_timeout=2.0, health_check_interval=1)

    # -- publishing --------------------------------------------------------------------------
    def publish(self, room: str, data: bytes) -> None:
        """Queue ``data`` for the room's channel (never blocks; drops the oldest when full)."""
        q = self._queue
        if q is None:
            return
        if q.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                q.get_nowait()
                self.counts["publish_dropped"] += 1
        q.put_nowait((room, data))

    async def _publisher(self) -> None:
        delay = 0.1
        while True:
            client = self._client()
            try:
                await client.ping()
                if not self.connected["publisher"]:
                    self.connected["publisher"] = True
                    await self._republish_schemas(client)
                delay = 0.1
                while True:
                    batch = [await self._queue.get()]
                    while not self._queue.empty() and len(batch) < 64:
                        batch.append(self._queue.get_nowait())
                    pipe = client.pipeline(transaction=False)
                    for room, data in batch:
                        self._stage(pipe, room, data)
                    await pipe.execute()
                    self.counts["published"] += len(batch)
            except asyncio.CancelledError:
                raise
            except Exception:
                if self.connected["publisher"]:
                    self.counts["reconnects"] += 1
                self.connected["publisher"] = False
                while not self._queue.empty():  # stale by the time Redis is back
                    self._queue.get_nowait()
                    self.counts["publish_dropped"] += 1
                await asyncio.sleep(delay * (0.5 + random.random()))
                delay = min(1.0, delay * 2)
            finally:
                with contextlib.suppress(Exception):
                    await client.aclose()

    def _stage(self, pipe, room: str, data: bytes) -> None:
        channel = _PREFIX + room
        pipe.publish(channel, self.relay_id + data)
        try:
            kind = peek(data)[0]
        except ProtocolError:
            return
        key = channel + (":schema" if kind == SCHEMA else ":last")
        pipe.set(key, data, ex=self.state_ttl_s)
        if kind == SCHEMA:
            pipe.delete(channel + ":last")

    async def _republish_schemas(self, client) -> None:
        relay = self._relay
        pipe = client.pipeline(transaction=False)
        n = 0
        for name, room in list(relay.rooms.items()):
            if room.sender is not None and room.schema is not None:
                self._stage(pipe, name, room.schema)
                n += 1
        if n:
            await pipe.execute()

    async def state(self, room: str) -> tuple[bytes | None, bytes | None]:
        """The room's schema and last frame as kept in Redis, or (None, None)."""
        client = self._client()
        try:
            channel = _PREFIX + room
            schema, last = await asyncio.wait_for(client.mget(channel + ":schema", channel + ":last"), 1.0)
            return schema, last
        except Exception:
            return None, None
        finally:
            with contextlib.suppress(Exception):
                await client.aclose()

    # -- subscribing -------------------------------------------------------------------------
    def subscribe(self, room: str) -> None:
        self._rooms.add(room)
        if self._changed is not None:
            self._changed.set()

    def unsubscribe(self, room: str) -> None:
        self._rooms.discard(room)
        if self._changed is not None:
            self._changed.set()

    async def _subscriber(self) -> None:
        delay = 0.1
        while True:
            client = self._client()
            pubsub = client.pubsub()
            subscribed: set[str] = set()
            try:
                await pubsub.subscribe(_IDLE_CHANNEL)
                self.connected["subscriber"] = True
                delay = 0.1
                while True:
                    want = set(self._rooms)
                    if want != subscribed:
                        self._changed.clear()
                        add, drop = want - subscribed, subscribed - want
                        if add:
                            await pubsub.subscribe(*[_PREFIX + r for r in add])
                        if drop:
                            await pubsub.unsubscribe(*[_PREFIX + r for r in drop])
                        subscribed = want
                        await self._catch_up(client, add)
                    msg = await pubsub.get_message(ignore_subscribe_messages=True, timeout=0.2)
                    if msg is None or msg.get("type") != "message":
                        continue
                    payload = msg["data"]
                    if not isinstance(payload, bytes) or payload[:8] == self.relay_id:
                        continue
                    self.counts["received"] += 1
                    room = msg["channel"].decode("utf-8", "replace")[len(_PREFIX):]
                    self._relay.deliver_remote(room, payload[8:])
            except asyncio.CancelledError:
                raise
            except Exception:
                if self.connected["subscriber"]:
                    self.counts["reconnects"] += 1
                self.connected["subscriber"] = False
                await asyncio.sleep(delay * (0.5 + random.random()))
                delay = min(1.0, delay * 2)
            finally:
                with contextlib.suppress(Exception):
                    await pubsub.aclose()
                with contextlib.suppress(Exception):
                    await client.aclose()

    async def _catch_up(self, client, rooms) -> None:
        """After (re)subscribing: the schema kept in Redis, for rooms whose stream this relay lost."""
        for r in rooms:
            channel = _PREFIX + r
            schema = await client.get(channel + ":schema")
            room = self._relay.rooms.get(r)
            if schema is not None and room is not None and room.sender is None and room.schema != schema:
                self._relay.deliver_remote(r, schema)
