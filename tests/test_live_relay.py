"""The relay on loopback: refusals with their close codes, late joiners, stats, the load of
1 sender x 100 viewers x 60 Hz, a viewer that stops reading, recording."""

from __future__ import annotations

import asyncio
import json
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from live_support import Recorder, relay_thread, room, stalled_viewer, until
from shiwa.live.client import LiveError, LiveSender, watch, with_token
from shiwa.live.protocol import FrameMessage, Schema, decode, encode_frame, encode_schema
from shiwa.live.relay import RelayLimits


async def _close_code(url: str, send: bytes | None = None) -> tuple[int, str]:
    async with connect(url) as ws:
        if send is not None:
            await ws.send(send)
        with pytest.raises(ConnectionClosed) as e:
            while True:
                await ws.recv()
    return e.value.rcvd.code, e.value.rcvd.reason


def _stats(base, r, token=None):
    url = f"{base}/live/stats?room={r['room']}&token={token or r['viewer_token']}"
    try:
        with urllib.request.urlopen(url, timeout=5) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def test_refusals_carry_their_close_codes():
    with relay_thread() as (base, relay):
        r, other = room(base), room(base)
        url = r["sender_url"]
        schema = encode_schema(Schema(1, ("AU1",)))

        async def main():
            assert await _close_code(with_token(url, None)) == (4401, "missing")
            assert await _close_code(with_token(url, "v1.v.123.abc")) == (4401, "malformed")
            assert await _close_code(with_token(url, r["viewer_token"][:-2] + "AA")) == (4401, "bad-signature")
            assert await _close_code(with_token(url, other["viewer_token"])) == (4401, "bad-signature")
            assert await _close_code(with_token(url, r["viewer_token"]), send=schema) == (4403, "wrong-role")
            code, reason = await _close_code(with_token(url, r["sender_token"]), send=encode_frame(FrameMessage(1, 1, 0, [0.5])))
            assert (code, reason) == (4400, "frame: expected a schema message first")
            code, reason = await _close_code(with_token(url, r["sender_token"]), send=b"\x02" + bytes(20))
            assert code == 4400 and "version" in reason
            code, _ = await _close_code(with_token(url, r["sender_token"]), send=bytes(5000))
            assert code == 1009
            # a second sender while one is connected
            first = LiveSender(url, r["sender_token"], ["AU1"])
            await first.start()
            assert await _close_code(with_token(url, r["sender_token"])) == (4409, "room-has-a-sender")
            await first.close()
            with pytest.raises(LiveError, match="4401 missing"):
                s = LiveSender(url, "", ["AU1"])
                await s.start(wait=20.0)  # a loaded machine can take seconds to answer

        asyncio.run(main())
        assert relay.refused["missing"] >= 2 and relay.refused["bad-signature"] == 2 and relay.refused["wrong-role"] == 1
        status, body = _stats(base, r, token="v1.v.1.x")
        assert status == 401 and body == {"error": "malformed"}


def test_late_joiner_gets_schema_and_last_frame_and_stats_report_the_stream():
    with relay_thread() as (base, relay):
        r = room(base)

        async def main():
            sender = LiveSender(r["sender_url"], r["sender_token"], ["AU1", "AU2"], head=True)
            await sender.start()
            for i in range(10):
                await sender.send([0.1 * i, 0.5], head=(0.2, 0.0, 0.0))
                await asyncio.sleep(1 / 60)
            late = Recorder()
            stop = asyncio.Event()
            task = asyncio.ensure_future(watch(r["sender_url"], r["viewer_token"], late, stop=stop))
            assert await until(lambda: late.last is not None, 5)
            assert late.schemas[0].names == ("AU1", "AU2") and late.schemas[0].head
            assert late.frames[0][1] == 10 and abs(late.last.values[0] - 0.9) < 1e-4  # the last frame at once
            await sender.send([1.0, 0.0], head=(0.0, 0.0, 0.0))
            assert await until(lambda: len(late.frames) == 2, 5)
            status, stats = _stats(base, r)
            assert status == 200 and stats["viewers"] == 1 and stats["sender"] is True
            assert stats["stream"]["frames"] == 11 and stats["stream"]["names"] == 2
            assert stats["stream"]["fps"] > 20 and stats["stream"]["latency_ms"]["p99"] >= 0
            assert _stats(base, r, token=r["sender_token"])[0] == 200
            stop.set()
            await task
            await sender.close()

        asyncio.run(main())


