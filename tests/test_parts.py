"""A head's parts from its file (shiwa.rig.parts): found by material / group name and place,
and moving as parts do in the rig: eyes with the gaze, teeth with the jaw, lashes on the lids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import LandmarkError, MeshError
from shiwa.mesh import Mesh, read_obj
from shiwa.rig.build import build_rig
from shiwa.rig.parts import LABELS, PART_FIELDS, SOCKETS, component_labels, face_labels, find_parts, fit_sphere, label_of

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"


def _mesh_index(rig, name):
    """A part's vertices as indices of the input mesh (the rig keeps its own order)."""
    return np.sort(rig.order[rig.parts[name]])


def _rigid(before, after, atol):
    """Whether ``after`` is ``before`` moved rigidly: every pairwise distance kept."""
    d0 = np.linalg.norm(before[:, None] - before[None], axis=2)
    d1 = np.linalg.norm(after[:, None] - after[None], axis=2)
    return np.abs(d1 - d0).max() <= atol


# -- names ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name, label", [
    ("M_ScleraLeft", "eyeball_left"), ("M_IrisRight", "eyeball_right"), ("Cornea_L", "eyeball_left"),
    ("eyeball", "eyeball"), ("M_EyeLashes", "lashes"), ("eyelashes_R", "lashes_right"), ("Eyebrows", "brows"),
    ("M_Teeth", "teeth"), ("lower_tooth_3", "teeth_lower"), ("TeethUpper", "teeth_upper"),
    ("M_GumsTongue", "gums_tongue"), ("Tongue", "tongue"), ("gums", "gums"), ("M_LacrimalFluid", "shell"),
    ("M_EyeOcclusion", "shell"), ("tearline_L", "shell_left"), ("M_EyeBlend", "shell"),
    ("MouthSocket", "mouth_socket"), ("oral_cavity", "mouth_socket"), ("EyeSocket_L", "eye_socket_left"),
    ("M_Face", None), ("M_BackHead", None), ("eyelid_skin", None), ("default", None),
])
def test_labels_from_names(name, label):
    assert label_of(name) == label


def test_a_material_names_the_part_over_its_group():
    out, by_index = face_labels(4, 3, face_material=[0, -1, 1, -1], materials=("M_Teeth", "skin"),
                                face_group=[0, 0, 0, -1], groups=("eyelashes",))
    # a material that names no part leaves the face its group's (a glTF node "eyelashes" drawn
    # with a material "skin" is lashes)
    assert out.tolist() == [LABELS.index("teeth"), LABELS.index("lashes"), LABELS.index("lashes"), -1]
    assert by_index == {}
    assert face_labels(3, 3)[0].tolist() == [-1, -1, -1]


def test_a_parts_map_names_materials_and_gives_vertices():
    out, by_index = face_labels(3, 10, face_material=[0, 1, 2], materials=("Mat_A", "M_Teeth", "M_IrisLeft"),
                                parts_map={"Mat_A": "tongue", "M_Teeth": "skin", "lashes_left": [4, 2, 2]})
    # the map wins over the patterns ("M_Teeth" kept skin); the patterns name the rest
    assert out.tolist() == [LABELS.index("tongue"), -1, LABELS.index("eyeball_left")]
    np.testing.assert_array_equal(by_index["lashes_left"], [2, 4])


@pytest.mark.parametrize("entry, message", [
    ({"M_Teeth": "fangs"}, r"expected the role of parts entry 'M_Teeth' among \[.*'tongue'.*\], got 'fangs'"),
    ({"M_Nope": "teeth"}, r"expected parts entry 'M_Nope' to name a material or group of the mesh \(it has \['M_Teeth'\]\)"),
    ({"fangs": [1, 2]}, r"expected parts entry 'fangs' to be a role among"),
    ({"tongue": [1, 10]}, r"expected the vertex indices of parts entry 'tongue' in \[0, 9\], got \[1, 10\]"),
    ({"tongue": [-1]}, r"in \[0, 9\], got \[-1, -1\]"),
    ({"tongue": [1.5]}, r"expected parts entry 'tongue' as a list of vertex indices"),
])
def test_bad_parts_maps_are_refused(entry, message):
    with pytest.raises(LandmarkError, match=message):
        face_labels(1, 10, face_material=[0], materials=("M_Teeth",), parts_map=entry)


