"""Wrinkle regions fitted from landmarks (shiwa.rig.wrinkles)."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.errors import LandmarkError, MeshError, ShiwaError
from shiwa.runtime.actuators import MUSCLES, mirror_name
from shiwa.rig.wrinkles import REGION_NAMES, REQUIRED_LANDMARKS, WrinkleParams, fit_wrinkle_regions
from shiwa.mesh import vertex_normals

from canonical import canonical_face

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "mediapipe-canonical-face"

# Landmark (x, y) in cm, proportions of an adult face (symmetric); z is put on the surface.
_LM_XY = {
    "nose_tip": (0.0, -0.46), "forehead_top": (0.0, 8.26), "glabella": (0.0, 3.27), "chin": (0.0, -9.40),
    "eye_outer_left": (4.45, 2.66), "eye_inner_left": (1.86, 2.59), "mouth_left": (2.46, -4.34),
    "upper_lip": (0.0, -3.41), "lower_lip": (0.0, -5.37), "brow_inner_left": (1.40, 5.01),
    "brow_mid_left": (3.99, 5.11), "brow_outer_left": (5.72, 4.25),
}


def _surface_z(x, y):
    """A smooth frontal face-like surface (an ellipsoid cap), metres."""
    return 0.03 + 0.06 * np.sqrt(np.clip(1.0 - (x / 0.085) ** 2 - (y / 0.13) ** 2, 0.05, None))


@lru_cache(maxsize=4)
def synthetic_face(step: float = 0.0015):
    """A grid mirror-symmetric about x = 0 (triangulation included), vertices every ``step``."""
    n = int(round(0.075 / step))
    xs = step * np.arange(-n, n + 1)
    ys = step * np.arange(int(round(-0.10 / step)), int(round(0.09 / step)) + 1)
    X, Y = np.meshgrid(xs, ys)
    V = np.stack([X.ravel(), Y.ravel(), _surface_z(X.ravel(), Y.ravel())], axis=1)
    nx = len(xs)
    i, j = np.meshgrid(np.arange(len(ys) - 1), np.arange(nx - 1), indexing="ij")
    a = (i * nx + j).ravel()
    b, c, d = a + 1, a + nx, a + nx + 1
    right = (j.ravel() >= n)  # diagonals mirrored about x = 0
    F = np.concatenate([
        np.where(right[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1)),
        np.where(right[:, None], np.stack([a, d, c], 1), np.stack([b, d, c], 1)),
    ])
    lm = {}
    for name, (x, y) in _LM_XY.items():
        for n, sx in ((name, 1.0), (mirror_name(name), -1.0)):
            px, py = sx * x * 0.01, y * 0.01
            lm[n] = np.array([px, py, _surface_z(px, py)])
    return V, F, lm


@lru_cache(maxsize=1)
def canonical_refined():
    from shiwa.rig.refine import refine_wrinkle_areas

    V, F, lm = canonical_face()
    V2, F2, _ = refine_wrinkle_areas(V, F, lm, spacing=0.0015)
    return V2, F2, lm


@lru_cache(maxsize=2)
def fitted(which: str = "synthetic"):
    V, F, lm = synthetic_face() if which == "synthetic" else canonical_refined()
    N = vertex_normals(V, F)
    return V, F, N, lm, {r.name: r for r in fit_wrinkle_regions(V, F, N, lm)}


def _offsets(regions, activations, V, N):
    """(V,) normal offsets and (V, 3) displacement at the given muscle activations (eq. 6)."""
    D = np.zeros_like(V)
    for r in regions.values():
        t = r.activation(activations)
        if t > 0:
            D[r.indices] += r.time_weight(t) * r.displacement()
    return np.sum(D * N, axis=1), D


def _furrows(V, offset, *, x_band=0.0015, y_range=None):
    """Local minima of the normal offset along the forehead's midline after removing a smooth
    (quadratic) bulk trend; only minima deeper than 10% of the profile's range count."""
    sel = np.abs(V[:, 0]) < x_band
    if y_range is not None:
        sel &= (V[:, 1] > y_range[0]) & (V[:, 1] < y_range[1])
    y, o = V[sel, 1], offset[sel]
    order = np.argsort(y)
    y, o = y[order], o[order]
    # average vertices at (nearly) the same height
    bins = np.round(y / 0.0005).astype(int)
    ub, inv = np.unique(bins, return_inverse=True)
    yb = np.bincount(inv, weights=y) / np.bincount(inv)
    ob = np.bincount(inv, weights=o) / np.bincount(inv)
    resid = ob - np.polyval(np.polyfit(yb, ob, 2), yb)
    span = np.ptp(resid)
    if span < 1e-6:  # less than a micrometre: no furrow at all
        return []
    minima = [k for k in range(1, len(resid) - 1)
              if resid[k] < resid[k - 1] and resid[k] <= resid[k + 1] and resid[k] < resid.max() - 0.1 * span]
    # merge minima closer than 2 mm (one furrow)
    out = []
    for k in minima:
        if out and yb[k] - yb[out[-1]] < 0.002:
            if resid[k] < resid[out[-1]]:
                out[-1] = k
            continue
        out.append(k)
    return [float(yb[k]) for k in out]


