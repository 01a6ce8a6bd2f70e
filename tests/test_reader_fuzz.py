"""Fuzzing every file reader: whatever the bytes, only shiwa's own errors come out (never a
traceback of another kind). Timeline and capture readers are fuzzed in test_json_input.py."""

import json
import warnings

from hypothesis import HealthCheck, given, settings, strategies as st

from shiwa.errors import ShiwaError
from shiwa.mesh import read_obj
from shiwa.rig.landmarks import load_landmarks

_LINE = st.one_of(
    st.builds(lambda *x: "v " + " ".join(x), *[st.sampled_from(["0", "1", "-2.5", "1e3", "nan", "x", ""])] * 3),
    st.builds(lambda *x: "vt " + " ".join(x), *[st.sampled_from(["0", "0.5", "1", "q"])] * 2),
    st.builds(lambda x: "f " + " ".join(x), st.lists(st.sampled_from(["1", "2", "3", "-1", "0", "4/1", "2//1", "3/x",
                                                                            "9999", "1/2/3"]), max_size=5)),
    st.sampled_from(["usemtl a", "g left", "o", "mtllib m.mtl", "s 1", "# c", "", "vn 0 0 1", "l 1 2"]),
    st.text(max_size=12),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(_LINE, max_size=14), raw=st.binary(max_size=16))
def test_obj_reader_raises_only_shiwa_errors(tmp_path, lines, raw):
    p = tmp_path / "f.obj"
    p.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass") + raw)
    try:
        read_obj(p)
    except ShiwaError:
        pass


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(st.one_of(
    st.sampled_from(["newmtl a", "newmtl", "Kd 1 1 1", "Kd x", "Kd 1", "d 0.5", "d q", "Tr 2", "map_Kd t.png",
                     "map_Kd -bm 1", "norm n.png", "# x", ""]), st.text(max_size=10)), max_size=10))
def test_mtl_reader_raises_only_shiwa_errors(tmp_path, lines):
    from shiwa.materials import read_mtl

    p = tmp_path / "m.mtl"
    p.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # missing textures warn, by design
        try:
            read_mtl(p)
        except ShiwaError:
            pass


_json = st.recursive(st.none() | st.booleans() | st.floats() | st.integers(-5, 10**6) | st.text(max_size=6),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.sampled_from(
                         ["landmarks", "nose_tip", "vertex", "point", "chin", "x"]), c, max_size=4), max_leaves=16)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=_json)
def test_landmarks_reader_raises_only_shiwa_errors(tmp_path, data):
    import numpy as np

    p = tmp_path / "l.json"
    p.write_text(json.dumps(data))
    for source in (p, data):
        try:
            load_landmarks(source, np.zeros((4, 3)))
        except ShiwaError:
            pass


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(raw=st.binary(max_size=400), suffix=st.sampled_from([".ply", ".stl", ".glb", ".gltf", ".off"]),
       head=st.sampled_from([b"", b"ply\nformat ascii 1.0\n", b"solid x\n", b"glTF\x02\x00\x00\x00", b"{\"asset\":"]))
def test_other_mesh_formats_raise_only_shiwa_errors(tmp_path, raw, suffix, head):
    from shiwa.mesh import load_mesh

    p = tmp_path / f"m{suffix}"
    p.write_bytes(head + raw)
    try:
        load_mesh(p)
    except ShiwaError:
        pass
