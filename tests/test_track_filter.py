"""The One-Euro filter: hand-computed values, the viewer's semantics, gaps, properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.errors import ShiwaError
from shiwa.track.filter import FACE_FILTER_DEFAULTS, ONE_EURO_DEFAULTS, FaceFilter, OneEuro, OneEuroSettings, is_eye_name

# at dt = 1 / (2 pi fc) the smoothing factor alpha(fc, dt) = 1 / (1 + 1 / (2 pi fc dt)) is 1/2
DT = 1.0 / (2.0 * math.pi)


def test_defaults_are_the_viewers():
    assert (ONE_EURO_DEFAULTS.min_cutoff, ONE_EURO_DEFAULTS.beta, ONE_EURO_DEFAULTS.d_cutoff) == (1.5, 0.3, 1.0)
    # web/src/LiveLink.ts LIVE_LINK_DEFAULTS
    assert (FACE_FILTER_DEFAULTS["face"].min_cutoff, FACE_FILTER_DEFAULTS["face"].beta) == (2.0, 0.5)
    assert (FACE_FILTER_DEFAULTS["eyes"].min_cutoff, FACE_FILTER_DEFAULTS["eyes"].beta) == (4.0, 1.0)
    assert (FACE_FILTER_DEFAULTS["head"].min_cutoff, FACE_FILTER_DEFAULTS["head"].beta) == (0.8, 0.2)


def test_known_values_without_speed_term():
    f = OneEuro(1, OneEuroSettings(1.0, 0.0, 1.0))
    assert f.filter([0.0], DT)[0] == 0.0  # the first sample primes and passes
    assert f.filter([1.0], DT)[0] == pytest.approx(0.5)
    assert f.filter([1.0], DT)[0] == pytest.approx(0.75)
    assert f.filter([1.0], DT)[0] == pytest.approx(0.875)


def test_known_values_with_speed_term():
    f = OneEuro(1, OneEuroSettings(1.0, 1.0, 1.0))
    f.filter([0.0], DT)
    # dx = 1 / DT = 2 pi; dx^ = alpha(1) * 2 pi = pi; fc = 1 + pi; alpha(fc) = (1 + pi) / (2 + pi)
    y1 = f.filter([1.0], DT)[0]
    assert y1 == pytest.approx((1 + math.pi) / (2 + math.pi))
    # next: dx = (1 - y1) / DT; dx^ = pi + (dx - pi) / 2; fc = 1 + |dx^|
    d = math.pi + ((1 - y1) / DT - math.pi) / 2
    a = 1 / (1 + 1 / (2 * math.pi * (1 + abs(d)) * DT))
    assert f.filter([1.0], DT)[0] == pytest.approx(y1 + a * (1 - y1))


def test_several_channels_are_independent_and_out_writes_in_place():
    f = OneEuro(2, OneEuroSettings(1.0, 0.0, 1.0))
    f.filter([0.0, 4.0], DT)
    buf = np.array([1.0, 4.0])
    got = f.filter(buf, DT, out=buf)
    assert got is buf and buf.tolist() == pytest.approx([0.5, 4.0])


def test_a_gap_restarts_instead_of_sweeping():
    f = OneEuro(1, OneEuroSettings(1.0, 0.0, 1.0), max_gap=0.5)
    f.filter([0.0], 1 / 30)
    assert f.filter([1.0], 0.6)[0] == 1.0  # longer than max_gap: a restart
    f.filter([0.0], 1 / 30)
    f.reset()
    assert f.filter([1.0], 1 / 30)[0] == 1.0  # an explicit reset (a lost face)
    assert f.filter([0.0], 0.0)[0] == 0.0  # dt <= 0 primes again, as the viewer's


def test_face_filter_groups_as_the_viewer():
    assert is_eye_name("eyeBlinkLeft") and is_eye_name("eye_look_in_left") and is_eye_name("upper_lid_raise")
    assert not is_eye_name("jawOpen") and not is_eye_name("browInnerUp")
    ff = FaceFilter(["jawOpen", "eyeBlinkLeft"])
    v, h = ff.filter([0.0, 0.0], (0.0, 0.0, 0.0), 0.0)
    v, h = ff.filter([1.0, 1.0], (0.1, 0.0, 0.0), 1 / 30)
    # the eyes follow faster than the face, the head slowest
    assert 0 < v[0] < v[1] < 1 and 0 < h[0] < 0.1
    ff.reset()
    v, h = ff.filter([0.25, 0.5], (0.2, 0.1, 0.0), 2 / 30)
    assert v.tolist() == [0.25, 0.5] and h == pytest.approx((0.2, 0.1, 0.0))


def test_bad_input():
    with pytest.raises(ShiwaError, match="min_cutoff"):
        OneEuroSettings(min_cutoff=0.0)
    with pytest.raises(ShiwaError, match="beta"):
        OneEuroSettings(beta=float("nan"))
    with pytest.raises(ShiwaError, match="channel count"):
        OneEuro(-1)
    with pytest.raises(ShiwaError, match="max_gap"):
        OneEuro(1, max_gap=0)
    f = OneEuro(2)
    with pytest.raises(ShiwaError, match="expected 2 values"):
        f.filter([1.0], 0.1)
    with pytest.raises(ShiwaError, match="finite"):
        f.filter([1.0, float("nan")], 0.1)
    with pytest.raises(ShiwaError, match="filter groups"):
        FaceFilter(["jawOpen"], settings={"mouth": ONE_EURO_DEFAULTS})
    with pytest.raises(ShiwaError, match="expected 1 control values"):
        FaceFilter(["jawOpen"]).filter([0.1, 0.2], (0, 0, 0), 0.0)


cutoffs = st.builds(OneEuroSettings, st.floats(0.1, 10.0), st.floats(0.0, 5.0), st.floats(0.1, 10.0))


@settings(max_examples=60, deadline=None)
@given(cutoffs, st.floats(-10.0, 10.0), st.floats(1e-3, 0.4), st.integers(1, 50))
def test_a_constant_passes_unchanged(s, x, dt, n):
    f = OneEuro(1, s)
    for _ in range(n):
        assert f.filter([x], dt)[0] == pytest.approx(x, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.builds(OneEuroSettings, st.floats(0.5, 10.0), st.floats(0.0, 5.0), st.floats(0.1, 10.0)),
       st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(0.005, 0.1))
def test_a_step_converges_monotonically_without_overshoot(s, a, b, dt):
    f = OneEuro(1, s, max_gap=None)
    f.filter([a], dt)
    # each step closes at least alpha(min_cutoff, dt) of the distance left (beta only raises the
    # cutoff): enough steps to be within 1e-9 of the step
    alpha = 1.0 / (1.0 + 1.0 / (2.0 * math.pi * s.min_cutoff * dt))
    n = math.ceil(math.log(1e-9) / math.log1p(-alpha))
    prev = a
    for _ in range(n):
        y = f.filter([b], dt)[0]
        assert min(a, b) - 1e-12 <= y <= max(a, b) + 1e-12
        assert abs(b - y) <= (1.0 - alpha) * abs(b - prev) + 1e-12
        prev = y
    assert abs(prev - b) <= 1e-9 * abs(b - a) + 1e-12
