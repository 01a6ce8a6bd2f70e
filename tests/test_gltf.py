"""glTF export: the Khronos validator, three.js loading and evaluation, and the SHIWA_rig
extension, on a tiny hand-built rig and (when it exists) the real face rig."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from gltf_read import read_accessor
from gltf_rig import tiny_runtime, tiny_samples

from shiwa.errors import ExportError
from shiwa.export.gltf import EXTENSION, export_gltf, rotation_quaternions
from shiwa.export.layout import vertex_layout
from shiwa.export.samples import Sample, evaluate_sample, samples_from
from shiwa.runtime.fields import axis_angle_matrix
from shiwa.runtime.controls import PRESETS

NODE_DIR = Path(__file__).resolve().parent / "node"
TOLERANCE_M = 1e-4  # 0.1 mm: a standard glTF player must reproduce shiwa's frames this closely


# -- node tools ----------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def node_dir() -> Path:
    """tests/node with its npm packages installed (``npm ci`` on first use)."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node and npm are needed for the glTF validator and three.js checks; not found on PATH")
    if not (NODE_DIR / "node_modules" / "three").is_dir() or not (NODE_DIR / "node_modules" / "gltf-validator").is_dir():
        run = subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=NODE_DIR, capture_output=True, text=True)
        if run.returncode != 0:
            pytest.fail(f"npm ci in {NODE_DIR} failed:\n{run.stderr[-2000:]}")
    return NODE_DIR


def validate(node_dir: Path, path: Path) -> dict:
    run = subprocess.run(["node", str(node_dir / "validate.mjs"), str(path)], capture_output=True, text=True, check=True)
    return json.loads(run.stdout)


def three_load(node_dir: Path, path: Path, times: str = "all") -> dict:
    """three.js' view of the file; ``positions`` (T, V, 3) float32 as evaluated by three.js."""
    out, raw = path.with_suffix(".three.json"), path.with_suffix(".three.f32")
    subprocess.run(["node", str(node_dir / "load.mjs"), str(path), "--times", times, "--out", str(out), "--bin", str(raw)],
                   capture_output=True, text=True, check=True)
    r = json.loads(out.read_text())
    r["positions"] = np.fromfile(raw, "<f4").reshape(len(r["times"]), -1, 3).astype(np.float64)
    return r


def errors_of(report: dict) -> list[dict]:
    return [m for m in report["issues"]["messages"] if m["severity"] == 0]


# -- the tiny rig ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf")
    rt = tiny_runtime()
    samples = tiny_samples()
    static = export_gltf(rt, folder / "static.glb", presets=False)
    animated = export_gltf(rt, folder / "animated.glb", animation=samples, fps=10)
    return rt, samples, static, animated


def test_validator_reports_no_errors_or_warnings(tiny, node_dir):
    _, _, static, animated = tiny
    for path in (static, animated):
        report = validate(node_dir, path)
        assert errors_of(report) == []
        assert report["issues"]["numErrors"] == 0
        assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    info = validate(node_dir, animated)["info"]
    assert info["animationCount"] == 1 + len(PRESETS)  # performance, then one clip per preset
    assert info["hasMorphTargets"] is True and info["hasSkins"] is True
    assert info["totalVertexCount"] == 81 and info["totalTriangleCount"] == 128


def test_three_loads_targets_and_clip(tiny, node_dir):
    rt, samples, _, animated = tiny
    r = three_load(node_dir, animated, times="0")
    assert r["meshName"] == "face"
    assert r["isSkinned"] is True
    assert r["targetNames"] == ["zygomaticus_major_left", "wrinkle_forehead"]
    assert r["extrasTargetNames"] == r["targetNames"]
    assert [c["name"] for c in r["clips"]] == ["performance", *PRESETS]
    assert r["clips"][0]["duration"] == pytest.approx(samples[-1].time, abs=1e-6)


def test_three_evaluation_matches_shiwa_at_every_sample(tiny, node_dir):
    rt, samples, _, animated = tiny
    r = three_load(node_dir, animated)
    assert len(r["times"]) == len(samples)
    np.testing.assert_allclose(r["times"], [s.time for s in samples], atol=1e-6)
    worst, moved = 0.0, 0.0
    for pos, s in zip(r["positions"], samples):
        ref = evaluate_sample(rt, s)
        got = pos
        worst = max(worst, float(np.abs(got - ref).max()))
        moved = max(moved, float(np.abs(ref - rt.rest_vertices).max()))
    assert moved > 5e-3  # the animation really moves the mesh (muscle, wrinkle, jaw, head)
    assert worst < TOLERANCE_M


