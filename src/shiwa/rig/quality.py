"""Clean geometry: folded triangles and grown creases of a deformed face.

Two measures compare a deformed mesh with its rest shape, triangle by triangle and edge by edge:

- **Folded faces.** A triangle folds over when its normal, deformed, points against its rest
  normal (``dot(n_rest, n_deformed) < 0``): the skin has turned inside out there. The largest
  *normal turn* (the angle between a face's rest and deformed normals, degrees) says how close
  the others come to it.
- **Grown creases.** The *bend* of an interior edge is the signed dihedral angle between its two
  faces (0 where they are coplanar; positive where the surface is convex across the edge). Its
  *growth* is how much further the edge bends deformed than at rest, in either direction:
  ``|b_deformed| - |b_rest|`` when the bend keeps its sign (an edge that flattens has a
  negative growth) and ``|b_deformed - b_rest|`` when it reverses (the whole swing counts). An
  edge whose growth exceeds ``crease_limit`` (30 degrees by default) is a crease formed by the
  deformation.

**Outside the wrinkle lines.** Folds of skin are the point of a wrinkle region, so creases are
not counted where an *active* wrinkle region moves the skin: an edge is inside the wrinkle lines
when one of the four vertices of its two faces has a non-zero displacement in a wrinkle region
whose activation ``t`` is above zero for the control measured (``WrinkleField.activation``). A
crease anywhere else (made by a muscle, the jaw, the lids, or a region's border ring, which
does not move) counts. Folded faces count everywhere, wrinkle lines included: a furrow bends
the skin, it never turns a triangle over.

**Skin only.** Only faces whose three vertices are skin are measured: a rig's parts that are not
skin (``NON_SKIN_PARTS``: eyeballs, teeth, tongue, gums, eyelashes and brows, the inside of the
mouth, the eye sockets and the thin shells around the eyes, ``shell_*`` as ``build_rig`` names
them) are left out, and a caller can give its own skin mask.

:func:`rig_quality` measures a rig for every preset and every single control at weight 1
(``shiwa.runtime.controls.ALL_CONTROLS``: actuators, FACS action units, ARKit names, presets)
and says where (which control, which faces, edges and vertices).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import MeshError, ShiwaError
from ..mesh import check_faces, check_vertices

__all__ = [
    "CREASE_LIMIT",
    "NON_SKIN_PARTS",
    "ControlQuality",
    "QualityReport",
    "face_folds",
    "edge_bends",
    "crease_growth",
    "interior_edges",
    "skin_mask",
    "skin_vertices",
    "wrinkle_line_vertices",
    "measure_deformation",
    "rig_quality",
]

CREASE_LIMIT = 30.0
"""Degrees: an edge whose bend grows by more than this is a crease."""

NON_SKIN_PARTS: tuple[str, ...] = (
    "eyeball", "iris", "sclera", "cornea", "pupil", "teeth", "tooth", "tongue", "gums",
    "eyelash", "lash", "brows", "mouth_inner", "mouth_socket", "mouth_cover", "eye_socket", "lacrimal", "eye_blend",
    "eye_occlusion", "shell",
)
"""Part-name prefixes of a rig's parts that are not skin (left out of the measures)."""


# -- measures on two meshes ---------------------------------------------------------------------
def _unit_face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _check_pair(rest, deformed, faces):
    r = check_vertices(rest, name="rest")
    d = check_vertices(deformed, name="deformed")
    if d.shape != r.shape:
        raise MeshError(f"expected deformed vertices of the rest shape {r.shape}, got {d.shape}")
    return r, d, check_faces(faces, r.shape[0])


def face_folds(rest, deformed, faces) -> tuple[np.ndarray, np.ndarray]:
    """Which faces fold over, and how far every face's normal turns.

    rest, deformed : (V, 3) float64 vertices (any unit); faces : (F, 3) int

    Returns ``(folded (F,) bool, turn (F,) float64 degrees)``: ``folded`` where the deformed
    face normal points against the rest one (dot < 0; a face degenerate in either shape never
    folds), ``turn`` the angle between the two normals in [0, 180].
    """
    r, d, f = _check_pair(rest, deformed, faces)
    n0, n1 = _unit_face_normals(r, f), _unit_face_normals(d, f)
    ok = (np.abs(n0).sum(axis=1) > 0) & (np.abs(n1).sum(axis=1) > 0)
    dot = np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0)
    turn = np.where(ok, np.degrees(np.arccos(dot)), 0.0)
    return ok & (dot < 0.0), turn


