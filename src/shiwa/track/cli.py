"""``shiwa track VIDEO --out capture.json``: a face in a video becomes shiwa controls, offline,
on the CPU.

The video's first ``--calibrate`` seconds with a face are read first, for the person's neutral
(and with ``--calibrate-turns`` the seconds after them, the resting face turning:
``calibration_samples``); then every frame is tracked from the start (``TrackingSession``:
MediaPipe's face mesh, the expression solver, the One-Euro filter per channel group) and written
as a capture (``TakeWriter``: plain JSON with the head pose; frames without a face are gaps).
``--preview out.mp4`` also writes the video side by side with the re-created face.
``--camera [/dev/videoN]`` records a camera's face instead (``track_camera``), until
``--seconds`` or Ctrl-C.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

from ..atomic import check_writable
from ..errors import ShiwaError

__all__ = ["add_track_command", "cli_track", "load_solver", "track_video", "track_camera"]


def add_track_command(sub, rig_args) -> None:
    p = sub.add_parser("track", help="track the face in a video into a capture file (ARKit controls and head pose)")
    p.add_argument("video", nargs="?", help="a video file ffmpeg reads (.mp4, .mov, .mkv, .webm, ...)")
    p.add_argument("--camera", nargs="?", const="/dev/video0", metavar="DEVICE",
                   help="record from a camera instead (default /dev/video0) until --seconds or Ctrl-C")
    p.add_argument("--seconds", type=float, metavar="S", help="with --camera: how long to record (after calibration)")
    p.add_argument("--out", required=True, help="the capture to write (.json: the plain JSON capture of docs/formats.md)")
    p.add_argument("--preview", metavar="MP4", help="also write the video side by side with the re-created face")
    p.add_argument("--calibrate", type=float, default=1.0, metavar="SECONDS",
                   help="seconds from the first face that set the person's neutral (default 1; 0: none)")
    add_turns_argument(p)
    p.add_argument("--no-filter", action="store_true", help="write the solver's values unfiltered (no One-Euro)")
    p.add_argument("--min-confidence", type=float, default=0.0,
                   help="solutions less confident than this count as no face (default 0: keep all)")
    add_fov_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    rig_args(p)


CAMERA_FOV_Y = 50.0
"""Degrees: the vertical field of view assumed for a camera (``--camera``) unless ``--fov``
says otherwise; a typical webcam's (40-60)."""


def add_fov_argument(p) -> None:
    p.add_argument("--fov", type=float, metavar="DEGREES",
                   help="the camera's vertical field of view, for undoing its perspective (default: 20, shiwa's "
                        f"render camera, for a video file; {CAMERA_FOV_Y:g} for --camera; 0: weak perspective)")


def add_turns_argument(p) -> None:
    p.add_argument("--calibrate-turns", type=float, default=0.0, metavar="SECONDS",
                   help="seconds after the neutral in which the resting face turns slowly left, right, up and "
                        "down: the tracker's change of the face's shape with the head's turn is measured there "
                        "and taken off (default 0: none; 5-10 s, turning 10-20 degrees each way)")


def check_fov(fov) -> float:
    """``--fov``: degrees in [0, 180) (0: weak perspective)."""
    import math

    if isinstance(fov, bool) or not (isinstance(fov, (int, float)) and math.isfinite(fov) and 0.0 <= fov < 180.0):
        raise ShiwaError(f"--fov: expected degrees in [0, 180), got {fov!r}")
    return float(fov)


def load_solver(fov: float | None = None):
    """The expression solver on its default canonical-face basis. ``fov``: the camera's
    vertical field of view, degrees (0: weak perspective; None: the solver's default, shiwa's
    render camera)."""
    from .solver import ExpressionSolver

    solver = ExpressionSolver()
    if fov is not None:
        fov = check_fov(fov)
        solver.fov_y = None if fov == 0 else fov
    return solver


def _tracker():
    from .tracker import FaceTracker

    return FaceTracker(video=True, iris=True)


