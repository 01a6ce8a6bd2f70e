"""Round trips: a user's head rigged, exported (.glb, OBJ frames) and brought back onto the
original file: the same vertices in the same order, the same UVs, materials and textures.

The synthetic textured head (``textured_head.py``: centimetres, +Z up, a UV seam, an MTL
with a texture and a see-through veil) always runs; the ICT-FaceKit head skips without
../shared.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gltf import errors_of, node_dir, three_load, validate  # noqa: F401  (node_dir: a fixture)
from textured_head import BAND, write_textured_head

from shiwa.errors import ShiwaError
from shiwa.export.frames import write_frames
from shiwa.export.gltf import EXTENSION, export_gltf
from shiwa.frame import Frame
from shiwa.materials import Material, Surface, read_mtl, shell_role, split_seams
from shiwa.mesh import read_obj

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"
FRAMES = [Frame({}, time=0.0), Frame({"surprise": 1.0, "jawOpen": 0.4}, time=1.0)]


def glb_arrays(path: Path):
    """(gltf, accessor reader) of a .glb read by pygltflib."""
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    dtypes = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

    def read(index: int) -> np.ndarray:
        acc = gltf.accessors[index]
        k = ncomp[acc.type]
        out = np.zeros((acc.count, k), np.float64)
        if acc.bufferView is not None:
            view = gltf.bufferViews[acc.bufferView]
            out = np.frombuffer(blob, dtypes[acc.componentType], acc.count * k, view.byteOffset or 0).reshape(-1, k).astype(np.float64)
        if acc.sparse is not None:
            sp = acc.sparse
            iv, vv = gltf.bufferViews[sp.indices.bufferView], gltf.bufferViews[sp.values.bufferView]
            idx = np.frombuffer(blob, dtypes[sp.indices.componentType], sp.count, iv.byteOffset or 0)
            out = out.copy()
            out[idx] = np.frombuffer(blob, "<f4", sp.count * k, vv.byteOffset or 0).reshape(-1, k)
        return out if k > 1 else out[:, 0]

    return gltf, read


def corner_uv_pairs(faces, uv, keep) -> set:
    """{(vertex, u, v)} over the corners of ``faces`` at vertices ``keep`` (a mask), UVs to 6 places."""
    f = np.asarray(faces).ravel()
    t = np.round(np.asarray(uv, dtype=np.float64).reshape(-1, 2), 6)
    m = keep[f]
    return set(zip(f[m].tolist(), t[m, 0].tolist(), t[m, 1].tolist()))


def check_glb_against_file(rig, path: Path, vertices, faces, uv):
    """The .glb's first V0 vertices are the file's, in order; a morph target at weight 1 is the
    rig's rest plus its muscle field, brought back onto the file; TEXCOORD_0 at each original vertex's corners is the file's vt."""
    gltf, read = glb_arrays(path)
    prims = gltf.meshes[0].primitives
    attrs = prims[0].attributes
    assert all(p.attributes.POSITION == attrs.POSITION for p in prims)  # one vertex list
    ext = gltf.extensions[EXTENSION]["vertices"]
    n0 = len(vertices)
    assert (ext["mesh"], ext["refined"]) == (n0, len(rig.order))
    pos = read(attrs.POSITION)
    assert len(pos) == ext["total"]
    np.testing.assert_allclose(rig.transform.invert(pos[:n0]), vertices, atol=2e-6 / rig.transform.scale)
    # every seam copy sits where the vertex it copies sits
    seams = read(ext["seams"]).astype(np.int64) if "seams" in ext else np.zeros(0, np.int64)
    assert len(seams) == ext["total"] - ext["refined"]
    np.testing.assert_array_equal(pos[ext["refined"]:], pos[seams])
    # a muscle's morph target
    names = gltf.meshes[0].extras["targetNames"]
    k = names.index("frontalis_inner_left")
    moved = pos + read(prims[0].targets[k]["POSITION"])
    field = next(m for m in rig.muscle_fields if m.name == "frontalis_inner_left")
    dense = rig.rest_vertices.copy()
    dense[field.indices] += field.displacement
    want = rig.original_vertices(dense)
    assert np.abs(want - vertices).max() > 1e-3 / rig.transform.scale  # it moves the file's vertices
    np.testing.assert_allclose(rig.transform.invert(moved[:n0]), want, atol=2e-6 / rig.transform.scale)
    # UVs: at each original vertex, the file's corner UVs (glTF's v runs down: flipped back)
    texcoord = read(attrs.TEXCOORD_0)
    mesh_of = np.concatenate([np.arange(ext["refined"]), seams])
    keep = np.zeros(ext["total"], dtype=bool)
    keep[:n0] = True
    keep[ext["refined"]:] = seams < n0
    glb_faces = np.concatenate([read(p.indices).astype(np.int64).reshape(-1, 3) for p in prims])
    corners = glb_faces.ravel()[keep[glb_faces.ravel()]]
    ours = {(int(mesh_of[i]), round(float(texcoord[i, 0]), 6), round(1.0 - float(texcoord[i, 1]), 6)) for i in corners}
    theirs = corner_uv_pairs(faces, uv, np.ones(n0, dtype=bool))
    assert ours == theirs
    return gltf


