"""The 52 ARKit names move the face as ARKit defines them, on the built-in head, on the canonical
face and (where the data is present) on the ICT-FaceKit head."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from canonical import canonical_face
from shiwa import build_rig, default_rig
from shiwa.runtime.controls import ARKIT_BLENDSHAPES, inert_reason

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"
# 0-based inclusive ranges of ICT-FaceKit's SOURCE.txt: eyeballs, teeth, gums with the tongue
ICT_PARTS = {"eyeball_left": (21451, 23020), "eyeball_right": (23021, 24590), "teeth": (17039, 21450),
             "teeth_gums": (14062, 17038)}


@pytest.fixture(scope="module")
def builtin():
    pytest.importorskip("shiwa.head.builtin", reason="the built-in head module is not there")
    from shiwa.head.builtin import builtin_head

    return builtin_head("low"), default_rig("low")


@pytest.fixture(scope="module")
def canonical():
    v, f, lm = canonical_face()
    return build_rig((v, f), lm, quality="low")


@pytest.fixture(scope="module")
def ict():
    if not (ICT / "generic_neutral_mesh.obj").is_file():
        pytest.skip(f"the ICT-FaceKit head is not at {ICT}")
    parts = {k: np.arange(lo, hi + 1) for k, (lo, hi) in ICT_PARTS.items()}
    return build_rig(ICT / "generic_neutral_mesh.obj", ICT / "landmarks.json", parts=parts, quality="low")


def _moved(rig, name) -> float:
    return float(np.abs(rig.evaluate({name: 1.0}) - rig.rest_vertices).max())


def _check_all_move(rig):
    fields = [m.name for m in rig.muscle_fields]
    for name in ARKIT_BLENDSHAPES:
        reason = inert_reason(name, fields)
        if name == "tongueOut" and "tongue" not in rig.parts:
            assert reason and "tongue" in reason  # says why it moves nothing
            assert _moved(rig, name) == 0.0
            continue
        assert reason is None, name
        assert _moved(rig, name) > 5e-4, name  # more than half a millimetre somewhere


def test_every_arkit_name_moves_the_builtin_head(builtin):
    _check_all_move(builtin[1])


def test_every_arkit_name_moves_the_canonical_face(canonical):
    _check_all_move(canonical)


def _nearest(rig, point, k=5):
    d = np.linalg.norm(rig.rest_vertices - point, axis=1)
    return np.argsort(d)[:k]


@pytest.mark.parametrize("which", ["builtin", "canonical"])
def test_jaw_and_mouth_move_the_way_arkit_says(which, builtin, canonical):
    rig = builtin[1] if which == "builtin" else canonical
    lm = rig.landmarks
    chin = _nearest(rig, lm["chin"])
    d_left = (rig.evaluate({"jawLeft": 1.0}) - rig.rest_vertices)[chin].mean(axis=0)
    assert d_left[0] > 0.004 and abs(d_left[1]) < 0.3 * d_left[0]  # toward the subject's left
    d_right = (rig.evaluate({"jawRight": 1.0}) - rig.rest_vertices)[chin].mean(axis=0)
    assert d_right[0] < -0.004
    d_fwd = (rig.evaluate({"jawForward": 1.0}) - rig.rest_vertices)[chin].mean(axis=0)
    assert d_fwd[2] > 0.005 and abs(d_fwd[0]) < 1e-6
    shift = rig.evaluate({"mouthLeft": 1.0}) - rig.rest_vertices
    for corner in ("mouth_left", "mouth_right"):
        assert shift[_nearest(rig, lm[corner])].mean(axis=0)[0] > 0.002, corner


def test_mouth_close_brings_the_lips_together_over_an_open_jaw(builtin):
    rig = builtin[1]
    lm = rig.landmarks
    upper, lower = _nearest(rig, lm["upper_lip"]), _nearest(rig, lm["lower_lip"])

    def gap(x):
        return float(x[upper, 1].mean() - x[lower, 1].mean())

    open_ = gap(rig.evaluate({"jawOpen": 1.0}))
    closed = gap(rig.evaluate({"jawOpen": 1.0, "mouthClose": 1.0}))
    rest = gap(rig.rest_vertices)
    assert open_ > rest + 0.01  # the jaw opened the lips by more than a centimetre
    assert abs(closed - rest) < 0.25 * (open_ - rest)  # and mouthClose brings them back together


def test_eye_look_up_raises_the_upper_lid_margin(builtin):
    rig = builtin[1]
    for side in ("left", "right"):
        margin = rig.parts[f"lid_margin_upper_{side}"]
        d = rig.evaluate({f"eyeLookUp{side.capitalize()}": 1.0}) - rig.rest_vertices
        assert d[margin, 1].mean() > 0.001, side
        d = rig.evaluate({f"eyeLookDown{side.capitalize()}": 1.0}) - rig.rest_vertices
        assert d[margin, 1].mean() < -0.001, side
        # the skin above the brow stays put
        brow = _nearest(rig, rig.landmarks[f"brow_mid_{side}"] + np.array([0.0, 0.01, 0.0]))
        assert np.abs(d[brow]).max() < 2e-4


def test_funnel_and_pucker_differ(builtin, canonical):
    for rig in (builtin[1], canonical):
        a = (rig.evaluate({"mouthFunnel": 1.0}) - rig.rest_vertices).ravel()
        b = (rig.evaluate({"mouthPucker": 1.0}) - rig.rest_vertices).ravel()
        assert a @ b / (np.linalg.norm(a) * np.linalg.norm(b)) < 0.9
        # the funnel parts the lips, the pucker keeps them closed
        lm = rig.landmarks
        up, lo = _nearest(rig, lm["upper_lip"]), _nearest(rig, lm["lower_lip"])
        fa = a.reshape(-1, 3)
        pb = b.reshape(-1, 3)
        assert fa[up, 1].mean() - fa[lo, 1].mean() > 0.002
        assert pb[up, 1].mean() - pb[lo, 1].mean() < fa[up, 1].mean() - fa[lo, 1].mean()


def _pairs():
    out = []
    for name in ARKIT_BLENDSHAPES:
        if name.endswith("Left"):
            out.append((name, name[: -len("Left")] + "Right"))
    out += [("jawLeft", "jawRight"), ("mouthLeft", "mouthRight")]
    return out


def test_left_and_right_arkit_names_mirror(builtin):
    h, rig = builtin
    inverse = np.empty_like(rig.order)
    inverse[rig.order] = np.arange(len(rig.order))
    mirror = inverse[np.asarray(h.mirror_index)[rig.order]]
    flip = np.array([-1.0, 1.0, 1.0])
    for left, right in _pairs():
        xl = rig.evaluate({left: 1.0})
        xr = rig.evaluate({right: 1.0})
        np.testing.assert_allclose(xl[mirror] * flip, xr, atol=1e-4, err_msg=left)


def _folds(rig, names) -> dict[str, int]:
    """name -> how many faces turn their normal by more than 90 degrees from rest at weight 1."""
    f = rig.faces

    def normals(x):
        return np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])

    rest = normals(rig.rest_vertices)
    ok = np.linalg.norm(rest, axis=1) > 0
    out = {}
    for name in names:
        n = normals(rig.evaluate({name: 1.0}))
        out[name] = int(((np.sum(n * rest, axis=1) < 0) & ok).sum())
    return out


NEW = ("jawForward", "jawLeft", "jawRight", "mouthFunnel", "mouthPucker", "mouthLeft",
       "mouthRight", "mouthRollUpper", "mouthRollLower", "mouthShrugUpper", "mouthShrugLower",
       "mouthDimpleLeft", "mouthLowerDownLeft", "mouthSmileLeft", "cheekPuff", "eyeLookUpLeft",
       "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "tongueOut")


# Not yet clean: on the canonical face (lips joined across the mouth) and the ICT head (the jaw's
# slides and the lip rolls at the lip line, the lower lid at a downward gaze, the tongue put out
# through the teeth) these still turn some triangles over at weight 1 (as measured). Any other
# control folding fails the test; mouthClose over the open jaw folds nothing the open jaw does
# not, on every head.
KNOWN_FOLDS = {
    "builtin": set(),
    "canonical": {"jawLeft", "jawRight", "mouthRollLower"},
    "ict": {"jawForward", "jawLeft", "jawRight", "mouthRollUpper", "mouthRollLower", "eyeLookDownLeft", "tongueOut"},
}


@pytest.mark.parametrize("which", ["builtin", "canonical", "ict"])
def test_new_controls_fold_no_triangle(which, request):
    rig = request.getfixturevalue(which)
    rig = rig[1] if which == "builtin" else rig
    folds = {k: v for k, v in _folds(rig, NEW).items() if v}
    assert set(folds) <= KNOWN_FOLDS[which], folds
    # mouthClose is for an open jaw (alone it pushes the lower lip through the upper one, as
    # ARKit's and ICT's do): with jawOpen it must fold nothing the open jaw does not
    f = rig.faces

    def flipped(x):
        n = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
        return set(np.flatnonzero(np.sum(n * rest_n, axis=1) < 0).tolist())

    x0 = rig.rest_vertices
    rest_n = np.cross(x0[f[:, 1]] - x0[f[:, 0]], x0[f[:, 2]] - x0[f[:, 0]])
    opened = flipped(rig.evaluate({"jawOpen": 1.0}))
    closed = flipped(rig.evaluate({"jawOpen": 1.0, "mouthClose": 1.0}))
    assert closed <= opened, sorted(closed - opened)
