"""``shiwa testvectors``: the Python side of the values the viewer's TypeScript is checked against."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from shiwa.blend import blend
from shiwa.errors import ExportError
from shiwa.export import testvectors as tv


def test_file_is_deterministic_and_complete(tmp_path):
    a = tv.write_test_vectors(tmp_path / "a.json")
    b = tv.write_test_vectors(tmp_path / "b.json")
    assert a.read_bytes() == b.read_bytes()
    data = json.loads(a.read_text())
    assert data["version"] == tv.VERSION and data["tolerance"] == {"relative": 1e-6}
    for key in ("blend", "rig", "wrinkleDisplacement", "timeWeight", "regionActivation", "frames"):
        assert data[key], key
    assert {c["order"] for c in data["blend"]} == {1, 2, 3, 4}
    case = data["blend"][5]
    np.testing.assert_allclose(case["r"], blend(np.array(case["v"]), case["n"], order=case["order"]), rtol=0, atol=0)


def test_synthetic_rig_exercises_every_path():
    rt = tv.synthetic_runtime()
    member = np.zeros(len(rt.rest_vertices), dtype=int)
    for w in rt.wrinkles:
        member[w.indices] += 1
    assert member.max() == 2  # two region slots per vertex are used, never more
    assert {w.order for w in rt.wrinkles} >= {1, 2, 3}
    np.testing.assert_allclose(rt.skeleton.weights.sum(axis=1), 1.0, atol=1e-12)
    moved = rt.evaluate({"jaw": 1.0}) - rt.rest_vertices
    assert np.abs(moved).max() > 1e-3  # the skin moves vertices
    data = tv.reference_vectors()
    frames = data["frames"]
    assert sum(f.get("head") is not None for f in frames) >= 2
    assert any(isinstance(f.get("n_s"), dict) for f in frames) and any(isinstance(f.get("n_s"), float) for f in frames)


def test_frames_are_the_runtime_evaluation():
    rt = tv.synthetic_runtime()
    for f in tv.reference_vectors()["frames"]:
        x = rt.evaluate(f["activations"], n_s=f.get("n_s"), n_t=f.get("n_t"), head=f.get("head"))
        np.testing.assert_array_equal(np.asarray(f["vertices"]).reshape(-1, 3), x)


def test_refuses_a_folder(tmp_path):
    with pytest.raises(ExportError, match="expected a file path for the test vectors"):
        tv.write_test_vectors(tmp_path)


def test_cli(tmp_path, capsys):
    out = tmp_path / "sub" / "v.json"
    assert tv.cli_testvectors(argparse.Namespace(out=str(out))) == 0
    assert json.loads(out.read_text())["frames"]
    assert "wrote" in capsys.readouterr().out
