"""The cylinder model (eq. 10-12) and the forehead cylinder."""

import warnings

import numpy as np
import pytest

import shiwa
from shiwa import ContourError, blend
from shiwa.cylinder import SpacingWarning

TH = np.linspace(0.0, 2 * np.pi, 17)


def test_exact_radii_and_heights_on_contours():
    m = shiwa.cylinder_model([0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.6, 1.4, 0.6], order=1)
    for i, (r0, r1, y) in enumerate(zip([1, 1, 1], [0.6, 1.4, 0.6], [0, 1, 2])):
        for t in (0.0, 0.5, 1.0):
            w = blend(t, 0.0, order=2)
            p = m.evaluate(TH, float(i), t)
            np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2]), (1 - w) * r0 + w * r1, rtol=1e-14)
            np.testing.assert_allclose(p[:, 1], y, atol=1e-15)
            # eq. 10: (r cos θ, y, r sin θ)
            r = (1 - w) * r0 + w * r1
            np.testing.assert_allclose(p[:, 0], r * np.cos(TH), atol=1e-14)
            np.testing.assert_allclose(p[:, 2], r * np.sin(TH), atol=1e-14)


def test_profile_eq7_linear_eq8_rational():
    heights, r0, r1 = [0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.6, 1.4, 0.6]
    v = np.linspace(0, 1, 11)
    lin = shiwa.cylinder_model(heights, r0, r1, order=1).profile(v, 1.0)
    np.testing.assert_allclose(lin[:, 0], 0.6 + 0.8 * v, rtol=1e-13)
    smooth = shiwa.cylinder_model(heights, r0, r1, order=2, n_s=0.5).profile(v, 1.0)
    np.testing.assert_allclose(smooth[:, 0], 0.6 + 0.8 * blend(v, 0.5, order=2), rtol=1e-13)
    np.testing.assert_allclose(smooth[:, 1], v, atol=1e-15)


def test_crease_only_with_eq7():
    args = ([0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.6, 1.4, 0.6])
    assert np.all(shiwa.cylinder_model(*args, order=1).homotopy.crease_angle(TH, 1) > 0.5)
    np.testing.assert_allclose(shiwa.cylinder_model(*args, order=2).homotopy.crease_angle(TH, 1), 0.0, atol=1e-7)


def test_heights_per_state():
    m = shiwa.cylinder_model([[0.0, 1.0, 2.0], [0.5, 1.0, 1.5]], [1, 1, 1], [1, 1, 1])
    np.testing.assert_allclose(m.evaluate(0.0, [0.0, 2.0], 1.0)[:, 1], [0.5, 1.5])


def test_spacing_warns_but_builds():
    with pytest.warns(SpacingWarning, match="eq. 12"):
        m = shiwa.cylinder_model([0.0, 1.0, 3.0], [1, 1, 1], [1, 2, 1])
    assert m.evaluate(0.0, 2.0, 1.0)[1] == 3.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        shiwa.cylinder_model([0.0, 0.5, 1.0, 1.5], [1, 1, 1, 1], [1, 2, 1, 2])


def test_mesh_and_grid():
    m = shiwa.cylinder_model([0.0, 1.0, 2.0], [1.0, 1.0, 1.0], [0.6, 1.4, 0.6])
    mesh = m.mesh(0.5, count_theta=12, per_segment=4)
    assert mesh.vertices.shape == (9 * 12, 3) and mesh.quads.shape == (8 * 12, 4)
    g = m.grid(12, 4)
    np.testing.assert_allclose(g.evaluate_grid(0.5), mesh.vertices)


def test_forehead_cylinder_structure():
    f = shiwa.forehead_cylinder(wrinkles=3, spacing=0.01, depth=0.002, radius=0.09, compression=0.7)
    k = 9
    assert len(f.homotopy.contours) == k >= 7
    np.testing.assert_allclose(f.radii[0], 0.09)
    r1 = f.radii[1]
    assert r1[0] == r1[-1] == 0.09
    np.testing.assert_allclose(r1[1::2], 0.092)  # ridges
    np.testing.assert_allclose(r1[2:-1:2], 0.088)  # furrows
    assert len(r1[2:-1:2]) == 3
    np.testing.assert_allclose(np.diff(f.heights[0]), 0.01)
    np.testing.assert_allclose(np.diff(f.heights[1]), 0.007)
    assert f.heights[1][-1] == pytest.approx(f.heights[0][-1])
    lo, hi = f.domain
    assert lo < np.pi / 2 < hi


def test_forehead_folds_over_time():
    f = shiwa.forehead_cylinder(wrinkles=3, depth=0.002, radius=0.09)
    s = np.linspace(0, 8, 161)
    r0 = f.profile(s, 0.0)[:, 0]
    np.testing.assert_allclose(r0, 0.09, rtol=1e-12)
    amp = [np.ptp(f.profile(s, t)[:, 0]) for t in (0.0, 0.25, 0.5, 0.75, 1.0)]
    assert np.all(np.diff(amp) > 0) and amp[-1] == pytest.approx(0.004, rel=1e-6)
    # smooth: no crease at any interior contour
    for i in range(1, 8):
        np.testing.assert_allclose(f.homotopy.crease_angle(np.pi / 2, i, 1.0), 0.0, atol=1e-7)


def test_forehead_params_flow_through():
    f = shiwa.forehead_cylinder(n_s=1.5, n_t=-0.5, order=3)
    assert f.homotopy.n_s == (1.5,) * 8 and f.homotopy.n_t == -0.5 and f.homotopy.order == (3,) * 8


@pytest.mark.parametrize(
    "args, match",
    [
        (([0.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0]), r"radii_rest of shape \(2,\)"),
        (([0.0, 1.0], [1.0, -1.0], [1.0, 1.0]), "radii_rest >= 0"),
        (([0.0, 1.0], [1.0, 1.0], [1.0, np.nan]), "finite radii_target"),
        (([0.0], [1.0], [1.0]), "K >= 2"),
        ((np.zeros((3, 3)), [1.0] * 3, [1.0] * 3), r"\(K,\) or \(2, K\)"),
        ((["a", "b"], [1.0, 1.0], [1.0, 1.0]), "heights as reals"),
        (([0.0, np.inf], [1.0, 1.0], [1.0, 1.0]), "finite rest heights"),
        (([1.0, 0.0], [1.0, 1.0], [1.0, 1.0]), "strictly increasing"),
        (([0.0, 1.0], "ab", [1.0, 1.0]), "sequence of reals"),
    ],
)
def test_cylinder_errors(args, match):
    with pytest.raises(ContourError, match=match):
        shiwa.cylinder_model(*args)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(wrinkles=1), "wrinkle count >= 2"),
        (dict(wrinkles=2.5), "wrinkle count"),
        (dict(spacing=0.0), "spacing > 0"),
        (dict(depth=-0.001), "depth"),
        (dict(depth=0.2), "depth < radius"),
        (dict(sector=4.0), "sector"),
        (dict(compression=0.0), "compression"),
        (dict(compression=1.5), "compression"),
        (dict(radius=np.nan), "finite real radius"),
        (dict(base="x"), "finite real base"),
    ],
)
def test_forehead_errors(kw, match):
    with pytest.raises(ContourError, match=match):
        shiwa.forehead_cylinder(**kw)