def interior_edges(faces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edges shared by exactly two faces.

    Returns ``(edges (E, 2) int64, face_a (E,), face_b (E,))``: ``edges[e] = (i, j)`` runs
    i -> j in ``face_a`` (its counter-clockwise order) and j -> i in ``face_b``. Edges with one
    face (borders) or more than two (non-manifold) are left out.
    """
    f = np.asarray(faces, dtype=np.int64)
    heads = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    tails = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    face = np.tile(np.arange(len(f)), 3)
    n = np.int64(f.max() + 1) if f.size else np.int64(1)
    lo, hi = np.minimum(heads, tails), np.maximum(heads, tails)
    key = lo * n + hi
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    start = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])
    count = np.diff(np.r_[start, len(key_s)])
    two = start[count == 2]
    first, second = order[two], order[two + 1]
    forward = heads[first] < tails[first]  # first half-edge runs lo -> hi
    a = np.where(forward, first, second)  # the half-edge lo -> hi
    b = np.where(forward, second, first)
    # a consistently oriented pair has one half-edge each way; keep only those
    ok = (heads[a] == lo[a]) & (heads[b] == hi[b])
    a, b = a[ok], b[ok]
    return np.stack([heads[a], tails[a]], axis=1), face[a], face[b]


def edge_bends(vertices, faces, edges=None) -> np.ndarray:
    """(E,) float64 degrees: the signed dihedral bend of every interior edge (see the module).

    vertices : (V, 3); faces : (F, 3); edges : ``interior_edges(faces)`` (computed if None).
    Positive where the surface is convex across the edge (normals turn away from each other
    as seen from outside), in [-180, 180].
    """
    v = np.asarray(vertices, dtype=np.float64)
    e, fa, fb = interior_edges(faces) if edges is None else edges
    n = _unit_face_normals(v, np.asarray(faces, dtype=np.int64))
    return _bends(v, e, n[fa], n[fb])


def _bends(v, e, na, nb) -> np.ndarray:
    t = v[e[:, 1]] - v[e[:, 0]]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    # edge i -> j in face a (CCW): for a convex fold, n_a x n_b points along the edge
    sin = np.einsum("ij,ij->i", np.cross(na, nb), t)
    cos = np.einsum("ij,ij->i", na, nb)
    return np.degrees(np.arctan2(sin, cos))


def _growth(b0, b1) -> np.ndarray:
    same = np.sign(b0) * np.sign(b1) >= 0
    return np.where(same, np.abs(b1) - np.abs(b0), np.abs(b1 - b0))


def crease_growth(rest, deformed, faces, edges=None) -> np.ndarray:
    """(E,) float64 degrees: how much further each interior edge bends deformed than at rest
    (``|b1| - |b0|`` if the bend keeps its sign, else ``|b1 - b0|``; see the module)."""
    r, d, f = _check_pair(rest, deformed, faces)
    edges = interior_edges(f) if edges is None else edges
    return _growth(edge_bends(r, f, edges), edge_bends(d, f, edges))


# -- which parts of a rig count ----------------------------------------------------------------
def skin_vertices(rig, *, non_skin: Iterable[str] = NON_SKIN_PARTS) -> np.ndarray:
    """(V,) bool, rig order: True where a vertex is in no part named by a ``non_skin`` prefix."""
    return skin_mask(rig.parts, len(rig.rest_vertices), non_skin=non_skin)


def skin_mask(parts: Mapping[str, np.ndarray], n: int, *, non_skin: Iterable[str] = NON_SKIN_PARTS) -> np.ndarray:
    """(n,) bool: True where a vertex is in no part (name -> vertex indices) named by a
    ``non_skin`` prefix."""
    skin = np.ones(n, dtype=bool)
    prefixes = tuple(non_skin)
    for name, idx in parts.items():
        if name.startswith(prefixes):
            skin[np.asarray(idx, dtype=np.int64)] = False
    return skin


def wrinkle_line_vertices(rig, activations: Mapping[str, float] | None = None) -> np.ndarray:
    """(V,) bool, rig order: the vertices a wrinkle region moves (non-zero displacement at
    t = 1), over the regions active for ``activations`` (actuator -> value; None: all)."""
    out = np.zeros(len(rig.rest_vertices), dtype=bool)
    for w in rig.wrinkle_regions:
        if activations is not None and w.activation(activations) <= 0.0:
            continue
        moved = np.linalg.norm(w.displacement(), axis=1) > 0.0
        out[w.indices[moved]] = True
    return out


# -- reports ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ControlQuality:
    """The measures of one deformation (one control at one weight).

    control : the control's name; weight : its value
    folded_faces : (k,) int64 face indices (rig order) that fold over
    max_turn : degrees, the largest normal turn of a measured face
    crease_edges : (m, 2) int64 vertex pairs (rig order) whose bend grew past the limit,
        outside the wrinkle lines
    crease_growth : (m,) degrees, their growth
    max_growth : degrees, the largest growth of a measured edge outside the wrinkle lines
    """

    control: str
    weight: float
    folded_faces: np.ndarray
    max_turn: float
    crease_edges: np.ndarray
    crease_growth: np.ndarray
    max_growth: float

    @property
    def folds(self) -> int:
        return int(len(self.folded_faces))

    @property
    def creases(self) -> int:
        return int(len(self.crease_edges))

    def vertices(self, faces: np.ndarray) -> np.ndarray:
        """The sorted vertices (rig order) of the folded faces and the creased edges."""
        return np.unique(np.concatenate([np.asarray(faces)[self.folded_faces].ravel(),
                                         self.crease_edges.ravel()]).astype(np.int64))


@dataclass(frozen=True, eq=False)
class QualityReport:
    """``results``: one :class:`ControlQuality` per control measured, in the order measured."""

    results: tuple[ControlQuality, ...]
    crease_limit: float

    @property
    def folds(self) -> int:
        """Folded faces summed over the controls."""
        return sum(r.folds for r in self.results)

    @property
    def creases(self) -> int:
        """Creased edges summed over the controls."""
        return sum(r.creases for r in self.results)

    def failing(self) -> tuple[ControlQuality, ...]:
        """The controls with a fold or a crease."""
        return tuple(r for r in self.results if r.folds or r.creases)

    def __getitem__(self, control: str) -> ControlQuality:
        for r in self.results:
            if r.control == control:
                return r
        raise ShiwaError(f"expected a control measured in this report, got {control!r}")

    def summary(self, *, top: int = 10) -> str:
        """A few lines: totals, then the worst controls (folds, creases, largest turn/growth)."""
        worst = sorted(self.results, key=lambda r: (-(r.folds + r.creases), -r.max_growth))[:top]
        lines = [f"{len(self.results)} controls: {self.folds} folded faces, {self.creases} creases "
                 f"(> {self.crease_limit:g} deg outside the wrinkle lines)"]
        for r in worst:
            lines.append(f"  {r.control:32s} folds {r.folds:5d}  creases {r.creases:5d}  "
                         f"max turn {r.max_turn:6.1f}  max growth {r.max_growth:6.1f}")
        return "\n".join(lines)


def measure_deformation(rest, deformed, faces, *, control: str = "", weight: float = 1.0,
                        measured=None, wrinkle_lines=None, crease_limit: float = CREASE_LIMIT,
                        edges=None) -> ControlQuality:
    """Folds and creases of one deformation.

    rest, deformed : (V, 3) float64; faces : (F, 3) int
    measured : (V,) bool, the vertices to measure (skin); a face counts when its three vertices
        do, an edge when both its faces do (None: all)
    wrinkle_lines : (V,) bool, vertices moved by an active wrinkle region: an edge with one of
        its faces' vertices there is not counted as a crease (None: none)
    crease_limit : degrees
    edges : ``interior_edges(faces)``, to reuse across calls
    """
    r, d, f = _check_pair(rest, deformed, faces)
    n = len(r)
    measured = np.ones(n, dtype=bool) if measured is None else _check_mask(measured, n, "measured")
    lines = np.zeros(n, dtype=bool) if wrinkle_lines is None else _check_mask(wrinkle_lines, n, "wrinkle_lines")
    limit = float(crease_limit)
    if not np.isfinite(limit) or limit <= 0:
        raise ShiwaError(f"expected a positive crease_limit in degrees, got {crease_limit!r}")
    face_ok = measured[f].all(axis=1)
    folded, turn = face_folds(r, d, f)
    folded &= face_ok
    e, fa, fb = interior_edges(f) if edges is None else edges
    growth = crease_growth(r, d, f, (e, fa, fb))
    in_lines = lines[f].any(axis=1)
    counted = face_ok[fa] & face_ok[fb] & ~in_lines[fa] & ~in_lines[fb]
    creased = counted & (growth > limit)
    return ControlQuality(
        control=control, weight=float(weight),
        folded_faces=np.flatnonzero(folded).astype(np.int64),
        max_turn=float(turn[face_ok].max()) if face_ok.any() else 0.0,
        crease_edges=e[creased].astype(np.int64), crease_growth=growth[creased],
        max_growth=float(growth[counted].max()) if counted.any() else 0.0,
    )


def _check_mask(mask, n: int, what: str) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        raise MeshError(f"expected {what} as a ({n},) bool mask, got {m.dtype} shape {m.shape}")
    return m


def rig_quality(rig, controls: Iterable[str] | None = None, *, weight: float = 1.0, skin=None,
                crease_limit: float = CREASE_LIMIT, exclude_wrinkle_lines: bool = True,
                progress: bool = False) -> QualityReport:
    """Folds and creases of a rig at every control (or those named) at ``weight``.

    rig : a ``FaceRig``
    controls : control names (default: ``shiwa.runtime.controls.ALL_CONTROLS``: every actuator,
        FACS action unit, ARKit / MediaPipe name and preset)
    skin : (V,) bool, rig order, the vertices measured (default ``skin_vertices(rig)``)
    exclude_wrinkle_lines : False counts creases inside the active wrinkle regions too (to
        look at the regions themselves)
    progress : a progress bar over the controls
    """
    from ..runtime.controls import ALL_CONTROLS

    names = ALL_CONTROLS if controls is None else tuple(controls)
    limit = float(crease_limit)
    if not np.isfinite(limit) or limit <= 0:
        raise ShiwaError(f"expected a positive crease_limit in degrees, got {crease_limit!r}")
    rest = rig.rest_vertices
    faces = rig.faces
    n = len(rest)
    skin = skin_vertices(rig) if skin is None else _check_mask(skin, n, "skin")
    e, fa, fb = interior_edges(faces)
    face_ok = skin[faces].all(axis=1)
    edge_ok = face_ok[fa] & face_ok[fb]
    n0 = _unit_face_normals(rest, faces)
    b0 = edge_bends(rest, faces, (e, fa, fb))
    out = []
    from tqdm import tqdm

    for name in tqdm(names, desc="checking controls", unit="control", disable=not progress, leave=False):
        act = rig.activations({name: weight})
        if not act:
            continue  # accepted without effect (e.g. _neutral): nothing to measure
        x = rig.evaluate_actuators(act)
        # only the faces a moved vertex touches can change (the rest keep their rest normals)
        moved = np.any(x != rest, axis=1)
        touched = np.flatnonzero(moved[faces].any(axis=1))
        n1 = n0.copy()
        n1[touched] = _unit_face_normals(x, faces[touched])
        live = np.zeros(len(faces), dtype=bool)
        live[touched] = True
        dot = np.clip(np.einsum("ij,ij->i", n0[touched], n1[touched]), -1.0, 1.0)
        degenerate = (np.abs(n0[touched]).sum(axis=1) == 0) | (np.abs(n1[touched]).sum(axis=1) == 0)
        turn = np.where(degenerate, 0.0, np.degrees(np.arccos(dot)))
        ok_t = face_ok[touched]
        folded = touched[(dot < 0.0) & ~degenerate & ok_t]
        ek = np.flatnonzero((live[fa] | live[fb]) & edge_ok)
        lines = wrinkle_line_vertices(rig, act) if exclude_wrinkle_lines else np.zeros(n, dtype=bool)
        in_lines = lines[faces].any(axis=1)
        ek = ek[~in_lines[fa[ek]] & ~in_lines[fb[ek]]]
        b1 = _bends(x, e[ek], n1[fa[ek]], n1[fb[ek]])
        g = _growth(b0[ek], b1)
        creased = g > limit
        out.append(ControlQuality(
            control=name, weight=float(weight), folded_faces=np.sort(folded).astype(np.int64),
            max_turn=float(turn[ok_t].max()) if ok_t.any() else 0.0,
            crease_edges=e[ek[creased]].astype(np.int64), crease_growth=g[creased],
            max_growth=float(g.max()) if g.size else 0.0))
    return QualityReport(tuple(out), limit)
