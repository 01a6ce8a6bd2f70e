"""Clean geometry (shiwa.rig.quality): the measures on hand-made cases, then the limits on
real heads for every preset and every single control at weight 1.

The built-in head is measured at quality "low" (6,315 vertices) to keep the suite fast; the
canonical face and the ICT-FaceKit head (both from ../shared/data, skipped without it) are
rigged as users rig them (``build_rig``, refined). Each rig is built and measured once per
session (module-level cache): about a minute in all.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import MeshError, ShiwaError
from shiwa.rig.quality import (CREASE_LIMIT, crease_growth, edge_bends, face_folds, interior_edges,
                               measure_deformation, rig_quality, skin_vertices, wrinkle_line_vertices)
from shiwa.runtime.controls import ALL_CONTROLS, PRESETS

from canonical import canonical_face

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"
ICT_SKIN_END = 11248
"""The ICT head's skin (face, head and neck) is its vertices 0-11247 (its SOURCE.txt)."""


# -- hand-made cases -------------------------------------------------------------------------
def _hinge(angle_deg: float):
    """Two triangles on the XY plane sharing the edge (0, 0)-(1, 0); the second is turned
    about that edge by ``angle_deg`` (downward: the surface becomes convex across the edge)."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.5, -1.0, 0.0]])
    f = np.array([[0, 1, 2], [1, 0, 3]])
    a = np.radians(angle_deg)
    bent = v.copy()
    bent[3] = [0.5, -np.cos(a), -np.sin(a)]
    return v, bent, f


def test_sheet_bent_by_40_degrees_at_an_edge_is_one_crease():
    rest, bent, f = _hinge(40.0)
    np.testing.assert_allclose(edge_bends(bent, f), [40.0], atol=1e-9)
    np.testing.assert_allclose(crease_growth(rest, bent, f), [40.0], atol=1e-9)
    q = measure_deformation(rest, bent, f)
    assert q.creases == 1 and q.folds == 0
    assert sorted(q.crease_edges[0]) == [0, 1]
    assert q.max_growth == pytest.approx(40.0)
    # bent the other way (concave): the same growth
    _, up, _ = _hinge(-40.0)
    assert measure_deformation(rest, up, f).creases == 1
    # 20 degrees stays under the limit
    assert measure_deformation(rest, _hinge(20.0)[1], f).creases == 0


def test_a_bend_that_reverses_counts_its_whole_swing_and_flattening_is_no_crease():
    _, rest, f = _hinge(20.0)
    _, reversed_, _ = _hinge(-20.0)
    np.testing.assert_allclose(crease_growth(rest, reversed_, f), [40.0], atol=1e-9)
    flat = _hinge(0.0)[0]
    np.testing.assert_allclose(crease_growth(rest, flat, f), [-20.0], atol=1e-9)
    _, rest40, _ = _hinge(40.0)
    assert measure_deformation(rest40, flat, f).creases == 0


def test_a_folded_triangle_counts_and_a_rigid_rotation_counts_nothing():
    rest, _, f = _hinge(0.0)
    folded = rest.copy()
    folded[3] = [0.5, 0.5, 0.0]  # the second triangle flips over onto the first
    q = measure_deformation(rest, folded, f)
    assert q.folds == 1 and list(q.folded_faces) == [1]
    assert q.max_turn == pytest.approx(180.0)
    ok, turn = face_folds(rest, folded, f)
    assert list(ok) == [False, True]
    # a rigid rotation (and a translation) of a curved piece: no fold, no crease
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9)), -1).reshape(-1, 2)
    pts = np.c_[grid, 0.3 * (grid ** 2).sum(1)]
    from scipy.spatial import Delaunay

    tri = Delaunay(grid).simplices
    from scipy.spatial.transform import Rotation

    # a rotation by 60 degrees: normals turn that far (under 90, so none points against its rest)
    axis = rng.normal(size=3)
    rot = Rotation.from_rotvec(np.radians(60.0) * axis / np.linalg.norm(axis)).as_matrix()
    moved = pts @ rot.T + [0.1, -2.0, 0.5]
    q = measure_deformation(pts, moved, tri)
    assert q.folds == 0 and q.creases == 0
    assert q.max_turn == pytest.approx(60.0, abs=20.0)  # the normals did turn, rigidly
    assert abs(q.max_growth) < 1e-6


def test_wrinkle_lines_and_unmeasured_vertices_are_left_out():
    rest, bent, f = _hinge(50.0)
    lines = np.array([False, False, False, True])
    assert measure_deformation(rest, bent, f, wrinkle_lines=lines).creases == 0
    flipped = rest.copy()
    flipped[3] = [0.5, 0.5, 0.0]
    # a fold counts inside the wrinkle lines too, but not off the skin
    assert measure_deformation(rest, flipped, f, wrinkle_lines=lines).folds == 1
    assert measure_deformation(rest, flipped, f, measured=~lines).folds == 0


def test_interior_edges_skip_borders_and_orient_each_edge_in_its_first_face():
    _, _, f = _hinge(0.0)
    e, fa, fb = interior_edges(f)
    assert e.tolist() == [[0, 1]] and fa.tolist() == [0] and fb.tolist() == [1]


def test_bad_input_raises():
    rest, bent, f = _hinge(40.0)
    with pytest.raises(MeshError):
        measure_deformation(rest, bent[:3], f)
    with pytest.raises(MeshError):
        measure_deformation(rest, bent, f + 10)
    with pytest.raises(MeshError):
        measure_deformation(rest, bent, f, measured=np.ones(3, bool))
    with pytest.raises(MeshError):
        measure_deformation(rest, bent, f, wrinkle_lines=np.ones(4))
    with pytest.raises(ShiwaError):
        measure_deformation(rest, bent, f, crease_limit=-1.0)
    with pytest.raises(MeshError):
        face_folds(rest, np.full_like(bent, np.nan), f)


# -- real heads ---------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def _rig(head: str):
    import shiwa

    if head == "builtin":
        return shiwa.default_rig("low"), None
    if head == "builtin-high":  # the default head (the demo's, the viewer's); built once per run
        return shiwa.default_rig("high"), None
    if head == "canonical":
        v, f, lm = canonical_face()
        return shiwa.build_rig((v, f), lm), None
    if not ICT.is_dir():
        pytest.skip(f"ICT-FaceKit head not found at {ICT}")
    from shiwa.mesh import load_mesh

    mesh = load_mesh(ICT / "generic_neutral_mesh.obj")
    rig = shiwa.build_rig(mesh, ICT / "landmarks.json")
    skin = np.zeros(len(rig.order), dtype=bool)
    skin[:ICT_SKIN_END] = True
    if rig.parent_map is not None:  # a refined vertex is skin when its original triangle is
        n = len(mesh.vertices)
        skin[n:] = skin[rig.parent_map.triangles[n:]].all(axis=1)
    return rig, skin[rig.order]


@lru_cache(maxsize=None)
def _report(head: str):
    rig, skin = _rig(head)
    return rig_quality(rig, skin=skin)


# Controls that still fold or crease the skin at weight 1, per head: (folds, creases) as
# measured. They are expected to fail (strictly: one that passes must leave this list), and
# must not get worse.
KNOWN = {
    "builtin": {
        "AU27": (0, 14), "jaw": (0, 14), "jawOpen": (0, 14),
    },
    "builtin-high": {
       
    },
    "canonical": {
        "AU18": (0, 2), "AU22": (0, 6), "AU26": (0, 2), "AU27": (0, 8), "incisivus": (0, 2),
        "jaw": (0, 8), "jawOpen": (0, 8), "mouthClose": (0, 20), "mouthFunnel": (0, 6),
        "mouthPucker": (0, 2), "orbicularis_oris_close": (0, 20), "orbicularis_oris_funnel": (0, 6),
    },
    "ict": {
        "AU25": (0, 8), "AU26": (0, 24), "AU27": (0, 28), "fear": (0, 10), "jaw": (0, 28),
        "jawForward": (0, 10), "jawLeft": (0, 12), "jawOpen": (0, 28), "jawRight": (0, 12),
        "jaw_forward": (0, 10), "jaw_left": (0, 12), "jaw_right": (0, 12), "mouthClose": (12, 56),
        "orbicularis_oris_close": (12, 56), "surprise": (0, 20),
    },
}

HEADS = ("builtin", "builtin-high", "canonical", "ict")


@pytest.mark.parametrize("head", HEADS)
def test_every_control_is_measured(head):
    rep = _report(head)
    measured = {r.control for r in rep.results}
    rig, _ = _rig(head)
    silent = {c for c in ALL_CONTROLS if not rig.activations({c: 1.0})}
    assert measured == set(ALL_CONTROLS) - silent
    assert set(PRESETS) <= measured


@pytest.mark.parametrize("head", HEADS)
@pytest.mark.parametrize("control", ALL_CONTROLS)
def test_no_fold_and_no_crease_outside_the_wrinkle_lines(head, control, request):
    rep = _report(head)
    if control not in {r.control for r in rep.results}:
        pytest.skip(f"{control} has no effect (nothing to measure)")
    r = rep[control]
    known = KNOWN[head].get(control)
    if known is not None:
        assert r.folds <= known[0] and r.creases <= known[1], (
            f"{head} {control}: {r.folds} folds, {r.creases} creases, worse than the known {known}")
        reason = f"known: {known[0]} folds, {known[1]} creases"
        request.applymarker(pytest.mark.xfail(reason=reason, strict=True))
    rig, _ = _rig(head)
    assert r.folds == 0 and r.creases == 0, (
        f"{head} {control}: {r.folds} folded faces, {r.creases} creases > {CREASE_LIMIT} deg "
        f"(max turn {r.max_turn:.0f}, max growth {r.max_growth:.0f}) at vertices "
        f"{r.vertices(rig.faces)[:12].tolist()}")


def test_the_rig_measure_agrees_with_the_single_measure():
    rig, _ = _rig("builtin")
    rep = _report("builtin")
    for control in ("surprise", "jaw", "AU15"):
        act = rig.activations({control: 1.0})
        one = measure_deformation(rig.rest_vertices, rig.evaluate_actuators(act), rig.faces,
                                  measured=skin_vertices(rig), wrinkle_lines=wrinkle_line_vertices(rig, act))
        r = rep[control]
        np.testing.assert_array_equal(one.folded_faces, r.folded_faces)
        assert one.creases == r.creases
        assert one.max_turn == pytest.approx(r.max_turn) and one.max_growth == pytest.approx(r.max_growth)


def test_skin_leaves_out_eyeballs_and_the_inside_of_the_mouth():
    rig, _ = _rig("builtin")
    skin = skin_vertices(rig)
    assert not skin[rig.parts["eyeball_left"]].any() and not skin[rig.parts["mouth_inner"]].any()
    assert skin[rig.parts["lips_upper"]].all()


def test_jaw_weights_vary_slowly_over_the_skin():
    """The jaw's skin weights are blurred over the surface: under the chin and on the cheeks
    beside the mouth they change by less than 2.2 (3.2) per eye distance along any edge (the
    built-in head's own weights, unblurred, changed by up to 2.9 and 3.8: the chin's underside
    overtook itself as the jaw turned and the cheek cut toward the corner)."""
    rig, _ = _rig("builtin")
    sk, v, f, lm = rig.skeleton, rig.rest_vertices, rig.faces, rig.landmarks
    w = np.where(sk.joints == sk.index("jaw"), sk.weights, 0.0).sum(axis=1)
    d = np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                       - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"]))
    e = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    on_skin = skin_vertices(rig)[e].all(axis=1)
    rate = np.abs(w[e[:, 0]] - w[e[:, 1]]) / np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) * d
    corner_y = 0.5 * (lm["mouth_left"][1] + lm["mouth_right"][1])
    half = 0.5 * abs(lm["mouth_left"][0] - lm["mouth_right"][0])
    under = on_skin & (v[e, 1].max(axis=1) < corner_y - 0.3 * d)
    cheeks = on_skin & (v[e, 1].min(axis=1) > corner_y - 0.3 * d) & (np.abs(v[e, 0]).min(axis=1) > 1.2 * half)
    assert under.sum() > 1000 and cheeks.sum() > 1000
    assert rate[under].max() < 2.2 and rate[cheeks].max() < 3.2
    assert w[e[under]].max() == 1.0  # the mandible keeps its full weight


def test_jaw_weights_are_mirror_symmetric_on_a_mirrored_head():
    pytest.importorskip("shiwa.head.builtin", reason="the built-in head module is not there")
    from shiwa.head.builtin import builtin_head

    rig, _ = _rig("builtin")
    inverse = np.empty_like(rig.order)
    inverse[rig.order] = np.arange(len(rig.order))
    mirror = inverse[np.asarray(builtin_head("low").mirror_index)[rig.order]]
    sk = rig.skeleton
    w = np.where(sk.joints == sk.index("jaw"), sk.weights, 0.0).sum(axis=1)
    np.testing.assert_allclose(w[mirror], w, atol=1e-12)