FRONTALIS = {m: 1.0 for m in MUSCLES if m.startswith("frontalis")}


def test_regions_and_field_contract():
    V, F, N, lm, regions = fitted()
    assert set(regions) == set(REGION_NAMES)
    count = np.zeros(len(V), dtype=int)
    for r in regions.values():
        k = len(r.indices)
        assert k > 50, r.name
        assert np.all(np.diff(r.indices) > 0), f"{r.name} indices not sorted unique"
        for arr in (r.v, r.rest_offset, r.target_lo, r.target_hi, r.weight):
            assert arr.shape == (k,) and np.all(np.isfinite(arr))
        assert r.normal.shape == (k, 3) and r.shift.shape == (k, 3)
        np.testing.assert_allclose(np.linalg.norm(r.normal, axis=1), 1.0, atol=1e-9)
        assert r.v.min() >= 0.0 and r.v.max() <= 1.0
        assert set(r.drivers) <= set(MUSCLES) and r.drivers
        count[r.indices] += 1
    assert count.max() <= 2


def test_forehead_has_furrows_at_full_frontalis_and_none_at_rest():
    V, F, N, lm, regions = fitted()
    top = lm["forehead_top"][1]
    rng = (lm["brow_inner_left"][1], top)
    off, _ = _offsets(regions, FRONTALIS, V, N)
    furrows = _furrows(V, off, y_range=rng)
    assert len(furrows) >= 2, furrows
    gaps = np.diff(furrows)
    assert np.all((gaps > 0.006) & (gaps < 0.016)), gaps  # roughly 8-15 mm apart
    assert 0.0004 < -off.min() < 0.0013  # up to about 1 mm deep
    off0, D0 = _offsets(regions, {m: 0.0 for m in FRONTALIS}, V, N)
    assert np.abs(D0).max() == 0.0
    assert _furrows(V, off0, y_range=rng) == []


def test_frontalis_moves_only_forehead_regions():
    V, F, N, lm, regions = fitted()
    _, D = _offsets(regions, FRONTALIS, V, N)
    moved = np.linalg.norm(D, axis=1) > 0
    assert moved.any()
    assert not moved[V[:, 1] < lm["brow_inner_left"][1] - 0.005].any()


@pytest.mark.parametrize("which", ["synthetic", "canonical"])
def test_offset_at_region_border_is_below_two_percent(which):
    V, F, N, lm, regions = fitted(which)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    for r in regions.values():
        inside = np.zeros(len(V), dtype=bool)
        inside[r.indices] = True
        border = np.unique(e[inside[e[:, 0]] & ~inside[e[:, 1]], 0])
        mag = np.zeros(len(V))
        mag[r.indices] = np.linalg.norm(r.displacement(), axis=1)
        assert border.size > 0, r.name
        assert mag[border].max() <= 0.02 * mag.max(), (r.name, mag[border].max(), mag.max())


