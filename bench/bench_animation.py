"""The demo sequence (``demo_timeline()``, about 8 s at 30 fps) end to end.

Frames per second of:

- ``evaluate``: ``FaceRig.evaluate_with_normals`` for every frame (controls resolved, muscle and
  wrinkle morphs, joints, normals);
- ``evaluate+render``: the same plus the offscreen render (moderngl on EGL/llvmpipe, or the
  matplotlib fallback) of each frame at 640x640, three-quarter view, as ``shiwa demo`` does;
- ``export``: ``export_gltf`` of the rig with the sequence baked (frames baked per second of
  export time, file writing included);
- ``obj frames``: ``write_frames`` of OBJ files (frames per second).

Each figure is also given as a multiple of real time (the timeline's own 30 fps), the baseline
that matters for a live use.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

FPS = 30.0


def _fps(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def main(quick: bool = False) -> dict:
    from shiwa.anim.timeline import demo_timeline
    from shiwa.export.frames import write_frames
    from shiwa.export.gltf import export_gltf
    from shiwa.rig.build import default_rig
    from shiwa.render.cli import render_frames

    quality = "medium" if quick else "high"
    rig = default_rig(quality)
    frames = demo_timeline().sample(FPS)
    n_render = 30 if quick else 90  # a part of the clip: rendering dominates and is steady
    results: dict = {"quality": quality, "vertices": int(len(rig.rest_vertices)), "frames": len(frames)}

    rig.evaluate_with_normals(frames[len(frames) // 3].controls)  # warm caches
    t0 = time.perf_counter()
    for f in frames:
        rig.evaluate_with_normals(f.controls, n_s=f.n_s, n_t=f.n_t, head=f.head)
    results["evaluate_fps"] = _fps(len(frames), time.perf_counter() - t0)

    subset = frames[:: max(1, len(frames) // n_render)][:n_render]
    stream = render_frames(rig, subset, view="three-quarter", size=(640, 640))
    next(stream)  # the context and the camera are made once
    t0 = time.perf_counter()
    n = 1 + sum(1 for _ in stream)
    results["evaluate_render_fps"] = _fps(n - 1, time.perf_counter() - t0)

    timeline = demo_timeline()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = export_gltf(rig, Path(tmp) / "demo.glb", animation=timeline, fps=FPS)
        dt = time.perf_counter() - t0
        results["export_seconds"] = dt
        results["export_fps"] = _fps(len(frames), dt)
        results["glb_megabytes"] = Path(path).stat().st_size / 1e6
        few = frames[:10]
        t0 = time.perf_counter()
        write_frames(rig, few, Path(tmp) / "obj", fmt="obj")
        results["obj_frames_fps"] = _fps(len(few), time.perf_counter() - t0)

    for key in ("evaluate_fps", "evaluate_render_fps", "export_fps", "obj_frames_fps"):
        results[key.replace("_fps", "_x_realtime")] = results[key] / FPS
    for key, value in results.items():
        print(f"  {key:>26}: {value:.3f}" if isinstance(value, float) else f"  {key:>26}: {value}")
    return results
