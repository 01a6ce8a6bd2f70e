"""Two relay processes and a real redis-server: one sender, viewers on both relays; killing a
relay or Redis mid-stream and restarting it, the viewers resume within 2 s, in order."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from live_support import Recorder, RedisServer, RelayProcess, redis_available, room, until
from shiwa.live.client import LiveSender, watch

pytestmark = pytest.mark.skipif(redis_available() is None, reason="redis-server is not installed (Debian package redis-server; `make test` installs it as root)")


def _resumed_after(log: Recorder, t: float) -> float | None:
    """Seconds from ``t`` to the log's first frame after it."""
    for a in log.arrivals:
        if a > t:
            return a - t
    return None


def test_viewers_on_two_relays_survive_relay_and_redis_restarts():
    redis = RedisServer().start()
    a = RelayProcess(redis=redis.url).start()
    b = RelayProcess(redis=redis.url).start()
    try:
        r = room(a.base)
        url_a, url_b = r["sender_url"], r["sender_url"].replace(str(a.port), str(b.port))

        async def main():
            logs_a, logs_b = [Recorder() for _ in range(3)], [Recorder() for _ in range(3)]
            stop = asyncio.Event()
            tasks = [asyncio.ensure_future(watch(url_a, r["viewer_token"], log, stop=stop)) for log in logs_a]
            tasks += [asyncio.ensure_future(watch(url_b, r["viewer_token"], log, stop=stop)) for log in logs_b]
            sender = LiveSender(url_a, r["sender_token"], ["AU1", "AU2", "jawOpen"], head=True)
            await sender.start()

            async def send():
                i = 0
                while not stop.is_set():
                    i += 1
                    await sender.send(np.array([i % 100, 50, 0]) / 100, head=(0.0, 0.1, 0.0))
                    await asyncio.sleep(1 / 60)

            pump = asyncio.ensure_future(send())
            everyone = logs_a + logs_b
            assert await until(lambda: all(len(log.frames) > 20 for log in everyone), 10), [len(x.frames) for x in everyone]
            events = {}

            # 1. the viewers' relay dies and comes back
            await asyncio.to_thread(b.stop)
            await asyncio.sleep(0.5)
            await asyncio.to_thread(b.start)
            events["relay B"] = (time.monotonic(), logs_b)
            await asyncio.sleep(3.0)

            # 2. the sender's relay dies and comes back (the sender reconnects)
            await asyncio.to_thread(a.stop)
            await asyncio.sleep(0.5)
            await asyncio.to_thread(a.start)
            events["relay A"] = (time.monotonic(), everyone)
            await asyncio.sleep(3.0)

            # 3. Redis dies: relay A's own viewers go on; relay B's resume once it is back
            t_down = time.monotonic()
            await asyncio.to_thread(redis.stop)
            await asyncio.sleep(1.0)
            await asyncio.to_thread(redis.start)
            events["redis"] = (time.monotonic(), logs_b)
            await asyncio.sleep(3.0)
            stop.set()
            await pump
            await asyncio.gather(*tasks)
            await sender.close()
            return logs_a, logs_b, events, t_down

        logs_a, logs_b, events, t_down = asyncio.run(main())
        for log in logs_a + logs_b:
            assert log.in_order(), "frames reordered"
        for what, (t, logs) in events.items():
            for log in logs:
                gap = _resumed_after(log, t)
                assert gap is not None and gap <= 2.0, f"after restarting {what}: resumed after {gap} s"
        for log in logs_a:  # Redis away: the local viewers never noticed
            during = [x for x in log.arrivals if t_down <= x <= t_down + 1.0]
            assert len(during) >= 30, f"relay A's viewer got {len(during)} frames in the second without Redis"
    finally:
        for p in (a, b):
            p.stop()
        redis.stop()
