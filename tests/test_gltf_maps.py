"""The wrinkle maps and the albedo texture in the .glb: valid, indexed by the extension, the same
pixels as the bake; the PNG folder; the wrinkle targets without NORMAL deltas on request."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from test_gltf import errors_of, node_dir, validate  # noqa: F401  (fixture and helpers)

from shiwa.errors import ExportError
from shiwa.export.gltf import EXTENSION, export_gltf
from shiwa.export.gltf_maps import write_map_pngs
from shiwa.rig.wrinkle_maps import pack, rig_wrinkle_maps

SIZE = 256


@pytest.fixture(scope="module")
def low():
    from shiwa.rig.build import default_rig

    return default_rig("low")


@pytest.fixture(scope="module")
def exported(low, tmp_path_factory):
    path = export_gltf(low, tmp_path_factory.mktemp("maps") / "face.glb", map_size=SIZE)
    import pygltflib

    return path, pygltflib.GLTF2().load(str(path))


def _image(gltf, texture: int) -> np.ndarray:
    from PIL import Image

    view = gltf.bufferViews[gltf.images[gltf.textures[texture].source].bufferView]
    data = gltf.binary_blob()[view.byteOffset or 0:(view.byteOffset or 0) + view.byteLength]
    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img)


def test_maps_validate_and_are_indexed_by_region(exported, low, node_dir):
    """0 errors and 0 warnings; each region names its target (``wrinkle_<region>``), its
    normal map and its mask channel, and the embedded pixels are the bake's."""
    path, gltf = exported
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    maps = gltf.extensions[EXTENSION]["wrinkleMaps"]
    assert maps["size"] == SIZE and maps["texCoord"] == 0 and maps["shading"] == "both"
    names = gltf.meshes[0].extras["targetNames"]
    packed = pack(rig_wrinkle_maps(low, size=SIZE))
    assert [r["region"] for r in maps["regions"]] == [w.name for w in low.runtime.wrinkles]
    for r, e in zip(maps["regions"], packed.entries):
        assert names[r["target"]] == f"wrinkle_{r['region']}"
        assert r["normal"] == e["normal"] and r["mask"] == e["mask"] and r["drivers"] == e["drivers"]
        assert r["controls"]  # the controls that move it, e.g. surprise for the forehead
    assert maps["regions"][0]["controls"]["surprise"] == pytest.approx(1.0)
    for k, tex in enumerate(maps["normals"]):
        assert gltf.textures[tex].name == f"wrinkle_normal_{k}"
        assert np.array_equal(_image(gltf, tex), packed.normals[k])
    for m, tex in enumerate(maps["masks"]):
        assert np.array_equal(_image(gltf, tex), packed.masks[m])


def test_albedo_texture_replaces_vertex_colours(exported):
    _, gltf = exported
    prim = gltf.meshes[0].primitives[0]
    assert prim.attributes.COLOR_0 is None and prim.attributes.TEXCOORD_0 is not None
    pbr = gltf.materials[prim.material].pbrMetallicRoughness
    assert pbr.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    albedo = _image(gltf, pbr.baseColorTexture.index)
    assert albedo.shape == (SIZE, SIZE, 3)
    from shiwa.rig.albedo import LIP_ALBEDO, SKIN_ALBEDO
    from shiwa.rig.albedo_texture import srgb8

    colours = {tuple(c) for c in albedo.reshape(-1, 3)}
    assert tuple(srgb8(np.array(SKIN_ALBEDO))) in colours and tuple(srgb8(np.array(LIP_ALBEDO))) in colours


def test_maps_shading_drops_the_fold_targets_normals(low, tmp_path):
    import pygltflib

    path = export_gltf(low, tmp_path / "maps.glb", map_size=64, wrinkle_shading="maps")
    gltf = pygltflib.GLTF2().load(str(path))
    names = gltf.meshes[0].extras["targetNames"]
    targets = gltf.meshes[0].primitives[0].targets
    for name, t in zip(names, targets):
        assert ("NORMAL" in t) == (not name.startswith("wrinkle_")), name
    assert gltf.extensions[EXTENSION]["wrinkleMaps"]["shading"] == "maps"
    plain = pygltflib.GLTF2().load(str(export_gltf(low, tmp_path / "plain.glb", wrinkle_maps=False, map_size=64)))
    assert "wrinkleMaps" not in plain.extensions[EXTENSION]
    assert all(not (t.name or "").startswith("wrinkle_") for t in plain.textures)


