"""A test video for the "send my face" page: shiwa's built-in head, rendered by shiwa, as a
YUV4MPEG2 (.y4m) file that headless chromium plays as its fake camera
(--use-fake-device-for-media-stream --use-file-for-fake-video-capture=FILE).

The face holds neutral (looking to its own left for a while: ``GAZE``), opens its jaw, holds it
open, and closes it again; the camera loops the file. The schedule (seconds, jawOpen, gaze) is
printed as JSON on the last line, so the test knows what the face did.

    python face_video.py OUT.y4m [--fps 10] [--size 640x480]
    python face_video.py OUT.y4m --turning   # the resting face, its head turning (``TURN``)
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def jaw_at(t: float, period: float) -> float:
    """jawOpen at time ``t`` (s): 0 for the first 40 % of the period, a 10 % ramp up, open for
    40 %, a 10 % ramp down."""
    u = (t % period) / period
    if u < 0.4:
        return 0.0
    if u < 0.5:
        return (u - 0.4) / 0.1
    if u < 0.9:
        return 1.0
    return 1.0 - (u - 0.9) / 0.1


GAZE = {"eyeLookOutLeft": 1.0, "eyeLookInRight": 1.0}
"""The look of the gazing frames: both eyes turned to the subject's left."""


def gaze_at(t: float, period: float) -> float:
    """1 while the closed face looks to its left (15 % to 35 % of the period), else 0."""
    u = (t % period) / period
    return 1.0 if 0.15 <= u < 0.35 else 0.0


TURN = {"yaw": 12.0, "pitch": 9.0, "yaw_period": 3.0, "pitch_period": 2.0, "period": 6.0}
"""``--turning``: the resting face's head, yaw and pitch in degrees, each a sine of its period
(s); the file loops after ``period`` seconds, a whole number of both."""


def head_at(t: float) -> tuple[float, float, float]:
    """(yaw, pitch, roll) radians of the turning head at ``t`` s."""
    yaw = TURN["yaw"] * np.sin(2 * np.pi * t / TURN["yaw_period"])
    pitch = TURN["pitch"] * np.sin(2 * np.pi * t / TURN["pitch_period"] + 0.7)
    return (float(np.radians(yaw)), float(np.radians(pitch)), 0.0)


def rgb_to_i420(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB (H, W even) -> one I420 frame (BT.601, studio range), as y4m's C420
    expects: the Y plane, then U and V at half resolution."""
    x = rgb.astype(np.float32)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    y = 16 + 0.257 * r + 0.504 * g + 0.098 * b
    u = 128 - 0.148 * r - 0.291 * g + 0.439 * b
    v = 128 + 0.439 * r - 0.368 * g - 0.071 * b
    def half(p):
        return 0.25 * (p[0::2, 0::2] + p[1::2, 0::2] + p[0::2, 1::2] + p[1::2, 1::2])
    planes = [y, half(u), half(v)]
    return b"".join(np.clip(np.rint(p), 0, 255).astype(np.uint8).tobytes() for p in planes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--fps", type=int, default=10)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--period", type=float, default=4.0, help="seconds of one close-open-close cycle")
    ap.add_argument("--turning", action="store_true",
                    help="the resting face with its head turning (TURN), in place of the jaw and the look")
    ap.add_argument("--landmarks", action="store_true",
                    help="also track the closed and the open face in Python (shiwa.track.tracker) and print their points")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    if w % 2 or h % 2:
        raise SystemExit(f"expected an even WIDTHxHEIGHT, got {args.size}")

    from shiwa.frame import Frame
    from shiwa.render.cli import load_rig, render_frames

    rig = load_rig()
    if args.turning:
        n = int(round(TURN["period"] * args.fps))
        heads = [head_at(i / args.fps) for i in range(n)]
        with open(args.out, "wb") as f:
            f.write(f"YUV4MPEG2 W{w} H{h} F{args.fps}:1 Ip A1:1 C420\n".encode())
            for img in render_frames(rig, [Frame({}, head=hd) for hd in heads], size=(w, h)):
                f.write(b"FRAME\n")
                f.write(rgb_to_i420(np.ascontiguousarray(np.asarray(img)[..., :3])))
        print(json.dumps({"fps": args.fps, "frames": n, "turn": TURN}))
        return 0
    n = int(round(args.period * args.fps))
    times = [i / args.fps for i in range(n)]
    jaw = [jaw_at(t, args.period) for t in times]
    gaze = [gaze_at(t, args.period) for t in times]
    frames = [Frame({"jawOpen": j, **{k: g * v for k, v in GAZE.items()}}) for j, g in zip(jaw, gaze)]
    keep = {jaw.index(0.0): "closed", jaw.index(1.0): "open", gaze.index(1.0): "looking"} if args.landmarks else {}
    kept = {}
    with open(args.out, "wb") as f:
        f.write(f"YUV4MPEG2 W{w} H{h} F{args.fps}:1 Ip A1:1 C420\n".encode())
        for i, img in enumerate(render_frames(rig, frames, size=(w, h))):
            rgb = np.ascontiguousarray(np.asarray(img)[..., :3])
            f.write(b"FRAME\n")
            f.write(rgb_to_i420(rgb))
            if i in keep:
                kept[keep[i]] = rgb
    out = {"fps": args.fps, "period": args.period, "frames": n, "jawOpen": jaw, "gaze": gaze, "look": GAZE}
    if kept:
        from shiwa.track.tracker import FaceTracker

        with FaceTracker(video=False, iris=False) as tracker:  # the 468-point model the page runs
            for name, rgb in kept.items():
                found = tracker.track(rgb)
                out[name] = None if found is None else found.points.round(3).tolist()
        # the irises of the face looking straight and to its left (Python's 478-point model), to compare
        # the page's iris points with
        with FaceTracker(video=False, iris=True) as tracker:
            for name in ("closed", "looking"):
                found = tracker.track(kept[name])
                out[f"{name}_irises"] = None if found is None or not found.has_iris else found.points[468:].round(3).tolist()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