def test_bad_labels_are_rejected():
    with pytest.raises(MeshError, match=r"expected \(3,\) face labels, got shape \(2,\)"):
        face_labels(3, 3, face_material=[0, 0], materials=("M_Teeth",))
    with pytest.raises(MeshError, match=r"expected \(1,\) face labels, got shape \(2,\)"):
        find_parts(np.eye(3), np.array([[0, 1, 2]]), np.array([0, 0]), {})


def test_a_sphere_fit_finds_centre_and_radius():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c = np.array([0.031, 0.004, -0.008])
    p = c + 0.012 * u
    p[u[:, 2] > 0.9] += 0.002 * u[u[:, 2] > 0.9]  # a cornea bulging out of the sphere
    centre, radius, rms = fit_sphere(p)
    np.testing.assert_allclose(centre, c, atol=2e-4)
    assert radius == pytest.approx(0.012, rel=0.02) and rms < 2e-4


# -- a head shiwa did not come with: the built-in one, given as a file would give it --------
@pytest.fixture(scope="module")
def labelled_head():
    """The built-in head (low) as a labelled mesh: its eyeballs in sclera materials, and a
    strip of lashes on the left upper lid, as a third material; rigged from that mesh."""
    pytest.importorskip("shiwa.head.builtin", reason="the built-in head module is not there")
    from shiwa.head.builtin import builtin_head

    h = builtin_head("low")
    v, f = np.asarray(h.vertices), np.asarray(h.faces)
    material = np.zeros(len(f), dtype=np.int64)  # 0: skin
    for i, side in ((1, "left"), (2, "right")):
        ball = np.zeros(len(v), dtype=bool)
        ball[h.parts[f"eyeball_{side}"]] = True
        material[ball[f].all(axis=1)] = i
    # the lashes: roots just off the upper lid margin, tips 4 mm out and up
    margin = np.asarray(h.parts["lid_margin_upper_left"])
    margin = margin[np.argsort(v[margin, 0])]
    t = np.linspace(0.0, 1.0, 9)
    line = np.stack([np.interp(t, np.linspace(0, 1, len(margin)), v[margin, k]) for k in range(3)], axis=1)
    roots = line + np.array([0.0, 0.0005, 0.0008])
    tips = roots + np.array([0.0, 0.003, 0.003])
    base = len(v)
    strip = []
    for k in range(len(t) - 1):
        r0, r1, t0, t1 = base + k, base + k + 1, base + len(t) + k, base + len(t) + k + 1
        strip += [[r0, r1, t1], [r0, t1, t0]]
    v2 = np.concatenate([v, roots, tips])
    f2 = np.concatenate([f, np.array(strip)])
    material = np.concatenate([material, np.full(len(strip), 3)])
    mesh = Mesh(v2, f2, face_material=material, materials=("skin", "Sclera_L", "Sclera_R", "Eyelashes"))
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    rig = build_rig(mesh, lm, quality="low", refine=False)
    return h, mesh, rig, np.arange(base, len(v2))


def test_parts_are_found_in_a_labelled_head(labelled_head):
    h, mesh, rig, lash = labelled_head
    for side in ("left", "right"):
        ball = np.asarray(h.parts[f"eyeball_{side}"])
        ball_faces = np.zeros(len(mesh.vertices), dtype=bool)
        ball_faces[ball] = True
        inside = np.unique(mesh.faces[ball_faces[mesh.faces].all(axis=1)])
        # an eyeball vertex on a face shared with skin stays skin; every other one is found
        shared = np.unique(mesh.faces[(mesh.face_material == 0)])
        expected = np.setdiff1d(inside, shared)
        np.testing.assert_array_equal(_mesh_index(rig, f"eyeball_{side}"), expected)
    np.testing.assert_array_equal(_mesh_index(rig, "lashes_left"), lash)
    assert "lashes_right" not in rig.parts


