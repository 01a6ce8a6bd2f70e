"""The time-varying homotopy (eq. 4-6): exact ends, contour nodes, axis reading, creases, grid."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa import ContourError, Homotopy, ShiwaError, blend
from shiwa.contour import Arc, Circle, Polyline, Spline
from shiwa.homotopy import GridMesh, grid_quads

TH = np.linspace(0.0, 2 * np.pi, 9)


def three_circles(**kw):
    cs = [Circle((1.0, 0.6), (0.0, 0.1)), Circle((1.0, 1.4), (1.0, 1.2)), Circle((1.0, 0.7), (2.0, 2.1))]
    return Homotopy(cs, **kw)


def mixed_stack(**kw):
    th = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    blob = np.c_[1.2 * np.cos(th), 0.8 * np.sin(th)]
    cs = [
        Circle((1.0, 0.5), (0.0, 0.2), center=[(0.0, 0.0), (0.1, 0.0)]),
        Spline(blob, 1.3 * blob, height=(0.7, 0.8), closed=True, domain=(0, 2 * np.pi)),
        Polyline(blob, 0.6 * blob, height=(1.5, 1.4), closed=True, domain=(0, 2 * np.pi)),
    ]
    return Homotopy(cs, **kw)


@pytest.mark.parametrize("make", [three_circles, mixed_stack])
@pytest.mark.parametrize("order, n_s", [(1, 0.0), (2, 0.0), (2, 3.0), (3, -0.5)])
def test_t0_is_eq4_exactly(make, order, n_s):
    h = make(order=order, n_s=n_s)
    for s in (0.0, 0.3, 0.5, 1.0, 1.25, 2.0):
        i = min(int(np.floor(s)), 1)
        v = s - i
        lo, hi = h.contours[i].rest(TH), h.contours[i + 1].rest(TH)
        np.testing.assert_array_equal(h.evaluate(TH, s, 0.0), (1 - v) * lo + v * hi)


@pytest.mark.parametrize("make", [three_circles, mixed_stack])
@pytest.mark.parametrize("order, n_s", [(1, 0.0), (1, 2.0), (2, 0.0), (2, -0.6)])
def test_t1_is_eq5_with_axis_reading(make, order, n_s):
    h = make(order=order, n_s=n_s)
    for s in (0.0, 0.2, 0.5, 1.0, 1.7, 2.0):
        i = min(int(np.floor(s)), 1)
        v = s - i
        lo, hi = h.contours[i].target(TH), h.contours[i + 1].target(TH)
        r = blend(v, n_s, order=order)
        got = h.evaluate(TH, s, 1.0)
        np.testing.assert_allclose(got[:, [0, 2]], ((1 - r) * lo + r * hi)[:, [0, 2]], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(got[:, 1], (1 - v) * lo[:, 1] + v * hi[:, 1], rtol=1e-14, atol=1e-15)


def test_eq6_between_is_blend_of_ends():
    h = three_circles(order=1, n_t=1.5)
    uu, ss = np.meshgrid(TH, np.linspace(0, 2, 11))
    x0, x1 = h.evaluate(uu, ss, 0.0), h.evaluate(uu, ss, 1.0)
    for t in (0.2, 0.5, 0.9):
        w = blend(t, 1.5, order=2)
        np.testing.assert_allclose(h.evaluate(uu, ss, t), (1 - w) * x0 + w * x1, atol=1e-14)
    h1 = three_circles(order=1, order_t=1, n_t=0.0)
    np.testing.assert_allclose(h1.evaluate(uu, ss, 0.3), 0.7 * x0 + 0.3 * x1, atol=1e-14)


@settings(max_examples=30, deadline=None)
@given(t=st.floats(0.0, 1.0), n_s=st.floats(-1.0, 10.0), n_t=st.floats(-1.0, 10.0), order=st.integers(1, 6))
def test_contour_nodes_lie_on_their_contours_at_all_t(t, n_s, n_t, order):
    h = mixed_stack(order=order, n_s=n_s, n_t=n_t)
    w = blend(t, n_t, order=2)
    for i, c in enumerate(h.contours):
        np.testing.assert_allclose(h.evaluate(TH, float(i), t), c.evaluate(TH, w), atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(t=st.floats(0.0, 1.0), n_s=st.floats(-0.99, 10.0), order=st.integers(1, 6))
def test_axis_coordinate_linear_in_v(t, n_s, order):
    h = three_circles(order=order, n_s=n_s)
    v = np.linspace(0, 1, 11)
    for i in (0, 1):
        y = h.evaluate(0.7, i + v, t)[:, 1]
        ylo, yhi = y[0], y[-1]
        np.testing.assert_allclose(y, (1 - v) * ylo + v * yhi, atol=1e-12)


def test_crease_angle_eq8_zero_eq7_nonzero():
    smooth = three_circles(order=2)
    creased = three_circles(order=1)
    for t in (0.5, 1.0):
        np.testing.assert_allclose(smooth.crease_angle(TH, 1, t), 0.0, atol=1e-7)
        assert np.all(creased.crease_angle(TH, 1, t) > 0.3)
    # at rest the contours share one radius: no crease with either blending
    np.testing.assert_allclose(creased.crease_angle(TH, 1, 0.0), 0.0, atol=1e-7)


def test_crease_angle_by_finite_differences():
    """Independent of tangent_s: one-sided difference quotients at the middle contour."""
    for order, expect_crease in ((1, True), (2, False)):
        h = three_circles(order=order)
        e = 1e-6
        mid = h.evaluate(0.4, 1.0, 1.0)
        below = (mid - h.evaluate(0.4, 1.0 - e, 1.0)) / e
        above = (h.evaluate(0.4, 1.0 + e, 1.0) - mid) / e
        cos = below @ above / np.linalg.norm(below) / np.linalg.norm(above)
        angle = np.arccos(np.clip(cos, -1, 1))
        if expect_crease:
            assert angle > 0.3
            assert angle == pytest.approx(float(h.crease_angle(0.4, 1)), abs=1e-4)
        else:
            assert angle < 1e-4


def test_crease_at_n_minus_one_is_finite():
    h = three_circles(order=1, n_s=-1.0)
    a = h.crease_angle(TH, 1, 1.0)
    assert np.all(np.isfinite(a)) and np.all(a > 0.3)


def test_per_segment_blending():
    h = three_circles(order=(1, 2), n_s=(0.0, 2.0))
    assert h.order == (1, 2) and h.n_s == (0.0, 2.0)
    lo, hi = h.contours[1].target(0.0), h.contours[2].target(0.0)
    r = blend(0.5, 2.0, order=2)
    np.testing.assert_allclose(h.evaluate(0.0, 1.5, 1.0)[[0, 2]], ((1 - r) * lo + r * hi)[[0, 2]])


def test_broadcasting_shapes():
    h = three_circles()
    out = h.evaluate(TH[:, None], np.linspace(0, 2, 4)[None, :], np.array(0.5))
    assert out.shape == (9, 4, 3)
    assert h.evaluate(0.1, 0.5, 0.5).shape == (3,)
    assert h.evaluate(TH, 0.5, np.linspace(0, 1, 9)).shape == (9, 3)


def test_grid_kernel_matches_evaluate_and_reuses_out():
    h = mixed_stack(order=2, n_s=1.0, n_t=0.5)
    u, s = h.sample_grid(16, 4)
    g = h.grid(u, s)
    assert g.wrap and g.shape == (9, 16)
    out = g.output()
    uu, ss = np.meshgrid(u, s)
    for t in (0.0, 0.35, 1.0):
        res = g.evaluate_grid(t, out=out)
        assert res is out
        np.testing.assert_allclose(out, h.evaluate(uu, ss, t).reshape(-1, 3), atol=1e-13)
    # n_t per frame
    g.evaluate_grid(0.4, out=out, n_t=3.0)
    np.testing.assert_allclose(out, h.replace(n_t=3.0).evaluate(uu, ss, 0.4).reshape(-1, 3), atol=1e-13)


def test_grid_kernel_allocates_nothing_per_frame():
    import tracemalloc

    h = three_circles(order=2, n_s=0.5)
    u, s = h.sample_grid(200, 50)  # 20,100 nodes: a 482 kB output
    g = h.grid(u, s)
    out = g.output()
    g.evaluate_grid(0.1, out=out)  # first call with this out prepares its block views
    g.evaluate_grid(np.float64(0.2), out=out)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for t in np.linspace(0.0, 1.0, 20).tolist():
            g.evaluate_grid(t, out=out)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak - before < 2048, f"{peak - before} bytes allocated during 20 frames"


def test_grid_general_paths():
    h = three_circles(order=2)
    u, s = h.sample_grid(12, 3)
    g = h.grid(u, s)
    uu, ss = np.meshgrid(u, s)
    g.set_shape(n_s=4.0, order=1)
    out = g.evaluate_grid(0.6)
    np.testing.assert_allclose(out, h.replace(n_s=4.0, order=1).evaluate(uu, ss, 0.6).reshape(-1, 3), atol=1e-13)
    moved = Homotopy([Circle(0.5, 0.0), Circle(2.0, 1.0), Circle((1.0, 3.0), 3.0)])
    g.set_contours(moved)
    np.testing.assert_allclose(g.evaluate_grid(0.3), moved.evaluate(uu, ss, 0.3).reshape(-1, 3), atol=1e-13)


def test_grid_float32():
    h = three_circles()
    u, s = h.sample_grid(8, 2)
    g = h.grid(u, s, dtype=np.float32)
    out = g.output()
    assert out.dtype == np.float32
    uu, ss = np.meshgrid(u, s)
    np.testing.assert_allclose(g.evaluate_grid(0.5, out=out), h.evaluate(uu, ss, 0.5).reshape(-1, 3), atol=1e-6)


def test_grid_mesh_quads_and_orientation():
    h = three_circles()
    u, s = h.sample_grid(8, 2)
    m = h.mesh(u, s, 0.0)
    assert isinstance(m, GridMesh) and m.shape == (5, 8)
    assert m.quads.shape == (4 * 8, 4) and m.triangles.shape == (2 * 32, 3)
    assert m.quads.max() == 5 * 8 - 1
    mesh = m.to_mesh()
    # outward normals on a cylinder of circles
    from shiwa.mesh import face_normals

    tri = mesh.faces
    centres = mesh.vertices[tri].mean(axis=1)
    nrm = face_normals(mesh.vertices, tri)
    radial = centres * [1, 0, 1]
    assert np.all(np.sum(nrm * radial, axis=1) > 0)


def test_open_grid_does_not_wrap():
    cs = [Arc(1.0, 0.0, start=0.5, stop=2.5), Arc((1.0, 1.1), 1.0, start=0.5, stop=2.5)]
    h = Homotopy(cs)
    u, s = h.sample_grid(6, 2)
    g = h.grid(u, s)
    assert not g.wrap and g.quads.shape == (2 * 5, 4)
    np.testing.assert_array_equal(grid_quads(2, 3, wrap=True), [[0, 3, 4, 1], [1, 4, 5, 2], [2, 5, 3, 0]])


def test_displacement_is_target_minus_rest():
    h = three_circles(order=1)
    d = h.displacement(TH, 0.5)
    np.testing.assert_allclose(d, h.evaluate(TH, 0.5, 1.0) - h.evaluate(TH, 0.5, 0.0), atol=1e-15)


def test_errors_in_stack():
    with pytest.raises(ContourError, match="at least 2"):
        Homotopy([Circle(1.0, 0.0)])
    with pytest.raises(ContourError, match=r"contour 2 \(y = 1.0\) not above contour 1 \(y = 1.0\) at t = 0"):
        Homotopy([Circle(1.0, 0.0), Circle(1.0, 1.0), Circle(1.0, 1.0)])
    with pytest.raises(ContourError, match=r"contour 1 \(y = 0.5\) not above contour 0 \(y = 0.6\) at t = 1"):
        Homotopy([Circle(1.0, (0.0, 0.6)), Circle(1.0, (1.0, 0.5))])
    with pytest.raises(ContourError, match="Contour"):
        Homotopy([Circle(1.0, 0.0), "circle"])
    with pytest.raises(ContourError, match="domain"):
        Homotopy([Circle(1.0, 0.0), Arc(1.0, 1.0, start=0.0, stop=1.0)])
    with pytest.raises(ContourError, match="one per segment"):
        three_circles(n_s=(0.0, 1.0, 2.0))
    with pytest.raises(ValueError, match="n >= -1"):
        three_circles(n_s=-2.0)
    with pytest.raises(ValueError, match="order >= 1"):
        three_circles(order_t=0)


def test_errors_in_evaluation():
    h = three_circles()
    with pytest.raises(ContourError, match=r"s in \[0, 2\]"):
        h.evaluate(0.0, 2.5, 0.0)
    with pytest.raises(ContourError, match="finite s"):
        h.evaluate(0.0, np.nan, 0.0)
    with pytest.raises(ContourError, match="real stack"):
        h.evaluate(0.0, "a", 0.0)
    with pytest.raises(ContourError, match=r"t in \[0, 1\]"):
        h.evaluate(0.0, 1.0, 1.5)
    with pytest.raises(ContourError, match="finite times"):
        h.evaluate(0.0, 1.0, np.inf)
    with pytest.raises(ContourError, match="real times"):
        h.evaluate(0.0, 1.0, "x")
    with pytest.raises(ContourError, match="finite contour"):
        h.evaluate(np.nan, 1.0, 0.0)
    with pytest.raises(ContourError, match="interior contour"):
        h.crease_angle(0.0, 0)
    with pytest.raises(ContourError, match="interior contour"):
        h.crease_angle(0.0, 2)
    with pytest.raises(ContourError, match="side"):
        h.tangent_s(0.0, 1.0, 1.0, side=0)
    with pytest.raises(ContourError, match="count_u"):
        h.sample_grid(1, 2)
    with pytest.raises(ContourError, match="per_segment"):
        h.sample_grid(8, 0)
    with pytest.raises(AttributeError):
        h.n_t = 2.0


def test_errors_in_grid():
    h = three_circles()
    u, s = h.sample_grid(8, 2)
    g = h.grid(u, s)
    with pytest.raises(ShiwaError, match=r"\(40, 3\) float64"):
        g.evaluate_grid(0.5, out=np.empty((40, 2)))
    with pytest.raises(ShiwaError, match="float64"):
        g.evaluate_grid(0.5, out=np.empty((40, 3), np.float32))
    with pytest.raises(ShiwaError, match="C-contiguous"):
        g.evaluate_grid(0.5, out=np.empty((3, 40)).T)
    with pytest.raises(ContourError, match=r"t in \[0, 1\]"):
        g.evaluate_grid(1.5)
    with pytest.raises(ContourError, match="real time"):
        g.evaluate_grid(np.array([0.5]))
    with pytest.raises(ContourError, match="real time"):
        g.evaluate_grid(True)
    np.testing.assert_allclose(g.evaluate_grid(np.array(0.5)), g.evaluate_grid(0.5))
    with pytest.raises(ValueError, match="n >= -1"):
        g.evaluate_grid(0.5, n_t=-3.0)
    with pytest.raises(ContourError, match="1-D u and s"):
        h.grid(u[:1], s)
    with pytest.raises(ShiwaError, match="dtype"):
        h.grid(u, s, dtype=np.int32)
    with pytest.raises(ContourError, match="closed contours"):
        Homotopy([Arc(1.0, 0.0, start=0.0, stop=1.0), Arc(1.0, 1.0, start=0.0, stop=1.0)]).grid(
            np.linspace(0, 1, 4), [0.0, 1.0], wrap=True
        )
    with pytest.raises(ContourError, match="Homotopy of 3 contours"):
        g.set_contours(Homotopy([Circle(1.0, 0.0), Circle(1.0, 1.0)]))
    with pytest.raises(ContourError, match="expected a Homotopy"):
        from shiwa.homotopy import HomotopyGrid

        HomotopyGrid("h", u, s)


def test_concepts_page_examples_run():
    """The examples of docs/concepts.md run, and the values its comments state hold."""
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[1] / "docs" / "concepts.md"
    if not page.is_file():
        pytest.skip("docs/concepts.md is not in this checkout")
    ns: dict = {}
    for block in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
        exec(compile(block, str(page), "exec"), ns)
    np.testing.assert_allclose(ns["model"].evaluate(np.pi / 2, 1.0, 1.0), [0.0, 1.0, 1.5], atol=1e-12)
    assert 1.5 < float(ns["model"].homotopy.crease_angle(0.0, 1)) < 1.7
    np.testing.assert_allclose(ns["c"].evaluate(0.0, 0.5), [1.2, 0.05, 0.0])
    assert len(ns["fh"].homotopy.contours) == 9
