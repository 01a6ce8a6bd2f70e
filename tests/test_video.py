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
