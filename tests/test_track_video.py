"""Frames of video files and cameras (ffmpeg through imageio-ffmpeg), the latest-frame
reader, and the take writer."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from shiwa.anim.capture import load_capture
from shiwa.errors import ShiwaError
from shiwa.track.take import TakeWriter
from shiwa.track.video import Camera, LatestFrames, VideoError, VideoFile, VideoFrame


@pytest.fixture(scope="module")
def ramp(tmp_path_factory):
    """A 12-frame 10 fps video whose frame i is grey level 20 i."""
    import imageio.v3 as iio

    path = tmp_path_factory.mktemp("video") / "ramp.mp4"
    frames = np.stack([np.full((48, 64, 3), 20 * i, np.uint8) for i in range(12)])
    iio.imwrite(path, frames, fps=10, codec="libx264", macro_block_size=1)
    return path


def test_frames_times_and_metadata(ramp):
    v = VideoFile(ramp)
    assert v.fps == pytest.approx(10.0) and v.size == (64, 48) and v.expected_frames == 12
    frames = list(v.frames())
    assert [f.index for f in frames] == list(range(12))
    assert [f.time for f in frames] == pytest.approx([i / 10 for i in range(12)])
    levels = [float(f.image.mean()) for f in frames]
    np.testing.assert_allclose(levels, [20 * i for i in range(12)], atol=3.0)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8


def test_realtime_plays_at_the_videos_rate(ramp):
    start = time.monotonic()
    n = sum(1 for _ in VideoFile(ramp).frames(realtime=True))
    assert n == 12 and time.monotonic() - start >= 11 / 10 - 0.02


def test_bad_files_and_cameras(tmp_path):
    with pytest.raises(VideoError, match="does not exist"):
        VideoFile(tmp_path / "missing.mp4")
    with pytest.raises(VideoError, match="not a file"):
        VideoFile(tmp_path)
    text = tmp_path / "a.mp4"
    text.write_text("hello\n")
    with pytest.raises(VideoError, match="cannot read as one"):
        VideoFile(text)
    with pytest.raises(VideoError, match="no such device"):
        Camera("/dev/video987")
    with pytest.raises(VideoError, match="not a device"):
        Camera(str(text))
    with pytest.raises(VideoError, match="cannot read as one"):
        Camera("/dev/null")  # a device, but not a v4l2 camera
    assert issubclass(VideoError, ShiwaError)


def test_latest_frames_skip_for_a_slow_consumer():
    def source():
        for i in range(40):
            time.sleep(0.005)
            yield VideoFrame(np.zeros((2, 2, 3), np.uint8), i, i * 0.005)

    taken = []
    with LatestFrames(source()) as frames:
        while (f := frames.get(timeout=5)) is not None:
            taken.append(f.index)
            time.sleep(0.03)
    assert taken == sorted(taken) and taken[-1] == 39  # newest first, the last one never lost
    assert frames.read == 40 and frames.dropped == 40 - len(taken) > 0


def test_latest_frames_hand_over_a_source_error_and_stop_on_close():
    def broken():
        yield VideoFrame(np.zeros((2, 2, 3), np.uint8), 0, 0.0)
        raise VideoError("the camera went away")

    with LatestFrames(broken()) as frames:
        assert frames.get(timeout=5) is not None
        with pytest.raises(VideoError, match="went away"):
            frames.get(timeout=5)
    stop = threading.Event()

    def endless():
        i = 0
        while not stop.is_set():
            yield VideoFrame(np.zeros((2, 2, 3), np.uint8), i, i / 100)
            i += 1
            time.sleep(0.01)

    frames = LatestFrames(endless())
    assert frames.get(timeout=5) is not None
    frames.close()
    assert not frames._thread.is_alive()
    stop.set()


def test_take_round_trip_with_gaps(tmp_path):
    out = tmp_path / "take.json"
    names = ("jawOpen", "eyeBlinkLeft")
    with TakeWriter(out, names=names, fps=30, video="v.mp4") as take:
        take.add(0 / 30, None)  # the take starts with a gap
        take.add(1 / 30, {"jawOpen": 0.25, "eyeBlinkLeft": 0.0}, (0.1, 0.0, -0.1))
        take.add(2 / 30, None)
        take.add(3 / 30, None)
        take.add(4 / 30, {"jawOpen": 1.0, "eyeBlinkLeft": 0.5}, (0.0, 0.2, 0.0))
    raw = json.loads(out.read_text())
    assert raw["gaps"] == [[0.0, 0.0], [pytest.approx(2 / 30, abs=1e-6), pytest.approx(0.1, abs=1e-6)]]
    assert raw["frames_total"] == 5 and raw["frames_tracked"] == 2 and raw["video"] == "v.mp4"
    assert raw["frames"][0]["time"] == pytest.approx(1 / 30, abs=1e-6)
    cap = load_capture(out)
    assert cap.fps == 30 and cap.times.tolist() == pytest.approx([0.0, 0.1])  # the clock starts at the first face
    assert cap.values[:, cap.names.index("jawOpen")].tolist() == [0.25, 1.0]
    np.testing.assert_allclose(cap.head, [[0.1, 0.0, -0.1], [0.0, 0.2, 0.0]])


def test_take_errors_leave_the_target_alone(tmp_path):
    out = tmp_path / "take.json"
    out.write_text("older")
    with pytest.raises(ShiwaError, match="ending in .json"):
        TakeWriter(tmp_path / "take.csv", names=("jawOpen",), fps=30)
    with pytest.raises(ShiwaError, match="fps"):
        TakeWriter(out, names=("jawOpen",), fps=0)
    take = TakeWriter(out, names=("jawOpen",), fps=30)
    take.add(0.0, {"jawOpen": 0.5})
    with pytest.raises(ShiwaError, match="increasing"):
        take.add(0.0, {"jawOpen": 0.5})
    with pytest.raises(ShiwaError, match="none for"):
        take.add(0.1, {"mouthClose": 0.5})
    with pytest.raises(ShiwaError, match=r"in \[0, 1\]"):
        take.add(0.2, {"jawOpen": 1.5})
    with pytest.raises(ShiwaError, match="head"):
        take.add(0.3, {"jawOpen": 0.5}, (0.0, 9.0, 0.0))
    take.abort()
    assert out.read_text() == "older"
    with pytest.raises(ShiwaError, match="closed"):
        take.add(0.4, {"jawOpen": 0.5})
    empty = TakeWriter(out, names=("jawOpen",), fps=30)
    empty.add(0.0, None)
    with pytest.raises(ShiwaError, match="at least one frame"):
        empty.close()
    assert out.read_text() == "older" and [p.name for p in tmp_path.iterdir()] == ["take.json"]


def test_animate_export_and_send_read_a_take_as_a_capture(tmp_path):
    """The loaders of `shiwa animate` / `export --capture` and of `shiwa send FILE` take it."""
    from shiwa.live.replay import load_replay
    from shiwa.render.cli import load_performance

    out = tmp_path / "take.json"
    with TakeWriter(out, names=("jawOpen", "mouthSmileLeft"), fps=10) as take:
        for i in range(6):
            take.add(i / 10, None if i in (2, 3) else {"jawOpen": i / 10, "mouthSmileLeft": 0.5}, (0.0, 0.05 * i, 0.0))
    frames = load_performance(out)  # a .json is tried as a timeline first: this one is not
    assert len(frames) == 6 and frames[1].controls["jawOpen"] == pytest.approx(0.1)
    # the gap's two output frames show the nearest tracked frames (1 and 4)
    assert [frames[i].controls["jawOpen"] for i in (2, 3)] == pytest.approx([0.1, 0.4])
    perf = load_replay(out)
    assert set(perf.names) == {"jawOpen", "mouthSmileLeft"} and perf.head is not None
    assert perf.times.tolist() == pytest.approx([0.0, 0.1, 0.4, 0.5])  # nothing sent in the gap


def test_camera_frames_are_timed_by_their_arrival(monkeypatch):
    """A camera's frames through the same ffmpeg path, with ffmpeg's test source paced at 20 fps
    standing in for a v4l2 device (none is present on test machines)."""
    from shiwa.track import video as V

    real_open = V._open
    asked = []

    def lavfi(source, input_params, output_params, what):
        asked.append((source, input_params))
        return real_open("testsrc=size=64x48:rate=20,realtime", ["-f", "lavfi"], ["-frames:v", "10"], what)

    monkeypatch.setattr(V, "_open", lavfi)
    cam = Camera("/dev/null", size=(64, 48), fps=20)  # a character device, as a camera is
    assert asked[0] == ("/dev/null", ["-f", "v4l2", "-framerate", "20", "-video_size", "64x48"])
    assert cam.size == (64, 48) and cam.fps == pytest.approx(20) and cam.label == "/dev/null"
    got = list(cam.frames())
    assert len(got) == 10 and got[0].time == 0.0 and got[0].image.shape == (48, 64, 3)
    times = np.array([f.time for f in got])
    assert np.all(np.diff(times) >= 0) and times[-1] >= 0.3  # paced: about 9 intervals of 50 ms
    assert len(asked) == 2  # checked when made, opened afresh for the frames
    with pytest.raises(VideoError, match="frame rate"):
        Camera("/dev/null", fps=0)
