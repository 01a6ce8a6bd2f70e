"""Reading a mesh file keeps the file's own vertices, in its order, with UVs as corner data."""

from pathlib import Path

import numpy as np
import pytest

from shiwa.errors import MeshError
from shiwa.mesh import Mesh, load_mesh, read_obj

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "ict-facekit"

# two quads sharing an edge, with a UV seam along it (vertex 2 and 3 have two vt each)
SEAM_OBJ = """# a comment with a Latin-1 byte: \xe9
mtllib skin.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
vt 0 0
vt 0.5 0
vt 0.5 1
vt 0 1
vt 0.6 0
vt 1 0
vt 1 1
vt 0.6 1
g left
usemtl M_Skin
f 1/1 2/2 3/3 4/4
g right
usemtl M_Lashes
f -5/5 -2/6 -1/7 -4/8
"""


def write(tmp_path, text, name="m.obj"):
    p = tmp_path / name
    p.write_bytes(text.encode("latin-1"))
    return p


def test_obj_keeps_one_vertex_per_v_line_in_order_and_uvs_per_corner(tmp_path):
    m = load_mesh(write(tmp_path, SEAM_OBJ))
    assert m.vertices.shape == (6, 3)  # not split at the UV seam
    np.testing.assert_array_equal(m.vertices[4], [2, 0, 0])
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    assert m.uv.shape == (4, 3, 2)
    np.testing.assert_allclose(m.uv[2], [[0.6, 0], [1, 0], [1, 1]])  # the seam's other side
    np.testing.assert_allclose(m.uv[0, 1], [0.5, 0])
    assert m.materials == ("M_Skin", "M_Lashes") and m.groups == ("left", "right")
    np.testing.assert_array_equal(m.face_material, [0, 0, 1, 1])
    np.testing.assert_array_equal(m.face_group, [0, 0, 1, 1])
    assert m.material_libraries == (str(tmp_path / "skin.mtl"),)
    labels, names = m.vertex_labels()
    assert [names[i] for i in labels[[0, 3, 4, 5]]] == ["M_Skin", "M_Skin", "M_Lashes", "M_Lashes"]


def test_obj_without_texture_coordinates_has_no_uv(tmp_path):
    m = read_obj(write(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n"))
    assert m.uv is None and m.face_material is None and m.materials == ()
    assert m.vertex_labels()[0].tolist() == [-1, -1, -1]


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "no index 0"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", r"indices in \[1, 3\]"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "at least 3 vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "integer vertex indices"),
    ("v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "3 numbers on every 'v' line"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    ("# nothing\n", "no faces|vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n", r"texture indices in \[1, 1\]"),
])
def test_bad_obj_files_name_what_was_expected(tmp_path, text, message):
    with pytest.raises(MeshError, match=message):
        read_obj(write(tmp_path, text))


def test_mesh_checks_its_corner_data():
    v = np.eye(3)
    with pytest.raises(MeshError, match=r"uv of shape \(1, 3, 2\)"):
        Mesh(v, [[0, 1, 2]], uv=np.zeros((3, 2)))
    with pytest.raises(MeshError, match="face_material"):
        Mesh(v, [[0, 1, 2]], face_material=[3], materials=("a",))


def test_the_ict_head_keeps_its_26719_vertices_and_its_parts():
    if not ICT.is_dir():
        pytest.skip(f"ICT-FaceKit data not found at {ICT}")
    m = load_mesh(ICT / "generic_neutral_mesh.obj")
    assert m.vertices.shape == (26719, 3)  # the file's v lines; trimesh's loader gave 28,911
    labels, names = m.vertex_labels()
    by_name = {n: np.flatnonzero(labels == i) for i, n in enumerate(names)}
    # SOURCE.txt's vertex ranges
    assert by_name["M_IrisLeft"].min() == 22221 and by_name["M_IrisLeft"].max() == 23020
    assert by_name["M_Teeth"].min() == 17039 and by_name["M_Teeth"].max() == 21450
    # the landmark vertices are where landmarks.json says
    import json

    spec = json.loads((ICT / "landmarks.json").read_text())["landmarks"]
    for name, item in spec.items():
        np.testing.assert_allclose(m.vertices[item["vertex"]], item["point"], atol=1e-4, err_msg=name)
