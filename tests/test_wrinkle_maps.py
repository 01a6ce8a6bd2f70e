"""Wrinkle maps baked from the homotopy: the decoded normal against the folded mesh's where the
mesh is fine, the same map from a coarse mesh, masks, packing, the texel raster, the built-in
head's UV layout."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.head.builtin import builtin_head
from shiwa.mesh import vertex_normals
from shiwa.rig.landmarks import TYPICAL_EYE_DISTANCE
from shiwa.rig.texels import fill_gaps, rasterize
from shiwa.rig.wrinkle_maps import bake_wrinkle_maps, decode_normals, encode_normals, pack, tangent_frames
from shiwa.rig.wrinkles import fit_wrinkle_regions

FINE_REGIONS = ("forehead_left", "glabella", "nasolabial_left", "bunny_left")


def _scale(lm):
    d = np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                       - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"]))
    return float(d) / TYPICAL_EYE_DISTANCE


def _baked(quality, names, size):
    head = builtin_head(quality)
    lm = head.landmarks
    normals = vertex_normals(head.vertices, head.faces)
    fields = fit_wrinkle_regions(head.vertices, head.faces, normals, lm, scale=_scale(lm))
    fields = [f for f in fields if f.name in names]
    maps = bake_wrinkle_maps(head.vertices, head.faces, head.uv, lm, fields, size=size, scale=_scale(lm))
    return head, fields, maps


@pytest.fixture(scope="module")
def fine():
    return _baked("high", FINE_REGIONS, 1024)


@pytest.fixture(scope="module")
def coarse():
    return _baked("low", ("forehead_left", "crows_feet_left", "glabella"), 512)


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def test_decoded_normal_matches_the_folded_mesh_where_it_is_fine(fine):
    """The built-in "high" head (under 1 mm between vertices in the wrinkle areas): each
    region's map at weight 1, decoded from its 8 bits through the rest tangent frame, agrees
    with the vertex normals of the mesh moved by the region's D(n_s), interpolated at the texel:
    median <= 1 degree, 95th percentile <= 3 degrees, while the fold itself tilts the normal by
    up to 13-35 degrees (95th percentile) there."""
    head, fields, maps = fine
    rest_n = vertex_normals(head.vertices, head.faces)
    for field, region in zip(fields, maps.regions):
        assert field.name == region.name
        x = head.vertices.copy()
        x[field.indices] += field.displacement()
        folded = vertex_normals(x, head.faces)
        sel = region.mask > 0
        assert sel.sum() > 1000, field.name
        t, b, n, _ = tangent_frames(head.vertices, head.faces, head.uv, maps.texels, sel, rest_n)
        ts = decode_normals(encode_normals(region.normal[sel]))
        world = ts[:, :1] * t + ts[:, 1:2] * b + ts[:, 2:] * n
        mesh = maps.texels.interpolate(head.faces, folded, sel)
        mesh /= np.linalg.norm(mesh, axis=1, keepdims=True)
        err = _angles(world, mesh)
        tilt = np.degrees(np.arccos(np.clip(ts[:, 2], -1, 1)))
        assert np.percentile(tilt, 95) > 10.0, field.name  # the map holds a fold worth comparing
        assert np.median(err) <= 1.0, (field.name, np.median(err))
        assert np.percentile(err, 95) <= 3.0, (field.name, np.percentile(err, 95))


def test_a_coarse_mesh_gets_the_fine_fold(coarse):
    """The map samples the homotopy per texel, not the mesh: the "low" head (7-9 mm between
    vertices) gets the forehead lines and crow's feet (0.45 mm deep) the "high" head gets,
    within 1 degree (median) and 5 (95th percentile), at 512 texels."""
    _, _, low = coarse
    _, _, high = _baked("high", ("forehead_left", "crows_feet_left"), 512)
    for name in ("forehead_left", "crows_feet_left"):
        a, b = low.region(name), high.region(name)
        both = (a.mask > 0) & (b.mask > 0)
        assert both.sum() > 0.9 * (b.mask > 0).sum()
        err = _angles(a.normal[both], b.normal[both])
        assert np.median(err) <= 1.0 and np.percentile(err, 95) <= 5.0, (name, np.percentile(err, [50, 95]))
        assert np.percentile(np.degrees(np.arccos(np.clip(a.normal[both][:, 2], -1, 1))), 95) > 10.0


def test_masks_are_zero_outside_their_region(coarse):
    """A mask is 0 wherever the texel's triangle has a vertex outside the region or the chart's
    window is 0 there; the normal map is flat wherever the mask is 0."""
    head, fields, maps = coarse
    rest_n = vertex_normals(head.vertices, head.faces)
    from shiwa.rig.charts import build_charts
    from shiwa.rig.wrinkles import WrinkleParams, check_landmarks

    charts = {c.name: c for c, _ in build_charts(head.vertices, rest_n, check_landmarks(head.landmarks),
                                                 WrinkleParams(), _scale(head.landmarks))}
    tex = maps.texels
    for field, region in zip(fields, maps.regions):
        member = np.zeros(len(head.vertices), dtype=bool)
        member[field.indices] = True
        inside = tex.covered & member[head.faces][np.maximum(tex.face, 0)].all(axis=-1)
        assert (region.mask[~inside] == 0).all(), field.name
        assert region.mask[inside].max() == 1.0
        x = tex.interpolate(head.faces, head.vertices, inside)
        n = tex.interpolate(head.faces, rest_n, inside)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        window = charts[field.name].window(x, n)
        assert (region.mask[inside][window == 0] == 0).all()
        assert (region.mask[inside][window > 0] == 1).all()
        off = region.mask == 0
        assert np.array_equal(region.normal[off], np.broadcast_to([0.0, 0.0, 1.0], (int(off.sum()), 3)))
        assert (region.height[off] == 0).all()


def test_packing_keeps_regions_apart(coarse):
    """Regions sharing a normal map have masks at least two texels apart; each mask sits in its
    channel; the maps decode to the regions' normals within the 8-bit step."""
    _, fields, maps = coarse
    packed = pack(maps)
    assert [e["region"] for e in packed.entries] == [f.name for f in fields]
    for i, e in enumerate(packed.entries):
        m, c = e["mask"]
        assert (m, c) == (i // 4, i % 4)
        assert np.array_equal(packed.masks[m, ..., c] > 0, maps.regions[i].mask > 0)
        on = maps.regions[i].mask > 0
        err = _angles(decode_normals(packed.normals[e["normal"]][on]), maps.regions[i].normal[on])
        assert err.max() < 0.8
        assert e["drivers"] == dict(fields[i].drivers)
    from scipy.ndimage import binary_dilation

    for k in range(len(packed.normals)):
        members = [i for i, e in enumerate(packed.entries) if e["normal"] == k]
        for i in members:
            for j in members:
                if i < j:
                    grown = binary_dilation(maps.regions[i].mask > 0, iterations=1)
                    assert not (grown & (maps.regions[j].mask > 0)).any()
    # forehead_left and glabella overlap on the low head or not: either way one map per
    # overlapping pair at least
    assert 1 <= len(packed.normals) <= len(fields)


def test_rasterize_covers_triangles_with_their_barycentrics():
    """Two triangles splitting the square: every texel centre covered, by the right one, with
    weights reproducing its UV."""
    uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], dtype=float)
    tex = rasterize(uv, 16)
    assert tex.covered.all()
    rows, cols = np.mgrid[0:16, 0:16]
    u, v = (cols + 0.5) / 16, 1.0 - (rows + 0.5) / 16
    assert np.array_equal(tex.face == 0, u > v)
    back = np.einsum("rck,rckd->rcd", tex.bary, uv[tex.face])
    np.testing.assert_allclose(back[..., 0], u, atol=1e-12)
    np.testing.assert_allclose(back[..., 1], v, atol=1e-12)
    img = np.where(tex.face == 0, 1.0, 0.0)
    part = tex.face == 0
    filled = fill_gaps(img, part)
    assert (filled == 1.0).all()