def test_three_static_file_is_the_rest_mesh(tiny, node_dir):
    rt, _, static, _ = tiny
    r = three_load(node_dir, static)
    assert r["clips"] == []
    np.testing.assert_allclose(r["positions"][0], rt.rest_vertices, atol=1e-7)


def test_sample_times_between_keys_interpolate(tiny, node_dir):
    """Between samples a player interpolates linearly: the midpoint lies between neighbours."""
    rt, samples, _, animated = tiny
    r = three_load(node_dir, animated, times="0.05,0.1")
    mid, key = r["positions"]
    a, b = evaluate_sample(rt, samples[0]), evaluate_sample(rt, samples[1])
    np.testing.assert_allclose(key, b, atol=TOLERANCE_M)
    lo, hi = np.minimum(a, b) - 2e-4, np.maximum(a, b) + 2e-4
    assert np.all((mid >= lo) & (mid <= hi))


# -- the extension, read back with pygltflib --------------------------------------------------------
def _accessor(gltf, blob: bytes, index: int) -> np.ndarray:
    out = read_accessor(gltf, blob, index)
    return out[:, 0] if out.shape[1] == 1 else out


def test_pygltflib_round_trip_of_the_extension(tiny):
    import pygltflib

    rt, _, _, animated = tiny
    gltf = pygltflib.GLTF2().load(str(animated))
    blob = gltf.binary_blob()
    assert gltf.extensionsUsed == [EXTENSION, "KHR_mesh_quantization"]
    assert gltf.extensionsRequired == ["KHR_mesh_quantization"]
    ext = gltf.extensions[EXTENSION]
    assert ext["version"] == 1
    assert ext["muscles"] == [{"name": "zygomaticus_major_left", "target": 0}]
    assert gltf.meshes[0].extras["targetNames"] == ["zygomaticus_major_left", "wrinkle_forehead"]
    from shiwa.runtime import controls
    from shiwa.runtime.actuators import ACTUATORS

    assert ext["actuators"] == list(ACTUATORS)
    assert ext["controls"] == controls.CONTROL_MAP
    assert ext["presets"] == list(controls.PRESETS)
    assert [j["name"] for j in ext["joints"]] == ["head", "jaw"]
    assert ext["joints"][1]["parent"] == "head" and ext["joints"][0]["parent"] is None
    np.testing.assert_allclose([j["pivot"] for j in ext["joints"]], rt.skeleton.pivots)
    (drive,) = ext["drives"]
    assert drive == {"actuator": "jaw", "joint": "jaw", "axis": [1.0, 0.0, 0.0], "angle": 0.35}

    (wr,) = ext["wrinkles"]
    w = rt.wrinkles[0]
    assert (wr["name"], wr["target"], wr["order"], wr["n_s"], wr["order_t"], wr["n_t"]) == ("forehead", 1, 2, 1.5, 2, 3.0)
    assert wr["drivers"] == dict(w.drivers)
    data = {k: _accessor(gltf, blob, i) for k, i in wr["accessors"].items()}
    np.testing.assert_array_equal(data["indices"], w.indices)
    for key in ("v", "rest_offset", "target_lo", "target_hi", "weight", "normal", "shift"):
        np.testing.assert_allclose(data[key], getattr(w, key), atol=1e-6, err_msg=key)
    # the viewer's live n_s: D(n_s) rebuilt from the file's per-vertex data (eq. 4-5)
    from shiwa.runtime.fields import WrinkleField

    rebuilt = WrinkleField(name=wr["name"], drivers=wr["drivers"], order=wr["order"], n_s=wr["n_s"],
                           order_t=wr["order_t"], n_t=wr["n_t"],
                           **{k: data[k].astype(np.float64) for k in data})
    for n_s in (0.0, 1.5, 4.0):
        np.testing.assert_allclose(rebuilt.displacement(n_s), w.compute_displacement(n_s), atol=1e-7)

    # the wrinkle morph target is D at the region's n_s, sparse over the region's vertices and
    # the ring around them whose normals turn; its NORMAL delta (same indices) is the normal of
    # the folded shape minus the rest normal, exact at weight 1
    from shiwa.mesh import vertex_normals

    prim = gltf.meshes[0].primitives[0]
    target = gltf.accessors[prim.targets[1]["POSITION"]]
    normal = gltf.accessors[prim.targets[1]["NORMAL"]]
    assert target.bufferView is None and normal.sparse.indices.bufferView == target.sparse.indices.bufferView
    idx = np.frombuffer(blob, np.uint16, target.sparse.count, gltf.bufferViews[target.sparse.indices.bufferView].byteOffset)
    assert set(w.indices.tolist()) <= set(idx.tolist())
    pos = _accessor(gltf, blob, prim.targets[1]["POSITION"])
    want = np.zeros_like(rt.rest_vertices)
    want[w.indices] = w.displacement()
    np.testing.assert_allclose(pos, want, atol=1e-7)
    rest = _accessor(gltf, blob, prim.attributes.NORMAL)
    folded = vertex_normals(rt.rest_vertices + want, rt.faces)
    got = rest + _accessor(gltf, blob, prim.targets[1]["NORMAL"])
    got /= np.linalg.norm(got, axis=1, keepdims=True)
    # byte rest normals and byte deltas: each within half a step (0.5 / 127) per component
    assert np.degrees(np.arccos(np.clip((got * folded).sum(1), -1, 1))).max() < 1.0


