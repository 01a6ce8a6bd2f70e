"""The Blender node group script (``maps/blender_wrinkle_maps.py``) in Blender itself: the face
imported from the .glb, the group built and plugged into the skin's Principled BSDF, each
region's weight driven by its shape key. Needs a Python with the ``bpy`` wheel (not a project
dependency): ``python3 -m venv /tmp/bpyenv && /tmp/bpyenv/bin/pip install bpy``, or set
``SHIWA_BPY_PYTHON``."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
BPY_PYTHON = os.environ.get("SHIWA_BPY_PYTHON", "/tmp/bpyenv/bin/python")


def _bpy_available() -> str | None:
    if not Path(BPY_PYTHON).exists():
        return f"no Python with bpy at {BPY_PYTHON} (pip install bpy in a throwaway venv, or set SHIWA_BPY_PYTHON)"
    ok = subprocess.run([BPY_PYTHON, "-c", "import bpy"], capture_output=True, timeout=120)
    return None if ok.returncode == 0 else f"{BPY_PYTHON} cannot import bpy"


def test_blender_builds_and_drives_the_node_group(tmp_path):
    reason = _bpy_available()
    if reason is not None:
        pytest.skip(reason)
    from shiwa.export.gltf import export_gltf
    from shiwa.export.gltf_maps import write_map_pngs
    from shiwa.rig.build import default_rig

    rig = default_rig("low")
    glb = export_gltf(rig, tmp_path / "face.glb", map_size=128)
    write_map_pngs(rig, tmp_path / "maps", size=128)
    run = subprocess.run([BPY_PYTHON, str(HERE / "blender" / "wire_maps.py"), str(glb), str(tmp_path / "maps")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    line = [x for x in run.stdout.splitlines() if x.startswith("RESULT ")]
    assert line, run.stdout[-2000:]
    out = json.loads(line[-1][len("RESULT "):])
    assert out["placed"] >= 1 and out["normal_linked"]
    assert out["inputs"] == [w.name for w in rig.runtime.wrinkles]
    assert {"NORMAL_MAP", "TEX_IMAGE", "SEPARATE_COLOR", "UVMAP"} <= set(out["types"])
    assert out["drivers"] == len(rig.runtime.wrinkles)
    assert out["forehead_left"] == pytest.approx(0.7, abs=1e-6)  # driven by the shape key set to 0.7
    meta = json.loads((tmp_path / "maps" / "wrinkle_maps.json").read_text())
    assert set(meta["normals"] + meta["masks"]) <= set(out["images"])