def track_video(video, out, *, solver=None, calibrate: float = 1.0, turns: float = 0.0, filtered: bool = True,
                min_confidence: float = 0.0, preview=None, rig=None, progress: bool = True) -> dict:
    """Track ``video`` (a ``VideoFile``) into the capture ``out``; with ``preview`` (a path)
    also the side-by-side video of ``rig``; ``turns``: the seconds after the neutral's in
    which the resting face turns (``ExpressionSolver.calibrate_turns``). Returns a summary:
    frames, tracked, gaps, calibration samples, turn samples, paths."""
    from tqdm import tqdm

    from .session import TrackingSession, calibration_samples, check_seconds
    from .take import TakeWriter

    calibrate = check_seconds(calibrate)
    turns = check_seconds(turns, "--calibrate-turns")
    if turns > 0 and calibrate == 0:
        raise ShiwaError("--calibrate-turns: expected a neutral to measure the turns from (--calibrate > 0), got --calibrate 0")
    solver = load_solver() if solver is None else solver
    samples, turning = [], []
    if calibrate > 0:
        with _tracker() as tracker, contextlib.closing(video.frames()) as frames:
            samples, turning = calibration_samples(frames, tracker, calibrate, turns)
    with _tracker() as tracker:
        session = TrackingSession(tracker, solver, filtered=filtered, min_confidence=min_confidence)
        session.calibrate(samples, turning)
        take = TakeWriter(out, names=session.names, fps=video.fps, video=video.label)
        shower = None
        if preview is not None:
            from .preview import PreviewRenderer

            shower = PreviewRenderer(rig, video.size)
        bar = tqdm(total=video.expected_frames, desc=f"tracking {video.label}", unit="frame", disable=not progress)

        def tracked_frames():
            with contextlib.closing(video.frames()) as frames:
                for f in frames:
                    t = session.step(f)
                    take.add(t.time, t.controls, t.head)
                    bar.update(1)
                    if shower is not None:
                        yield shower.frame(f.image, t)

        try:
            with bar:
                if shower is None:
                    for _ in tracked_frames():
                        pass
                else:
                    from ..render.video import write_video

                    write_video(tracked_frames(), preview, fps=video.fps, n_frames=video.expected_frames, progress=False)
        except BaseException:
            take.abort()
            raise
        take.close()
    return {"frames": take.total, "tracked": take.tracked, "gaps": len(take.gaps), "calibration": len(samples),
            "turns": len(turning), "out": Path(out), "preview": None if preview is None else Path(preview)}


def track_camera(camera, out, *, solver=None, calibrate: float = 1.0, turns: float = 0.0, filtered: bool = True,
                 min_confidence: float = 0.0, seconds: float | None = None, progress: bool = True) -> dict:
    """Track ``camera`` (a ``Camera``) into the capture ``out`` until ``seconds`` have been
    recorded or Ctrl-C. The first ``calibrate`` seconds with a face set the neutral (and the
    ``turns`` seconds after them the turn calibration) and are not part of the take, whose
    time 0 is the first frame after them. The newest frame is tracked
    whenever the last one is done (``LatestFrames``): a slow CPU gives fewer frames, never late
    ones."""
    from tqdm import tqdm

    from .session import TrackingSession, check_seconds
    from .take import TakeWriter
    from .video import LatestFrames

    calibrate = check_seconds(calibrate)
    turns = check_seconds(turns, "--calibrate-turns")
    if turns > 0 and calibrate == 0:
        raise ShiwaError("--calibrate-turns: expected a neutral to measure the turns from (--calibrate > 0), got --calibrate 0")
    limit = None if seconds is None else check_seconds(seconds, "--seconds")
    solver = load_solver() if solver is None else solver
    samples, turning, start, t0 = [], [], None, None
    with _tracker() as tracker, LatestFrames(camera.frames()) as frames:
        session = TrackingSession(tracker, solver, filtered=filtered, min_confidence=min_confidence)
        take = TakeWriter(out, names=session.names, fps=camera.fps, video=camera.label)
        bar = tqdm(desc=f"tracking {camera.label}", unit="frame", disable=not progress)
        try:
            with bar:
                while (f := frames.get()) is not None:
                    if calibrate > 0 and (start is None or f.time - start < calibrate + turns):
                        lm = tracker.track(f.image)
                        if lm is not None:
                            start = f.time if start is None else start
                            (samples if f.time - start < calibrate else turning).append(lm)
                        bar.set_postfix_str(f"calibrating: {len(samples)} faces at rest" if not turning else
                                            f"calibrating: turn your head slowly ({len(turning)} faces)")
                        continue
                    if t0 is None:
                        session.calibrate(samples, turning)
                        t0 = f.time
                        bar.set_postfix_str("")
                    if limit is not None and f.time - t0 > limit:
                        break
                    t = session.step(f)
                    take.add(t.time - t0, t.controls, t.head)
                    bar.update(1)
        except KeyboardInterrupt:
            pass  # Ctrl-C ends the take; what was recorded is kept
        except BaseException:
            take.abort()
            raise
        skipped = frames.dropped
        take.close()
    return {"frames": take.total, "tracked": take.tracked, "gaps": len(take.gaps), "calibration": len(samples),
            "turns": len(turning), "skipped": skipped, "out": Path(out), "preview": None}