def test_baked_weights_are_activations_and_time_weights(tiny):
    import pygltflib

    rt, samples, _, animated = tiny
    gltf = pygltflib.GLTF2().load(str(animated))
    blob = gltf.binary_blob()
    anim = gltf.animations[0]
    assert [a.name for a in gltf.animations] == ["performance", *PRESETS]
    ch = next(c for c in anim.channels if c.target.path == "weights")
    sampler = anim.samplers[ch.sampler]
    assert sampler.interpolation == "LINEAR"
    w = _accessor(gltf, blob, sampler.output).reshape(len(samples), 2)
    wf = rt.wrinkles[0]
    for i, s in enumerate(samples):
        assert w[i, 0] == pytest.approx(s.activations["zygomaticus_major_left"], abs=1e-6)
        n_t = wf.n_t if s.n_t is None else s.n_t
        assert w[i, 1] == pytest.approx(wf.time_weight(wf.activation(s.activations), n_t), abs=1e-6)


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _play(path: Path) -> list[np.ndarray]:
    """A minimal glTF player in numpy, read from the spec (not from shiwa's evaluator): each
    keyframe's morphed (sparse targets) and skinned (node hierarchy x inverse bind) positions."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()

    def read(i):
        return read_accessor(g, blob, i).astype(np.float64)

    prim = g.meshes[0].primitives[0]
    pos = read(prim.attributes.POSITION)
    targets = [read(t["POSITION"]) for t in prim.targets or []]
    joints, weights = read(prim.attributes.JOINTS_0).astype(int), read(prim.attributes.WEIGHTS_0)
    skin = g.skins[0]
    ibm = read(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    anim = g.animations[0]
    times = read(anim.samplers[0].input)[:, 0]
    parent = {c: i for i, nd in enumerate(g.nodes) for c in (nd.children or [])}
    out = []
    for k in range(len(times)):
        w = np.zeros(len(targets))
        rot = {}
        for ch in anim.channels:
            o = read(anim.samplers[ch.sampler].output)
            if ch.target.path == "weights":
                w = o[:, 0].reshape(len(times), -1)[k]
            else:
                rot[ch.target.node] = o[k]
        x = pos + sum((wi * t for wi, t in zip(w, targets)), np.zeros_like(pos))
        world = {}

        def world_of(i):
            if i not in world:
                m = np.eye(4)
                m[:3, :3] = _quat_matrix(rot.get(i, (0, 0, 0, 1)))
                m[:3, 3] = g.nodes[i].translation or (0, 0, 0)
                world[i] = m if i not in parent else world_of(parent[i]) @ m
            return world[i]

        mats = np.array([world_of(j) @ ibm[n] for n, j in enumerate(skin.joints)])
        xh = np.hstack([x, np.ones((len(x), 1))])
        skinned = sum(weights[:, s, None] * np.einsum("nij,nj->ni", mats[joints[:, s]], xh)[:, :3] for s in range(4))
        out.append(skinned)
    return out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(acts=st.lists(st.fixed_dictionaries({
           "zygomaticus_major_left": st.floats(0, 1), "frontalis_inner_left": st.floats(0, 1),
           "frontalis_inner_right": st.floats(0, 1), "jaw": st.floats(0, 1)}), min_size=1, max_size=4),
       heads=st.lists(st.tuples(*[st.floats(-0.6, 0.6)] * 3), min_size=4, max_size=4),
       n_t=st.floats(-1.0, 6.0))
def test_numpy_player_reproduces_shiwa(tmp_path, acts, heads, n_t):
    """Any activations and head turns: a spec-following player gives shiwa's vertices (this
    runs without Node, and checks the file's meaning rather than one player's)."""
    rt = tiny_runtime()
    samples = [Sample(0.1 * i, a, n_t=n_t, head=heads[i]) for i, a in enumerate(acts)]
    path = export_gltf(rt, tmp_path / "p.glb", animation=samples)
    for got, s in zip(_play(path), samples):
        assert np.abs(got - evaluate_sample(rt, s)).max() < 1e-6


def test_rotation_quaternions_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-3.1, 3.1)
        x, y, z, w = rotation_quaternions(axis_angle_matrix(axis, angle))
        np.testing.assert_allclose(abs(w), abs(np.cos(angle / 2)), atol=1e-12)
        np.testing.assert_allclose(np.array([x, y, z]) * np.sign(np.sin(angle / 2)), axis * abs(np.sin(angle / 2)), atol=1e-9)


# -- frames and bad input --------------------------------------------------------------------------
def test_frames_are_resolved_through_the_control_table(tmp_path):
    from shiwa.frame import Frame

    frames = [Frame({"zygomaticus_major_left": 0.0}), Frame({"zygomaticus_major_left": 0.5, "jaw": 0.2})]
    s = samples_from(frames, fps=4)
    assert [x.time for x in s] == [0.0, 0.25]
    assert s[1].activations["zygomaticus_major_left"] == pytest.approx(0.5)
    assert s[1].activations["jaw"] == pytest.approx(0.2)
    export_gltf(tiny_runtime(), tmp_path / "f.glb", animation=frames, fps=4)


def test_timeline_export_matches_at_every_sample(tmp_path, node_dir):
    from shiwa.anim.timeline import Keyframe, Timeline, Transition

    rt = tiny_runtime()
    timeline = Timeline([
        Keyframe(0.0, {}, transition=Transition("blend", n_t=1.5, order=2)),
        Keyframe(0.5, {"AU1": 1.0, "zygomaticus_major_left": 0.8}, head=(0.2, 0.0, 0.0),
                 transition=Transition("hold")),
        Keyframe(0.8, {"AU1": 1.0, "zygomaticus_major_left": 0.8}, head=(0.2, 0.0, 0.0), n_t=-0.5,
                 transition=Transition("blend", n_t=-0.5, order=3)),
        Keyframe(1.2, {"jaw": 0.6}),
    ])
    path = export_gltf(rt, tmp_path / "t.glb", animation=timeline, fps=20)
    assert errors_of(validate(node_dir, path)) == []
    samples = samples_from(timeline, fps=20)
    assert len(samples) == 25
    r = three_load(node_dir, path)
    worst = max(float(np.abs(p - evaluate_sample(rt, s)).max())
                for p, s in zip(r["positions"], samples))
    assert worst < TOLERANCE_M
    assert max(s.activations.get("frontalis_inner_left", 0.0) for s in samples) > 0.5  # AU1 reached the rig


def test_rig_without_morph_targets_and_a_single_joint(tmp_path, node_dir):
    """No fields and only the head joint: still a valid, playable file (rotation channel only)."""
    from dataclasses import replace

    rt = tiny_runtime()
    sk = replace(rt.skeleton, names=("head",), parents=(-1,), pivots=rt.skeleton.pivots[:1],
                 joints=np.zeros_like(rt.skeleton.joints), weights=np.tile([1.0, 0, 0, 0], (len(rt.rest_vertices), 1)))
    bare = replace(rt, muscles=(), wrinkles=(), skeleton=sk, drives=())
    samples = [Sample(0.0, {}, head=(0.0, 0.0, 0.0)), Sample(0.5, {}, head=(0.4, 0.1, 0.0))]
    path = export_gltf(bare, tmp_path / "bare.glb", animation=samples)
    report = validate(node_dir, path)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    r = three_load(node_dir, path)
    assert r["targetNames"] == [] and r["clips"][0]["tracks"] == ["head.quaternion"]
    for pos, s in zip(r["positions"], samples):
        assert np.abs(pos - evaluate_sample(bare, s)).max() < TOLERANCE_M


def test_bad_input_raises(tmp_path):
    rt = tiny_runtime()
    with pytest.raises(ExportError, match="FaceRig or a RigRuntime"):
        export_gltf(object(), tmp_path / "x.glb")
    with pytest.raises(ExportError, match="at least one frame"):
        export_gltf(rt, tmp_path / "x.glb", animation=[])
    with pytest.raises(ExportError, match="positive frame rate"):
        export_gltf(rt, tmp_path / "x.glb", animation=tiny_samples(), fps=0)
    with pytest.raises(ExportError, match="expected an animation"):
        export_gltf(rt, tmp_path / "x.glb", animation=42)
    back = [Sample(0.0, {}), Sample(0.5, {}), Sample(0.4, {})]
    with pytest.raises(ExportError, match="strictly increasing.*frame 2"):
        export_gltf(rt, tmp_path / "x.glb", animation=back)
    varying = [Sample(0.0, {}, n_s=0.0), Sample(0.1, {}, n_s=2.0)]
    with pytest.raises(ExportError, match="one n_s per wrinkle region.*forehead"):
        export_gltf(rt, tmp_path / "x.glb", animation=varying)
    with pytest.raises(ExportError, match="yaw, pitch, roll"):
        export_gltf(rt, tmp_path / "x.glb", animation=[Sample(0.0, {}, head=(0.1, 0.2))])
    from dataclasses import replace

    sk = replace(rt.skeleton, weights=rt.skeleton.weights * 0.5)
    with pytest.raises(ExportError, match="summing to 1"):
        export_gltf(replace(rt, skeleton=sk), tmp_path / "x.glb")
    w = rt.wrinkles[0]
    three = tuple(replace(w, name=f"r{i}") for i in range(3))
    with pytest.raises(ExportError, match="at most 2 wrinkle regions.*'r0', 'r1', 'r2'"):
        export_gltf(replace(rt, wrinkles=three), tmp_path / "x.glb")
    with pytest.raises(ExportError, match="unique muscle and wrinkle region names"):
        export_gltf(replace(rt, wrinkles=(w, w)), tmp_path / "x.glb")
    m = rt.muscles[0]
    nan = replace(m, displacement=np.where(m.displacement > 0.003, np.nan, m.displacement))
    with pytest.raises(ExportError, match="finite .* displacements for 'zygomaticus_major_left'"):
        export_gltf(replace(rt, muscles=(nan,)), tmp_path / "x.glb")
    unsorted = replace(m, indices=m.indices[::-1].copy(), displacement=m.displacement[::-1].copy())
    with pytest.raises(ExportError, match="sorted unique vertex indices"):
        export_gltf(replace(rt, muscles=(unsorted,)), tmp_path / "x.glb")
    outside = replace(w, v=np.where(w.v > 0.9, 1.5, w.v))
    with pytest.raises(ExportError, match=r"forehead\.v in \[0, 1\]"):
        export_gltf(replace(rt, wrinkles=(outside,)), tmp_path / "x.glb")
    assert not (tmp_path / "x.glb").exists()  # nothing half-written


class PartedRig:
    """A FaceRig stand-in: the tiny run time with named parts (lips, an eyeball) and landmarks."""

    def __init__(self):
        self.runtime = tiny_runtime()
        self.rest_vertices = self.runtime.rest_vertices
        self.faces = self.runtime.faces
        self.parts = {"lips_upper": np.array([0, 1, 2]), "eyeball_left": np.array([40, 41, 49, 50])}
        self.landmarks = {"nose_tip": np.array([0.0, 0.0, 0.06]), "eye_center_left": self.rest_vertices[40] - (0, 0, 0.002)}


def test_vertex_colors_and_landmarks(tmp_path, node_dir):
    """A rig naming its parts: COLOR_0 is ``rig_albedo`` (linear), the base colour is white,
    SHIWA_rig.landmarks the rig's landmarks; the validator still finds nothing wrong."""
    import pygltflib

    from shiwa.rig.albedo import LIP_ALBEDO, SKIN_ALBEDO, rig_albedo

    rig = PartedRig()
    path = export_gltf(rig, tmp_path / "parted.glb", animation=tiny_samples(), fps=10)
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    gltf = pygltflib.GLTF2().load(str(path))
    prim = gltf.meshes[0].primitives[0]
    acc = gltf.accessors[prim.attributes.COLOR_0]
    # normalised bytes (KHR_mesh_quantization): within half a step of the albedo
    assert (acc.type, acc.componentType, acc.normalized, acc.count) == ("VEC3", 5121, True, len(rig.rest_vertices))
    colors = _accessor(gltf, gltf.binary_blob(), prim.attributes.COLOR_0)
    np.testing.assert_allclose(colors, rig_albedo(rig), atol=0.5 / 255 + 1e-9)
    np.testing.assert_allclose(colors[:3], [LIP_ALBEDO] * 3, atol=0.5 / 255 + 1e-9)
    np.testing.assert_allclose(colors[5], SKIN_ALBEDO, atol=0.5 / 255 + 1e-9)
    assert gltf.materials[0].pbrMetallicRoughness.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    ext = gltf.extensions[EXTENSION]
    assert set(ext["landmarks"]) == {"nose_tip", "eye_center_left"}
    np.testing.assert_allclose(ext["landmarks"]["eye_center_left"], rig.landmarks["eye_center_left"])
    # colours given outright, or none at all
    own = np.full((len(rig.rest_vertices), 3), 0.25)
    gltf = pygltflib.GLTF2().load(str(export_gltf(rig, tmp_path / "own.glb", colors=own)))
    np.testing.assert_allclose(_accessor(gltf, gltf.binary_blob(), gltf.meshes[0].primitives[0].attributes.COLOR_0), own, atol=0.5 / 255 + 1e-9)
    gltf = pygltflib.GLTF2().load(str(export_gltf(rig, tmp_path / "plain.glb", colors=None)))
    assert gltf.meshes[0].primitives[0].attributes.COLOR_0 is None
    assert gltf.materials[0].pbrMetallicRoughness.baseColorFactor == [0.80, 0.62, 0.52, 1.0]


