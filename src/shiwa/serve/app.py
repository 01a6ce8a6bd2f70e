"""The ASGI app behind ``shiwa serve`` (starlette): the viewer, the rig and the live link.

Routes::

    /                     the viewer (index.html)
    /assets/...           its scripts and styles (and any other file of the built viewer)
    /rig.glb              the rig (model/gltf-binary)
    /timeline/demo.json   the demo sequence, shiwa timeline JSON
    /api/info.json        what is served
    /track/NAME.tflite    the "send my face" page's face models (the built viewer's copies,
                          else the installed track extra's; 404 saying what to install)
    /track/basis.json     the expression solver's basis (``SolverBasis.to_dict``: what each
                          control does to the tracked points), built at first request
    /live/ROOM            WebSocket, ``?token=T``: a sender token sends, a viewer token watches
                          (docs/live.md, docs/live-protocol.md)
    /live/stats           JSON, ``?room=ROOM&token=T`` (either of the room's tokens): the room's
                          stream (fps, drops, latency) and viewers

``RelayWebSocketProtocol`` is uvicorn's ``websockets`` (sans-I/O) implementation with one
change: a connection whose application has finished but whose peer has stopped reading is
aborted after a grace period instead of holding its socket and buffers forever.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
from pathlib import Path

__all__ = ["make_app", "guard_hosts", "host_name", "relay_protocol_class", "http_protocol_class", "HTTP_MIME", "SEND_BUFFER", "LOOPBACK_HOSTS"]

SEND_BUFFER = 64 * 1024
"""Bytes: a connection's kernel send buffer and its write buffer above it (so a viewer that
stops reading holds at most about 200 KiB of the relay's memory before it is closed)."""

HTTP_MIME = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".map": "application/json",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
    ".wasm": "application/wasm",
    ".csv": "text/csv; charset=utf-8",
    ".tflite": "application/octet-stream",
}

NOT_BUILT = b"""<!doctype html><meta charset="utf-8"><title>shiwa viewer not built</title>
<p>The web viewer has not been built into this installation of shiwa.
Build it from a source checkout with <code>make web</code> (needs Node and npm), then restart
<code>shiwa serve</code>. The rig itself is available at <a href="rig.glb">rig.glb</a>.</p>
"""


def _content_type(name: str) -> str:
    import mimetypes

    ext = os.path.splitext(name)[1].lower()
    return HTTP_MIME.get(ext) or mimetypes.guess_type(name)[0] or "application/octet-stream"


def static_file(root: Path, path: str) -> Path | None:
    """The file under ``root`` for a URL path, or None (missing, a folder, or outside root)."""
    if "\x00" in path or len(path) > MAX_PATH:
        return None
    try:
        root = root.resolve()
        candidate = (root / path.lstrip("/")).resolve()
        if root != candidate and root not in candidate.parents:
            return None
        return candidate if candidate.is_file() else None
    except OSError:  # a name the file system cannot hold: no such file
        return None


class LiveSocket:
    """The relay's view of one ASGI WebSocket: ``accept``, ``receive`` (ASGI messages),
    ``send_bytes`` (the server's own send coroutine, so the relay can complete it without a
    task switch when the connection can take the bytes) and ``close``."""

    __slots__ = ("_receive", "_send")

    def __init__(self, receive, send):
        self._receive, self._send = receive, send

    async def accept(self) -> None:
        message = await self._receive()
        if message["type"] != "websocket.connect":
            raise RuntimeError(f"expected websocket.connect, got {message['type']}")
        await self._send({"type": "websocket.accept"})

    def receive(self):
        return self._receive()

    def send_bytes(self, data: bytes):
        return self._send({"type": "websocket.send", "bytes": data})

    async def close(self, code: int = 1000, reason: str = "") -> None:
        await self._send({"type": "websocket.close", "code": code, "reason": reason})


LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")
"""The host names a loopback server answers to (anything else may be DNS rebinding)."""


def host_name(header: bytes | None) -> str | None:
    """The name in a Host header (``name``, ``name:port``, ``[v6]:port``), lower-case."""
    if not header:
        return None
    text = header.decode("latin-1").strip().lower()
    if text.startswith("["):
        end = text.find("]")
        return text[1:end] if end > 0 else None
    return text.rsplit(":", 1)[0] if text.count(":") == 1 else text


