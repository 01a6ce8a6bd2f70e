"""Wrinkle maps: each region's fold at full weight as a tangent-space normal map, with a mask.

Production faces shade fine wrinkles with normal maps blended in by the expression; here they
are derived from the homotopy instead of painted. For every texel of the face's UV layout
(``texels.rasterize``: its triangle and barycentric weights), the texel's rest point ``x`` and
unit normal ``N`` (the triangle's vertex normals interpolated) go through the region's chart
exactly as a mesh vertex does (``wrinkles.chart_field``: contours, eq. 8 blend between them,
eq. 5 with the region's ``n_s``), giving the fold's offset along the normal at t = 1, ``h``
(metres: the radial part of ``D(n_s)``; a region's time weight ``R(t; n_t)`` of eq. 6 scales it
at run time). The folded surface ``x + h N`` has the normal ``normalize(N - grad h)``, with
``grad h`` the surface gradient of ``h`` (central differences across texels, through each
triangle's UV Jacobian). So the fold is sampled at the texture's resolution, not the mesh's:
on the built-in head at 1024 texels a texel is about 0.33 mm, and a 0.3 mm furrow shows on a
mesh whose triangles are several millimetres wide.

The skin's slide along the chart (``shift``, tangential, about 1 mm) is left out: it moves
the surface within itself and turns its normal by about shift / radius (under a degree).

Tangent space is glTF's (MikkTSpace's convention, OpenGL +Y): ``T`` the direction of
increasing U made perpendicular to ``N``, ``B = N x T`` (increasing V in the OBJ convention:
up in the image), ``N`` the interpolated vertex normal; the stored normal is
``(n . T, n . B, n . N)``, encoded in 8 bits as ``(n + 1) / 2``. Outside its mask a region's
map is flat, (0, 0, 1).

A region's mask is 1 on the texels whose triangle lies in the region (all three vertices
among the region's, ``WrinkleField.indices``) where the chart's window is non-zero, else 0:
it says where the region's weight applies. Regions with disjoint masks share a normal map
(``pack``); the masks go four to an RGBA texture.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..blend import blend
from ..errors import ShiwaError
from ..mesh import vertex_normals
from ..runtime.fields import WrinkleField
from .texels import TexelMap, fill_gaps, rasterize

__all__ = ["RegionMap", "WrinkleMaps", "PackedMaps", "bake_wrinkle_maps", "rig_wrinkle_maps", "pack", "blend_maps",
           "encode_normals", "decode_normals", "tangent_frames", "DEFAULT_SIZE"]

DEFAULT_SIZE = 1024


@dataclass(frozen=True, eq=False)
class RegionMap:
    """One region's map. name, drivers : as its ``WrinkleField``; normal : (size, size, 3)
    float32 unit tangent-space normals (flat outside the mask); mask : (size, size) float32
    in {0, 1}; height : (size, size) float32 the fold's offset at t = 1 (m), 0 outside."""

    name: str
    drivers: dict
    normal: np.ndarray
    mask: np.ndarray
    height: np.ndarray


@dataclass(frozen=True, eq=False)
class WrinkleMaps:
    """Every region's map over one texel layout. texels : the ``TexelMap``; regions : in
    the rig's region order."""

    size: int
    texels: TexelMap
    regions: tuple[RegionMap, ...]

    def region(self, name: str) -> RegionMap:
        for r in self.regions:
            if r.name == name:
                return r
        raise ShiwaError(f"expected a region among {[r.name for r in self.regions]}, got {name!r}")


def tangent_frames(vertices, faces, uv, texels: TexelMap, rows, normals) -> tuple[np.ndarray, ...]:
    """``(T, B, N, J)`` at the texels ``rows`` (a boolean mask): unit tangent frames (k, 3)
    each and the UV Jacobian ``J (k, 3, 2)`` (dP/dU, dP/dV, metres per unit UV) of the
    texel's triangle. ``normals`` : (V, 3) the vertex normals to interpolate."""
    f = texels.face[rows]
    tri = np.asarray(vertices)[np.asarray(faces)[f]]
    t_uv = np.asarray(uv)[f]
    e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]], axis=-1)  # (k, 3, 2)
    d = np.stack([t_uv[:, 1] - t_uv[:, 0], t_uv[:, 2] - t_uv[:, 0]], axis=-1)  # (k, 2, 2)
    jac = e @ np.linalg.inv(d)  # dP/d(U, V)
    n = texels.interpolate(faces, normals, rows)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    t = jac[:, :, 0] - np.sum(jac[:, :, 0] * n, axis=1, keepdims=True) * n
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-20)
    b = np.cross(n, t)
    return t, b, n, jac


