"""Points of an image cast back onto the mesh it is a render of.

A pixel of a render is a ray from the camera's eye through that pixel; where the ray first
meets the mesh is the 3D point the pixel shows. A head's skin is not all the picture shows:
eyeballs, lashes, the eyes' shells (and teeth, in an open mouth) lie over it or in front of it.
Casting *onto the skin*, the ray's first hit is taken when it is on the skin; when it is on a
part, the skin point nearest that hit is taken instead (an eye corner's ray that lands on the
eyeball or the lacrimal shell goes to the lid margin beside it).

Rays are tested against the triangles whose projection's bounding box holds the pixel (the
Moeller-Trumbore test, exact, in the mesh's own units), so a cast costs one projection of the
mesh and a few triangles per ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..mesh import closest_on_triangles
from ..render.camera import Camera

__all__ = ["Hits", "Skin", "pixel_rays", "cast", "snap_to_skin"]


def pixel_rays(camera: Camera, pixels, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), directions (n, 3) unit) of the rays through ``pixels (n, 2)`` (x right, y
    down from the image's top-left corner, continuous: the inverse of ``Camera.project``)."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    w, h = size
    t = math.tan(math.radians(camera.fov_y) / 2.0)
    ndc_x = 2.0 * p[:, 0] / w - 1.0
    ndc_y = 1.0 - 2.0 * p[:, 1] / h
    right, up, back = camera.basis
    d = (ndc_x * t * w / h)[:, None] * right + (ndc_y * t)[:, None] * up - back
    return camera.eye.copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class Hits:
    """The first hit of each ray.

    points : (n, 3) float64, the hit points (NaN where the ray misses the mesh)
    faces : (n,) int64, the face hit (-1: a miss)
    depth : (n,) float64, distance from the eye along the ray (inf: a miss)
    """

    points: np.ndarray
    faces: np.ndarray
    depth: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.faces >= 0


def cast(vertices, faces, camera: Camera, pixels, size: tuple[int, int], *, face_mask=None) -> Hits:
    """The first hit of each pixel's ray on the mesh (on the faces ``face_mask (F,)`` bool
    allows, when given).

    vertices : (V, 3) float64; faces : (F, 3) int64; pixels : (n, 2) in an image of ``size``
    (width, height) rendered with ``camera``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    keep = np.arange(len(f)) if face_mask is None else np.flatnonzero(np.asarray(face_mask, dtype=bool))
    pix = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    n = len(pix)
    out_p = np.full((n, 3), np.nan)
    out_f = np.full(n, -1, dtype=np.int64)
    out_d = np.full(n, np.inf)
    if not len(keep) or not n:
        return Hits(out_p, out_f, out_d)
    xy, depth = camera.project(v, size)
    tri_xy = xy[f[keep]]
    lo, hi = tri_xy.min(axis=1), tri_xy.max(axis=1)
    # only the faces in front of the camera whose box meets the pixels' box are tried at all
    p_lo, p_hi = pix.min(axis=0) - 1, pix.max(axis=0) + 1
    inside = ((depth[f[keep]] > 0).all(axis=1) & (lo[:, 0] <= p_hi[0]) & (hi[:, 0] >= p_lo[0])
              & (lo[:, 1] <= p_hi[1]) & (hi[:, 1] >= p_lo[1]))
    keep, lo, hi = keep[inside], lo[inside], hi[inside]
    origin, dirs = pixel_rays(camera, pix, size)
    for i in range(n):
        near = np.flatnonzero((lo[:, 0] <= pix[i, 0] + 1) & (hi[:, 0] >= pix[i, 0] - 1)
                              & (lo[:, 1] <= pix[i, 1] + 1) & (hi[:, 1] >= pix[i, 1] - 1))
        if not near.size:
            continue
        t, ok = _moller_trumbore(origin, dirs[i], v[f[keep[near]]])
        if not ok.any():
            continue
        j = np.flatnonzero(ok)[np.argmin(t[ok])]
        out_d[i] = t[j]
        out_f[i] = keep[near[j]]
        out_p[i] = origin + t[j] * dirs[i]
    return Hits(out_p, out_f, out_d)


def _moller_trumbore(origin: np.ndarray, direction: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t (k,), hit (k,) bool) of one ray against triangles ``tri (k, 3, 3)``, both sides."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    tv = origin - tri[:, 0]
    u = np.einsum("ij,ij->i", tv, pv) * inv
    qv = np.cross(tv, e1)
    w = (qv @ direction) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    eps = 1e-9
    ok &= (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps) & (t > 0)
    return t, ok


class Skin:
    """The skin of a mesh (the faces ``skin_faces (F,) bool`` marks), for closest-point queries:
    ``closest(points)`` searches the faces around each point's nearest ``k`` skin vertices."""

    def __init__(self, vertices, faces, skin_faces, *, k: int = 12):
        from scipy.spatial import cKDTree

        self.v = np.asarray(vertices, dtype=np.float64)
        self.f = np.asarray(faces, dtype=np.int64)[np.asarray(skin_faces, dtype=bool)]
        if not len(self.f):
            raise ShiwaError("expected a mesh with skin to cast landmarks onto, got every face in a part (eyes, teeth, ...)")
        self.used = np.unique(self.f)
        self.tree = cKDTree(self.v[self.used])
        self.k = min(k, len(self.used))
        # the faces around each vertex, as a CSR table
        self.order = np.argsort(self.f.ravel(), kind="stable")
        self.start = np.searchsorted(self.f.ravel()[self.order], np.arange(len(self.v) + 1))

    def closest(self, points) -> np.ndarray:
        """(n, 3): the closest skin point to each of ``points (n, 3)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        _, near = self.tree.query(p, k=self.k)
        near = np.asarray(near).reshape(len(p), -1)
        out = np.empty_like(p)
        for i, q in enumerate(p):
            vs = self.used[near[i]]
            rows = np.unique(np.concatenate([self.order[self.start[x]:self.start[x + 1]] // 3 for x in vs]))
            tri = self.v[self.f[rows]]
            c = closest_on_triangles(np.broadcast_to(q, (len(rows), 3)), tri[:, 0], tri[:, 1], tri[:, 2])
            out[i] = c[np.argmin(np.linalg.norm(c - q, axis=1))]
        return out


def snap_to_skin(points, vertices, faces, skin_faces: np.ndarray, *, k: int = 12) -> np.ndarray:
    """The closest point on the skin (the faces ``skin_faces (F,) bool`` marks) to each of
    ``points (n, 3)``: (n, 3) on the surface (``Skin.closest``)."""
    return Skin(vertices, faces, skin_faces, k=k).closest(points)