def guard_hosts(app, allowed):
    """``app`` answering only requests whose Host header names one of ``allowed``: a page on
    another site that rebinds its DNS name to 127.0.0.1 sends its own name as the Host, and
    is refused (HTTP 421, a WebSocket closed before it is accepted) instead of reading the rig
    (a user's face scan) or joining a room."""
    names = frozenset(h.lower().strip("[]") for h in allowed)

    async def guarded(scope, receive, send):
        if scope["type"] == "http" and len(scope.get("path", "")) > MAX_PATH:
            body = f"URI too long: at most {MAX_PATH} characters of path\n".encode()
            await send({"type": "http.response.start", "status": 414,
                        "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                                    (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
            return
        if scope["type"] in ("http", "websocket"):
            host = host_name(dict(scope.get("headers") or ()).get(b"host"))
            if host not in names:
                if scope["type"] == "websocket":
                    await receive()  # websocket.connect
                    await send({"type": "websocket.close", "code": 4403})
                    return
                body = (f"misdirected request: this server answers to {', '.join(sorted(names))}, "
                        f"not {host!r} (shiwa serve --allow-host NAME adds a name)\n").encode()
                await send({"type": "http.response.start", "status": 421,
                            "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                                        (b"content-length", str(len(body)).encode())]})
                await send({"type": "http.response.body", "body": body})
                return
        await app(scope, receive, send)

    return guarded


def make_app(content, relay, *, allowed_hosts=LOOPBACK_HOSTS):
    """The starlette app serving ``content`` (a ``ViewerContent``) and ``relay`` (a
    ``shiwa.live.relay.Relay``, or None for no live link), answering only the host names of
    ``allowed_hosts`` (``guard_hosts``; None: any)."""
    from contextlib import asynccontextmanager

    from starlette.applications import Starlette
    from starlette.responses import Response
    from starlette.routing import Route, WebSocketRoute

    from ..track.web_models import WEB_MODELS

    def respond(body: bytes, ctype: str, status: int = 200, cache: str = "no-cache") -> Response:
        return Response(body, status_code=status, media_type=None,
                        headers={"Content-Type": ctype, "Cache-Control": cache, "X-Content-Type-Options": "nosniff"})

    async def rig(request):
        return respond(content.glb, HTTP_MIME[".glb"])

    async def timeline(request):
        return respond(content.timeline, HTTP_MIME[".json"])

    async def info(request):
        return respond(json.dumps(content.info).encode(), HTTP_MIME[".json"])

    async def face_model(request):
        from ..track.tracker import TrackerUnavailable
        from ..track.web_models import model_bytes

        name = request.url.path.rsplit("/", 1)[-1]
        built = static_file(content.static_dir, f"track/{name}")
        if built is not None:
            return respond(built.read_bytes(), HTTP_MIME[".tflite"])
        try:
            # off the event loop: the iris model's metadata is written on its first request
            return respond(await asyncio.to_thread(model_bytes, name), HTTP_MIME[".tflite"])
        except TrackerUnavailable as exc:
            body = f"the face model {name} is not installed: {exc}; then rebuild the viewer (make web) or restart shiwa serve\n"
            return respond(body.encode(), "text/plain; charset=utf-8", 404)

    basis_json: list[bytes] = []

    async def basis(request):
        if not basis_json:
            def build() -> bytes:
                from ..track.solver import default_basis

                return json.dumps(default_basis().to_dict(), separators=(",", ":")).encode()

            data = await asyncio.to_thread(build)  # rigging the canonical face: seconds, once
            if not basis_json:
                basis_json.append(data)
        return respond(basis_json[0], HTTP_MIME[".json"])

    async def files(request):
        path = request.url.path
        if path in ("/", "/index.html"):
            index = content.static_dir / "index.html"
            if not index.is_file():
                return respond(NOT_BUILT, HTTP_MIME[".html"], 503)
            return respond(index.read_bytes(), HTTP_MIME[".html"])
        file = static_file(content.static_dir, path)
        if file is None:
            return respond(f"not found: {path}\n".encode(), "text/plain; charset=utf-8", 404)
        cache = "max-age=31536000, immutable" if path.startswith("/assets/") else "no-cache"
        return respond(file.read_bytes(), _content_type(file.name), cache=cache)

    async def stats(request):
        from ..live.tokens import Refusal, verify_token

        room = request.query_params.get("room", "")
        try:
            verify_token(relay.secret, room, request.query_params.get("token"), role="viewer")
        except Refusal as r:
            relay.refused[r.reason] += 1
            return respond(json.dumps({"error": r.reason}).encode(), HTTP_MIME[".json"], 401 if r.code == 4401 else 403)
        return respond(json.dumps(relay.stats(room)).encode(), HTTP_MIME[".json"])

    class Live:  # a raw ASGI endpoint (starlette hands a class instance the ASGI messages)
        async def __call__(self, scope, receive, send):
            from urllib.parse import parse_qs

            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            token = query.get("token", [None])[0]
            await relay.handle(LiveSocket(receive, send), scope["path_params"]["room"], token)

    routes = [
        Route("/rig.glb", rig, methods=["GET"]),
        Route("/timeline/demo.json", timeline, methods=["GET"]),
        Route("/api/info.json", info, methods=["GET"]),
        *(Route(f"/track/{name}", face_model, methods=["GET"]) for name in WEB_MODELS),
        Route("/track/basis.json", basis, methods=["GET"]),
    ]
    if relay is not None:
        routes += [Route("/live/stats", stats, methods=["GET"]), WebSocketRoute("/live/{room}", Live())]
    routes.append(Route("/{path:path}", files, methods=["GET"]))

    @asynccontextmanager
    async def lifespan(app):
        if relay is not None:
            await relay.start()
        try:
            yield
        finally:
            if relay is not None:
                await relay.stop()

    app = Starlette(routes=routes, lifespan=lifespan)
    guard = (lambda a: a) if allowed_hosts is None else (lambda a: guard_hosts(a, allowed_hosts))
    if relay is None:
        return guard(app)
    live_endpoint = Live()

    async def asgi(scope, receive, send):
        """``/live/ROOM`` WebSockets go straight to the relay (no middleware around the hot
        path of the fan-out); everything else through starlette."""
        path = scope.get("path", "")
        if scope["type"] == "websocket" and path.startswith("/live/") and path.count("/") == 2:
            scope["path_params"] = {"room": path[6:]}
            return await live_endpoint(scope, receive, send)
        return await app(scope, receive, send)

    return guard(asgi)


HEADER_TIMEOUT = 10.0
"""Seconds a connection may take to send a request's headers (from connecting, or from the end
of the previous response): an idle socket or a client dribbling its headers a byte at a time is
closed instead of holding a connection open for ever."""

MAX_PATH = 2048
"""The longest URL path served (a longer one is answered 414 at once)."""


def http_protocol_class():
    """uvicorn's h11 protocol with a deadline for each request's headers (``HEADER_TIMEOUT``),
    which uvicorn itself has not: its keep-alive timer only runs after a response."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class GuardedH11Protocol(H11Protocol):
        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            self._deadline = None
            self._arm()

        def _arm(self) -> None:
            self._awaiting = self.cycle
            self._deadline = self.loop.call_later(HEADER_TIMEOUT, self._expire)

        def _expire(self) -> None:
            self._deadline = None
            transport = self.transport
            # still no new request, and the socket is still ours (not handed to a WebSocket)
            if self.cycle is self._awaiting and not transport.is_closing() and transport.get_protocol() is self:
                transport.close()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self._deadline is not None and (self.cycle is not self._awaiting or self.transport.get_protocol() is not self):
                self._deadline.cancel()
                self._deadline = None

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if self._deadline is None and not self.transport.is_closing():
                self._arm()

        def connection_lost(self, exc) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
                self._deadline = None
            super().connection_lost(exc)

    return GuardedH11Protocol


def relay_protocol_class():
    """uvicorn's sans-I/O ``websockets`` protocol with fixed send buffers (``SEND_BUFFER``),
    aborting connections whose peer stopped reading once the app is done with them (2 s grace
    for the closing handshake)."""
    from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

    import socket

    class RelayWebSocketProtocol(WebSocketsSansIOProtocol):
        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            sock = transport.get_extra_info("socket")
            if sock is not None:  # a fixed kernel buffer: what a stalled peer can hold is bounded
                with contextlib.suppress(OSError):
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
            transport.set_write_buffer_limits(high=SEND_BUFFER)

        async def run_asgi(self) -> None:
            await super().run_asgi()
            self.loop.call_later(2.0, self._abort_if_stuck)

        def _abort_if_stuck(self) -> None:
            if not self.disconnected and self.transport is not None:
                self.transport.abort()

    return RelayWebSocketProtocol
