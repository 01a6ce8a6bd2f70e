"""Triangle soups: an STL is welded when read (it has no shared vertices to keep); any other
file whose triangles do not share vertices is refused with a clear error instead of rigging
torn apart."""

import numpy as np
import pytest

import shiwa
from shiwa.errors import MeshError
from shiwa.mesh import coincident_vertices, load_mesh, weld


def _soup(v, f):
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)


def test_weld_merges_coincident_corners_in_order_of_first_use():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    sv, sf = _soup(v, f)
    assert coincident_vertices(sv) == 2
    wv, wf = weld(sv, sf)
    np.testing.assert_array_equal(wv, v)
    np.testing.assert_array_equal(wf, f)


def _head_with_landmarks():
    from shiwa.head.builtin import builtin_head

    h = builtin_head("low")
    return np.asarray(h.vertices), np.asarray(h.faces), {k: np.asarray(p) for k, p in h.landmarks.items()}


def test_an_stl_is_welded_when_read_and_rigs_whole(tmp_path):
    import trimesh

    v, f, lm = _head_with_landmarks()
    path = tmp_path / "head.stl"
    trimesh.Trimesh(v, f, process=False).export(path)
    raw = trimesh.load(path, process=False, force="mesh")
    assert coincident_vertices(np.asarray(raw.vertices)) > 0.5 * len(raw.vertices)  # the file is a soup
    m = load_mesh(path)
    assert coincident_vertices(m.vertices) == 0 and len(m.faces) == len(f)
    assert len(m.vertices) <= len(v)
    rig = shiwa.build_rig(path, lm, refine=False)
    # the forehead moves as one sheet: no triangle leaves its neighbours
    x = rig.evaluate({"surprise": 1.0})
    e = np.sort(np.concatenate([rig.faces[:, [0, 1]], rig.faces[:, [1, 2]], rig.faces[:, [2, 0]]]), axis=1)
    shared = np.unique(e, axis=0, return_counts=True)[1]
    assert (shared == 2).mean() > 0.95  # edges shared by two faces: a connected surface
    assert np.isfinite(x).all()


def test_a_soup_in_another_format_is_refused_with_the_fix(tmp_path):
    v, f, lm = _head_with_landmarks()
    sv, sf = _soup(v, f)
    with pytest.raises(MeshError, match=r"expected a welded mesh .* triangle soup.*Merge by Distance"):
        shiwa.build_rig((sv, sf), lm)
    obj = tmp_path / "soup.obj"
    obj.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in sv) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in sf))
    with pytest.raises(MeshError, match="triangle soup"):
        shiwa.build_rig(obj, lm)
