"""Per-frame vertex normals (shiwa.runtime.normals): every kind of row, both output types, the
identities the fast kinds rest on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.errors import MeshError
from shiwa.runtime.normals import _joint_params, _write_units
from shiwa.rig.build import default_rig
from shiwa.mesh import vertex_normals

# float32 terms and sums: a unit normal within this of a float64 recompute
ATOL = 2e-6


@pytest.fixture(scope="module")
def rig():
    return default_rig("low")


def _kinds(rig, controls, **kw):
    return rig.stream.normal_rows(rig.activations(controls), **kw)


@pytest.mark.parametrize("controls, kinds", [
    ({"happiness": 1.0}, {"morph"}),
    ({"AU26": 1.0}, {"band", "rigid"}),             # the jaw alone: turned rows and the band
    ({"surprise": 1.0}, {"morph", "band", "rigid"}),
    ({"fear": 1.0}, {"morph", "band", "rigid", "exact"}),  # mouth muscles on the jaw's band
    ({"AU43": 1.0, "AU26": 0.6}, {"band", "rigid"}),
    ({"eyeLookOutLeft": 0.8, "AU26": 0.5, "AU12": 0.4}, {"morph", "band", "rigid"}),
])
def test_each_kind_of_row_is_taken_and_exact(rig, controls, kinds):
    counts = _kinds(rig, controls)
    assert sum(counts.values()) == len(rig.rest_vertices)
    for kind in kinds:
        assert counts[kind] > 0, f"{controls}: no {kind} rows in {counts}"
    x, n = rig.evaluate_with_normals(controls)
    ref = vertex_normals(x, rig.faces)
    assert n.dtype == np.float32
    np.testing.assert_allclose(n, ref, atol=ATOL)
    x64, n64 = rig.evaluate_with_normals(controls, out_normals=np.empty(x.shape))
    assert n64.dtype == np.float64
    np.testing.assert_allclose(n64, ref, atol=ATOL)
    np.testing.assert_allclose(np.linalg.norm(n64, axis=1), 1.0, atol=1e-6)


def test_a_joint_turning_about_two_axes(rig):
    """The eyes turn about two axes (rigid rows, a general rotation); a jaw given a second,
    sideways axis has no band terms, so its band rows are recomputed."""
    from dataclasses import replace

    from shiwa.runtime.fields import JointDrive
    from shiwa.runtime.stream import StreamEvaluator

    counts = _kinds(rig, {"eyeLookOutLeft": 0.8, "eyeLookUpLeft": 0.6})
    assert counts["rigid"] > 0 and counts["exact"] == 0
    x, n = rig.evaluate_with_normals({"eyeLookOutLeft": 0.8, "eyeLookUpLeft": 0.6})
    np.testing.assert_allclose(n, vertex_normals(x, rig.faces), atol=ATOL)

    sideways = JointDrive("jaw_sideways", "jaw", np.array([0.0, 1.0, 0.0]), 0.15)
    ev = StreamEvaluator(replace(rig.runtime, drives=rig.runtime.drives + (sideways,)))
    act = {"jaw": 0.7, "jaw_sideways": 1.0, "zygomaticus_major_left": 0.5}
    counts = ev.normal_rows(act)
    assert counts["exact"] > 0 and counts["band"] == 0
    x, touched, _ = ev.positions(act)
    np.testing.assert_allclose(ev.normals(x, touched), vertex_normals(x, rig.faces), atol=ATOL)


def test_other_n_s_makes_exact_rows(rig):
    assert _kinds(rig, {"AU1": 0.8})["exact"] == 0
    assert _kinds(rig, {"AU1": 0.8}, n_s=2.37)["exact"] > 0  # the stored fields are at other n_s
    x, n = rig.evaluate_with_normals({"AU1": 0.8, "AU26": 0.4}, n_s=2.37)
    np.testing.assert_allclose(n, vertex_normals(x, rig.faces), atol=ATOL)


def test_rest_rows_are_the_rest_normals(rig):
    x, n = rig.evaluate_with_normals({})
    rest = vertex_normals(rig.rest_vertices, rig.faces)
    np.testing.assert_array_equal(n, rest.astype(np.float32))
    _, n64 = rig.evaluate_with_normals({}, out_normals=np.empty(x.shape))
    np.testing.assert_allclose(n64, rest, atol=1e-12)


def test_a_frame_does_not_depend_on_the_one_before(rig):
    """Plans are cached per set of moved fields; the buffers they share must not leak."""
    out = np.empty(rig.rest_vertices.shape, dtype=np.float32)
    seq = [{"fear": 1.0}, {"happiness": 0.4}, {"fear": 0.3}, {}, {"AU26": 1.0, "AU1": 1.0}]
    for controls in seq + seq[::-1]:
        x, n = rig.evaluate_with_normals(controls, out_normals=out)
        assert n is out
        np.testing.assert_allclose(n, vertex_normals(x, rig.faces), atol=ATOL)


def test_out_normals_types(rig):
    shape = rig.rest_vertices.shape
    for bad in (np.empty(shape, dtype=np.float16), np.empty((shape[0], 4), dtype=np.float32),
                np.empty(shape, dtype=np.float32, order="F"), [[0.0, 0.0, 1.0]]):
        with pytest.raises(MeshError, match="out_normals as a C-contiguous .*float32 or float64"):
            rig.evaluate_with_normals({"AU1": 1.0}, out_normals=bad)


unit = st.floats(-1.0, 1.0)


@settings(max_examples=60, deadline=None)
@given(axis=st.tuples(unit, unit, unit).filter(lambda a: np.linalg.norm(a) > 0.1), angle=st.floats(-3.0, 3.0),
       u=st.tuples(unit, unit, unit), v=st.tuples(unit, unit, unit))
def test_band_identities(axis, angle, u, v):
    """The band rows rest on (M u) x (M v) = 2 (1 - cos t) a a^T (u x v) for M = R - I, R a turn
    by t about a; and ``_joint_params`` reads (sin t, 1 - cos t) back from R."""
    a = np.asarray(axis) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    rot = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k
    m = rot - np.eye(3)
    u, v = np.asarray(u), np.asarray(v)
    lhs = np.cross(m @ u, m @ v)
    rhs = 2.0 * (1.0 - np.cos(angle)) * a * (a @ np.cross(u, v))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
    par = np.zeros(2)
    _joint_params(rot, a, par)
    np.testing.assert_allclose(par, [np.sin(angle), 1.0 - np.cos(angle)], atol=1e-12)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unit_rows_and_zero_sums(dtype):
    acc = np.array([3e-6, 0.0, 4e-6, 0.0, 0.0, 0.0, -1e-9, 2e-9, 2e-9, 5e3, 0.0, 0.0], dtype=dtype)
    out = np.full(12, np.nan, dtype=dtype)
    _write_units(out, acc, 4, np.empty(4), np.empty(4, np.float32), dtype == np.float32)
    expect = [0.6, 0.0, 0.8, 0.0, 0.0, 1.0, -1 / 3, 2 / 3, 2 / 3, 1.0, 0.0, 0.0]
    np.testing.assert_allclose(out, expect, atol=1e-6)
