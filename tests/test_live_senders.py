"""The senders against packets built here: Live Link Face v6, VMC bundles, capture replay,
and relay-vmc the other way; malformed and truncated input included."""

from __future__ import annotations

import asyncio
import math
import os
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest

from live_support import REPO, SECRET, Recorder, free_port, relay_thread, room, until
from shiwa.live import livelink as LL
from shiwa.live import vmc as V
from shiwa.live.client import watch
from shiwa.live.protocol import FrameMessage, Schema, encode_frame, encode_schema
from shiwa.runtime.controls import ARKIT_BLENDSHAPES


class FakeSender:
    def __init__(self):
        self.frames = []

    async def send(self, values, *, head=None, gaze=None):
        self.frames.append((np.array(values), head, gaze))
        return True


# -- Live Link Face ------------------------------------------------------------------------
def test_live_link_order_is_unreals():
    order = LL.LIVE_LINK_FACE_UDP_ORDER
    assert len(order) == 52 and order[:2] == ("eyeBlinkLeft", "eyeLookDownLeft")
    assert order.index("jawLeft") == order.index("jawRight") - 1 == 15
    assert order.index("mouthLeft") == order.index("mouthRight") - 1 and order[-1] == "tongueOut"
    assert len(LL.FORWARDED_NAMES) == 44 and not any(n.startswith("eyeLook") for n in LL.FORWARDED_NAMES)


def test_live_link_packet_round_trip_and_face_lost():
    values = np.linspace(0, 1, 52)
    data = LL.build_packet("DEVICE-1", "iPhone", values=values, head=(0.1, -0.2, 0.3), eyes=(0.2, 0.1, 0, -0.2, 0.1, 0), frame=120, rate=(60, 1))
    assert len(data) == 1 + 4 + 8 + 4 + 6 + 16 + 1 + 61 * 4
    p = LL.parse_packet(data)
    assert (p.device_id, p.subject, p.frame, p.rate) == ("DEVICE-1", "iPhone", 120, (60, 1)) and p.time_s == 2.0
    assert np.allclose(p.values, values, atol=1e-6) and p.head == pytest.approx((0.1, -0.2, 0.3), abs=1e-6)
    v, head, gaze = LL.packet_frame(p)
    assert v[LL.FORWARDED_NAMES.index("jawOpen")] == pytest.approx(values[LL.LIVE_LINK_FACE_UDP_ORDER.index("jawOpen")])
    assert gaze == pytest.approx((0.2, 0.1, -0.2, 0.1), abs=1e-6)
    lost = LL.parse_packet(LL.build_packet("DEVICE-1", "iPhone"))
    assert lost.face_lost and lost.values is None


def _malformed_live_link():
    good = LL.build_packet("D", "S", values=np.zeros(52))
    header = LL.build_packet("D", "S")
    nan = bytearray(good)
    nan[-4:] = struct.pack(">f", float("nan"))
    angle = bytearray(good)
    angle[-4:] = struct.pack(">f", 4.0)
    count = bytearray(good)
    count[len(header) + 16] = 52
    rate = bytearray(good)
    rate[len(header) + 8 : len(header) + 12] = bytes(4)
    return [
        (b"", "empty"),
        (bytes([5]) + good[1:], "version: expected 6, got 5"),
        (good[:3], "device id: truncated"),
        (bytes([6]) + struct.pack(">I", 1000) + b"x" * 1000, "at most 256 bytes"),
        (bytes([6]) + struct.pack(">I", 10) + b"abc", "device id: truncated, needs 10"),
        (bytes([6, 0, 0, 0, 2]) + b"\xff\xfe" + header[7:], "not UTF-8"),
        (good[:-1], "expected 272 bytes"),
        (good + b"\x00", "expected 272 bytes"),
        (header + b"\x00" * 5, "expected 272 bytes"),
        (bytes(count), "count: expected 61 values, got 52"),
        (bytes(rate), "rate numerator/denominator > 0"),
        (bytes(nan), "finite"),
        (bytes(angle), "[-pi, pi]"),
    ]


@pytest.mark.parametrize("data, match", _malformed_live_link())
def test_live_link_malformed_packets(data, match):
    with pytest.raises(LL.LiveLinkError) as e:
        LL.parse_packet(data)
    assert match in str(e.value)


