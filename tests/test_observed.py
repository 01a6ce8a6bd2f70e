"""The observed basis's build options (shiwa.track.observed); the build itself renders and is
run by ``make solver-basis``."""

import pytest

from shiwa.errors import ShiwaError
from shiwa.track.observed import ICT_DIR, ict_face_paths, main


def test_ict_face_paths_needs_the_mesh_and_its_landmarks(tmp_path):
    assert ict_face_paths(tmp_path) is None
    (tmp_path / "generic_neutral_mesh.obj").write_text("v 0 0 0\n")
    assert ict_face_paths(tmp_path) is None  # landmarks still missing
    (tmp_path / "landmarks.json").write_text("{}")
    assert ict_face_paths(tmp_path) == (tmp_path / "generic_neutral_mesh.obj", tmp_path / "landmarks.json")


def test_unknown_face_is_an_error_naming_the_choices():
    with pytest.raises(ShiwaError, match="builtin") as e:
        main(["--faces", "nobody", "--out", "unused.npz"])
    if ict_face_paths() is None:
        assert str(ICT_DIR) in str(e.value)
