"""Fields relaxed where a mesh folds or creases under them (shiwa.rig.relax): on hand-made
sheets first, then on a real rig's fields."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.rig.quality import measure_deformation
from shiwa.rig.relax import Relaxed, relax_fields
from shiwa.runtime.fields import MuscleField, WrinkleField


def _sheet(n: int = 21, size: float = 1.0):
    """A flat n x n grid on the XY plane, two triangles per cell, counter-clockwise from +Z."""
    t = np.linspace(-size / 2, size / 2, n)
    xx, yy = np.meshgrid(t, t)
    v = np.c_[xx.ravel(), yy.ravel(), np.zeros(n * n)]
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    f = np.concatenate([np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]])
    return v, f


def _field(name, disp):
    idx = np.flatnonzero(np.linalg.norm(disp, axis=1) > 0)
    return MuscleField(name, idx, disp[idx])


def _ridge(v, height=0.15, width=0.15):
    """Lifts the sheet along a band about x = 0: a ridge whose crest and feet bend the grid's
    edges (spacing 0.05) by far more than 30 degrees."""
    d = np.zeros_like(v)
    d[:, 2] = height * np.clip(1.0 - np.abs(v[:, 0]) / width, 0.0, 1.0) * (np.abs(v[:, 1]) < 0.3)
    return d


def _faults(v, f, field):
    d = np.zeros_like(v)
    d[field.indices] = field.displacement
    q = measure_deformation(v, v + d, f)
    return q.folds, q.creases


def test_a_field_that_creases_the_sheet_is_relaxed_clean_and_keeps_its_size():
    v, f = _sheet()
    field = _field("ridge", _ridge(v))
    assert _faults(v, f, field)[1] > 0  # the premise: it creases
    everywhere = np.ones(len(v), dtype=bool)
    (out,), (rec,) = relax_fields(v, f, [field], measured=everywhere, movable=everywhere)
    assert isinstance(rec, Relaxed) and rec.name == "ridge"
    assert rec.before == _faults(v, f, field) and rec.after == (0, 0) == _faults(v, f, out)
    assert rec.steps > 0 and 0.0 < rec.change < 1.0
    # smoothed, not flattened: most of the ridge stays (smoothing only near the faults, it
    # spreads the crest and the feet, and loses a little where it stops)
    lift = lambda m: np.zeros(len(v)) if not len(m.indices) else np.bincount(m.indices, m.displacement[:, 2], len(v))
    assert lift(out).sum() == pytest.approx(lift(field).sum(), rel=0.25)
    assert lift(out).max() > 0.5 * lift(field).max()


def test_a_clean_field_is_left_as_it_is_and_the_parts_do_not_move():
    v, f = _sheet()
    gentle = np.zeros_like(v)
    gentle[:, 2] = 0.02 * np.exp(-((v[:, :2] ** 2).sum(axis=1)) / 0.1)
    clean = _field("gentle", gentle)
    sharp = _field("ridge", _ridge(v))
    everywhere = np.ones(len(v), dtype=bool)
    part = np.abs(v[:, 1]) < 0.1  # a strip across the ridge that fields may not move
    out, report = relax_fields(v, f, [clean, sharp], measured=everywhere, movable=~part)
    assert out[0] is clean and [r.name for r in report] == ["ridge"]
    def dense(m):
        d = np.zeros_like(v)
        d[m.indices] = m.displacement
        return d

    np.testing.assert_allclose(dense(out[1])[part], dense(sharp)[part], rtol=0, atol=1e-12)
    assert not np.array_equal(dense(out[1])[~part], dense(sharp)[~part])
    # a step is kept only when it helps, so a field never comes out worse than it went in
    assert sum(report[0].after) <= sum(report[0].before)


def test_creases_inside_the_fields_own_wrinkle_region_do_not_count():
    v, f = _sheet()
    field = _field("ridge", _ridge(v))
    k = np.flatnonzero(np.abs(v[:, 0]) < 0.2)
    ones = np.ones(len(k))
    region = WrinkleField("furrow", {"ridge": 1.0}, k, v=0.5 * ones, rest_offset=0 * ones,
                          target_lo=1e-3 * ones, target_hi=1e-3 * ones, weight=ones,
                          normal=np.tile([0.0, 0.0, 1.0], (len(k), 1)), shift=np.zeros((len(k), 3)))
    everywhere = np.ones(len(v), dtype=bool)
    (out,), report = relax_fields(v, f, [field], measured=everywhere, movable=everywhere, regions=[region])
    assert out is field and report == ()
    # a region some other actuator drives does not excuse it
    other = WrinkleField("furrow", {"other": 1.0}, region.indices, v=region.v, rest_offset=region.rest_offset,
                         target_lo=region.target_lo, target_hi=region.target_hi, weight=region.weight,
                         normal=region.normal, shift=region.shift)
    (out,), report = relax_fields(v, f, [field], measured=everywhere, movable=everywhere, regions=[other])
    assert out is not field and report[0].after == (0, 0)


def test_only_the_named_fields_are_relaxed():
    v, f = _sheet()
    field = _field("ridge", _ridge(v))
    everywhere = np.ones(len(v), dtype=bool)
    (out,), report = relax_fields(v, f, [field], measured=everywhere, movable=everywhere, only=["other"])
    assert out is field and report == ()


def test_the_built_in_heads_lip_fields_come_out_clean():
    """The built-in head's coarse lips creased under the lip rolls and the funnel before its
    fields were relaxed (tests/test_quality.py's list held them); now every one is clean,
    and none changed past a share of its own peak."""
    import shiwa
    from shiwa.rig.quality import rig_quality

    rig = shiwa.default_rig("low")
    names = ("orbicularis_oris_roll_upper", "orbicularis_oris_roll_lower", "orbicularis_oris_funnel", "incisivus",
             "orbicularis_oris_shrug_lower")
    for r in rig_quality(rig, names).results:
        assert (r.folds, r.creases) == (0, 0), r.control


def test_a_joints_weights_are_relaxed_where_its_turn_creases_and_other_joints_keep_theirs():
    """A lid-like joint turning a strip of the sheet about an axis along it: its weight steps
    from 1 to 0 across one row of edges, a crease; relaxed, the weight falls over a few rows
    and the turn creases nothing, while a vertex another joint holds keeps its weights."""
    from shiwa.rig.relax import TURNS, relax_joint_weights
    from shiwa.rig.quality import measure_deformation
    from shiwa.runtime.fields import JointDrive, Skeleton, axis_angle_matrix

    v, f = _sheet()
    n = len(v)
    names = ("head", "jaw", "lid_upper_left")
    w = np.where(v[:, 1] > 0.1, 1.0, 0.0)
    joints = np.zeros((n, 4), dtype=np.int64)
    weights = np.zeros((n, 4))
    joints[:, 1] = np.where(w > 0, 2, 0)
    weights[:, 1] = w
    other = np.flatnonzero(v[:, 1] < -0.35)[:5]  # a few vertices the jaw holds, far from the step
    joints[other, 1], weights[other, 1] = 1, 0.5
    weights[:, 0] = 1.0 - weights[:, 1]
    pivots = np.array([[0.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.1, -0.05]])
    sk = Skeleton(names, (-1, 0, 0), pivots, joints, weights)
    drive = JointDrive("eyelid_left", "lid_upper_left", np.array([1.0, 0.0, 0.0]), 0.8)

    def turned(s, share=1.0):
        lw = np.where(s.joints[:, 1] == 2, s.weights[:, 1], 0.0)
        chord = (v - pivots[2]) @ axis_angle_matrix(drive.axis, share * drive.angle).T + pivots[2] - v
        return v + lw[:, None] * chord

    def faults(s):  # over the turns the weights are measured at (TURNS: the full turn and half)
        ms = [measure_deformation(v, turned(s, t), f) for t in TURNS]
        return sum(m.folds for m in ms), sum(m.creases for m in ms)

    before = measure_deformation(v, turned(sk), f)
    assert before.creases > 0  # the premise
    everywhere = np.ones(n, dtype=bool)
    out, (rec,) = relax_joint_weights(v, f, sk, [drive], measured=everywhere, movable=everywhere,
                                      joints=(("lid_upper_left",),))
    after = measure_deformation(v, turned(out), f)
    assert rec.name == "lid_upper_left" and rec.before == faults(sk)
    assert rec.after == faults(out) and after.creases < before.creases and after.folds == 0
    np.testing.assert_allclose(out.weights.sum(axis=1), 1.0)
    np.testing.assert_array_equal(out.joints[other], joints[other])
    np.testing.assert_array_equal(out.weights[other], weights[other])
    lid = np.where(out.joints[:, 1] == 2, out.weights[:, 1], 0.0)
    assert lid[v[:, 1] > 0.3].min() > 0.9  # the strip still turns, fully away from the step


@pytest.mark.parametrize("kind", ["field", "weights"])
def test_unfolding_turns_no_face_over_and_changes_little(kind):
    """Motion along the sheet that falls fast along itself overtakes the row ahead (faces
    fold, however the fall is smoothed, when it is steep enough): unfolded, no face folds, each
    keeps at least UNFOLD_MARGIN of its area, and vertices outside the reach do not change."""
    from shiwa.rig.relax import UNFOLD_MARGIN, _Surface, _unfold

    v, f = _sheet()
    x = v[:, 0]
    fall = np.clip((0.05 - x) / 0.1, 0.0, 1.0)  # 1 left of x = -0.05, 0 right of x = 0.05
    push = np.array([0.3, 0.0, 0.0])  # along +x: the moving part runs into the still one
    s = _Surface(v, f, np.ones(len(v), dtype=bool))
    reach = np.abs(x) < 0.3
    faces = np.arange(len(f))
    if kind == "field":
        state, chords = fall[:, None] * push, None
        posed = lambda st: v + st  # noqa: E731
    else:
        state, chords = fall, (np.tile(push, (len(v), 1)),)
        posed = lambda st: v + st[:, None] * push  # noqa: E731
    before = measure_deformation(v, posed(state), f)
    assert before.folds > 0  # the premise: a fall of 1 over 0.1 times a push of 0.3 overtakes
    out = _unfold(s, state, chords, faces, reach, None)
    after = measure_deformation(v, posed(out), f)
    assert after.folds == 0
    y = posed(out)
    area = lambda p: np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])[:, 2]  # noqa: E731
    assert (area(y) >= UNFOLD_MARGIN * area(v) * 0.999).all()
    np.testing.assert_array_equal(out[~reach], state[~reach])
    if kind == "weights":
        assert out.min() >= 0.0 and out.max() <= 1.0
    # the motion is kept where it was not overtaking: the far left still moves fully
    assert np.allclose(out[x < -0.35], state[x < -0.35])


def test_a_mix_of_clean_fields_that_creases_is_relaxed_through_one_of_them():
    """Two low ridges, each clean alone (their crests bend 26 degrees), crease the sheet when
    a control drives both (52 degrees): relaxed as a mix, the sum creases less, each field
    alone stays clean, and a field no mix combines is left as it was."""
    v, f = _sheet()

    def ridge(height):  # across the whole sheet (no ends to crease)
        d = np.zeros_like(v)
        d[:, 2] = height * np.clip(1.0 - np.abs(v[:, 0]) / 0.15, 0.0, 1.0)
        return d

    a, b, c = _field("a", ridge(0.035)), _field("b", ridge(0.035)), _field("c", ridge(0.03))
    everywhere = np.ones(len(v), dtype=bool)

    def sum_faults(fields):
        d = np.zeros_like(v)
        for m in fields:
            d[m.indices] += m.displacement
        q = measure_deformation(v, v + d, f)
        return q.folds, q.creases

    assert _faults(v, f, a) == (0, 0) and sum_faults([a, b])[1] > 0  # the premise
    out, report = relax_fields(v, f, [a, b, c], measured=everywhere, movable=everywhere,
                               mixes={"both": {"a": 1.0, "b": 1.0}, "alone": {"c": 1.0}})
    (rec,) = report
    assert rec.name in ("both: a", "both: b") and rec.steps > 0
    assert rec.before == sum_faults([a, b])  # the sum as the control drives it (each alone clean)
    assert sum_faults(out[:2])[1] < sum_faults([a, b])[1]
    assert _faults(v, f, out[0]) == (0, 0) and _faults(v, f, out[1]) == (0, 0)
    assert out[2] is c
    # without the mixes, nothing is done: each field alone is clean
    same, none = relax_fields(v, f, [a, b, c], measured=everywhere, movable=everywhere)
    assert none == () and all(x is y for x, y in zip(same, (a, b, c)))
