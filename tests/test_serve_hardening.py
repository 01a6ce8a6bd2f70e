"""The server defends itself, through real sockets on 127.0.0.1: only its own host names (a
DNS-rebinding page is refused), no version banner, long URLs answered 414, idle and dribbling
clients cut off after a header deadline, a client hanging up mid-response costs nothing."""

import base64
import os
import socket
import subprocess
import sys
import threading
import time

import pytest

from shiwa.serve import app as serve_app
from shiwa.serve import server as srv


SECRET = "hardening-test-secret-0123456789abcdef"


@pytest.fixture()
def served(monkeypatch):
    monkeypatch.setattr(serve_app, "HEADER_TIMEOUT", 1.0)
    monkeypatch.setenv("SHIWA_SECRET", SECRET)
    content = srv.ViewerContent(glb=b"glTF" + b"\0" * 4_000_000, timeline=b"{}", info={})
    server = srv.make_server(content, port=0, quiet=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def exchange(port, raw: bytes, *, wait: float = 5.0) -> bytes:
    s = socket.create_connection(("127.0.0.1", port), timeout=wait)
    s.sendall(raw)
    data = b""
    try:
        while chunk := s.recv(65536):
            data += chunk
    except socket.timeout:
        pass
    s.close()
    return data


def get(path: str, host: str = "127.0.0.1") -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n".encode()


def test_own_names_are_served_and_others_refused(served):
    assert exchange(served, get("/timeline/demo.json")).startswith(b"HTTP/1.1 200")
    assert exchange(served, get("/timeline/demo.json", f"localhost:{served}")).startswith(b"HTTP/1.1 200")
    reply = exchange(served, get("/rig.glb", "attacker.example"))
    assert reply.startswith(b"HTTP/1.1 421") and b"glTF" not in reply
    assert exchange(served, b"GET /rig.glb HTTP/1.1\r\nConnection: close\r\n\r\n").startswith(b"HTTP/1.1 4")


def test_a_websocket_from_another_name_is_refused_with_a_valid_token(served):
    from shiwa.live.tokens import load_secret, make_token, new_room_id

    room = new_room_id()
    token = make_token(load_secret(), room, "viewer", expires=int(time.time()) + 600)

    def upgrade(host):
        key = base64.b64encode(os.urandom(16)).decode()
        raw = (f"GET /live/{room}?token={token} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()
        return exchange(served, raw, wait=1.5)

    assert upgrade("127.0.0.1").startswith(b"HTTP/1.1 101")  # the token is good
    assert upgrade("attacker.example").startswith(b"HTTP/1.1 403")
    # an accepted WebSocket outlives the header deadline (1 s here)
    key = base64.b64encode(os.urandom(16)).decode()
    s = socket.create_connection(("127.0.0.1", served), timeout=5)
    s.sendall((f"GET /live/{room}?token={token} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    assert s.recv(12) == b"HTTP/1.1 101"
    time.sleep(2.5)
    s.settimeout(0.3)
    try:
        still_open = s.recv(4096) != b""
    except socket.timeout:
        still_open = True
    s.close()
    assert still_open


def test_no_server_banner_and_long_paths_get_414(served):
    reply = exchange(served, get("/timeline/demo.json"))
    head = reply.split(b"\r\n\r\n", 1)[0].lower()
    assert b"\r\nserver:" not in head and b"python" not in head
    for n in (3000, 20_000, 70_000):
        assert exchange(served, get("/" + "a" * n)).startswith(b"HTTP/1.1 414"), n


def test_idle_and_dribbling_clients_are_cut_off_at_the_header_deadline(served):
    start = time.monotonic()
    s = socket.create_connection(("127.0.0.1", served), timeout=10)
    assert s.recv(10) == b""  # closed by the server, nothing sent
    assert time.monotonic() - start < 4.0
    s.close()
    s = socket.create_connection(("127.0.0.1", served), timeout=10)
    s.sendall(b"GET / HTTP/1.1\r\n")
    start, closed = time.monotonic(), False
    while time.monotonic() - start < 6.0:
        try:
            s.sendall(b"X-Slow: 1\r\n")
        except OSError:
            closed = True
            break
        s.settimeout(0.2)
        try:
            if s.recv(10) == b"":
                closed = True
                break
        except socket.timeout:
            pass
    s.close()
    assert closed and time.monotonic() - start < 4.0
    # a WebSocket lives past the deadline: the deadline is the headers', not the connection's
    assert exchange(served, get("/timeline/demo.json")).startswith(b"HTTP/1.1 200")


def test_many_idle_sockets_do_not_stop_the_server(served):
    idle = [socket.create_connection(("127.0.0.1", served)) for _ in range(200)]
    try:
        assert exchange(served, get("/timeline/demo.json")).startswith(b"HTTP/1.1 200")
    finally:
        for s in idle:
            s.close()


def test_a_client_hanging_up_mid_response_logs_no_traceback(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "shiwa.cli", "serve", "--no-rig", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        port = int(line.split("http://127.0.0.1:")[1].split("/")[0])
        for _ in range(20):
            s = socket.create_connection(("127.0.0.1", port))
            s.sendall(get("/assets/../index.html"))
            s.close()  # before reading anything
        assert exchange(port, get("/timeline/demo.json")).startswith(b"HTTP/1.1 200")
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    assert "Traceback" not in err and "BrokenPipe" not in err, err[-2000:]
