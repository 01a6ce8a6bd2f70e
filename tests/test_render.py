"""Offscreen rendering: grooves show in the pixels, views are oriented as documented, the
matplotlib fallback frames the same picture, bad input is refused."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from shiwa.errors import MeshError, ShiwaError
from shiwa.render import offscreen
from shiwa.render.camera import Camera, frame_mesh
from shiwa.render.offscreen import render, save_png

BG = (0.0, 0.0, 0.0)


def uv_sphere(n_lat=120, n_lon=120, r=0.1, groove_depth=0.0, spacing=0.01, centre=(0.0, 0.0, 0.0)):
    """A sphere (metres), optionally with horizontal grooves cut into its upper front (like
    forehead furrows): depth ``groove_depth`` metres, ``spacing`` metres apart."""
    th = np.linspace(0.0, np.pi, n_lat)
    ph = np.linspace(-np.pi, np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1)
    y = r * np.cos(t)
    front = (d[..., 2] > 0.3) & (y > 0.0)
    rad = r - np.where(front, groove_depth * 0.5 * (1 - np.cos(2 * np.pi * y / spacing)), 0.0)
    v = (d * rad[..., None]).reshape(-1, 3) + np.asarray(centre)
    idx = np.arange(n_lat * n_lon).reshape(n_lat, n_lon)
    a, b = idx[:-1], idx[1:]
    a1, b1 = np.roll(a, -1, 1), np.roll(b, -1, 1)
    f = np.concatenate([np.stack([a, b, b1], -1).reshape(-1, 3), np.stack([a, b1, a1], -1).reshape(-1, 3)])
    return v, f


def with_marker(direction):
    """A sphere of radius 0.1 m with a small sphere stuck out along ``direction``."""
    v0, f0 = uv_sphere(40, 40)
    v1, f1 = uv_sphere(20, 20, r=0.025, centre=0.13 * np.asarray(direction, dtype=float))
    return np.concatenate([v0, v1]), np.concatenate([f0, f1 + len(v0)])


@pytest.fixture(scope="module")
def egl():
    try:
        offscreen._gl_renderer()
    except offscreen.GLUnavailable as exc:
        pytest.skip(f"no EGL context on this machine: {exc}")


def mask(img):
    return img.max(axis=2) > 8


def centroid(m):
    ys, xs = np.nonzero(m)
    return xs.mean(), ys.mean()


def detrended_column(img, x, rows):
    col = img[rows, x].astype(float).mean(axis=1)
    t = np.arange(col.size)
    return col - np.polyval(np.polyfit(t, col, 3), t)


def test_render_returns_an_rgb_image_of_the_asked_size(egl):
    v, f = uv_sphere(40, 40)
    img = render(v, f, size=(160, 96), background=BG)
    assert img.shape == (96, 160, 3) and img.dtype == np.uint8
    m = mask(img)
    assert 0.1 < m.mean() < 0.9  # the sphere is in frame, the background around it
    assert not m[0].any() and not m[-1].any()


def test_one_millimetre_grooves_are_plainly_visible(egl):
    size = (256, 256)
    smooth = render(*uv_sphere(200, 200), size=size, background=BG)
    grooved = render(*uv_sphere(200, 200, groove_depth=0.001), size=size, background=BG)
    cam = frame_mesh(uv_sphere(200, 200)[0], size=size)
    # the column through the sphere's centre, over the grooved band (y in 0.02..0.07 m)
    band = np.array([[0.0, y, np.sqrt(0.1**2 - y**2)] for y in (0.07, 0.02)])
    (_, top), (_, bottom) = cam.project(band, size)[0]
    rows = np.arange(int(top), int(bottom))
    x = size[0] // 2
    g = detrended_column(grooved, x, rows)
    s = detrended_column(smooth, x, rows)
    assert g.std() > 6.0 * max(s.std(), 0.5), (g.std(), s.std())
    assert np.ptp(g) > 25  # grey levels out of 255: plainly visible
    # periodic: five grooves in the band -> about ten sign changes of the detrended profile
    crossings = np.count_nonzero(np.diff(np.sign(g)) != 0)
    assert 6 <= crossings <= 14, crossings


def test_vertical_grooves_show_too(egl):
    # the same sphere turned a quarter about the view axis: grooves run up and down, like
    # glabellar lines, on the subject's right (image left)
    size = (256, 256)
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    vs, f = uv_sphere(200, 200)
    vg, _ = uv_sphere(200, 200, groove_depth=0.001)
    smooth = render(vs @ turn.T, f, size=size, background=BG)
    grooved = render(vg @ turn.T, f, size=size, background=BG)
    cam = frame_mesh(vs, size=size)
    band = np.array([[x, 0.0, np.sqrt(0.1**2 - x**2)] for x in (-0.07, -0.02)])
    (left, row), (right, _) = cam.project(band, size)[0]
    cols = np.arange(int(left), int(right))

    def profile(img):
        p = img[int(row), cols].astype(float).mean(axis=1)
        t = np.arange(p.size)
        return p - np.polyval(np.polyfit(t, p, 3), t)

    g, s = profile(grooved), profile(smooth)
    assert np.ptp(g) > 8 and g.std() > 4.0 * max(s.std(), 0.5), (np.ptp(g), g.std(), s.std())


@pytest.mark.parametrize(
    ("direction", "view", "where"),
    [
        ((1, 0, 0), "front", "right"),  # the subject's left is on the viewer's right
        ((-1, 0, 0), "front", "left"),
        ((0, 1, 0), "front", "top"),
        ((0, 0, 1), "side", "left"),  # the left profile: the face looks toward image left
        ((0, 0, -1), "side", "right"),
        ((1, 0, 0), "three-quarter", "right"),
    ],
)
def test_views_are_oriented_as_documented(egl, direction, view, where):
    v, f = with_marker(direction)
    img = render(v, f, view=view, size=(200, 200), background=BG)
    plain = render(*uv_sphere(40, 40), view=view, size=(200, 200), background=BG, camera=frame_mesh(v, view=view, size=(200, 200)))
    extra = mask(img) & ~mask(plain)  # the marker's pixels
    assert extra.sum() > 30
    x, y = centroid(extra)
    cx, cy = centroid(mask(plain))
    offset = {"right": x - cx, "left": cx - x, "top": cy - y}[where]
    assert offset > 20, (x, y, cx, cy)


def test_three_quarter_sees_the_subjects_left_cheek(egl):
    # rotated toward the subject's left: the +X side shows more of its surface than -X
    v, f = uv_sphere(60, 60)
    cam = frame_mesh(v, view="three-quarter", size=(100, 100))
    right, _, back = cam.basis
    assert back[0] > 0.5 and back[2] > 0.7  # camera between +Z and +X, about 35 degrees
    np.testing.assert_allclose(np.degrees(np.arctan2(back[0], back[2])), 35.0, atol=1e-9)
    assert right[2] < 0


def test_camera_projection_matches_the_gl_image(egl):
    v, f = uv_sphere(60, 60)
    size = (120, 90)
    cam = frame_mesh(v, view="front", size=size)
    img = render(v, f, size=size, camera=cam, background=BG)
    xy, depth = cam.project(v, size)
    assert (depth > 0).all()
    m = mask(img)
    ys, xs = np.nonzero(m)
    np.testing.assert_allclose([xs.min(), xs.max() + 1], [xy[:, 0].min(), xy[:, 0].max()], atol=1.5)
    np.testing.assert_allclose([ys.min(), ys.max() + 1], [xy[:, 1].min(), xy[:, 1].max()], atol=1.5)


def test_antialiased_silhouette(egl):
    v, f = uv_sphere(60, 60)
    img = render(v, f, size=(128, 128), background=BG)
    grey = img.max(axis=2)
    edge_values = grey[(grey > 0) & (grey < 40)]
    assert edge_values.size > 20  # partially covered pixels along the silhouette (MSAA)


def test_matplotlib_fallback_frames_the_same_picture(egl):
    v, f = uv_sphere(50, 50, groove_depth=0.001)
    a = mask(render(v, f, view="three-quarter", size=(128, 128), background=BG))
    b = mask(render(v, f, view="three-quarter", size=(128, 128), background=BG, backend="matplotlib"))
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.95, iou


def test_fallback_forced_by_environment(monkeypatch):
    v, f = uv_sphere(30, 30)
    called = []
    import shiwa.render.fallback as fallback

    real = fallback.draw
    monkeypatch.setattr(fallback, "draw", lambda *a, **k: called.append(1) or real(*a, **k))
    monkeypatch.setenv(offscreen.BACKEND_ENV, "matplotlib")
    img = render(v, f, size=(64, 48), background=BG)
    assert called and img.shape == (48, 64, 3) and mask(img).any()


def test_fallback_used_with_a_warning_when_egl_fails(monkeypatch):
    v, f = uv_sphere(30, 30)

    def broken():
        raise offscreen.GLUnavailable("no EGL display")

    monkeypatch.setattr(offscreen, "_gl_renderer", broken)
    monkeypatch.delenv(offscreen.BACKEND_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match="no EGL display"):
        img = render(v, f, size=(64, 64), background=BG)
    assert img.shape == (64, 64, 3) and mask(img).any()
    with pytest.raises(offscreen.GLUnavailable):
        render(v, f, size=(64, 64), backend="egl")


def test_context_failure_is_named_and_remembered(monkeypatch):
    import moderngl

    def no_display(**kwargs):
        raise Exception("eglGetDisplay failed")

    monkeypatch.setattr(moderngl, "create_standalone_context", no_display)
    with pytest.raises(offscreen.GLUnavailable, match="could not create an EGL context: eglGetDisplay failed"):
        offscreen._GLRenderer()
    made = []

    class Failing:
        def __init__(self):
            made.append(1)
            raise offscreen.GLUnavailable("no EGL")

    monkeypatch.setattr(offscreen, "_RENDERER", None)
    monkeypatch.setattr(offscreen, "_FAILURE", None)
    monkeypatch.setattr(offscreen, "_GLRenderer", Failing)
    for _ in range(3):
        with pytest.raises(offscreen.GLUnavailable, match="no EGL"):
            offscreen._gl_renderer()
    assert made == [1]  # tried once, not once per frame


def test_no_warning_on_the_egl_path(egl):
    v, f = uv_sphere(20, 20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render(v, f, size=(32, 32))


def test_repeated_renders_reuse_the_context_and_change_with_the_mesh(egl):
    v, f = uv_sphere(40, 40)

    a = render(v, f, size=(64, 64), background=BG)
    b = render(v * 0.5, f, size=(64, 64), background=BG, camera=frame_mesh(v, size=(64, 64)))
    v2, f2 = uv_sphere(30, 30)
    c = render(v2, f2, size=(64, 64))
    assert offscreen._gl_renderer() is offscreen._gl_renderer()
    assert mask(b).sum() < 0.5 * mask(a).sum()
    np.testing.assert_array_equal(render(v, f, size=(64, 64), background=BG), a)
    assert c.shape == a.shape


def test_zero_normals_do_not_give_nan_pixels(egl):
    v, f = uv_sphere(30, 30)
    n = np.zeros_like(v)
    img = render(v, f, n, size=(64, 64), background=BG)
    ref = render(v, f, size=(64, 64), background=BG)
    np.testing.assert_array_equal(img, ref)


@pytest.mark.parametrize("backend", ["egl", "matplotlib"])
def test_per_vertex_colors(egl, backend):
    v, f = uv_sphere(40, 40)
    colors = np.zeros_like(v)
    colors[:, 0] = 0.7
    colors[v[:, 0] > 0, 2] = 0.7  # the subject's left half magenta: the image's right half
    img = render(v, f, size=(96, 96), background=BG, colors=colors, backend=backend).astype(int)
    m = mask(img.astype(np.uint8))
    left, right = m.copy(), m.copy()
    left[:, 48:] = False
    right[:, :48] = False
    assert img[..., 1][m].mean() < 0.35 * img[..., 0][m].mean()  # no green but the white sheen
    assert img[..., 2][right].mean() > 0.7 * img[..., 0][right].mean()
    assert img[..., 2][left].mean() < 0.2 * img[..., 0][left].mean()


def test_back_face_culling(egl):
    v, f = uv_sphere(40, 40)
    opts = {"size": (96, 96), "background": BG}
    plain = render(v, f, **opts)
    culled = render(v, f, cull_back=True, **opts)
    differ = np.abs(plain.astype(int) - culled).max(axis=2) > 8
    assert differ.mean() < 0.01  # a closed, outward mesh looks the same
    # the front half alone, wound the other way: seen from behind, so culled away entirely
    front = f[v[f].mean(axis=1)[:, 2] > 0.03][:, ::-1]
    assert mask(render(v, front, **opts)).mean() > 0.3
    assert not mask(render(v, front, cull_back=True, **opts)).any()


def test_rig_albedo_colours_eyes_and_lips():
    from shiwa.render.cli import IRIS_ALBEDO, LIP_ALBEDO, PUPIL_ALBEDO, SCLERA_ALBEDO, rig_albedo

    rig = FakeRig()
    assert rig_albedo(rig) is None  # names no parts: plain skin
    ball, fb = uv_sphere(30, 30, r=0.012, centre=(0.03, 0.0, 0.07))
    rig.rest_vertices = np.concatenate([rig.rest_vertices, ball])
    n0 = len(rig.rest_vertices) - len(ball)
    rig.parts = {"eyeball_left": np.arange(n0, n0 + len(ball)), "lips_upper": np.array([0, 1, 2])}
    rig.landmarks = {"eye_center_left": np.array([0.03, 0.0, 0.07])}
    a = rig_albedo(rig)
    assert a.shape == (len(rig.rest_vertices), 3)
    np.testing.assert_allclose(a[:3], [LIP_ALBEDO] * 3)
    rel = ball - (0.03, 0.0, 0.07)
    off = np.hypot(rel[:, 0], rel[:, 1])
    eye = a[n0:]
    np.testing.assert_allclose(eye[(rel[:, 2] > 0) & (off < 0.0015)], np.broadcast_to(PUPIL_ALBEDO, eye[(rel[:, 2] > 0) & (off < 0.0015)].shape))
    ring = (rel[:, 2] > 0) & (off > 0.003) & (off < 0.005)
    assert ring.any()
    np.testing.assert_allclose(eye[ring], np.broadcast_to(IRIS_ALBEDO, eye[ring].shape))
    np.testing.assert_allclose(eye[rel[:, 2] < 0], np.broadcast_to(SCLERA_ALBEDO, eye[rel[:, 2] < 0].shape))
    from shiwa.rig.albedo import rig_albedo as face_albedo

    np.testing.assert_allclose(face_albedo(rig, skin=(0.5, 0.4, 0.3))[n0 - 1], (0.5, 0.4, 0.3))
    with pytest.raises(ShiwaError, match=r"skin as linear RGB.*\[0, 1\]"):
        face_albedo(rig, skin=(1.5, 0.4, 0.3))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"vertices": np.zeros((5, 2))}, MeshError, r"\(n, 3\) vertices"),
        ({"vertices": np.full((5, 3), np.nan)}, MeshError, "finite"),
        ({"faces": np.array([[0, 1, 99]])}, MeshError, "face indices"),
        ({"faces": np.zeros((3, 4), int)}, MeshError, "triangle faces"),
        ({"normals": np.zeros((2, 3))}, MeshError, "normals of shape"),
        ({"normals": np.full((5, 3), np.inf)}, MeshError, "finite normals"),
        ({"view": "top"}, ShiwaError, "view"),
        ({"size": (0, 10)}, ShiwaError, "size"),
        ({"size": (10.5, 10)}, ShiwaError, "size"),
        ({"size": "big"}, ShiwaError, "size"),
        ({"background": (2, 0, 0)}, ShiwaError, "background"),
        ({"backend": "vulkan"}, ShiwaError, "backend"),
        ({"samples": 0}, ShiwaError, "samples"),
        ({"camera": "front"}, ShiwaError, "Camera"),
        ({"colors": np.zeros((4, 3))}, MeshError, "colors of shape"),
        ({"colors": np.full((5, 3), 1.5)}, MeshError, r"colors as finite values in \[0, 1\]"),
    ],
)
def test_bad_input_is_refused(kwargs, error, match):
    args = {
        "vertices": np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]], float),
        "faces": np.array([[0, 1, 2], [1, 3, 2]]),
        "normals": None,
    }
    args.update(kwargs)
    v, f, n = args.pop("vertices"), args.pop("faces"), args.pop("normals")
    with pytest.raises(error, match=match):
        render(v, f, n, **args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eye": (0, 0, 0)}, "distinct"),
        ({"up": (0, 0, 1)}, "parallel"),
        ({"fov_y": 0.0}, "fov_y"),
        ({"near": 2.0, "far": 1.0}, "near"),
        ({"eye": (0, np.nan, 1)}, "finite"),
    ],
)
def test_bad_camera_is_refused(kwargs, match):
    args = {"eye": (0, 0, 1), "target": (0, 0, 0), "up": (0, 1, 0)} | kwargs
    with pytest.raises(ShiwaError, match=match):
        Camera(**args)


def test_frame_face_leaves_out_the_neck():
    from shiwa.render.camera import frame_face

    head, fh = uv_sphere(40, 40)
    neck, fn = uv_sphere(20, 20, r=0.05, centre=(0.0, -0.3, 0.0))
    neck[:, 1] = np.clip(neck[:, 1], -0.4, -0.08)  # a long column under the head
    v, f = np.concatenate([head, neck]), np.concatenate([fh, fn + len(head)])
    lm = {"chin": np.array([0.0, -0.1, 0.05]), "forehead_top": np.array([0.0, 0.08, 0.06])}
    whole = mask(render(v, f, size=(128, 128), background=BG, camera=frame_mesh(v, size=(128, 128))))
    face = mask(render(v, f, size=(128, 128), background=BG, camera=frame_face(v, lm, size=(128, 128))))
    assert face.sum() > 1.5 * whole.sum()
    assert face[0].sum() == 0  # the top of the head is not cut
    cam = frame_face(v, {}, size=(64, 64))  # no landmarks: the whole mesh
    np.testing.assert_allclose(cam.eye, frame_mesh(v, size=(64, 64)).eye)
    with pytest.raises(ShiwaError, match="above the chin"):
        frame_face(v, {"chin": lm["forehead_top"], "forehead_top": lm["chin"]})
    with pytest.raises(ShiwaError, match="finite"):
        frame_face(v, {"chin": np.array([0.0, np.nan, 0.0]), "forehead_top": lm["chin"]})


def test_frame_mesh_refuses_a_point_and_an_unknown_view():
    with pytest.raises(ShiwaError, match="view"):
        frame_mesh(np.eye(3), view="below")
    with pytest.raises(ShiwaError, match="single point"):
        frame_mesh(np.zeros((4, 3)))


def test_save_png_round_trips_and_is_atomic(tmp_path):
    from PIL import Image

    img = np.random.default_rng(0).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    path = save_png(img, tmp_path / "a" / "x.png")
    np.testing.assert_array_equal(np.asarray(Image.open(path)), img)
    before = path.read_bytes()
    with pytest.raises(ShiwaError, match=r"\(H, W, 3\)"):
        save_png(np.zeros((4, 4)), path)
    with pytest.raises(ShiwaError, match="uint8"):
        save_png(np.zeros((4, 4, 3)), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["x.png"]


# --- shiwa render (CLI) ---------------------------------------------------------------


class FakeRig:
    """Stands in for a FaceRig: a sphere whose size follows the sum of its controls."""

    def __init__(self):
        self.rest_vertices, self.faces = uv_sphere(40, 40)
        self.calls = []

    def evaluate_with_normals(self, controls, *, n_s=None, n_t=None, head=None):
        from shiwa.mesh import vertex_normals

        self.calls.append((dict(controls), n_s, n_t, head))
        v = self.rest_vertices * (1.0 - 0.3 * min(1.0, sum(controls.values())))
        return v, vertex_normals(v, self.faces)


def render_args(**kw):
    import argparse

    base = {"expression": None, "controls": None, "out": "x.png", "mesh": None, "landmarks": None, "view": "front", "size": "96"}
    return argparse.Namespace(**(base | kw))


def test_parse_size_and_controls():
    from shiwa.render.cli import parse_controls, parse_size

    assert parse_size("768x512") == (768, 512)
    assert parse_size(" 512 ") == (512, 512)
    assert parse_controls("AU1=1, AU4=0.5") == {"AU1": 1.0, "AU4": 0.5}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("AU1", r"NAME=VALUE, got 'AU1'"),
        ("AU1=1,AU4=lots", r"number after '=' in 'AU4=lots'"),
        ("AU1=1,=0.5", r"NAME=VALUE, got '=0.5'"),
        ("AU1=nan", r"a number after '=' in 'AU1=nan' \(such as 0.5\)"),
        ("AU1=0_5", r"a number after '=' in 'AU1=0_5'"),  # float() reads it as 5.0
        ("AU1=1e999", "finite"),
        ("AU1=1,AU1=0.5", "twice"),
        ("", "at least one"),
        ("AU1=2", r"\[0, 1\]"),
        ("browInnerUpp=1", "closest known: browInnerUp"),
    ],
)
def test_parse_controls_names_the_bad_item(text, match):
    from shiwa.render.cli import parse_controls

    with pytest.raises(ShiwaError, match=match):
        parse_controls(text)


@pytest.mark.parametrize("text", ["big", "10x", "0", "5x5x5", "-3x4", "99999"])
def test_parse_size_refuses(text):
    from shiwa.render.cli import parse_size

    with pytest.raises(ShiwaError, match="size"):
        parse_size(text)


def test_cli_render_writes_the_png_with_the_controls(egl, tmp_path, monkeypatch):
    from PIL import Image

    from shiwa.render import cli

    rig = FakeRig()
    monkeypatch.setattr(cli, "load_rig", lambda mesh=None, landmarks=None, quality=None: rig)
    out = tmp_path / "s.png"
    assert cli.cli_render(render_args(expression="surprise", out=str(out), size="96x64")) == 0
    assert rig.calls[-1][0] == {"surprise": 1.0}
    img = np.asarray(Image.open(out))
    assert img.shape == (64, 96, 3)
    cli.cli_render(render_args(controls="AU1=1,AU4=0.5", out=str(tmp_path / "c.png")))
    assert rig.calls[-1][0] == {"AU1": 1.0, "AU4": 0.5}
    cli.cli_render(render_args(out=str(tmp_path / "n.png")))
    assert rig.calls[-1][0] == {}
    # the camera is framed on the rest mesh: a shrunken face looks smaller
    neutral = np.asarray(Image.open(tmp_path / "n.png")).max(axis=2) > 60
    shrunk = np.asarray(Image.open(tmp_path / "c.png")).max(axis=2) > 60
    assert shrunk.sum() < 0.8 * neutral.sum()


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"out": "x.jpg"}, r"\.png"),
        ({"expression": "boredom"}, "one of happiness"),
        ({"size": "huge"}, "size"),
        ({"mesh": "head.obj"}, "head.obj"),  # no such file (without --landmarks it would be tracked)
        ({"landmarks": "lm.json"}, "--landmarks needs --mesh"),
    ],
)
def test_cli_render_refuses(tmp_path, kw, match):
    from shiwa.render import cli

    kw = {"out": str(tmp_path / "x.png")} | kw if "out" not in kw else kw | {"out": str(tmp_path / kw["out"])}
    with pytest.raises(ShiwaError, match=match):
        cli.cli_render(render_args(**kw))
    assert not any(tmp_path.iterdir())


def test_shiwa_render_command_reports_errors(tmp_path, capsys):
    from shiwa.cli import main

    assert main(["render", "--controls", "AU1=oops", "--out", str(tmp_path / "x.png")]) == 2
    assert "AU1=oops" in capsys.readouterr().err


def test_shiwa_render_on_the_built_in_head(egl, tmp_path):
    pytest.importorskip("shiwa.head.builtin", reason="the built-in head is not in this tree yet")
    pytest.importorskip("shiwa.rig.build", reason="the rig is not in this tree yet")
    from PIL import Image

    from shiwa.cli import main

    neutral, surprise = tmp_path / "n.png", tmp_path / "s.png"
    assert main(["render", "--out", str(neutral), "--size", "160"]) == 0
    assert main(["render", "--expression", "surprise", "--out", str(surprise), "--size", "160"]) == 0
    a, b = (np.asarray(Image.open(p)).astype(int) for p in (neutral, surprise))
    assert a.shape == (160, 160, 3)
    bg = np.round(np.asarray(offscreen.DEFAULT_BACKGROUND) * 255)
    fg = np.abs(a - bg).max(axis=2) > 20  # the head, against the grey background
    assert 0.2 < fg.mean() < 0.8
    changed = np.abs(a - b).max(axis=2) > 12
    rows = np.nonzero(changed.any(axis=1))[0]
    assert changed.sum() > 100
    assert rows.min() < 80  # surprise moves the brows and forehead: the upper half of the picture changes


# -- textures, materials, shells --------------------------------------------------------------------
def _sphere_surface(v, f, materials, face_material=None):
    """A Surface over a uv_sphere: UVs from latitude (v = 1 at the top), one seam behind."""
    from shiwa.materials import Surface

    r = np.linalg.norm(v, axis=1)
    lat = 1.0 - np.arccos(np.clip(v[:, 1] / r, -1, 1)) / np.pi
    lon = np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5
    uv = np.stack([lon[f], lat[f]], axis=2)
    fm = np.zeros(len(f), dtype=np.int64) if face_material is None else face_material
    return Surface(f, uv, fm, tuple(materials))


@pytest.fixture
def two_tone_texture(tmp_path):
    """A PNG whose top half (OBJ v > 0.5) is green and bottom half red."""
    from PIL import Image

    img = np.zeros((16, 16, 3), dtype=np.uint8)
    img[:8] = (30, 200, 40)
    img[8:] = (200, 30, 40)
    path = tmp_path / "two_tone.png"
    Image.fromarray(img).save(path)
    return path


@pytest.mark.parametrize("backend", ["egl", "matplotlib"])
def test_texture_is_drawn_the_right_way_up(egl, backend, two_tone_texture):
    from shiwa.materials import Material

    v, f = uv_sphere(40, 40)
    surface = _sphere_surface(v, f, [Material("skin", texture=two_tone_texture, defined=True)])
    img = render(v, f, size=(96, 96), background=BG, surface=surface, backend=backend).astype(int)
    top, bottom = img[20:40, 38:58], img[58:76, 38:58]
    assert top[..., 1].mean() > 2 * top[..., 0].mean()  # green above
    assert bottom[..., 0].mean() > 2 * bottom[..., 1].mean()  # red below
    plain = render(v, f, size=(96, 96), background=BG, backend=backend).astype(int)
    assert plain[20:40, 38:58, 0].mean() > plain[20:40, 38:58, 1].mean()  # skin without it


@pytest.mark.parametrize("backend", ["egl", "matplotlib"])
def test_shells_are_blended_not_opaque(egl, backend):
    """A red ball inside a blue shell: the blended shell lets the red through, an opaque one does
    not; the ball's own material colour (Kd) is its albedo."""
    from shiwa.materials import Material, Surface

    vb, fb = uv_sphere(30, 30, r=0.08)
    vs, fs = uv_sphere(30, 30, r=0.1)
    v, f = np.concatenate([vb, vs]), np.concatenate([fb, fs + len(vb)])
    fm = np.r_[np.zeros(len(fb), int), np.ones(len(fs), int)]
    red = Material("ball", (0.8, 0.05, 0.05, 1.0), defined=True)
    pictures = {}
    for alpha, mode in ((0.4, "BLEND"), (1.0, "OPAQUE")):
        shell = Material("shell", (0.05, 0.05, 0.8, alpha), alpha_mode=mode, defined=True)
        surface = Surface(f, None, fm, (red, shell))
        pictures[mode] = render(v, f, size=(64, 64), background=BG, surface=surface, backend=backend).astype(int)
    see, hide = pictures["BLEND"][24:40, 24:40].mean(axis=(0, 1)), pictures["OPAQUE"][24:40, 24:40].mean(axis=(0, 1))
    assert see[0] > 0.8 * see[2] and see[2] > 0.3 * see[0]  # red and blue both
    assert hide[0] < 0.4 * hide[2] and see[0] > 1.6 * hide[0]  # blue only (display values lift dark red)


