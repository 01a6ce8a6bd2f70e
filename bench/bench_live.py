"""The live relay's throughput and latency on loopback, against a bare ``websockets`` broadcast.

One sender at 60 Hz sends frames of the 52 ARKit names (126 bytes) into one room for a few
seconds; N viewers (100, 300, 500, 1000; ``--quick``: 50, 150) spread over client processes count
every frame and its end-to-end latency (the sender's encode-time stamp in the frame -> the
viewer's decode, one machine's clock). The same bytes go through:

- the relay: ``shiwa serve --no-rig`` (one process, uvicorn + starlette, tokens, one
  latest-frame slot per viewer);
- the baseline: a bare ``websockets`` server (one process) that broadcasts each message it
  receives to every connection (``websockets.asyncio.server.broadcast``), nothing else.

Reported per N: deliveries/s, latency p50/p99, and the server process's CPU time per delivery
(user + system, from /proc) as a ratio relay / baseline. Then two relays with Redis (sender on
one, viewers on the other): the latency it adds. Targets: >= 30,000 deliveries/s per relay
process (500 viewers x 60 Hz) with p99 <= 30 ms, and within 1.5x of the baseline's cost.
On a machine with few cores the viewers' own processes compete with the server for CPU: the
figures are then a lower bound on what the relay can do, for both servers alike.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
SECRET = "bench-secret-0123456789abcdef"
RATE = 60.0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float = 30.0) -> None:
    import socket

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing on port {port}")


# -- the baseline server ------------------------------------------------------------------
def _bare_server(port: int) -> None:
    from websockets.asyncio.server import broadcast, serve

    viewers: set = set()

    async def handler(ws):
        if ws.request.path.startswith("/send"):
            async for message in ws:
                broadcast(viewers, message)
        else:
            viewers.add(ws)
            try:
                await ws.wait_closed()
            finally:
                viewers.discard(ws)

    async def main():
        async with serve(handler, "127.0.0.1", port, max_size=4096, backlog=2048):
            await asyncio.Future()

    asyncio.run(main())


# -- viewers (in client processes) ----------------------------------------------------------
def _handshake(url: str):
    import base64
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(url)
    sock = socket.create_connection((u.hostname, u.port), timeout=30)
    key = base64.b64encode(os.urandom(16)).decode()
    path = u.path + (f"?{u.query}" if u.query else "")
    sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {u.netloc}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(4096)
        if not chunk:
            raise ConnectionError("closed during the handshake")
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        raise ConnectionError(head[:80])
    sock.setblocking(False)
    return sock, head.split(b"\r\n\r\n", 1)[1]


def _viewers(url: str, n: int, done, ready, results) -> None:
    """``n`` viewers in one process: plain sockets and a minimal WebSocket frame reader (the
    client's cost per message is a few microseconds, so the server is what is measured)."""
    import selectors
    import struct

    sel = selectors.DefaultSelector()
    buffers, counts, lat = {}, {}, []
    for _ in range(n):
        sock, rest = _handshake(url)
        buffers[sock] = bytearray(rest)
        counts[sock] = 0
        sel.register(sock, selectors.EVENT_READ)
        ready.put(1)
    while not done.is_set():
        for key, _ in sel.select(timeout=0.2):
            sock = key.fileobj
            try:
                chunk = sock.recv(1 << 16)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                chunk = b""
            if not chunk:
                sel.unregister(sock)
                continue
            buf = buffers[sock]
            buf += chunk
            at, end = 0, len(buf)
            now = time.time() * 1e3
            while end - at >= 2:
                size, hdr = buf[at + 1] & 0x7F, 2
                if size == 126:
                    if end - at < 4:
                        break
                    size, hdr = struct.unpack_from(">H", buf, at + 2)[0], 4
                elif size == 127:
                    if end - at < 10:
                        break
                    size, hdr = struct.unpack_from(">Q", buf, at + 2)[0], 10
                if end - at < hdr + size:
                    break
                opcode, p = buf[at] & 0x0F, at + hdr
                if opcode == 2 and size > 20 and buf[p + 1] == 2:
                    counts[sock] += 1
                    if (counts[sock] & 3) == 0 or n < 200:  # a sample of the latencies
                        lat.append(now - int.from_bytes(buf[p + 12 : p + 20], "little") / 1e3)
                elif opcode == 9:  # ping -> pong (masked with a zero key, as a client must)
                    with __import__("contextlib").suppress(OSError):
                        sock.send(bytes([0x8A, 0x80 | size, 0, 0, 0, 0]) + bytes(buf[p : p + size]))
                at += hdr + size
            del buf[:at]
    results.put((sum(counts.values()), lat))


def _run(server_pid: int, viewer_url: str, sender_url: str, token: str | None, n: int, seconds: float, procs: int) -> dict:
    from shiwa.live.client import LiveSender
    from shiwa.runtime.controls import ARKIT_BLENDSHAPES

    ctx = mp.get_context("fork")
    ready, results, done = ctx.Queue(), ctx.Queue(), ctx.Event()
    per = [n // procs + (1 if i < n % procs else 0) for i in range(procs)]
    clients = [ctx.Process(target=_viewers, args=(viewer_url, k, done, ready, results)) for k in per if k]
    for c in clients:
        c.start()
    for _ in range(n):
        ready.get(timeout=120)

    async def send() -> tuple[int, float, float]:
        if token is None:  # the bare baseline: the same bytes, no relay protocol around them
            from websockets.asyncio.client import connect

            from shiwa.live.protocol import FrameMessage, Schema, encode_frame, encode_schema

            async with connect(sender_url, max_size=4096) as ws:
                await ws.send(encode_schema(Schema(1, ARKIT_BLENDSHAPES)))
                return await _pace(lambda i, v: ws.send(encode_frame(FrameMessage(1, i, time.time_ns() // 1000, v))), seconds)
        sender = LiveSender(sender_url, token, ARKIT_BLENDSHAPES)
        await sender.start()
        try:
            return await _pace(lambda i, v: sender.send(v), seconds)
        finally:
            await sender.close()

    sent, cpu0, t0 = 0, 0.0, 0.0

    async def timed():
        nonlocal sent, cpu0, t0
        await asyncio.sleep(0.5)
        cpu0, t0 = _cpu_s(server_pid), time.monotonic()
        sent, _, _ = await send()
        await asyncio.sleep(0.5)  # the last frames arrive

    asyncio.run(timed())
    cpu = _cpu_s(server_pid) - cpu0
    elapsed = time.monotonic() - t0
    done.set()
    got, lat = 0, []
    for _ in clients:
        try:
            g, l = results.get(timeout=30)
        except Exception:
            g, l = 0, []
        got += g
        lat += l
    for c in clients:
        c.join(5)
        if c.is_alive():
            c.terminate()
    a = np.array(lat) if lat else np.array([np.nan])
    return {
        "viewers": n, "frames_sent": sent, "deliveries": got, "expected": sent * n,
        "deliveries_per_s": got / elapsed, "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
        "server_cpu_s": cpu, "cpu_us_per_delivery": 1e6 * cpu / max(got, 1),
    }


async def _pace(send_one, seconds: float):
    values = np.zeros(52)
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < seconds:
        i += 1
        values[i % 52] = (i % 100) / 100
        await send_one(i, values)
        delay = start + i / RATE - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
    return i, start, time.monotonic()


def _relay(port: int, redis: str | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "shiwa.cli", "serve", "--no-rig", "--quiet", "--port", str(port)]
    if redis:
        cmd += ["--redis", redis]
    proc = subprocess.Popen(cmd, cwd=REPO, env=dict(os.environ, SHIWA_SECRET=SECRET), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_port(port)
    return proc


def main(quick: bool = False) -> dict:
    from shiwa.live.tokens import create_room

    sizes = (50, 150) if quick else (100, 300, 500, 1000)
    seconds = 3.0 if quick else 6.0
    procs = max(1, min(4, (os.cpu_count() or 2)))
    out: dict = {"rate_hz": RATE, "seconds": seconds, "client_processes": procs, "runs": []}
    for n in sizes:
        port = _free_port()
        relay = _relay(port)
        room = create_room(SECRET.encode(), ttl_s=3600, base_url=f"http://127.0.0.1:{port}")
        try:
            from shiwa.live.client import with_token

            r = _run(relay.pid, with_token(room["sender_url"], room["viewer_token"]), room["sender_url"], room["sender_token"], n, seconds, procs)
        finally:
            relay.kill()
            relay.wait()
        port = _free_port()
        bare = mp.get_context("fork").Process(target=_bare_server, args=(port,))
        bare.start()
        _wait_port(port)
        try:
            b = _run(bare.pid, f"ws://127.0.0.1:{port}/view", f"ws://127.0.0.1:{port}/send", None, n, seconds, procs)
        finally:
            bare.terminate()
            bare.join(5)
        row = {"viewers": n, "relay": r, "bare": b, "cost_ratio": r["cpu_us_per_delivery"] / max(b["cpu_us_per_delivery"], 1e-9)}
        out["runs"].append(row)
        print(f"{n:5d} viewers  relay: {r['deliveries_per_s']:8.0f} deliveries/s ({r['deliveries']}/{r['expected']}), "
              f"p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms, {r['cpu_us_per_delivery']:.1f} us CPU/delivery | "
              f"bare: {b['deliveries_per_s']:8.0f}/s, p50 {b['p50_ms']:.1f}, p99 {b['p99_ms']:.1f} ms, "
              f"{b['cpu_us_per_delivery']:.1f} us | cost x{row['cost_ratio']:.2f}", flush=True)
    if shutil.which("redis-server"):
        out["redis"] = _with_redis(50 if quick else 100, seconds, procs)
    return out


def _with_redis(n: int, seconds: float, procs: int) -> dict:
    from shiwa.live.client import with_token
    from shiwa.live.tokens import create_room

    rport = _free_port()
    redis = subprocess.Popen(["redis-server", "--port", str(rport), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_port(rport)
    url = f"redis://127.0.0.1:{rport}/0"
    pa, pb = _free_port(), _free_port()
    a, b = _relay(pa, url), _relay(pb, url)
    try:
        room = create_room(SECRET.encode(), ttl_s=3600, base_url=f"http://127.0.0.1:{pa}")
        viewer = with_token(room["sender_url"].replace(str(pa), str(pb)), room["viewer_token"])
        via = _run(b.pid, viewer, room["sender_url"], room["sender_token"], n, seconds, procs)
        local = _run(a.pid, with_token(room["sender_url"], room["viewer_token"]), room["sender_url"], room["sender_token"], n, seconds, procs)
    finally:
        for p in (a, b, redis):
            p.kill()
            p.wait()
    added = via["p99_ms"] - local["p99_ms"]
    print(f"redis, {n} viewers on the second relay: p50 {via['p50_ms']:.1f} ms, p99 {via['p99_ms']:.1f} ms "
          f"(same relay: p99 {local['p99_ms']:.1f} ms; added p99 {added:.1f} ms)", flush=True)
    return {"viewers": n, "via_redis": via, "same_relay": local, "added_p99_ms": added}


if __name__ == "__main__":
    import json

    print(json.dumps(main(quick="--quick" in sys.argv), indent=1, default=float))
