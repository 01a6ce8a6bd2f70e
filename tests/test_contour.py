"""Contour curves: exact points, planarity, parameterisation, error paths."""

import numpy as np
import pytest

from shiwa import ContourError
from shiwa.contour import Arc, Circle, Polyline, Spline

TH = np.linspace(0.0, 2 * np.pi, 13)


def test_circle_known_points_both_states():
    c = Circle((1.0, 2.0), (0.5, 0.8), center=[(0.1, -0.2), (0.3, 0.4)])
    np.testing.assert_allclose(c.rest(TH), np.stack([0.1 + np.cos(TH), np.full_like(TH, 0.5), -0.2 + np.sin(TH)], -1), atol=1e-15)
    np.testing.assert_allclose(
        c.target(TH), np.stack([0.3 + 2 * np.cos(TH), np.full_like(TH, 0.8), 0.4 + 2 * np.sin(TH)], -1), atol=1e-15
    )
    assert c.closed and c.domain == (0.0, 2 * np.pi)


def test_circle_at_weight_is_the_mixed_circle():
    c = Circle((1.0, 3.0), (0.0, 1.0))
    p = c.evaluate(TH, 0.25)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2]), 1.5, rtol=1e-14)
    np.testing.assert_allclose(p[:, 1], 0.25)


def test_circle_scalar_and_grid_shapes():
    c = Circle(1.0, 0.0)
    assert c.rest(0.3).shape == (3,)
    assert c.rest(np.zeros((4, 5))).shape == (4, 5, 3)
    # closed contours are periodic
    np.testing.assert_allclose(c.rest(0.3 + 2 * np.pi), c.rest(0.3), atol=1e-14)


def test_arc_domain_and_points():
    a = Arc((1.0, 1.2), (0.0, 0.1), start=np.pi / 4, stop=3 * np.pi / 4)
    assert not a.closed and a.domain == (np.pi / 4, 3 * np.pi / 4)
    np.testing.assert_allclose(a.target(np.pi / 2), [0.0, 0.1, 1.2], atol=1e-15)
    u = a.sample(5)
    np.testing.assert_allclose(u[[0, -1]], a.domain)


def test_polyline_passes_through_points_by_chord_length():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    p = Polyline(pts, height=0.2)
    np.testing.assert_allclose(p.rest([0.0, 0.25, 1.0]), [[0, 0.2, 0], [1, 0.2, 0], [1, 0.2, 3]], atol=1e-15)
    np.testing.assert_allclose(p.rest(0.625), [1.0, 0.2, 1.5])


def test_closed_polyline_wraps_to_start():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p = Polyline(sq, height=0.0, closed=True)
    np.testing.assert_allclose(p.rest([0.0, 0.25, 0.5, 0.75, 1.0]), np.c_[[0, 1, 1, 0, 0], np.zeros(5), [0, 0, 1, 1, 0]], atol=1e-15)


def test_polyline_from_3d_points_takes_their_height():
    p = Polyline(np.array([[0, 0.3, 0], [1, 0.3, 1.0]]), np.array([[0, 0.5, 0], [2, 0.5, 2.0]]))
    assert p.heights == (0.3, 0.5)
    np.testing.assert_allclose(p.target(0.5), [1.0, 0.5, 1.0])


def test_periodic_spline_interpolates_and_is_smooth():
    th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pts = np.c_[np.cos(th), np.sin(th)]
    sp = Spline(pts, 2 * pts, height=(0.0, 1.0), closed=True, domain=(0.0, 2 * np.pi))
    knots = sp._states[0].knots[:-1] * 2 * np.pi
    np.testing.assert_allclose(sp.rest(knots)[:, [0, 2]], pts, atol=1e-12)
    # a spline through 12 points of a circle is close to the circle everywhere
    fine = sp.target(np.linspace(0, 2 * np.pi, 400))
    np.testing.assert_allclose(np.hypot(fine[:, 0], fine[:, 2]), 2.0, atol=2e-3)


def test_natural_open_spline_ends():
    sp = Spline([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], height=1.0)
    np.testing.assert_allclose(sp.rest([0.0, 1.0]), [[0, 1, 0], [2, 1, 0]], atol=1e-14)


def test_immutable():
    c = Circle(1.0, 0.0)
    with pytest.raises(AttributeError):
        c.radius = (2.0, 2.0)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Circle(-1.0, 0.0), "radius >= 0"),
        (lambda: Circle((1.0, 2.0, 3.0), 0.0), "pair"),
        (lambda: Circle("r", 0.0), "radius as a real"),
        (lambda: Circle(1.0, np.nan), "finite height"),
        (lambda: Circle(1.0, 0.0, center=(1.0, 2.0, 3.0)), "centre of shape"),
        (lambda: Circle(1.0, 0.0, center=(np.inf, 0.0)), "finite centre"),
        (lambda: Circle(1.0, 0.0, center="x"), "centre"),
        (lambda: Arc(1.0, 0.0, start=1.0, stop=1.0), "0 < stop - start"),
        (lambda: Arc(1.0, 0.0, start=0.0, stop=7.0), "0 < stop - start"),
        (lambda: Arc(1.0, 0.0, start="a", stop=1.0), "real angles"),
        (lambda: Polyline([[0.0, 0.0]], height=0.0), "at least 2"),
        (lambda: Polyline([[0.0, 0.0], [1.0, 0.0]], height=0.0, closed=True), "at least 3"),
        (lambda: Polyline([[0.0, 0.0], [1.0, 0.0]]), "height="),
        (lambda: Polyline([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]], height=0.0), "distinct"),
        (lambda: Polyline(np.zeros((3, 4)), height=0.0), r"\(m, 2\)"),
        (lambda: Polyline([["a", "b"], ["c", "d"]], height=0.0), "array of reals"),
        (lambda: Polyline([[0.0, np.nan], [1.0, 0.0]], height=0.0), "finite"),
        (lambda: Polyline([[0, 0.0, 0], [1, 0.1, 0]]), "one plane"),
        (lambda: Polyline([[0, 0.2, 0], [1, 0.2, 0]], height=0.5), "at height"),
        (lambda: Polyline([[0.0, 0.0], [1.0, 0.0]], height=0.0, domain=(1.0, 0.0)), "domain"),
        (lambda: Spline([[0.0, 0.0], [1.0, 0.0]], height=0.0, closed=True), "at least 3"),
    ],
)
def test_bad_contours_raise(make, match):
    with pytest.raises(ContourError, match=match):
        make()


def test_bad_evaluation_raises():
    a = Arc(1.0, 0.0, start=0.0, stop=1.0)
    with pytest.raises(ContourError, match="domain"):
        a.rest(1.5)
    with pytest.raises(ContourError, match="finite"):
        Circle(1.0, 0.0).rest(np.nan)
    with pytest.raises(ContourError, match="real contour parameters"):
        Circle(1.0, 0.0).rest("x")
    with pytest.raises(ContourError, match="state 0"):
        a.planar(0.5, 2)
    with pytest.raises(ContourError, match="state 0"):
        a.height(3)
    with pytest.raises(ContourError, match="time weight"):
        a.evaluate(0.5, 1.5)
    with pytest.raises(ContourError, match="count >= 2"):
        a.sample(1)
