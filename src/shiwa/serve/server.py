"""``shiwa serve``: the real-time web viewer and the live link, as an ASGI app (starlette on
uvicorn, WebSockets through uvicorn's ``websockets`` implementation).

Serves the built viewer (``shiwa/serve/static``, built from ``web/`` by ``make web`` and
shipped inside the package, so no Node is needed at run time), the rig as a glTF binary at
``/rig.glb``, the demo timeline at ``/timeline/demo.json`` and the live link at
``/live/ROOM`` (``shiwa.live``; routes in ``shiwa.serve.app``). The rig is exported once at
start-up and cached on disk (keyed by the package's sources and the input files), so a second
start is quick.

Binds to loopback (127.0.0.1) unless ``--host`` says otherwise; bound elsewhere it warns that
the link is plain text (put it behind a TLS reverse proxy, docs/live.md).
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import socket
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from ..errors import ShiwaError

__all__ = ["ViewerContent", "STATIC_DIR", "DEFAULT_QUALITY", "LiveServer", "make_server", "build_content", "cli_serve"]

STATIC_DIR = Path(__file__).resolve().parent / "static"
DEFAULT_QUALITY = "medium"
"""The built-in head's quality for the viewer: light enough for software WebGL (SwiftShader)."""


@dataclass(frozen=True)
class ViewerContent:
    """What the server hands out: the rig (glb bytes), the demo timeline (JSON bytes), an info
    record, and the folder of the built viewer."""

    glb: bytes
    timeline: bytes
    info: dict
    static_dir: Path = STATIC_DIR


class LiveServer:
    """A bound (not yet serving) uvicorn server for the app: ``serve_forever()`` runs it in
    the calling thread, ``shutdown()`` (from another thread) stops it, ``server_close()``
    releases the socket. ``server_address`` is ``(host, port)``."""

    def __init__(self, app, sock: socket.socket, *, quiet: bool, max_message: int):
        import uvicorn

        from .app import http_protocol_class, relay_protocol_class

        self._sock = sock
        self.server_address = sock.getsockname()[:2]
        config = uvicorn.Config(
            app, ws=relay_protocol_class(), ws_max_size=max_message, ws_ping_interval=10.0, ws_ping_timeout=10.0,
            log_level="warning" if quiet else "info", access_log=not quiet, lifespan="on", http=http_protocol_class(),
            timeout_graceful_shutdown=2, server_header=False, timeout_keep_alive=5,
        )
        self._server = uvicorn.Server(config)
        self._done = threading.Event()
        self._done.set()

    def serve_forever(self) -> None:
        self._done.clear()
        try:
            asyncio.run(self._server.serve(sockets=[self._sock]))
        finally:
            self._done.set()

    def shutdown(self, timeout: float = 10.0) -> None:
        self._server.should_exit = True
        self._done.wait(timeout)

    def server_close(self) -> None:
        self._sock.close()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        raise ShiwaError(f"expected to listen on {host}:{port}, but the system refused: {exc.strerror or exc}") from None
    sock.set_inheritable(True)
    return sock


def make_server(content: ViewerContent, *, host: str = "127.0.0.1", port: int = 8765, quiet: bool = False, relay=None,
                allow_hosts=()) -> LiveServer:
    """A ready, bound (not yet serving) server for ``content`` and the live ``relay`` (a
    ``shiwa.live.relay.Relay``; None: a relay with the secret of ``shiwa.live.tokens.load_secret``
    is made). Port 0 picks a free port."""
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise ShiwaError(f"expected a port number in [0, 65535], got {port!r}")
    sock = _bind(host, port)
    if relay is None:
        from ..live.relay import Relay
        from ..live.tokens import load_secret

        relay = Relay(load_secret())
    from .app import make_app

    from .app import LOOPBACK_HOSTS

    # the names it answers to: loopback's, the address it was bound to, and those it is told
    allowed = set(LOOPBACK_HOSTS) | {str(host).strip("[]").lower()} | {str(h).lower() for h in allow_hosts}
    allowed.discard("0.0.0.0")
    allowed.discard("::")
    return LiveServer(make_app(content, relay, allowed_hosts=tuple(sorted(allowed))), sock, quiet=quiet,
                      max_message=relay.limits.max_message)