def test_live_link_forwarder_over_udp():
    async def main():
        sender = FakeSender()
        loop = asyncio.get_running_loop()
        transport, proto = await loop.create_datagram_endpoint(lambda: LL.LiveLinkForwarder(sender), local_addr=("127.0.0.1", 0))
        port = transport.get_extra_info("sockname")[1]
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        values = np.zeros(52)
        values[LL.LIVE_LINK_FACE_UDP_ORDER.index("browInnerUp")] = 0.75
        packets = [LL.build_packet("D", "S", values=values, head=(0.3, 0, 0)), LL.build_packet("D", "S"), b"\x06garbage"]
        for data in packets + [d for d, _ in _malformed_live_link()[:4]]:
            out.sendto(data, ("127.0.0.1", port))
            await asyncio.sleep(0.02)
        await until(lambda: proto.counts["received"] == 7, 2)
        out.close()
        transport.close()
        return sender, proto

    sender, proto = asyncio.run(main())
    assert proto.counts == {"received": 7, "malformed": 5, "face_lost": 1, "forwarded": 1}
    values, head, gaze = sender.frames[0]
    assert values[LL.FORWARDED_NAMES.index("browInnerUp")] == pytest.approx(0.75)
    assert head == pytest.approx((0.3, 0, 0), abs=1e-6) and gaze == (0.0, 0.0, 0.0, 0.0)


# -- VMC ------------------------------------------------------------------------------------
def test_vmc_bundles_case_insensitive_names_and_malformed_datagrams():
    from pythonosc.osc_message_builder import OscMessageBuilder

    def msg(address, *args):
        m = OscMessageBuilder(address)
        for a in args:
            m.add_arg(a)
        return m.build().dgram

    async def main():
        sender = FakeSender()
        f = V.VmcForwarder(sender)
        f.datagram_received(V.build_bundle({"BrowInnerUp": 0.5, "jawopen": 0.25, "MOUTHSMILELEFT": 1.5, "Joy": 1.0}), None)
        await asyncio.sleep(0)
        for bad in [b"not osc at all", V.build_bundle({"JawOpen": 0.1})[:-6], msg(V.VAL, "JawOpen"), msg(V.VAL, 3, 0.5),
                    msg(V.VAL, "JawOpen", "high"), msg(V.VAL, "JawOpen", float("nan"))]:
            f.datagram_received(bad, None)
        f.datagram_received(msg(V.VAL, "JawOpen", 0.9), None)  # a message on its own, applied later
        f.datagram_received(msg(V.APPLY), None)
        await asyncio.sleep(0)
        return sender, f

    sender, f = asyncio.run(main())
    first, second = sender.frames[0][0], sender.frames[1][0]
    ix = {n: i for i, n in enumerate(ARKIT_BLENDSHAPES)}
    assert first[ix["browInnerUp"]] == 0.5 and first[ix["jawOpen"]] == 0.25 and first[ix["mouthSmileLeft"]] == 1.0
    assert second[ix["jawOpen"]] == pytest.approx(0.9) and second[ix["browInnerUp"]] == 0.5
    assert f.counts["ignored_names"] == 1 and "Joy" in f.ignored
    assert f.counts["malformed"] == 6 and f.counts["forwarded"] == 2


def test_relay_vmc_turns_frames_into_bundles():
    from pythonosc.osc_packet import OscPacket

    relay = V.VmcRelay()
    assert relay.message(encode_schema(Schema(3, ("jawOpen", "AU1", "BrowInnerUp"), gaze=True))) is None
    assert relay.counts["unmapped_names"] == 1
    dgram = relay.message(encode_frame(FrameMessage(3, 1, 0, [0.5, 1.0, 0.25], gaze=(math.radians(15), 0, 0, 0))))
    msgs = [(m.message.address, m.message.params) for m in OscPacket(dgram).messages]
    assert msgs[-1] == (V.APPLY, [])
    vals = {p[0]: p[1] for a, p in msgs if a == V.VAL}
    assert vals["JawOpen"] == pytest.approx(0.5, abs=1e-4) and vals["BrowInnerUp"] == pytest.approx(0.25, abs=1e-4)
    assert vals["EyeLookOutLeft"] == pytest.approx(0.5, abs=1e-3) and "AU1" not in vals
    assert relay.message(b"junk") is None and relay.counts["malformed"] == 1
    with pytest.raises(V.VmcError, match="HOST:PORT"):
        V.parse_destination("nowhere")


# -- replay through a relay, and the command line ------------------------------------------
def _env():
    return dict(os.environ, SHIWA_SECRET=SECRET.decode(), PYTHONUNBUFFERED="1")