def test_load_one_sender_100_viewers_60_hz_for_10_s():
    """Every viewer receives the frames in order; every frame a viewer misses is one the relay
    counted as skipped for a viewer that had not taken the previous one yet."""
    frames, n_viewers = 600, 100
    # the sender's token bucket is not what this measures: the relay shares this process with
    # the test's 100 viewers, and on a slow machine it reads the paced frames in bunches that
    # the default bucket (60 frames) then drops
    with relay_thread(limits=RelayLimits(sender_burst=float(frames))) as (base, relay):
        r = room(base)
        names = [f"n{i}" for i in range(52)]

        async def main():
            logs = [Recorder() for _ in range(n_viewers)]
            stop = asyncio.Event()
            tasks = [asyncio.ensure_future(watch(r["sender_url"], r["viewer_token"], log, stop=stop)) for log in logs]
            assert await until(lambda: len(relay.rooms.get(r["room"]).viewers) == n_viewers if r["room"] in relay.rooms else False, 20)
            sender = LiveSender(r["sender_url"], r["sender_token"], names)
            await sender.start()
            start = time.monotonic()
            values = np.zeros(52)
            for i in range(frames):
                delay = start + i / 60 - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                values[i % 52] = (i % 100) / 100
                assert await sender.send(values)
            elapsed = time.monotonic() - start
            await until(lambda: all(log.frames and log.frames[-1][1] == frames for log in logs), 20)
            stop.set()
            await asyncio.gather(*tasks)
            await sender.close()
            return logs, elapsed

        logs, elapsed = asyncio.run(main())
        st = relay.rooms[r["room"]].stats
        assert 9.9 < elapsed < 12.0
        assert st.frames == frames and st.rate_dropped == 0 and st.stale == 0
        assert all(log.in_order() for log in logs)
        assert all(log.frames[-1][1] == frames for log in logs)  # the newest frame always arrives
        missing = sum(frames - len(log.frames) for log in logs)
        assert missing == st.skipped
        complete = sum(len(log.frames) == frames for log in logs)
        assert complete >= 90, f"only {complete} of {n_viewers} viewers received every frame ({missing} skips)"


def test_a_viewer_that_stops_reading_is_closed_and_skips_instead_of_queueing():
    """Big frames at the sender rate cap fill the stalled viewer's socket; the relay then keeps
    at most one frame for it (skips counted), closes it after viewer_stall_s (2 s here; 5 s by
    default), and the viewer that reads gets every frame."""
    limits = RelayLimits(viewer_stall_s=2.0)
    with relay_thread(limits=limits) as (base, relay):
        r = room(base)
        names = [f"name_{i:03d}" for i in range(256)]

        async def main():
            good = Recorder()
            stop = asyncio.Event()
            task = asyncio.ensure_future(watch(r["sender_url"], r["viewer_token"], good, stop=stop))
            stalled = await asyncio.to_thread(stalled_viewer, with_token(r["sender_url"], r["viewer_token"]))
            assert await until(lambda: r["room"] in relay.rooms and len(relay.rooms[r["room"]].viewers) == 2, 5)
            sender = LiveSender(r["sender_url"], r["sender_token"], names)
            await sender.start()
            start, n = time.monotonic(), 0
            rng = np.random.default_rng(0)
            room_state = relay.rooms[r["room"]]
            while room_state.closed_slow == 0 and time.monotonic() - start < 30.0:
                n += 1
                await sender.send(rng.random(256))
                await asyncio.sleep(1 / 200)
            closed_after = time.monotonic() - start
            await until(lambda: good.frames and good.frames[-1][1] == n, 5)
            # (the closed viewer leaves the room once its handler has finished closing it: on a
            # loaded machine a moment after it is counted closed)
            await until(lambda: len(room_state.viewers) <= 1, 10)
            result = (n, len(good.frames), room_state.closed_slow, len(room_state.viewers), room_state.stats.skipped, closed_after)
            stop.set()
            await task
            await sender.close()
            stalled.close()
            return result, good

        (n, got, closed, viewers, skipped, closed_after), good = asyncio.run(main())
        assert closed == 1 and closed_after > limits.viewer_stall_s
        # the sender carried on past the stall; the relay skipped frames for the stalled viewer
        # (one slot) instead of queueing them, and then closed it
        assert n * (22 + 2 * 256) > 200_000
        assert viewers == 1 and relay.closed["not-reading"] == 1
        assert skipped > 0 and good.in_order() and got == n


def test_record_writes_a_capture_per_stream(tmp_path):
    from shiwa.anim.capture import load_capture
    from shiwa.live.record import Recorder as CaptureRecorder

    rec = CaptureRecorder(tmp_path / "takes")
    with relay_thread(recorder=rec) as (base, relay):
        r = room(base)

        async def main():
            for take in range(2):
                sender = LiveSender(r["sender_url"], r["sender_token"], ["browInnerUp", "AU12", "notAControl"], head=True, gaze=True)
                await sender.start()
                for i in range(20):
                    await sender.send([i / 19, 0.5, 0.1], head=(0.1, 0.0, -0.1), gaze=(0.26, 0.0, 0.0, -0.1))
                    await asyncio.sleep(1 / 100)
                await sender.close()
                await asyncio.sleep(0.2)

        asyncio.run(main())
    files = sorted((tmp_path / "takes").glob("*.csv"))
    assert len(files) == 2 and not list((tmp_path / "takes").glob(".*"))
    cap = load_capture(files[0])
    assert len(cap.frames) == 20 and cap.times[0] == 0.0 and 0.15 < cap.times[-1] < 1.0
    last = cap.frames[-1]
    assert abs(last.controls["browInnerUp"] - 1.0) < 1e-4 and abs(last.controls["AU12"] - 0.5) < 1e-4
    assert "notAControl" not in files[0].read_text().splitlines()[0]
    assert last.head == pytest.approx((0.1, 0.0, -0.1), abs=1e-3)
    assert last.controls["eye_look_out_left"] == pytest.approx(0.26 / np.radians(30), abs=1e-3)


def test_plain_text_warning_is_for_addresses_off_this_machine():
    from shiwa.serve.server import _is_loopback

    assert all(_is_loopback(h) for h in ("127.0.0.1", "127.0.0.9", "::1", "localhost"))
    assert not any(_is_loopback(h) for h in ("0.0.0.0", "192.168.1.20", "::", "example.org"))
