"""Textures a rig with UVs adds to its glTF file: the wrinkle maps and the albedo texture.

The wrinkle maps (``rig.wrinkle_maps``: each region's fold at weight 1 as a tangent-space
normal map with a mask) go in as PNG images: ``wrinkle_normal_<k>`` (RGB, glTF's tangent
space, OpenGL +Y), each holding the regions whose masks do not meet, and ``wrinkle_mask_<m>``
(RGBA, channel ``c`` the mask of region ``4 m + c``). No material samples them (glTF has one
normal texture per material, and the blend by live weights is the player's); the
``SHIWA_rig`` extension's ``wrinkleMaps`` entry says which texture holds which region, the
morph target whose weight drives it, its drivers and the controls that move it. The albedo
texture (``rig.albedo_texture``) becomes the skin material's base colour texture, in place of
the per-vertex COLOR_0.

``write_map_pngs`` writes the same images (and the albedo) to a folder with a JSON index, for
engines wired by hand.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..errors import ExportError

__all__ = ["MAP_ENCODING", "png_bytes", "wrinkle_map_images", "maps_metadata", "write_map_pngs", "region_controls",
           "check_map_size"]

MAP_ENCODING = ("tangent-space normal, glTF / MikkTSpace frame (T along +U, B = N x T along -V of TEXCOORD_0, "
                "OpenGL +Y), RGB = (n + 1) / 2; masks: one region per channel, 0 or 1")


def check_map_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 64 <= size <= 4096 or size & (size - 1):
        raise ExportError(f"expected a wrinkle map size as a power of two in [64, 4096], got {size!r}")
    return int(size)


def png_bytes(pixels: np.ndarray) -> bytes:
    """uint8 (H, W, 3 or 4) pixels as PNG bytes (maximum zlib compression)."""
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(pixels)).save(out, format="PNG", optimize=True)
    return out.getvalue()


def region_controls(drivers: dict) -> dict[str, float]:
    """Each control (``controls.CONTROL_MAP``) that moves the region, with the region's
    activation from that control alone at 1: ``sum(driver weight * actuator coefficient)``
    (before the clip to [0, 1])."""
    from ..runtime.controls import CONTROL_MAP

    out = {}
    for name, row in CONTROL_MAP.items():
        t = sum(float(w) * float(row.get(m, 0.0)) for m, w in drivers.items())
        if t != 0.0:
            out[name] = round(t, 6)
    return out


def wrinkle_map_images(rig, size: int, *, progress: bool = False):
    """The packed maps (``rig.wrinkle_maps.PackedMaps``) of a rig with UVs and regions."""
    from ..rig.wrinkle_maps import pack, rig_wrinkle_maps

    return pack(rig_wrinkle_maps(rig, size=size, progress=progress))


def maps_metadata(packed, normal_textures: list, mask_textures: list, targets: dict, shape: dict, size: int) -> dict:
    """The extension's ``wrinkleMaps`` entry (texture indices of this file, or file names);
    ``shape``: region -> (n_s the map was baked at, n_t)."""
    regions = []
    for e in packed.entries:
        regions.append({
            "region": e["region"],
            "target": targets.get(e["region"]),
            "normal": int(e["normal"]),
            "mask": [int(e["mask"][0]), int(e["mask"][1])],
            "drivers": e["drivers"],
            "controls": region_controls(e["drivers"]),
            "n_s": float(shape[e["region"]][0]),
            "n_t": float(shape[e["region"]][1]),
        })
    return {"size": int(size), "texCoord": 0, "encoding": MAP_ENCODING, "normals": normal_textures,
            "masks": mask_textures, "regions": regions}


def write_map_pngs(rig, folder, *, size: int = 1024, albedo: bool = True, progress: bool = False) -> list[Path]:
    """Write ``wrinkle_normal_<k>.png``, ``wrinkle_mask_<m>.png``, ``albedo.png`` (with
    ``albedo`` and a rig that names its parts), ``wrinkle_maps.json`` (the extension's
    ``wrinkleMaps`` entry with file names for textures and target names) and the Blender
    script that wires them (``blender_wrinkle_maps.py``) into ``folder``; return the paths."""
    size = check_map_size(size)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    packed = wrinkle_map_images(rig, size, progress=progress)
    paths, normals, masks = [], [], []
    for k, img in enumerate(packed.normals):
        paths.append(write_atomic(folder / f"wrinkle_normal_{k}.png", png_bytes(img)))
        normals.append(paths[-1].name)
    for m, img in enumerate(packed.masks):
        paths.append(write_atomic(folder / f"wrinkle_mask_{m}.png", png_bytes(img)))
        masks.append(paths[-1].name)
    rt = rig.runtime
    targets = {w.name: f"wrinkle_{w.name}" for w in rt.wrinkles}
    meta = maps_metadata(packed, normals, masks, targets, {w.name: (w.n_s, w.n_t) for w in rt.wrinkles}, size)
    if albedo:
        from ..rig.albedo import rig_albedo

        if rig_albedo(rig) is not None:
            from ..rig.albedo_texture import albedo_texture, srgb8

            paths.append(write_atomic(folder / "albedo.png", png_bytes(srgb8(albedo_texture(rig, size)))))
            meta["albedo"] = paths[-1].name
    paths.append(write_atomic(folder / "wrinkle_maps.json", (json.dumps(meta, indent=1) + "\n").encode()))
    script = Path(__file__).with_name("blender_wrinkle_maps.py")
    paths.append(write_atomic(folder / script.name, script.read_bytes()))
    return paths
