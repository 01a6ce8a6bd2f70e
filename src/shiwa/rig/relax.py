"""Displacement fields relaxed where, on this mesh, they fold or crease the skin.

The rig's linear fields (the muscles, the lips' own actions, the jaw's slides and the lips
closed over it: every morph target) are smooth functions of position placed from the
landmarks, but a mesh samples them: where its triangles are coarse beside a field's steep fall,
or long and thin across it, the field bends an edge further than the skin can (a crease) or
turns a triangle over (a fold), though the same field on a finer mesh would not.

So, at build time, each field is applied at weight 1 and measured as ``shiwa.rig.quality``
measures a rig (a face folds when its normal turns past 90 degrees; an edge creases when its
bend grows by more than ``CREASE_LIMIT`` degrees; creases inside the wrinkle regions the field's
own actuator drives are the wrinkles' business and do not count, folds count everywhere). Where
the field folds or creases the skin, it is smoothed over the surface: every vertex within
``RELAX_RINGS`` rings of the fault moves its displacement ``RELAX_RATE`` of the way toward the
mean of its neighbours' (cotangent weights, clipped at zero, as for a heat flow). A step is
kept only if it leaves the field better: fewer faults (``10 * folds + creases``), or as many
but 2% less far past the limits (the creases' growth beyond the limit, the folds' turn past
90 degrees); a step that does not is tried again up to three rings wider. The field is done
when it is clean, when no step helps (smoothing cannot mend every fault: a sphincter narrowing
the lips toward the midline sharpens the bend there however smooth it is), or after
``RELAX_STEPS``. So relaxing never makes a field worse on any head, and a field that is clean
is left exactly as it was.

Only vertices that fields may move are smoothed (the parts that are not skin stay still; the
sockets, the skin's own continuation inward, are smoothed with it), and the smoothing reaches
at most ``RELAX_REACH`` rings beyond the field's own support.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..runtime.fields import MuscleField, WrinkleField
from .quality import CREASE_LIMIT, _bends, _growth, _unit_face_normals, edge_bends, interior_edges

__all__ = ["RELAX_RATE", "RELAX_RINGS", "RELAX_REACH", "RELAX_STEPS", "Relaxed", "relax_fields"]

RELAX_RATE = 0.5
"""How far each smoothing step moves a displacement toward its neighbours' mean."""
RELAX_RINGS = 2
"""Rings of vertices around a fold or a crease that a step smooths."""
RELAX_REACH = 6
"""Rings beyond a field's support that smoothing may spread it."""
RELAX_STEPS = 60
"""Steps at most per field."""
_FOLD_COST = 10
_MENDED = 0.98  # a step that clears no fault is kept if it takes this share off the excess
_WIDER = 3  # a step that does not help is tried up to this many rings wider


@dataclass(frozen=True)
class Relaxed:
    """What relaxing did to one field: (folds, creases) before and after, the steps kept, and
    the largest change of a vertex's displacement as a share of the field's peak."""

    name: str
    before: tuple[int, int]
    after: tuple[int, int]
    steps: int
    change: float


class _Surface:
    """The mesh's neighbourhoods and rest measures, computed once for every field."""

    def __init__(self, v: np.ndarray, f: np.ndarray, measured: np.ndarray):
        from scipy.sparse import coo_matrix

        self.v, self.f, self.n = v, f, len(v)
        self.n0 = _unit_face_normals(v, f)
        self.face_ok = measured[f].all(axis=1)
        self.e, self.fa, self.fb = interior_edges(f)
        self.edge_ok = self.face_ok[self.fa] & self.face_ok[self.fb]
        self.b0 = edge_bends(v, f, (self.e, self.fa, self.fb))
        rows, cols, vals = [], [], []
        for k in range(3):
            i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]
            a, b = v[i] - v[o], v[j] - v[o]
            cot = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-30)
            c = 0.5 * np.clip(cot, 0.0, None)
            rows += [i, j]
            cols += [j, i]
            vals += [c, c]
        w = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n,) * 2).tocsr()
        # a vertex whose every cotangent is clipped away still averages its neighbours evenly
        ring = coo_matrix((np.ones(3 * len(f)), (f.ravel(), np.roll(f, 1, axis=1).ravel())), shape=(self.n,) * 2)
        self.ring = ((ring + ring.T) > 0).astype(np.float64).tocsr()
        total = np.asarray(w.sum(axis=1)).ravel()
        self.weights = w + self.ring.multiply((total == 0)[:, None]).tocsr()
        self.total = np.maximum(np.asarray(self.weights.sum(axis=1)).ravel(), 1e-300)
        incidence = coo_matrix((np.ones(3 * len(f)), (np.repeat(np.arange(len(f)), 3), f.ravel())),
                               shape=(len(f), self.n)).tocsr()
        self.incidence = incidence

    def grow(self, mask: np.ndarray, rings: int) -> np.ndarray:
        out = mask.copy()
        for _ in range(rings):
            out |= (self.ring @ out.astype(np.float64)) > 0
        return out

    def faces_of(self, mask: np.ndarray) -> np.ndarray:
        return (self.incidence @ mask.astype(np.float64)) > 0


