"""The mouth's cover: the triangles that close a mouth across the lips are found and are not
measured as skin, on the canonical face (which has them) and on no head that parts its lips
through a socket."""

from __future__ import annotations

import numpy as np
import pytest

import shiwa
from shiwa.errors import MeshError
from shiwa.rig.albedo import MOUTH_ALBEDO, SKIN_ALBEDO, rig_albedo
from shiwa.rig.mouth_cover import cover_vertices, find_mouth_cover, split_bare_cover
from shiwa.rig.quality import rig_quality, skin_vertices
from shiwa.rig.refine import ParentMap, pn_points, surface_normals
from shiwa.rig.skinning import lower_lip_side

# MediaPipe face-mesh indices of the lips' inner edges (upper, then lower)
INNER_UPPER = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308)
INNER_LOWER = (78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308)


def _canonical():
    from shiwa.mesh import load_mesh
    from shiwa.rig.landmarks import load_landmarks
    from shiwa.track.basis import canonical_face_paths

    mesh_path, lm_path = canonical_face_paths()
    mesh = load_mesh(mesh_path)
    v = np.asarray(mesh.vertices, dtype=np.float64) * 0.01  # the file is in centimetres
    f = np.asarray(mesh.faces, dtype=np.int64)
    lm = load_landmarks(lm_path, v)
    return v, f, lm


def test_the_canonical_faces_cover_is_the_sheet_between_its_inner_lip_edges():
    v, f, lm = _canonical()
    cover = find_mouth_cover(v, f, lm, lower_lip_side(v, lm, f))
    inner = np.zeros(len(v), dtype=bool)
    inner[list(INNER_UPPER + INNER_LOWER)] = True
    upper, lower = np.isin(f, INNER_UPPER), np.isin(f, INNER_LOWER)
    # every face of three inner-edge vertices, with a corner on each lip, and nothing else
    sheet = inner[f].all(axis=1) & (upper & ~lower).any(axis=1) & (lower & ~upper).any(axis=1)
    assert sheet.sum() == 18
    np.testing.assert_array_equal(cover, sheet)


def test_the_rig_names_the_sheets_inner_points_and_leaves_them_out_of_the_measure():
    v, f, lm = _canonical()
    rig = shiwa.build_rig((v, f), lm)
    idx = np.asarray(rig.parts["mouth_cover"])
    assert idx.size > 10
    skin = skin_vertices(rig)
    assert not skin[idx].any()
    # no lip vertex of the file is in the cover: they stay skin
    mesh_index = np.asarray(rig.order)[idx]
    assert (mesh_index >= len(v)).all()
    # the open jaw's creases were on the sheet (50 counted as skin): few are left on the skin
    r = rig_quality(rig, ["jawOpen"]).results[0]
    assert r.folds == 0 and r.creases <= 10, (r.folds, r.creases)
    # measured as skin, the sheet would crease at the open jaw
    every = np.ones(len(rig.rest_vertices), dtype=bool)
    assert rig_quality(rig, ["jawOpen"], skin=every).results[0].creases > 3 * max(r.creases, 1)
    # every face of the sheet holds one of its inner points (those refinement left whole are
    # split at their centres), so none is measured as skin: the lips closed over each other
    # (mouthClose on a closed jaw) fold none (8 of the sheet's faces before)
    faces = np.asarray(rig.faces)
    on = np.zeros(len(rig.rest_vertices), dtype=bool)
    on[idx] = True
    sheet = on[faces].any(axis=1)
    side = lower_lip_side(rig.rest_vertices, rig.landmarks, faces)
    bridging = (side[faces].min(axis=1) < 0.25) & (side[faces].max(axis=1) > 0.75)
    between = np.abs(rig.rest_vertices[faces][:, :, 0]).max(axis=1) < 0.5 * abs(
        rig.landmarks["mouth_left"][0] - rig.landmarks["mouth_right"][0])
    assert (bridging & between & ~sheet).sum() == 0
    assert rig_quality(rig, ["mouthClose"]).results[0].folds == 0
    # drawn as the mouth's inside: the sheet and the lips' inner edge it meets
    albedo = rig_albedo(rig)
    rim = np.zeros_like(on)
    rim[faces[sheet].ravel()] = True
    np.testing.assert_allclose(albedo[rim], np.broadcast_to(MOUTH_ALBEDO, (int(rim.sum()), 3)))
    assert rim.sum() > idx.size  # the edge's own vertices too
    far = ~rim & (np.abs(rig.rest_vertices[:, 1] - rig.landmarks["upper_lip"][1]) > 0.01)
    np.testing.assert_allclose(albedo[far], np.broadcast_to(SKIN_ALBEDO, (int(far.sum()), 3)))


