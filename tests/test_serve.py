"""The viewer's HTTP server: routes, MIME types, loopback default, the cached rig export."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from shiwa.cli import parser
from shiwa.errors import ShiwaError
from shiwa.export.testvectors import synthetic_runtime
from shiwa.runtime.controls import PRESETS
from shiwa.serve import server as srv

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def glb(tmp_path_factory) -> bytes:
    from shiwa.export.gltf import export_gltf

    path = tmp_path_factory.mktemp("glb") / "synthetic.glb"
    export_gltf(synthetic_runtime(), path)
    return path.read_bytes()


@pytest.fixture()
def static(tmp_path) -> Path:
    d = tmp_path / "static"
    (d / "assets").mkdir(parents=True)
    (d / "index.html").write_text("<!doctype html><title>viewer</title>")
    (d / "assets" / "index-abc.js").write_text("console.log(1)")
    (d / "assets" / "index-abc.css").write_text("body{}")
    (tmp_path / "secret.txt").write_text("outside")
    return d


def _serve(content):
    server = srv.make_server(content, port=0, quiet=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return server, f"http://127.0.0.1:{server.server_address[1]}"


def _get(url, method="GET"):
    req = urllib.request.Request(url, method=method)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


def test_routes_and_mime_types(glb, static):
    timeline = json.dumps({"format": "shiwa-timeline", "keyframes": [{"time": 0}]}).encode()
    content = srv.ViewerContent(glb=glb, timeline=timeline, info={"mesh": "builtin"}, static_dir=static)
    server, base = _serve(content)
    try:
        status, ctype, body = _get(base + "/rig.glb")
        assert (status, ctype) == (200, "model/gltf-binary")
        assert body == glb and body[:4] == b"glTF"
        status, ctype, body = _get(base + "/timeline/demo.json")
        assert (status, ctype) == (200, "application/json")
        assert json.loads(body)["keyframes"] == [{"time": 0}]
        status, ctype, body = _get(base + "/api/info.json")
        assert json.loads(body) == {"mesh": "builtin"}
        status, ctype, body = _get(base + "/")
        assert (status, ctype) == (200, "text/html; charset=utf-8")
        assert b"<title>viewer</title>" in body
        assert _get(base + "/assets/index-abc.js")[:2] == (200, "text/javascript; charset=utf-8")
        assert _get(base + "/assets/index-abc.css")[:2] == (200, "text/css; charset=utf-8")
        status, ctype, body = _get(base + "/rig.glb", method="HEAD")
        assert status == 200 and body == b""
        assert _get(base + "/nothing-here.js")[0] == 404
        assert _get(base + "/assets")[0] == 404  # a folder is not a file
        assert _get(base + "/../secret.txt")[0] == 404
        assert _get(base + "/%2e%2e/secret.txt")[0] == 404
    finally:
        server.shutdown()
        server.server_close()


def test_unbuilt_viewer_says_how_to_build(glb, tmp_path):
    content = srv.ViewerContent(glb=glb, timeline=b"{}", info={}, static_dir=tmp_path / "missing")
    server, base = _serve(content)
    try:
        status, ctype, body = _get(base + "/")
        assert status == 503 and b"make web" in body
        assert _get(base + "/rig.glb")[0] == 200
    finally:
        server.shutdown()
        server.server_close()


def test_binds_to_loopback_by_default(glb):
    args = parser().parse_args(["serve"])
    assert (args.host, args.port) == ("127.0.0.1", 8765)
    server = srv.make_server(srv.ViewerContent(glb=glb, timeline=b"{}", info={}), port=0)
    try:
        assert server.server_address[0] == "127.0.0.1"
    finally:
        server.server_close()


def test_bad_port_and_busy_port(glb):
    content = srv.ViewerContent(glb=glb, timeline=b"{}", info={})
    with pytest.raises(ShiwaError, match=r"port number in \[0, 65535\]"):
        srv.make_server(content, port=70000)
    with pytest.raises(ShiwaError, match="port number"):
        srv.make_server(content, port="80")
    first = srv.make_server(content, port=0)
    try:
        with pytest.raises(ShiwaError, match="expected to listen on 127.0.0.1"):
            srv.make_server(content, port=first.server_address[1])
    finally:
        first.server_close()


def test_bad_rig_arguments():
    with pytest.raises(ShiwaError, match="expected --mesh with --landmarks, got --landmarks without --mesh"):
        srv.build_content(None, "landmarks.json")
    with pytest.raises(ShiwaError, match="not found"):
        srv.build_content("/no/such/mesh.obj", None)
    with pytest.raises(ShiwaError, match="not found"):
        srv.build_content("/no/such/mesh.obj", "/no/such/landmarks.json")


def test_rig_export_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SHIWA_CACHE", str(tmp_path / "cache"))
    calls = []

    def fake_build(mesh, landmarks, quality):
        calls.append(quality)
        return synthetic_runtime()

    monkeypatch.setattr(srv, "_build_rig", fake_build)
    first = srv._rig_glb(None, None, "low")
    second = srv._rig_glb(None, None, "low")
    assert first == second and first[:4] == b"glTF"
    assert calls == ["low"]
    assert len(list((tmp_path / "cache" / "serve").glob("rig-*.glb"))) == 1
    srv._rig_glb(None, None, "medium")
    assert calls == ["low", "medium"]


def test_cached_export_is_stale_when_the_sources_change(tmp_path, monkeypatch):
    """The cache key covers every Python source of the package (the exporter, the albedo of
    rig.albedo, ...): a changed source means a fresh export, never yesterday's file."""
    monkeypatch.setenv("SHIWA_CACHE", str(tmp_path / "cache"))
    calls = []
    monkeypatch.setattr(srv, "_build_rig", lambda mesh, landmarks, quality: calls.append(quality) or synthetic_runtime())
    srv._rig_glb(None, None, "low")
    digest = srv._source_digest()
    package = Path(srv.__file__).resolve().parents[1]
    assert (package / "rig" / "albedo.py").is_file() and (package / "export" / "gltf.py").is_file()
    monkeypatch.setattr(srv, "_source_digest", lambda: digest[::-1])  # as after an edit of any source
    srv._rig_glb(None, None, "low")
    assert calls == ["low", "low"]
    assert len(list((tmp_path / "cache" / "serve").glob("rig-*.glb"))) == 2