def test_shiwa_send_replays_a_capture_at_its_times(tmp_path):
    csv = tmp_path / "take.csv"
    rows = ["time,AU1,AU2,head_yaw,head_pitch,head_roll"] + [f"{i / 30:.4f},{(i + 1) / 30:.4f},0.5,0.1,0,0" for i in range(30)]
    csv.write_text("\n".join(rows) + "\n")
    with relay_thread() as (base, relay):
        r = room(base)

        async def main():
            log = Recorder()
            stop = asyncio.Event()
            task = asyncio.ensure_future(watch(r["sender_url"], r["viewer_token"], log, stop=stop))
            await asyncio.sleep(0.3)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "shiwa.cli", "send", str(csv), "--url", r["sender_url"], "--token", r["sender_token"],
                cwd=REPO, env=_env(), stderr=asyncio.subprocess.PIPE)
            _, err = await asyncio.wait_for(proc.communicate(), 60)
            assert proc.returncode == 0, err.decode()
            await until(lambda: len(log.frames) == 30, 3)
            stop.set()
            await task
            return log, err.decode()

        log, err = asyncio.run(main())
    assert "sent 30 of 30 frames" in err
    assert log.schemas[0].names == ("AU1", "AU2") and log.schemas[0].head
    assert [s for _, s in log.frames] == list(range(1, 31))
    span = log.arrivals[-1] - log.arrivals[0]
    assert 0.8 < span < 1.6  # 29 intervals of 1/30 s
    assert log.last.values[0] == pytest.approx(1.0, abs=1e-4) and log.last.head[0] == pytest.approx(0.1, abs=1e-3)


def test_shiwa_send_live_link_end_to_end():
    port = free_port()
    with relay_thread() as (base, relay):
        r = room(base)

        async def main():
            log = Recorder()
            stop = asyncio.Event()
            task = asyncio.ensure_future(watch(r["sender_url"], r["viewer_token"], log, stop=stop))
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "shiwa.cli", "send", "--live-link", "--port", str(port), "--bind", "127.0.0.1",
                "--url", r["sender_url"], "--token", r["sender_token"], cwd=REPO, env=_env(), stderr=asyncio.subprocess.PIPE)
            try:
                line = await asyncio.wait_for(proc.stderr.readline(), 60)
                assert b"listening for Live Link Face" in line, line
                out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                values = np.zeros(52)
                for i in range(10):
                    values[LL.LIVE_LINK_FACE_UDP_ORDER.index("jawOpen")] = i / 10
                    out.sendto(LL.build_packet("D", "S", values=values, head=(0.0, 0.2, 0.0), frame=i), ("127.0.0.1", port))
                    out.sendto(b"\x06\x00", ("127.0.0.1", port))  # malformed: dropped
                    await asyncio.sleep(1 / 60)
                out.close()
                await until(lambda: len(log.frames) >= 10, 5)
            finally:
                proc.terminate()
                await proc.wait()
            stop.set()
            await task
            return log

        log = asyncio.run(main())
    assert log.schemas[0].names == LL.FORWARDED_NAMES and log.schemas[0].head and log.schemas[0].gaze
    assert log.in_order() and len(log.frames) == 10
    assert log.last.values[LL.FORWARDED_NAMES.index("jawOpen")] == pytest.approx(0.9, abs=1e-4)
    assert log.last.head[1] == pytest.approx(0.2, abs=1e-3)


def test_load_replay_of_a_timeline_and_bad_files(tmp_path):
    from shiwa.errors import TimelineError
    from shiwa.live.replay import load_replay

    tl = tmp_path / "t.json"
    tl.write_text('{"format": "shiwa-timeline", "keyframes": [{"time": 0, "controls": {"AU1": 0}}, {"time": 1, "controls": {"AU1": 1}}]}')
    perf = load_replay(tl, fps=10)
    assert perf.names == ("AU1",) and len(perf.times) == 11 and perf.values[-1, 0] == 1.0
    with pytest.raises(TimelineError, match="does not exist"):
        load_replay(tmp_path / "missing.csv")
    bad = tmp_path / "bad.json"
    bad.write_text('{"neither": 1}')
    with pytest.raises(TimelineError, match="not a timeline"):
        load_replay(bad)
    with pytest.raises(TimelineError, match="--fps"):
        load_replay(tl, fps=0)


