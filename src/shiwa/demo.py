"""``shiwa demo`` (``make demo``): the built-in head performs neutral -> surprise -> anger ->
happiness -> neutral (about 8 s, wrinkles forming and fading with the paper's eq. 6 timing),
written as MP4, GIF and .glb, together with the paper's figures."""

from __future__ import annotations

import time
from pathlib import Path

DEMO_FPS = 30.0
GIF_FPS = 15.0


def run_demo(out="out", *, fps: float = DEMO_FPS, size=(640, 640)) -> dict[str, Path]:
    """Write the demo's files into ``out``; return them by kind."""
    from .anim.timeline import demo_timeline
    from .export.gltf import export_gltf
    from .face.rig import default_rig
    from .figures import write_figures
    from .render.offscreen import render
    from .render.video import write_video

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}

    figures = write_figures(out / "figures")
    for p in figures:
        written[p.stem] = Path(p)

    rig = default_rig()
    timeline = demo_timeline()

    def frames(rate: float):
        for frame in timeline.sample(rate):
            vertices, normals = rig.evaluate_with_normals(
                frame.controls, n_s=frame.n_s, n_t=frame.n_t, head=frame.head
            )
            yield render(vertices, rig.faces, normals, view="three-quarter", size=size)

    n_mp4 = len(timeline.sample(fps))
    written["mp4"] = write_video(frames(fps), out / "demo.mp4", fps=fps, n_frames=n_mp4)
    n_gif = len(timeline.sample(GIF_FPS))
    written["gif"] = write_video(frames(GIF_FPS), out / "demo.gif", fps=GIF_FPS, n_frames=n_gif)
    written["glb"] = Path(export_gltf(rig, out / "demo.glb", animation=timeline, fps=fps))
    return written


def cli_demo(args) -> int:
    start = time.perf_counter()
    written = run_demo(args.out)
    print("shiwa demo wrote:")
    for kind, path in written.items():
        print(f"  {kind:>6}  {path}")
    print(f"in {time.perf_counter() - start:.0f} s.")
    print("See it live in the browser:  uv run shiwa serve   then open http://127.0.0.1:8765/")
    return 0
