"""Refining a coarse face mesh where wrinkles form, without cracks.

Wrinkles are geometry: a 1 mm furrow 10 mm from the next needs vertices a millimetre or two
apart, and a scanned or low-poly face has far fewer. :func:`refine_wrinkle_areas` splits the
edges of the triangles in the wrinkle regions (those of ``shiwa.rig.wrinkles``, placed from
the landmarks) until none there is longer than ``spacing``.

The subdivision is conforming by construction: edges are split, not faces, and every face
is re-triangulated from the midpoints of its split edges (three split edges: 1-to-4; one or
two: a bisection through the longest edge). Before splitting, every face with a split edge
also gets its longest edge split (longest-edge closure, as in Rivara's bisection), which keeps
triangles from growing thin over the rounds. Neighbouring faces see the same midpoints, so
there are no T-junctions; no edge gains faces, so a manifold mesh stays manifold.

New vertices lie on a smooth surface through the original mesh: the cubic point-normal (PN)
triangle of the original triangle they fall in (``smooth=True``, the default), or on the flat
original triangle (``smooth=False``). A PN triangle is the cubic Bezier patch whose edge curves
leave each corner in that corner's tangent plane; it is fixed by the three corners and their
normals, so on a shared original edge both sides agree (the surface stays watertight) and the
refined positions are a function of the original vertices alone (``ParentMap.positions``).

The normals decide how well the patches follow the surface a coarse mesh samples. They are
angle-weighted (``surface_normals``: each face around a vertex counts by its corner angle
there, Thurmer and Wuthrich 1998), not area-weighted: on an irregular coarse mesh a large
triangle would tilt an area-weighted normal toward itself, and the patches around that vertex
then bulge or dip together, which reads as lumps at rest. Measured on the built-in head's
"low" sampling (6,315 vertices, 7.5 mm apart in the wrinkle areas) refined to 1.2 mm, against
the same analytic surface sampled finely ("high"), the refined surface's vertex normals are
off by (median / 95th percentile, degrees, where the reference is within 2 mm):

==========================  ===============  ======================
new vertices on             whole refinement  forehead (y > 30 mm)
==========================  ===============  ======================
flat triangles               2.17 / 15.8       1.58 / 3.21
PN, area-weighted normals    0.81 / 10.6       0.39 / 0.98
PN, angle-weighted normals   0.69 / 10.5       0.32 / 0.90
==========================  ===============  ======================

(the large 95th percentiles over the whole refinement come from the nose wings, lips and lids,
where the coarse sampling itself misses the shape; ``tests/test_refine.py`` checks the limits).
Phong tessellation (a quadratic patch from the same normals) was tried and follows the surface
less well (0.92 / 2.0 degrees on the forehead).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..mesh import check_faces, check_vertices, face_normals, vertex_normals
from .charts import build_charts
from .wrinkles import check_landmarks

__all__ = ["ParentMap", "refine_wrinkle_areas", "pn_points", "surface_normals"]


@dataclass(frozen=True, eq=False)
class ParentMap:
    """Where each vertex of a refined mesh comes from.

    triangles : (V', 3) int64 original vertex indices (an original vertex ``i``: ``[i, i, i]``)
    weights : (V', 3) float64 barycentric weights in that original triangle (rows sum to 1)
    smooth : whether positions lie on the PN surface (else on the flat triangles)
    face_origin : (F',) int64, the original face each refined face lies in (per-face data
        such as materials and corner UVs carry over through it), or None

    The first ``V`` rows are the original vertices, in their order.
    """

    triangles: np.ndarray
    weights: np.ndarray
    smooth: bool
    face_origin: np.ndarray | None = None

    def interpolate(self, values) -> np.ndarray:
        """Attributes ``values (V, ...)`` of the original vertices, interpolated to (V', ...)."""
        values = np.asarray(values)
        w = self.weights.reshape(self.weights.shape + (1,) * (values.ndim - 1))
        return np.sum(values[self.triangles] * w, axis=1)

    def positions(self, vertices, normals=None) -> np.ndarray:
        """The refined positions (V', 3) from the original ``vertices``; a smooth map also
        needs the normals the refinement used, ``surface_normals(vertices, faces)``."""
        if not self.smooth:
            return self.interpolate(vertices)
        if normals is None:
            raise ShiwaError("expected the original vertex normals for a smooth parent map, got None")
        return pn_points(np.asarray(vertices, float), np.asarray(normals, float), self.triangles, self.weights)


def surface_normals(vertices, faces) -> np.ndarray:
    """(V, 3) unit vertex normals weighted by each face's corner angle at the vertex (the
    normals the PN patches are built from; see the module). A vertex in no face (or only
    degenerate ones) gets ``(0, 0, 1)``.

    vertices : (V, 3) float64; faces : (F, 3) int
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    fn = face_normals(v, f)
    out = np.zeros_like(v)
    for k in range(3):
        a = tri[:, (k + 1) % 3] - tri[:, k]
        b = tri[:, (k + 2) % 3] - tri[:, k]
        angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
        for c in range(3):
            out[:, c] += np.bincount(f[:, k], weights=fn[:, c] * angle, minlength=len(v))
    length = np.linalg.norm(out, axis=1)
    ok = length > 0
    out[ok] /= length[ok, None]
    out[~ok] = (0.0, 0.0, 1.0)
    return out


def pn_points(vertices, normals, triangles, weights) -> np.ndarray:
    """Points (k, 3) of cubic PN triangles (point-normal patches) at barycentric ``weights``.

    vertices, normals : (V, 3) original points (m) and unit normals
    triangles : (k, 3) vertex indices; weights : (k, 3) barycentric coordinates
    """
    P = vertices[triangles]
    N = normals[triangles]
    b = weights
    out = np.zeros((len(b), 3))
    cubes = b**3
    out += np.einsum("ki,kij->kj", cubes, P)
    ctrl_sum = np.zeros((len(b), 3))
    for i in range(3):
        for j in range(3):
            if i == j:
                continue
            w_ij = np.sum((P[:, j] - P[:, i]) * N[:, i], axis=1, keepdims=True)
            c = (2.0 * P[:, i] + P[:, j] - w_ij * N[:, i]) / 3.0  # control point near P_i toward P_j
            ctrl_sum += c
            out += 3.0 * (b[:, i] ** 2 * b[:, j])[:, None] * c
    E = ctrl_sum / 6.0
    Vc = P.mean(axis=1)
    centre = E + 0.5 * (E - Vc)
    out += 6.0 * (b[:, 0] * b[:, 1] * b[:, 2])[:, None] * centre
    return out


def _edges(faces):
    e = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)  # (F, 3, 2)
    lo, hi = e.min(axis=2).ravel(), e.max(axis=2).ravel()
    n = np.int64(hi.max() + 1)
    key, inv = np.unique(lo * n + hi, return_inverse=True)
    return np.stack([key // n, key % n], axis=1), inv.reshape(-1, 3)


def _in_area(charts, points, normals, margin):
    hit = np.zeros(len(points), dtype=bool)
    for chart, _ in charts:
        cand = chart.candidates(points, margin)
        if cand.size:
            hit[cand[chart.window(points[cand], normals[cand], margin) > 0]] = True
    return hit


def _express(tri_ids, tri_w, target_ids):
    """Weights (k, 3) of vertices given as (ids, w) re-expressed on ``target_ids (k, 3)``."""
    out = np.zeros(target_ids.shape)
    for j in range(3):
        for k in range(3):
            out[:, k] += np.where(tri_ids[:, j] == target_ids[:, k], tri_w[:, j], 0.0)
    # an original vertex is stored as [i, i, i] with weights [1, 0, 0]; nothing is counted twice
    return out


def refine_wrinkle_areas(vertices, faces, landmarks, *, spacing: float = 0.0015, smooth: bool = True,
                         margin: float | None = None, params=None, scale: float = 1.0,
                         max_rounds: int = 12):
    """Split the triangles in and near the wrinkle regions until their edges are <= spacing.

    Parameters
    ----------
    vertices : (V, 3) float64 metres, rig frame; faces : (F, 3) int
    landmarks : name -> (3,) point (see ``shiwa.rig.wrinkles.REQUIRED_LANDMARKS``)
    spacing : largest edge length (m) left in the wrinkle areas, > 0
    smooth : new vertices on PN triangles (True) or on the flat triangles (False)
    margin : how far (m) around the regions' supports to refine (default ``2 * spacing``)
    params, scale : as for ``fit_wrinkle_regions`` (they place the regions)
    max_rounds : rounds of edge splitting at most (each halves the long edges)

    Returns
    -------
    (vertices (V', 3), faces (F', 3) int64, parent_map :class:`ParentMap`); the first V
    vertices are the input's, unchanged.
    """
    v0 = check_vertices(vertices)
    f = check_faces(faces, v0.shape[0])
    lm = check_landmarks(landmarks)
    try:
        spacing = float(spacing)
    except (TypeError, ValueError):
        raise ShiwaError(f"expected a positive spacing in metres, got {spacing!r}") from None
    if not np.isfinite(spacing) or spacing <= 0:
        raise ShiwaError(f"expected a positive finite spacing in metres, got {spacing!r}")
    extent = float(np.ptp(v0, axis=0).max())
    if spacing < extent * 1e-4:
        raise ShiwaError(f"expected spacing >= {extent * 1e-4:.3g} m (1e-4 of the mesh's size), got {spacing!r}")
    if isinstance(max_rounds, bool) or not isinstance(max_rounds, (int, np.integer)) or max_rounds < 1:
        raise ShiwaError(f"expected max_rounds as an integer >= 1, got {max_rounds!r}")
    margin = 2.0 * spacing if margin is None else float(margin)
    if not np.isfinite(margin) or margin < 0:
        raise ShiwaError(f"expected a non-negative margin in metres, got {margin!r}")
    from .wrinkles import _check_params, _check_scale

    n0 = surface_normals(v0, f)  # the PN patches' normals
    # the regions as they will be fitted on the refined mesh (its edges: ``spacing``)
    charts = build_charts(v0, vertex_normals(v0, f), lm, _check_params(params), _check_scale(scale), edge=spacing)
    n_orig = v0.shape[0]
    tri = np.repeat(np.arange(n_orig)[:, None], 3, axis=1)
    bw = np.zeros((n_orig, 3))
    bw[:, 0] = 1.0
    origin = np.arange(len(f))  # the original face each current face lies in
    f_orig = f.copy()
    pos = v0.copy()
    from tqdm import tqdm

    for _ in tqdm(range(max_rounds), desc="refining wrinkle areas", leave=False, disable=None):
        edges, fe = _edges(f)
        length = np.linalg.norm(pos[edges[:, 0]] - pos[edges[:, 1]], axis=1)
        normals = vertex_normals(pos, f)
        cen = pos[f].mean(axis=1)
        area = _in_area(charts, cen, face_normals(pos, f), margin)
        area |= _in_area(charts, pos, normals, margin)[f].any(axis=1)
        split = np.zeros(len(edges), dtype=bool)
        split[fe[area].ravel()] = True
        split &= length > spacing
        if not split.any():
            break
        longest = fe[np.arange(len(f)), np.argmax(length[fe], axis=1)]
        while True:  # longest-edge closure
            need = split[fe].any(axis=1) & ~split[longest]
            if not need.any():
                break
            split[longest[need]] = True
        # midpoints: expressed in the original triangle of one face holding the edge
        eid = np.flatnonzero(split)
        holder = np.zeros(len(edges), dtype=np.int64)
        holder[fe.ravel()] = np.repeat(np.arange(len(f)), 3)
        hf = holder[eid]
        tri_faces = f_orig[origin[hf]]
        a, b = edges[eid, 0], edges[eid, 1]
        wa = _express(tri[a], bw[a], tri_faces)
        wb = _express(tri[b], bw[b], tri_faces)
        w_new = 0.5 * (wa + wb)
        new_index = np.full(len(edges), -1, dtype=np.int64)
        new_index[eid] = np.arange(len(pos), len(pos) + len(eid))
        if smooth:
            p_new = pn_points(v0, n0, tri_faces, w_new)
        else:
            p_new = np.einsum("ki,kij->kj", w_new, v0[tri_faces])
        pos = np.concatenate([pos, p_new])
        tri = np.concatenate([tri, tri_faces])
        bw = np.concatenate([bw, w_new])
        f, origin = _retriangulate(f, fe, split, new_index, longest, origin)
    else:
        import warnings

        warnings.warn(f"refinement stopped after max_rounds={max_rounds}; some edges in the wrinkle "
                      f"areas may still be longer than spacing={spacing}", RuntimeWarning, stacklevel=2)
    return pos, f, ParentMap(tri, bw, bool(smooth), origin.astype(np.int64))


def _retriangulate(f, fe, split, new_index, longest, origin):
    """New faces from split edges (see the module), CCW order kept."""
    mid = new_index[fe]  # (F, 3): midpoint of edge k = (v_k, v_{k+1}), or -1
    marked = split[fe]
    count = marked.sum(axis=1)
    lk = np.argmax(fe == longest[:, None], axis=1)  # local index of the longest edge
    out_f, out_o = [f[count == 0]], [origin[count == 0]]

    def rot(rows, r):
        k = np.arange(3)[None, :]
        idx = (k + r[:, None]) % 3
        return np.take_along_axis(f[rows], idx, axis=1), np.take_along_axis(mid[rows], idx, axis=1), \
            np.take_along_axis(marked[rows], idx, axis=1)

    rows = np.flatnonzero(count == 3)
    if rows.size:
        v, m, _ = rot(rows, np.zeros(rows.size, dtype=np.int64))
        for tri in ((v[:, 0], m[:, 0], m[:, 2]), (m[:, 0], v[:, 1], m[:, 1]),
                    (m[:, 2], m[:, 1], v[:, 2]), (m[:, 0], m[:, 1], m[:, 2])):
            out_f.append(np.stack(tri, axis=1))
            out_o.append(origin[rows])
    rows = np.flatnonzero(count == 1)
    if rows.size:
        v, m, _ = rot(rows, np.argmax(marked[rows], axis=1))
        for tri in ((v[:, 0], m[:, 0], v[:, 2]), (m[:, 0], v[:, 1], v[:, 2])):
            out_f.append(np.stack(tri, axis=1))
            out_o.append(origin[rows])
    rows = np.flatnonzero(count == 2)
    if rows.size:
        v, m, mk = rot(rows, lk[rows])  # edge 0 is the longest, and split (closure)
        e1 = mk[:, 1]
        r1, r2 = rows[e1], rows[~e1]
        a, b = np.flatnonzero(e1), np.flatnonzero(~e1)
        if a.size:
            for tri in ((v[a, 0], m[a, 0], v[a, 2]), (m[a, 0], v[a, 1], m[a, 1]), (m[a, 0], m[a, 1], v[a, 2])):
                out_f.append(np.stack(tri, axis=1))
                out_o.append(origin[r1])
        if b.size:
            for tri in ((m[b, 0], v[b, 1], v[b, 2]), (v[b, 0], m[b, 0], m[b, 2]), (m[b, 0], v[b, 2], m[b, 2])):
                out_f.append(np.stack(tri, axis=1))
                out_o.append(origin[r2])
    return np.concatenate(out_f).astype(np.int64), np.concatenate(out_o)
