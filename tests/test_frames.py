"""OBJ / PLY frame sequences: read back with trimesh, they hold shiwa's evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from gltf_rig import tiny_runtime, tiny_samples

from shiwa.errors import ExportError
from shiwa.export.frames import write_frames
from shiwa.export.samples import evaluate_sample
from shiwa.mesh import vertex_normals


def _stored_normals(path, n_v: int) -> np.ndarray:
    """The normals as written in the file (trimesh may recompute its own)."""
    data = path.read_bytes()
    if path.suffix == ".obj":
        rows = [line.split()[1:] for line in data.decode().splitlines() if line.startswith("vn ")]
        return np.array(rows, dtype=np.float64)
    body = data[data.index(b"end_header\n") + len(b"end_header\n"):]
    return np.frombuffer(body, "<f4", n_v * 6).reshape(n_v, 6)[:, 3:].astype(np.float64)


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_frames_read_back_match_evaluate(tmp_path, fmt):
    rt = tiny_runtime()
    samples = tiny_samples(count=5)
    paths = write_frames(rt, samples, tmp_path / "seq", fmt=fmt, progress=False)
    assert [p.name for p in paths] == [f"frame_{i:05d}.{fmt}" for i in range(5)]
    for p, s in zip(paths, samples):
        mesh = trimesh.load(p, process=False, force="mesh")
        ref = evaluate_sample(rt, s)
        tol = 1e-7 if fmt == "ply" else 1e-8  # float32 vs 9 significant digits
        np.testing.assert_allclose(mesh.vertices, ref, atol=tol)
        np.testing.assert_array_equal(mesh.faces, rt.faces)
        np.testing.assert_allclose(_stored_normals(p, len(ref)), vertex_normals(ref, rt.faces), atol=2e-6)
    assert np.abs(evaluate_sample(rt, samples[2]) - rt.rest_vertices).max() > 5e-3  # frames differ


def test_frames_without_normals(tmp_path):
    rt = tiny_runtime()
    (p,) = write_frames(rt, tiny_samples(count=2)[:1], tmp_path, fmt="obj", normals=False, progress=False)
    text = p.read_text()
    assert "vn " not in text and "\nf 1 2 " in text


def test_frames_bad_input(tmp_path):
    rt = tiny_runtime()
    with pytest.raises(ExportError, match="frame format"):
        write_frames(rt, tiny_samples(), tmp_path, fmt="stl")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ExportError, match="expected a folder"):
        write_frames(rt, tiny_samples(), tmp_path / "file", progress=False)
    with pytest.raises(ExportError, match="at least one frame"):
        write_frames(rt, [], tmp_path, progress=False)
    with pytest.raises(ExportError, match="FaceRig or a RigRuntime"):
        write_frames("rig", tiny_samples(), tmp_path, progress=False)


def test_real_rig_ply_frames(tmp_path):
    try:
        from shiwa.rig.build import default_rig
    except ImportError as exc:
        pytest.skip(f"the face rig is not available yet: {exc}")
    from shiwa.frame import Frame

    rig = default_rig()
    frames = [Frame({}), Frame({"surprise": 1.0, "jawOpen": 0.4}, head=(0.1, 0.0, 0.0))]
    paths = write_frames(rig, frames, tmp_path, fmt="ply", progress=False)  # frame="mesh": the head's own
    rigged = write_frames(rig, frames, tmp_path / "rig", fmt="ply", progress=False, frame="rig")
    for p, q, f in zip(paths, rigged, frames):
        mesh = trimesh.load(p, process=False, force="mesh")
        own = rig.evaluate(f.controls, n_s=f.n_s, n_t=f.n_t, head=f.head)
        np.testing.assert_allclose(mesh.vertices, rig.original_vertices(own), atol=1e-7)
        np.testing.assert_array_equal(mesh.faces, rig.input_surface.faces)
        mesh = trimesh.load(q, process=False, force="mesh")  # the refined mesh, in the head's order
        np.testing.assert_allclose(mesh.vertices, own[rig.mesh_order], atol=1e-7)
        np.testing.assert_array_equal(mesh.faces, rig.mesh_faces)


def test_mesh_frame_needs_a_rig_of_a_mesh(tmp_path):
    with pytest.raises(ExportError, match="frame='mesh'"):
        write_frames(tiny_runtime(), tiny_samples(count=2), tmp_path, frame="mesh", progress=False)
    with pytest.raises(ExportError, match="expected frame in"):
        write_frames(tiny_runtime(), tiny_samples(count=2), tmp_path, frame="world", progress=False)


def test_obj_bytes_keeps_uvs_and_materials(tmp_path):
    """vt (one per distinct value) and usemtl runs, read back by shiwa.mesh.read_obj."""
    from shiwa.export.frames import obj_bytes
    from shiwa.mesh import read_obj

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0.5, 0], [1, 1], [0, 1]]])  # vertex 0: a seam
    path = tmp_path / "q.obj"
    path.write_bytes(obj_bytes(v, f, vertex_normals(v, f), uv=uv, face_material=np.array([1, 0]),
                               materials=("a", "b"), libraries=("q.mtl",)))
    m = read_obj(path)
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_allclose(m.uv, uv)
    assert [m.materials[i] for i in m.face_material] == ["b", "a"]
    assert m.material_libraries == (str(tmp_path / "q.mtl"),)
    assert path.read_text().count("\nvt ") == 5