# -- the synthetic textured head -------------------------------------------------------------------
@pytest.fixture(scope="module")
def textured(tmp_path_factory):
    import shiwa

    head = write_textured_head(tmp_path_factory.mktemp("head"))
    rig = shiwa.build_rig(head.obj, head.landmarks, quality="medium")
    return head, rig


def test_rig_carries_the_surface(textured):
    head, rig = textured
    s = rig.surface
    assert len(rig.order) > head.vertices.shape[0]  # refined: the round trip covers that too
    assert s.faces is rig.faces or np.array_equal(s.faces, rig.faces)
    assert [m.name for m in s.materials] == ["skin", "eyes", "veil"]
    skin, eyes, veil = s.materials
    assert skin.texture == head.texture.resolve() and skin.alpha_mode == "OPAQUE"
    assert eyes.base_color[:3] == pytest.approx((0.8, 0.78, 0.75)) and eyes.texture is None
    assert veil.alpha_mode == "BLEND" and veil.base_color[3] == pytest.approx(0.35)
    # each refined face keeps its original face's material: every material covers the area it did
    from shiwa.mesh import face_normals

    def areas(v, f, fm):
        return np.bincount(fm, weights=0.5 * np.linalg.norm(face_normals(v, f, unit=False), axis=1), minlength=3)

    before = areas(rig.transform.apply(head.vertices), head.faces, head.material)
    np.testing.assert_allclose(areas(rig.rest_vertices, rig.faces, s.face_material), before, rtol=0.02)
    np.testing.assert_array_equal(rig.input_surface.faces, head.faces)


def test_glb_round_trip(textured, node_dir, tmp_path):  # noqa: F811
    head, rig = textured
    path = export_gltf(rig, tmp_path / "head.glb", animation=FRAMES)
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    gltf = check_glb_against_file(rig, path, head.vertices, head.faces, head.uv)
    mats = {m.name: m for m in gltf.materials}
    assert set(mats) == {"skin", "eyes", "veil"}
    assert gltf.meshes[0].primitives[0].attributes.COLOR_0 is None  # the user's own look, untinted
    assert mats["veil"].alphaMode == "BLEND" and mats["skin"].alphaMode in (None, "OPAQUE")
    assert mats["veil"].pbrMetallicRoughness.baseColorFactor == pytest.approx([0.9, 0.9, 1.0, 0.35])
    tex = mats["skin"].pbrMetallicRoughness.baseColorTexture.index
    image = gltf.images[gltf.textures[tex].source]
    view = gltf.bufferViews[image.bufferView]
    embedded = gltf.binary_blob()[view.byteOffset: view.byteOffset + view.byteLength]
    assert image.mimeType == "image/png" and embedded == head.texture.read_bytes()
    assert [gltf.materials[p.material].name for p in gltf.meshes[0].primitives] == ["skin", "eyes", "veil"]
    # three.js: one mesh per primitive over the same vertices, the texture on the skin, the veil see-through
    r = three_load(node_dir, path)
    by_name = {m["name"]: m for m in r["materials"]}
    assert all(m["sharesPositions"] and m["hasUv"] for m in r["materials"])
    assert by_name["skin"]["map"] == "skin" and not by_name["skin"]["transparent"]
    assert by_name["veil"]["transparent"] and by_name["veil"]["opacity"] == pytest.approx(0.35)
    n0 = len(head.vertices)
    own = rig.evaluate(FRAMES[1].controls)
    np.testing.assert_allclose(rig.transform.invert(r["positions"][1][:n0]), rig.original_vertices(own),
                               atol=1e-6 / rig.transform.scale * 100)