def _faults(s: _Surface, disp: np.ndarray, faces: np.ndarray, edges: np.ndarray, lines: np.ndarray):
    """(folds, creases, (V,) bool: the vertices of both) of ``v + disp`` over the faces and
    edges given (indices), creases not counted beside the wrinkle ``lines``."""
    x = s.v + disp
    n1 = _unit_face_normals(x, s.f[faces])
    dot = np.einsum("ij,ij->i", s.n0[faces], n1)
    ok = (np.abs(n1).sum(axis=1) > 0) & (np.abs(s.n0[faces]).sum(axis=1) > 0)
    folded = faces[(dot < 0.0) & ok & s.face_ok[faces]]
    normals = s.n0.copy()
    normals[faces] = n1
    ek = edges[~lines[s.f[s.fa[edges]]].any(axis=1) & ~lines[s.f[s.fb[edges]]].any(axis=1)]
    g = _growth(s.b0[ek], _bends(x, s.e[ek], normals[s.fa[ek]], normals[s.fb[ek]]))
    over = g > CREASE_LIMIT
    creased = ek[over]
    bad = np.zeros(s.n, dtype=bool)
    bad[s.f[folded].ravel()] = True
    bad[s.e[creased].ravel()] = True
    # how far past the limits, for steps that mend without yet clearing a fault
    excess = float((g[over] - CREASE_LIMIT).sum()) - 90.0 * float(dot[(dot < 0.0) & ok & s.face_ok[faces]].sum())
    return len(folded), len(creased), bad, excess


def _relax_one(s: _Surface, field: MuscleField, movable: np.ndarray, lines: np.ndarray):
    disp = np.zeros((s.n, 3))
    disp[field.indices] = field.displacement
    support = np.zeros(s.n, dtype=bool)
    support[field.indices] = True
    reach = s.grow(support, RELAX_REACH) & movable
    live = s.faces_of(s.grow(reach, 1))
    faces = np.flatnonzero(live)
    edges = np.flatnonzero((live[s.fa] | live[s.fb]) & s.edge_ok)
    folds, creases, bad, excess = _faults(s, disp, faces, edges, lines)
    before = (folds, creases)
    kept = 0
    start = disp.copy()
    rings = RELAX_RINGS
    for _ in range(RELAX_STEPS):
        if folds == 0 and creases == 0:
            break
        trial = disp.copy()
        region = np.flatnonzero(s.grow(bad, rings) & reach)
        mean = (s.weights[region] @ disp) / s.total[region, None]
        trial[region] += RELAX_RATE * (mean - disp[region])
        f2, c2, bad2, e2 = _faults(s, trial, faces, edges, lines)
        cost, cost2 = _FOLD_COST * folds + creases, _FOLD_COST * f2 + c2
        if cost2 < cost or (cost2 == cost and e2 < _MENDED * excess):
            disp, folds, creases, bad, excess = trial, f2, c2, bad2, e2
            kept += 1
            rings = RELAX_RINGS
        elif rings < RELAX_RINGS + _WIDER:
            rings += 1
        else:
            break
    if not kept:
        return field, Relaxed(field.name, before, before, 0, 0.0)
    peak = float(np.linalg.norm(field.displacement, axis=1).max()) if len(field.indices) else 0.0
    change = float(np.linalg.norm(disp - start, axis=1).max()) / peak if peak > 0 else 0.0
    from .muscles import as_field

    return as_field(field.name, disp), Relaxed(field.name, before, (folds, creases), kept, change)


def relax_fields(vertices, faces, fields: Iterable[MuscleField], *, measured: np.ndarray, movable: np.ndarray,
                 regions: Iterable[WrinkleField] = (), only: Iterable[str] | None = None,
                 ) -> tuple[tuple[MuscleField, ...], tuple[Relaxed, ...]]:
    """``fields`` with each one relaxed where, at weight 1, it folds or creases the skin (see
    the module).

    vertices : (V, 3) rest, m; faces : (F, 3) int64; measured : (V,) bool, the skin (where
    folds and creases count); movable : (V,) bool, the vertices a field may move; regions:
    the rig's wrinkle regions (a field's creases inside those its own actuator drives do not
    count); only: the names to relax (default all).

    Returns the fields (a field left as it was is the same object) and, per field relaxed
    (one that folded or creased), a ``Relaxed`` record.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fields = tuple(fields)
    regions = tuple(regions)
    names = None if only is None else set(only)
    s = None
    out, report = [], []
    for field in fields:
        if (names is not None and field.name not in names) or not len(field.indices):
            out.append(field)
            continue
        if s is None:
            s = _Surface(v, f, np.asarray(measured, dtype=bool))
        lines = _driven_lines(regions, field.name, len(v))
        new, rec = _relax_one(s, field, np.asarray(movable, dtype=bool), lines)
        out.append(new)
        if rec.before != (0, 0):
            report.append(rec)
    return tuple(out), tuple(report)


def _driven_lines(regions: tuple[WrinkleField, ...], actuator: str, n: int) -> np.ndarray:
    """(V,) bool: the vertices moved by the wrinkle regions ``actuator`` at 1 drives."""
    out = np.zeros(n, dtype=bool)
    act: Mapping[str, float] = {actuator: 1.0}
    for w in regions:
        if w.activation(act) > 0.0:
            moved = np.linalg.norm(w.displacement(), axis=1) > 0.0
            out[w.indices[moved]] = True
    return out
