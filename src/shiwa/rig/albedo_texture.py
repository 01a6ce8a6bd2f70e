"""The rig's albedo as a texture: the colours of ``albedo.rig_albedo`` evaluated per texel.

Per-vertex colour changes over a triangle's width: on the built-in head's 0.8 mm triangles
the lip border is a row of smeared steps. Through the rig's UVs the same colour rules are
applied per texel instead, at twice the texture's resolution and averaged 2 x 2 (so edges are
antialiased): a texel takes the part colour whose vertices hold most of its barycentric weight
(the border between two parts runs through the middle of the triangles between them, a
line rather than a smear), and on an eyeball the sclera, iris and pupil come from the texel's
own point (the iris a circle of ``IRIS_RADIUS`` about the eye's forward axis, as the vertex
rule draws it, but sharp at the texture's resolution).

Colours are linear RGB; ``srgb8`` encodes them for a PNG, which glTF reads as sRGB.
``rig_albedo_map`` keeps one per rig for the offscreen renderer (``render(..., texture=)``).
"""

from __future__ import annotations

import weakref

import numpy as np

from ..errors import ShiwaError
from .albedo import IRIS_ALBEDO, IRIS_RADIUS, PUPIL_ALBEDO, PUPIL_RADIUS, SCLERA_ALBEDO, rig_albedo
from .texels import fill_gaps, rasterize

__all__ = ["albedo_texture", "rig_albedo_map", "srgb8", "MAP_SIZE"]

MAP_SIZE = 1024
"""Texels per side of the albedo the renderer draws (``rig_albedo_map``): on the built-in
head's layout about 0.4 mm a texel over the lips (0.45 mm over the whole head), so in a
768-pixel picture of the whole head a texel spans about a pixel (drawn filtered: the lips'
border is a soft curve there, and close-ups soften it more)."""

_MAPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def albedo_texture(rig, size: int, *, smoothing: int = 6) -> np.ndarray:
    """(size, size, 3) float64 linear albedo of a rig whose surface has UVs and that names
    its parts (``rig_albedo`` is not None); rows from the image's top. ``smoothing``: how
    many rings of neighbours the parts' membership is averaged over before it is compared
    per texel (0: the border follows the mesh's triangles)."""
    surface = getattr(rig, "surface", None)
    if surface is None or surface.uv is None:
        raise ShiwaError("expected a rig whose surface has UVs for an albedo texture, got one without")
    per_vertex = rig_albedo(rig)
    if per_vertex is None:
        raise ShiwaError("expected a rig that names its parts (lips, eyes) for an albedo texture, got none")
    faces = np.asarray(rig.faces, dtype=np.int64)
    rest = np.asarray(rig.rest_vertices)
    tex = rasterize(surface.uv, 2 * int(size))
    colours, label = np.unique(per_vertex, axis=0, return_inverse=True)
    label = label.ravel()
    eye = np.full(len(rest), -1)
    sides = []
    for k, side in enumerate(("left", "right")):
        idx = rig.parts.get(f"eyeball_{side}")
        if idx is not None and len(idx):
            eye[np.asarray(idx)] = k
            centre = rig.landmarks.get(f"eye_center_{side}", rest[np.asarray(idx)].mean(axis=0))
            sides.append(np.asarray(centre, dtype=np.float64))
        else:
            sides.append(None)
    image = np.zeros((tex.size, tex.size, 3))
    cov = tex.covered
    flat = np.flatnonzero(cov.ravel())  # the covered texels, row-major
    pixels = image.reshape(-1, 3)
    texel_face = tex.face.ravel()[flat]
    corners = faces[texel_face]
    b = tex.bary.reshape(-1, 3)[flat]
    # each part's membership, smoothed over the surface, interpolated per texel: the texel
    # takes the part scoring highest (the border a smooth curve between the parts' vertices)
    member = _smoothed_membership(label, len(colours), faces, smoothing)
    pure = (member.max(axis=1) == 1.0)[faces].all(axis=1) & (label[faces] == label[faces[:, :1]]).all(axis=1)
    pick = label[corners[:, 0]].copy()  # inside one part: that part
    mixed = np.flatnonzero(~pure[texel_face])
    best = np.full(len(mixed), -1.0)
    for k in range(len(colours)):
        score = np.einsum("kj,kj->k", b[mixed], member[corners[mixed], k])
        better = score > best
        best[better] = score[better]
        pick[mixed[better]] = k
    pixels[flat] = colours[pick]
    on_eye = eye[corners]
    for k, centre in enumerate(sides):
        rows = (on_eye == k).all(axis=1)
        if centre is None or not rows.any():
            continue
        p = np.einsum("kj,kjd->kd", b[rows], rest[corners[rows]])
        rel = p - centre
        off_axis = np.hypot(rel[:, 0], rel[:, 1])
        front = rel[:, 2] > 0
        colour = np.where(front & (off_axis < IRIS_RADIUS), 1, 0) + np.where(front & (off_axis < PUPIL_RADIUS), 1, 0)
        palette = np.array([SCLERA_ALBEDO, IRIS_ALBEDO, PUPIL_ALBEDO])
        pixels[flat[rows]] = palette[colour]
    cov = cov | _paint_points(image, cov, surface.uv, faces, label, colours)
    image = fill_gaps(image, cov)
    n = int(size)
    return image.reshape(n, 2, n, 2, 3).mean(axis=(1, 3))


