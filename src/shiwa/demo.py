"""``shiwa demo`` (``make demo``): the built-in head performs neutral -> surprise -> anger ->
happiness -> neutral (about 8 s, wrinkles forming and fading with the paper's eq. 6 timing),
written as MP4, GIF and .glb (and a meshopt-compressed .glb), together with the paper's figures."""

from __future__ import annotations

import time
from pathlib import Path

DEMO_FPS = 30.0
GIF_FPS = 15.0
GLB_QUALITY = "medium"
"""The built-in head's level of detail in the demo's .glb files. Players draw the fine furrows
from the wrinkle maps and the morph normals, so the "medium" head (59 k vertices: 16-bit
indices) shades as the "high" one does there (docs/export.md, "How a player shades it") at a
quarter of the bytes; the video and the pictures use the "high" head."""


def run_demo(out="out", *, fps: float = DEMO_FPS, size=(640, 640)) -> dict[str, Path]:
    """Write the demo's files into ``out``; return them by kind."""
    from .anim.timeline import demo_timeline
    from .errors import ExportError
    from .export.gltf import export_gltf
    from .rig.build import default_rig
    from .figures import write_figures
    from .render.cli import render_frames
    from .render.video import write_videos

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}

    for p in write_figures(out / "figures"):
        written[Path(p).stem] = Path(p)

    rig = default_rig()
    timeline = demo_timeline()
    frames = timeline.sample(fps)
    # One camera for the whole clip; each frame rendered once, the GIF takes every other one.
    step = max(1, round(fps / GIF_FPS))
    mp4, gif = write_videos(
        render_frames(rig, frames, view="three-quarter", size=size),
        {out / "demo.mp4": 1, out / "demo.gif": step},
        fps=fps,
        n_frames=len(frames),
    )
    written["mp4"], written["gif"] = Path(mp4), Path(gif)
    # for glTF players: the head at GLB_QUALITY, lean (positions on a 10 um grid, no data only
    # shiwa's viewer reads, which `shiwa serve` exports for itself)
    player = default_rig(GLB_QUALITY)
    lean = {"positions": "int16", "viewer_data": False}
    written["glb"] = Path(export_gltf(player, out / "demo.glb", animation=timeline, fps=fps, **lean))
    try:  # the same file with EXT_meshopt_compression, where the encoder is installed
        written["glb_z"] = Path(export_gltf(player, out / "demo.meshopt.glb", animation=timeline, fps=fps, compress=True, **lean))
    except ExportError:
        pass
    written["sheet"] = write_expression_sheet(rig, out / "expressions.png")
    return written


SHEET = ("neutral", "happiness", "sadness", "surprise", "anger", "fear", "disgust")


def write_expression_sheet(rig, path, *, tile: int = 384, view: str = "three-quarter") -> Path:
    """One PNG with the rest face and the six emotion presets side by side, labelled."""
    import numpy as np
    from PIL import Image, ImageDraw

    from .frame import Frame
    from .render.cli import render_frames
    from .render.offscreen import save_png

    frames = [Frame({} if name == "neutral" else {name: 1.0}) for name in SHEET]
    sheet = Image.new("RGB", (tile * 4, tile * 2), (24, 26, 30))
    draw = ImageDraw.Draw(sheet)
    for k, (name, image) in enumerate(zip(SHEET, render_frames(rig, frames, view=view, size=(tile, tile)))):
        x, y = (k % 4) * tile, (k // 4) * tile
        sheet.paste(Image.fromarray(image), (x, y))
        draw.text((x + 10, y + 8), name, fill=(235, 235, 235))
    return save_png(np.asarray(sheet), path)


def cli_demo(args) -> int:
    start = time.perf_counter()
    written = run_demo(args.out)
    print("shiwa demo wrote:")
    for kind, path in written.items():
        print(f"  {kind:>6}  {path}")
    print(f"in {time.perf_counter() - start:.0f} s.")
    print("See it live in the browser:  make serve   (or: shiwa serve), then open http://127.0.0.1:8765/")
    return 0