def test_surface_must_match_the_faces(egl):
    from shiwa.materials import Surface

    v, f = uv_sphere(20, 20)
    with pytest.raises(MeshError, match="surface over the faces"):
        render(v, f, size=(16, 16), surface=Surface(f[:-1]))
    with pytest.raises(MeshError, match="shiwa.materials.Surface"):
        render(v, f, size=(16, 16), surface="textured")


def test_textured_head_shows_its_texture_and_the_plain_head_its_skin(egl, tmp_path):
    """The user's textured head: the texture's green band across the forehead, in both backends."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from textured_head import write_textured_head

    import shiwa
    from shiwa.frame import Frame
    from shiwa.render.cli import render_frames

    head = write_textured_head(tmp_path)
    rig = shiwa.build_rig(head.obj, head.landmarks, quality="low", refine=False)
    for backend in ("egl", "matplotlib"):
        img = next(render_frames(rig, [Frame({})], size=(160, 160), backend=backend)).astype(int)
        green = (img[..., 1] > img[..., 0] + 40) & (img[..., 1] > img[..., 2] + 40)
        rows = np.flatnonzero(green.sum(axis=1) > 10)
        assert rows.size > 5 and rows.max() < 80, (backend, rows)  # a band in the upper half
    bare = next(render_frames(shiwa.build_rig((head.vertices, head.faces), head.landmarks, quality="low", refine=False),
                              [Frame({})], size=(160, 160))).astype(int)
    assert not ((bare[..., 1] > bare[..., 0] + 40) & (bare[..., 1] > bare[..., 2] + 40)).any()


def test_a_head_with_eye_shells_renders_through_render_frames():
    """The ICT head has transparent eye shells (parts shell_*): the frame renderer draws them
    blended with its surface, or leaves them out without one, and never mismatches the two."""
    from pathlib import Path

    ict = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"
    if not ict.is_dir():
        pytest.skip(f"ICT-FaceKit data not found at {ict}")
    import warnings

    import shiwa
    from shiwa.frame import Frame
    from shiwa.render.cli import render_frames

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the OBJ names an MTL file the folder lacks
        rig = shiwa.build_rig(ict / "generic_neutral_mesh.obj", ict / "landmarks.json", quality="low")
    assert any(k.startswith("shell_") for k in rig.parts)
    for options in ({}, {"surface": None}):
        (image,) = render_frames(rig, [Frame({"surprise": 1.0})], size=(96, 96), **options)
        assert image.shape == (96, 96, 3) and image.std() > 5


def test_shiwa_render_paint_draws_the_brows_darker_and_leaves_the_rest(egl, tmp_path):
    """``--paint``: brows, lips and lash lines where the head has none (the built-in head has no
    brows): the painted render is darker where they go, above the eyes, and the same elsewhere."""
    from PIL import Image

    from shiwa.cli import main

    plain, painted = tmp_path / "plain.png", tmp_path / "painted.png"
    assert main(["render", "--out", str(plain), "--size", "200", "--quality", "low"]) == 0
    assert main(["render", "--out", str(painted), "--size", "200", "--quality", "low", "--paint"]) == 0
    a, b = (np.asarray(Image.open(p)).astype(int).sum(axis=2) for p in (plain, painted))
    darker = (a - b) > 30
    assert darker.sum() > 100  # the brows, the lash lines: a few hundred pixels
    rows = np.nonzero(darker.any(axis=1))[0]
    assert rows.min() < 0.5 * a.shape[0]  # the brows sit in the upper half of the face
    assert ((b - a) > 30).sum() < 0.1 * darker.sum()  # paint only darkens


@pytest.mark.parametrize("backend", ["egl", "matplotlib"])
def test_an_albedo_texture_in_memory_is_drawn_the_right_way_up(egl, backend):
    """``render(..., texture=)``: an image over the UVs (rows from the top) in place of
    per-vertex colours, on faces whose material no library defines."""
    from shiwa.materials import Material

    v, f = uv_sphere(40, 40)
    # half the faces with no material, half with one no library defines (a name in the OBJ)
    surface = _sphere_surface(v, f, [Material("skin")], face_material=np.arange(len(f)) % 2 - 1)
    image = np.zeros((16, 16, 3))
    image[:8] = (0.02, 0.6, 0.03)  # top rows: OBJ v > 0.5, the sphere's upper half
    image[8:] = (0.6, 0.02, 0.03)
    img = render(v, f, size=(96, 96), background=BG, surface=surface, texture=image, backend=backend).astype(int)
    top, bottom = img[20:40, 38:58], img[58:76, 38:58]
    assert top[..., 1].mean() > 2 * top[..., 0].mean()  # green above
    assert bottom[..., 0].mean() > 2 * bottom[..., 1].mean()  # red below


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"texture": np.zeros((4, 4))}, r"shape \(H, W, 3\) or \(H, W, 4\)"),
        ({"texture": np.full((4, 4, 3), 2.0)}, r"in \[0, 1\]"),
        ({"texture": np.zeros((4, 4, 3)), "colors": np.zeros((1, 3))}, "colors or an albedo texture"),
        ({"texture": np.zeros((4, 4, 3)), "surface": None}, "surface with UVs"),
    ],
)
def test_a_bad_albedo_texture_is_refused(kwargs, match):
    v, f = uv_sphere(10, 10)
    kwargs = dict(kwargs)
    kwargs.setdefault("surface", _sphere_surface(v, f, [], face_material=np.full(len(f), -1)))
    if "colors" in kwargs:
        kwargs["colors"] = np.zeros((len(v), 3))
    with pytest.raises(ShiwaError, match=match):
        render(v, f, size=(16, 16), **kwargs)


def test_the_built_in_head_is_drawn_with_its_baked_albedo(egl, monkeypatch):
    """Pictures of a rig in shiwa's part colours draw its baked albedo (the glTF export's base
    colour), made once per rig; painted pictures, and ones without the rig's surface, keep
    per-vertex colours."""
    import shiwa
    from shiwa.frame import Frame
    from shiwa.render import cli
    from shiwa.rig.albedo_texture import rig_albedo_map

    rig = shiwa.default_rig("low")
    tex = rig_albedo_map(rig)
    assert tex is rig_albedo_map(rig) and tex.shape == (1024, 1024, 4) and tex.dtype == np.float32
    assert 0.0 <= tex.min() and tex.max() <= 1.0
    seen = []
    real = offscreen.render
    monkeypatch.setattr(offscreen, "render", lambda *a, **kw: seen.append(kw) or real(*a, **kw))
    plain = next(cli.render_frames(rig, [Frame({})], size=(128, 128)))
    painted = next(cli.render_frames(rig, [Frame({})], size=(128, 128), paint=True))
    next(cli.render_frames(rig, [Frame({})], size=(128, 128), surface=None))
    assert seen[0]["texture"] is tex and "colors" not in seen[0]
    assert "texture" not in seen[1] and seen[1]["colors"].shape == (len(rig.rest_vertices), 3)
    assert "texture" not in seen[2] and seen[2]["colors"] is not None
    assert np.abs(plain.astype(int) - painted.astype(int)).max() > 40  # the paint shows
    # the same colours either way: the baked and the per-vertex pictures differ only along
    # the colour borders (the lips', the irises')
    per_vertex = next(cli.render_frames(rig, [Frame({})], size=(128, 128), colors=cli.rig_colors(rig)))
    differ = np.abs(plain.astype(int) - per_vertex.astype(int)).max(axis=2) > 30
    assert 0 < differ.sum() < 0.01 * differ.size, differ.sum()
