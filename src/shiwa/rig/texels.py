"""Texels onto the surface: which triangle, and where in it, each texel centre of a square
texture lies, through the mesh's corner UVs.

A texture of ``size`` texels has its rows from the image's top (as PNG and glTF store it):
texel ``(row, col)`` has its centre at ``(col + 0.5) / size`` across and, in the OBJ
convention the corner UVs use (V up from the image's bottom), ``1 - (row + 0.5) / size`` up,
which is glTF's ``TEXCOORD_0`` ``(U, (row + 0.5) / size)``. Every texel centre inside a UV
triangle gets that triangle and its barycentric weights; the rest get triangle -1 (gaps
between UV islands, which ``fill_gaps`` fills from the nearest covered texel so that
filtering and mipmaps do not bleed the background in at the islands' edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError

__all__ = ["TexelMap", "rasterize", "fill_gaps"]


@dataclass(frozen=True, eq=False)
class TexelMap:
    """size : texels along each side; face : (size, size) int64, the triangle under each
    texel centre (-1: none); bary : (size, size, 3) float64 its barycentric weights."""

    size: int
    face: np.ndarray
    bary: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        return self.face >= 0

    def interpolate(self, faces: np.ndarray, values: np.ndarray, rows=None) -> np.ndarray:
        """Per-vertex ``values (V, ...)`` at the covered texels (``rows``: a boolean mask
        over the texture, default all covered), as ``(k, ...)``."""
        sel = self.covered if rows is None else rows & self.covered
        tri = np.asarray(faces)[self.face[sel]]
        b = self.bary[sel]
        v = np.asarray(values)
        out = b[:, 0, None] * v[tri[:, 0]].reshape(len(b), -1)
        out += b[:, 1, None] * v[tri[:, 1]].reshape(len(b), -1)
        out += b[:, 2, None] * v[tri[:, 2]].reshape(len(b), -1)
        return out.reshape((len(b),) + v.shape[1:])


def rasterize(uv, size: int, *, chunk: int = 200_000) -> TexelMap:
    """The texel map of corner UVs ``uv (F, 3, 2)`` (OBJ convention) at ``size`` x ``size``.

    Triangles of zero UV area (a part mapped onto one point) cover no texel. Where UV
    triangles overlap, the later one wins.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 8 <= size <= 8192:
        raise ShiwaError(f"expected a texture size as an integer in [8, 8192], got {size!r}")
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 3 or uv.shape[1:] != (3, 2) or not np.isfinite(uv).all():
        raise ShiwaError(f"expected finite corner UVs of shape (F, 3, 2), got {uv.shape}")
    n = int(size)
    face = np.full((n, n), -1, dtype=np.int64)
    bary = np.zeros((n, n, 3))
    # texel coordinates: x across (col + 0.5), y down (row + 0.5)
    p = np.stack([uv[..., 0] * n, (1.0 - uv[..., 1]) * n], axis=-1)
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    live = np.flatnonzero(np.abs(det) > 1e-12)
    lo = np.floor(p[live].min(axis=1) - 0.5).astype(np.int64) + 1
    hi = np.ceil(p[live].max(axis=1) - 0.5).astype(np.int64) - 1
    lo = np.clip(lo, 0, n - 1)
    hi = np.clip(hi, -1, n - 1)
    lo -= 1  # one texel of slack either side, the test below decides
    hi += 1
    lo, hi = np.maximum(lo, 0), np.minimum(hi, n - 1)
    w = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    h = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    count = w * h
    start = 0
    while start < len(live):
        # chunks of triangles holding about ``chunk`` candidate texels
        cum = np.cumsum(count[start:])
        stop = start + max(1, int(np.searchsorted(cum, chunk, side="right")))
        sl = slice(start, stop)
        k = count[sl]
        tri = np.repeat(np.arange(start, stop), k)
        offset = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
        ww = w[tri]
        col = lo[tri, 0] + offset % np.maximum(ww, 1)
        row = lo[tri, 1] + offset // np.maximum(ww, 1)
        f = live[tri]
        x, y = col + 0.5, row + 0.5
        ax, ay = a[f, 0], a[f, 1]
        d = det[f]
        l1 = ((x - ax) * (c[f, 1] - ay) - (c[f, 0] - ax) * (y - ay)) / d
        l2 = ((b[f, 0] - ax) * (y - ay) - (x - ax) * (b[f, 1] - ay)) / d
        l0 = 1.0 - l1 - l2
        eps = -1e-9
        inside = (l0 >= eps) & (l1 >= eps) & (l2 >= eps)
        face[row[inside], col[inside]] = f[inside]
        bary[row[inside], col[inside]] = np.stack([l0, l1, l2], axis=-1)[inside]
        start = stop
    return TexelMap(n, face, np.clip(bary, 0.0, 1.0))


def fill_gaps(image: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """``image (H, W, ...)`` with every texel outside ``covered (H, W)`` set to the nearest
    covered texel's value (a copy)."""
    from scipy.ndimage import distance_transform_edt

    if covered.all() or not covered.any():
        return image.copy()
    _, (ri, ci) = distance_transform_edt(~covered, return_indices=True)
    return image[ri, ci]
