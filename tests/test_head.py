"""The built-in head: counts, spacing where wrinkles form, landmarks, proportions, orientation,
symmetry, parts and the cuts along the eyes and the mouth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.head.builtin import QUALITIES, builtin_head

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CANONICAL = DATA / "meshes" / "mediapipe-canonical-face" / "landmarks.json"

FACE_LANDMARKS = (
    "nose_tip", "forehead_top", "glabella", "chin",
    "eye_outer_left", "eye_inner_left", "eye_outer_right", "eye_inner_right",
    "mouth_left", "mouth_right", "upper_lip", "lower_lip",
    "brow_inner_left", "brow_mid_left", "brow_outer_left",
    "brow_inner_right", "brow_mid_right", "brow_outer_right",
)
EXTRA_ON_SURFACE = (
    "nose_base", "subnasale", "nostril_left", "nostril_right", "cheek_left", "cheek_right",
    "ear_left", "ear_right", "head_top", "neck_base",
)
INTERNAL = ("eye_center_left", "eye_center_right", "jaw_hinge_left", "jaw_hinge_right")
PARTS = (
    "eyeball_left", "eyeball_right", "lid_upper_left", "lid_upper_right", "lid_lower_left",
    "lid_lower_right", "lips_upper", "lips_lower", "skin", "jaw",
)


@pytest.fixture(scope="module", params=list(QUALITIES))
def head(request):
    return builtin_head(request.param)


@pytest.fixture(scope="module")
def high():
    return builtin_head("high")


def _edges(faces):
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.sort(e, axis=1)


def _point_mesh_distance(p, v, f):
    """Distance from point ``p`` to the triangle mesh (brute force over nearby faces)."""
    tri = v[f]
    near = ((tri.min(axis=1) - 1e-3 <= p) & (p <= tri.max(axis=1) + 1e-3)).all(axis=1)
    tri = tri[near]
    best = np.inf
    for a, b, c in tri:
        # minimise over a fine barycentric sampling plus the exact plane projection
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        q = p - np.dot(p - a, n) * n
        m = np.array([b - a, c - a]).T
        w, *_ = np.linalg.lstsq(m, q - a, rcond=None)
        if w.min() >= -1e-9 and w.sum() <= 1 + 1e-9:
            best = min(best, abs(np.dot(p - a, n)))
        else:
            for e0, e1 in ((a, b), (b, c), (c, a)):
                t = np.clip(np.dot(p - e0, e1 - e0) / np.dot(e1 - e0, e1 - e0), 0, 1)
                best = min(best, np.linalg.norm(p - (e0 + t * (e1 - e0))))
    return best


def test_arrays_are_finite_and_typed(head):
    assert head.vertices.dtype == np.float64 and head.vertices.shape[1] == 3
    assert head.faces.dtype == np.int64 and head.faces.shape[1] == 3
    assert np.isfinite(head.vertices).all()
    assert head.faces.min() == 0 and head.faces.max() == head.vertices.shape[0] - 1
    assert np.isfinite(head.jaw_weight).all()
    assert head.jaw_weight.shape == (head.vertices.shape[0],)
    assert 0.0 <= head.jaw_weight.min() and head.jaw_weight.max() <= 1.0
    assert head.eye_radius == pytest.approx(0.012)


def test_vertex_counts_per_quality():
    n = {q: builtin_head(q).vertices.shape[0] for q in QUALITIES}
    assert n["high"] >= 50_000
    assert n["low"] < 10_000
    assert n["low"] < n["medium"] < n["high"]


def test_cached_and_bad_quality():
    assert builtin_head("low") is builtin_head("low")
    with pytest.raises(ShiwaError, match="quality"):
        builtin_head("ultra")
    with pytest.raises(ShiwaError, match="quality"):
        builtin_head(3)


def test_size_is_an_adult_head(head):
    v = head.vertices[head.parts["skin"]]
    top = head.landmarks["head_top"][1]
    assert 0.21 < top - head.landmarks["chin"][1] < 0.26  # menton to vertex
    breadth = np.ptp(v[(v[:, 1] > 0.0) & (v[:, 1] < 0.06), 0])
    assert 0.14 < breadth < 0.19  # ears included
    length = np.ptp(v[(v[:, 1] > 0.005) & (v[:, 1] < 0.04), 2])
    assert 0.18 < length < 0.22  # glabella to the back of the head


def test_spacing_in_wrinkle_areas(high):
    outer = np.setdiff1d(high.parts["skin"], high.parts["mouth_inner"])
    v, f = high.vertices, high.faces[np.isin(high.faces, outer).all(axis=1)]
    e = _edges(f)
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    mid = 0.5 * (v[e[:, 0]] + v[e[:, 1]])
    x, y, z = np.abs(mid[:, 0]), mid[:, 1], mid[:, 2]
    regions = {
        "forehead": (x < 0.045) & (y > 0.028) & (y < 0.06) & (z > 0.05),
        "glabella": (x < 0.013) & (y > 0.008) & (y < 0.028) & (z > 0.08),
        "eye corners": (x > 0.0465) & (x < 0.063) & (np.abs(y) < 0.012) & (z > 0.04),
        "nasolabial": (x > 0.019) & (x < 0.033) & (y > -0.067) & (y < -0.04) & (z > 0.07),
    }
    for name, m in regions.items():
        assert m.sum() > 1000, name
        assert length[m].max() <= 1.5e-3, f"{name}: max edge {length[m].max() * 1e3:.2f} mm"


def test_landmarks_present_and_on_the_surface(head):
    lm = head.landmarks
    for name in FACE_LANDMARKS + EXTRA_ON_SURFACE + INTERNAL:
        assert name in lm, name
        assert lm[name].shape == (3,) and np.isfinite(lm[name]).all()
    v, f = head.vertices, head.faces
    for name in FACE_LANDMARKS + EXTRA_ON_SURFACE:
        assert _point_mesh_distance(lm[name], v, f) < 1e-7, name
    for side in ("left", "right"):
        c = lm[f"eye_center_{side}"]
        ball = v[head.parts[f"eyeball_{side}"]]
        d = np.linalg.norm(ball - c, axis=1)
        back = ball[:, 2] < c[2]
        np.testing.assert_allclose(d[back], head.eye_radius, atol=1e-12)
        assert d.max() <= head.eye_radius + 0.0008 and d.min() > 0.99 * head.eye_radius  # the cornea
        assert np.argmax(d) == np.argmax(ball[:, 2])  # rising at the front pole (the gaze)
    # Landmarks sit where they should relative to each other.
    assert lm["nose_tip"][2] > lm["upper_lip"][2] > lm["mouth_left"][2]
    assert lm["forehead_top"][1] > lm["glabella"][1] > lm["nose_tip"][1] > lm["upper_lip"][1]
    assert lm["upper_lip"][1] > lm["lower_lip"][1] > lm["chin"][1]
    assert lm["eye_outer_left"][0] > lm["eye_inner_left"][0] > 0 > lm["eye_inner_right"][0]
    assert lm["jaw_hinge_left"][2] < lm["cheek_left"][2]
    assert lm["ear_left"][0] > lm["jaw_hinge_left"][0] > lm["eye_outer_left"][0]
    assert lm["neck_base"][1] < lm["chin"][1] - 0.05


def _proportions(lm):
    def mid(a, b):
        return 0.5 * (np.asarray(lm[a]) + np.asarray(lm[b]))

    eye_l, eye_r = mid("eye_inner_left", "eye_outer_left"), mid("eye_inner_right", "eye_outer_right")
    eyes = 0.5 * (eye_l + eye_r)
    brows = mid("brow_mid_left", "brow_mid_right")
    return {
        "inter-ocular width": np.linalg.norm(eye_l - eye_r),
        "eye to brow": np.linalg.norm(brows - eyes),
        "nose length": np.linalg.norm(np.asarray(lm["glabella"]) - lm["nose_tip"]),
        "mouth width": np.linalg.norm(np.asarray(lm["mouth_left"]) - lm["mouth_right"]),
        "eyes to chin": np.linalg.norm(eyes - lm["chin"]),
        "brow to forehead top": np.linalg.norm(brows - lm["forehead_top"]),
    }


def test_proportions_match_the_canonical_face(head):
    if not CANONICAL.is_file():
        pytest.skip(f"canonical face landmarks not found at {CANONICAL}")
    ref = {k: np.array(v["point"]) for k, v in json.loads(CANONICAL.read_text())["landmarks"].items()}
    ours, theirs = _proportions(head.landmarks), _proportions(ref)
    names = list(ours)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ratio = (ours[a] / ours[b]) / (theirs[a] / theirs[b])
            assert abs(ratio - 1) <= 0.15, f"{a} / {b}: {ratio:.3f} of the canonical ratio"


def test_faces_are_not_degenerate(head):
    v, f = head.vertices, head.faces
    assert (f[:, 0] != f[:, 1]).all() and (f[:, 1] != f[:, 2]).all() and (f[:, 2] != f[:, 0]).all()
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    assert area.min() > 1e-12


def test_normals_point_outward(head):
    v, f = head.vertices, head.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for side in ("left", "right"):
        ball = np.isin(f, head.parts[f"eyeball_{side}"]).all(axis=1)
        c = head.landmarks[f"eye_center_{side}"]
        assert (np.einsum("ij,ij->i", n[ball], v[f[ball]].mean(axis=1) - c) > 0).all()
        # a closed sphere: its signed volume is close to 4/3 pi r^3
        tri = v[f[ball]] - c
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
        assert vol == pytest.approx(4 / 3 * np.pi * head.eye_radius**3, rel=0.05)
    skin = np.isin(f, head.parts["skin"]).all(axis=1)
    tri = v[f[skin]]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert 3e-3 < volume < 7e-3  # a head and neck of about 4-5 litres, positive: outward
    # Locally too: the face's normals look forward, the top's up.
    centroid = tri.mean(axis=1)
    front = (centroid[:, 2] > 0.08) & (np.abs(centroid[:, 0]) < 0.02) & (centroid[:, 1] > 0.01)
    assert (n[skin][front][:, 2] > 0).all()
    top = centroid[:, 1] > 0.105
    assert (n[skin][top][:, 1] > 0).all()


def test_outer_skin_has_no_folds(head):
    # Every face agrees with the smooth normals at its corners: the sweep never folds over.
    from shiwa.mesh import face_normals, vertex_normals

    v, f = head.vertices, head.faces
    outer = ~np.isin(f, head.parts["mouth_inner"]).any(axis=1)
    agree = np.einsum("ij,ij->i", face_normals(v, f), vertex_normals(v, f)[f].mean(axis=1))
    assert agree[outer].min() > 0


def test_skin_is_closed_except_the_eye_openings(head):
    f = head.faces[np.isin(head.faces, head.parts["skin"]).all(axis=1)]
    e = _edges(f)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() == 2
    boundary = np.unique(uniq[counts == 1])
    allowed = np.concatenate([head.parts[k] for k in (
        "lid_margin_upper_left", "lid_margin_lower_left", "lid_margin_upper_right",
        "lid_margin_lower_right")] + [
        [np.argmin(np.linalg.norm(head.vertices - head.landmarks[n], axis=1))] for n in (
            "eye_inner_left", "eye_outer_left", "eye_inner_right", "eye_outer_right")])
    assert set(boundary.tolist()) == set(allowed.tolist())


def test_orientation_is_consistent(head):
    # Each directed edge is used by one face at most: neighbours agree on the winding.
    f = head.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    _, counts = np.unique(directed, axis=0, return_counts=True)
    assert counts.max() == 1


def test_mouth_pocket_lies_inside_the_head(head):
    inner = head.vertices[head.parts["mouth_inner"]]
    lm = head.landmarks
    assert inner.shape[0] > 20
    assert inner[:, 2].max() <= lm["upper_lip"][2] and inner[:, 2].min() > lm["mouth_left"][2] - 0.03
    assert lm["nose_base"][1] > inner[:, 1].max() and inner[:, 1].min() > lm["chin"][1]


def test_lips_are_distinct_rows_that_touch(head):
    up, lo = head.parts["lip_line_upper"], head.parts["lip_line_lower"]
    assert up.size == lo.size > 3
    assert not set(up.tolist()) & set(lo.tolist())
    np.testing.assert_allclose(head.vertices[up], head.vertices[lo], atol=1e-12)
    assert set(up.tolist()) <= set(head.parts["lips_upper"].tolist())
    assert set(lo.tolist()) <= set(head.parts["lips_lower"].tolist())
    assert not set(head.parts["lips_upper"].tolist()) & set(head.parts["lips_lower"].tolist())


def test_eyes_are_open_and_lids_rest_on_the_eyeballs(head):
    for side in ("left", "right"):
        c = head.landmarks[f"eye_center_{side}"]
        up = head.vertices[head.parts[f"lid_margin_upper_{side}"]]
        lo = head.vertices[head.parts[f"lid_margin_lower_{side}"]]
        assert up[:, 1].max() - lo[:, 1].min() > 0.007  # the fissure is open, ~ 1 cm high
        for k in ("lid_upper", "lid_lower", "lid_margin_upper", "lid_margin_lower"):
            d = np.linalg.norm(head.vertices[head.parts[f"{k}_{side}"]] - c, axis=1)
            assert (d > head.eye_radius).all() and (d < head.eye_radius + 0.0025).all(), k
        assert (head.vertices[head.parts[f"lid_upper_{side}"], 1] > c[1] - 0.002).all()


def test_parts(head):
    n = head.vertices.shape[0]
    for name in PARTS:
        p = head.parts[name]
        assert p.dtype == np.int64 and p.size > 0, name
        assert p.min() >= 0 and p.max() < n
    skin = set(head.parts["skin"].tolist())
    balls = set(head.parts["eyeball_left"].tolist()) | set(head.parts["eyeball_right"].tolist())
    mouth = set(np.concatenate([head.parts[k] for k in ("teeth_upper", "teeth_lower", "tongue")]).tolist())
    assert not skin & balls and not skin & mouth and not balls & mouth and len(skin | balls | mouth) == n
    w = head.jaw_weight
    lm = head.landmarks
    near = lambda name: int(np.argmin(np.linalg.norm(head.vertices[head.parts["skin"]] - lm[name], axis=1)))
    skin_idx = head.parts["skin"]
    assert w[skin_idx[near("chin")]] > 0.99
    assert w[skin_idx[near("forehead_top")]] == 0.0 and w[skin_idx[near("nose_tip")]] == 0.0
    assert w[head.parts["lip_line_lower"]].max() == pytest.approx(1.0)
    assert w[head.parts["lip_line_upper"]].min() == 0.0
    assert (w[head.parts["eyeball_left"]] == 0).all()
    assert set(head.parts["jaw"].tolist()) == set(np.flatnonzero(w > 0.5).tolist())


def test_bilateral_symmetry(head):
    m = head.mirror_index
    v = head.vertices
    np.testing.assert_array_equal(m[m], np.arange(v.shape[0]))
    np.testing.assert_array_equal(v[m], v * np.array([-1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(head.jaw_weight[m], head.jaw_weight)
    for name, p in head.parts.items():
        if name.endswith("_left"):
            other = head.parts[name[: -len("_left")] + "_right"]
            assert set(m[p].tolist()) == set(other.tolist()), name
        elif not name.endswith("_right"):
            assert set(m[p].tolist()) == set(p.tolist()), name
    for name, p in head.landmarks.items():
        if name.endswith("_left"):
            q = head.landmarks[name[: -len("_left")] + "_right"]
            np.testing.assert_allclose(q, p * np.array([-1.0, 1.0, 1.0]), atol=1e-12)
        elif not name.endswith("_right"):
            assert abs(p[0]) < 1e-9, name


def test_read_only(head):
    with pytest.raises(ValueError):
        head.vertices[0, 0] = 1.0
    with pytest.raises(ValueError):
        head.landmarks["nose_tip"][0] = 1.0
    with pytest.raises(ValueError):
        head.parts["skin"][0] = 1
    with pytest.raises(AttributeError):
        head.eye_radius = 1.0


def test_lips_and_jaw_stay_on_the_face(head):
    """The lips are on the face: no vertex at the back of the head, at the mouth's height, is
    taken for lip (it was coloured as lip and moved with the jaw)."""
    v = head.vertices
    for name in ("lips_upper", "lips_lower"):
        assert (v[head.parts[name], 2] > 0.04).all(), name
    back = np.asarray(head.parts["skin"])[v[head.parts["skin"], 2] < -0.02]  # 2 cm behind the ears
    assert head.jaw_weight[back].max() == 0.0
