"""The face rig: build_rig on any mesh, default_rig, evaluation, joints, frames, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import ControlError, LandmarkError, MeshError, ShiwaError
from shiwa.rig.build import build_rig, default_rig
from shiwa.mesh import vertex_normals
from test_landmarks import synthetic_face

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CANONICAL = DATA / "meshes" / "mediapipe-canonical-face"
PRESETS = ("happiness", "sadness", "surprise", "anger", "fear", "disgust")


@pytest.fixture(scope="module")
def synth():
    v, f, names, mirror = synthetic_face()
    rig = build_rig((v, f), {n: v[i] for n, i in names.items()}, refine=False)
    return v, f, names, mirror, rig


@pytest.fixture(scope="module")
def head():
    pytest.importorskip("shiwa.head.builtin", reason="the built-in head module is not there")
    from shiwa.head.builtin import builtin_head

    return builtin_head("low"), default_rig("low")


def _mirror_in_rig_order(rig, mirror_of_mesh):
    inverse = np.empty_like(rig.order)
    inverse[rig.order] = np.arange(len(rig.order))
    return inverse[np.asarray(mirror_of_mesh)[rig.order]]


# -- evaluation ------------------------------------------------------------------------------
def test_zero_controls_give_the_rest_mesh_exactly(synth, head):
    for rig in (synth[-1], head[1]):
        np.testing.assert_array_equal(rig.evaluate({}), rig.rest_vertices)
        np.testing.assert_array_equal(rig.evaluate({"happiness": 0.0, "AU1": 0.0}), rig.rest_vertices)
        x, n = rig.evaluate_with_normals({})
        np.testing.assert_array_equal(x, rig.rest_vertices)
        np.testing.assert_allclose(n, vertex_normals(rig.rest_vertices, rig.faces), atol=1e-7)  # float32


@pytest.mark.parametrize("controls", [{p: 1.0} for p in PRESETS] + [{"AU27": 1.0, "AU43": 1.0, "eyeLookOutLeft": 0.7}])
def test_streaming_evaluation_matches_the_reference(head, controls):
    rig = head[1]
    act = rig.activations(controls)
    for turn in (None, (0.3, -0.1, 0.05)):
        x, n = rig.evaluate_with_normals(controls, head=turn)
        np.testing.assert_allclose(x, rig.runtime.evaluate(act, head=turn), atol=1e-12)
        np.testing.assert_allclose(n, vertex_normals(x, rig.faces), atol=2e-6)  # float32 terms and sums
        np.testing.assert_array_equal(rig.evaluate(controls, head=turn), x)


def test_muscles_sum_in_any_order(head):
    rig = head[1]
    rest = rig.rest_vertices
    a = {"zygomaticus_major_left": 0.7}
    b = {"frontalis_inner_left": 0.4, "corrugator_right": 1.0}
    both = rig.evaluate_actuators({**a, **b}) - rest
    np.testing.assert_allclose(both, (rig.evaluate_actuators(a) - rest) + (rig.evaluate_actuators(b) - rest), atol=1e-15)
    reverse = dict(reversed(list({**a, **b}.items())))
    np.testing.assert_array_equal(rig.evaluate_actuators(reverse), rig.evaluate_actuators({**a, **b}))


@pytest.mark.parametrize("left, right", [("mouthSmileLeft", "mouthSmileRight"), ("browOuterUpLeft", "browOuterUpRight"),
                                         ("eyeBlinkLeft", "eyeBlinkRight"), ("eyeLookOutLeft", "eyeLookOutRight"),
                                         ("cheekSquintLeft", "cheekSquintRight"), ("mouthFrownLeft", "mouthFrownRight")])
def test_mirrored_controls_give_mirrored_results(head, left, right):
    h, rig = head
    mirror = _mirror_in_rig_order(rig, h.mirror_index)
    flip = np.array([-1.0, 1.0, 1.0])
    xl = rig.evaluate({left: 1.0})
    xr = rig.evaluate({right: 1.0})
    assert np.abs(xl - rig.rest_vertices).max() > 1e-3
    # the wrinkle regions' fits are mirror images to within a few hundredths of a millimetre
    np.testing.assert_allclose(xl[mirror] * flip, xr, atol=1e-4)


@pytest.fixture(scope="module")
def head_without_wrinkles(head):
    h = head[0]
    return build_rig((h.vertices, h.faces), h.landmarks, parts=h.parts, eye_radius=h.eye_radius, refine=False,
                     wrinkles=False)


@pytest.mark.parametrize("left, right", [("mouthSmileLeft", "mouthSmileRight"), ("browDownLeft", "browDownRight"),
                                         ("eyeBlinkLeft", "eyeBlinkRight"), ("eyeLookInLeft", "eyeLookInRight"),
                                         ("mouthUpperUpLeft", "mouthUpperUpRight"), ("mouthStretchLeft", "mouthStretchRight")])
def test_mirrored_muscles_and_joints_are_exact_mirrors(head, head_without_wrinkles, left, right):
    rig = head_without_wrinkles
    assert rig.transform.scale == 1.0
    mirror = _mirror_in_rig_order(rig, head[0].mirror_index)
    flip = np.array([-1.0, 1.0, 1.0])
    xl = rig.to_mesh_frame(rig.evaluate({left: 1.0}))
    xr = rig.to_mesh_frame(rig.evaluate({right: 1.0}))
    assert np.abs(xl - xr).max() > 1e-3
    # 10 micrometres: the head's midline landmarks sit within a few micrometres of x = 0
    np.testing.assert_allclose(xl[head[0].mirror_index] * flip, xr, atol=1e-5)


def test_mirrored_muscles_on_the_synthetic_face(synth):
    v, f, names, mirror_mesh, rig = synth
    mirror = _mirror_in_rig_order(rig, mirror_mesh)
    flip = np.array([-1.0, 1.0, 1.0])
    for name in ("zygomaticus_major_left", "frontalis_outer_left", "orbicularis_oculi_left", "risorius_left"):
        xl = rig.evaluate({name: 1.0})
        xr = rig.evaluate({name.replace("_left", "_right"): 1.0})
        np.testing.assert_allclose(xl[mirror] * flip, xr, atol=1e-9, err_msg=name)


def test_frontalis_leaves_the_chin_exactly_still(head):
    rig = head[1]
    lm = rig.landmarks
    x = rig.evaluate_actuators({"frontalis_inner_left": 1.0, "frontalis_inner_right": 1.0,
                                "frontalis_outer_left": 1.0, "frontalis_outer_right": 1.0})
    below = rig.rest_vertices[:, 1] < lm["nose_tip"][1]
    np.testing.assert_array_equal(x[below], rig.rest_vertices[below])
    brow = np.argmin(np.linalg.norm(rig.rest_vertices - lm["brow_inner_left"], axis=1))
    assert 0.005 < x[brow, 1] - rig.rest_vertices[brow, 1] < 0.012


def test_jaw_is_a_rotation_with_smooth_weights(head):
    rig = head[1]
    lm, rest = rig.landmarks, rig.rest_vertices
    x = rig.evaluate({"AU27": 1.0})
    chin = np.argmin(np.linalg.norm(rest - lm["chin"], axis=1))
    assert x[chin, 1] < rest[chin, 1] - 0.015  # the chin drops more than 1.5 cm
    sk = rig.skeleton
    # the upper lip and everything above it do not move (in front of the jaw hinge; behind it
    # the ramus rises above the lip line and does follow)
    front = rest[:, 2] > sk.pivots[sk.index("jaw")][2] + 0.04
    half = 0.5 * (lm["mouth_left"][0] - lm["mouth_right"][0])
    upper_lip = (rest[:, 1] > lm["upper_lip"][1] + 0.003) & (np.abs(rest[:, 0]) < 0.8 * half)
    above = (upper_lip | (rest[:, 1] > lm["nose_tip"][1])) & front
    np.testing.assert_array_equal(x[above], rest[above])
    jaw = sk.index("jaw")
    w = np.where(sk.joints == jaw, sk.weights, 0.0).sum(axis=1)
    full = w == 1.0
    pivot = sk.pivots[jaw]
    np.testing.assert_allclose(np.linalg.norm(x[full] - pivot, axis=1), np.linalg.norm(rest[full] - pivot, axis=1), atol=1e-12)
    assert ((w > 0.05) & (w < 0.95)).sum() > 50  # a band of partial weights: smooth, not a cut


def test_jaw_leaves_the_neck_behind_it_and_the_nape_still(head):
    h, rig = head
    lm, rest = rig.landmarks, rig.rest_vertices
    x = rig.evaluate({"AU27": 1.0})
    pivot = rig.skeleton.pivots[rig.skeleton.index("jaw")]
    d = np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                       - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"]))
    behind = rest[:, 2] < pivot[2] - 0.2 * d  # ears, the neck behind the jaw, the nape
    assert behind.sum() > 100
    np.testing.assert_array_equal(x[behind], rest[behind])
    # the throat stays put from 1.4 d under the chin, or where the neck is cut shorter, from just
    # above its lowest point (where a body would join it)
    from shiwa.rig.skinning import NECK_BORDER

    still = max(lm["chin"][1] - 1.4 * d, rest[:, 1].min() + NECK_BORDER * d)
    throat = rest[:, 1] < still
    assert throat.sum() > 50
    np.testing.assert_array_equal(x[throat], rest[throat])
    # and above that the throat's skin goes back with the chin's underside a little, gradually
    neck = (rest[:, 1] < lm["chin"][1] - 0.5 * d) & (rest[:, 1] > still) & (np.abs(rest[:, 0]) < 0.2 * d) \
        & (rest[:, 2] > pivot[2])
    assert neck.sum() > 5
    assert np.all(x[neck, 2] <= rest[neck, 2] + 1e-12) and np.any(x[neck, 2] < rest[neck, 2] - 0.002)
    # and across the back of the ramus the motion grows gradually (no step between neighbours):
    # under 0.6 mm per mm (a weight step across the ramus gives about 2)
    moved = np.linalg.norm(x - rest, axis=1)
    f = rig.faces
    side = ((np.abs(rest[f, 0]).min(axis=1) > 0.03) & (rest[f, 2].max(axis=1) < pivot[2] + 0.5 * d)
            & (rest[f, 1].min(axis=1) > lm["chin"][1] + 0.3 * d))
    tri = rest[f[side]]
    edge = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    assert side.sum() > 100
    assert (np.ptp(moved[f[side]], axis=1) / edge).max() < 0.6


def test_eyelids_close_on_the_eyeball_and_eyes_turn_rigidly(head):
    h, rig = head
    rest = rig.rest_vertices
    sk = rig.skeleton
    x = rig.evaluate({"eyeBlinkLeft": 1.0})
    lid = sk.index("lid_upper_left")
    w = np.where(sk.joints == lid, sk.weights, 0.0).sum(axis=1)
    full = w > 0.999
    assert full.sum() >= 1
    centre = sk.pivots[lid]
    np.testing.assert_allclose(np.linalg.norm(x[full] - centre, axis=1), np.linalg.norm(rest[full] - centre, axis=1), atol=1e-9)
    assert (x[full, 1] < rest[full, 1] - 0.003).all()  # the margin comes down
    ball = rig.parts["eyeball_left"]
    x = rig.evaluate({"eyeLookUpLeft": 1.0})
    eye = sk.pivots[sk.index("eye_left")]
    np.testing.assert_allclose(np.linalg.norm(x[ball] - eye, axis=1), np.linalg.norm(rest[ball] - eye, axis=1), atol=1e-12)
    front = ball[np.argmax(rest[ball, 2])]
    assert x[front, 1] > rest[front, 1] + 0.002


def test_closed_lid_meets_the_lower_one_out_toward_the_corners(head):
    h, rig = head
    if "lid_margin_upper_left" not in rig.parts or "lid_margin_lower_left" not in rig.parts:
        pytest.skip("the built-in head names no lid margins")
    rest = rig.rest_vertices
    x = rig.evaluate({"eyeBlinkLeft": 1.0})
    centre = rig.skeleton.pivots[rig.skeleton.index("lid_upper_left")]
    lm = rig.landmarks
    mid, half = 0.5 * (lm["eye_inner_left"][0] + lm["eye_outer_left"][0]), 0.5 * abs(lm["eye_outer_left"][0] - lm["eye_inner_left"][0])
    up, low = np.asarray(rig.parts["lid_margin_upper_left"]), np.asarray(rig.parts["lid_margin_lower_left"])

    def elevation(p):
        rel = p - centre
        return np.arctan2(rel[:, 1], rel[:, 2])

    for lo_q, hi_q in ((0.0, 0.3), (0.45, 0.65), (0.65, 0.8)):  # was 0.5-0.6 rad at 0.65-0.8
        for sign in (-1.0, 1.0):
            a, b = mid + sign * lo_q * half, mid + sign * hi_q * half
            sel_u = up[(np.minimum(a, b) <= rest[up, 0]) & (rest[up, 0] <= np.maximum(a, b))]
            sel_l = low[(np.minimum(a, b) <= rest[low, 0]) & (rest[low, 0] <= np.maximum(a, b))]
            if len(sel_u) == 0 or len(sel_l) == 0:
                continue
            gap = np.median(elevation(x[sel_u])) - np.median(elevation(rest[sel_l]))
            assert abs(gap) < 0.25, (lo_q, hi_q, sign, gap)  # within ~3 mm on the eyeball


def test_levator_raises_the_upper_lid_on_the_eyeball(head):
    h, rig = head
    rest = rig.rest_vertices
    sk = rig.skeleton
    lid = sk.index("lid_upper_left")
    w = np.where(sk.joints == lid, sk.weights, 0.0).sum(axis=1)
    full = w > 0.999
    x = rig.evaluate({"eyeWideLeft": 1.0})
    centre = sk.pivots[lid]
    # the margin rises (about 2 mm) and stays on its sphere about the eye centre
    np.testing.assert_allclose(np.linalg.norm(x[full] - centre, axis=1), np.linalg.norm(rest[full] - centre, axis=1), atol=1e-9)
    front = full & (rest[:, 2] > centre[2])
    assert (x[front, 1] > rest[front, 1] + 0.001).all()
    np.testing.assert_array_equal(rig.evaluate({"AU5R": 1.0})[w > 0], rest[w > 0])  # the other eye's lid only


def test_cheek_raiser_lifts_the_lower_lid_on_the_eyeball(head):
    h, rig = head
    rest = rig.rest_vertices
    if "lid_lower_left" not in rig.parts:
        pytest.skip("the built-in head names no lower lid")
    field = {m.name: m for m in rig.muscle_fields}["orbicularis_oculi_left"]
    moved = np.zeros_like(rest)
    moved[field.indices] = field.displacement
    centre = rig.skeleton.pivots[rig.skeleton.index("eye_left")]
    lower = np.asarray(rig.parts["lid_lower_left"])
    lower = lower[np.linalg.norm(moved[lower], axis=1) > 1e-4]
    assert len(lower) >= 5
    assert moved[lower, 1].max() > 0.001  # the lower lid rises over a millimetre
    before = np.linalg.norm(rest[lower] - centre, axis=1)
    after = np.linalg.norm(rest[lower] + moved[lower] - centre, axis=1)
    # turned about the eye: the lid keeps (within the ring's pull at its edge) its distance to
    # the centre, and never sinks into the eyeball
    np.testing.assert_allclose(after, before, atol=5e-4)
    assert after.min() > h.eye_radius
    upper = np.asarray(rig.parts["lid_upper_left"])
    assert np.abs(moved[upper]).max() < 1e-4  # the upper lid stays (the ring acts outside the lids)


def test_shape_and_time_parameters(head):
    rig = head[1]
    base = rig.evaluate({"AU1": 1.0, "AU2": 1.0})
    sharp = rig.evaluate({"AU1": 1.0, "AU2": 1.0}, n_s=3.0)
    half = rig.evaluate({"AU1": 0.5, "AU2": 0.5})
    late = rig.evaluate({"AU1": 0.5, "AU2": 0.5}, n_t={w.name: -0.5 for w in rig.wrinkle_regions})
    assert np.abs(sharp - base).max() > 1e-6
    assert np.abs(late - half).max() > 1e-6
    act = rig.activations({"AU1": 1.0, "AU2": 1.0})
    np.testing.assert_allclose(sharp, rig.runtime.evaluate(act, n_s=3.0), atol=1e-12)
    act = rig.activations({"AU1": 0.5, "AU2": 0.5})
    n_t = {w.name: -0.5 for w in rig.wrinkle_regions}
    np.testing.assert_allclose(late, rig.runtime.evaluate(act, n_t=n_t), atol=1e-12)
    # normals stay exact off the stored fields (another n_s) and on them (another n_t)
    for kwargs in ({"n_s": 3.0}, {"n_t": n_t}, {"n_s": {"forehead_left": 0.5}}):
        x, n = rig.evaluate_with_normals({"AU1": 0.5, "AU2": 0.5, "AU12": 0.3}, **kwargs)
        np.testing.assert_allclose(n, vertex_normals(x, rig.faces), atol=2e-6)


def test_scalar_time_weight_is_eq_8():
    from shiwa.blend import blend
    from shiwa.runtime.stream import _time_weight

    for t in np.linspace(0.0, 1.0, 11):
        for n in (-1.0, -0.5, 0.0, 2.0):
            for k in (1, 2, 3):
                assert _time_weight(float(t), n, k) == pytest.approx(blend(float(t), n, order=k), abs=1e-15)


# -- frames of reference ---------------------------------------------------------------------
def _rotation(angle_y, angle_x):
    c, s = np.cos(angle_y), np.sin(angle_y)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    c, s = np.cos(angle_x), np.sin(angle_x)
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return ry @ rx


def test_a_moved_and_scaled_mesh_gives_the_same_rig(synth):
    v, f, names, _, rig = synth
    rot, shift = _rotation(2.2, 0.4), np.array([30.0, -12.0, 7.0])
    moved = 10.0 * v @ rot.T + shift  # centimetres -> millimetres, turned and shifted
    rig2 = build_rig((moved, f), {n: moved[i] for n, i in names.items()}, refine=False)
    assert rig2.transform.scale == pytest.approx(0.001)
    np.testing.assert_allclose(rig2.rest_vertices, rig.rest_vertices, atol=1e-9)
    for controls in ({"happiness": 1.0}, {"surprise": 1.0}, {"AU43": 1.0}):
        a = rig.to_mesh_frame(rig.evaluate(controls))
        b = rig2.to_mesh_frame(rig2.evaluate(controls))
        np.testing.assert_allclose(b, 10.0 * a @ rot.T + shift, atol=1e-6)


def test_mesh_frame_round_trip_and_order(synth):
    v, f, _, _, rig = synth
    np.testing.assert_allclose(rig.to_mesh_frame(rig.rest_vertices), v, atol=1e-12)
    np.testing.assert_allclose(rig.from_mesh_frame(v), rig.rest_vertices, atol=1e-12)
    assert {tuple(r) for r in rig.mesh_faces.tolist()} == {tuple(r) for r in f.tolist()}
    np.testing.assert_allclose(rig.original_vertices(rig.rest_vertices), v, atol=1e-12)
    with pytest.raises(MeshError, match="vertices of this rig"):
        rig.to_mesh_frame(v[:-1])
    with pytest.raises(MeshError, match="vertices of this rig"):
        rig.from_mesh_frame(v[:, :2])


def test_canonical_face_is_rigged_refined_and_wrinkles():
    if not CANONICAL.is_dir():
        pytest.skip(f"the shared data folder is absent ({CANONICAL})")
    from shiwa.mesh import load_mesh

    rig = build_rig(CANONICAL / "canonical_face_model.obj", CANONICAL / "landmarks.json")
    mesh = load_mesh(CANONICAL / "canonical_face_model.obj")
    assert rig.transform.scale == 0.01
    assert len(rig.rest_vertices) > 5 * len(mesh.vertices)  # refined where wrinkles form
    np.testing.assert_allclose(rig.original_vertices(rig.rest_vertices), mesh.vertices, atol=1e-9)
    names = {w.name for w in rig.wrinkle_regions}
    assert {"forehead_left", "forehead_right", "glabella"} <= names
    x = rig.evaluate({"surprise": 1.0})
    act = rig.activations({"surprise": 1.0})
    no_wrinkles = rig.rest_vertices.copy()
    for m in rig.muscle_fields:
        no_wrinkles[m.indices] += act.get(m.name, 0.0) * m.displacement
    forehead = rig.wrinkle_regions[[w.name for w in rig.wrinkle_regions].index("forehead_left")].indices
    # the homotopy furrows add relief beyond the smooth muscle motion (up to about 1 mm)
    relief = np.abs((x - rig.rest_vertices)[forehead] - (no_wrinkles - rig.rest_vertices)[forehead]).max()
    assert 2e-4 < relief < 3e-3
    assert np.isfinite(x).all()


def test_rig_exposes_its_parts(head):
    h, rig = head
    assert set(rig.controls) >= {"happiness", "AU12", "browInnerUp", "zygomaticus_major_left"}
    for name in ("eyeball_left", "lid_upper_right", "lips_upper"):
        np.testing.assert_allclose(rig.rest_vertices[rig.parts[name]], h.vertices[rig.order[rig.parts[name]]])
        mesh_idx = rig.order[rig.parts[name]]
        assert set(mesh_idx.tolist()) == set(np.asarray(h.parts[name]).tolist())
    assert rig.rest_normals.shape == rig.rest_vertices.shape
    from shiwa.runtime.actuators import MUSCLES

    # every displacement field but the tongue's (the built-in head has no tongue part)
    expected = [n for n in MUSCLES if n != "tongue_out" or "tongue" in rig.parts]
    assert [m.name for m in rig.muscle_fields] == expected and rig.eye_radius == pytest.approx(h.eye_radius)
    for name in ("eye_center_left", "jaw_hinge_right", "nose_tip"):
        assert rig.landmarks[name].shape == (3,)


# -- bad input ---------------------------------------------------------------------------------
def _lm(v, names):
    return {n: v[i] for n, i in names.items()}


def test_bad_meshes_are_rejected(synth):
    v, f, names, _, _ = synth
    lm = _lm(v, names)
    bad = v.copy()
    bad[5, 1] = np.nan
    with pytest.raises(MeshError, match="finite"):
        build_rig((bad, f), lm)
    with pytest.raises(MeshError, match="face indices"):
        build_rig((v, np.vstack([f, [[0, 1, len(v)]]])), lm)
    with pytest.raises(MeshError, match="at least one face"):
        build_rig((v, np.zeros((0, 3), dtype=np.int64)), lm)
    with pytest.raises(MeshError, match="at least 3"):
        build_rig((np.zeros((0, 3)), f[:0]), lm)
    with pytest.raises(MeshError, match="degenerate"):
        build_rig((np.zeros_like(v), f), lm)
    with pytest.raises(MeshError, match="does not exist"):
        build_rig("/nonexistent/face.obj", lm)


def test_bad_landmarks_are_rejected(synth):
    v, f, names, _, _ = synth
    lm = _lm(v, names)
    partial = dict(lm)
    del partial["mouth_left"]
    with pytest.raises(LandmarkError, match="missing required landmarks: mouth_left"):
        build_rig((v, f), partial)
    far = dict(lm)
    far["chin"] = far["chin"] + np.array([0.0, 0.0, 5.0])
    with pytest.raises(LandmarkError, match="far from the mesh surface: chin"):
        build_rig((v, f), far)
    mirrored = {n.replace("left", "tmp").replace("right", "left").replace("tmp", "right"): p for n, p in lm.items()}
    with pytest.raises(LandmarkError, match="wrong way"):
        build_rig((v, f), mirrored)
    with pytest.raises(LandmarkError, match="wrong way.*normals"):
        build_rig((v, f[:, ::-1]), lm)
    with pytest.raises(LandmarkError, match="vertex index"):
        build_rig((v, f), {"landmarks": {n: {"vertex": len(v) + 3} for n in names}})


def test_bad_options_are_rejected(synth):
    v, f, names, _, rig = synth
    with pytest.raises(ShiwaError, match="quality"):
        build_rig((v, f), _lm(v, names), quality="ultra")
    with pytest.raises(MeshError, match="part 'eyeball_left'"):
        build_rig((v, f), _lm(v, names), parts={"eyeball_left": [0, len(v)]}, refine=False)
    with pytest.raises(ControlError, match="closest|did you mean|known"):
        rig.evaluate({"hapiness": 1.0})
    with pytest.raises(ControlError):
        rig.evaluate({"AU12": 1.5})
    with pytest.raises(ShiwaError, match="n_s"):
        rig.evaluate({"AU1": 1.0}, n_s=-1.5)
    with pytest.raises(ShiwaError, match="n_t"):
        rig.evaluate({"AU1": 1.0}, n_t={"no_such_region": 0.0})
    with pytest.raises(ControlError, match="head"):
        rig.evaluate({}, head=(0.1, np.inf, 0.0))
    with pytest.raises(ControlError, match="head"):
        rig.evaluate({}, head=(0.1, 0.2))
    n = len(rig.rest_vertices)
    with pytest.raises(MeshError, match="out as a C-contiguous"):
        rig.evaluate({}, out=np.empty((n, 2)))
    with pytest.raises(MeshError, match="out_normals"):
        rig.evaluate_with_normals({}, out_normals=np.empty((n, 3), dtype=np.float16))
    same = np.empty((n, 3))
    with pytest.raises(MeshError, match="separate"):
        rig.evaluate_with_normals({}, out=same, out_normals=same)
    buf = np.empty((n, 3))
    assert rig.evaluate({"AU12": 0.5}, out=buf) is buf


def test_lip_sides_know_a_vertex_out_of_one_lips_reach():
    """A strip of skin running down from the upper lip past the lower one: a vertex within
    reach of the lower lip but farther than the reach from the upper one is the lower lip's
    (known, side 1), not unknown; one out of both reaches stays unknown."""
    from shiwa.rig.skinning import _lip_sides

    ys = np.arange(0.0, -0.2, -0.002)  # a strip 2 mm wide, 20 cm long, down from the upper lip
    v = np.concatenate([np.stack([np.zeros_like(ys), ys, np.zeros_like(ys)], axis=1),
                        np.stack([np.full_like(ys, 0.002), ys, np.zeros_like(ys)], axis=1)])
    n = len(ys)
    faces = np.concatenate([[[i, i + n, i + 1], [i + 1, i + n, i + 1 + n]] for i in range(n - 1)])
    lm = {"upper_lip": np.array([0.0, 0.0, 0.0]), "lower_lip": np.array([0.0, -0.01, 0.0])}
    d = 0.06
    side, known, trust = _lip_sides(v, faces, lm, d, 0.04 * d)
    y = v[:, 1]
    past_upper = (y < -d - 0.002) & (y > -0.01 - d + 0.002)  # beyond d of the upper lip only
    assert past_upper.sum() >= 4
    assert known[past_upper].all() and (side[past_upper] > 0.99).all()
    assert (~known[y < -0.01 - d - 0.002]).all()
    near_upper = y > -0.003
    assert known[near_upper].all() and (side[near_upper] < 0.01).all()