def test_plain_runtime_keeps_its_own_vertex_order(tiny):
    """A bare RigRuntime has no mesh behind it: its vertices as they are, one primitive, no UVs."""
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(tiny[2]))
    n = len(tiny_runtime().rest_vertices)
    assert gltf.extensions[EXTENSION]["vertices"] == {"mesh": n, "refined": n, "total": n}
    (prim,) = gltf.meshes[0].primitives
    assert prim.attributes.TEXCOORD_0 is None and gltf.materials[prim.material].name == "skin"
    np.testing.assert_allclose(_accessor(gltf, gltf.binary_blob(), prim.attributes.POSITION),
                               tiny_runtime().rest_vertices, atol=1e-7)


def test_plain_runtime_has_no_vertex_colors_or_landmarks(tiny):
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(tiny[2]))
    assert gltf.meshes[0].primitives[0].attributes.COLOR_0 is None
    assert "landmarks" not in gltf.extensions[EXTENSION]


def test_bad_vertex_colors_or_landmarks_raise(tmp_path):
    rig = PartedRig()
    n_v = len(rig.rest_vertices)
    with pytest.raises(ExportError, match=rf"colors of shape \({n_v}, 3\).*got \(4, 3\)"):
        export_gltf(rig, tmp_path / "x.glb", colors=np.zeros((4, 3)))
    with pytest.raises(ExportError, match=r"linear RGB values in \[0, 1\]"):
        export_gltf(rig, tmp_path / "x.glb", colors=np.full((n_v, 3), 1.5))
    with pytest.raises(ExportError, match=r"linear RGB values in \[0, 1\]"):
        export_gltf(rig, tmp_path / "x.glb", colors=np.full((n_v, 3), np.nan))
    rig.landmarks = {"nose_tip": np.array([0.0, np.inf, 0.0])}
    with pytest.raises(ExportError, match="landmark 'nose_tip' as a finite"):
        export_gltf(rig, tmp_path / "x.glb")
    assert not (tmp_path / "x.glb").exists()


