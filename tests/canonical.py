"""The MediaPipe canonical face from ../shared/data, in metres, for the tests that use it.

Tests calling ``canonical_face()`` skip, with the reason, where the data is absent (a clone
without ``../shared``).
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "mediapipe-canonical-face"


@lru_cache(maxsize=1)
def _read():
    vertices, faces = [], []
    for line in (DATA / "canonical_face_model.obj").read_text().splitlines():
        t = line.split()
        if t and t[0] == "v":
            vertices.append([float(x) for x in t[1:4]])
        elif t and t[0] == "f":
            faces.append([int(x.split("/")[0]) - 1 for x in t[1:4]])
    v = np.array(vertices) * 0.01  # the file is in centimetres
    spec = json.loads((DATA / "landmarks.json").read_text())["landmarks"]
    return v, np.array(faces), {k: v[item["vertex"]] for k, item in spec.items()}


def canonical_face():
    """(vertices (V, 3) m, faces (F, 3), landmarks name -> (3,) m); skips if the data is absent."""
    if not DATA.is_dir():
        pytest.skip(f"canonical face data not found at {DATA}")
    return _read()
