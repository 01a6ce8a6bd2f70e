"""The mouth's cover: the triangles that close a mouth across the lips are found and are not
measured as skin, on the canonical face (which has them) and on no head that parts its lips
through a socket."""

from __future__ import annotations

import numpy as np
import pytest

import shiwa
from shiwa.errors import MeshError
from shiwa.rig.mouth_cover import cover_vertices, find_mouth_cover
from shiwa.rig.quality import rig_quality, skin_vertices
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