def test_constant_n_s_override_is_baked_into_the_target(tmp_path, node_dir):
    rt = tiny_runtime()
    samples = [Sample(i * 0.1, {"frontalis_inner_left": i / 3}, n_s=0.25) for i in range(4)]
    path = export_gltf(rt, tmp_path / "ns.glb", animation=samples)
    r = three_load(node_dir, path)
    for pos, s in zip(r["positions"], samples):
        np.testing.assert_allclose(pos, evaluate_sample(rt, s), atol=TOLERANCE_M)


# -- the real rig ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_rig():
    try:
        from shiwa.rig.build import default_rig
    except ImportError as exc:
        pytest.skip(f"the face rig is not available yet: {exc}")
    return default_rig()


def test_real_rig_exports_valid_and_matches(real_rig, node_dir, tmp_path):
    """Every joint (head, jaw, eyes, lids) and many targets move; three.js agrees with both
    the run time's reference evaluation and the rig's own (streaming) evaluation."""
    from shiwa.frame import Frame

    frames = [
        Frame({}, time=0.0),
        Frame({"surprise": 1.0}, time=0.5),
        Frame({"anger": 0.7, "jawOpen": 0.5}, time=1.0, head=(0.2, -0.1, 0.05)),
        Frame({"happiness": 1.0, "eyeBlinkLeft": 1.0, "eyeLookOutRight": 0.6, "eyeLookUpLeft": 0.4}, time=1.5),
    ]
    path = export_gltf(real_rig, tmp_path / "face.glb", animation=frames)
    report = validate(node_dir, path)
    assert errors_of(report) == []
    assert report["issues"]["numWarnings"] == 0, [m for m in report["issues"]["messages"] if m["severity"] == 1][:5]
    import pygltflib

    from shiwa.rig.albedo import rig_albedo

    gltf = pygltflib.GLTF2().load(str(path))  # eyes and lips coloured, landmarks for the viewer
    # the built-in head has UVs: its colours are the baked albedo texture, not COLOR_0
    prim = gltf.meshes[0].primitives[0]
    assert prim.attributes.COLOR_0 is None and prim.attributes.TEXCOORD_0 is not None
    skin = gltf.materials[prim.material]
    assert skin.pbrMetallicRoughness.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    assert gltf.images[gltf.textures[skin.pbrMetallicRoughness.baseColorTexture.index].source].name == "albedo"
    assert rig_albedo(real_rig) is not None
    assert set(gltf.extensions[EXTENSION]["landmarks"]) == set(real_rig.landmarks)
    r = three_load(node_dir, path)
    rt = real_rig.runtime
    names = [m.name for m in rt.muscles] + [f"wrinkle_{w.name}" for w in rt.wrinkles]
    fixes = gltf.extensions[EXTENSION]["correctives"]  # NORMAL-only (gltf_correctives): a preset's, a mix's
    names += [f["name"] for f in fixes]
    assert [f["controls"] for f in fixes][:len(PRESETS)] == [[p] for p in PRESETS]
    assert r["targetNames"] == names
    assert [c["name"] for c in r["clips"]] == ["performance", *PRESETS]
    src = vertex_layout(real_rig).source  # the head's vertices in its own order, then the UV seams' copies
    for pos, s, f in zip(r["positions"], samples_from(frames), frames):
        ref = evaluate_sample(rt, s)
        assert np.abs(pos - ref[src]).max() < TOLERANCE_M
        own = real_rig.evaluate(f.controls, n_s=f.n_s, n_t=f.n_t, head=f.head)
        assert np.abs(pos - own[src]).max() < TOLERANCE_M
        mesh = real_rig.to_mesh_frame(own)  # the rig frame is the head's
        assert np.abs(pos[: len(mesh)] - mesh).max() < TOLERANCE_M


