"""Loopback servers and clients for the live-link tests: a relay in a thread, a relay process,
a Redis server, a viewer that records what it gets, and a viewer that never reads."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from shiwa.live.protocol import FrameMessage, Schema, decode
from shiwa.live.relay import Relay
from shiwa.live.tokens import create_room
from shiwa.serve import server as srv

REPO = Path(__file__).resolve().parents[1]
SECRET = b"test-secret-" + b"x" * 24


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def relay_thread(**relay_options):
    """A relay (and the viewer's routes) serving in a thread; yields (base http URL, relay)."""
    relay = Relay(SECRET, **relay_options)
    content = srv.ViewerContent(glb=b"glTF", timeline=b"{}", info={})
    server = srv.make_server(content, port=0, quiet=True, relay=relay)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{server.server_address[1]}"
    try:
        yield base, relay
    finally:
        server.shutdown()
        server.server_close()
        thread.join(10)


def room(base: str, **kw) -> dict:
    return create_room(SECRET, ttl_s=600, base_url=base, **kw)


class Recorder:
    """A viewer's log: (stream, seq) of every frame, schemas, arrival times."""

    def __init__(self):
        self.frames: list[tuple[int, int]] = []
        self.arrivals: list[float] = []
        self.schemas: list[Schema] = []
        self.last: FrameMessage | None = None

    def __call__(self, data: bytes) -> None:
        m = decode(data)
        if isinstance(m, Schema):
            self.schemas.append(m)
        elif isinstance(m, FrameMessage):
            self.frames.append((m.stream, m.seq))
            self.arrivals.append(time.monotonic())
            self.last = m

    def in_order(self) -> bool:
        return all(a < b for a, b in zip(self.frames, self.frames[1:]))


def stalled_viewer(url: str) -> socket.socket:
    """A WebSocket viewer that completes the handshake and then never reads (small buffer)."""
    from urllib.parse import urlsplit

    u = urlsplit(url)
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect((u.hostname, u.port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET {u.path}?{u.query} HTTP/1.1\r\nHost: {u.netloc}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        if not chunk:
            raise ConnectionError("closed during the handshake")
        head += chunk
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def redis_available() -> str | None:
    return shutil.which("redis-server")


class RedisServer:
    """A throwaway redis-server on a loopback port (no persistence)."""

    def __init__(self, port: int | None = None):
        self.port = port or free_port()
        self.proc = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> "RedisServer":
        self.proc = subprocess.Popen(
            [redis_available(), "--port", str(self.port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        wait_port(self.port)
        return self

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(10)
            self.proc = None


class RelayProcess:
    """``shiwa serve --no-rig`` in its own process (so it can be killed)."""

    def __init__(self, port: int | None = None, *, redis: str | None = None, record: str | None = None):
        self.port = port or free_port()
        self.redis, self.record = redis, record
        self.proc = None

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> "RelayProcess":
        cmd = [sys.executable, "-m", "shiwa.cli", "serve", "--no-rig", "--quiet", "--port", str(self.port)]
        if self.redis:
            cmd += ["--redis", self.redis]
        if self.record:
            cmd += ["--record", self.record]
        env = dict(os.environ, SHIWA_SECRET=SECRET.decode(), PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        wait_serving(self.base, proc=self.proc)
        return self

    def stop(self, *, kill: bool = True) -> None:
        if self.proc is not None:
            (self.proc.kill if kill else self.proc.terminate)()
            self.proc.wait(10)
            self.proc = None


def wait_port(port: int, *, timeout: float = 30.0, proc=None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited: {proc.stderr.read().decode() if proc.stderr else ''}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listening on port {port} after {timeout} s")


def wait_serving(base: str, *, timeout: float = 30.0, proc=None) -> None:
    """Until the server answers HTTP (its port opens before its app is ready)."""
    import urllib.request

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited: {proc.stderr.read().decode() if proc.stderr else ''}")
        try:
            with urllib.request.urlopen(base + "/api/info.json", timeout=1) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.02)
    raise TimeoutError(f"{base} did not answer after {timeout} s")


async def until(predicate, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        await asyncio.sleep(step)
    return predicate()
