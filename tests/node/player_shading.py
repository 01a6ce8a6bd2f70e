"""Render the demo's peaks three ways, side by side, for docs/export.md (run by hand):
shiwa's own frame (exact normals), the lean .glb ``shiwa demo`` writes as three.js plays it
(its positions and its morph-normal shading normals with the corrective targets, from
load.mjs --normals), and the same without the NORMAL deltas (load.mjs --rest-normals: how a stock player showed the file before). All three are
drawn by shiwa's renderer, so only the normals differ.

    .venv/bin/python tests/node/player_shading.py OUT.png [low|medium|high]

(default: the demo's own level of detail, ``shiwa.demo.GLB_QUALITY``)
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from shiwa.anim.timeline import demo_timeline
from shiwa.export.gltf import export_gltf
from shiwa.export.layout import vertex_layout
from shiwa.render.cli import opaque_faces, rig_camera, rig_colors
from shiwa.render.offscreen import render
from shiwa.rig.build import default_rig

NODE = Path(__file__).resolve().parent
PEAKS = {"surprise": 2.0, "anger": 3.8, "happiness": 5.6}
FPS, TILE = 30.0, 360


def three(path: Path, times: list[float], tmp: Path, *extra: str) -> tuple[np.ndarray, np.ndarray]:
    subprocess.run(["node", str(NODE / "load.mjs"), str(path), "--times", ",".join(map(repr, times)),
                    "--out", str(tmp / "r.json"), "--bin", str(tmp / "p.bin"), "--normals", str(tmp / "n.bin"), *extra],
                   check=True)
    p = np.fromfile(tmp / "p.bin", np.float32).reshape(len(times), -1, 3)
    n = np.fromfile(tmp / "n.bin", np.float32).reshape(len(times), -1, 3)
    return p.astype(np.float64), n.astype(np.float64)


def main(out: str, quality: str | None = None) -> None:
    from shiwa.demo import GLB_QUALITY

    rig = default_rig(quality or GLB_QUALITY)
    layout = vertex_layout(rig)
    rig_rows = layout.mesh_index  # rig vertex r is file vertex mesh_index[r]
    times = list(PEAKS.values())
    frames = demo_timeline().sample(FPS)
    faces, colors = opaque_faces(rig), rig_colors(rig)
    cam = rig_camera(rig, view="three-quarter", size=(TILE, TILE))
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        path = export_gltf(rig, tmp / "demo.glb", animation=demo_timeline(), fps=FPS, positions="int16", viewer_data=False)
        pos, nrm = three(path, times, tmp)
        _, old = three(path, times, tmp, "--rest-normals")
    sheet = Image.new("RGB", (3 * TILE, len(times) * TILE), (24, 26, 30))
    draw = ImageDraw.Draw(sheet)
    for k, (peak, t) in enumerate(PEAKS.items()):
        f = frames[int(round(t * FPS))]
        x, n = rig.evaluate_with_normals(dict(f.controls), n_s=f.n_s, n_t=f.n_t, head=f.head)
        panels = [("shiwa", x, n), ("three.js, NORMAL deltas + correctives", pos[k][rig_rows], nrm[k][rig_rows]),
                  ("three.js, rest normals (before)", pos[k][rig_rows], old[k][rig_rows])]
        for j, (label, v, nn) in enumerate(panels):
            img = render(v, faces, nn, size=(TILE, TILE), camera=cam, colors=colors, cull_back=True)
            sheet.paste(Image.fromarray(img), (j * TILE, k * TILE))
            draw.text((j * TILE + 8, k * TILE + 6), f"{peak}: {label}", fill=(235, 235, 235))
    sheet.save(out)
    print(out)


if __name__ == "__main__":
    main(*sys.argv[1:])