def rig_albedo_map(rig, size: int = MAP_SIZE) -> np.ndarray | None:
    """The rig's albedo texture as the offscreen renderer takes it (``(size, size, 4)``
    float32 linear RGBA, ``render(..., texture=)``), made once per rig and size (seconds on a
    fine head) and kept while the rig lives; None for a rig drawn otherwise: one without UVs,
    one that names no parts, or one whose surface has materials of its own (the user's look)."""
    surface = getattr(rig, "surface", None)
    if surface is None or surface.uv is None or any(m.defined for m in surface.materials):
        return None
    if not getattr(rig, "parts", None) or rig_albedo(rig) is None:
        return None
    per_rig = _MAPS.setdefault(rig, {})
    if size not in per_rig:
        rgb = albedo_texture(rig, int(size)).astype(np.float32)
        alpha = np.ones(rgb.shape[:2] + (1,), dtype=np.float32)
        per_rig[size] = np.ascontiguousarray(np.concatenate([np.clip(rgb, 0.0, 1.0), alpha], axis=2))
    return per_rig[size]


def _smoothed_membership(label, n_labels: int, faces, iterations: int) -> np.ndarray:
    """(V, n_labels) float32: each vertex's membership of each label, averaged with its
    neighbours' ``iterations`` times (Jacobi steps of the umbrella operator)."""
    from scipy.sparse import coo_matrix

    n = len(label)
    member = np.zeros((n, n_labels), dtype=np.float32)
    member[np.arange(n), label] = 1.0
    if iterations <= 0:
        return member
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1], np.stack([np.arange(n)] * 2, axis=1)])
    g = coo_matrix((np.ones(len(e), dtype=np.float32), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    g.data[:] = 1.0  # repeated edges count once
    g = g.multiply(1.0 / np.asarray(g.sum(axis=1))).tocsr()
    for _ in range(iterations):
        member = g @ member
    return member


def _paint_points(image, covered, uv, faces, label, colours, radius: int = 8) -> np.ndarray:
    """Parts whose triangles all sit on one UV point (a part of one colour) cover no texel:
    paint a disc of ``radius`` texels about each such point (where nothing else is) in the
    colour most of its corners have. Returns the texels painted."""
    n = image.shape[0]
    uv = np.asarray(uv)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    flat = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) * n * n < 1e-9
    painted = np.zeros(covered.shape, dtype=bool)
    if not flat.any():
        return painted
    points, which = np.unique(np.round(uv[flat, 0] * n * 4) / (n * 4), axis=0, return_inverse=True)
    which = which.ravel()
    rows, cols = np.mgrid[0:n, 0:n]
    for k, (pu, pv) in enumerate(points):
        votes = np.bincount(label[faces[flat][which == k]].ravel(), minlength=len(colours))
        disc = ((cols + 0.5 - pu * n) ** 2 + (rows + 0.5 - (1.0 - pv) * n) ** 2 <= radius * radius) & ~covered
        image[disc] = colours[int(np.argmax(votes))]
        painted |= disc
    return painted


def srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear RGB in [0, 1] -> 8-bit sRGB (the transfer function glTF's colour textures use)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.round(s * 255).astype(np.uint8)
