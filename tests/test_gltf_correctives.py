"""The per-preset corrective NORMAL targets: what a player blending normal deltas linearly
shades at each preset's hold, read from the file as the glTF spec defines it."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_read import read_accessor

from shiwa.export.gltf import EXTENSION, as_runtime, export_gltf
from shiwa.anim.timeline import demo_timeline
from shiwa.export.gltf_correctives import PREFIX, Corrective, corrective_weights, mixed_pairs
from shiwa.export.gltf_targets import Target
from shiwa.export.layout import vertex_layout
from shiwa.export.samples import Sample
from shiwa.mesh import vertex_normals
from shiwa.runtime.controls import PRESETS


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from shiwa.rig.build import default_rig

    rig = default_rig("low")
    folder = tmp_path_factory.mktemp("correctives")
    return (rig, export_gltf(rig, folder / "c.glb", animation=demo_timeline()),
            export_gltf(rig, folder / "n.glb", animation=demo_timeline(), correctives=False))


def _player_angles(rig, path, clips=PRESETS, drop=()) -> dict[str, np.ndarray]:
    """Per preset clip, at its last key: the angle (degrees) between the bind-pose normal a
    linear player shades (``n_rest + sum w dn``, every target, the file's bytes) and the exact
    normal of the morphed bind-pose shape the same weights give."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    prim = g.meshes[0].primitives[0]
    n0 = read_accessor(g, blob, prim.attributes.NORMAL)
    rest = read_accessor(g, blob, prim.attributes.POSITION)
    d = [read_accessor(g, blob, t["POSITION"]) for t in prim.targets]
    dn = [read_accessor(g, blob, t["NORMAL"]) for t in prim.targets]
    # exact normals on the rig's own (welded) triangles: the file's UV-seam copies share them
    layout = vertex_layout(rig)
    src, faces = layout.source, np.asarray(as_runtime(rig).faces, dtype=np.int64)
    out = {}
    for anim in g.animations:
        if anim.name not in clips:
            continue
        ch = next(c for c in anim.channels if c.target.path == "weights")
        w = read_accessor(g, blob, anim.samplers[ch.sampler].output)[:, 0].reshape(-1, len(prim.targets))[-1]
        for name in drop:  # as if the file had no such target
            w[g.meshes[0].extras["targetNames"].index(name)] = 0.0
        x = rest + sum(wi * di for wi, di in zip(w, d))
        s = n0 + sum(wi * di for wi, di in zip(w, dn))
        x_rig = np.zeros((int(src.max()) + 1, 3))
        x_rig[src] = x
        exact = vertex_normals(x_rig, faces)[src]
        cos = np.einsum("ij,ij->i", exact, s / np.linalg.norm(s, axis=1, keepdims=True))
        out[anim.name] = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return out


def test_correctives_are_normal_only_targets_weighted_by_their_preset(files):
    import pygltflib

    rig, path, plain = files
    g = pygltflib.GLTF2().load(str(path))
    names = g.meshes[0].extras["targetNames"]
    fixes = g.extensions[EXTENSION]["correctives"]
    singles = [f for f in fixes if len(f["controls"]) == 1]
    assert [f["controls"][0] for f in singles] == [p for p in PRESETS if PREFIX + p in names] and len(singles) >= 3
    # the demo mixes surprise with anger and anger with happiness: one corrective per mix
    assert [f["controls"] for f in fixes[len(singles):]] == [["happiness", "anger"], ["surprise", "anger"]]  # PRESETS order
    prim = g.meshes[0].primitives[0]
    for f in fixes:
        assert names[f["target"]] == f["name"] == PREFIX + "_".join(f["controls"])
        pos = g.accessors[prim.targets[f["target"]]["POSITION"]]
        assert pos.bufferView is None and pos.sparse is None  # zeros, no data
        assert g.accessors[prim.targets[f["target"]]["NORMAL"]].sparse.count > 0
    blob = g.binary_blob()
    for anim in g.animations:
        ch = next(c for c in anim.channels if c.target.path == "weights")
        w = read_accessor(g, blob, anim.samplers[ch.sampler].output)[:, 0].reshape(-1, len(names))
        for f in fixes:
            want = 1.0 if [anim.name] == f["controls"] else 0.0
            if anim.name in PRESETS:
                assert w[-1, f["target"]] == pytest.approx(want)
    g0 = pygltflib.GLTF2().load(str(plain))
    assert not any(n.startswith(PREFIX) for n in g0.meshes[0].extras["targetNames"])
    assert g0.extensions[EXTENSION]["correctives"] == []


def test_a_linear_player_shades_each_preset_hold_exactly(files):
    """With the correctives the player's normal at every vertex is within 3 degrees of the
    exact one at each preset at 1 (residuals under 1 degree are left, plus byte rounding);
    without them the overlap shows (the check can fail)."""
    rig, path, plain = files
    fixed, before = _player_angles(rig, path), _player_angles(rig, plain)
    assert set(fixed) == set(PRESETS)
    for preset, a in fixed.items():
        assert a.max() < 3.0, (preset, a.max())
    assert max(a.max() for a in before.values()) > 5.0


def test_corrective_weights_are_clipped_preset_values_and_pair_products():
    s = [Sample(0.0, {}, controls={"anger": 0.4, "AU12": 1.0}), Sample(0.1, {}, controls={"anger": 1.7}),
         Sample(0.2, {}), Sample(0.3, {}, controls={"surprise": -0.2, "anger": 0.0}),
         Sample(0.4, {}, controls={"surprise": 0.5, "anger": 0.5}), Sample(0.5, {}, controls={"surprise": 0.3, "anger": 0.7})]
    t = Target("x", np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
    fixes = [Corrective(("anger",), t), Corrective(("surprise",), t), Corrective(("surprise", "anger"), t)]
    np.testing.assert_allclose(corrective_weights(s, fixes),
                               [[0.4, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0], [0.5, 0.5, 1.0], [0.7, 0.3, 0.84]])
    assert mixed_pairs(s) == [("surprise", "anger")] and mixed_pairs(None) == []


def test_a_mix_of_two_presets_gets_its_own_corrective(files, tmp_path):
    """An animation ending on half surprise, half anger: its pair corrective (weight 4 p q = 1
    there) brings the linear player within 3 degrees at every vertex; the two presets'
    correctives alone, blended, do not."""
    import pygltflib

    from shiwa.frame import Frame

    rig = files[0]
    frames = [Frame({}, time=0.0), Frame({"surprise": 0.5, "anger": 0.5}, time=0.5)]
    path = export_gltf(rig, tmp_path / "mix.glb", animation=frames, presets=False)
    fixes = pygltflib.GLTF2().load(str(path)).extensions[EXTENSION]["correctives"]
    assert [f["controls"] for f in fixes if len(f["controls"]) == 2] == [["surprise", "anger"]]
    mixed = _player_angles(rig, path, clips=("performance",))["performance"]
    assert mixed.max() < 3.0
    without = _player_angles(rig, path, clips=("performance",), drop=("corrective_surprise_anger",))["performance"]
    assert without.max() > 5.0
