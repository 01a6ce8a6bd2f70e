"""A stock glTF player's shading normals (three.js under Node, morph normals on) against
shiwa's exact ones, on the wrinkles, at the demo's peak frames; and the ARKit target set."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from canonical import canonical_face
from test_gltf import node_dir, validate, errors_of  # noqa: F401  (fixture and helpers)

from shiwa.anim.timeline import demo_timeline
from shiwa.export.gltf import export_gltf
from shiwa.export.layout import vertex_layout

FPS = 30.0
PEAKS = {"surprise": 2.0, "anger": 3.8, "happiness": 5.6}  # s: the demo's holds (anim/timeline.py)
# s: between them: rising from neutral, surprise -> anger (0.31 / 0.69), anger -> happiness
BETWEEN = {"onset": 1.0, "surprise-anger": 3.0, "anger-happiness": 4.7}
WRINKLES = ("forehead", "glabella", "crows_feet")
P95_DEG, MAX_DEG = 5.0, 15.0  # the player's normal vs shiwa's, over the wrinkle regions' vertices


def player_normals(node: Path, path: Path, times: list[float], tmp: Path) -> np.ndarray:
    """(T, N, 3) three.js' shading normals at ``times`` of the first clip (load.mjs --normals)."""
    out, nrm = tmp / "r.json", tmp / "n.bin"
    subprocess.run(["node", str(node / "load.mjs"), str(path), "--times", ",".join(map(repr, times)),
                    "--out", str(out), "--bin", str(tmp / "p.bin"), "--normals", str(nrm)], check=True)
    return np.fromfile(nrm, dtype=np.float32).reshape(len(times), -1, 3).astype(np.float64)


def shading_angles(rig, node: Path, tmp: Path, peaks=PEAKS, **options) -> dict[str, dict[str, np.ndarray]]:
    """Per peak, per wrinkle family: the angles (degrees) between three.js' normal and shiwa's
    ``evaluate_with_normals`` at the family's region vertices (the demo exported with
    ``export_gltf``'s ``options``)."""
    path = export_gltf(rig, tmp / "demo.glb", animation=demo_timeline(), fps=FPS, **options)
    frames = demo_timeline().sample(FPS)
    src = vertex_layout(rig).source
    got = player_normals(node, path, list(peaks.values()), tmp)
    out = {}
    for k, (peak, t) in enumerate(peaks.items()):
        f = frames[int(round(t * FPS))]
        _, want = rig.evaluate_with_normals(f.controls, n_s=f.n_s, n_t=f.n_t, head=f.head)
        want = np.asarray(want, dtype=np.float64)[src]
        cos = np.clip(np.einsum("ij,ij->i", got[k], want / np.linalg.norm(want, axis=1, keepdims=True)), -1, 1)
        angle = np.degrees(np.arccos(cos))
        fam = {}
        for family in WRINKLES:
            mask = np.zeros(len(rig.rest_vertices), dtype=bool)
            for w in rig.runtime.wrinkles:
                if w.name.startswith(family):
                    mask[w.indices] = True
            fam[family] = angle[mask[src]]
        out[peak] = fam
    return out


@pytest.fixture(scope="module")
def builtin_low():
    from shiwa.rig.build import default_rig

    return default_rig("low")


def _check(angles):
    for peak, fam in angles.items():
        for family, a in fam.items():
            if a.size == 0:
                continue
            assert np.percentile(a, 95) <= P95_DEG, (peak, family, np.percentile(a, 95))
            assert a.max() <= MAX_DEG, (peak, family, a.max())


def test_three_shading_normals_follow_shiwa_on_the_builtin_head(builtin_low, node_dir, tmp_path):
    _check(shading_angles(builtin_low, node_dir, tmp_path))


def test_three_shading_normals_between_the_holds(builtin_low, node_dir, tmp_path):
    """Between the holds too (a preset rising, two presets mixed: the pair correctives)."""
    _check(shading_angles(builtin_low, node_dir, tmp_path, peaks=BETWEEN))


def test_three_shading_normals_follow_shiwa_on_the_canonical_face(node_dir, tmp_path):
    from shiwa.rig.build import build_rig

    v, f, lm = canonical_face()
    _check(shading_angles(build_rig((v, f), lm, quality="low"), node_dir, tmp_path))


