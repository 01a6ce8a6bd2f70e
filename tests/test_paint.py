"""Face paint: brows, lips and lash lines from the landmarks (shiwa.rig.paint)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.rig.albedo import LIP_ALBEDO, SKIN_ALBEDO, rig_albedo
from shiwa.rig.paint import BROW_ALBEDO, LASH_ALBEDO, face_paint

LANDMARKS = {
    "eye_outer_right": (-0.045, 0.02, 0.08), "eye_outer_left": (0.045, 0.02, 0.08),
    "brow_inner_right": (-0.014, 0.044, 0.08), "brow_mid_right": (-0.038, 0.047, 0.08),
    "brow_outer_right": (-0.055, 0.04, 0.08), "brow_inner_left": (0.014, 0.044, 0.08),
    "brow_mid_left": (0.038, 0.047, 0.08), "brow_outer_left": (0.055, 0.04, 0.08),
    "mouth_right": (-0.025, -0.045, 0.08), "mouth_left": (0.025, -0.045, 0.08),
    "upper_lip": (0.0, -0.037, 0.08), "lower_lip": (0.0, -0.055, 0.08),
}


def face(parts=None):
    """A flat face: a 1 mm grid over x in +-8 cm, y in +-10 cm, at z = 8 cm."""
    x, y = np.meshgrid(np.linspace(-0.08, 0.08, 161), np.linspace(-0.1, 0.1, 201))
    rest = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.08)])
    return SimpleNamespace(rest_vertices=rest, landmarks={k: np.array(v) for k, v in LANDMARKS.items()},
                           parts=parts or {})


def nearest(rig, point):
    return int(np.argmin(np.linalg.norm(rig.rest_vertices - np.asarray(point), axis=1)))


def skin(n):
    return np.tile(SKIN_ALBEDO, (n, 1))


def test_brows_and_lips_are_painted_where_the_landmarks_say_and_nowhere_else():
    rig = face()
    out = face_paint(rig, skin(len(rig.rest_vertices)))
    for side in ("left", "right"):
        for k in ("inner", "mid"):
            np.testing.assert_allclose(out[nearest(rig, LANDMARKS[f"brow_{k}_{side}"])], BROW_ALBEDO, atol=1e-9)
        # the brow is taller at its inner end than at its outer end
        dark = out[:, 0] < 0.5 * (SKIN_ALBEDO[0] + BROW_ALBEDO[0])
        x = rig.rest_vertices[:, 0]
        inner_x, outer_x = LANDMARKS[f"brow_inner_{side}"][0], LANDMARKS[f"brow_outer_{side}"][0]
        tall = (dark & (np.abs(x - inner_x) < 1e-4)).sum()
        short = (dark & (np.abs(x - round(0.9 * outer_x + 0.1 * inner_x, 3)) < 1e-4)).sum()
        assert tall > 1.8 * short > 0  # the brow is taller at its inner end than near its outer
    np.testing.assert_allclose(out[nearest(rig, (0.0, -0.046, 0.08))], LIP_ALBEDO, atol=1e-9)
    np.testing.assert_allclose(out[nearest(rig, (0.0, -0.030, 0.08))], SKIN_ALBEDO)  # above the upper lip
    np.testing.assert_allclose(out[nearest(rig, (0.0, -0.062, 0.08))], SKIN_ALBEDO)  # below the lower lip
    np.testing.assert_allclose(out[nearest(rig, (0.031, -0.045, 0.08))], SKIN_ALBEDO)  # past the corner
    for far in ((0.0, 0.09, 0.08), (0.06, -0.02, 0.08), (0.0, 0.0, 0.08)):  # forehead, cheek, nose
        np.testing.assert_allclose(out[nearest(rig, far)], SKIN_ALBEDO)
    painted = np.abs(out - SKIN_ALBEDO).max(axis=1) > 1e-6
    assert 0.02 < painted.mean() < 0.1  # features (about 24 of the 320 square centimetres), not the face


def test_a_heads_own_parts_are_kept():
    rig = face()
    n = len(rig.rest_vertices)
    brow = nearest(rig, LANDMARKS["brow_mid_left"])
    lip = nearest(rig, (0.0, -0.046, 0.08))
    # an eyeball's vertex inside the brow's band is not skin: never painted
    rig.parts = {"eyeball_left": np.array([brow])}
    out = face_paint(rig, skin(n))
    np.testing.assert_allclose(out[brow], SKIN_ALBEDO)
    # a head that names its brows and lips keeps them as they are coloured
    rig.parts = {"brows": np.array([n - 1]), "lips_upper": np.array([0])}
    out = face_paint(rig, skin(n))
    np.testing.assert_allclose(out[nearest(rig, LANDMARKS["brow_mid_right"])], SKIN_ALBEDO)
    np.testing.assert_allclose(out[lip], SKIN_ALBEDO)


def test_the_lash_line_follows_the_upper_lid_margin():
    rig = face()
    row = np.flatnonzero((np.abs(rig.rest_vertices[:, 1] - 0.02) < 1e-6) & (np.abs(rig.rest_vertices[:, 0] - 0.03) < 0.012))
    rig.parts = {"lid_margin_upper_left": row}
    out = face_paint(rig, skin(len(rig.rest_vertices)))
    np.testing.assert_allclose(out[row], np.broadcast_to(LASH_ALBEDO, (len(row), 3)), atol=1e-9)
    np.testing.assert_allclose(out[nearest(rig, (0.03, 0.016, 0.08))], SKIN_ALBEDO)  # below the margin
    np.testing.assert_allclose(out[nearest(rig, (0.03, 0.026, 0.08))], SKIN_ALBEDO)  # past the line


def test_rig_albedo_paints_a_head_with_no_parts():
    rig = face()
    assert rig_albedo(rig) is None  # plain skin: the material's own colour
    a = rig_albedo(rig, paint=True)
    assert a.shape == rig.rest_vertices.shape
    np.testing.assert_allclose(a[nearest(rig, LANDMARKS["brow_mid_left"])], BROW_ALBEDO, atol=1e-9)


def test_errors():
    rig = face()
    with pytest.raises(ShiwaError, match=r"albedo of shape \(32361, 3\).*got \(3, 3\)"):
        face_paint(rig, np.zeros((3, 3)))
    rig.landmarks.pop("eye_outer_left")
    with pytest.raises(ShiwaError, match="eye_outer_left and eye_outer_right"):
        face_paint(rig, skin(len(rig.rest_vertices)))