def test_real_rig_demo_timeline(real_rig, node_dir, tmp_path):
    """The demo performance baked at 30 fps; three.js checked at every 24th sample."""
    from shiwa.anim.timeline import demo_timeline

    timeline = demo_timeline()
    path = export_gltf(real_rig, tmp_path / "demo.glb", animation=timeline, fps=30)
    assert path.stat().st_size < 40e6  # sparse float32 targets keep the file small
    samples = samples_from(timeline, fps=30)
    pick = list(range(0, len(samples), 24))
    r = three_load(node_dir, path, times=",".join(repr(samples[i].time) for i in pick))
    assert r["clips"][0]["duration"] == pytest.approx(timeline.duration, abs=1e-5)
    rt = real_rig.runtime
    for pos, i in zip(r["positions"], pick):
        assert np.abs(pos - evaluate_sample(rt, samples[i])[vertex_layout(real_rig).source]).max() < TOLERANCE_M


# -- the command ---------------------------------------------------------------------------------
def test_cli_export_glb_and_frames(tmp_path, monkeypatch, capsys):
    from shiwa import cli
    from shiwa.export import cli as export_cli

    monkeypatch.setattr(export_cli, "rig_from_args", lambda mesh, landmarks, quality=None: tiny_runtime())
    assert cli.main(["export", "--out", str(tmp_path / "a.glb")]) == 0
    assert (tmp_path / "a.glb").read_bytes()[:4] == b"glTF"
    assert "a.glb" in capsys.readouterr().out
    assert cli.main(["export", "--out", str(tmp_path / "seq"), "--frames", "ply"]) == 0
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["frame_00000.ply"]

    from shiwa.anim.timeline import Keyframe, Timeline, save_timeline

    tl = save_timeline(Timeline([Keyframe(0.0, {}), Keyframe(0.5, {"jaw": 1.0})]), tmp_path / "t.json")
    assert cli.main(["export", "--out", str(tmp_path / "t.glb"), "--timeline", str(tl), "--fps", "8"]) == 0
    import pygltflib

    g = pygltflib.GLTF2().load(str(tmp_path / "t.glb"))
    assert g.animations[0].name == "performance"
    assert g.accessors[g.animations[0].samplers[0].input].count == 5  # 0.5 s at 8 fps, both ends
    assert cli.main(["export", "--out", str(tmp_path / "tseq"), "--frames", "obj", "--timeline", str(tl),
                     "--fps", "4"]) == 0
    assert len(list((tmp_path / "tseq").glob("frame_*.obj"))) == 3


