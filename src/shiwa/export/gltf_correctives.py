"""Corrective NORMAL targets, one per emotion preset, for players that blend normals linearly.

A player shades ``normalize(n_rest + sum_i w_i dn_i)`` (``gltf_targets``). Each ``dn_i`` is
exact for its target alone at weight 1, but a preset drives several overlapping targets at
once, some below 1 (at anger the procerus at 0.6, the glabella fold on the corrugators and
procerus, the bunny-line folds at a time weight of 0.06, eq. 6), and the normal of the summed
shape is no sum of normal changes: 13.7 degrees (p95) off at the glabella at anger, up to 24
degrees where the two forehead regions overlap at surprise (built-in head, before this).

So the rig set carries after the wrinkle targets one target ``corrective_<preset>`` per
preset of ``controls.PRESETS``: POSITION zero (an accessor without data), NORMAL the residual
``n(x_P) - (n_rest + sum_i w_i(P) dn_i)`` at the preset at 1 (``x_P`` its shape, ``w_i(P)``
its baked weights), on the vertices where the residual turns the player's normal by more than
``MIN_DEG``. Its weight in a clip is the frame's value of that preset control (clipped to
[0, 1]; 0 for frames without control values), so at a preset's hold the player's normal is
the exact one up to the byte rounding; between two presets it is a blend of corrected ones
(docs/export.md measures both).
"""

from __future__ import annotations

import numpy as np

from ..mesh import vertex_normals
from ..runtime.fields import RigRuntime
from .gltf_targets import Target
from .samples import Sample

__all__ = ["MIN_DEG", "preset_correctives", "corrective_weights", "PREFIX"]

MIN_DEG = 1.0  # a vertex whose player normal is within this of the exact one needs no correction
PREFIX = "corrective_"


def preset_correctives(rt: RigRuntime, targets: list[Target]) -> list[tuple[str, Target]]:
    """``[(preset, Target)]`` for the rig targets ``targets`` (muscles, then wrinkle regions,
    as ``rig_targets`` lists them); presets whose residual is nowhere above ``MIN_DEG`` are
    left out."""
    from ..runtime.controls import PRESETS
    from .gltf_clips import bake_animation

    rest = np.asarray(rt.rest_vertices, dtype=np.float64)
    faces = np.asarray(rt.faces, dtype=np.int64)
    n0 = vertex_normals(rest, faces)
    out = []
    for preset in PRESETS:
        sample = Sample(0.0, _resolve({preset: 1.0}), controls={preset: 1.0})
        _, weights, _ = bake_animation(rt, [sample])
        x, s = rest.copy(), n0.copy()
        for w, t in zip(weights[0], targets):
            if w:
                x[t.indices] += w * t.position
                s[t.indices] += w * t.normal
        exact = vertex_normals(x, faces)
        cos = np.einsum("ij,ij->i", exact, s) / np.maximum(np.linalg.norm(s, axis=1), 1e-300)
        rows = np.flatnonzero(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) > MIN_DEG)
        if rows.size:
            out.append((preset, Target(PREFIX + preset, rows, np.zeros((rows.size, 3)), exact[rows] - s[rows])))
    return out


def corrective_weights(samples: list[Sample], presets: list[str]) -> np.ndarray:
    """``(T, len(presets))``: each sample's value of each preset control, clipped to [0, 1]."""
    out = np.zeros((len(samples), len(presets)))
    for i, s in enumerate(samples):
        for k, p in enumerate(presets):
            out[i, k] = min(max(float((s.controls or {}).get(p, 0.0)), 0.0), 1.0)
    return out


def _resolve(controls):
    from ..runtime.controls import resolve

    return resolve(controls)
