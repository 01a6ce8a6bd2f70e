"""What the renderers draw of a mesh's look (``shiwa.materials.Surface``): the vertex list
with a copy of each vertex per extra UV on a seam (``materials.split_seams``), the faces in
draw groups, one per material (opaque ones first, then the blended shells), each with its
base colour, texture and alpha.

The albedo of a point is ``base.rgb * texture.rgb`` times the per-vertex albedo, where the
per-vertex albedo is the caller's ``colors`` (or the skin material's colour) for materials no
library defines, and white for the user's own materials (their ``Kd`` is their albedo) unless
``colors`` were given outright. Alpha is ``base.a * texture.a``. An albedo map (an image over
the UVs, such as a rig's baked ``rig.albedo_texture``) is the texture of the faces whose
material no library defines, in place of per-vertex colours.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MeshError
from ..materials import Surface, split_seams

__all__ = ["DrawGroup", "DrawList", "draw_list", "load_texture"]


@dataclass(frozen=True)
class DrawGroup:
    """Faces ``start:start + count`` of the draw list, one material."""

    start: int
    count: int
    base: tuple[float, float, float, float]  # linear RGBA
    own: bool  # the material's own albedo (white per-vertex albedo)
    texture: Path | np.ndarray | None  # a file, or an (S, S, 3|4) linear image (an albedo map)
    blended: bool


@dataclass(frozen=True, eq=False)
class DrawList:
    """vertices, normals : (N, 3); albedo : (N, 3) or (3,); uv : (N, 2) (OBJ convention) or
    None; faces : (F, 3) sorted by group; groups : the draw groups in draw order."""

    vertices: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    uv: np.ndarray | None
    faces: np.ndarray
    groups: tuple[DrawGroup, ...]


def draw_list(vertices, faces, normals, albedo, surface: Surface | None, *, colors_given: bool,
              albedo_map: np.ndarray | None = None) -> DrawList:
    """The draw list of a validated mesh (``faces (F, 3)``) and its surface (over the same
    faces, or None: one group of the default look). ``albedo_map``: the texture of the groups
    whose material no library defines (needs the surface's UVs)."""
    if surface is None:
        return DrawList(vertices, normals, albedo, None, faces, (DrawGroup(0, len(faces), (1.0, 1.0, 1.0, 1.0), False, None, False),))
    if not isinstance(surface, Surface):
        raise MeshError(f"expected surface as a shiwa.materials.Surface, got {type(surface).__name__}")
    if surface.faces.shape != faces.shape or not np.array_equal(surface.faces, faces):
        raise MeshError(f"expected a surface over the faces drawn ({faces.shape}), got one over {surface.faces.shape}")
    v, n, a, uv = vertices, normals, albedo, None
    if surface.uv is not None:
        faces, source, uv = split_seams(faces, surface.uv, len(vertices))
        v, n = vertices[source], normals[source]
        a = albedo[source] if albedo.ndim == 2 else albedo
    rows, groups, start = [], [], 0
    for m, r in surface.material_groups():
        mat = None if m < 0 else surface.materials[m]
        mapped = albedo_map if uv is not None else None
        if mat is None:
            groups.append(DrawGroup(start, len(r), (1.0, 1.0, 1.0, 1.0), False, mapped, False))
        else:
            base = mat.base_color if mat.defined else (1.0, 1.0, 1.0, mat.base_color[3])
            texture = (mat.texture if mat.defined else mapped) if uv is not None else None
            groups.append(DrawGroup(start, len(r), base, mat.defined and not colors_given, texture, mat.blended))
        rows.append(r)
        start += len(r)
    return DrawList(v, n, a, uv, faces[np.concatenate(rows)], tuple(groups))


def load_texture(path: Path) -> np.ndarray:
    """(H, W, 4) float32 RGBA in [0, 1] of a texture file, rows from the image's top; colour
    channels decoded from sRGB to linear (glTF's and Blender's reading of a colour texture)."""
    from PIL import Image

    with Image.open(path) as img:
        rgba = np.asarray(img.convert("RGBA"), dtype=np.float32) / 255.0
    rgb = rgba[..., :3]
    rgba[..., :3] = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return rgba