def test_left_and_right_regions_mirror():
    V, F, N, lm, regions = fitted()
    # the synthetic grid is symmetric in x: find each vertex's mirror
    key = {(round(x * 1e7), round(y * 1e7)): i for i, (x, y, _) in enumerate(V)}
    mirror = np.array([key[(round(-x * 1e7), round(y * 1e7))] for x, y, _ in V])
    for name in REGION_NAMES:
        if not name.endswith("_left"):
            continue
        a, b = regions[name], regions[mirror_name(name)]
        np.testing.assert_array_equal(np.sort(mirror[a.indices]), b.indices)
        Da, Db = np.zeros_like(V), np.zeros_like(V)
        Da[a.indices], Db[b.indices] = a.displacement(), b.displacement()
        np.testing.assert_allclose(Da[mirror] * [-1, 1, 1], Db, atol=1e-9)
        assert {mirror_name(m): w for m, w in a.drivers.items()} == b.drivers


def test_region_sizes():
    V, F, N, lm, regions = fitted()
    depth = {n: -np.min(np.sum(r.displacement() * r.normal, axis=1)) for n, r in regions.items()}
    assert 0.0005 < depth["forehead_left"] <= 0.0011
    assert 0.0005 < depth["glabella"] <= 0.001
    assert 0.0002 < depth["crows_feet_left"] <= 0.0005
    assert 0.0008 < depth["nasolabial_left"] <= 0.0012
    r = regions["nasolabial_left"]
    off = np.sum(r.displacement() * r.normal, axis=1)
    assert 0.0015 <= off.max() - off.min() <= 0.0021  # a fold: cheek bulge to furrow
    assert 0.0001 < depth["bunny_left"] <= 0.00045
    # the forehead skin slides up (about a millimetre on top of the frontalis' own lift), the
    # lower lines more: compressed
    fl = regions["forehead_left"]
    sh = fl.shift
    assert 0.0006 < sh[:, 1].max() < 0.0015
    line = np.abs(V[fl.indices, 0]) < 1e-6  # the midline column of the grid
    y, up = V[fl.indices[line], 1], sh[line, 1]
    order = np.argsort(y)
    y, up = y[order], up[order]
    peak = int(np.argmax(up))
    assert peak < 0.4 * len(up)  # the slide peaks low on the forehead ...
    assert np.all(np.diff(up[peak:]) <= 1e-12)  # ... and falls off above: spacing compressed
    assert up[-1] < 0.1 * up[peak]


def test_n_s_changes_the_fold_and_n_t_the_timing():
    V, F, N, lm, regions = fitted()
    r = regions["forehead_left"]
    d0, d1 = r.displacement(0.0), r.displacement(2.0)
    assert np.abs(d0 - d1).max() > 1e-4
    assert np.abs(r.displacement(-0.5) - d0).max() > 1e-4
    assert r.time_weight(0.5, 0.0) == pytest.approx(0.5)
    assert r.time_weight(0.5) < 0.45  # default: folds form late, once the skin is compressed
    assert r.time_weight(0.5, 2.0) > 0.65
    assert r.time_weight(1.0) == pytest.approx(1.0) and r.time_weight(0.0) == 0.0


def test_params_and_scale_change_sizes():
    V, F, N, lm, _ = fitted()
    base = fit_wrinkle_regions(V, F, N, lm, params={"forehead": {"depth": 0.002}, "bunny": {"enabled": False}})
    names = [r.name for r in base]
    assert "bunny_left" not in names and "forehead_left" in names
    fh = base[names.index("forehead_left")]
    assert -np.min(np.sum(fh.displacement() * fh.normal, axis=1)) > 0.0015
    big = fit_wrinkle_regions(V, F, N, lm, scale=1.5, params=WrinkleParams())
    g = {r.name: r for r in big}["glabella"]
    assert -np.min(np.sum(g.displacement() * g.normal, axis=1)) > 0.0008


def test_canonical_face_gets_wrinkles():
    V, F, N, lm, regions = fitted("canonical")
    assert set(regions) == set(REGION_NAMES)
    off, _ = _offsets(regions, FRONTALIS, V, N)
    fh = np.union1d(regions["forehead_left"].indices, regions["forehead_right"].indices)
    assert np.abs(off[fh]).max() >= 0.0003
    furrows = _furrows(V, off, y_range=(lm["brow_inner_left"][1], lm["forehead_top"][1]))
    assert len(furrows) >= 2, furrows