def test_shiwa_relay_vmc_end_to_end():
    """A room's frames come out of `shiwa relay-vmc` as VMC bundles on UDP."""
    from pythonosc.osc_packet import OscPacket

    from shiwa.live.client import LiveSender

    app = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the avatar app
    app.bind(("127.0.0.1", 0))
    app.setblocking(False)
    with relay_thread() as (base, relay):
        r = room(base)

        async def main():
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "shiwa.cli", "relay-vmc", r["room"], "--to", f"127.0.0.1:{app.getsockname()[1]}",
                "--url", base.replace("http", "ws"), "--token", r["viewer_token"], cwd=REPO, env=_env(), stderr=asyncio.subprocess.PIPE)
            got = []
            try:
                assert b"relay-vmc" in await asyncio.wait_for(proc.stderr.readline(), 60)
                assert await until(lambda: r["room"] in relay.rooms and len(relay.rooms[r["room"]].viewers) == 1, 10)
                sender = LiveSender(r["sender_url"], r["sender_token"], ["jawOpen", "AU1"])
                await sender.start()
                for i in range(10):
                    await sender.send([i / 10, 1.0])
                    await asyncio.sleep(1 / 60)
                    while True:
                        try:
                            got.append(app.recv(65536))
                        except BlockingIOError:
                            break
                await asyncio.sleep(0.3)
                while True:
                    try:
                        got.append(app.recv(65536))
                    except BlockingIOError:
                        break
                await sender.close()
            finally:
                proc.terminate()
                await proc.wait()
            return got

        got = asyncio.run(main())
    app.close()
    assert len(got) >= 8
    msgs = [(m.message.address, m.message.params) for m in OscPacket(got[-1]).messages]
    assert msgs == [(V.VAL, ["JawOpen", pytest.approx(0.9, abs=1e-4)]), (V.APPLY, [])]  # AU1 has no perfect-sync name


# -- a refusal that comes late ------------------------------------------------------------------
def test_latest_only_keeps_a_refusal_and_drops_what_follows():
    from shiwa.live.client import LatestOnly, LiveError

    sent = []

    async def send(item):
        if item == "refused":
            raise LiveError("the relay refused the connection: 4401 bad token")
        sent.append(item)
        return True

    async def main():
        counts = {"forwarded": 0}
        latest = LatestOnly(send, counts)
        latest.put("a")
        await until(lambda: not latest.busy, 2)
        latest.put("refused")
        await until(lambda: not latest.busy, 2)
        latest.put("b")  # after the refusal: not sent
        await asyncio.sleep(0.05)
        return latest, counts

    latest, counts = asyncio.run(main())
    assert sent == ["a"] and counts["forwarded"] == 1
    assert isinstance(latest.error, LiveError) and "4401" in str(latest.error)
    assert not latest.busy


def test_settle_raises_a_refusal_that_comes_after_the_stream_ended():
    from shiwa.live.client import LiveError, LiveSender

    async def main():
        sender = LiveSender("ws://127.0.0.1:9/live/room", "t", ["jawOpen"])

        async def late_refusal():  # the relay's answer, slower than start()'s wait (a loaded machine)
            await asyncio.sleep(0.3)
            sender.error = LiveError("the relay refused the connection: 4401 bad token")
            sender._up.set()

        sender._task = asyncio.ensure_future(late_refusal())
        with pytest.raises(LiveError, match="4401"):
            await sender.settle(wait=5.0)
        # a relay that never answers: settle gives up after its wait, raising nothing
        quiet = LiveSender("ws://127.0.0.1:9/live/room", "t", ["jawOpen"])
        quiet._task = asyncio.ensure_future(asyncio.sleep(10))
        t0 = asyncio.get_running_loop().time()
        await quiet.settle(wait=0.2)
        assert asyncio.get_running_loop().time() - t0 < 2
        quiet._task.cancel()

    asyncio.run(main())


def test_a_refusal_that_closes_before_the_schema_goes_out_is_kept():
    """On a loaded machine the relay's close (bad token) can arrive before the sender's first
    message: the send of the schema then fails with the refusal, which must not be taken for a
    lost connection and retried in silence."""
    from shiwa.live.client import LiveError, LiveSender

    class SlowSender(LiveSender):
        async def _hello(self, ws):
            await asyncio.sleep(0.3)  # the relay has closed by now
            await super()._hello(ws)

    with relay_thread() as (base, relay):
        r = room(base)

        async def main():
            sender = SlowSender(r["sender_url"], "v1.s.forged", ["jawOpen"])
            try:
                with pytest.raises(LiveError, match="4401"):
                    await sender.start(wait=5.0)
            finally:
                await sender.close()
            return sender

        sender = asyncio.run(main())
    assert sender.connects == 0 and relay.refused


def test_shiwa_send_to_no_relay_fails_and_says_so(tmp_path, capsys):
    from shiwa.cli import main

    csv = tmp_path / "take.csv"
    csv.write_text("time,jawOpen\n" + "".join(f"{i / 30:.4f},0.5\n" for i in range(6)))
    url = f"ws://127.0.0.1:{free_port()}/live/room"  # nothing listens there
    assert main(["send", str(csv), "--url", url + "?token=secret", "--token", "t"]) == 2
    err = capsys.readouterr().err
    assert "never answered" in err and url in err and "secret" not in err