def test_bad_inputs_are_refused():
    with pytest.raises(ShiwaError, match="texture size"):
        rasterize(np.zeros((1, 3, 2)), 4)
    with pytest.raises(ShiwaError, match="corner UVs"):
        rasterize(np.zeros((1, 2, 2)), 64)
    head = builtin_head("low")
    with pytest.raises(ShiwaError, match="corner UVs of shape"):
        bake_wrinkle_maps(head.vertices, head.faces, head.uv[:-1], head.landmarks, [], size=64)


def test_builtin_head_uv_layout():
    """Every skin triangle keeps its orientation in UV (no folds), the layout stays in the unit
    square, and on the forehead a 1024 texel is 0.32 mm to 0.45 mm of skin."""
    head = builtin_head("low")
    uv = head.uv
    assert uv.shape == head.faces.shape + (2,) and uv.min() >= 0.0 and uv.max() <= 1.0
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    skin = np.zeros(len(head.vertices), dtype=bool)
    skin[head.parts["skin"]] = True
    skin[head.parts["mouth_inner"]] = False
    on_skin = skin[head.faces].all(axis=1)
    assert (area[on_skin] > 0).all()
    lm = head.landmarks
    tex = rasterize(uv, 1024)
    forehead = np.zeros(len(head.faces), dtype=bool)
    c = head.vertices[head.faces].mean(axis=1)
    forehead[(np.abs(c[:, 0]) < 0.03) & (c[:, 1] > lm["glabella"][1] + 0.01) & (c[:, 1] < lm["forehead_top"][1])
             & (c[:, 2] > 0.05)] = True
    sel = tex.covered & forehead[np.maximum(tex.face, 0)]
    _, _, _, jac = tangent_frames(head.vertices, head.faces, uv, tex, sel, vertex_normals(head.vertices, head.faces))
    texel_mm = np.linalg.norm(jac, axis=1) / 1024 * 1000  # (k, 2): across and up
    assert texel_mm.max() <= 0.45, texel_mm.max()
