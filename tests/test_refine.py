"""Refinement of coarse meshes where wrinkles form (shiwa.rig.refine)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from shiwa.errors import LandmarkError, MeshError, ShiwaError
from shiwa.rig.refine import refine_wrinkle_areas, surface_normals
from shiwa.rig.wrinkles import wrinkle_support
from shiwa.mesh import face_normals, vertex_normals

from canonical import canonical_face



def canonical():
    return canonical_face()


@lru_cache(maxsize=4)
def refined(smooth: bool, spacing: float = 0.002):
    V, F, lm = canonical()
    return refine_wrinkle_areas(V, F, lm, spacing=spacing, smooth=smooth)


def _edge_counts(F):
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


@pytest.mark.parametrize("smooth", [False, True])
def test_no_cracks_and_manifold(smooth):
    V, F, lm = canonical()
    V2, F2, pm = refined(smooth)
    assert len(V2) > 4 * len(V) and len(F2) > 4 * len(F)
    np.testing.assert_array_equal(V2[: len(V)], V)  # originals unchanged
    edges, count = _edge_counts(F2)
    assert count.max() <= 2
    # every boundary edge of the result lies on a boundary edge of the input: a T-junction
    # (crack) would leave open edges inside the surface
    e0, c0 = _edge_counts(F)
    boundary0 = {tuple(e) for e in e0[c0 == 1]}
    for a, b in edges[count == 1]:
        ids = set(pm.triangles[a][pm.weights[a] > 0]) | set(pm.triangles[b][pm.weights[b] > 0])
        assert len(ids) == 2 and tuple(sorted(ids)) in boundary0
    assert len(np.unique(F2, axis=0)) == len(F2)


def test_boundary_length_and_orientation_kept_on_flat_refinement():
    V, F, lm = canonical()
    V2, F2, pm = refined(False)

    def boundary_length(V, F):
        e, c = _edge_counts(F)
        b = e[c == 1]
        return np.linalg.norm(V[b[:, 0]] - V[b[:, 1]], axis=1).sum()

    assert boundary_length(V2, F2) == pytest.approx(boundary_length(V, F), rel=1e-9)
    # every new face lies in an original face and turns the same way
    a2 = np.linalg.norm(face_normals(V2, F2, unit=False), axis=1).sum()
    a0 = np.linalg.norm(face_normals(V, F, unit=False), axis=1).sum()
    assert a2 == pytest.approx(a0, rel=1e-9)
    n2 = face_normals(V2, F2)
    parent = pm.triangles[F2].reshape(len(F2), -1)
    # a child face's vertices all come from one original triangle: compare with its normal
    for k in range(0, len(F2), 37):
        ids = np.unique(parent[k][pm.weights[F2[k]].ravel() > 0])
        tri = [f for f in F if set(ids) <= set(f)]
        assert tri, k
        assert np.dot(face_normals(V, np.array(tri[:1]))[0], n2[k]) > 0.999


@pytest.mark.parametrize("smooth", [False, True])
def test_edges_in_wrinkle_areas_are_at_most_spacing(smooth):
    V, F, lm = canonical()
    spacing = 0.002
    V2, F2, _ = refined(smooth, spacing)
    inside = wrinkle_support(V2, vertex_normals(V2, F2), lm)
    faces = F2[inside[F2].all(axis=1)]
    assert len(faces) > 1000
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(V2[e[:, 0]] - V2[e[:, 1]], axis=1)
    assert length.max() <= spacing * (1 + 1e-9)
    # outside the areas the mesh keeps its coarse triangles
    far = ~wrinkle_support(V, vertex_normals(V, F), lm, margin=0.02)
    kept = {tuple(sorted(f)) for f in F2}
    assert sum(tuple(sorted(f)) in kept for f in F[far[F].all(axis=1)]) > 20


@pytest.mark.parametrize("smooth", [False, True])
def test_parent_map_reproduces_positions(smooth):
    V, F, lm = canonical()
    V2, F2, pm = refined(smooth)
    np.testing.assert_allclose(pm.weights.sum(axis=1), 1.0, atol=1e-12)
    assert pm.weights.min() >= 0.0
    got = pm.positions(V, surface_normals(V, F))
    np.testing.assert_allclose(got, V2, atol=1e-12)
    flat = pm.interpolate(V)
    if smooth:
        gap = np.linalg.norm(V2 - flat, axis=1)
        assert 0.0 < gap.max() < 0.003  # the PN bulge stays well below an edge's length
    else:
        np.testing.assert_allclose(flat, V2, atol=1e-12)
    # attributes interpolate too: (V, 2) in, (V', 2) out
    assert pm.interpolate(V[:, :2]).shape == (len(V2), 2)


def test_smooth_surface_is_watertight_across_original_edges():
    V, F, lm = canonical()
    V2, F2, pm = refined(True)
    # vertices created on an original edge from either side land on one point: the mesh is
    # conforming, so each such point exists once; check no two vertices coincide
    q = np.round(V2 / 1e-7).astype(np.int64)
    assert len(np.unique(q, axis=0)) == len(V2)


@pytest.mark.parametrize("spacing", [0.0, -0.001, float("nan"), float("inf"), "fine", 1e-9])
def test_bad_spacing_raises(spacing):
    V, F, lm = canonical()
    with pytest.raises(ShiwaError):
        refine_wrinkle_areas(V, F, lm, spacing=spacing)


def test_bad_mesh_and_landmarks_raise():
    V, F, lm = canonical()
    bad = V.copy()
    bad[0, 0] = np.nan
    with pytest.raises(MeshError):
        refine_wrinkle_areas(bad, F, lm)
    with pytest.raises(MeshError):
        refine_wrinkle_areas(V, F + len(V), lm)
    with pytest.raises(LandmarkError):
        refine_wrinkle_areas(V, F, {k: p for k, p in lm.items() if k != "brow_mid_left"})
    with pytest.raises(ShiwaError):
        refine_wrinkle_areas(V, F, lm, margin=-1.0)
    pm = refined(True)[2]
    with pytest.raises(ShiwaError):
        pm.positions(V)  # a smooth map needs the original normals


# -- a synthetic coarse face (no data needed) ---------------------------------------------
_LM_XY = {
    "nose_tip": (0.0, -0.46), "forehead_top": (0.0, 8.26), "glabella": (0.0, 3.27), "chin": (0.0, -9.40),
    "eye_outer_left": (4.45, 2.66), "eye_inner_left": (1.86, 2.59), "mouth_left": (2.46, -4.34),
    "upper_lip": (0.0, -3.41), "lower_lip": (0.0, -5.37), "brow_inner_left": (1.40, 5.01),
    "brow_mid_left": (3.99, 5.11), "brow_outer_left": (5.72, 4.25),
}


def _z(x, y):
    return 0.03 + 0.06 * np.sqrt(np.clip(1.0 - (x / 0.085) ** 2 - (y / 0.13) ** 2, 0.05, None))


def coarse_face(step=0.008):
    xs = np.arange(-0.08, 0.0801, step)
    ys = np.arange(-0.10, 0.0901, step)
    X, Y = np.meshgrid(xs, ys)
    V = np.stack([X.ravel(), Y.ravel(), _z(X.ravel(), Y.ravel())], axis=1)
    nx = len(xs)
    i, j = np.meshgrid(np.arange(len(ys) - 1), np.arange(nx - 1), indexing="ij")
    a = (i * nx + j).ravel()
    F = np.concatenate([np.stack([a, a + 1, a + nx + 1], 1), np.stack([a, a + nx + 1, a + nx], 1)])
    lm = {}
    for name, (x, y) in _LM_XY.items():
        for n, sx in ((name, 1.0), (name.replace("_left", "_right"), -1.0)):
            lm[n] = np.array([sx * x * 0.01, y * 0.01, _z(sx * x * 0.01, y * 0.01)])
    return V, F, lm


def _vertex_manifold(F, n_vertices):
    """True where the faces around a vertex form one fan (a disk or half-disk)."""
    ok = np.ones(n_vertices, dtype=bool)
    around = [[] for _ in range(n_vertices)]
    for f in F:
        for k in range(3):
            around[f[k]].append((f[(k + 1) % 3], f[(k + 2) % 3]))
    for v, link in enumerate(around):
        if not link:
            continue
        parent = {}

        def find(a):
            while parent.setdefault(a, a) != a:
                a = parent[a]
            return a

        for a, b in link:
            parent[find(a)] = find(b)
        ok[v] = len({find(a) for a, _ in link}) == 1
    return ok


@pytest.mark.parametrize("smooth", [False, True])
def test_synthetic_coarse_face_is_refined_without_cracks(smooth):
    V, F, lm = coarse_face()
    spacing = 0.002
    V2, F2, pm = refine_wrinkle_areas(V, F, lm, spacing=spacing, smooth=smooth)
    assert len(V2) > 3 * len(V)
    np.testing.assert_array_equal(V2[: len(V)], V)
    _, count = _edge_counts(F2)
    assert count.max() <= 2
    e0, c0 = _edge_counts(F)
    e2, c2 = _edge_counts(F2)
    # the open boundary is the input's, only split: same number of boundary loops' length (flat)
    if not smooth:
        def blen(V, e, c):
            b = e[c == 1]
            return np.linalg.norm(V[b[:, 0]] - V[b[:, 1]], axis=1).sum()

        assert blen(V2, e2, c2) == pytest.approx(blen(V, e0, c0), rel=1e-9)
    assert _vertex_manifold(F2, len(V2)).all()
    np.testing.assert_allclose(pm.positions(V, surface_normals(V, F)), V2, atol=1e-12)
    inside = wrinkle_support(V2, vertex_normals(V2, F2), lm)
    faces = F2[inside[F2].all(axis=1)]
    assert len(faces) > 500
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    assert np.linalg.norm(V2[e[:, 0]] - V2[e[:, 1]], axis=1).max() <= spacing * (1 + 1e-9)
    # the wrinkles then form on the refined mesh
    from shiwa.rig.wrinkles import fit_wrinkle_regions

    regions = {r.name: r for r in fit_wrinkle_regions(V2, F2, vertex_normals(V2, F2), lm)}
    fh = regions["forehead_left"]
    assert -np.min(np.sum(fh.displacement() * fh.normal, axis=1)) > 0.0005


def _min_angle(V, F):
    t = V[F]
    out = []
    for k in range(3):
        a = np.roll(t, -k, axis=1)
        u, w = a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]
        c = np.sum(u * w, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return float(np.min(out))


def test_triangle_quality_stays_bounded():
    """Longest-edge closure keeps the smallest angle near the input's (no slivers)."""
    V, F, lm = coarse_face()
    V2, F2, _ = refine_wrinkle_areas(V, F, lm, spacing=0.0015, smooth=False)
    assert len(F2) > 10 * len(F)
    assert _min_angle(V2, F2) >= 0.9 * _min_angle(V, F)


