"""The wrinkle maps' picture (docs/wrinkles.md): a baked map, and a coarse head shaded with and
without them.

Left, the face part of the first packed normal map (``wrinkle_maps.pack``) of the built-in
head. Right, the head in two expressions (the brows raised; a smile with the eyes narrowed),
each twice: with the mesh's own normals (the folded mesh, shaded at its resolution), and with
the frame's normals without the folds tilted per pixel by the maps blended at the frame's time
weights (``wrinkle_maps.blend_maps``), as the viewer and an engine's material shade them.
Positions are the same in both: shiwa's frame.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..atomic import atomic_path

__all__ = ["wrinkle_map_figure", "EXPRESSIONS"]

EXPRESSIONS = (("brows raised", {"surprise": 1.0}), ("smile", {"happiness": 1.0, "eyeSquintLeft": 1.0,
                                                                  "eyeSquintRight": 1.0}))


def _upper_face_camera(landmarks):
    from ..render.camera import Camera

    top, chin = np.asarray(landmarks["forehead_top"]), np.asarray(landmarks["upper_lip"])
    target = 0.55 * top + 0.45 * chin
    distance = 0.55
    eye = target + np.array([0.25, 0.12, 1.0]) / np.linalg.norm([0.25, 0.12, 1.0]) * distance
    half = 0.6 * float(np.linalg.norm(top - chin))
    return Camera(eye=eye, target=target, up=np.array([0.0, 1.0, 0.0]), fov_y=float(np.degrees(2 * np.arctan(half / distance))))


def wrinkle_map_figure(path, *, quality: str = "low", size: int = 1024, pixels: int = 420) -> Path:
    """Write the picture to ``path`` (PNG, atomically); return the path."""
    from PIL import Image, ImageDraw

    from ..mesh import vertex_normals
    from ..render.offscreen import render
    from ..rig.albedo_texture import albedo_texture
    from ..rig.build import default_rig
    from .wrinkle_maps import blend_maps, pack, rig_wrinkle_maps

    rig = default_rig(quality)
    maps = rig_wrinkle_maps(rig, size=size)
    packed = pack(maps)
    rt = rig.runtime
    bare = replace(rt, wrinkles=())
    faces = np.asarray(rig.faces)
    cam = _upper_face_camera(rig.landmarks)
    albedo = albedo_texture(rig, size)
    from ..materials import Material, Surface

    tmp_png = Path(str(path) + ".albedo.png")
    from .albedo_texture import srgb8

    Image.fromarray(srgb8(albedo)).save(tmp_png)
    surface = Surface(faces, uv=rig.surface.uv, face_material=np.zeros(len(faces), dtype=np.int64),
                      materials=(Material("skin", texture=tmp_png, defined=True),))
    panels = []
    try:
        for label, controls in EXPRESSIONS:
            act = rig.activations(controls)
            x = rt.evaluate(act)
            weights = {w.name: w.time_weight(w.activation(act)) for w in rt.wrinkles}
            plain = render(x, faces, vertex_normals(x, faces), camera=cam, size=(pixels, pixels), surface=surface)
            mapped = render(x, faces, vertex_normals(bare.evaluate(act), faces), camera=cam, size=(pixels, pixels),
                            surface=surface, detail=blend_maps(maps, weights))
            panels.append((label, plain, mapped))
    finally:
        tmp_png.unlink(missing_ok=True)
    crop = packed.normals[0][int(0.2 * size):int(0.75 * size), int(0.28 * size):int(0.72 * size)]
    crop = np.asarray(Image.fromarray(crop).resize((int(pixels * crop.shape[1] / crop.shape[0]) * 2, 2 * pixels)))
    w = crop.shape[1] + 2 * pixels
    sheet = Image.new("RGB", (w, 2 * pixels + 24), (255, 255, 255))
    sheet.paste(Image.fromarray(crop), (0, 24))
    draw = ImageDraw.Draw(sheet)
    draw.text((6, 4), f"wrinkle_normal_0 (face, {size} px map)", fill=(0, 0, 0))
    for row, (label, plain, mapped) in enumerate(panels):
        y = 24 + row * pixels
        sheet.paste(Image.fromarray(plain), (crop.shape[1], y))
        sheet.paste(Image.fromarray(mapped), (crop.shape[1] + pixels, y))
        draw.text((crop.shape[1] + 6, y + 4), f"{label}: mesh normals", fill=(255, 255, 255))
        draw.text((crop.shape[1] + pixels + 6, y + 4), f"{label}: with wrinkle maps", fill=(255, 255, 255))
    draw.text((crop.shape[1] + 6, 4), f"built-in head '{quality}' ({len(rig.rest_vertices):,} vertices)", fill=(0, 0, 0))
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        sheet.save(tmp, format="PNG")
    return path
