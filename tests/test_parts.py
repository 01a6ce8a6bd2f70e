"""A head's parts from its file (shiwa.rig.parts): found by material / group name and place,
and moving as parts do in the rig: eyes with the gaze, teeth with the jaw, lashes on the lids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import MeshError
from shiwa.mesh import Mesh, read_obj
from shiwa.rig.build import build_rig
from shiwa.rig.parts import PART_KINDS, face_kinds, file_parts, part_kind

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
@pytest.mark.parametrize("name, kind", [
    ("M_ScleraLeft", "eyeball"), ("M_IrisRight", "eyeball"), ("Cornea_L", "eyeball"), ("eye.R", "eyeball"),
    ("M_EyeLashes", "lash"), ("eyelashes_upper", "lash"), ("Eyebrows", "brow"), ("M_Teeth", "teeth"),
    ("lower_tooth_3", "teeth"), ("M_GumsTongue", "gums"), ("Tongue", "gums"), ("M_LacrimalFluid", "shell"),
    ("M_EyeOcclusion", "shell"), ("tearline", "shell"), ("M_EyeBlend", "blend"),
    ("M_Face", None), ("M_BackHead", None), ("EyeSocket_L", None), ("eyelid_skin", None), ("default", None),
])
def test_part_kinds_from_names(name, kind):
    assert part_kind(name) == kind


def test_a_material_names_the_part_over_its_group():
    kinds = [k for k, _ in PART_KINDS]
    out = face_kinds(4, face_material=[0, -1, 1, -1], materials=("M_Teeth", "skin"),
                     face_group=[0, 0, 0, -1], groups=("eyelashes",))
    assert out.tolist() == [kinds.index("teeth"), kinds.index("lash"), -1, -1]
    assert face_kinds(3).tolist() == [-1, -1, -1]


def test_bad_labels_are_rejected():
    with pytest.raises(MeshError, match=r"expected \(3,\) face labels, got shape \(2,\)"):
        face_kinds(3, face_material=[0, 0], materials=("M_Teeth",))
    v = np.eye(3)
    with pytest.raises(MeshError, match=r"expected \(1,\) face kinds, got shape \(2,\)"):
        file_parts(v, np.array([[0, 1, 2]]), np.array([0, 0]), {})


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
    np.testing.assert_array_equal(_mesh_index(rig, "lashes_upper_left"), lash)
    assert "lashes_upper_right" not in rig.parts and "lashes_lower_left" not in rig.parts


def test_lashes_ride_on_the_closing_lid(labelled_head):
    _, _, rig, mesh_lash = labelled_head
    sk = rig.skeleton
    lash = rig.parts["lashes_upper_left"]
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


def test_eyes_from_the_file_turn_rigidly_and_nothing_else_does(labelled_head):
    _, _, rig, _ = labelled_head
    rest = rig.rest_vertices
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookUpLeft": 1.0})
    assert _rigid(rest[ball], x[ball], 1e-9)
    moved = np.linalg.norm(x - rest, axis=1) > 1e-9
    assert moved[ball].sum() > 0.5 * len(ball)
    others = np.ones(len(rest), dtype=bool)
    others[ball] = False
    assert not moved[others].any()
    # a blink or a brow raise does not move the eyeball
    for controls in ({"eyeBlinkLeft": 1.0}, {"browInnerUp": 1.0}, {"cheekSquintLeft": 1.0}):
        y = rig.evaluate(controls)
        np.testing.assert_array_equal(y[ball], rest[ball])


def test_without_parts_from_file_the_mesh_is_all_skin(labelled_head):
    h, mesh, _, _ = labelled_head
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    plain = build_rig(mesh, lm, quality="low", refine=False, parts_from_file=False)
    assert dict(plain.parts) == {}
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


def test_ict_parts_are_its_materials(ict):
    mesh, rig, _ = ict
    np.testing.assert_array_equal(_mesh_index(rig, "eyeball_left"), _material_vertices(mesh, "M_ScleraLeft", "M_IrisLeft"))
    np.testing.assert_array_equal(_mesh_index(rig, "eyeball_right"), _material_vertices(mesh, "M_ScleraRight", "M_IrisRight"))
    teeth = np.concatenate([_mesh_index(rig, "teeth_upper"), _mesh_index(rig, "teeth_lower")])
    np.testing.assert_array_equal(np.sort(teeth), _material_vertices(mesh, "M_Teeth"))
    lashes = np.concatenate([_mesh_index(rig, f"lashes_{r}_{s}") for r in ("upper", "lower") for s in ("left", "right")])
    np.testing.assert_array_equal(np.sort(lashes), _material_vertices(mesh, "M_EyeLashes"))
    # the subject's left eye is at +X (mesh frame as rig frame here: both +X left)
    assert (mesh.vertices[_mesh_index(rig, "eyeball_left"), 0] > 0).all()
    assert (mesh.vertices[_mesh_index(rig, "lashes_upper_left"), 1].mean()
            > mesh.vertices[_mesh_index(rig, "lashes_lower_left"), 1].mean())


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


def test_ict_teeth_follow_the_jaw_and_no_muscle(ict):
    _, rig, _ = ict
    rest = rig.rest_vertices
    x = rig.evaluate({"jawOpen": 1.0})
    lower, upper = rig.parts["teeth_lower"], rig.parts["teeth_upper"]
    np.testing.assert_array_equal(x[upper], rest[upper])
    assert (np.linalg.norm(x[lower] - rest[lower], axis=1) > 0.005).all()
    some = lower[:: max(1, len(lower) // 300)]
    assert _rigid(rest[some], x[some], 1e-9)  # the whole lower row as one rigid piece
    # the mouth's muscles move neither row (some of these controls open the jaw a little:
    # then the lower row turns with it, as one piece)
    for controls in ({"mouthSmileLeft": 1.0, "mouthSmileRight": 1.0}, {"mouthFunnel": 1.0}, {"cheekPuff": 1.0}):
        y = rig.evaluate(controls)
        np.testing.assert_array_equal(y[upper], rest[upper])
        np.testing.assert_array_equal(y[rig.parts["gums_upper"]], rest[rig.parts["gums_upper"]])
        assert _rigid(rest[some], y[some], 1e-9)


def test_ict_eyes_turn_and_lashes_blink(ict):
    _, rig, deltas = ict
    rest = rig.rest_vertices
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookOutLeft": 1.0})
    some = ball[:: max(1, len(ball) // 300)]
    assert _rigid(rest[some], x[some], 1e-9)
    assert np.linalg.norm(x[ball] - rest[ball], axis=1).max() > 0.002
    y = rig.evaluate({"eyeBlinkLeft": 1.0})
    np.testing.assert_array_equal(y[ball], rest[ball])
    lashes = rig.parts["lashes_upper_left"]
    drop = np.linalg.norm(y[lashes] - rest[lashes], axis=1)
    # ICT's own blink moves its upper lashes by up to 1.8 cm (a lash tip swings far): the
    # rig's follow the lid to at least half of that
    ict_drop = np.linalg.norm(deltas["eyeBlink_L"], axis=1)[_mesh_index(rig, "lashes_upper_left")]
    assert drop.max() >= 0.5 * ict_drop.max() * 0.01
    assert not np.any(np.linalg.norm(y[rig.parts["lashes_upper_right"]] - rest[rig.parts["lashes_upper_right"]], axis=1) > 1e-9)


def test_ict_riders_carry_their_anchors_skin(ict):
    """Every lash and shell vertex has exactly the skin weights of a skin vertex, and the
    muscle displacement of that vertex in every muscle field."""
    _, rig, _ = ict
    sk = rig.skeleton
    riders = np.concatenate([idx for k, idx in rig.parts.items() if k.startswith(("lashes_", "eye_shell_"))])
    skin = np.ones(len(rig.rest_vertices), dtype=bool)
    for idx in rig.parts.values():
        skin[idx] = False
    skin_rows = {(tuple(j), tuple(w)) for j, w in zip(sk.joints[skin], sk.weights[skin])}
    rows = [(tuple(j), tuple(w)) for j, w in zip(sk.joints[riders], sk.weights[riders])]
    assert all(r in skin_rows for r in rows)
    assert len(set(rows)) > 10  # not one row for all: each follows its own stretch of lid
    moved = 0
    for m in rig.muscle_fields:
        inside = np.isin(riders, m.indices)
        moved += int(inside.sum())
        others = np.setdiff1d(m.indices, riders)
        assert skin[others].all()  # no other part vertex is in a muscle field
    assert moved > 0


def test_ict_parts_are_coloured_and_the_eyes_shells_left_out_of_pictures(ict):
    from shiwa.rig.albedo import GUM_ALBEDO, HAIR_ALBEDO, SKIN_ALBEDO, TEETH_ALBEDO, opaque_faces, rig_albedo

    mesh, rig, _ = ict
    a = rig_albedo(rig)
    for name, colour in (("teeth_upper", TEETH_ALBEDO), ("gums_lower", GUM_ALBEDO), ("lashes_upper_right", HAIR_ALBEDO)):
        np.testing.assert_allclose(a[rig.parts[name]], np.broadcast_to(colour, (len(rig.parts[name]), 3)))
    np.testing.assert_allclose(a[rig.parts["eye_shell_left"]], np.broadcast_to(SKIN_ALBEDO, (len(rig.parts["eye_shell_left"]), 3)))
    drawn = opaque_faces(rig)
    shells = np.zeros(len(rig.rest_vertices), dtype=bool)
    for k, idx in rig.parts.items():
        if k.startswith(("eye_shell_", "eye_blend_")):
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
    file = FileParts({"lashes_upper_left": taken}, np.full(len(rig.rest_vertices), -1))
    (out,) = skin_regions(file, [w])
    kept = ~np.isin(w.indices, taken)
    np.testing.assert_array_equal(out.indices, w.indices[kept])
    np.testing.assert_allclose(out.displacement(0.7), w.displacement(0.7)[kept], atol=1e-15)
    assert skin_regions(FileParts({"brows": w.indices}, file.anchors), [w]) == ()


def test_parts_follow_the_refinement(labelled_head):
    h, mesh, coarse, _ = labelled_head
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in h.landmarks.items()}
    rig = build_rig(mesh, lm, quality="medium")
    assert rig.parent_map is not None and len(rig.rest_vertices) > len(mesh.vertices)
    n = len(mesh.vertices)
    for side in ("left", "right"):
        before = _mesh_index(coarse, f"eyeball_{side}")
        after = _mesh_index(rig, f"eyeball_{side}")
        np.testing.assert_array_equal(after[after < n], before)  # the original ones, all of them
        new = after[after >= n]
        assert new.size > 0  # the refinement split eyeball faces, and their new vertices are eyeball
        # each lies in an original face of the eyeball
        assert np.isin(rig.parent_map.triangles[new], before).all()
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookDownLeft": 1.0})
    some = ball[:: max(1, len(ball) // 200)]
    assert _rigid(rig.rest_vertices[some], x[some], 1e-9)