def _bad(**kw):
    V, F, N, lm, _ = fitted()
    args = {"vertices": V, "faces": F, "normals": N, "landmarks": lm}
    args.update(kw)
    return args


@pytest.mark.parametrize("change, error", [
    ({"landmarks": {}}, LandmarkError),
    ("drop_glabella", LandmarkError),
    ("nan_landmark", LandmarkError),
    ({"landmarks": [1, 2, 3]}, LandmarkError),
    ("nan_vertex", MeshError),
    ("short_normals", MeshError),
    ("zero_normal", MeshError),
    ("bad_face", MeshError),
])  # fmt: skip
def test_bad_input_raises(change, error):
    args = _bad()
    if isinstance(change, dict):
        args.update(change)
    elif change == "drop_glabella":
        args["landmarks"] = {k: v for k, v in args["landmarks"].items() if k != "glabella"}
    elif change == "nan_landmark":
        args["landmarks"] = dict(args["landmarks"], chin=np.array([0.0, np.nan, 0.0]))
    elif change == "nan_vertex":
        v = args["vertices"].copy()
        v[5, 1] = np.inf
        args["vertices"] = v
    elif change == "short_normals":
        args["normals"] = args["normals"][:-1]
    elif change == "zero_normal":
        n = args["normals"].copy()
        n[3] = 0.0
        args["normals"] = n
    elif change == "bad_face":
        f = args["faces"].copy()
        f[0, 0] = len(args["vertices"])
        args["faces"] = f
    with pytest.raises(error):
        fit_wrinkle_regions(args["vertices"], args["faces"], args["normals"], args["landmarks"])


@pytest.mark.parametrize("kw", [
    {"scale": 0.0}, {"scale": float("nan")}, {"scale": "big"},
    {"params": {"forehead": {"depth": -1.0}}}, {"params": {"cheeks": {}}},
    {"params": {"forehead": {"colour": 1}}}, {"params": {"glabella": {"n_s": -2.0}}},
    {"params": {"forehead": {"order": 0}}}, {"params": 3},
])  # fmt: skip
def test_bad_options_raise(kw):
    V, F, N, lm, _ = fitted()
    with pytest.raises(ShiwaError):
        fit_wrinkle_regions(V, F, N, lm, **kw)


def test_required_landmarks_are_the_canonical_names():
    if not DATA.is_dir():
        pytest.skip(f"canonical face data not found at {DATA}")
    spec = json.loads((DATA / "landmarks.json").read_text())["landmarks"]
    assert set(REQUIRED_LANDMARKS) == set(spec)


@pytest.mark.parametrize("times", [(), (0.0, 1.5), (float("nan"),)])
def test_fig9_rejects_bad_times(times, tmp_path):
    from shiwa.rig.wrinkle_figure import fig9

    with pytest.raises(ShiwaError):
        fig9(tmp_path / "fig9.png", times=times)
    assert not (tmp_path / "fig9.png").exists()


def test_midline_profile_shows_the_forehead_folds():
    from shiwa.rig.wrinkle_figure import midline_profile

    V, F, N, lm, regions = fitted()
    _, D = _offsets(regions, FRONTALIS, V, N)
    y, off = midline_profile(V, V + D, N, lm)
    assert np.all(np.diff(y) > 0)
    assert off.min() < -0.0005 and off.max() > 0.0002
    y0, off0 = midline_profile(V, V, N, lm)
    np.testing.assert_array_equal(off0, 0.0)


