"""The morph target sets a .glb can carry, each target with POSITION and NORMAL deltas.

A glTF player shades a morphed frame with ``normalize(n_rest + sum_i w_i dn_i)`` (three.js,
Babylon.js, Unity, model-viewer; Blender recomputes normals instead), so each target carries
``dn = n(x_rest + d) - n_rest``: the area-weighted vertex normal of the target's own shape
minus the rest normal (``shiwa.mesh.vertex_normals``). That is exact at weight 1 and linear in
between, as every DCC exporter writes it; where two targets overlap, or a wrinkle's time weight
(eq. 6) is between 0 and 1, the player's normal is a blend of exact ones, not the normal of the
blended shape (docs/export.md measures how far).

Two sets (``export_gltf(..., targets=...)``):

- ``"rig"`` (the default): one target per muscle field (its displacement at activation 1)
  and one per wrinkle region (``D(n_s)``, eq. 4-5), with a skin for the jaw, eyes and lids:
  exactly shiwa's frame, any mix of controls.
- ``"arkit"``: the 52 ARKit blendshapes, each the rig's whole response to that control at
  weight 1 (``FaceRig.evaluate({name: 1})`` minus the rest: muscles, wrinkles at their time
  weight for t = the control's drive, and joint motion baked in); no skin. A player that sums
  them (ARKit, Live Link Face, VRM perfect sync, three.js' face-capture example) gets shiwa's
  face for one control at a time, and a linear blend of those for several.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ExportError
from ..mesh import vertex_normals
from ..runtime.fields import RigRuntime

__all__ = ["Target", "TARGET_SETS", "rig_targets", "arkit_targets", "normal_deltas"]

TARGET_SETS = ("rig", "arkit")
_MOVED = 1e-12  # m: a displacement at or below this is no motion
_TURNED = 1e-7  # a normal delta component at or below this is no change (float32 resolution)


@dataclass(frozen=True)
class Target:
    """One morph target over rig vertices: ``name``, sorted ``indices (k,)``, ``position
    (k, 3)`` m and ``normal (k, 3)`` deltas (unit normal at weight 1 minus the rest normal)."""

    name: str
    indices: np.ndarray
    position: np.ndarray
    normal: np.ndarray


def normal_deltas(rest: np.ndarray, faces: np.ndarray, rest_normals: np.ndarray, indices: np.ndarray,
                  delta: np.ndarray, *, base: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For a displacement ``delta (k, 3)`` at rig ``indices``: (union indices, position rows,
    normal delta rows), the union holding every vertex that moved or whose normal turned.

    ``base`` (V, 3): the shape the delta's normal change is taken on (default the rest):
    ``n(base + delta) - n(base)``."""
    base = rest if base is None else base
    x = base.copy()
    x[indices] += delta
    n1 = vertex_normals(x, faces)
    dn = n1 - (rest_normals if base is rest else vertex_normals(base, faces))
    moved = np.zeros(len(rest), dtype=bool)
    moved[indices[np.linalg.norm(delta, axis=1) > _MOVED]] = True
    turned = np.abs(dn).max(axis=1) > _TURNED
    rows = np.flatnonzero(moved | turned)
    pos = np.zeros((len(rest), 3))
    pos[indices] = delta
    return rows, pos[rows], dn[rows]


def _target(name, rest, faces, n0, indices, delta, base=None) -> Target:
    rows, pos, dn = normal_deltas(rest, faces, n0, np.asarray(indices, dtype=np.int64),
                                  np.asarray(delta, dtype=np.float64), base=base)
    return Target(name, rows, pos, dn)


def rig_targets(rt: RigRuntime, n_s: dict[str, float]) -> list[Target]:
    """The muscle targets, then one ``wrinkle_<region>`` per region at its ``n_s``.

    A region's NORMAL delta is taken on top of its driving muscles at full activation
    (``base`` = rest + their displacements): the fold only shows while they pull, and at the
    peak (drivers at 1, the fold at weight 1) the player's sum ``n_rest + sum dn_muscle +
    dn_fold`` is then the exact normal of the folded shape, up to the muscles' overlap with
    one another. Taken on the rest instead, the fold's and the muscles' normal changes would
    add as if each were alone (25 to 36 degrees off at the glabella at anger)."""
    rest = np.asarray(rt.rest_vertices, dtype=np.float64)
    faces = np.asarray(rt.faces, dtype=np.int64)
    n0 = vertex_normals(rest, faces)
    out = [_target(m.name, rest, faces, n0, m.indices, m.displacement) for m in rt.muscles]
    by_name = {m.name: m for m in rt.muscles}
    for w in rt.wrinkles:
        base = rest.copy()
        for name in w.drivers:
            if name in by_name:
                base[by_name[name].indices] += by_name[name].displacement
        out.append(_target(f"wrinkle_{w.name}", rest, faces, n0, w.indices, w.displacement(n_s[w.name]), base=base))
    return out


def arkit_targets(rt: RigRuntime) -> list[Target]:
    """The 52 ARKit blendshapes (``controls.ARKIT_BLENDSHAPES``, that order), each the rig's
    skinned response to the control at 1."""
    from ..runtime.controls import ARKIT_BLENDSHAPES, resolve

    rest = np.asarray(rt.rest_vertices, dtype=np.float64)
    faces = np.asarray(rt.faces, dtype=np.int64)
    n0 = vertex_normals(rest, faces)
    everyone = np.arange(len(rest))
    out = []
    for name in ARKIT_BLENDSHAPES:
        x = rt.evaluate(resolve({name: 1.0}))
        if not np.all(np.isfinite(x)):
            raise ExportError(f"expected a finite rig response to the ARKit control {name!r}, got non-finite vertices")
        out.append(_target(name, rest, faces, n0, everyone, x - rest))
    return out


def check_target_set(name) -> str:
    if name not in TARGET_SETS:
        raise ExportError(f"expected a target set among {list(TARGET_SETS)}, got {name!r}")
    return name
