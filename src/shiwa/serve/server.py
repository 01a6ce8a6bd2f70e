"""``shiwa serve``: the real-time web viewer over HTTP.

Serves the built viewer (``shiwa/serve/static``, built from ``web/`` by ``make web`` and
shipped inside the package, so no Node is needed at run time), the rig as a glTF binary at
``/rig.glb`` and the demo timeline at ``/timeline/demo.json``. The rig is exported once at
start-up and cached on disk (keyed by the package's sources and the input files), so a second
start is quick.

Routes::

    /                     the viewer (index.html)
    /assets/...           its scripts and styles
    /rig.glb              the rig (model/gltf-binary), as ``shiwa.export.gltf.export_gltf`` writes it,
                          with the demo sequence baked in (``shiwa export --timeline``)
    /timeline/demo.json   the demo sequence (``shiwa.anim.timeline.demo_timeline``), shiwa timeline JSON
    /api/info.json        what is served (mesh, vertex count, quality)

Binds to loopback (127.0.0.1) unless ``--host`` says otherwise.
"""

from __future__ import annotations

import hashlib
import json
import mimetypes
import os
import sys
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from ..errors import ShiwaError

__all__ = ["ViewerContent", "STATIC_DIR", "DEFAULT_QUALITY", "make_server", "build_content", "cli_serve"]

STATIC_DIR = Path(__file__).resolve().parent / "static"
DEFAULT_QUALITY = "medium"
"""The built-in head's quality for the viewer: light enough for software WebGL (SwiftShader)."""

MIME_TYPES = {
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

_NOT_BUILT = b"""<!doctype html><meta charset="utf-8"><title>shiwa viewer not built</title>
<p>The web viewer has not been built into this installation of shiwa.
Build it from a source checkout with <code>make web</code> (needs Node and npm), then restart
<code>shiwa serve</code>. The rig itself is available at <a href="rig.glb">rig.glb</a>.</p>
"""


@dataclass(frozen=True)
class ViewerContent:
    """What the server hands out: the rig (glb bytes), the demo timeline (JSON bytes), an info
    record, and the folder of the built viewer."""

    glb: bytes
    timeline: bytes
    info: dict
    static_dir: Path = STATIC_DIR


def _content_type(path: str) -> str:
    ext = os.path.splitext(path)[1].lower()
    return MIME_TYPES.get(ext) or mimetypes.guess_type(path)[0] or "application/octet-stream"


class _Handler(BaseHTTPRequestHandler):
    server_version = "shiwa-serve"
    content: ViewerContent  # set on the subclass made by make_server
    quiet: bool = False

    def log_message(self, format, *args):  # noqa: A002 - the base class's signature
        if not self.quiet:
            super().log_message(format, *args)

    def do_HEAD(self):
        self._respond(head=True)

    def do_GET(self):
        self._respond(head=False)

    def _send(self, status: int, body: bytes, ctype: str, *, head: bool, cache: str = "no-cache") -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _respond(self, *, head: bool) -> None:
        path = unquote(urlsplit(self.path).path)
        c = self.content
        if path == "/rig.glb":
            return self._send(200, c.glb, MIME_TYPES[".glb"], head=head)
        if path == "/timeline/demo.json":
            return self._send(200, c.timeline, MIME_TYPES[".json"], head=head)
        if path == "/api/info.json":
            return self._send(200, json.dumps(c.info).encode(), MIME_TYPES[".json"], head=head)
        if path in ("/", "/index.html"):
            index = c.static_dir / "index.html"
            if not index.is_file():
                return self._send(503, _NOT_BUILT, MIME_TYPES[".html"], head=head)
            return self._send(200, index.read_bytes(), MIME_TYPES[".html"], head=head)
        file = _static_file(c.static_dir, path)
        if file is None:
            body = f"not found: {path}\n".encode()
            return self._send(HTTPStatus.NOT_FOUND, body, "text/plain; charset=utf-8", head=head)
        # Built assets carry a content hash in their names; they can be cached for long.
        cache = "max-age=31536000, immutable" if path.startswith("/assets/") else "no-cache"
        return self._send(200, file.read_bytes(), _content_type(file.name), head=head, cache=cache)


def _static_file(root: Path, path: str) -> Path | None:
    """The file under ``root`` for a URL path, or None (missing, a folder, or outside root)."""
    if "\x00" in path:
        return None
    root = root.resolve()
    candidate = (root / path.lstrip("/")).resolve()
    if root != candidate and root not in candidate.parents:
        return None
    return candidate if candidate.is_file() else None


def make_server(content: ViewerContent, *, host: str = "127.0.0.1", port: int = 8765, quiet: bool = False) -> ThreadingHTTPServer:
    """A ready, bound (not yet serving) HTTP server for ``content``; port 0 picks a free port."""
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise ShiwaError(f"expected a port number in [0, 65535], got {port!r}")
    handler = type("ViewerHandler", (_Handler,), {"content": content, "quiet": quiet})
    try:
        server = ThreadingHTTPServer((host, port), handler)
    except OSError as exc:
        raise ShiwaError(f"expected to listen on {host}:{port}, but the system refused: {exc.strerror or exc}") from None
    server.daemon_threads = True
    return server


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
    if (mesh is None) != (landmarks is None):
        given, missing = ("--mesh", "--landmarks") if landmarks is None else ("--landmarks", "--mesh")
        raise ShiwaError(f"expected --mesh and --landmarks together, got {given} without {missing} (a mesh's landmarks place its muscles)")


def _build_rig(mesh: str | None, landmarks: str | None, quality: str):
    """The built-in head's rig at ``quality``, or one built from a mesh and its landmarks."""
    if mesh is None:
        from ..rig.build import default_rig

        return default_rig(quality=quality)
    from ..rig.build import build_rig

    return build_rig(mesh, landmarks, quality=quality, progress=True)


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


def cli_serve(args) -> int:
    print("shiwa serve: preparing the rig ...", file=sys.stderr, flush=True)
    content = build_content(args.mesh, args.landmarks)
    server = make_server(content, host=args.host, port=args.port)
    host, port = server.server_address[:2]
    if not (STATIC_DIR / "index.html").is_file():
        print("shiwa serve: note: the viewer is not built (run `make web`); serving the rig only", file=sys.stderr)
    shown = f"[{host}]" if ":" in str(host) else host
    print(f"shiwa serve: serving the viewer at http://{shown}:{port}/ (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