def test_lashes_ride_on_the_closing_lid(labelled_head):
    _, _, rig, mesh_lash = labelled_head
    sk = rig.skeleton
    lash = rig.parts["lashes_left"]
    lid = sk.index("lid_upper_left")
    w = np.where(sk.joints[lash] == lid, sk.weights[lash], 0.0).sum(axis=1)
    assert w.max() > 0.5  # they have the lid's weights, not their own (none: they float off the skin)
    rest = rig.rest_vertices
    x = rig.evaluate({"eyeBlinkLeft": 1.0})
    drop = rest[lash, 1] - x[lash, 1]
    assert drop.max() > 0.003  # they come down with the lid
    # a lash's tip follows the lid skin its root does (not the skin nearest the tip): the
    # root-to-tip length changes little (on this coarse head neighbouring lid vertices'
    # weights differ by up to 0.6, so a tip nearer the next root stretches its lash some)
    inverse = np.empty_like(rig.order)
    inverse[rig.order] = np.arange(len(rig.order))
    n = len(mesh_lash) // 2
    root, tip = inverse[mesh_lash[:n]], inverse[mesh_lash[n:]]
    before = np.linalg.norm(rest[tip] - rest[root], axis=1)
    after = np.linalg.norm(x[tip] - x[root], axis=1)
    np.testing.assert_allclose(after, before, rtol=0.25)


def test_eyes_from_the_file_turn_rigidly_and_only_the_eyes_surroundings_follow(labelled_head):
    _, _, rig, _ = labelled_head
    rest = rig.rest_vertices
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookUpLeft": 1.0})
    assert _rigid(rest[ball], x[ball], 1e-9)
    moved = np.linalg.norm(x - rest, axis=1) > 1e-9
    assert moved[ball].sum() > 0.5 * len(ball)
    # the lids and the skin around the eye follow the gaze (lid-follow fields, over the orbit);
    # nothing farther than 0.6 eye distances from the eye's centre moves, nor the other eye
    centre = rig.landmarks["eye_center_left"]
    reach = 0.6 * np.linalg.norm(rig.landmarks["eye_center_left"] - rig.landmarks["eye_center_right"])
    far = np.linalg.norm(rest - centre, axis=1) > reach
    far[ball] = False
    assert not moved[far].any()
    assert not moved[rig.parts["eyeball_right"]].any()
    # a blink or a brow raise does not move the eyeball
    for controls in ({"eyeBlinkLeft": 1.0}, {"browInnerUp": 1.0}, {"cheekSquintLeft": 1.0}):
        y = rig.evaluate(controls)
        np.testing.assert_array_equal(y[ball], rest[ball])


def test_without_parts_from_file_the_mesh_is_all_skin(labelled_head):
    h, mesh, _, _ = labelled_head
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    plain = build_rig(mesh, lm, quality="low", refine=False, parts_from_file=False)
    assert not any(k.startswith(("eyeball", "lashes", "mouth_socket")) for k in plain.parts)
    # parts given by hand still replace those the file names
    mine = build_rig(mesh, lm, quality="low", refine=False, parts={"eyeball_left": np.arange(3)})
    np.testing.assert_array_equal(_mesh_index(mine, "eyeball_left"), np.arange(3))
    assert "eyeball_right" in mine.parts


# -- the ICT-FaceKit head, against its own blendshapes --------------------------------------
@pytest.fixture(scope="module")
def ict():
    if not ICT.is_dir():
        pytest.skip(f"the ICT-FaceKit head is not at {ICT}")
    mesh = read_obj(ICT / "generic_neutral_mesh.obj")
    rig = build_rig(mesh, ICT / "landmarks.json", quality="low")
    z = np.load(ICT / "expression_deltas.npz")
    deltas = {str(n): d for n, d in zip(z["names"], z["deltas"])}
    return mesh, rig, deltas


def _material_vertices(mesh, *names):
    sel = np.isin(mesh.face_material, [mesh.materials.index(n) for n in names])
    return np.unique(mesh.faces[sel])


def _range(a, b):
    return np.arange(a, b + 1)