def cli_track(args) -> int:
    from .video import VideoFile

    out = check_writable(args.out, what="capture")
    if out.suffix.lower() != ".json":
        raise ShiwaError(f"--out: expected a capture path ending in .json, got {str(out)!r}")
    preview = None
    if args.preview is not None:
        preview = check_writable(args.preview, what="preview")
        if preview.suffix.lower() != ".mp4":
            raise ShiwaError(f"--preview: expected a video path ending in .mp4, got {str(preview)!r}")
        if preview.resolve() == out.resolve():
            raise ShiwaError("--preview: expected a path other than --out's")
    if preview is None and (args.mesh is not None or args.landmarks is not None):
        raise ShiwaError("--mesh/--landmarks: expected with --preview (the rig the preview drives), got no --preview")
    if (args.video is None) == (args.camera is None):
        raise ShiwaError(f"expected a video file or --camera, got {'both' if args.video else 'neither'}")
    if args.seconds is not None and args.camera is None:
        raise ShiwaError("--seconds: expected with --camera (a video file is tracked whole)")
    if args.fov is not None:
        check_fov(args.fov)
    if args.camera is not None:
        from .video import Camera

        if preview is not None:
            raise ShiwaError("--preview: expected with a video file; a camera's take is tracked live (render it "
                             "afterwards with shiwa animate)")
        camera = Camera(args.camera)
        _tracker().close()
        s = track_camera(camera, out, solver=load_solver(CAMERA_FOV_Y if args.fov is None else args.fov), calibrate=args.calibrate, turns=args.calibrate_turns,
                         filtered=not args.no_filter, min_confidence=args.min_confidence, seconds=args.seconds,
                         progress=not args.quiet)
        print(f"shiwa track: {camera.label}: {s['frames']} frames, a face in {s['tracked']} ({s['gaps']} "
              f"gap{'' if s['gaps'] == 1 else 's'}, {s['skipped']} skipped while tracking), neutral from "
              f"{s['calibration']} frames -> {s['out']}", file=sys.stderr)
        return 0
    video = VideoFile(args.video)
    _tracker().close()  # a missing track extra fails here, before any work
    rig = None
    if preview is not None:
        from ..render.cli import load_rig

        rig = load_rig(args.mesh, args.landmarks, getattr(args, "quality", None))
    solver = load_solver(args.fov)
    s = track_video(video, out, solver=solver, calibrate=args.calibrate, turns=args.calibrate_turns, filtered=not args.no_filter,
                    min_confidence=args.min_confidence, preview=preview, rig=rig, progress=not args.quiet)
    cal = f"neutral from {s['calibration']} frames" if s["calibration"] else "no calibration"
    if s["turns"]:
        cal += f", turns from {s['turns']} ({solver.turns.describe()})"
    print(f"shiwa track: {video.label}: {s['frames']} frames at {video.fps:g} fps, a face in {s['tracked']} "
          f"({s['gaps']} gap{'' if s['gaps'] == 1 else 's'}), {cal} -> {s['out']}" + (f", {s['preview']}" if preview else ""), file=sys.stderr)
    return 0
