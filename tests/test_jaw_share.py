"""The jaw's share of the mouth's rigid parts, spread over a seam joining upper and lower."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.rig.jaw_share import SEAM_REACH, mouth_part_jaw_weights


def _strip(n: int, gap_rows: int = 0):
    """A vertical strip of quads, ``n`` rows of 2 vertices 1 mm apart (rig frame, m): the
    upper half one part, the lower half the other; rows joined by triangles unless a row
    between them is left out (``gap_rows``)."""
    ys = np.arange(n) * 0.001
    v = np.array([[x, -y, 0.0] for y in ys for x in (0.0, 0.001)])
    f = []
    for r in range(n - 1):
        a, b, c, d = 2 * r, 2 * r + 1, 2 * r + 2, 2 * r + 3
        if gap_rows and r == n // 2 - 1:
            continue
        f += [(a, b, c), (b, d, c)]
    return v, np.array(f, dtype=np.int64)


def test_a_joined_piece_is_spread_smoothly_near_the_seam_and_whole_away_from_it():
    v, f = _strip(120)
    upper = np.arange(0, 120)  # rows 0..59
    lower = np.arange(120, 240)
    idx, w = mouth_part_jaw_weights(v, f, {"gums_upper": upper, "gums_lower": lower}, eye_distance=0.06)
    full = np.full(len(v), np.nan)
    full[idx] = w
    assert set(idx) == set(range(len(v)))
    step = np.abs(full[f].max(axis=1) - full[f].min(axis=1))
    assert step.max() < 0.1  # a step of 1 across the seam before
    reach = SEAM_REACH * 0.06
    y_seam = -0.5 * (59 + 60) * 0.001
    far = np.abs(v[:, 1] - y_seam) > reach + 0.002
    np.testing.assert_array_equal(full[far & (v[:, 1] > y_seam)], 0.0)
    np.testing.assert_array_equal(full[far & (v[:, 1] < y_seam)], 1.0)
    # monotone down the strip: the sheet stretches, it does not fold
    col = full[0::2]
    assert (np.diff(col) >= -1e-12).all()


def test_separate_pieces_keep_their_bones_exactly():
    v, f = _strip(40, gap_rows=1)
    upper, lower = np.arange(0, 40), np.arange(40, 80)
    idx, w = mouth_part_jaw_weights(v, f, {"gums_upper": upper, "teeth_lower": lower}, eye_distance=0.06)
    full = np.full(len(v), np.nan)
    full[idx] = w
    np.testing.assert_array_equal(full[upper], 0.0)
    np.testing.assert_array_equal(full[lower], 1.0)


def test_no_mouth_parts_gives_nothing():
    v, f = _strip(10)
    idx, w = mouth_part_jaw_weights(v, f, {"eyeball_left": np.arange(4)}, eye_distance=0.06)
    assert idx.size == 0 and w.size == 0


@settings(max_examples=25, deadline=None)
@given(st.integers(20, 80), st.floats(0.03, 0.09))
def test_weights_stay_in_the_unit_interval_and_rise_down_the_strip(rows, d):
    v, f = _strip(rows)
    half = 2 * (rows // 2)
    idx, w = mouth_part_jaw_weights(v, f, {"tongue": np.arange(half, len(v)), "gums_upper": np.arange(half)},
                                    eye_distance=d)
    assert ((w >= 0.0) & (w <= 1.0)).all()
    col = w[np.argsort(idx)][0::2]
    assert (np.diff(col) >= -1e-12).all()
    assert col[0] < 0.5 < col[-1]