def _gradient(height: np.ndarray, valid: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """dh/dU and dh/dV (OBJ V, up) on the texel grid: central differences where both
    neighbours are valid, one-sided where one is, 0 where neither."""
    out = []
    for axis, sign in ((1, 1.0), (0, -1.0)):  # columns: +U; rows run down: -V
        hp = np.roll(height, -1, axis=axis)
        hm = np.roll(height, 1, axis=axis)
        vp = np.roll(valid, -1, axis=axis)
        vm = np.roll(valid, 1, axis=axis)
        edge = [slice(None)] * 2
        edge[axis] = -1
        vp[tuple(edge)] = False
        edge[axis] = 0
        vm[tuple(edge)] = False
        both = vp & vm
        g = np.where(both, 0.5 * (hp - hm), np.where(vp, hp - height, np.where(vm, height - hm, 0.0)))
        out.append(sign * size * np.where(valid, g, 0.0))
    return out[0], out[1]


def bake_wrinkle_maps(vertices, faces, uv, landmarks, regions: Sequence[WrinkleField], *, size: int = DEFAULT_SIZE,
                      scale: float = 1.0, params=None, progress: bool = False) -> WrinkleMaps:
    """Bake every region of ``regions`` (the fields fitted to this mesh) over its UV layout.

    vertices : (V, 3) m, rig frame; faces : (F, 3); uv : (F, 3, 2) corner UVs (OBJ
    convention); landmarks : the rig's (at least ``wrinkles.REQUIRED_LANDMARKS``); scale,
    params : as the regions were fitted with (``fit_wrinkle_regions``).
    """
    from tqdm import tqdm

    from .charts import build_charts
    from .wrinkles import _check_params, check_landmarks, chart_field

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape != (len(f), 3, 2):
        raise ShiwaError(f"expected corner UVs of shape {(len(f), 3, 2)}, got {uv.shape}")
    normals = vertex_normals(v, f)
    texels = rasterize(uv, size)
    charts = {c.name: (c, rp) for c, rp in build_charts(v, normals, check_landmarks(landmarks),
                                                       _check_params(params), float(scale))}
    out = []
    for field in tqdm(regions, desc="wrinkle maps", disable=not progress, leave=False):
        if field.name not in charts:
            raise ShiwaError(f"expected a chart for region {field.name!r}, got charts for {sorted(charts)}")
        chart, rp = charts[field.name]
        out.append(_bake_region(v, f, uv, normals, texels, field, chart, rp, chart_field))
    return WrinkleMaps(int(size), texels, tuple(out))


def _bake_region(v, f, uv, normals, texels: TexelMap, field: WrinkleField, chart, rp, chart_field) -> RegionMap:
    n_tex = texels.size
    member = np.zeros(len(v), dtype=bool)
    member[field.indices] = True
    weight = np.ones(len(v))
    weight[field.indices] = field.weight
    inside = member[f].all(axis=1)
    region = texels.covered & inside[np.maximum(texels.face, 0)]
    normal = np.zeros((n_tex, n_tex, 3), dtype=np.float32)
    normal[..., 2] = 1.0
    mask = np.zeros((n_tex, n_tex), dtype=np.float32)
    height = np.zeros((n_tex, n_tex), dtype=np.float32)
    if not region.any():
        return RegionMap(field.name, dict(field.drivers), normal, mask, height)
    rows, cols = np.nonzero(region)
    r0, r1 = max(rows.min() - 2, 0), min(rows.max() + 3, n_tex)
    c0, c1 = max(cols.min() - 2, 0), min(cols.max() + 3, n_tex)
    box = np.zeros((n_tex, n_tex), dtype=bool)
    box[r0:r1, c0:c1] = True
    sel = box & texels.covered
    x = texels.interpolate(f, v, sel)
    t, b, nrm, jac = tangent_frames(v, f, uv, texels, sel, normals)
    wf = chart_field(chart, x, nrm, rp)
    r = blend(wf.v, field.n_s, order=field.order, check=False)
    radial = (wf.target_lo + r * (wf.target_hi - wf.target_lo) - wf.rest_offset) * texels.interpolate(f, weight, sel)
    window = chart.window(x, nrm)
    sub = (slice(r0, r1), slice(c0, c1))
    valid = sel[sub]

    def uv_derivatives(values):
        """d/dU and d/dV of per-texel ``values (k, ...)`` (in sel's order), same shape each."""
        flat = values.reshape(len(values), -1)
        du, dv = np.empty_like(flat), np.empty_like(flat)
        for j in range(flat.shape[1]):
            grid = np.zeros((n_tex, n_tex))
            grid[sel] = flat[:, j]
            gu, gv = _gradient(grid[sub], valid, n_tex)
            du[:, j], dv[:, j] = gu[valid], gv[valid]
        return du.reshape(values.shape), dv.reshape(values.shape)

    h_u, h_v = uv_derivatives(radial)
    s_u, s_v = uv_derivatives(wf.shift)
    # The folded skin as a map of the rest skin's own points: x -> x + shift(x) + h(x) N(x).
    # Its tangents in the rest tangent plane (the facet's tilt projected out, so the
    # interpolated normal stays the reference) plus the fold's and the slide's derivatives.
    def tangential(a):
        return a - np.sum(a * nrm, axis=1, keepdims=True) * nrm

    t_u = tangential(jac[:, :, 0] + s_u) + h_u[:, None] * nrm
    t_v = tangential(jac[:, :, 1] + s_v) + h_v[:, None] * nrm
    folded = np.cross(t_u, t_v)
    folded /= np.linalg.norm(folded, axis=1, keepdims=True)
    ts = np.stack([np.sum(folded * t, axis=1), np.sum(folded * b, axis=1), np.sum(folded * nrm, axis=1)], axis=-1)
    keep = region[sel] & (window > 0)
    idx = tuple(a[keep] for a in np.nonzero(sel))
    normal[idx] = ts[keep]
    mask[idx] = 1.0
    height[idx] = radial[keep]
    return RegionMap(field.name, dict(field.drivers), normal, mask, height)


def rig_wrinkle_maps(rig, *, size: int = DEFAULT_SIZE, progress: bool = False) -> WrinkleMaps:
    """The wrinkle maps of a ``FaceRig`` whose surface has UVs (the built-in head's own
    layout, or a user's mesh's, carried through refinement): its regions, fitted as
    ``build_rig`` fits them."""
    from .landmarks import TYPICAL_EYE_DISTANCE

    surface = getattr(rig, "surface", None)
    if surface is None or surface.uv is None:
        raise ShiwaError("expected a rig whose surface has UVs (corner texture coordinates), got one without")
    lm = rig.landmarks
    d = float(np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                             - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"])))
    return bake_wrinkle_maps(rig.rest_vertices, rig.faces, surface.uv, lm, rig.runtime.wrinkles, size=size,
                             scale=d / TYPICAL_EYE_DISTANCE, progress=progress)


def blend_maps(maps: WrinkleMaps, weights) -> np.ndarray:
    """(size, size, 3) unit tangent-space normals of the regions' folds at their weights
    (``weights``: region name -> weight, a region's time weight ``R(t; n_t)``): the slopes
    ``n.xy / n.z`` add by ``weight * mask`` (the normal of the weighted sum of the folds'
    heights), as a player blends the maps."""
    slope = np.zeros((maps.size, maps.size, 2))
    for r in maps.regions:
        w = float(weights.get(r.name, 0.0))
        if w:
            slope += (w * r.mask)[..., None] * r.normal[..., :2] / np.maximum(r.normal[..., 2:], 0.2)
    out = np.concatenate([slope, np.ones((maps.size, maps.size, 1))], axis=-1)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def encode_normals(normal: np.ndarray) -> np.ndarray:
    """(H, W, 3) unit tangent-space normals -> uint8 RGB ``round((n + 1) / 2 * 255)``."""
    return np.clip(np.round((np.asarray(normal) + 1.0) * 127.5), 0, 255).astype(np.uint8)


def decode_normals(rgb: np.ndarray) -> np.ndarray:
    """uint8 RGB -> (H, W, 3) unit tangent-space normals (``2 c / 255 - 1``, renormalised)."""
    n = np.asarray(rgb, dtype=np.float64) / 127.5 - 1.0
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)


@dataclass(frozen=True, eq=False)
class PackedMaps:
    """The maps as textures. normals : (K, H, W, 3) uint8 RGB, each holding the regions of
    one group; masks : (M, H, W, 4) uint8 RGBA, channel ``c`` of mask ``m`` the region
    ``4 m + c``; entries : per region ``{"region", "normal": k, "mask": [m, c], "drivers"}``."""

    normals: np.ndarray
    masks: np.ndarray
    entries: tuple[dict, ...]


def pack(maps: WrinkleMaps, *, gap: int = 2) -> PackedMaps:
    """Regions into as few normal maps as their masks allow (greedily: a region joins the
    first map none of whose regions' masks come within ``gap`` texels of its own), masks
    four to an RGBA texture; the gaps between UV islands filled (``texels.fill_gaps``)."""
    from scipy.ndimage import binary_dilation

    groups: list[list[int]] = []
    taken: list[np.ndarray] = []
    for i, r in enumerate(maps.regions):
        grown = binary_dilation(r.mask > 0, iterations=gap) if gap > 0 else r.mask > 0
        for k, occupied in enumerate(taken):
            if not (occupied & grown).any():
                groups[k].append(i)
                taken[k] = occupied | grown
                break
        else:
            groups.append([i])
            taken.append(grown)
    size = maps.size
    normals = np.zeros((max(len(groups), 1), size, size, 3))
    normals[..., 2] = 1.0
    group_of = {}
    for k, members in enumerate(groups):
        for i in members:
            r = maps.regions[i]
            on = r.mask > 0
            normals[k][on] = r.normal[on]
            group_of[i] = k
    covered = maps.texels.covered
    enc = np.stack([encode_normals(fill_gaps(n, covered)) for n in normals])
    n_masks = max(1, -(-len(maps.regions) // 4))
    masks = np.zeros((n_masks, size, size, 4), dtype=np.uint8)
    entries = []
    for i, r in enumerate(maps.regions):
        masks[i // 4, ..., i % 4] = np.round(np.clip(r.mask, 0, 1) * 255).astype(np.uint8)
        entries.append({"region": r.name, "normal": int(group_of[i]), "mask": [i // 4, i % 4],
                        "drivers": {m: float(c) for m, c in r.drivers.items()}})
    return PackedMaps(enc, masks, tuple(entries))
