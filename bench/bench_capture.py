"""``shiwa track``'s whole chain on the CPU, video file to capture file: frames per second,
against the face tracker alone in the same process (``bench_track`` times the tracker and the
solver themselves, and the solver's accuracy).

A video of the built-in head (640x480, 30 fps, the jaw opening and a smile; ``--quick``: 320x240)
is rendered once, then timed:

- ``decode``: reading its frames (ffmpeg through imageio-ffmpeg), nothing else;
- ``tracker``: decode + MediaPipe's face mesh with irises (``FaceTracker``): the baseline;
- ``chain``: decode + tracker + the expression solver + the One-Euro filter + the capture
  written (``TrackingSession`` and ``TakeWriter``, as ``shiwa track`` without calibration);
- ``solver``, ``filter``: their own share per frame, timed inside the chain.

Reported: each stage's frames per second (the best of the repeats), and the chain's cost as a
ratio to the tracker's. Targets: the chain within 2x of the tracker alone (the solver and the
filter cost no more than the tracking), and >= 30 frames per second at 640x480 (a camera's
rate: live sending keeps up without skipping) on the machine it runs on.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np


def _video(folder: Path, size, fps: int, seconds: float) -> Path:
    from shiwa.frame import Frame
    from shiwa.render.cli import load_rig, render_frames
    from shiwa.render.video import write_video

    poses = [Frame({}), Frame({"jawOpen": 0.3}), Frame({"jawOpen": 0.6}),
             Frame({"mouthSmileLeft": 0.8, "mouthSmileRight": 0.8}), Frame({"browInnerUp": 0.8})]
    pictures = list(render_frames(load_rig(), poses, size=size))
    n = int(seconds * fps)
    order = [(i * len(poses)) // n for i in range(n)]  # each pose held in turn
    path = folder / "bench_capture.mp4"
    write_video([pictures[k] for k in order], path, fps=fps, progress=False)
    return path


def _time_decode(video) -> float:
    t = time.perf_counter()
    n = sum(1 for _ in video.frames())
    return (time.perf_counter() - t) / n


def _time_tracker(video) -> float:
    from shiwa.track.tracker import FaceTracker

    with FaceTracker() as tracker, contextlib.closing(video.frames()) as frames:
        t, n = time.perf_counter(), 0
        for f in frames:
            tracker.track(f.image)
            n += 1
        return (time.perf_counter() - t) / n


def _time_chain(video, solver, out: Path) -> dict:
    from shiwa.track.session import TrackingSession
    from shiwa.track.take import TakeWriter
    from shiwa.track.tracker import FaceTracker

    spent = {"solver": 0.0, "filter": 0.0}

    class Timed:
        def __init__(self, inner, key):
            self.inner, self.key = inner, key

        def __getattr__(self, name):
            fn = getattr(self.inner, name)
            if name not in ("solve", "filter"):
                return fn

            def timed(*a, **k):
                t = time.perf_counter()
                try:
                    return fn(*a, **k)
                finally:
                    spent[self.key] += time.perf_counter() - t
            return timed

    solver.reset()
    with FaceTracker() as tracker, contextlib.closing(video.frames()) as frames:
        session = TrackingSession(tracker, Timed(solver, "solver"))
        session.filter = Timed(session.filter, "filter")
        with TakeWriter(out, names=session.names, fps=video.fps) as take:
            t, n = time.perf_counter(), 0
            for f in frames:
                r = session.step(f)
                take.add(r.time, r.controls, r.head)
                n += 1
            total = time.perf_counter() - t
    return {"chain": total / n, "solver": spent["solver"] / n, "filter": spent["filter"] / n, "frames": n,
            "found": session.found}


def main(quick: bool = False) -> dict:
    from shiwa.track.cli import load_solver
    from shiwa.track.video import VideoFile

    size = (320, 240) if quick else (640, 480)
    repeats = 2 if quick else 3
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        video = VideoFile(_video(folder, size, 30, 1.0 if quick else 3.0))
        solver = load_solver()
        best: dict[str, float] = {}
        found = frames = 0
        for _ in range(repeats):
            times = {"decode": _time_decode(video), "tracker": _time_tracker(video)}
            chain = _time_chain(video, solver, folder / "take.json")
            found, frames = chain["found"], chain["frames"]
            times.update({k: chain[k] for k in ("chain", "solver", "filter")})
            for k, v in times.items():
                best[k] = min(best.get(k, np.inf), v)
    fps = {k: 1.0 / v for k, v in best.items()}
    ratio = best["chain"] / best["tracker"]
    print(f"{size[0]}x{size[1]}, {frames} frames, a face found in {found}")
    for k in ("decode", "tracker", "chain"):
        print(f"  {k:8s} {best[k] * 1e3:7.2f} ms/frame  {fps[k]:7.1f} frames/s")
    for k in ("solver", "filter"):
        print(f"  {k:8s} {best[k] * 1e3:7.2f} ms/frame  (inside the chain)")
    print(f"  chain / tracker: {ratio:.2f}x (target <= 2); chain: {fps['chain']:.1f} frames/s (target >= 30)")
    return {"size": list(size), "frames": frames, "found": found, "ms_per_frame": {k: v * 1e3 for k, v in best.items()},
            "chain_fps": fps["chain"], "chain_over_tracker": ratio,
            "targets_met": {"chain_over_tracker<=2": ratio <= 2.0, "chain_fps>=30": fps["chain"] >= 30.0}}


if __name__ == "__main__":
    main()
