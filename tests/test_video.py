"""Video writing: MP4 and GIF read back with the right frame count and size, atomic writes."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.errors import ExportError, ShiwaError
from shiwa.render.video import write_video


def frames(n=6, size=(48, 32)):
    """A moving bright square on a dark ground: each frame differs."""
    w, h = size
    for i in range(n):
        a = np.full((h, w, 3), 30, np.uint8)
        x = 2 + 5 * i
        a[8:20, x : x + 10] = (230, 180, 150)
        yield a


def test_mp4_round_trip(tmp_path):
    import imageio.v2 as imageio

    path = write_video(frames(6), tmp_path / "clip.mp4", fps=12, n_frames=6, progress=False)
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        got = [np.asarray(f) for f in reader]
        meta = reader.get_meta_data()
    finally:
        reader.close()
    assert len(got) == 6
    assert got[0].shape == (32, 48, 3)
    assert meta["fps"] == pytest.approx(12, rel=0.01)
    # the square moved: frame 0 and frame 5 differ where it was
    assert got[0][10:18, 3:10].mean() > 150 and got[5][10:18, 3:10].mean() < 80


def test_mp4_odd_size_is_padded_to_even(tmp_path):
    import imageio.v2 as imageio

    path = write_video(frames(3, size=(33, 21)), tmp_path / "odd.mp4", fps=10, progress=False)
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        first = np.asarray(reader.get_data(0))
        assert first.shape == (22, 34, 3)
        assert reader.count_frames() == 3
    finally:
        reader.close()


def test_gif_round_trip_loops_forever(tmp_path):
    from PIL import Image, ImageSequence

    path = write_video(list(frames(5)), tmp_path / "clip.gif", fps=10, progress=False)
    with Image.open(path) as im:
        assert im.size == (48, 32)
        assert im.info.get("loop") == 0
        assert im.info.get("duration") == 100
        got = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    assert len(got) == 5
    assert got[0][10:18, 3:10].mean() > 150 and got[4][10:18, 3:10].mean() < 80
    # colours survive the palette closely
    ref = next(frames(1))
    assert np.abs(got[0].astype(int) - ref).mean() < 4


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_failure_mid_stream_leaves_the_target_intact(tmp_path, suffix):
    target = tmp_path / f"keep{suffix}"
    target.write_bytes(b"the previous video")

    def failing():
        gen = frames(10)
        yield next(gen)
        yield next(gen)
        raise RuntimeError("render failed at frame 2")

    with pytest.raises(RuntimeError, match="frame 2"):
        write_video(failing(), target, fps=10, progress=False)
    assert target.read_bytes() == b"the previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_frames_are_consumed_lazily(tmp_path):
    seen = []

    def gen():
        for i, f in enumerate(frames(4)):
            seen.append(i)
            yield f

    stream = gen()
    assert seen == []
    write_video(stream, tmp_path / "lazy.gif", fps=5, progress=False)
    assert seen == [0, 1, 2, 3]


def test_unknown_suffix_is_refused_before_any_frame(tmp_path):
    def never():
        raise AssertionError("no frame should be asked for")
        yield

    with pytest.raises(ExportError, match=r"\.mp4 or \.gif"):
        write_video(never(), tmp_path / "clip.avi", fps=10)
    assert not (tmp_path / "clip.avi").exists()


@pytest.mark.parametrize(
    ("stream", "kwargs", "match"),
    [
        ([], {}, "at least one frame"),
        ([np.zeros((8, 8), np.uint8)], {}, r"frame 0 as an \(H, W, 3\) uint8"),
        ([np.zeros((8, 8, 3), np.float32)], {}, "uint8"),
        ([np.zeros((8, 8, 3), np.uint8), np.zeros((8, 10, 3), np.uint8)], {}, "at frame 1"),
        ([np.zeros((8, 8, 3), np.uint8)], {"fps": 0}, "fps"),
        ([np.zeros((8, 8, 3), np.uint8)], {"fps": float("nan")}, "fps"),
        ([np.zeros((8, 8, 3), np.uint8)], {"n_frames": -1}, "n_frames"),
    ],
)
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_bad_input_is_refused(tmp_path, stream, kwargs, match, suffix):
    target = tmp_path / f"bad{suffix}"
    with pytest.raises(ShiwaError, match=match):
        write_video(iter(stream), target, **({"fps": 10, "progress": False} | kwargs))
    assert not target.exists()


def test_progress_bar_counts_frames(tmp_path, capsys):
    write_video(frames(3), tmp_path / "p.gif", fps=10, n_frames=3, progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err


# --- shiwa animate (CLI), against stand-ins for the rig, timeline and capture ------------


def fake_modules(monkeypatch, *, timeline=None, capture=None):
    """Install stand-in ``shiwa.anim.timeline`` / ``shiwa.anim.capture`` modules; ``timeline``
    is (duration s, time -> Frame)."""
    import sys
    import types

    from shiwa.errors import TimelineError

    class FakeTimeline:
        fps = None

        def __init__(self):
            self.duration, self.at = timeline

    tl = types.ModuleType("shiwa.anim.timeline")

    def load_timeline(path):
        if timeline is None:
            raise TimelineError(f"{path}: missing key 'keyframes'")
        return FakeTimeline()

    tl.load_timeline = load_timeline
    cap = types.ModuleType("shiwa.anim.capture")

    def load_capture(path, **options):
        if capture is None:
            raise TimelineError(f"{path}: line 1: missing column 'Timecode'")
        return capture

    cap.load_capture = load_capture
    monkeypatch.setitem(sys.modules, "shiwa.anim.timeline", tl)
    monkeypatch.setitem(sys.modules, "shiwa.anim.capture", cap)


def animate_args(source, out, **kw):
    import argparse

    base = {"source": str(source), "out": str(out), "fps": 10.0, "mesh": None, "landmarks": None, "view": "front", "size": "64x48"}
    return argparse.Namespace(**(base | kw))


@pytest.fixture
def fake_rig(monkeypatch):
    from shiwa.render import cli
    from shiwa.render import offscreen

    try:
        offscreen._gl_renderer()
    except offscreen.GLUnavailable as exc:
        pytest.skip(f"no EGL context on this machine: {exc}")
    import test_render

    rig = test_render.FakeRig()
    monkeypatch.setattr(cli, "load_rig", lambda mesh=None, landmarks=None, quality=None: rig)
    return rig


def test_cli_animate_timeline_to_gif(tmp_path, monkeypatch, fake_rig):
    from PIL import Image

    from shiwa.frame import Frame
    from shiwa.render import cli

    src = tmp_path / "t.json"
    src.write_text("{}")
    fake_modules(monkeypatch, timeline=(1.8, lambda t: Frame({"AU1": t / 2}, n_t=1.0)))
    out = tmp_path / "face.gif"
    assert cli.cli_animate(animate_args(src, out, fps=5.0)) == 0
    with Image.open(out) as im:
        assert im.size == (64, 48) and im.n_frames == 10
    assert len(fake_rig.calls) == 10
    assert fake_rig.calls[3][0] == {"AU1": 0.3} and fake_rig.calls[3][2] == 1.0


def test_cli_animate_passes_paint_to_the_frames(tmp_path, monkeypatch, fake_rig):
    from shiwa.frame import Frame
    from shiwa.render import cli

    src = tmp_path / "t.json"
    src.write_text("{}")
    fake_modules(monkeypatch, timeline=(0.4, lambda t: Frame({"AU1": t})))
    seen = []
    real = cli.render_frames
    # (recorded, then drawn unpainted: the stand-in rig has no landmarks to paint by)
    monkeypatch.setattr(cli, "render_frames", lambda *a, **kw: seen.append(kw.pop("paint", None)) or real(*a, **kw))
    for paint in (False, True):
        args = animate_args(src, tmp_path / f"face{paint}.gif", fps=5.0)
        args.paint = paint
        assert cli.cli_animate(args) == 0
    assert seen == [False, True]


def test_cli_animate_capture_resampled_to_mp4(tmp_path, monkeypatch, fake_rig):
    import imageio.v2 as imageio

    from shiwa.frame import Frame
    from shiwa.render import cli

    from shiwa.anim.capture import Capture

    capture = Capture.from_frames(np.arange(60) / 60.0, [Frame({"jawOpen": i / 60.0}, head=(0.01 * i, 0.0, 0.0))
                                                         for i in range(60)], 60.0)

    src = tmp_path / "take.csv"
    src.write_text("Timecode\n")
    fake_modules(monkeypatch, capture=capture)
    out = tmp_path / "face.mp4"
    assert cli.cli_animate(animate_args(src, out, fps=20.0)) == 0
    # 0 .. 59/60 s at 20 fps: 20 frames, each the recorded one nearest in time
    assert len(fake_rig.calls) == 20
    np.testing.assert_allclose([c[0].get("jawOpen", 0.0) for c in fake_rig.calls], np.arange(20) * 3 / 60.0, atol=1e-7)
    assert fake_rig.calls[1][3] == pytest.approx((0.03, 0.0, 0.0))
    reader = imageio.get_reader(out, format="FFMPEG")
    try:
        assert reader.count_frames() == 20
        assert np.asarray(reader.get_data(0)).shape == (48, 64, 3)
    finally:
        reader.close()


def test_cli_animate_json_capture_after_timeline_fails(tmp_path, monkeypatch, fake_rig):
    from shiwa.frame import Frame
    from shiwa.render import cli

    from shiwa.anim.capture import Capture

    capture = Capture.from_frames(np.arange(3) / 10.0, [Frame({"AU12": 0.5})] * 3, 10.0, source="mediapipe")
    src = tmp_path / "mp.json"
    src.write_text("[]")
    fake_modules(monkeypatch, capture=capture)
    assert cli.cli_animate(animate_args(src, tmp_path / "x.gif", fps=10.0)) == 0
    assert len(fake_rig.calls) == 3


def test_cli_animate_refuses(tmp_path, monkeypatch):
    from shiwa.errors import TimelineError
    from shiwa.render import cli

    src = tmp_path / "t.json"
    src.write_text("{}")
    fake_modules(monkeypatch)
    with pytest.raises(ShiwaError, match=r"\.mp4 or \.gif"):
        cli.cli_animate(animate_args(src, tmp_path / "x.avi"))
    with pytest.raises(ShiwaError, match="does not exist"):
        cli.cli_animate(animate_args(tmp_path / "none.json", tmp_path / "x.mp4"))
    with pytest.raises(TimelineError, match="not a timeline .*'keyframes'.* nor a capture .*Timecode"):
        cli.cli_animate(animate_args(src, tmp_path / "x.mp4"))
    with pytest.raises(ShiwaError, match="fps"):
        cli.cli_animate(animate_args(src, tmp_path / "x.mp4", fps=0.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]


def test_cli_animate_real_timeline_file(tmp_path, fake_rig):
    timeline = pytest.importorskip("shiwa.anim.timeline", reason="the timeline module is not in this tree yet")
    from PIL import Image

    from shiwa.render import cli

    tl = timeline.Timeline([timeline.Keyframe(0.0, {}), timeline.Keyframe(1.0, {"surprise": 1.0})])
    src = timeline.save_timeline(tl, tmp_path / "t.json")
    out = tmp_path / "t.gif"
    assert cli.cli_animate(animate_args(src, out, fps=4.0)) == 0
    with Image.open(out) as im:
        assert im.n_frames == len(tl.sample(4.0)) == len(fake_rig.calls)
    values = [c[0].get("surprise", 0.0) for c in fake_rig.calls]
    assert values[0] == 0.0 and values[-1] == pytest.approx(1.0)
    assert all(b >= a for a, b in zip(values, values[1:]))


def test_cli_animate_real_capture_files(tmp_path, fake_rig):
    pytest.importorskip("shiwa.anim.capture", reason="the capture reader is not in this tree yet")
    pytest.importorskip("shiwa.anim.timeline", reason="the timeline reader is not in this tree yet")
    from PIL import Image

    from shiwa.render import cli

    csv = tmp_path / "take.csv"
    rows = ["time,jawOpen,head_yaw,head_pitch,head_roll"] + [f"{i / 10:.2f},{i / 10:.2f},0.0,0.0,0.0" for i in range(11)]
    csv.write_text("\n".join(rows) + "\n")
    assert cli.cli_animate(animate_args(csv, tmp_path / "c.gif", fps=5.0)) == 0
    with Image.open(tmp_path / "c.gif") as im:
        assert im.n_frames == 6  # 0 .. 1 s at 5 fps
    np.testing.assert_allclose([c[0].get("jawOpen", 0.0) for c in fake_rig.calls], [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    # a plain JSON capture is not a timeline: read as a capture
    js = tmp_path / "take.json"
    js.write_text('{"fps": 10, "frames": [{"jawOpen": 0.2}, {"jawOpen": 0.4}, {"jawOpen": 0.6}]}')
    fake_rig.calls.clear()
    assert cli.cli_animate(animate_args(js, tmp_path / "j.gif", fps=10.0)) == 0
    np.testing.assert_allclose([c[0]["jawOpen"] for c in fake_rig.calls], [0.2, 0.4, 0.6])


def test_write_videos_shares_one_stream(tmp_path):
    import imageio.v2 as imageio
    from PIL import Image

    from shiwa.render.video import write_videos

    seen = []

    def gen():
        for i, f in enumerate(frames(9)):
            seen.append(i)
            yield f

    mp4, gif = write_videos(gen(), {tmp_path / "a.mp4": 1, tmp_path / "a.gif": 3}, fps=30, progress=False)
    assert seen == list(range(9))  # each frame rendered once
    reader = imageio.get_reader(mp4, format="FFMPEG")
    try:
        assert reader.count_frames() == 9
        assert reader.get_meta_data()["fps"] == pytest.approx(30, rel=0.01)
    finally:
        reader.close()
    with Image.open(gif) as im:
        assert im.n_frames == 3  # frames 0, 3, 6
        assert im.info["duration"] == 100  # 10 fps
        im.seek(2)
        third = np.asarray(im.convert("RGB"))
    ref = list(frames(9))[6]
    assert np.abs(third.astype(int) - ref).mean() < 4


def test_write_videos_all_or_nothing(tmp_path):
    from shiwa.render.video import write_videos

    a, b = tmp_path / "a.mp4", tmp_path / "b.gif"
    a.write_bytes(b"old a")

    def failing():
        yield from frames(3)
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        write_videos(failing(), {a: 1, b: 2}, fps=10, progress=False)
    assert a.read_bytes() == b"old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mp4"]


@pytest.mark.parametrize(
    ("targets", "match"),
    [
        ({}, "at least one"),
        ({"x.mp4": 0}, "stride"),
        ({"x.mp4": 1.5}, "stride"),
        ({"x.webm": 1}, r"\.mp4 or \.gif"),
    ],
)
def test_write_videos_refuses(tmp_path, targets, match):
    from shiwa.render.video import write_videos

    with pytest.raises(ShiwaError, match=match):
        write_videos(frames(2), {tmp_path / k: v for k, v in targets.items()}, fps=10, progress=False)
    with pytest.raises(ShiwaError, match="distinct"):
        (tmp_path / "sub").mkdir(exist_ok=True)
        write_videos(frames(2), {tmp_path / "x.gif": 1, tmp_path / "sub" / ".." / "x.gif": 2}, fps=10, progress=False)
