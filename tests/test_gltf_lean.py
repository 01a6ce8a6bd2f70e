"""The lean file: positions and morph deltas as normalised shorts on a grid (KHR_mesh_quantization)
undone by the inverse bind matrices or the node transform, rows that round to nothing left
out, and with --compress the triangles in vertex-cache order."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_read import read_accessor
from test_gltf import errors_of, node_dir, three_load, validate, _play  # noqa: F401  (fixture and helpers)
from test_gltf_normals import FPS, PEAKS

from shiwa.anim.timeline import demo_timeline
from shiwa.errors import ExportError, ShiwaError
from shiwa.export.gltf import EXTENSION, export_gltf
from shiwa.export.gltf_buffer import cache_order
from shiwa.export.gltf_quantize import MAX_ERROR_M, SHORT_ERROR_M, position_grid
from shiwa.export.layout import vertex_layout
from shiwa.export.samples import evaluate_sample, samples_from
from gltf_rig import tiny_runtime, tiny_samples


@pytest.fixture(scope="module")
def builtin_low():
    from shiwa.rig.build import default_rig

    return default_rig("low")


def test_grid_known_answers():
    rest = np.array([[-0.1, -0.2, 0.0], [0.1, 0.2, 0.05]])
    g = position_grid(rest, 0.01)
    np.testing.assert_allclose(g.offset, [0.0, 0.0, 0.025])
    assert g.step == pytest.approx(2 * SHORT_ERROR_M)  # the head fits: the 10 um step
    q = g.positions(rest)
    np.testing.assert_array_equal(q, [[-10000, -20000, -2500], [10000, 20000, 2500]])
    back = g.matrix() @ np.column_stack([q / 32767.0, np.ones(2)]).T
    np.testing.assert_allclose(back[:3].T, rest, atol=SHORT_ERROR_M)
    np.testing.assert_array_equal(g.deltas(np.array([[1e-5, -2e-5, 4e-6]])), [[1, -2, 0]])
    wide = position_grid(rest * 2.5, 0.0)  # 0.5 m from the centre: a coarser step, still within bound
    assert 2 * SHORT_ERROR_M < wide.step <= 2 * MAX_ERROR_M
    assert position_grid(rest * 4, 0.0) is None  # 0.8 m: the step would put the error past 0.01 mm


def test_cache_order_keeps_every_triangle_and_its_winding():
    pytest.importorskip("meshopt", reason="the meshopt package (shiwa[compress]) is not installed")
    from shiwa.head.builtin import builtin_head

    faces = np.asarray(builtin_head("low").faces, dtype=np.int64)
    got = cache_order(faces)
    assert got.shape == faces.shape and not np.array_equal(got, faces)

    def canonical(f):  # each triangle rotated so its smallest index comes first (winding kept)
        r = np.argmin(f, axis=1)
        rows = np.stack([np.take_along_axis(f, ((r + k) % 3)[:, None], axis=1)[:, 0] for k in range(3)], axis=1)
        return rows[np.lexsort(rows.T[::-1])]

    np.testing.assert_array_equal(canonical(got), canonical(faces))


def test_numpy_player_dequantises_through_the_inverse_bind_matrices(tmp_path):
    """A spec-following player (positions de-normalised, morphs added, skinned by node x IBM)
    gives shiwa's vertices within the grid's rounding (rest and each delta within 5 um)."""
    rt = tiny_runtime()
    samples = tiny_samples()
    path = export_gltf(rt, tmp_path / "q.glb", animation=samples, positions="int16", viewer_data=False)
    plain = export_gltf(rt, tmp_path / "f.glb", animation=samples)
    for got, want, s in zip(_play(path), _play(plain), samples):
        bound = SHORT_ERROR_M * (1.0 + 2.0 * len(rt.muscles) + len(rt.wrinkles)) * np.sqrt(3)
        assert np.abs(got - evaluate_sample(rt, s)).max() < bound
        assert np.abs(got - want).max() < bound
    assert path.stat().st_size < plain.stat().st_size


def _bytes_but_images(path) -> int:
    """The file's size less its embedded images' (PNG textures, which neither the grid nor
    meshopt touches)."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    views = {im.bufferView for im in g.images if im.bufferView is not None}
    return path.stat().st_size - sum(g.bufferViews[v].byteLength for v in views)


