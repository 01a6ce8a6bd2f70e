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
the exact one up to the byte rounding. Between two presets a linear blend of two corrected
normals is still off (the mix's muscles overlap and the folds ease with ``n_t``): for each
pair of presets that the animation mixes, one more target ``corrective_<p>_<q>`` holds what is
left at the half-and-half mix, weighted ``4 p q`` (docs/export.md measures both).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import vertex_normals
from ..runtime.fields import RigRuntime
from .gltf_targets import Target
from .samples import Sample

__all__ = ["MIN_DEG", "PREFIX", "Corrective", "preset_correctives", "mixed_pairs", "corrective_weights"]

MIN_DEG = 1.0  # a vertex whose player normal is within this of the exact one needs no correction
PREFIX = "corrective_"


@dataclass(frozen=True)
class Corrective:
    """A NORMAL-only target for one preset (``controls = (p,)``, weight: p's value) or for a
    mix of two (``(p, q)``, weight ``4 p q``: 1 at half and half, 0 when either is 0)."""

    controls: tuple[str, ...]
    target: Target


def preset_correctives(rt: RigRuntime, targets: list[Target], pairs=()) -> list[Corrective]:
    """One corrective per preset of ``controls.PRESETS``, then one per pair of ``pairs``, for
    the rig targets ``targets`` (muscles, then wrinkle regions, as ``rig_targets`` lists them).

    A preset's holds ``n(x_P) - (n_rest + sum_i w_i(P) dn_i)`` at the preset at 1; a pair's
    what is left at the half-and-half mix once the two presets' correctives are added at 0.5
    each. Rows: the vertices where that residual turns the player's normal by more than
    ``MIN_DEG``; a corrective with none is left out."""
    from ..runtime.controls import PRESETS

    rest = np.asarray(rt.rest_vertices, dtype=np.float64)
    faces = np.asarray(rt.faces, dtype=np.int64)
    n0 = vertex_normals(rest, faces)
    dense: dict[str, np.ndarray] = {}
    out = []

    def residual(controls: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        x, s = _linear_player(rt, targets, rest, n0, controls)
        for p, v in controls.items():
            if p in dense:
                s += v * dense[p]
        exact = vertex_normals(x, faces)
        cos = np.einsum("ij,ij->i", exact, s) / np.maximum(np.linalg.norm(s, axis=1), 1e-300)
        rows = np.flatnonzero(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) > MIN_DEG)
        return rows, exact[rows] - s[rows]

    singles = []
    for preset in PRESETS:
        rows, dn = residual({preset: 1.0})
        singles.append((preset, rows, dn))
    for preset, rows, dn in singles:  # the pairs see every single corrective (a player adds them all)
        dense[preset] = np.zeros_like(rest)
        dense[preset][rows] = dn
        if rows.size:
            out.append(Corrective((preset,), Target(PREFIX + preset, rows, np.zeros((rows.size, 3)), dn)))
    for a, b in pairs:
        rows, dn = residual({a: 0.5, b: 0.5})
        if rows.size:
            out.append(Corrective((a, b), Target(f"{PREFIX}{a}_{b}", rows, np.zeros((rows.size, 3)), dn)))
    return out


def _linear_player(rt, targets, rest, n0, controls) -> tuple[np.ndarray, np.ndarray]:
    """The bind-pose shape of ``controls`` and the player's unnormalised linear normal sum."""
    from .gltf_clips import bake_animation

    _, weights, _ = bake_animation(rt, [Sample(0.0, _resolve(controls), controls=dict(controls))])
    x, s = rest.copy(), n0.copy()
    for w, t in zip(weights[0], targets):
        if w:
            x[t.indices] += w * t.position
            s[t.indices] += w * t.normal
    return x, s


def mixed_pairs(samples: list[Sample] | None) -> list[tuple[str, str]]:
    """The pairs of presets (``controls.PRESETS`` order) that some sample mixes (both > 0)."""
    from ..runtime.controls import PRESETS

    seen = set()
    for s in samples or ():
        on = [p for p in PRESETS if float((s.controls or {}).get(p, 0.0)) > 0.0]
        seen.update((a, b) for i, a in enumerate(on) for b in on[i + 1:])
    return [(a, b) for i, a in enumerate(PRESETS) for b in PRESETS[i + 1:] if (a, b) in seen]


def corrective_weights(samples: list[Sample], correctives: list[Corrective]) -> np.ndarray:
    """``(T, len(correctives))``: a preset's value, or ``4 p q`` for a pair, clipped to [0, 1]."""
    out = np.zeros((len(samples), len(correctives)))
    for i, s in enumerate(samples):
        values = s.controls or {}
        for k, c in enumerate(correctives):
            v = [min(max(float(values.get(p, 0.0)), 0.0), 1.0) for p in c.controls]
            out[i, k] = min(v[0] if len(v) == 1 else 4.0 * v[0] * v[1], 1.0)
    return out


def _resolve(controls):
    from ..runtime.controls import resolve

    return resolve(controls)
