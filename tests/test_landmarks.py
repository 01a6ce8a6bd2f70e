"""Landmarks: loading, validation and the transform into the rig frame.

``synthetic_face`` (also used by test_rig.py and test_muscles.py) is a mirror-symmetric height
field through the canonical face's landmark positions (centimetres), so these tests need no
data files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import LandmarkError
from shiwa.rig.landmarks import (
    REQUIRED_LANDMARKS,
    Similarity,
    check_landmarks,
    load_landmarks,
    mesh_to_rig,
)
from shiwa.mesh import vertex_normals

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CANONICAL = DATA / "meshes" / "mediapipe-canonical-face"

# (x, y, z) in cm, the subject's left at +X (the canonical face's landmark positions)
_POINTS = {
    "nose_tip": (0.0, -0.46, 7.59), "forehead_top": (0.0, 8.26, 4.48), "glabella": (0.0, 3.27, 5.24),
    "chin": (0.0, -9.40, 4.26), "eye_outer_left": (4.45, 2.66, 3.17), "eye_inner_left": (1.86, 2.59, 3.76),
    "mouth_left": (2.46, -4.34, 4.28), "upper_lip": (0.0, -3.41, 5.98), "lower_lip": (0.0, -5.37, 5.54),
    "brow_inner_left": (1.40, 5.01, 5.32), "brow_mid_left": (3.99, 5.11, 4.47), "brow_outer_left": (5.72, 4.25, 2.83),
}


def landmark_points() -> dict[str, np.ndarray]:
    out = {}
    for name, p in _POINTS.items():
        out[name] = np.array(p)
        if name.endswith("_left"):
            out[name[:-5] + "_right"] = np.array([-p[0], p[1], p[2]])
    return out


def synthetic_face(step: float = 0.35):
    """(vertices (V, 3) cm, faces, landmarks name -> vertex index, mirror (V,) index): a
    height field over an ellipse through the landmarks, exactly symmetric about x = 0."""
    from scipy.interpolate import RBFInterpolator

    lm = landmark_points()
    xy = np.array([p[:2] for p in lm.values()])
    z = np.array([p[2] for p in lm.values()])
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    rxy = np.stack([8.5 * np.cos(ring), -0.5 + 11.5 * np.sin(ring)], axis=1)
    surf = RBFInterpolator(np.vstack([xy, rxy]), np.concatenate([z, np.zeros(len(rxy))]), kernel="thin_plate_spline",
                           smoothing=0.0)
    half = int(round(7.6 / step))
    xs = np.arange(-half, half + 1) * step
    ys = np.arange(-10.6, 9.2, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    # landmarks become grid nodes: snap each to its nearest node and read its height there
    inside = (gx / 7.8) ** 2 + ((gy + 0.5) / 10.4) ** 2 <= 1.0
    ids = -np.ones(gx.shape, dtype=np.int64)
    ids[inside] = np.arange(inside.sum())
    pts = np.stack([gx[inside], gy[inside]], axis=1)
    v = np.column_stack([pts, surf(pts)])
    faces = []
    nx, ny = gx.shape
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = ids[i, j], ids[i + 1, j], ids[i + 1, j + 1], ids[i, j + 1]
            tris = [(a, b, c), (a, c, d)] if xs[i] >= 0 else [(a, b, d), (b, c, d)]
            faces += [t for t in tris if min(t) >= 0]
    f = np.array(faces, dtype=np.int64)
    mirror_pos = v * np.array([-1.0, 1.0, 1.0])
    from scipy.spatial import cKDTree

    dist, mirror = cKDTree(v).query(mirror_pos)
    assert dist.max() < 1e-9
    names = {}
    tree = cKDTree(v[:, :2])
    for name, p in lm.items():
        names[name] = int(tree.query(p[:2])[1])
    return v, f, names, mirror


@pytest.fixture(scope="module")
def face():
    return synthetic_face()


def test_load_from_path_gives_points_and_uses_vertex_indices(tmp_path, face):
    v, f, names, _ = face
    data = {"landmarks": {n: {"vertex": i, "point": [0, 0, 0]} for n, i in names.items()}}
    path = tmp_path / "lm.json"
    path.write_text(json.dumps(data))
    lm = load_landmarks(path, v)
    assert set(lm) == set(REQUIRED_LANDMARKS)
    for n, i in names.items():
        np.testing.assert_array_equal(lm[n], v[i])  # the vertex wins over the point


def test_load_flat_points_and_indices(face):
    v, _, names, _ = face
    lm = load_landmarks({"nose_tip": [1, 2, 3], "chin": names["chin"]}, v)
    np.testing.assert_array_equal(lm["nose_tip"], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(lm["chin"], v[names["chin"]])


@pytest.mark.parametrize(
    "source, message",
    [
        ({"chin": [1, 2]}, "3D point"),
        ({"chin": [1, np.nan, 2]}, "finite"),
        ({"chin": {"vertex": 10**9}}, "vertex index"),
        ({"chin": {"foo": 1}}, "'vertex' or a 'point'"),
        ({"chin": "abc"}, "3 numbers|3D point"),
        ([1, 2, 3], "path or a mapping"),
        ({"landmarks": [1, 2]}, "map names"),
    ],
)
def test_load_rejects_bad_entries(face, source, message):
    v = face[0]
    with pytest.raises(LandmarkError, match=message):
        load_landmarks(source, v)


def test_vertex_index_without_vertices_is_an_error():
    with pytest.raises(LandmarkError, match="no mesh vertices"):
        load_landmarks({"chin": 3})


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(LandmarkError, match="does not exist"):
        load_landmarks(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(LandmarkError, match=r"bad.json: not valid JSON \(line 1, column 2"):
        load_landmarks(bad)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(LandmarkError, match="nested deeper than the JSON parser can follow"):
        load_landmarks(deep)
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"landmarks": {"nose_tip": [0, 0, 1]}, "note": "caf\xe9"}')
    with pytest.raises(LandmarkError, match="expected UTF-8 text, got a byte 0xe9"):
        load_landmarks(latin)


def test_missing_required_names_are_all_listed():
    lm = landmark_points()
    del lm["chin"], lm["brow_mid_left"]
    with pytest.raises(LandmarkError, match="missing required landmarks: chin, brow_mid_left"):
        check_landmarks(lm)


def test_far_from_surface(face):
    v, f, names, _ = face
    lm = {n: v[i].copy() for n, i in names.items()}
    lm["nose_tip"] = lm["nose_tip"] + np.array([0.0, 0.0, 4.0])  # 4 cm in front of the nose
    with pytest.raises(LandmarkError, match="far from the mesh surface: nose_tip"):
        check_landmarks(lm, v, f)


def test_inconsistent_geometry():
    lm = landmark_points()
    lm["chin"] = np.array([0.0, 12.0, 4.0])  # above the forehead
    with pytest.raises(LandmarkError, match="inconsistent landmarks"):
        check_landmarks(lm)
    lm = landmark_points()
    lm["eye_outer_left"] = lm["eye_inner_left"].copy()
    lm["eye_outer_left"][0] -= 1.0  # outer corner medial to the inner one
    with pytest.raises(LandmarkError, match="eye_outer_left lateral"):
        check_landmarks(lm)


def test_mirrored_landmarks_are_a_face_looking_the_wrong_way():
    lm = landmark_points()
    swapped = {}
    for n, p in lm.items():
        other = n.replace("_left", "_tmp").replace("_right", "_left").replace("_tmp", "_right")
        swapped[other] = p
    with pytest.raises(LandmarkError, match="wrong way.*mirrored"):
        check_landmarks(swapped)


def test_inward_normals_are_a_face_looking_the_wrong_way(face):
    v, f, names, _ = face
    lm = {n: v[i] for n, i in names.items()}
    flipped = f[:, ::-1]
    with pytest.raises(LandmarkError, match="wrong way.*normals"):
        check_landmarks(lm, v, flipped, vertex_normals(v, flipped))
    check_landmarks(lm, v, f, vertex_normals(v, f))  # the right winding passes


def test_transform_snaps_centimetres_and_is_a_similarity():
    lm = landmark_points()
    t = mesh_to_rig(lm)
    assert t.scale == 0.01
    np.testing.assert_allclose(t.rotation @ t.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(t.rotation) == pytest.approx(1.0)
    rig = {n: t.apply(p) for n, p in lm.items()}
    assert rig["eye_outer_left"][0] > 0 > rig["eye_outer_right"][0]  # subject's left = +X
    assert rig["forehead_top"][1] > 0 > rig["chin"][1]  # +Y up
    assert rig["nose_tip"][2] > rig["eye_inner_left"][2]  # face toward +Z
    p = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(t.invert(t.apply(p)), p, atol=1e-12)


def test_transform_undoes_a_rotation_and_units():
    lm = landmark_points()
    angle = 0.7
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    moved = {n: 10.0 * rot @ p + np.array([5.0, -3.0, 2.0]) for n, p in lm.items()}  # millimetres
    a, b = mesh_to_rig(lm), mesh_to_rig(moved)
    assert b.scale == 0.001
    for n in lm:
        np.testing.assert_allclose(b.apply(moved[n]), a.apply(lm[n]), atol=1e-12)


def test_units_option():
    lm = landmark_points()
    assert mesh_to_rig(lm, units="mm").scale == 0.001
    assert mesh_to_rig(lm, units=0.5).scale == 0.5
    with pytest.raises(LandmarkError, match="expected units"):
        mesh_to_rig(lm, units="furlong")
    with pytest.raises(LandmarkError, match="positive"):
        mesh_to_rig(lm, units=-1.0)


def test_identity_similarity():
    p = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_array_equal(Similarity.identity().apply(p), p)


def test_canonical_landmarks_file():
    if not CANONICAL.is_dir():
        pytest.skip(f"the shared data folder is absent ({CANONICAL})")
    from shiwa.mesh import load_mesh

    mesh = load_mesh(CANONICAL / "canonical_face_model.obj")
    lm = load_landmarks(CANONICAL / "landmarks.json", mesh.vertices)
    check_landmarks(lm, mesh.vertices, mesh.faces, mesh.vertex_normals)
    assert mesh_to_rig(lm).scale == 0.01


def test_optional_landmarks_are_checked_where_a_face_puts_them():
    from shiwa.rig.landmarks import check_landmarks as check
    from shiwa.rig.skinning import pivots_from_landmarks

    lm = landmark_points()  # cm
    est = pivots_from_landmarks(lm)
    good = dict(lm, eye_center_left=est["eye_left"], eye_center_right=est["eye_right"],
                jaw_hinge_left=est["jaw_hinge_left"], jaw_hinge_right=est["jaw_hinge_right"])
    check(good)  # the rig's own estimates are where a face puts them
    for name, scale, message in (("jaw_hinge_left", 10.0, "jaw_hinge_left on the subject's left"),   # mm in a cm file
                                 ("jaw_hinge_right", 1e6, "jaw_hinge_right on the subject's right"),
                                 ("eye_center_left", 10.0, "eye_center_left behind the eye's corners"),
                                 ("eye_center_right", 0.1, "eye_center_right behind the eye's corners")):
        bad = dict(good, **{name: good[name] * scale})
        with pytest.raises(LandmarkError, match=message):
            check(bad)
    # an eye centre in front of the eye is no eye centre
    front = dict(good, eye_center_left=good["eye_center_left"] + np.array([0.0, 0.0, 2.0]))
    with pytest.raises(LandmarkError, match="in front"):
        check(front)
