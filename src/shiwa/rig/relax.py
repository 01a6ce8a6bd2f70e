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

The jaw's and the upper lids' skin weights are relaxed the same way (``relax_joint_weights``):
a joint's full turn moves a vertex by its weight times the turn's chord, linear in the weight,
so the weight is smoothed as a field is, a step kept only where it helps the joint's drives
(the lid's closing and its raise) and hurts none of them.

Where smoothing helps no more and faces still fold, the field (or the weights) is unfolded
(``_unfold``: each folding face's corners moved along the gradient of its turned normal, just
far enough), a step kept by the same rule. And the controls that drive two or more fields at
once (``relax_fields(mixes=...)``) are measured as the sums they make; where a sum folds or
creases, one of its fields is relaxed on it, kept only where that field alone and every mix it
is in come out no worse.

Only vertices that fields may move are smoothed (the parts that are not skin stay still; the
sockets, the skin's own continuation inward, are smoothed with it), and the smoothing reaches
at most ``RELAX_REACH`` rings beyond the field's own support.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..runtime.fields import JointDrive, MuscleField, Skeleton, WrinkleField
from .quality import CREASE_LIMIT, _bends, _growth, _unit_face_normals, edge_bends, interior_edges

__all__ = ["NOT_UNFOLDED", "RELAXED_JOINTS", "RELAX_RATE", "RELAX_RINGS", "RELAX_REACH", "RELAX_STEPS", "Relaxed", "relax_fields",
           "relax_joint_weights"]

RELAX_RATE = 0.5
"""How far each smoothing step moves a displacement toward its neighbours' mean."""
RELAX_RINGS = 2
"""Rings of vertices around a fold or a crease that a step smooths."""
RELAX_REACH = 6
"""Rings beyond a field's support that smoothing may spread it."""
RELAX_STEPS = 60
"""Steps at most per field."""
RELAXED_JOINTS: tuple[tuple[str, ...], ...] = (("jaw",), ("lid_upper_left", "lid_upper_right"))
"""The joints whose skin weights are relaxed, in groups relaxed together (the eyes turn their
eyeballs only)."""
TURNS = (1.0, 0.5)
"""The shares of each drive's full turn at which a joint's weights are measured (a step must
help or keep every one: a jaw open half way folds and creases where the open jaw does not)."""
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


def _smooth(s: _Surface, state: np.ndarray, shapes, reach: np.ndarray, lines: tuple[np.ndarray, ...],
            mirror: np.ndarray | None = None, chords: tuple[np.ndarray, ...] | None = None, unfold: bool = True):
    """The relaxing loop (see the module) on ``state``, a (V, 3) displacement or a (V,) skin
    weight, whose deformations at weight 1 are ``shapes(state)`` (one displacement per drive,
    ``lines`` the wrinkle lines of each): a step is kept when it leaves fewer faults over the
    drives, or as many but less far past the limits, and none of them worse.

    ``mirror`` (a (V,) scalar state only): each vertex's mirror partner or -1; the faults and
    each step are made mirror-symmetric (a symmetric head keeps symmetric weights whatever
    the rounding of its two sides' measures).

    ``chords`` (a (V,) weight only): the (V, 3) displacement of each drive at weight 1, its
    shape being the weight times it. Where smoothing helps no more and faces still fold, the
    state is unfolded (``_unfold``), a step kept by the same rule.

    Returns (state, (folds, creases) before, after, steps kept)."""
    live = s.faces_of(s.grow(reach, 1))
    faces = np.flatnonzero(live)
    edges = np.flatnonzero((live[s.fa] | live[s.fb]) & s.edge_ok)

    def measure(x):
        out = [_faults(s, d, faces, edges, ln) for d, ln in zip(shapes(x), lines)]
        bad = np.zeros(s.n, dtype=bool)
        for r in out:
            bad |= r[2]
        return [_FOLD_COST * r[0] + r[1] for r in out], sum(r[0] for r in out), sum(r[1] for r in out), bad, \
            sum(r[3] for r in out)

    def step(region):
        trial = state.copy()
        mean = (s.weights[region] @ state) / (s.total[region, None] if state.ndim == 2 else s.total[region])
        trial[region] += RELAX_RATE * (mean - state[region])
        if mirror is not None:
            paired = (mirror >= 0) & reach & reach[np.maximum(mirror, 0)]
            trial[paired] = 0.5 * (trial[paired] + trial[mirror[paired]])
        return trial

    costs, folds, creases, bad, excess = measure(state)
    before, kept, rings, unfolded = (folds, creases), 0, RELAX_RINGS, False
    for _ in range(RELAX_STEPS):
        if folds == 0 and creases == 0:
            break
        grown = s.grow(bad, rings)
        if mirror is not None:
            paired = mirror >= 0
            grown[paired] |= grown[mirror[paired]]
        region = np.flatnonzero(grown & reach)
        # the faults together, then (where that does not help: smoothing one fault may undo
        # what another needs, as a step where the lips part) each patch of them alone
        tries = [lambda: step(region)]
        tries += [lambda part=part: step(part) for part in _patches(s, region, mirror)]
        if rings == RELAX_RINGS + _WIDER and folds and unfold and (chords is not None or state.ndim == 2) and not unfolded:
            tries.append(lambda: _unfold(s, state, chords, faces, reach, mirror))
            unfolded = True
        for make in tries:  # each made only when the ones before it do not help
            c2, f2, k2, bad2, e2 = result = measure(trial := make())
            better = sum(c2) < sum(costs) or (sum(c2) == sum(costs) and e2 < _MENDED * excess)
            if better and all(a <= b for a, b in zip(c2, costs)):
                break
        else:
            result = None
        if result is not None:
            state, (costs, folds, creases, bad, excess) = trial, result
            kept += 1
            rings = RELAX_RINGS
        elif rings < RELAX_RINGS + _WIDER:
            rings += 1
        else:
            break
    return state, before, (folds, creases), kept


UNFOLD_MARGIN = 0.2
"""An unfolded face keeps at least this share of its area as seen along its rest normal."""
UNFOLD_SWEEPS = 300
"""Sweeps of ``_unfold`` at most."""
UNFOLD_RINGS = 8
"""Rings round the faces under the margin that ``_unfold`` may change."""
NOT_UNFOLDED = frozenset({"orbicularis_oris_close"})
"""Fields smoothed but never unfolded: the lips closed over the open jaw undo the jaw's motion of
the lips, so alone, on a closed jaw, the lower lip goes through the upper one by design (as
ARKit's and ICT's ``mouthClose`` do); unfolded there, it folds the faces the pair should not."""


def _unfold(s: _Surface, state: np.ndarray, chords: tuple[np.ndarray, ...] | None, faces: np.ndarray,
            reach: np.ndarray, mirror: np.ndarray | None) -> np.ndarray:
    """``state`` changed as little as it takes for no face to fold: a (V, 3) displacement, or
    (V,) joint weights whose shapes are the weight times each of ``chords``.

    Smoothing cannot unfold every face: where the skin runs along the motion and the motion
    falls fast along it (the mouth socket's crease at the corners, between a lower lip that
    follows the jaw and an upper one that stays), a vertex overtakes its neighbour however
    smooth the fall is; smoothing moves the fall, it does not make it less steep. But a face's
    turn is nearly linear in the motion: for a face (a, b, c) with rest normal ``N`` (twice its
    area) and posed corners ``a'``, ``b'``, ``c'``, ``N . n'`` has the gradient ``(b' - c') x N``
    in ``a'`` (in turn for b, c), so ``u_a . ((b' - c') x N)`` in a weight moving ``a`` by
    ``w_a u_a``. Each face whose ``N . n'`` is under ``UNFOLD_MARGIN |N|^2`` moves its corners along
    that gradient just far enough (a Kaczmarz step; the faces' steps averaged per vertex), for
    ``UNFOLD_SWEEPS`` sweeps at most; weights stay in [0, 1] and each sweep is made
    mirror-symmetric where the mesh is; only ``reach`` vertices within ``UNFOLD_RINGS`` of a
    face under the margin change."""
    f = s.f[faces[s.face_ok[faces]]]
    rest = np.cross(s.v[f[:, 1]] - s.v[f[:, 0]], s.v[f[:, 2]] - s.v[f[:, 0]])
    floor = UNFOLD_MARGIN * np.einsum("ij,ij->i", rest, rest)
    weights = state.ndim == 1
    # only near the faces under the margin now: a step moves the corners of those alone, so
    # it reaches one ring further a sweep at most, and the few sweeps it takes stay close
    low = np.zeros(s.n, dtype=bool)
    for u in (chords if weights else (None,)):
        x = s.v + (state[:, None] * u if weights else state)
        n1 = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
        low[f[np.einsum("ij,ij->i", rest, n1) < floor].ravel()] = True
    near = s.grow(low, UNFOLD_RINGS)
    keep = near[f].all(axis=1)
    f, rest, floor = f[keep], rest[keep], floor[keep]
    free = (reach & near).astype(np.float64)
    out = state.copy()
    for _ in range(UNFOLD_SWEEPS):
        acc, count = np.zeros(state.shape), np.zeros(s.n)
        for u in (chords if weights else (None,)):
            x = s.v + (out[:, None] * u if weights else out)
            a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
            short = np.einsum("ij,ij->i", rest, np.cross(b - a, c - a)) - floor
            bad = short < 0.0
            if not bad.any():
                continue
            fb, nb, ab, bb, cb = f[bad], rest[bad], a[bad], b[bad], c[bad]
            grad = np.stack([np.cross(bb - cb, nb), np.cross(cb - ab, nb), np.cross(ab - bb, nb)], axis=1)
            if weights:
                grad = np.einsum("fkj,fkj->fk", u[fb], grad)
            grad = grad * (free[fb] if weights else free[fb][:, :, None])
            norm = (grad * grad).reshape(len(fb), -1).sum(axis=1)
            ok = norm > 0.0
            scale = np.where(ok, -short[bad] / np.where(ok, norm, 1.0), 0.0)
            move = grad * (scale[:, None] if weights else scale[:, None, None])
            np.add.at(acc, fb.ravel(), move.reshape(len(fb) * 3, *state.shape[1:]))
            np.add.at(count, fb.ravel(), np.repeat(ok, 3) & free[fb].ravel().astype(bool))
        if not count.any():
            break
        on = count > 0
        step = acc[on] / (count[on] if weights else count[on, None])
        out[on] = np.clip(out[on] + step, 0.0, 1.0) if weights else out[on] + step
        if mirror is not None and weights:
            paired = (mirror >= 0) & reach & reach[np.maximum(mirror, 0)]
            out[paired] = 0.5 * (out[paired] + out[mirror[paired]])
    return out


def _patches(s: _Surface, region: np.ndarray, mirror: np.ndarray | None) -> list[np.ndarray]:
    """``region`` (vertex indices) split into the patches the mesh connects (a vertex and its
    mirror partner count as connected, so a patch and its mirror image are smoothed together),
    or ``[]`` when it is one patch."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = s.ring[region][:, region]
    if mirror is not None:
        pos = np.full(s.n, -1)
        pos[region] = np.arange(len(region))
        m = pos[np.maximum(mirror[region], 0)]
        ok = (mirror[region] >= 0) & (m >= 0)
        graph = graph + coo_matrix((np.ones(ok.sum()), (np.flatnonzero(ok), m[ok])), shape=graph.shape)
    count, label = connected_components(graph, directed=False)
    if count < 2:
        return []
    return [region[label == k] for k in range(count)]


def _relax_one(s: _Surface, field: MuscleField, movable: np.ndarray, lines: np.ndarray):
    disp = np.zeros((s.n, 3))
    disp[field.indices] = field.displacement
    support = np.zeros(s.n, dtype=bool)
    support[field.indices] = True
    reach = s.grow(support, RELAX_REACH) & movable
    out, before, after, kept = _smooth(s, disp, lambda d: (d,), reach, (lines,), unfold=field.name not in NOT_UNFOLDED)
    if not kept:
        return field, Relaxed(field.name, before, before, 0, 0.0)
    peak = float(np.linalg.norm(field.displacement, axis=1).max()) if len(field.indices) else 0.0
    change = float(np.linalg.norm(out - disp, axis=1).max()) / peak if peak > 0 else 0.0
    from .muscles import as_field

    return as_field(field.name, out), Relaxed(field.name, before, after, kept, change)


def relax_fields(vertices, faces, fields: Iterable[MuscleField], *, measured: np.ndarray, movable: np.ndarray,
                 regions: Iterable[WrinkleField] = (), only: Iterable[str] | None = None,
                 mixes: Mapping[str, Mapping[str, float]] | None = None,
                 joints: tuple[Skeleton, Iterable[JointDrive]] | None = None,
                 ) -> tuple[tuple[MuscleField, ...], tuple[Relaxed, ...]]:
    """``fields`` with each one relaxed where, at weight 1, it folds or creases the skin (see
    the module).

    vertices : (V, 3) rest, m; faces : (F, 3) int64; measured : (V,) bool, the skin (where
    folds and creases count); movable : (V,) bool, the vertices a field may move; regions:
    the rig's wrinkle regions (a field's creases inside those its own actuator drives do not
    count); only: the names to relax (default all); mixes: control name -> {actuator: weight}
    (``shiwa.runtime.controls.CONTROL_MAP``): then, each field done, every mix of two or more
    of these fields and nothing else (both lip rolls at once) is measured as one, and where
    the sum folds or creases the skin one of its fields is relaxed on it, a step kept only if
    it leaves that field alone, and every mix it is in, no worse (``_relax_mixes``); joints:
    the rig's (skeleton, drives), so that mixes with joint actuators count too (a blink is the
    lid's turn and a little of the palpebral orbicularis), the turn added to the fields' sum as
    it is (only fields are relaxed).

    Returns the fields (a field left as it was is the same object) and, per field relaxed
    (one that folded or creased), a ``Relaxed`` record (a mix's named ``control: field``).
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
    if mixes:
        if s is None:
            s = _Surface(v, f, np.asarray(measured, dtype=bool))
        report += _relax_mixes(s, out, mixes, np.asarray(movable, dtype=bool), regions, names, joints)
    return tuple(out), tuple(report)


def _relax_mixes(s: _Surface, fields: list[MuscleField], mixes: Mapping[str, Mapping[str, float]],
                 movable: np.ndarray, regions: tuple[WrinkleField, ...], names: set[str] | None,
                 joints: tuple[Skeleton, Iterable[JointDrive]] | None = None) -> list[Relaxed]:
    """In place on ``fields``: each mix of fields (and joint actuators, with ``joints``; each
    actuator at most 1) that folds or creases the skin, relaxed through one of its fields (the
    most weighted first), measured alone and in every mix it is part of."""
    from ..runtime.fields import axis_angle_matrix

    at = {fd.name: k for k, fd in enumerate(fields)}
    turns: dict[str, list[tuple[np.ndarray, JointDrive]]] = {}
    if joints is not None:
        skeleton, drives = joints
        for d in drives:
            if d.angle and d.joint in skeleton.names:
                j = skeleton.index(d.joint)
                turns.setdefault(d.actuator, []).append((np.where(skeleton.joints == j, skeleton.weights, 0.0).sum(axis=1), d))
        pivots = {d.joint: skeleton.pivots[skeleton.index(d.joint)] for ds in turns.values() for _, d in ds}
    seen, combos = set(), []
    for control, mix in sorted(mixes.items()):
        mix = {a: min(1.0, float(c)) for a, c in mix.items() if c > 0.0}
        key = tuple(sorted(mix.items()))
        if len(mix) >= 2 and all(a in at or a in turns for a in mix) and any(a in at for a in mix) and key not in seen:
            seen.add(key)
            combos.append((control, mix, _driven_lines(regions, mix, s.n)))
    if not combos:
        return []

    changed: dict[str, int] = {}  # how often each field has been relaxed here (keys ``grown``)

    def dense(name, c=1.0):  # (made again each time: kept, a (V, 3) per actuator and share adds up)
        out = np.zeros((s.n, 3))
        if name in at:
            fd = fields[at[name]]
            out[fd.indices] = c * fd.displacement
        for w, d in turns.get(name, ()):  # the joint's turn at this share, on the rest shape
            p = pivots[d.joint]
            out += w[:, None] * ((s.v - p) @ axis_angle_matrix(d.axis, c * d.angle).T + p - s.v)
        return out

    grown: dict = {}

    def reach_of(mix):  # near the mix's fields (what relaxing a field cannot reach, it cannot mend)
        out = np.zeros(s.n, dtype=bool)
        for a in mix:
            if a in at:
                key = (a, changed.get(a, 0))
                if key not in grown:
                    support = np.zeros(s.n, dtype=bool)
                    support[fields[at[a]].indices] = True
                    grown[key] = s.grow(support, RELAX_REACH) & movable
                out |= grown[key]
        return out

    report = []
    for control, mix, lines in combos:
        total = sum(dense(a, c) for a, c in mix.items())
        live = s.faces_of(s.grow(reach_of(mix), 1))
        edges = np.flatnonzero((live[s.fa] | live[s.fb]) & s.edge_ok)
        folds, creases, bad, _ = _faults(s, total, np.flatnonzero(live), edges, lines)
        if not (folds or creases):
            continue
        if any(a in turns for a in mix):  # what the joints' turns do alone no field mends
            jf, jc, _, _ = _faults(s, sum(dense(a, c) for a, c in mix.items() if a in turns),
                                   np.flatnonzero(live), edges, lines)
            if _FOLD_COST * folds + creases <= _FOLD_COST * jf + jc:
                continue
        near = s.grow(bad, RELAX_RINGS + _WIDER)
        for name in sorted(mix, key=lambda a: -mix[a]):
            if name not in at or (names is not None and name not in names) or not near[fields[at[name]].indices].any():
                continue
            # the field alone, and each mix it is in, with the rest of that mix as it is
            uses = [(1.0, 0.0, _driven_lines(regions, {name: 1.0}, s.n), {name: 1.0})]
            uses += [(m[name], sum(dense(a, c) for a, c in m.items() if a != name), ln, m)
                     for _, m, ln in combos if name in m]
            reach = np.zeros(s.n, dtype=bool)
            for *_, m in uses:
                reach |= reach_of(m)
            state = dense(name)
            new, before, after, kept = _smooth(s, state, lambda d, uses=uses: tuple(c * d + rest for c, rest, _, _ in uses),
                                               reach, tuple(ln for _, _, ln, _ in uses), unfold=False)
            if kept:
                idx = np.flatnonzero(np.abs(new).sum(axis=1) > 0.0)
                fields[at[name]] = MuscleField(name, idx, np.ascontiguousarray(new[idx]))
                changed[name] = changed.get(name, 0) + 1
                peak = float(np.linalg.norm(state, axis=1).max()) or 1.0
                report.append(Relaxed(f"{control}: {name}", before, after, kept,
                                      float(np.linalg.norm(new - state, axis=1).max()) / peak))
                break
    return report


def _driven_lines(regions: tuple[WrinkleField, ...], actuator: str | Mapping[str, float], n: int) -> np.ndarray:
    """(V,) bool: the vertices moved by the wrinkle regions ``actuator`` at 1 (or a mix of
    actuators) drives."""
    out = np.zeros(n, dtype=bool)
    act: Mapping[str, float] = {actuator: 1.0} if isinstance(actuator, str) else actuator
    for w in regions:
        if w.activation(act) > 0.0:
            moved = np.linalg.norm(w.displacement(), axis=1) > 0.0
            out[w.indices[moved]] = True
    return out


def relax_joint_weights(vertices, faces, skeleton: Skeleton, drives: Iterable[JointDrive], *, measured: np.ndarray,
                        movable: np.ndarray, regions: Iterable[WrinkleField] = (),
                        joints: Iterable[Iterable[str]] = RELAXED_JOINTS) -> tuple[Skeleton, tuple[Relaxed, ...]]:
    """``skeleton`` with the skin weights of ``joints`` relaxed where their drives, each at
    weight 1, fold or crease the skin (see the module): a joint's turn at full weight moves a
    vertex by ``w * (R (p - pivot) + pivot - p)``, linear in its weight ``w``, so the weight is
    smoothed as a field is, a step kept only where it helps the drives (the lid's closing and
    its raise alike) and hurts none.

    ``joints``: groups of joint names relaxed together (a left and a right lid as one, so a
    mirror-symmetric head keeps mirror-symmetric weights: each step is averaged with its mirror
    image where the mesh has one). Only vertices that follow the joint or no joint but the head
    are smoothed (a vertex another joint holds keeps its weights), and only where fields may
    move (``movable``)."""
    from dataclasses import replace as _replace

    from ..runtime.fields import axis_angle_matrix

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    regions = tuple(regions)
    drives = tuple(drives)
    mov = np.asarray(movable, dtype=bool)
    s = None
    partner = None
    joint_ids, weights = skeleton.joints.copy(), skeleton.weights.copy()
    report = []
    for group in joints:
        ids = [skeleton.index(n) for n in group if n in skeleton.names]
        own = {j: np.where(joint_ids[:, 1] == j, weights[:, 1], 0.0) for j in ids}
        ids = [j for j in ids if np.any(own[j] > 0) and any(d.joint == skeleton.names[j] and d.angle for d in drives)]
        if not ids:
            continue
        if s is None:
            s = _Surface(v, f, np.asarray(measured, dtype=bool))
            partner = _mirror_partners(v)
        # each joint's reach: near its own weights, on vertices no other joint holds
        reach = {j: s.grow(own[j] > 0, RELAX_REACH) & ((joint_ids[:, 1] == j) | (weights[:, 1] == 0.0)) & mov for j in ids}
        taken = np.zeros(s.n, dtype=int)
        for j in ids:  # (the groups' joints lie apart; where two reaches meet, the first keeps it)
            reach[j] &= taken == 0
            taken[reach[j]] = j + 1
        both = taken > 0
        w = sum(np.where(reach[j], own[j], 0.0) for j in ids)
        shapes, lines = [], []
        for j in ids:
            pivot = skeleton.pivots[j]
            for d in drives:
                if d.joint == skeleton.names[j] and d.angle:
                    for turn in TURNS:
                        chord = (v - pivot) @ axis_angle_matrix(d.axis, turn * d.angle).T + pivot - v
                        shapes.append(np.where(reach[j][:, None], chord, 0.0))
                        lines.append(_driven_lines(regions, d.actuator, len(v)))
        out, before, after, kept = _smooth(s, w, lambda x: tuple(x[:, None] * c for c in shapes), both,
                                           tuple(lines), mirror=partner, chords=tuple(shapes))
        name = "+".join(skeleton.names[j] for j in ids)
        if before != (0, 0):
            report.append(Relaxed(name, before, after, kept, float(np.abs(out - w).max())))
        if kept:
            out = np.clip(out, 0.0, 1.0)
            for j in ids:
                on = reach[j] & (out > 1e-6)
                off = reach[j] & ~on & (joint_ids[:, 1] == j)
                joint_ids[on, 1] = j
                weights[on, 1] = out[on]
                joint_ids[off, 1] = 0
                weights[off, 1] = 0.0
            weights[:, 0] = 1.0 - weights[:, 1]
    if not any(r.steps for r in report):
        return skeleton, tuple(report)
    return _replace(skeleton, joints=joint_ids, weights=weights), tuple(report)


def _mirror_partners(v: np.ndarray) -> np.ndarray:
    """(V,) int: the vertex at each vertex's mirror image about x = 0 (within 1e-6 of the
    mesh's size), else -1."""
    from scipy.spatial import cKDTree

    size = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    dist, j = cKDTree(v).query(v * np.array([-1.0, 1.0, 1.0]))
    return np.where(dist < 1e-6 * size, j, -1)