def test_too_few_rounds_warn_and_bad_rounds_raise():
    V, F, lm = coarse_face()
    with pytest.warns(RuntimeWarning, match="max_rounds"):
        V2, F2, _ = refine_wrinkle_areas(V, F, lm, spacing=0.0015, max_rounds=1)
    assert len(V2) > len(V)
    for bad in (0, 1.5, True):
        with pytest.raises(ShiwaError):
            refine_wrinkle_areas(V, F, lm, max_rounds=bad)


def test_face_origin_names_the_original_face_each_refined_face_lies_in():
    V, F, lm = canonical()
    V2, F2, pm = refined(False)
    assert pm.face_origin.shape == (len(F2),)
    assert pm.face_origin.min() >= 0 and pm.face_origin.max() < len(F)
    # flat refinement: every refined face's centroid has non-negative barycentric
    # coordinates in the original triangle it names
    tri = V[F[pm.face_origin]]
    c = V2[F2].mean(axis=1)
    a, b, d = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, d - a)
    nn = (n * n).sum(axis=1)
    w1 = (np.cross(c - a, d - a) * n).sum(axis=1) / nn
    w2 = (np.cross(b - a, c - a) * n).sum(axis=1) / nn
    assert min(w1.min(), w2.min(), (1 - w1 - w2).min()) > -1e-9