def test_ict_parts_are_its_materials(ict):
    """Each role gets its vertex range of ICT-FaceKit's own table (SOURCE.txt)."""
    mesh, rig, _ = ict
    expect = {
        "eyeball_left": _range(21451, 23020), "eyeball_right": _range(23021, 24590),
        "teeth_upper": _range(17039, 19246), "teeth_lower": _range(19247, 21450),
        "lashes_left": _range(25351, 26034), "lashes_right": _range(26035, 26718),
        "shell_left": np.concatenate([_range(24591, 24794), _range(24999, 25022), _range(25047, 25198)]),
        "shell_right": np.concatenate([_range(24795, 24998), _range(25023, 25046), _range(25199, 25350)]),
    }
    for name, idx in expect.items():
        np.testing.assert_array_equal(_mesh_index(rig, name), idx, err_msg=name)
    gums_tongue = np.concatenate([_mesh_index(rig, k) for k in ("gums_upper", "gums_lower", "tongue")])
    np.testing.assert_array_equal(np.sort(gums_tongue), _range(14062, 17038))
    assert len(rig.parts["tongue"]) > 500  # the tongue: its own role, not the lower gums
    assert (mesh.vertices[_mesh_index(rig, "eyeball_left"), 0] > 0).all()
    # the mouth socket, found by its place (it is part of M_BackHead): most of its range
    socket = _mesh_index(rig, "mouth_socket")
    ref = _range(11248, 13293)
    assert np.isin(ref, socket).mean() > 0.9 and np.isin(socket, ref).mean() > 0.9