def test_arkit_targets_are_the_rig_at_each_control(builtin_low, node_dir, tmp_path):
    """52 targets named exactly as ARKit's, each the rig's skinned response at 1 (1e-5 m),
    no skin; the file validates clean and three.js sees the names."""
    import pygltflib
    from gltf_read import read_accessor

    from shiwa.runtime.controls import ARKIT_BLENDSHAPES

    rig = builtin_low
    path = export_gltf(rig, tmp_path / "arkit.glb", targets="arkit")
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    assert g.meshes[0].extras["targetNames"] == list(ARKIT_BLENDSHAPES) and len(ARKIT_BLENDSHAPES) == 52
    assert g.skins == [] and g.nodes[0].skin is None
    prim = g.meshes[0].primitives[0]
    rest = read_accessor(g, blob, prim.attributes.POSITION)
    src = vertex_layout(rig).source
    moved = 0
    for name, t in zip(ARKIT_BLENDSHAPES, prim.targets):
        want = np.asarray(rig.evaluate({name: 1.0}), dtype=np.float64)[src]
        got = rest + read_accessor(g, blob, t["POSITION"])
        assert np.abs(got - want).max() < 1e-5, name
        moved += np.abs(want - rest).max() > 1e-4
    assert moved >= 40  # the set is not empty shapes: most controls move the face by > 0.1 mm
    r = json.loads(subprocess.run(["node", str(node_dir / "load.mjs"), str(path), "--times", "0"],
                                  capture_output=True, text=True, check=True).stdout)
    assert r["targetNames"] == list(ARKIT_BLENDSHAPES)


def test_compressed_file_loads_in_three_as_the_plain_one(builtin_low, node_dir, tmp_path):
    """EXT_meshopt_compression: smaller, still validating, and three.js (MeshoptDecoder)
    plays it to the uncompressed file's vertices within 0.02 mm."""
    pytest.importorskip("meshopt", reason="the meshopt encoder (shiwa[compress]) is not installed")
    from test_gltf import three_load

    frames = demo_timeline()
    plain = export_gltf(builtin_low, tmp_path / "plain.glb", animation=frames, fps=FPS)
    small = export_gltf(builtin_low, tmp_path / "small.glb", animation=frames, fps=FPS, compress=True)
    assert small.stat().st_size < 0.7 * plain.stat().st_size
    report = validate(node_dir, small)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    times = ",".join(map(repr, PEAKS.values()))
    a, b = three_load(node_dir, plain, times=times), three_load(node_dir, small, times=times)
    assert a["targetNames"] == b["targetNames"] and [c["name"] for c in b["clips"]] == [c["name"] for c in a["clips"]]
    # the EXPONENTIAL filter keeps the rest position and each target's delta within
    # EXP_ERROR_M per component: a frame within that times (1 + the summed weights)
    assert np.abs(np.asarray(b["positions"]) - np.asarray(a["positions"])).max() < 2e-5


def test_without_viewer_data_no_accessor_is_unused(builtin_low, node_dir, tmp_path):
    """The rig set without the viewer's per-vertex wrinkle data, and the ARKit set: the
    validator reports no unused object."""
    for path in (export_gltf(builtin_low, tmp_path / "lean.glb", animation=demo_timeline(), viewer_data=False),
                 export_gltf(builtin_low, tmp_path / "arkit.glb", targets="arkit", viewer_data=False)):
        report = validate(node_dir, path)
        assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
        # only the wrinkle maps are unused objects: no material samples them (engines blend them)
        unused = [m["pointer"] for m in report["issues"]["messages"] if m["code"] == "UNUSED_OBJECT"]
        gltf = json.loads(_json_chunk(path))
        assert all(p.startswith("/textures/") and gltf["textures"][int(p.split("/")[2])]["name"].startswith("wrinkle_")
                   for p in unused), unused
    report = validate(node_dir, export_gltf(builtin_low, tmp_path / "bare.glb", viewer_data=False, wrinkle_maps=False))
    assert [m for m in report["issues"]["messages"] if m["code"] == "UNUSED_OBJECT"] == []
    full = validate(node_dir, export_gltf(builtin_low, tmp_path / "full.glb", animation=demo_timeline()))
    assert any(m["code"] == "UNUSED_OBJECT" for m in full["issues"]["messages"])  # the check can fail


def _json_chunk(path) -> bytes:
    data = Path(path).read_bytes()
    n = int.from_bytes(data[12:16], "little")
    return data[20:20 + n]