# -- the rest shape's curvature after refinement -------------------------------------------
@lru_cache(maxsize=2)
def _coarse_builtin_refined(smooth: bool):
    from shiwa.head.builtin import builtin_head

    lo = builtin_head("low")
    return lo, refine_wrinkle_areas(lo.vertices, lo.faces, lo.landmarks, spacing=0.0012, smooth=smooth)


def _normal_error(smooth: bool):
    """Degrees between the refined coarse head's vertex normals and the normals of the same
    analytic surface sampled finely (the built-in head at "medium"), at the vertices of the
    refined faces whose nearest fine vertex is within 2 mm; and which of them are on the
    forehead (y > 30 mm)."""
    from scipy.spatial import cKDTree

    from shiwa.head.builtin import builtin_head

    fine = builtin_head("medium")
    skin = fine.parts["skin"]
    tree = cKDTree(fine.vertices[skin])
    ref_n = vertex_normals(fine.vertices, fine.faces)[skin]
    lo, (v, f, _) = _coarse_builtin_refined(smooth)
    kept = {tuple(sorted(t)) for t in lo.faces.tolist()}
    new_faces = np.array([tuple(sorted(t)) not in kept for t in f.tolist()])
    area = np.zeros(len(v), dtype=bool)
    area[f[new_faces]] = True
    d, i = tree.query(v, k=4)
    w = 1.0 / (d + 1e-9)
    ref = np.einsum("vk,vkc->vc", w, ref_n[i])
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    ok = area & (d[:, 0] < 0.002)
    n = vertex_normals(v, f)
    err = np.degrees(np.arccos(np.clip(np.sum(n * ref, axis=1), -1.0, 1.0)))
    return err[ok], v[ok, 1] > 0.03


def test_a_coarse_head_keeps_its_curvature_when_refined():
    """The built-in head sampled coarsely ("low", 7.5 mm apart) and refined to 1.2 mm follows
    the analytic surface: its normals (the surface's first derivatives, whose variation is its
    curvature) stay within a median 1 degree of a fine sampling's, and on the smooth forehead
    within 1.5 degrees at the 95th percentile; flat refinement, which keeps the coarse facets,
    misses both."""
    err, forehead = _normal_error(True)
    assert len(err) > 20000 and forehead.sum() > 3000
    assert np.median(err) < 1.0
    assert np.percentile(err[forehead], 95) < 1.5
    flat, flat_forehead = _normal_error(False)
    assert np.median(flat) > 1.5 and np.percentile(flat[flat_forehead], 95) > 2.5