def test_ict_eyes_turn_about_their_fitted_centres(ict):
    mesh, rig, _ = ict
    rest = rig.rest_vertices
    for side, sign in (("left", 1.0), ("right", -1.0)):
        ball = rig.parts[f"eyeball_{side}"]
        c = rig.landmarks[f"eye_center_{side}"]
        centre, radius, _ = fit_sphere(rest[ball])
        np.testing.assert_allclose(c, centre, atol=1e-12)  # the pivot is the fitted centre
        assert rig.skeleton.pivots[rig.skeleton.index(f"eye_{side}")] == pytest.approx(c)
        x = rig.evaluate({f"eyeLookUp{side.title()}": 1.0, f"eyeLookOut{side.title()}": 1.0})
        some = ball[:: max(1, len(ball) // 300)]
        d0 = np.linalg.norm(rest[some][:, None] - rest[some][None], axis=2)
        d1 = np.linalg.norm(x[some][:, None] - x[some][None], axis=2)
        assert np.abs(d1 - d0).max() <= 1e-9 * d0.max()  # rigid, to 1e-9 relative
        assert np.linalg.norm(x[ball] - rest[ball], axis=1).max() > 0.002
        # the centre stays where it was: every vertex keeps its distance to it
        np.testing.assert_allclose(np.linalg.norm(x[ball] - c, axis=1), np.linalg.norm(rest[ball] - c, axis=1),
                                   rtol=1e-9)
    assert rig.eye_radius == pytest.approx(np.mean([fit_sphere(rest[rig.parts[f"eyeball_{s}"]])[1]
                                                    for s in ("left", "right")]))


def _bare(rig, x, side):
    """The share of the front half of an eyeball's vertices a camera straight ahead sees: the
    ray to each vertex meets no skin before it (lashes and the eyes' shells are not skin, so
    they do not hide it)."""
    from shiwa.render.camera import frame_mesh
    from shiwa.rig.quality import skin_vertices
    from shiwa.track.cast import cast

    p = x[np.unique(rig.parts[f"eyeball_{side}"])]
    p = p[p[:, 2] > np.median(p[:, 2])]
    size = (512, 512)
    camera = frame_mesh(rig.rest_vertices, view="front", size=size)
    xy, _ = camera.project(p, size)
    hits = cast(x, rig.faces, camera, xy, size, face_mask=skin_vertices(rig)[rig.faces].all(axis=1))
    ahead = np.linalg.norm(p - camera.eye, axis=1)  # distance along each pixel's ray
    return float((~(hits.hit & (hits.depth < ahead - 1e-6))).mean())


def test_ict_blink_covers_the_eyeball(ict):
    """The ICT head's lids are skin over its eyeball parts: closed (eyeBlink at 1) they leave at
    most a sliver of the eyeball bare to a camera ahead, at the outer corner (measured 4% of
    the eyeball's front; 13% when such lids closed by 0.45 rad, as lids over no eyeball still
    do), against about 70% at rest."""
    _, rig, _ = ict
    for side in ("left", "right"):
        name = f"eyeBlink{side.title()}"
        at_rest = _bare(rig, rig.rest_vertices, side)
        half = _bare(rig, rig.evaluate({name: 0.5}), side)
        shut = _bare(rig, rig.evaluate({name: 1.0}), side)
        assert at_rest > 0.6 and at_rest > half > shut, (side, at_rest, half, shut)
        assert shut <= 0.06, (side, shut)


def test_ict_lower_teeth_and_tongue_move_exactly_with_the_jaw(ict):
    from shiwa.rig.jaw_share import SEAM_REACH
    from shiwa.rig.landmarks import eye_distance

    _, rig, _ = ict
    sk = rig.skeleton
    jaw = sk.index("jaw")
    w = np.where(sk.joints == jaw, sk.weights, 0.0).sum(axis=1)
    idx = rig.parts["teeth_lower"]
    assert (sk.joints[idx, 1] == jaw).all() and (sk.weights[idx, 1] == 1.0).all()
    idx = rig.parts["teeth_upper"]
    assert (sk.weights[idx, 0] == 1.0).all() and (sk.joints[idx] == 0).all()
    # ICT's gums and tongue are one piece, joined upper to lower behind the molars: there the
    # jaw's weight is spread; away from that seam each part is wholly on its bone
    f = rig.faces
    gums = np.concatenate([rig.parts[k] for k in ("gums_upper", "gums_lower", "tongue")])
    inside = np.zeros(len(w), dtype=bool)
    inside[gums] = True
    lower = np.zeros(len(w), dtype=bool)
    lower[np.concatenate([rig.parts["gums_lower"], rig.parts["tongue"]])] = True
    tri = f[inside[f].all(axis=1)]
    seam = np.unique(tri[lower[tri].any(axis=1) & ~lower[tri].all(axis=1)])
    assert seam.size > 0  # the premise: the piece is joined
    from scipy.spatial import cKDTree

    far = gums[cKDTree(rig.rest_vertices[seam]).query(rig.rest_vertices[gums])[0]
               > SEAM_REACH * eye_distance(rig.landmarks) * 1.001]
    assert far.size > 0.3 * gums.size
    np.testing.assert_array_equal(w[far], lower[far].astype(float))
    # and spread smoothly: no triangle of the piece steps by more than 0.3 (it stepped by 1,
    # which stretched spikes across the open mouth)
    assert (w[tri].max(axis=1) - w[tri].min(axis=1)).max() <= 0.3 + 1e-9
    rest = rig.rest_vertices
    x = rig.evaluate({"jawOpen": 0.6})
    tongue = rig.parts["tongue"]
    lower = np.concatenate([rig.parts["teeth_lower"], tongue[w[tongue] == 1.0]])
    # one rigid motion: the one that carries the jaw's own weight-1 points (Kabsch on the teeth)
    a, b = rest[lower], x[lower]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    r = (u @ vt).T
    np.testing.assert_allclose((a - ca) @ r.T + cb, b, atol=1e-9)
    assert np.linalg.norm(b - a, axis=1).min() > 1e-4
    np.testing.assert_array_equal(x[rig.parts["teeth_upper"]], rest[rig.parts["teeth_upper"]])


def test_ict_no_field_touches_a_part(ict):
    _, rig, _ = ict
    part = np.zeros(len(rig.rest_vertices), dtype=bool)
    riders = np.zeros_like(part)
    for k, idx in rig.parts.items():
        if k in SOCKETS:  # skin turned inward: the fields fade over them as over skin
            continue
        part[idx] = True
        if k.startswith(("lashes_", "shell_")):
            riders[idx] = True
    for w in rig.wrinkle_regions:
        assert not part[w.indices].any(), w.name
    for m in rig.muscle_fields:
        if m.name in PART_FIELDS:  # a part's own muscle (the tongue's)
            continue
        # only riders, which copy the displacement of the skin they sit on
        assert not (part & ~riders)[m.indices].any(), m.name


def test_ict_an_open_jaw_takes_the_lower_lips_inner_skin(ict):
    """The inner skin of the lower lip (behind the lower_lip landmark, above the mouth
    corners' height) goes with the jaw; the upper lip's stays: no curtain across the mouth."""
    mesh, rig, _ = ict
    sk = rig.skeleton
    jaw = sk.index("jaw")
    w = np.where(sk.joints == jaw, sk.weights, 0.0).sum(axis=1)
    lm = rig.landmarks
    v = rig.rest_vertices
    mid = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    inner = ((np.abs(v[:, 0] - mid[0]) < 0.01) & (v[:, 2] < mid[2] - 0.002) & (v[:, 2] > mid[2] - 0.015)
             & (np.abs(v[:, 1] - mid[1]) < 0.008))
    assert inner.sum() > 10
    # nearer the lower lip over the surface: with the jaw; nearer the upper: with the skull
    from shiwa.rig.skinning import _lip_sides

    side, known, _ = _lip_sides(v, rig.faces, lm, 0.063, 0.0025)
    lower = inner & known & (side > 0.99)
    upper = inner & known & (side < 0.01)
    assert lower.sum() > 3 and upper.sum() > 3
    assert w[lower].min() > 0.9 and w[upper].max() < 0.1


def test_ict_teeth_and_gums_split_as_its_own_jaw_moves_them(ict):
    """ICT's jawOpen blendshape (the artist's) moves every lower tooth by more than 1 cm and
    no upper one; the rig's split agrees exactly, and on at least 90 % of the gums."""
    _, rig, deltas = ict
    moved = np.linalg.norm(deltas["jawOpen"], axis=1) > 1.0
    assert moved[_mesh_index(rig, "teeth_lower")].all()
    assert not moved[_mesh_index(rig, "teeth_upper")].any()
    lower, upper = _mesh_index(rig, "gums_lower"), _mesh_index(rig, "gums_upper")
    agree = (moved[lower].sum() + (~moved[upper]).sum()) / (len(lower) + len(upper))
    assert agree >= 0.9


def test_ict_riders_carry_their_anchors_skin(ict):
    """Every lash and shell vertex has exactly the skin weights of a skin vertex, and the
    muscle displacement of that vertex in every muscle field."""
    _, rig, _ = ict
    sk = rig.skeleton
    riders = np.concatenate([idx for k, idx in rig.parts.items() if k.startswith(("lashes_", "shell_"))])
    skin = np.ones(len(rig.rest_vertices), dtype=bool)
    for k, idx in rig.parts.items():
        if k not in SOCKETS:
            skin[idx] = False
    skin_rows = {(tuple(j), tuple(w)) for j, w in zip(sk.joints[skin], sk.weights[skin])}
    rows = [(tuple(j), tuple(w)) for j, w in zip(sk.joints[riders], sk.weights[riders])]
    assert all(r in skin_rows for r in rows)
    assert len(set(rows)) > 10  # not one row for all: each follows its own stretch of lid
    moved = 0
    for m in rig.muscle_fields:
        if m.name in PART_FIELDS:
            continue
        inside = np.isin(riders, m.indices)
        moved += int(inside.sum())
        others = np.setdiff1d(m.indices, riders)
        assert skin[others].all()  # no other part vertex is in a muscle field
    assert moved > 0


def test_ict_parts_are_coloured_and_the_eyes_shells_left_out_of_pictures(ict):
    from shiwa.rig.albedo import GUM_ALBEDO, HAIR_ALBEDO, SKIN_ALBEDO, TEETH_ALBEDO, TONGUE_ALBEDO, opaque_faces, rig_albedo

    mesh, rig, _ = ict
    a = rig_albedo(rig)
    for name, colour in (("teeth_upper", TEETH_ALBEDO), ("gums_lower", GUM_ALBEDO), ("lashes_right", HAIR_ALBEDO),
                         ("tongue", TONGUE_ALBEDO)):
        np.testing.assert_allclose(a[rig.parts[name]], np.broadcast_to(colour, (len(rig.parts[name]), 3)))
    np.testing.assert_allclose(a[rig.parts["shell_left"]], np.broadcast_to(SKIN_ALBEDO, (len(rig.parts["shell_left"]), 3)))
    drawn = opaque_faces(rig)
    shells = np.zeros(len(rig.rest_vertices), dtype=bool)
    for k, idx in rig.parts.items():
        if k.startswith("shell_"):
            shells[idx] = True
    hidden = shells[rig.faces].all(axis=1)
    sel = np.isin(mesh.face_material, [mesh.materials.index(n) for n in ("M_LacrimalFluid", "M_EyeBlend", "M_EyeOcclusion")])
    assert hidden.sum() == sel.sum()  # exactly the shells' own faces
    assert len(drawn) == len(rig.faces) - hidden.sum()
    assert not shells[drawn].all(axis=1).any()


def test_a_rig_without_shells_draws_every_face(labelled_head):
    from shiwa.rig.albedo import opaque_faces

    _, _, rig, _ = labelled_head
    np.testing.assert_array_equal(opaque_faces(rig), rig.faces)


def test_wrinkle_regions_keep_to_the_skin(labelled_head, ict):
    from shiwa.rig.parts import FileParts, skin_regions

    for rig in (labelled_head[2], ict[1]):
        parts = np.concatenate(list(rig.parts.values()))
        for w in rig.wrinkle_regions:
            assert not np.isin(w.indices, parts).any(), w.name
    # a region a part reaches loses just those vertices; the others keep their displacement
    rig = labelled_head[2]
    w = max(rig.wrinkle_regions, key=lambda r: len(r.indices))
    taken = w.indices[::3]
    file = FileParts({"lashes_left": taken}, np.full(len(rig.rest_vertices), -1), {})
    (out,) = skin_regions(file, [w])
    kept = ~np.isin(w.indices, taken)
    np.testing.assert_array_equal(out.indices, w.indices[kept])
    np.testing.assert_allclose(out.displacement(0.7), w.displacement(0.7)[kept], atol=1e-15)
    assert skin_regions(FileParts({"brows": w.indices}, file.anchors, {}), [w]) == ()


def test_refinement_splits_skin_only(labelled_head):
    h, mesh, coarse, _ = labelled_head
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    rig = build_rig(mesh, lm, quality="medium")
    assert rig.parent_map is not None and len(rig.rest_vertices) > len(mesh.vertices)
    n = len(mesh.vertices)
    np.testing.assert_allclose(rig.to_mesh_frame(rig.rest_vertices)[:n], mesh.vertices, atol=1e-12)  # originals first
    part = np.zeros(n, dtype=bool)
    for side in ("left", "right"):
        after = _mesh_index(rig, f"eyeball_{side}")
        np.testing.assert_array_equal(after, _mesh_index(coarse, f"eyeball_{side}"))  # not split
        part[after] = True
    part[_mesh_index(rig, "lashes_left")] = True
    new = np.arange(n, len(rig.rest_vertices))
    assert not part[rig.parent_map.triangles[new]].any()  # every new vertex lies in skin
    # the parts' faces are the file's, unchanged
    f_mesh = rig.order[rig.faces]
    own = f_mesh[(f_mesh < n).all(axis=1) & part[np.minimum(f_mesh, n - 1)].all(axis=1)]
    ref = mesh.faces[part[mesh.faces].all(axis=1)]
    assert {tuple(sorted(t)) for t in own.tolist()} == {tuple(sorted(t)) for t in ref.tolist()}
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookDownLeft": 1.0})
    some = ball[:: max(1, len(ball) // 200)]
    assert _rigid(rig.rest_vertices[some], x[some], 1e-9)


def test_an_unlabelled_head_finds_its_eyeballs_by_shape(labelled_head):
    h, mesh, _, _ = labelled_head
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    labels = component_labels(mesh.vertices, mesh.faces, lm)
    eyeball = LABELS.index("eyeball")
    balls = np.concatenate([h.parts["eyeball_left"], h.parts["eyeball_right"]])
    on_ball = np.isin(mesh.faces, balls).all(axis=1)
    assert (labels[on_ball] == eyeball).all()
    assert (labels[~on_ball] == -1).all()  # the lash strip, teeth and tongue: not spheres, skin
    rig = build_rig(Mesh(mesh.vertices, mesh.faces), lm, quality="low", refine=False)
    for side in ("left", "right"):
        np.testing.assert_array_equal(_mesh_index(rig, f"eyeball_{side}"), np.sort(h.parts[f"eyeball_{side}"]))
    assert "teeth_upper" not in rig.parts


def test_a_landmarks_file_parts_map_is_used(labelled_head, tmp_path):
    import json

    h, mesh, _, lash = labelled_head
    doc = {"landmarks": {k: {"point": np.asarray(p).tolist()} for k, p in h.landmarks.items()},
           "parts": {"Eyelashes": "skin", "tongue": np.asarray(h.parts["tongue"]).tolist()}}
    path = tmp_path / "landmarks.json"
    path.write_text(json.dumps(doc))
    rig = build_rig(mesh, path, quality="low", refine=False)
    assert "lashes_left" not in rig.parts  # the map keeps the strip skin
    np.testing.assert_array_equal(_mesh_index(rig, "tongue"), np.sort(h.parts["tongue"]))
    doc["parts"] = {"Eyelashes": "hair"}
    path.write_text(json.dumps(doc))
    with pytest.raises(LandmarkError, match="got 'hair'"):
        build_rig(mesh, path, quality="low", refine=False)


def test_the_builtin_head_has_teeth_and_a_tongue_that_follow_the_jaw():
    from shiwa.rig.build import default_rig

    rig = default_rig("low")
    for name in ("teeth_upper", "teeth_lower", "tongue"):
        assert len(rig.parts[name]) > 50, name
    rest = rig.rest_vertices
    x = rig.evaluate({"jawOpen": 1.0})
    lower = np.concatenate([rig.parts["teeth_lower"], rig.parts["tongue"]])
    assert _rigid(rest[lower[::4]], x[lower[::4]], 1e-9)
    assert np.linalg.norm(x[lower] - rest[lower], axis=1).min() > 1e-3
    np.testing.assert_array_equal(x[rig.parts["teeth_upper"]], rest[rig.parts["teeth_upper"]])
    part = np.zeros(len(rest), dtype=bool)
    for name in ("teeth_upper", "teeth_lower", "tongue", "eyeball_left", "eyeball_right"):
        part[rig.parts[name]] = True
    for m in rig.muscle_fields:
        if m.name == "tongue_out":  # the tongue's own muscle moves the tongue only
            assert set(rig.parts["tongue"]) >= set(m.indices.tolist()), m.name
            continue
        if m.name in PART_FIELDS:  # the jaw slid: the mandible's parts with it, nothing on the skull
            fixed = np.zeros(len(rest), dtype=bool)
            for name in ("teeth_upper", "eyeball_left", "eyeball_right"):
                fixed[rig.parts[name]] = True
            assert not fixed[m.indices].any(), m.name
            assert set(m.indices.tolist()) >= set(rig.parts["teeth_lower"].tolist()), m.name
            continue
        assert not part[m.indices].any(), m.name
    for w in rig.wrinkle_regions:
        assert not part[w.indices].any(), w.name
    # inside the mouth: between the mouth corners, behind the lips, above the chin
    lm = rig.landmarks
    for name in ("teeth_upper", "teeth_lower", "tongue"):
        p = rest[rig.parts[name]]
        assert np.abs(p[:, 0]).max() < abs(lm["mouth_left"][0]) + 0.01
        assert p[:, 2].max() < lm["lower_lip"][2] and p[:, 1].min() > lm["chin"][1]


def test_ict_eyes_show_their_iris_through_a_clear_cornea(ict):
    # the sclera ball arches over the iris ball as the cornea: drawn opaque, the eye was white
    from shiwa.render.cli import drawn_surface

    mesh, rig, _ = ict
    assert [m.name for m in rig.surface.materials] == list(mesh.materials)  # the exports keep the file's
    for surface in (drawn_surface(rig),):
        names = [m.name for m in surface.materials]
        for side in ("Left", "Right"):
            cornea = names.index(f"M_Sclera{side} cornea")
            assert surface.materials[cornea].blended and surface.materials[cornea].role == "cornea"
            n_cornea = (surface.face_material == cornea).sum()
            n_ball = n_cornea + (surface.face_material == names.index(f"M_Sclera{side}")).sum()
            assert 0.05 < n_cornea / n_ball < 0.5  # the front of the ball (ICT's mesh is denser there)
            assert (surface.face_material == names.index(f"M_Iris{side} pupil")).any()
            assert (surface.face_material == names.index(f"M_Iris{side}")).any()