def _strip(smooth: bool):
    """Three rows of a flat strip: skin above (y = 2), the upper lip's edge (y = 1), the lower
    lip's (y = 0), skin below (y = -1); the faces between the two edges are the cover. Its
    "refinement" is the identity."""
    x = np.arange(4.0)
    v = np.concatenate([np.c_[x, np.full(4, y), np.zeros(4)] for y in (2.0, 1.0, 0.0, -1.0)])
    f = []
    for r in range(3):
        for c in range(3):
            a, b = 4 * r + c, 4 * r + c + 1
            f += [[a, a + 4, b], [b, a + 4, b + 4]]
    f = np.array(f)
    cover = np.zeros(len(f), dtype=bool)
    cover[6:12] = True
    n = len(v)
    pm = ParentMap(np.repeat(np.arange(n)[:, None], 3, axis=1), np.eye(3)[np.zeros(n, dtype=int)], smooth,
                   np.arange(len(f)))
    return v, f, cover, pm


@pytest.mark.parametrize("smooth", [False, True])
def test_a_cover_face_with_no_inner_point_is_split_at_its_centre(smooth):
    v, f, cover, pm = _strip(smooth)
    assert cover_vertices(f, cover, len(v)).size == 0  # every corner is a lip edge's
    normals = surface_normals(v, f)
    v2, f2, pm2, cover2 = split_bare_cover(v, f, cover, pm, f, normals)
    assert len(v2) == len(v) + 6 and len(f2) == len(f) + 12 and cover2.sum() == 18
    np.testing.assert_array_equal(v2[: len(v)], v)  # the mesh's own vertices first, as they were
    np.testing.assert_array_equal(f2[: len(f)][~cover], f[~cover])  # the skin's faces unchanged
    np.testing.assert_allclose(v2[len(v):], v[f[cover]].mean(axis=1), atol=1e-12)  # flat: the centres
    # the parent map places every vertex where the rig has it, and each face in its original one
    got = pm2.positions(v, normals) if smooth else pm2.interpolate(v)
    np.testing.assert_allclose(got, v2, atol=1e-12)
    assert len(pm2.face_origin) == len(f2)
    np.testing.assert_array_equal(np.sort(pm2.face_origin[len(f):]), np.repeat(np.flatnonzero(cover), 2))
    # the cover's inner points are now the centres; the split faces keep their winding (+Z)
    assert cover_vertices(f2, cover2, len(v2)).tolist() == list(range(len(v), len(v2)))
    e1, e2 = v2[f2[:, 1]] - v2[f2[:, 0]], v2[f2[:, 2]] - v2[f2[:, 0]]
    assert (np.cross(e1, e2)[:, 2] * np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]])[2] > 0).all()
    # split again: nothing is left to split
    v3, f3, _, _ = split_bare_cover(v2, f2, cover2, pm2, f, normals)
    assert len(v3) == len(v2) and len(f3) == len(f2)


def test_splitting_the_cover_checks_its_input():
    v, f, cover, pm = _strip(False)
    with pytest.raises(MeshError, match="cover"):
        split_bare_cover(v, f, cover[:3], pm, f, surface_normals(v, f))
    with pytest.raises(MeshError, match="original face"):
        split_bare_cover(v, f, cover, ParentMap(pm.triangles, pm.weights, False, None), f, surface_normals(v, f))


def test_a_head_whose_lips_part_through_a_socket_has_no_cover():
    rig = shiwa.default_rig("low")
    assert "mouth_cover" not in rig.parts


def test_a_sheet_joined_to_another_part_is_not_cover():
    v, f, lm = _canonical()
    side = lower_lip_side(v, lm, f)
    taken = np.zeros(len(v), dtype=bool)
    taken[[13, 14]] = True
    cover = find_mouth_cover(v, f, lm, side, taken=taken)
    assert 0 < cover.sum() < 18
    assert not np.isin(f[cover], [13, 14]).any()


def test_cover_vertices_are_those_only_cover_faces_hold():
    f = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])
    cover = np.array([True, True, False])
    assert cover_vertices(f, cover, 5).tolist() == [0, 1]


def test_bad_input_raises():
    v, f, lm = _canonical()
    with pytest.raises(MeshError, match="lower_lip"):
        find_mouth_cover(v, f, lm, np.zeros(3))
    with pytest.raises(MeshError, match="taken"):
        find_mouth_cover(v, f, lm, np.zeros(len(v)), taken=np.zeros(2, dtype=bool))