def test_bad_map_options_are_refused(low, tmp_path):
    with pytest.raises(ExportError, match="power of two"):
        export_gltf(low, tmp_path / "a.glb", map_size=1000)
    with pytest.raises(ExportError, match="wrinkle_shading"):
        export_gltf(low, tmp_path / "a.glb", wrinkle_shading="none")


def test_png_folder(low, tmp_path):
    from PIL import Image

    paths = write_map_pngs(low, tmp_path / "maps", size=128)
    names = sorted(p.name for p in paths)
    meta = json.loads((tmp_path / "maps" / "wrinkle_maps.json").read_text())
    assert set(meta["normals"] + meta["masks"] + [meta["albedo"], "wrinkle_maps.json", "blender_wrinkle_maps.py"]) == set(names)
    for name in meta["normals"]:
        with Image.open(Path(tmp_path / "maps" / name)) as img:
            assert img.mode == "RGB" and img.size == (128, 128)
    for name in meta["masks"]:
        with Image.open(Path(tmp_path / "maps" / name)) as img:
            assert img.mode == "RGBA"
    assert meta["regions"][0]["target"] == "wrinkle_forehead_left"


def test_a_users_head_gets_maps_through_its_own_uvs(tmp_path, node_dir):
    """A head brought as a user would (centimetres, +Z up, cylindrical UVs of its own, refined
    where wrinkles form): every region gets a mask on the user's layout and a fold in its map,
    the file validates and keeps the user's look (no baked albedo)."""
    import pygltflib
    from textured_head import write_textured_head

    import shiwa
    from shiwa.rig.wrinkle_maps import rig_wrinkle_maps

    head = write_textured_head(tmp_path / "head")
    rig = shiwa.build_rig(head.obj, head.landmarks, quality="medium")
    assert len(rig.rest_vertices) > len(head.vertices)  # refined: the UVs were carried through
    maps = rig_wrinkle_maps(rig, size=256)
    for r in maps.regions:
        on = r.mask > 0
        assert on.sum() > 20, r.name
        tilt = np.degrees(np.arccos(np.clip(r.normal[on][:, 2], -1, 1)))
        assert np.percentile(tilt, 95) > 5.0, r.name
    path = export_gltf(rig, tmp_path / "mine.glb", map_size=256)
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    gltf = pygltflib.GLTF2().load(str(path))
    assert len(gltf.extensions[EXTENSION]["wrinkleMaps"]["regions"]) == len(rig.runtime.wrinkles)
    assert "albedo" not in [i.name for i in gltf.images]


def test_cli_writes_maps_and_refuses_a_bad_size(low, tmp_path, monkeypatch, capsys):
    from shiwa import cli
    from shiwa.export import cli as export_cli

    monkeypatch.setattr(export_cli, "rig_from_args", lambda mesh, landmarks, quality=None: low)
    out = tmp_path / "face.glb"
    assert cli.main(["export", "--out", str(out), "--map-size", "64", "--maps-dir", str(tmp_path / "maps"),
                     "--wrinkle-shading", "maps"]) == 0
    assert "wrinkle map files" in capsys.readouterr().out
    assert (tmp_path / "maps" / "blender_wrinkle_maps.py").is_file()
    import pygltflib

    assert pygltflib.GLTF2().load(str(out)).extensions[EXTENSION]["wrinkleMaps"]["size"] == 64
    assert cli.main(["export", "--out", str(tmp_path / "b.glb"), "--map-size", "100"]) != 0
    assert "power of two" in capsys.readouterr().err
    assert cli.main(["export", "--out", str(tmp_path / "c.glb"), "--no-wrinkle-maps", "--map-size", "64"]) == 0
    assert "wrinkleMaps" not in pygltflib.GLTF2().load(str(tmp_path / "c.glb")).extensions[EXTENSION]
