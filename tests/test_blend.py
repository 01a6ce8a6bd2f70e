"""The blending functions (eq. 7-9): known answers, properties, error paths."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa import BlendError, blend, blend_derivative
from shiwa.blend import blend_scalar

V = np.linspace(0.0, 1.0, 101)
NS = [-0.9, -0.5, 0.0, 0.5, 1.0, 4.0, 20.0]


@pytest.mark.parametrize("n", NS)
def test_eq7_closed_forms_agree(n):
    paper = (1 + n) * V / (1 + n * V)
    compact = (1 + n) * V / ((1 + n) * V + (1 - V))
    np.testing.assert_allclose(blend(V, n, order=1), paper, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(blend(V, n, order=1), compact, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("n", NS)
def test_eq8_closed_forms_agree(n):
    paper = (1 + n) * V**2 / ((2 + n) * V**2 - 2 * V + 1)
    compact = (1 + n) * V**2 / ((1 + n) * V**2 + (1 - V) ** 2)
    np.testing.assert_allclose(blend(V, n, order=2), paper, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(blend(V, n, order=2), compact, rtol=1e-12, atol=1e-15)


def test_n0_eq7_identity_and_eq8_symmetric():
    np.testing.assert_allclose(blend(V, 0.0, order=1), V, atol=1e-15)
    r = blend(V, 0.0, order=2)
    np.testing.assert_allclose(r + r[::-1], 1.0, atol=1e-14)
    np.testing.assert_allclose(blend(0.5, 0.0, order=2), 0.5)


@pytest.mark.parametrize("n", [-0.5, 0.0, 1.0, 3.0])
def test_eq9_fails_for_eq7_with_exact_values(n):
    d = blend_derivative(np.array([0.0, 1.0]), n, order=1)
    np.testing.assert_allclose(d, [1.0 + n, 1.0 / (1.0 + n)], rtol=1e-14)
    if n != 0.0:
        assert abs(d[0]) > 0.1 and abs(d[1]) > 0.1


@pytest.mark.parametrize("order", [2, 3, 4, 6])
@pytest.mark.parametrize("n", [-0.9, 0.0, 1.0, 9.0])
def test_eq9_holds_for_order_two_and_up(order, n):
    np.testing.assert_array_equal(blend_derivative(np.array([0.0, 1.0]), n, order=order), [0.0, 0.0])


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("n", [-0.7, 0.0, 2.0])
def test_derivative_matches_finite_differences(order, n):
    v = np.linspace(0.05, 0.95, 19)
    h = 1e-6
    fd = (blend(v + h, n, order=order) - blend(v - h, n, order=order)) / (2 * h)
    np.testing.assert_allclose(blend_derivative(v, n, order=order), fd, rtol=1e-6, atol=1e-8)


def test_n_minus_one_is_defined():
    r = blend(V, -1.0, order=2)
    np.testing.assert_array_equal(r[:-1], 0.0)
    assert r[-1] == 1.0
    np.testing.assert_array_equal(blend(V, -1.0, order=1)[:-1], 0.0)
    assert blend(1.0, -1.0, order=1) == 1.0
    assert blend_derivative(1.0, -1.0, order=1) == np.inf
    assert blend_derivative(1.0, -1.0, order=2) == 0.0
    assert blend_derivative(0.5, -1.0, order=2) == 0.0


def test_out_and_in_place():
    out = np.full(V.shape, np.nan)
    res = blend(V, 0.7, order=3, out=out)
    assert res is out
    np.testing.assert_allclose(out, blend(V, 0.7, order=3))
    w = V.copy()
    blend(w, 0.7, order=3, out=w)
    np.testing.assert_allclose(w, out)


def test_scalar_in_scalar_out_and_blend_scalar():
    assert isinstance(blend(0.3, 1.0), float)
    for n in (-1.0, -0.3, 0.0, 2.5):
        for order in (1, 2, 5):
            for v in (0.0, 0.2, 0.7, 1.0):
                assert blend_scalar(v, n, order) == pytest.approx(blend(v, n, order=order), rel=1e-14, abs=1e-15)


orders = st.integers(min_value=1, max_value=6)
ns = st.one_of(st.just(-1.0), st.floats(min_value=-1.0, max_value=50.0, allow_nan=False))


@settings(max_examples=60, deadline=None)
@given(n=ns, order=orders, v=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20))
def test_properties_range_monotone_ends(n, order, v):
    v = np.sort(np.asarray(v))
    r = blend(v, n, order=order)
    assert np.all((r >= 0.0) & (r <= 1.0))
    assert np.all(np.diff(r) >= -1e-12)
    assert blend(0.0, n, order=order) == 0.0
    assert blend(1.0, n, order=order) == 1.0


@settings(max_examples=40, deadline=None)
@given(n=st.floats(min_value=-0.99, max_value=50.0), order=orders)
def test_property_derivative_nonnegative(n, order):
    assert np.all(blend_derivative(V, n, order=order) >= 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=-1.5), "n >= -1"),
        (dict(n=np.inf), "finite n"),
        (dict(n=np.nan), "finite n"),
        (dict(n="x"), "real number n"),
        (dict(order=0), "order >= 1"),
        (dict(order=1.5), "integer order"),
        (dict(order=True), "integer order"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(BlendError, match=match):
        blend(0.5, **kwargs)
    with pytest.raises(BlendError, match=match):
        blend_derivative(0.5, **kwargs)


@pytest.mark.parametrize(
    "v, match",
    [
        (1.2, r"v in \[0, 1\]"),
        (-0.1, r"v in \[0, 1\]"),
        (np.nan, "finite"),
        (np.inf, "finite"),
        ("a", "real v"),
        (1j, "dtype"),
        ([[0.1, 0.2], [0.3]], "real v"),
    ],
)
def test_bad_v_raises(v, match):
    with pytest.raises(BlendError, match=match):
        blend(v)
    with pytest.raises(BlendError, match=match):
        blend_derivative(v)


def test_bad_out_raises():
    with pytest.raises(BlendError, match="out of shape"):
        blend(V, out=np.empty(3))
    with pytest.raises(BlendError, match="float numpy array"):
        blend(V, out=[0.0] * V.size)


def test_errors_are_value_errors():
    with pytest.raises(ValueError):
        blend(2.0)