def test_obj_frames_in_the_mesh_frame(textured, tmp_path):
    head, rig = textured
    paths = write_frames(rig, FRAMES, tmp_path / "frames", progress=False)  # frame="mesh" by default
    for p, f in zip(paths, FRAMES):
        m = read_obj(p)
        assert m.vertices.shape == head.vertices.shape
        np.testing.assert_allclose(m.vertices, rig.original_vertices(rig.evaluate(f.controls)), atol=1e-6)
        np.testing.assert_array_equal(m.faces, head.faces)
        np.testing.assert_allclose(m.uv, head.uv, atol=1e-9)
        assert m.materials == ("skin", "eyes", "veil")
        np.testing.assert_array_equal(m.face_material, head.material)
        assert [Path(x).resolve() for x in m.material_libraries] == [head.mtl.resolve()]
    assert np.abs(read_obj(paths[1]).vertices - head.vertices).max() > 0.1  # cm: the face moved


def test_refined_corner_uvs_follow_their_own_side_of_a_seam():
    """Two triangles sharing the edge 0-2 with different UVs on either side; the edge's midpoint
    (vertex 4, half of 0 and half of 2) gets each side's own midpoint UV."""
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [[0.5, 0.0], [0.9, 1.0], [0.0, 1.0]]])
    s = Surface(faces, uv, np.array([0, 1]), (Material("a"), Material("b")))
    tri = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3], [0, 2, 1]])
    w = np.array([[1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [0.5, 0.5, 0.0]])
    refined = np.array([[0, 1, 4], [4, 1, 2], [0, 4, 3], [4, 2, 3]])
    r = s.refined(refined, tri, w, np.array([0, 0, 1, 1]))
    np.testing.assert_allclose(r.uv[0], [[0, 0], [1, 0], [0.5, 0.5]])
    np.testing.assert_allclose(r.uv[1], [[0.5, 0.5], [1, 0], [1, 1]])
    np.testing.assert_allclose(r.uv[2], [[0.5, 0], [0.7, 0.5], [0, 1]])
    np.testing.assert_allclose(r.uv[3], [[0.7, 0.5], [0.9, 1], [0, 1]])
    np.testing.assert_array_equal(r.face_material, [0, 0, 1, 1])
    with pytest.raises(ShiwaError, match="inside its original face"):
        s.refined(refined, tri, w, np.array([0, 0, 0, 1]))  # a corner of face 1 is not in face 0


def test_split_seams_appends_copies_after_the_vertices():
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [[0.5, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    corners, source, vuv = split_seams(faces, uv, 5)  # vertex 4 in no face
    np.testing.assert_array_equal(source, [0, 1, 2, 3, 4, 0])
    np.testing.assert_array_equal(corners, [[0, 1, 2], [5, 2, 3]])
    np.testing.assert_allclose(vuv, [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0], [0.5, 0]])
    np.testing.assert_allclose(vuv[corners], uv)


def test_read_mtl(tmp_path):
    from PIL import Image

    (tmp_path / "tex").mkdir()
    Image.new("RGB", (2, 2), (10, 20, 30)).save(tmp_path / "tex" / "a b.png")
    mtl = tmp_path / "m.mtl"
    mtl.write_text("newmtl Skin\nKd 0.5 0.4 0.3\nmap_Kd -bm 1 tex/a b.png\nmap_Bump tex\\a b.png\n"
                   "newmtl Glass\nKd 1\nTr 0.75\nnewmtl Lost\nmap_Kd nowhere.png\nnewmtl M_EyeOcclusion\nKd 0 0 0\n")
    with pytest.warns(RuntimeWarning, match="nowhere.png"):
        mats = read_mtl(mtl)
    assert mats["Skin"].base_color == pytest.approx((0.5, 0.4, 0.3, 1.0))
    assert mats["Skin"].texture == (tmp_path / "tex" / "a b.png").resolve() == mats["Skin"].normal_texture
    assert mats["Glass"].alpha_mode == "BLEND" and mats["Glass"].base_color == pytest.approx((1, 1, 1, 0.25))
    assert mats["Lost"].texture is None and mats["Lost"].alpha_mode == "OPAQUE"
    occ = mats["M_EyeOcclusion"]
    assert occ.alpha_mode == "BLEND" and occ.role == "eye_occlusion" and occ.base_color[3] < 1
    with pytest.warns(RuntimeWarning, match="missing.mtl"):
        assert read_mtl(tmp_path / "missing.mtl") == {}
    with pytest.raises(ShiwaError, match="expected 3 numbers"):
        (tmp_path / "bad.mtl").write_text("newmtl x\nKd 1 red 2\n")
        read_mtl(tmp_path / "bad.mtl")
    with pytest.raises(ShiwaError, match="alpha_mode"):
        Material("x", alpha_mode="MASK")
    assert [shell_role(n) for n in ("M_EyeBlend", "M_LacrimalFluid", "M_Face")] == ["eye_blend", "lacrimal_fluid", None]


def test_a_missing_library_warns_and_the_rig_still_builds(tmp_path):
    import shiwa

    head = write_textured_head(tmp_path)
    head.mtl.unlink()
    with pytest.warns(RuntimeWarning, match="head.mtl"):
        rig = shiwa.build_rig(head.obj, head.landmarks, quality="low", refine=False)
    assert [m.defined for m in rig.surface.materials] == [False, False, False]
    assert rig.surface.uv is not None


# -- the ICT-FaceKit head ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ict():
    if not (ICT / "generic_neutral_mesh.obj").is_file():
        pytest.skip(f"the ICT-FaceKit head is not at {ICT}")
    import shiwa

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # its MTL file is not shipped (SOURCE.txt)
        rig = shiwa.build_rig(ICT / "generic_neutral_mesh.obj", ICT / "landmarks.json")
    return read_obj(ICT / "generic_neutral_mesh.obj"), rig


def test_ict_glb_round_trip(ict, node_dir, tmp_path):  # noqa: F811
    mesh, rig = ict
    path = export_gltf(rig, tmp_path / "ict.glb")
    report = validate(node_dir, path)
    assert errors_of(report) == [] and report["issues"]["numWarnings"] == 0
    gltf = check_glb_against_file(rig, path, mesh.vertices, mesh.faces, mesh.uv)
    modes = {m.name: m.alphaMode for m in gltf.materials}
    assert set(modes) == set(mesh.materials)
    assert {k for k, v in modes.items() if v == "BLEND"} == {"M_EyeBlend", "M_EyeOcclusion", "M_LacrimalFluid"}


def test_ict_obj_frames(ict, tmp_path):
    mesh, rig = ict
    f = Frame({"happiness": 1.0, "eyeBlinkLeft": 1.0})
    (p,) = write_frames(rig, [f], tmp_path, progress=False)
    back = read_obj(p)
    assert back.vertices.shape == mesh.vertices.shape == (26719, 3)
    np.testing.assert_allclose(back.vertices, rig.original_vertices(rig.evaluate(f.controls)), atol=1e-5)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_allclose(back.uv, mesh.uv, atol=1e-7)
    assert back.materials == mesh.materials
    np.testing.assert_array_equal(back.face_material, mesh.face_material)
    assert np.abs(back.vertices - mesh.vertices).max() > 0.2  # cm
