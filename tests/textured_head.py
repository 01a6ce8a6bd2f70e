"""A textured head written to disk as a user would bring it: the built-in head (low quality)
in centimetres with +Z up (the face toward -Y), cylindrical UVs with a seam at the back of
the head, an MTL with a textured skin, plain eyes and a see-through veil over the left eye
(an extra shell of its own vertices), and a PNG texture with a green band across the
forehead (so a render can tell the texture is drawn)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

SKIN_TEXEL = (200, 150, 130)
BAND_TEXEL = (40, 190, 60)
BAND = (0.72, 0.84)  # the band's rows, in OBJ v (0 at the image's bottom)


@dataclass
class TexturedHead:
    obj: Path
    mtl: Path
    texture: Path
    landmarks: dict[str, np.ndarray]  # mesh frame (cm, Z up)
    vertices: np.ndarray  # (V, 3) as written, cm
    faces: np.ndarray  # (F, 3) 0-based
    uv: np.ndarray  # (F, 3, 2) corner UVs as written
    material: np.ndarray  # (F,) 0 skin, 1 eyes, 2 veil
    n_head: int  # vertices of the head before the veil's


def to_mesh(p):
    """Rig frame (m, Y up, face toward +Z) -> this file's frame (cm, Z up, face toward -Y)."""
    p = np.asarray(p, dtype=np.float64)
    return 100.0 * np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def write_textured_head(folder) -> TexturedHead:
    from PIL import Image

    from shiwa.head.builtin import builtin_head

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    head = builtin_head("low")
    v = np.asarray(head.vertices, dtype=np.float64)
    f = np.asarray(head.faces, dtype=np.int64)
    eye = np.zeros(len(v), dtype=bool)
    for side in ("left", "right"):
        eye[head.parts[f"eyeball_{side}"]] = True
    material = np.where(eye[f].all(axis=1), 1, 0)
    # the veil: the front of the left eyeball, copied 1.5 mm out
    centre = np.asarray(head.landmarks["eye_center_left"], dtype=np.float64)
    ball = np.asarray(head.parts["eyeball_left"])
    in_ball = np.zeros(len(v), dtype=bool)
    in_ball[ball] = True
    front = in_ball.copy()
    front[ball] = v[ball, 2] > centre[2]
    veil_faces = f[front[f].all(axis=1)]
    used = np.unique(veil_faces)
    new_index = np.full(len(v), -1)
    new_index[used] = len(v) + np.arange(len(used))
    d = v[used] - centre
    veil_v = centre + d * (1.0 + 0.0015 / np.linalg.norm(d, axis=1, keepdims=True))
    n_head = len(v)
    v = np.concatenate([v, veil_v])
    f = np.concatenate([f, new_index[veil_faces]])
    material = np.concatenate([material, np.full(len(veil_faces), 2)])
    # cylindrical UVs about the vertical axis, the seam behind the head
    ymin, ymax = v[:, 1].min(), v[:, 1].max()
    u = np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5
    w = (v[:, 1] - ymin) / (ymax - ymin)
    uv = np.stack([u[f], w[f]], axis=2)
    wraps = np.ptp(uv[:, :, 0], axis=1) > 0.5
    uv[wraps, :, 0] = np.where(uv[wraps, :, 0] < 0.5, uv[wraps, :, 0] + 1.0, uv[wraps, :, 0])
    uv = np.round(uv, 6)  # what the file holds

    img = np.empty((64, 64, 3), dtype=np.uint8)
    img[:] = SKIN_TEXEL
    rows = np.arange(64)
    v_of_row = 1.0 - (rows + 0.5) / 64  # OBJ v of each image row (row 0 at the top)
    img[(v_of_row >= BAND[0]) & (v_of_row <= BAND[1])] = BAND_TEXEL
    texture = folder / "textures" / "skin.png"
    texture.parent.mkdir(exist_ok=True)
    Image.fromarray(img).save(texture)
    mtl = folder / "head.mtl"
    mtl.write_text("# a textured test head\nnewmtl skin\nKd 1 1 1\nmap_Kd textures/skin.png\n\n"
                   "newmtl eyes\nKd 0.8 0.78 0.75\n\nnewmtl veil\nKd 0.9 0.9 1.0\nd 0.35\n")
    mv = to_mesh(v)
    lines = ["# textured test head", "mtllib head.mtl"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mv]
    lines += [f"vt {a:.6f} {b:.6f}" for a, b in uv.reshape(-1, 2)]
    names = ("skin", "eyes", "veil")
    current = None
    for k, (tri, m) in enumerate(zip(f + 1, material)):
        if m != current:
            lines.append(f"usemtl {names[m]}")
            current = m
        t = 3 * k + 1
        lines.append(f"f {tri[0]}/{t} {tri[1]}/{t + 1} {tri[2]}/{t + 2}")
    obj = folder / "head.obj"
    obj.write_text("\n".join(lines) + "\n")
    lm = {k: to_mesh(p) for k, p in head.landmarks.items()}
    return TexturedHead(obj, mtl, texture, lm, np.round(mv, 6), f, uv, material, n_head)