def test_built_in_head_gets_wrinkles_where_people_have_them():
    try:
        from shiwa.head.builtin import builtin_head
    except ImportError as exc:  # the head is a separate module of the rig
        pytest.skip(f"built-in head unavailable: {exc}")
    head = builtin_head("low")
    V, F, lm = head.vertices, head.faces, head.landmarks
    N = vertex_normals(V, F)
    regions = {r.name: r for r in fit_wrinkle_regions(V, F, N, lm)}
    assert set(regions) == set(REGION_NAMES)
    count = np.zeros(len(V), dtype=int)
    for r in regions.values():
        count[r.indices] += 1
        assert len(r.indices) > 30, r.name
    assert count.max() <= 2
    # nothing on the eyeballs, and each region on its side of the face
    for part in ("eyeball_left", "eyeball_right"):
        if part in head.parts:
            for r in regions.values():
                assert not np.isin(r.indices, head.parts[part]).any() or np.abs(
                    r.displacement()[np.isin(r.indices, head.parts[part])]).max() == 0.0, (r.name, part)
    for name, r in regions.items():
        moved = r.indices[np.linalg.norm(r.displacement(), axis=1) > 1e-6]
        if name.startswith("forehead"):  # the halves cross-fade over the midline
            assert np.all(V[moved, 0] * (1 if name.endswith("left") else -1) > -0.012), name
            continue
        if name.endswith("_left"):
            assert np.mean(V[moved, 0] > 0) > 0.95, name
        if name.endswith("_right"):
            assert np.mean(V[moved, 0] < 0) > 0.95, name
    fh = regions["forehead_left"]
    moved = fh.indices[np.linalg.norm(fh.displacement(), axis=1) > 1e-6]
    assert V[moved, 1].min() > lm["brow_inner_left"][1] - 0.002
    assert V[moved, 1].max() < lm["forehead_top"][1] + 0.002
    cf = regions["crows_feet_left"]
    moved = cf.indices[np.linalg.norm(cf.displacement(), axis=1) > 1e-6]
    assert V[moved, 0].min() > lm["eye_outer_left"][0] - 0.003  # lateral of the eye corner


def test_fig9_shows_the_furrows_forming(tmp_path):
    try:
        from shiwa.rig.build import default_rig
    except ImportError as exc:
        pytest.skip(f"face rig unavailable: {exc}")
    from shiwa.rig.wrinkle_figure import fig9, fig9_frames

    rig = default_rig("low")
    images, profiles = fig9_frames(rig, (0.0, 1.0), size=(160, 104))
    assert images[0].shape == (104, 160, 3)
    assert np.abs(images[1].astype(int) - images[0].astype(int)).mean() > 1.0  # the forehead changed
    (y0, off0), (y1, off1) = profiles
    assert np.abs(off0).max() == 0.0
    assert off1.min() < 0.0 < off1.max() and np.ptp(off1) > 0.0003  # folds at full activation
    path = fig9(tmp_path / "fig9.png", rig=rig, times=(0.0, 0.5, 1.0), size=(160, 104))
    from PIL import Image

    with Image.open(path) as im:
        a = np.asarray(im.convert("RGB"))
    assert a.shape[1] > 300 and a.std() > 10


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.7, 1.4))
def test_any_plausible_face_gives_finite_bounded_fields(seed, scale):
    """Landmarks moved by up to 3 mm and sizes scaled: fields stay finite, two slots per
    vertex, offsets bounded by the sizes, and zero at the borders."""
    V, F, N, lm, _ = fitted()
    rng = np.random.default_rng(seed)
    moved = {k: p + rng.uniform(-0.003, 0.003, 3) * [1, 1, 0.3] for k, p in lm.items()}
    regions = fit_wrinkle_regions(V, F, N, moved, scale=scale)
    assert len(regions) >= 7
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    count = np.zeros(len(V), dtype=int)
    for r in regions:
        D = r.displacement()
        assert np.all(np.isfinite(D))
        assert np.abs(np.sum(D * r.normal, axis=1)).max() <= 0.0012 * scale * 1.05
        count[r.indices] += 1
        inside = np.zeros(len(V), dtype=bool)
        inside[r.indices] = True
        border = np.unique(e[inside[e[:, 0]] & ~inside[e[:, 1]], 0])
        mag = np.zeros(len(V))
        mag[r.indices] = np.linalg.norm(D, axis=1)
        assert mag[border].max() <= 0.02 * mag.max(), r.name
    assert count.max() <= 2