def test_unwritable_cache_still_exports(tmp_path, monkeypatch):
    blocker = tmp_path / "file-not-folder"
    blocker.write_text("x")
    monkeypatch.setenv("SHIWA_CACHE", str(blocker))  # its "serve" subfolder cannot be made
    monkeypatch.setattr(srv, "_build_rig", lambda mesh, landmarks, quality: synthetic_runtime())
    assert srv._rig_glb(None, None, "low")[:4] == b"glTF"


def test_demo_timeline_is_shiwa_timeline_json():
    pytest.importorskip("shiwa.anim.timeline")
    data = json.loads(srv._timeline_json())
    assert data["format"] == "shiwa-timeline"
    assert len(data["keyframes"]) >= 2
    from shiwa.anim.timeline import timeline_from_dict

    assert timeline_from_dict(data).duration > 0


def test_shiwa_serve_end_to_end():
    """`shiwa serve --port 0` starts, says where, and serves the built-in head's rig."""
    pytest.importorskip("shiwa.rig.build")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "shiwa.cli", "serve", "--port", "0"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 240
        url = None
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if "serving the viewer at " in line:
                url = line.split("serving the viewer at ")[1].split()[0]
                break
        assert url is not None, f"no start-up line; stderr: {proc.stderr.read() if proc.poll() is not None else ''}"
        assert url.startswith("http://127.0.0.1:")
        status, ctype, body = _get(url + "rig.glb")
        assert (status, ctype) == (200, "model/gltf-binary")
        doc = json.loads(body[20 : 20 + int.from_bytes(body[12:16], "little")])
        ext = doc["extensions"]["SHIWA_rig"]
        assert [m["name"] for m in ext["muscles"]][:2] == ["frontalis_inner_left", "frontalis_inner_right"]
        assert [a["name"] for a in doc["animations"]] == ["performance", *PRESETS]  # the demo, baked, then a clip per preset
        assert json.loads(_get(url + "api/info.json")[2])["mesh"] == "builtin"
    finally:
        proc.terminate()
        proc.wait(timeout=10)
