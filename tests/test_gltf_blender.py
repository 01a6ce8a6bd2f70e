"""Blender's bundled glTF importer on shiwa's files, headless through the ``bpy`` wheel.

``bpy`` is no project dependency (a 300 MB wheel pinned to one Python): the test runs where
``SHIWA_BLENDER_PYTHON`` names a Python that imports ``bpy`` (e.g. a throwaway venv with
``pip install bpy``), and skips otherwise."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from shiwa.anim.timeline import demo_timeline
from shiwa.export.gltf import export_gltf

SCRIPT = Path(__file__).parent / "blender" / "import_glb.py"
FRAMES = (0, 48, 91, 134)  # Blender's 24 fps: rest, surprise, anger, happiness holds


@pytest.fixture(scope="module")
def blender_python() -> str:
    exe = os.environ.get("SHIWA_BLENDER_PYTHON")
    if not exe:
        pytest.skip("set SHIWA_BLENDER_PYTHON to a Python with the bpy wheel to run Blender's glTF importer")
    run = subprocess.run([exe, "-c", "import bpy"], capture_output=True, text=True)
    if run.returncode != 0:
        pytest.skip(f"{exe} cannot import bpy: {run.stderr.strip()[-200:]}")
    return exe


def _blender(exe: str, path: Path, frames=FRAMES) -> tuple[dict, np.ndarray | None]:
    out = str(path.with_suffix(""))
    subprocess.run([exe, str(SCRIPT), str(path), out, *map(str, frames)], capture_output=True, text=True, check=True,
                   timeout=600)
    report = json.loads(Path(out + ".json").read_text())
    raw = Path(out + ".f32")
    if "vertices" not in report:
        return report, None
    return report, np.fromfile(raw, np.float32).reshape(len(frames), report["vertices"], 3).astype(np.float64)


def test_blender_imports_the_lean_file_as_the_full_one(blender_python, tmp_path):
    """The lean file (shorts on the grid, undone by the inverse bind matrices) comes into
    Blender with the same armature, shape keys and actions, and plays the demo to the full
    file's vertices within 0.05 mm (the grid's rounding, summed over the targets)."""
    from shiwa.rig.build import default_rig

    rig = default_rig("low")
    full = export_gltf(rig, tmp_path / "full.glb", animation=demo_timeline())
    lean = export_gltf(rig, tmp_path / "lean.glb", animation=demo_timeline(), positions="int16", viewer_data=False)
    a, xa = _blender(blender_python, full)
    b, xb = _blender(blender_python, lean)
    assert a["result"] == b["result"] == ["FINISHED"]
    for key in ("vertices", "shape_keys", "armatures", "actions"):
        assert a[key] == b[key], key
    assert "performance" in b["actions"]
    assert np.abs(xa - xa[0]).max() > 5e-3  # the demo moves the face (by about 10 mm)
    assert np.abs(xa - xb).max() < 5e-5


def test_blender_refuses_or_imports_the_compressed_file(blender_python, tmp_path):
    """EXT_meshopt_compression: recorded either way (Blender 5.0's importer refuses it)."""
    pytest.importorskip("meshopt", reason="the meshopt encoder (shiwa[compress]) is not installed")
    from shiwa.rig.build import default_rig

    path = export_gltf(default_rig("low"), tmp_path / "z.glb", positions="int16", viewer_data=False, compress=True)
    report, x = _blender(blender_python, path, frames=(0,))
    if report["result"] == ["FINISHED"]:
        assert x is not None and x.shape[1] > 0
    else:
        assert "EXT_meshopt_compression" in (report["error"] or ""), report