def test_cli_export_bad_arguments(tmp_path, capsys):
    from shiwa import cli
    from shiwa.export.cli import cli_export, rig_from_args

    assert cli.main(["export", "--out", str(tmp_path / "a.obj")]) == 2
    assert "expected --out to name a .glb" in capsys.readouterr().err
    assert cli.main(["export", "--out", str(tmp_path / "a.glb"), "--frames", "obj"]) == 2
    assert "a folder for --frames obj" in capsys.readouterr().err
    with pytest.raises(ExportError, match="expected --mesh with --landmarks"):
        rig_from_args(None, "head_landmarks.json")
    import argparse

    with pytest.raises(ExportError, match=".glb"):
        cli_export(argparse.Namespace(out=str(tmp_path / "x.gltf"), frames=None))


def test_capture_export_keeps_its_own_frame_times(tmp_path, monkeypatch, node_dir):
    from shiwa import cli
    from shiwa.anim.capture import load_capture
    from shiwa.export import cli as export_cli

    rt = tiny_runtime()
    monkeypatch.setattr(export_cli, "rig_from_args", lambda mesh, landmarks, quality=None: rt)
    csv = tmp_path / "take.csv"
    csv.write_text("time,jawOpen,browInnerUp,zygomaticus_major_left,head_yaw,head_pitch,head_roll\n"
                   "0.00,0.0,0.0,0.0,0.0,0.0,0.0\n"
                   "0.04,0.3,0.5,0.2,0.1,0.0,0.0\n"
                   "0.10,0.6,1.0,0.9,0.2,-0.1,0.05\n")
    out = tmp_path / "cap.glb"
    assert cli.main(["export", "--out", str(out), "--capture", str(csv), "--fps", "60"]) == 0
    r = three_load(node_dir, out)
    np.testing.assert_allclose(r["times"], [0.0, 0.04, 0.10], atol=1e-6)  # not resampled to 60 fps
    for pos, s in zip(r["positions"], samples_from(load_capture(csv))):
        assert np.abs(pos - evaluate_sample(rt, s)).max() < TOLERANCE_M
    assert np.abs(r["positions"][2] - rt.rest_vertices).max() > 5e-3