# -- the rig, exported once and cached ----------------------------------------------------------
def _source_digest() -> str:
    """A digest of the package's Python sources: a cached export is stale when they change."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for p in sorted(package.rglob("*.py")):
        h.update(str(p.relative_to(package)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _cache_dir() -> Path:
    base = os.environ.get("SHIWA_CACHE") or os.path.join(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "shiwa")
    return Path(base) / "serve"


def _file_digest(path: str | None) -> str:
    if path is None:
        return "-"
    p = Path(path)
    if not p.is_file():
        raise ShiwaError(f"expected a readable file, got {path!r} (not found)")
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _check_rig_args(mesh: str | None, landmarks: str | None) -> None:
    if mesh is None and landmarks is not None:
        raise ShiwaError("expected --mesh with --landmarks, got --landmarks without --mesh (the landmarks of which mesh?)")


def _build_rig(mesh: str | None, landmarks: str | None, quality: str):
    """The built-in head's rig at ``quality``, or one built from a mesh (and its landmarks, else
    found by face tracking)."""
    from ..render.cli import load_rig

    return load_rig(mesh, landmarks, quality, progress=True)


def _rig_glb(mesh: str | None, landmarks: str | None, quality: str, *, demo: bool = True) -> bytes:
    """The rig's .glb, from the cache when the sources and inputs are unchanged. With ``demo``
    the demo sequence is baked in as the clip "performance", so the file also plays in any
    glTF player (the viewer evaluates the rig itself)."""
    key = hashlib.sha256(
        "|".join([_source_digest(), _file_digest(mesh), _file_digest(landmarks), quality, str(demo)]).encode()
    ).hexdigest()[:24]
    cached = _cache_dir() / f"rig-{key}.glb"
    if cached.is_file():
        return cached.read_bytes()
    rig = _build_rig(mesh, landmarks, quality)
    animation = None
    if demo:
        from ..anim.timeline import demo_timeline

        animation = demo_timeline()
    from ..export.gltf import export_gltf

    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        export_gltf(rig, cached, animation=animation)
        return cached.read_bytes()
    except OSError:  # no writable cache: export into a temporary folder, uncached
        import tempfile

        with tempfile.TemporaryDirectory(prefix="shiwa-serve-") as tmp:
            path = export_gltf(rig, Path(tmp) / "rig.glb", animation=animation)
            return Path(path).read_bytes()


def _timeline_json() -> bytes:
    """The demo sequence as shiwa timeline JSON (docs/formats.md)."""
    from ..anim.timeline import demo_timeline

    return json.dumps(demo_timeline().to_dict()).encode("utf-8")


def build_content(mesh: str | None = None, landmarks: str | None = None, *, quality: str = DEFAULT_QUALITY) -> ViewerContent:
    """Export the rig (cached) and the demo timeline for serving."""
    _check_rig_args(mesh, landmarks)
    glb = _rig_glb(mesh, landmarks, quality)
    info = {"mesh": mesh or "builtin", "quality": quality, "glbBytes": len(glb)}
    return ViewerContent(glb=glb, timeline=_timeline_json(), info=info)


def _relay_from_args(args):
    from ..live.relay import Relay
    from ..live.tokens import load_secret

    fanout = recorder = None
    if getattr(args, "redis", None):
        from ..live.fanout import RedisFanout

        fanout = RedisFanout(args.redis)
    if getattr(args, "record", None):
        from ..live.record import Recorder

        recorder = Recorder(args.record)
    return Relay(load_secret(), fanout=fanout, recorder=recorder)


def _is_loopback(host: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def cli_serve(args) -> int:
    relay = _relay_from_args(args)
    if getattr(args, "no_rig", False):
        content = ViewerContent(glb=b"", timeline=_timeline_json(), info={"mesh": None})
    else:
        print("shiwa serve: preparing the rig ...", file=sys.stderr, flush=True)
        content = build_content(args.mesh, args.landmarks, quality=getattr(args, "quality", None) or DEFAULT_QUALITY)
    server = make_server(content, host=args.host, port=args.port, relay=relay, quiet=getattr(args, "quiet", False),
                         allow_hosts=getattr(args, "allow_host", None) or ())
    host, port = server.server_address[:2]
    if not (STATIC_DIR / "index.html").is_file():
        print("shiwa serve: note: the viewer is not built (run `make web`); serving the rig only", file=sys.stderr)
    if not _is_loopback(host):
        print(f"shiwa serve: warning: listening on {host} without TLS: tokens and frames travel in plain text; "
              "put the server behind a TLS reverse proxy (docs/live.md)", file=sys.stderr)
    shown = f"[{host}]" if ":" in str(host) else host
    extra = f" (relaying rooms through {args.redis})" if getattr(args, "redis", None) else ""
    print(f"shiwa serve: serving the viewer at http://{shown}:{port}/ and the live link at ws://{shown}:{port}/live/ROOM{extra} (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