def test_lean_demo_file_validates_and_plays_in_three(builtin_low, node_dir, tmp_path):
    """The built-in head's demo, lean and lean + compressed: 0 errors, 0 warnings, no unused
    accessor; three.js' frames at the demo's peaks within 0.05 mm of shiwa's."""
    timeline = demo_timeline()
    lean = export_gltf(builtin_low, tmp_path / "lean.glb", animation=timeline, fps=FPS, positions="int16", viewer_data=False)
    plain = export_gltf(builtin_low, tmp_path / "plain.glb", animation=timeline, fps=FPS)
    assert _bytes_but_images(lean) < 0.8 * _bytes_but_images(plain)
    files = [lean]
    if _has_meshopt():
        files.append(export_gltf(builtin_low, tmp_path / "z.glb", animation=timeline, fps=FPS, positions="int16",
                                 viewer_data=False, compress=True))
        assert _bytes_but_images(files[1]) < 0.4 * _bytes_but_images(plain)
    samples = samples_from(timeline, fps=FPS)
    src = vertex_layout(builtin_low).source
    times = ",".join(map(repr, PEAKS.values()))
    for path in files:
        report = validate(node_dir, path)
        assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
        unused = [m["pointer"] for m in report["issues"]["messages"] if m["code"] == "UNUSED_OBJECT"]
        assert not [p for p in unused if p.startswith("/accessors")], unused
        r = three_load(node_dir, path, times=times)
        for pos, t in zip(r["positions"], PEAKS.values()):
            ref = evaluate_sample(builtin_low.runtime, samples[int(round(t * FPS))])[src]
            assert np.abs(pos - ref).max() < 5e-5


def test_lean_arkit_file_scales_the_node(builtin_low, node_dir, tmp_path):
    """Without a skin the grid goes into the mesh node's translation and scale."""
    import pygltflib

    path = export_gltf(builtin_low, tmp_path / "arkit.glb", targets="arkit", positions="int16", viewer_data=False)
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    g = pygltflib.GLTF2().load(str(path))
    grid = g.extensions[EXTENSION]["vertices"]["grid"]
    assert g.nodes[0].scale == [grid["scale"]] * 3 and g.nodes[0].translation == grid["offset"]
    blob = g.binary_blob()
    prim = g.meshes[0].primitives[0]
    rest = np.asarray(grid["offset"]) + grid["scale"] * read_accessor(g, blob, prim.attributes.POSITION)
    src = vertex_layout(builtin_low).source
    np.testing.assert_allclose(rest, builtin_low.runtime.rest_vertices[src], atol=SHORT_ERROR_M * 1.0001)
    jaw = grid["scale"] * read_accessor(g, blob, prim.targets[g.meshes[0].extras["targetNames"].index("jawOpen")]["POSITION"])
    want = np.asarray(builtin_low.evaluate({"jawOpen": 1.0}), dtype=np.float64)[src] - builtin_low.runtime.rest_vertices[src]
    assert np.abs(jaw - want).max() <= 2 * SHORT_ERROR_M
    r = three_load(node_dir, path, times="0")
    np.testing.assert_allclose(r["positions"][0], builtin_low.runtime.rest_vertices[src], atol=2 * SHORT_ERROR_M)


def test_bad_position_coding_raises(tmp_path):
    rt = tiny_runtime()
    with pytest.raises(ExportError, match="positions among"):
        export_gltf(rt, tmp_path / "x.glb", positions="int8")
    with pytest.raises(ShiwaError, match="viewer_data=False"):
        export_gltf(rt, tmp_path / "x.glb", positions="int16")


def _has_meshopt() -> bool:
    try:
        import meshopt  # noqa: F401
    except ImportError:
        return False
    return True


def test_cli_lean_flag(tmp_path, monkeypatch):
    """``shiwa export --lean``: the grid recorded, no viewer data, shorts in the file."""
    import pygltflib

    from shiwa import cli
    from shiwa.export import cli as export_cli

    monkeypatch.setattr(export_cli, "rig_from_args", lambda mesh, landmarks, quality=None: tiny_runtime())
    assert cli.main(["export", "--out", str(tmp_path / "l.glb"), "--lean"]) == 0
    assert cli.main(["export", "--out", str(tmp_path / "f.glb")]) == 0
    lean, full = (pygltflib.GLTF2().load(str(tmp_path / n)) for n in ("l.glb", "f.glb"))
    assert "grid" in lean.extensions[EXTENSION]["vertices"] and "grid" not in full.extensions[EXTENSION]["vertices"]
    position = lean.accessors[lean.meshes[0].primitives[0].attributes.POSITION]
    assert position.componentType == 5122 and position.normalized
    assert all("accessors" not in w for w in lean.extensions[EXTENSION]["wrinkles"])
    assert all("accessors" in w for w in full.extensions[EXTENSION]["wrinkles"])


def test_lean_compressed_file_shades_as_shiwa_at_the_holds(builtin_low, node_dir, tmp_path):
    """The lean file compressed (float32 NORMAL deltas through the EXPONENTIAL filter within half
    a byte step): three.js' normals at the demo's holds still within p95 5 / max 15 degrees."""
    pytest.importorskip("meshopt", reason="the meshopt encoder (shiwa[compress]) is not installed")
    from test_gltf_normals import _check, shading_angles

    angles = shading_angles(builtin_low, node_dir, tmp_path, positions="int16", viewer_data=False, compress=True)
    _check(angles)
    assert max(np.percentile(a, 95) for fam in angles.values() for a in fam.values() if a.size) < 2.0