def test_cli_export_of_a_mesh_with_landmarks(tmp_path, node_dir):
    """--mesh/--landmarks: a rig built from the MediaPipe canonical face, exported and valid."""
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "mediapipe-canonical-face"
    if not (data / "canonical_face_model.obj").is_file():
        pytest.skip(f"the MediaPipe canonical face is not at {data}")
    from shiwa import cli
    from shiwa.anim.timeline import Keyframe, Timeline, save_timeline

    tl = save_timeline(Timeline([Keyframe(0.0, {}), Keyframe(0.4, {"surprise": 1.0, "jawOpen": 0.5})]), tmp_path / "t.json")
    out = tmp_path / "mp.glb"
    assert cli.main(["export", "--out", str(out), "--timeline", str(tl), "--fps", "5",
                     "--mesh", str(data / "canonical_face_model.obj"), "--landmarks", str(data / "landmarks.json")]) == 0
    report = validate(node_dir, out)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    r = three_load(node_dir, out)
    from shiwa.runtime.actuators import MUSCLES

    assert len(r["times"]) == 3
    muscles = [n for n in r["targetNames"] if not n.startswith(("wrinkle_", "corrective_"))]
    assert muscles and set(muscles) <= set(MUSCLES)
    assert len(r["targetNames"]) > len(muscles)  # wrinkle regions too
    assert np.abs(r["positions"][-1] - r["positions"][0]).max() > 1e-3  # the face moved
