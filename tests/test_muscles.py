"""Waters muscles: falloffs with compact support, realistic magnitudes, symmetry, placement."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.errors import MeshError
from shiwa.rig.follow import FOLLOW_FIELDS
from shiwa.rig.lips import LIP_ACTIONS
from shiwa.runtime.actuators import MUSCLES, mirror_name
from shiwa.rig.landmarks import mesh_to_rig
from shiwa.rig.muscles import (
    LinearMuscle,
    SheetMuscle,
    SphincterMuscle,
    linear_displacement,
    muscle_fields,
    place_muscles,
    sheet_displacement,
    sphincter_displacement,
)
from shiwa.mesh import vertex_normals
from test_landmarks import synthetic_face


@pytest.fixture(scope="module")
def face():
    """The synthetic face in the rig frame: vertices (m), normals, landmarks, mirror, fields."""
    v, f, names, mirror = synthetic_face()
    lm = {n: v[i] for n, i in names.items()}
    t = mesh_to_rig(lm)
    v = t.apply(v)
    lm = {n: t.apply(p) for n, p in lm.items()}
    n = vertex_normals(v, f)
    fields = {m.name: m for m in muscle_fields(v, n, lm)}
    return v, f, n, lm, mirror, fields


def _plane(n=81, size=0.1):
    x = np.linspace(-size / 2, size / 2, n)
    gx, gy = np.meshgrid(x, x, indexing="ij")
    v = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    normals = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    return v, normals


def test_linear_muscle_falloffs_and_compact_support():
    v, normals = _plane()
    m = LinearMuscle("m", np.array([0.0, 0.03, 0.0]), np.array([0.0, 0.0, 0.0]), np.radians(30), 0.02, 0.01)
    d = linear_displacement(v, normals, m, movable=np.ones(len(v), bool))
    mag = np.linalg.norm(d, axis=1)
    # largest at the insertion: exactly k, pulling toward the attachment (+Y), in the plane
    at_insertion = np.argmin(np.linalg.norm(v - m.insertion, axis=1))
    assert mag.max() == pytest.approx(0.01, rel=1e-6)
    np.testing.assert_allclose(d[at_insertion], [0.0, 0.01, 0.0], atol=1e-12)
    np.testing.assert_array_equal(d[:, 2], 0.0)
    rel = v - m.attachment
    dist = np.linalg.norm(rel, axis=1)
    cos_a = np.divide(rel @ np.array([0.0, -1.0, 0.0]), dist, out=np.ones_like(dist), where=dist > 0)
    outside = (dist >= 0.03 + 0.02) | (cos_a <= np.cos(np.radians(30)))
    assert outside.sum() > 100
    np.testing.assert_array_equal(mag[outside], 0.0)
    assert mag[np.argmin(dist)] == 0.0  # the attachment itself does not move


def test_linear_muscle_respects_movable_and_lip_weight():
    v, normals = _plane()
    m = LinearMuscle("m", np.array([0.0, 0.03, 0.0]), np.zeros(3), np.radians(30), 0.02, 0.01)
    movable = v[:, 0] > 0
    d = linear_displacement(v, normals, m, movable=movable, lip_weight=np.full(len(v), 0.5))
    np.testing.assert_array_equal(d[~movable], 0.0)
    full = linear_displacement(v, normals, m, movable=np.ones(len(v), bool))
    np.testing.assert_allclose(d[movable], 0.5 * full[movable], atol=1e-15)


def test_sphincter_pulls_toward_its_centre_inside_its_ellipse_only():
    v, normals = _plane()
    m = SphincterMuscle("s", np.zeros(3), (0.03, 0.015), 0.004, push=0.002)
    d = sphincter_displacement(v, normals, m, movable=np.ones(len(v), bool))
    e = np.hypot(v[:, 0] / 0.03, v[:, 1] / 0.015)
    np.testing.assert_array_equal(d[e >= 1.0], 0.0)
    inside = (e < 0.9) & (e > 0.05)
    toward = -(d[inside, :2] * v[inside, :2]).sum(axis=1)
    assert (toward > 0).all()
    assert np.linalg.norm(d[:, :2], axis=1).max() == pytest.approx(0.004, rel=0.01)
    assert d[np.argmin(e), 2] == pytest.approx(0.002)  # the pucker at the centre


def test_frontalis_parts_sum_to_one_smooth_lift_that_decays_to_the_hairline():
    v, normals = _plane(n=121, size=0.16)
    brow = np.array([[0.0, 0.0], [0.014, 0.0], [0.04, 0.001], [0.057, -0.008]])
    top, k = 0.045, 0.0085
    parts = [SheetMuscle(f"frontalis_{p}_{s}", sign, p, brow, top, 0.012, (0.048, 0.082), (0.014, 0.057),
                         0.007, -1.0, 0.3, k)
             for s, sign in (("left", 1.0), ("right", -1.0)) for p in ("inner", "outer")]
    movable = np.ones(len(v), bool)
    each = [sheet_displacement(v, normals, m, movable=movable) for m in parts]
    total = sum(each)
    np.testing.assert_array_equal(total[:, [0, 2]], 0.0)  # straight up the (flat) skin
    lift = total[:, 1]
    brow_y = np.interp(np.abs(v[:, 0]), brow[:, 0], brow[:, 1])
    # on the brow line, inside the lateral reach, the four parts add up to exactly k: no seam
    # between left and right, no dip between inner and outer
    bx = np.linspace(-0.048, 0.048, 97)
    line = np.column_stack([bx, np.interp(np.abs(bx), brow[:, 0], brow[:, 1]), np.zeros_like(bx)])
    up = np.tile([0.0, 0.0, 1.0], (len(bx), 1))
    on_brow = sum(sheet_displacement(line, up, m, movable=np.ones(len(bx), bool)) for m in parts)
    np.testing.assert_allclose(on_brow[:, 1], k, rtol=1e-12)
    inside = np.abs(v[:, 0]) <= 0.048
    near = (np.abs(v[:, 1] - brow_y) < 0.0014) & inside
    above_brow = v[:, 1] >= brow_y
    assert near.sum() > 20
    assert lift[near & above_brow].min() > 0.99 * k
    # up each column the lift falls monotonically to zero at the hairline: no rim, no bump
    xs = np.unique(v[:, 0])
    for x in xs[np.abs(xs) < 0.07]:
        col = (v[:, 0] == x) & above_brow
        order = np.argsort(v[col, 1])
        assert np.all(np.diff(lift[col][order]) <= 1e-12), x
    np.testing.assert_array_equal(lift[v[:, 1] >= top], 0.0)
    # each part alone lifts only its own share, and one side's parts stay off the other side
    for m, d in zip(parts, each):
        assert d[:, 1].max() <= k + 1e-12
        assert np.all(d[m.sign * v[:, 0] < -m.midline, 1] == 0.0), m.name


def test_every_muscle_is_placed():
    _, _, _, lm, _, fields = _face_fields()
    waters = tuple(n for n in MUSCLES if n not in LIP_ACTIONS and n not in FOLLOW_FIELDS)
    assert tuple(m.name for m in place_muscles(lm)) == waters
    # the lips' own actions come with the muscles; the skeleton-following fields come later
    assert tuple(fields) == tuple(n for n in MUSCLES if n not in FOLLOW_FIELDS)
    for name, m in fields.items():
        assert len(m.indices) > 0, name
        assert np.all(np.diff(m.indices) > 0)
        assert np.isfinite(m.displacement).all()


def _face_fields():
    v, f, names, mirror = synthetic_face()
    lm = {n: v[i] for n, i in names.items()}
    t = mesh_to_rig(lm)
    v = t.apply(v)
    lm = {n: t.apply(p) for n, p in lm.items()}
    n = vertex_normals(v, f)
    return v, f, n, lm, mirror, {m.name: m for m in muscle_fields(v, n, lm)}


def _dense(field, n):
    out = np.zeros((n, 3))
    out[field.indices] = field.displacement
    return out


def _near(v, p):
    return int(np.argmin(np.linalg.norm(v - p, axis=1)))


def test_magnitudes_are_those_of_real_faces(face):
    v, _, _, lm, _, fields = face
    n = len(v)
    brow = _dense(fields["frontalis_inner_left"], n)[_near(v, lm["brow_inner_left"])]
    assert 0.006 < brow[1] < 0.011  # the inner brow rises 6-11 mm
    corner = _dense(fields["zygomaticus_major_left"], n)[_near(v, lm["mouth_left"])]
    assert 0.008 < np.linalg.norm(corner) < 0.012  # the smile corner moves about 1 cm
    assert corner[0] > 0.002 and corner[1] > 0.004  # up and out (the subject's left is +X)
    for name, m in fields.items():
        # the lip actions reach further: ICT-FaceKit's own lip shapes move the skin up to 19 mm
        # (mouthLeft), its cheekPuff 14 mm
        limit = 0.02 if name in LIP_ACTIONS else 0.0125
        assert np.linalg.norm(m.displacement, axis=1).max() < limit, name


def test_each_muscle_moves_only_its_region(face):
    v, _, _, lm, _, fields = face
    height = lm["forehead_top"][1] - lm["chin"][1]
    chin_zone = v[:, 1] < lm["lower_lip"][1] - 0.01
    mouth_zone = v[:, 1] < lm["nose_tip"][1]
    for name in ("frontalis_inner_left", "frontalis_outer_right", "corrugator_left", "procerus"):
        moved = np.zeros(len(v), bool)
        moved[fields[name].indices] = True
        assert not (moved & mouth_zone).any(), f"{name} moves the lower face"
    for name in ("mentalis", "depressor_anguli_oris_left", "orbicularis_oris", "risorius_right"):
        moved = np.zeros(len(v), bool)
        moved[fields[name].indices] = True
        assert not (moved & (v[:, 1] > lm["eye_inner_left"][1])).any(), f"{name} moves the upper face"
    # and every support is local: within a third of the face height of its muscle's centre
    for m in fields.values():
        if m.name == "cheek_puff":  # both cheeks at once: checked below against the head's width
            continue
        extent = np.ptp(v[m.indices], axis=0)
        # the orbicularis oculi's orbital part spans the brow and the cheek down to the cheekbone
        bound = 0.75 if m.name.startswith("orbicularis_oculi_") else 0.6
        assert extent.max() < bound * height, m.name
    assert chin_zone.sum() > 50
    puff = v[fields["cheek_puff"].indices]
    assert np.ptp(puff[:, 1]) < 0.6 * height and puff[:, 1].min() > lm["chin"][1] - 0.01


def test_left_and_right_muscles_mirror(face):
    v, _, _, _, mirror, fields = face
    n = len(v)
    flip = np.array([-1.0, 1.0, 1.0])
    for name in fields:
        a = _dense(fields[name], n)
        b = _dense(fields[mirror_name(name)], n)
        np.testing.assert_allclose(a[mirror] * flip, b, atol=1e-9, err_msg=name)


def test_muscle_fields_rejects_mismatched_arrays(face):
    v, _, n, lm, _, _ = face
    with pytest.raises(MeshError, match="vertices and normals"):
        muscle_fields(v, n[:-1], lm)
