"""``shiwa check``: a head's parts and the controls that fold or crease it, on its own vertices."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shiwa.cli import main
from shiwa.rig.check import check_report, control_set
from shiwa.errors import ShiwaError


def test_the_built_in_head_report_matches_the_quality_measure(tmp_path, capsys):
    import shiwa
    from shiwa.rig.quality import rig_quality

    out = tmp_path / "report.json"
    assert main(["check", "--quality", "low", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    rig = shiwa.default_rig("low")
    measured = rig_quality(rig)
    assert report["controls_checked"] == len(measured.results)
    failing = {r.control: r for r in measured.failing()}
    assert {f["control"] for f in report["failing"]} == set(failing)
    assert report["clean"] == len(measured.results) - len(failing)
    for f in report["failing"]:
        r = failing[f["control"]]
        assert (f["folded_faces"], f["creased_edges"]) == (r.folds, r.creases)
        assert f["near"] and all(n in rig.landmarks for n in f["near"])
    # worst first, and the printout says as much
    counts = [f["folded_faces"] + f["creased_edges"] for f in report["failing"]]
    assert counts == sorted(counts, reverse=True)
    text = capsys.readouterr().out
    assert f"{report['clean']} clean, {len(failing)} fold" in text
    assert report["failing"][0]["control"] in text


def test_strict_fails_only_when_something_folds_or_creases(tmp_path):
    assert main(["check", "--quality", "low", "--controls", "jawOpen", "--strict"]) == 1
    assert main(["check", "--quality", "low", "--controls", "AU1,AU2", "--strict"]) == 0
    assert main(["check", "--quality", "low", "--controls", "jawOpen"]) == 0  # reported, not failed


def test_control_sets_and_bad_names():
    from shiwa.runtime.controls import ARKIT_BLENDSHAPES, PRESETS

    assert control_set("presets") == PRESETS
    assert control_set("arkit") == ARKIT_BLENDSHAPES
    assert control_set("AU1, jawOpen") == ("AU1", "jawOpen")
    with pytest.raises(ShiwaError, match=r"--controls: .*'jawOpn'.*did you mean jawOpen"):
        control_set("AU1,jawOpn")


def test_bad_arguments_are_clear_errors_and_write_nothing(tmp_path, capsys):
    assert main(["check", "--quality", "low", "--controls", "smile"]) == 2
    assert "--controls" in capsys.readouterr().err
    assert main(["check", "--quality", "low", "--json", str(tmp_path)]) == 2  # a folder
    assert "--json" in capsys.readouterr().err
    assert main(["check", "--quality", "low", "--sheet", str(tmp_path / "s.jpg")]) == 2
    assert ".png" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _write_obj(path, v, f):
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def test_the_trouble_is_named_on_the_files_own_vertices_in_its_own_order(tmp_path):
    """The same face written twice, its vertices in two orders: the report names the same
    places (the same positions) through each file's own indices."""
    import shiwa
    from shiwa.mesh import load_mesh
    from shiwa.rig.landmarks import load_landmarks
    from shiwa.track.basis import canonical_face_paths

    mesh_path, lm_path = canonical_face_paths()
    mesh = load_mesh(mesh_path)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    points = {k: np.asarray(p, dtype=float).tolist() for k, p in load_landmarks(lm_path, v).items()}
    perm = np.random.default_rng(3).permutation(len(v))  # new file's vertex k = old vertex perm[k]
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(len(perm))
    reports = []
    for name, verts, faces in (("a", v, f), ("b", v[perm], inverse[f])):
        obj = tmp_path / f"{name}.obj"
        _write_obj(obj, verts, faces)
        lm = tmp_path / f"{name}.json"
        lm.write_text(json.dumps({"units": "centimetre", "landmarks": points}))
        rig = shiwa.build_rig(obj, lm)
        reports.append((check_report(rig, ["AU27", "AU43", "mouthClose"]), verts))
    (ra, va), (rb, vb) = reports
    assert [x["control"] for x in ra["failing"]] == [x["control"] for x in rb["failing"]]
    assert ra["failing"], "the premise: something fails on this coarse face"
    for fa, fb in zip(ra["failing"], rb["failing"]):
        assert fa["file_vertices"] and max(fa["file_vertices"]) < len(va)
        pa = va[fa["file_vertices"]]
        pb = vb[fb["file_vertices"]]
        np.testing.assert_allclose(pa[np.lexsort(pa.T)], pb[np.lexsort(pb.T)], atol=1e-9)


def test_the_sheet_is_drawn(tmp_path):
    from PIL import Image

    sheet = tmp_path / "sheet.png"
    assert main(["check", "--quality", "low", "--controls", "presets", "--sheet", str(sheet)]) == 0
    img = np.asarray(Image.open(sheet))
    assert img.shape[0] > 300 and img.shape[1] > 2 * img.shape[0] - 10
    assert img.std() > 10  # faces drawn, not a blank canvas


def test_where_draws_the_worst_distinct_motions_with_the_trouble_in_red(tmp_path, capsys):
    from PIL import Image

    where = tmp_path / "where.png"
    # jaw, AU27 and jawOpen are one motion: one row for the three
    assert main(["check", "--quality", "low", "--controls", "jaw,AU27,jawOpen", "--where", str(where)]) == 0
    img = np.asarray(Image.open(where)).astype(int)
    assert img.shape[1] == 3 * img.shape[0]
    red = (img[..., 0] > 180) & (img[..., 1] < 60) & (img[..., 2] < 60)
    assert red.sum() > 20
    clean = tmp_path / "clean.png"
    assert main(["check", "--quality", "low", "--controls", "AU1", "--where", str(clean)]) == 0
    assert not clean.exists() and "nothing folds or creases" in capsys.readouterr().out
