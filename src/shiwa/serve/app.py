"""The ASGI app behind ``shiwa serve`` (starlette): the viewer, the rig and the live link.

Routes::

    /                     the viewer (index.html)
    /assets/...           its scripts and styles (and any other file of the built viewer)
    /rig.glb              the rig (model/gltf-binary)
    /timeline/demo.json   the demo sequence, shiwa timeline JSON
    /api/info.json        what is served
    /live/ROOM            WebSocket, ``?token=T``: a sender token sends, a viewer token watches
                          (docs/live.md, docs/live-protocol.md)
    /live/stats           JSON, ``?room=ROOM&token=T`` (either of the room's tokens): the room's
                          stream (fps, drops, latency) and viewers

``RelayWebSocketProtocol`` is uvicorn's ``websockets`` (sans-I/O) implementation with one
change: a connection whose application has finished but whose peer has stopped reading is
aborted after a grace period instead of holding its socket and buffers forever.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

__all__ = ["make_app", "relay_protocol_class", "HTTP_MIME", "SEND_BUFFER"]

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
    if "\x00" in path:
        return None
    root = root.resolve()
    candidate = (root / path.lstrip("/")).resolve()
    if root != candidate and root not in candidate.parents:
        return None
    return candidate if candidate.is_file() else None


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


def make_app(content, relay):
    """The starlette app serving ``content`` (a ``ViewerContent``) and ``relay`` (a
    ``shiwa.live.relay.Relay``, or None for no live link)."""
    from contextlib import asynccontextmanager

    from starlette.applications import Starlette
    from starlette.responses import Response
    from starlette.routing import Route, WebSocketRoute

    def respond(body: bytes, ctype: str, status: int = 200, cache: str = "no-cache") -> Response:
        return Response(body, status_code=status, media_type=None,
                        headers={"Content-Type": ctype, "Cache-Control": cache, "X-Content-Type-Options": "nosniff"})

    async def rig(request):
        return respond(content.glb, HTTP_MIME[".glb"])

    async def timeline(request):
        return respond(content.timeline, HTTP_MIME[".json"])

    async def info(request):
        return respond(json.dumps(content.info).encode(), HTTP_MIME[".json"])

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
    if relay is None:
        return app
    live_endpoint = Live()

    async def asgi(scope, receive, send):
        """``/live/ROOM`` WebSockets go straight to the relay (no middleware around the hot
        path of the fan-out); everything else through starlette."""
        path = scope.get("path", "")
        if scope["type"] == "websocket" and path.startswith("/live/") and path.count("/") == 2:
            scope["path_params"] = {"room": path[6:]}
            return await live_endpoint(scope, receive, send)
        return await app(scope, receive, send)

    return asgi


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
