"""Streaming evaluation of a rig: the reference evaluator's math over contiguous vertex ranges.

``RigRuntime.evaluate`` (runtime.py) is the reference: sparse fancy-indexed updates. Here the
same sums are arranged so a frame streams through memory:

- at build time the rig's vertices are **reordered** so that each field's support (each
  muscle, wrinkle region and joint's skinned rows) is one or a few contiguous ranges
  (``streaming_order``: vertices sorted by the reflected-Gray-code rank of their membership
  bits, the largest supports on the highest bits; vertices no field touches go last);
- each field is stored as blocks ``(lo, hi, data[hi - lo, 3])``, zero-padded across small
  gaps, so applying it is a BLAS axpy on a slice;
- skinning applies each moved joint on its block: ``x += w (R - I)(x - p)`` (the root's
  rotation, the head, is applied last to everything: LBS with weights summing to one);
- normals are updated incrementally: faces are sorted by their first vertex, each field knows
  the face range touching its support and the vertex range of those faces; a frame recomputes
  the face normals of the active ranges only and adds their change to the rest accumulation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.linalg.blas import daxpy as _daxpy

from .runtime import RigRuntime, _pick, head_rotation_matrix

__all__ = ["streaming_order", "Blocks", "StreamEvaluator", "rotate"]


def rotate(points: np.ndarray, matrix: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """``points @ matrix.T`` for (n, 3) rows and a (3, 3) matrix, without BLAS: a product with
    an inner size of 3 gains nothing from it, and threaded BLAS can be far slower on a busy
    machine."""
    return np.einsum("ij,kj->ik", points, matrix, out=out)

_GAP = 64
"""Gaps of at most this many vertices inside a support are padded with zeros."""
_MAX_BLOCKS = 12
_MAX_PADDING = 0.5


def streaming_order(n_vertices: int, supports: list[np.ndarray]) -> np.ndarray:
    """A permutation ``perm`` (new index r holds old vertex ``perm[r]``) making each support's
    members nearly contiguous. ``supports``: lists of old vertex indices."""
    sizes = [len(s) for s in supports]
    chosen = sorted(range(len(supports)), key=lambda k: -sizes[k])[:63]
    mask = np.zeros(n_vertices, dtype=np.uint64)
    # the largest support gets the highest bit: contiguous in the Gray order
    for rank, k in enumerate(chosen):
        bit = np.uint64(1) << np.uint64(62 - rank)
        mask[np.asarray(supports[k], dtype=np.int64)] |= bit
    gray_rank = mask.copy()
    shift = 1
    while shift < 64:
        gray_rank ^= gray_rank >> np.uint64(shift)
        shift *= 2
    return np.lexsort((np.arange(n_vertices), gray_rank, mask == 0)).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Blocks:
    """A sparse per-vertex field as contiguous blocks: ``starts/stops (B,)`` vertex ranges,
    ``offsets (B,)`` into ``data (n, 3)`` (zero rows pad the gaps)."""

    starts: np.ndarray
    stops: np.ndarray
    offsets: np.ndarray
    data: np.ndarray
    support: np.ndarray

    @staticmethod
    def from_sparse(indices: np.ndarray, values: np.ndarray) -> "Blocks":
        idx = np.asarray(indices, dtype=np.int64)
        runs = _runs(idx)
        starts, stops = _merge(runs, len(idx))
        total = int((stops - starts).sum())
        width = values.shape[1] if values.ndim == 2 else 0
        data = np.zeros((total, width) if width else (total,))
        offsets = np.concatenate([[0], np.cumsum(stops - starts)[:-1]]).astype(np.int64)
        # place each value at its row inside its block
        block = np.searchsorted(stops, idx, side="right")
        data[offsets[block] + idx - starts[block]] = values
        return Blocks(starts, stops, offsets, data, idx)

    def axpy(self, a: float, out: np.ndarray, scratch: np.ndarray) -> None:
        """``out[support] += a * field`` block by block, in place (BLAS ``daxpy``: one pass
        over each block, no temporary); through ``scratch`` where ``out`` is not contiguous."""
        direct = out.flags.c_contiguous and out.dtype == np.float64 and self.data.ndim == 2
        for lo, hi, off in zip(self.starts.tolist(), self.stops.tolist(), self.offsets.tolist()):
            dst = out[lo:hi]
            src = self.data[off:off + hi - lo]
            if direct:
                _daxpy(src.reshape(-1), dst.reshape(-1), a=a)
            else:
                tmp = scratch[: hi - lo]
                np.multiply(src, a, out=tmp)
                np.add(dst, tmp, out=dst)


def _runs(idx: np.ndarray) -> np.ndarray:
    if idx.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    cut = np.flatnonzero(np.diff(idx) != 1) + 1
    starts = idx[np.concatenate([[0], cut])]
    stops = idx[np.concatenate([cut - 1, [idx.size - 1]])] + 1
    return np.stack([starts, stops], axis=1)


def _merge(runs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    if len(runs) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    starts, stops = list(runs[:, 0]), list(runs[:, 1])
    gaps = [starts[i + 1] - stops[i] for i in range(len(starts) - 1)]
    padding = 0
    # merge the smallest gaps first: always those under _GAP, then more while too many blocks
    order = np.argsort(gaps, kind="stable")
    merged = np.zeros(len(gaps), dtype=bool)
    n_blocks = len(starts)
    for g in order:
        gap = gaps[g]
        if gap <= _GAP or (n_blocks > _MAX_BLOCKS and padding + gap <= _MAX_PADDING * k):
            merged[g] = True
            padding += gap
            n_blocks -= 1
        else:
            break
    out_lo, out_hi = [starts[0]], [stops[0]]
    for i in range(len(gaps)):
        if merged[i]:
            out_hi[-1] = stops[i + 1]
        else:
            out_lo.append(starts[i + 1])
            out_hi.append(stops[i + 1])
    return np.asarray(out_lo, dtype=np.int64), np.asarray(out_hi, dtype=np.int64)


class StreamEvaluator:
    """The fast evaluator of a ``RigRuntime`` whose vertices are in streaming order and whose
    faces are sorted by their first vertex (``build`` checks the latter)."""

    def __init__(self, runtime: RigRuntime) -> None:
        self.runtime = runtime
        v, f = runtime.rest_vertices, runtime.faces
        n = len(v)
        self.muscles = {m.name: Blocks.from_sparse(m.indices, m.displacement) for m in runtime.muscles}
        self.wrinkles = {w.name: Blocks.from_sparse(w.indices, w.displacement()) for w in runtime.wrinkles}
        sk = runtime.skeleton
        self.joints = {}
        for j in range(len(sk.names)):
            if sk.parents[j] < 0:
                continue
            w = np.where(sk.joints == j, sk.weights, 0.0).sum(axis=1)
            idx = np.flatnonzero(w > 0)
            if idx.size:
                self.joints[j] = Blocks.from_sparse(idx, w[idx])
        longest = max([int((b.stops - b.starts).max(initial=0)) for b in self._all_blocks()] + [1])
        self._scratch = np.empty((longest, 3))
        self._columns = np.empty((5, longest))
        self._fn_rest = _cross(v, f)
        flat = f.ravel()
        self._acc_rest = np.empty((n, 3))
        for c in range(3):
            self._acc_rest[:, c] = np.bincount(flat, weights=np.repeat(self._fn_rest[:, c], 3), minlength=n)
        self.rest_normals = _unit(self._acc_rest.copy())
        self._plans: dict = {}
        self._joint_plans: dict = {}
        self._expansion = None
        self._pool: dict = {}  # the normal plans' temporaries (``_NormalPlan.scratch``)

    def _all_blocks(self):
        return list(self.muscles.values()) + list(self.wrinkles.values()) + list(self.joints.values())

    def _plan(self, touched: tuple) -> "_NormalPlan":
        """The faces touching the moved vertices of this set of fields (cached per set)."""
        key = tuple(id(b) for b in touched)
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) > 64:
                self._plans.clear()
            plan = _NormalPlan.build(self.runtime.faces, len(self.runtime.rest_vertices), touched,
                                     self._fn_rest, self._acc_rest)
            self._plans[key] = plan
        return plan

    # -- positions ------------------------------------------------------------------------
    def positions(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None, apply_head=True):
        """(V, 3) vertices (the reference's result) and the list of touched ranges."""
        rt = self.runtime
        scratch = self._scratch
        if out is None:
            out = np.empty_like(rt.rest_vertices)
        np.copyto(out, rt.rest_vertices)
        touched = []
        for name, blocks in self.muscles.items():
            a = activations.get(name, 0.0)
            if a:
                blocks.axpy(float(a), out, self._scratch)
                touched.append((blocks, float(a), name))
        for w in rt.wrinkles:
            t = w.activation(activations)
            if t <= 0.0:
                continue
            nt = _pick(n_t, w.name)
            weight = _time_weight(t, w.n_t if nt is None else nt, w.order_t)
            if not weight:
                continue
            blocks = self.wrinkles[w.name]
            ns = _pick(n_s, w.name)
            if ns is None or ns == w.n_s:
                blocks.axpy(float(weight), out, self._scratch)
                touched.append((blocks, float(weight), w.name))
            else:
                out[w.indices] += weight * w.compute_displacement(ns)
                touched.append((blocks, float(weight), None))  # not the stored field
        local = rt.local_rotations(activations)
        sk = rt.skeleton
        eye = np.eye(3)
        for j, blocks in self.joints.items():
            rot = local[j]
            if np.array_equal(rot, eye):
                continue
            delta = rot - eye
            p = sk.pivots[j]
            # x += w (R - I)(x - p), one coordinate at a time: only the non-zero entries of
            # R - I cost anything (a turn about X leaves the x coordinates alone)
            terms = [[(c, float(delta[k, c])) for c in range(3) if delta[k, c] != 0.0] for k in range(3)]
            used = sorted({c for row in terms for c, _ in row})
            for lo, hi, off in zip(blocks.starts.tolist(), blocks.stops.tolist(), blocks.offsets.tolist()):
                n = hi - lo
                x = out[lo:hi]
                rel = {}
                for i, c in enumerate(used):
                    r = self._columns[i, :n]
                    np.subtract(x[:, c], p[c], out=r)
                    rel[c] = r
                w = blocks.data[off:off + n]
                move = self._columns[3, :n]
                tmp = self._columns[4, :n]
                for k in range(3):
                    if not terms[k]:
                        continue
                    (c0, d0), *rest = terms[k]
                    np.multiply(rel[c0], d0, out=move)
                    for c, dk in rest:
                        np.multiply(rel[c], dk, out=tmp)
                        move += tmp
                    move *= w
                    x[:, k] += move
            touched.append((blocks, rot, ("joint", j)))  # a rotation: not a linear field
        head_rot = None
        if head is not None and any(head):
            head_rot = head_rotation_matrix(*head)
            if apply_head:
                self.apply_head(out, head_rot)
        return out, touched, head_rot

    def apply_head(self, x: np.ndarray, head_rot: np.ndarray) -> np.ndarray:
        """In place: the root joint's rotation about its pivot, for positions ``x``."""
        sk = self.runtime.skeleton
        p = sk.pivots[sk.index("head")]
        x -= p
        x[:] = rotate(x, head_rot)
        x += p
        return x

    def normals(self, x: np.ndarray, touched, *, out=None) -> np.ndarray:
        """(V, 3) unit vertex normals of ``x`` (bind pose, before the head's turn): the rest
        normals, updated where the touched fields moved vertices.

        When every touched field is a stored morph (no joint turned, wrinkles at their default
        ``n_s``), the normal sums are a polynomial of degree two in the activations, since a
        face normal ``(x_b - x_a) x (x_c - x_a)`` is bilinear in positions: they are then
        streamed from precomputed per-field terms (``_NormalExpansion``), exactly. Otherwise
        the faces around the moved vertices are recomputed and their change added to the
        rest sums."""
        if out is None:
            out = np.empty_like(x)
        np.copyto(out, self.rest_normals)
        if not touched:
            return out
        if any(key is None for _, _, key in touched):
            plan = self._plan(tuple(b for b, _, _ in touched))
            self._apply_plan(plan, x, out)
            return out
        coefs = {key: c for _, c, key in touched if isinstance(key, str)}
        if coefs:
            if self._expansion is None:
                self._expansion = _NormalExpansion(self)
            self._expansion.normals(coefs, out)
        turned = [(key[1], rot) for _, rot, key in touched if isinstance(key, tuple)]
        if turned:
            # rigidly turned neighbourhoods: their morphed normals, turned; the band where the
            # weights change (and its rim) recomputed from the final positions
            key = tuple(j for j, _ in turned)
            plan = self._joint_plans.get(key)
            if plan is None:
                plan = self._joint_plans[key] = _JointPlan.build(self, key)
            for (j, rot), rigid, (rows, turned_rows) in zip(turned, plan.rigid, plan.scratch):
                np.take(out, rigid, axis=0, out=rows, mode="clip")
                np.matmul(rows, rot.T, out=turned_rows)
                out[rigid] = turned_rows
            self._apply_plan(plan.band, x, out)
        return out

    def _apply_plan(self, plan: "_NormalPlan", x: np.ndarray, out: np.ndarray) -> None:
        # gather the plan's vertices once, as coordinate rows (structure of arrays): the face
        # gathers then hit a small, cache-resident array; every temporary is the plan's scratch
        s = plan.scratch(self._pool)
        np.take(x, plan.vertices, axis=0, out=s.rows, mode="clip")
        np.copyto(s.xs, s.rows.T)
        fn = _cross_gathered(s.xs, plan.gather, s)
        if not plan.absolute:
            fn -= plan.fn_rest
        acc = s.acc  # normal sums, one coordinate per row
        for c in range(3):
            acc[c] = plan.incidence @ fn[c]
        if not plan.absolute:
            acc += plan.acc_rest
        length = s.length
        np.multiply(acc[0], acc[0], out=length)
        np.multiply(acc[1], acc[1], out=s.length2)
        length += s.length2
        np.multiply(acc[2], acc[2], out=s.length2)
        length += s.length2
        np.sqrt(length, out=length)
        zero = length == 0
        np.maximum(length, 1e-300, out=length)
        unit = s.unit  # (rows, 3): the division writes the rows' layout
        for c in range(3):
            np.divide(acc[c], length, out=unit[:, c])
        if zero.any():
            unit[zero] = (0.0, 0.0, 1.0)
        # the plan's rows are mostly contiguous in the streaming order: write by runs
        for lo, hi, off in plan.runs:
            out[lo:hi] = unit[off:off + hi - lo]


@dataclass(frozen=True, eq=False)
class _JointPlan:
    """For a set of turned joints: each joint's rigid rows (weight 1 on it, and so on every
    face around them) and the plan of the rest of its rows and their rim (absolute sums)."""

    rigid: tuple
    band: "_NormalPlan"
    scratch: tuple = ()  # per joint: two (len(rigid), 3) arrays, its rows before and after the turn

    def __post_init__(self) -> None:
        object.__setattr__(self, "scratch", tuple((np.empty((len(r), 3)), np.empty((len(r), 3)))
                                                  for r in self.rigid))

    @staticmethod
    def build(ev: "StreamEvaluator", joints: tuple) -> "_JointPlan":
        rt = ev.runtime
        f, n = rt.faces, len(rt.rest_vertices)
        sk = rt.skeleton
        rigid_all = np.zeros(n, dtype=bool)
        skinned = np.zeros(n, dtype=bool)
        rigid = []
        for j in joints:
            w = np.where(sk.joints == j, sk.weights, 0.0).sum(axis=1)
            full = w == 1.0
            rim = np.zeros(n, dtype=bool)
            rim[f[~full[f].all(axis=1)]] = True
            r = full & ~rim
            rigid.append(np.flatnonzero(r))
            rigid_all |= r
            skinned |= w > 0
        near = np.zeros(n, dtype=bool)
        near[f[skinned[f].any(axis=1)]] = True
        band = np.flatnonzero(near & ~rigid_all)
        return _JointPlan(tuple(rigid), _absolute_plan(f, n, band))


@dataclass(frozen=True, eq=False)
class _PlanScratch:
    """Preallocated temporaries of one plan (a frame allocates nothing of the plan's size)."""

    rows: np.ndarray    # (k, 3) gathered positions
    xs: np.ndarray      # (3, k) the same, one coordinate per row
    g: np.ndarray       # (3, 3, f) corner coordinates of the faces
    fn: np.ndarray      # (3, f) face normals
    tmp: np.ndarray     # (f,)
    acc: np.ndarray     # (3, rows) normal sums
    length: np.ndarray  # (rows,)
    length2: np.ndarray
    unit: np.ndarray    # (rows, 3) unit normals


@dataclass(frozen=True, eq=False)
class _NormalPlan:
    corners: np.ndarray      # (3, f) intp: the faces touching moved vertices, local indices
    fn_rest: np.ndarray      # (3, f) their rest area-weighted normals
    vertices: np.ndarray     # (k,) every vertex of those faces (global, sorted)
    incidence: object        # (k, f) CSR: vertex-face incidence
    acc_rest: np.ndarray     # (3, k) rest normal sums of those vertices
    runs: tuple              # (lo, hi, offset): ``vertices`` as contiguous runs
    absolute: bool = False   # no rest terms: the sums are recomputed whole
    gather: np.ndarray = None  # (3, 3, f) intp: [corner, coordinate] flat indices into (3, k)

    def __post_init__(self) -> None:
        k = len(self.vertices)
        gather = self.corners[:, None, :] + (k * np.arange(3))[None, :, None]
        object.__setattr__(self, "gather", np.ascontiguousarray(gather, dtype=np.intp))

    def scratch(self, pool: dict) -> "_PlanScratch":
        """Temporaries of this plan's sizes, as views of ``pool``'s buffers (grown as needed,
        shared by every plan of an evaluator: plans are cached, their temporaries are not)."""
        k, f, rows = len(self.vertices), self.corners.shape[1], self.incidence.shape[0]
        sizes = {"rows": 3 * k, "xs": 3 * k, "g": 9 * f, "fn": 3 * f, "tmp": f, "acc": 3 * rows,
                 "length": rows, "length2": rows, "unit": 3 * rows}
        for name, size in sizes.items():
            if pool.get(name) is None or pool[name].size < size:
                pool[name] = np.empty(size)
        return _PlanScratch(
            rows=pool["rows"][: 3 * k].reshape(k, 3), xs=pool["xs"][: 3 * k].reshape(3, k),
            g=pool["g"][: 9 * f].reshape(3, 3, f), fn=pool["fn"][: 3 * f].reshape(3, f),
            tmp=pool["tmp"][:f], acc=pool["acc"][: 3 * rows].reshape(3, rows),
            length=pool["length"][:rows], length2=pool["length2"][:rows],
            unit=pool["unit"][: 3 * rows].reshape(rows, 3))

    @staticmethod
    def build(faces, n_vertices, touched, fn_rest, acc_rest) -> "_NormalPlan":
        moved = np.zeros(n_vertices, dtype=bool)
        for b in touched:
            moved[b.support] = True
        ids = np.flatnonzero(moved[faces].any(axis=1))
        vertices, local = np.unique(faces[ids], return_inverse=True)
        local = local.reshape(-1, 3)
        cols = np.repeat(np.arange(len(ids)), 3)
        inc = sparse.csr_matrix((np.ones(local.size), (local.ravel(), cols)), shape=(len(vertices), len(ids)))
        corners = np.ascontiguousarray(local.T).astype(np.intp)
        r = _runs(vertices)
        offsets = np.concatenate([[0], np.cumsum(r[:, 1] - r[:, 0])[:-1]]) if len(r) else np.zeros(0, np.int64)
        runs = tuple((int(a), int(b), int(o)) for (a, b), o in zip(r, offsets))
        return _NormalPlan(corners, np.ascontiguousarray(fn_rest[ids].T), vertices, inc,
                           np.ascontiguousarray(acc_rest[vertices].T), runs)


class _NormalExpansion:
    """Normal sums as ``acc = acc_rest + sum_i c_i L_i + sum_i c_i^2 Q_ii + sum_{i<j} c_i c_j Q_ij``
    over the stored morph fields ``D_i`` (coefficient ``c_i``: a muscle's activation or a
    wrinkle region's time weight), per vertex, with (summed over the faces around a vertex)

    - ``L_i = D_i,ba x r_ca + r_ba x D_i,ca`` (``r`` the rest positions, ``_ba = _b - _a``),
    - ``Q_ii = D_i,ba x D_i,ca``, ``Q_ij = D_i,ba x D_j,ca + D_j,ba x D_i,ca``.

    Each term is stored as ``Blocks`` over the vertices of the faces its fields move."""

    def __init__(self, ev: "StreamEvaluator") -> None:
        rt = ev.runtime
        v, f = rt.rest_vertices, rt.faces
        n, n_f = len(v), len(f)
        fields = [(m.name, m.indices, m.displacement) for m in rt.muscles]
        fields += [(w.name, w.indices, w.displacement()) for w in rt.wrinkles]
        self.linear, self.square = {}, {}
        face_sets, dense = {}, {}
        r_ba, r_ca = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
        for name, idx, d in fields:
            moved = np.zeros(n, dtype=bool)
            moved[idx] = True
            ids = np.flatnonzero(moved[f].any(axis=1))
            full = np.zeros((n, 3))
            full[idx] = d
            sub = f[ids]
            d_ba, d_ca = full[sub[:, 1]] - full[sub[:, 0]], full[sub[:, 2]] - full[sub[:, 0]]
            lin = np.cross(d_ba, r_ca[ids]) + np.cross(r_ba[ids], d_ca)
            self.linear[name] = _scatter_blocks(sub, lin, n)
            self.square[name] = _scatter_blocks(sub, np.cross(d_ba, d_ca), n)
            face_sets[name] = ids
            dense[name] = (d_ba, d_ca, ids)
        self.pairs = {}
        names = [name for name, _, _ in fields]
        in_face = np.zeros(n_f, dtype=np.int64)
        for i, a in enumerate(names):
            in_face[:] = -1
            in_face[face_sets[a]] = np.arange(len(face_sets[a]))
            for b in names[i + 1:]:
                common = face_sets[b][in_face[face_sets[b]] >= 0]
                if common.size == 0:
                    continue
                da_ba, da_ca, _ = dense[a]
                db_ba, db_ca, ids_b = dense[b]
                pa = in_face[common]
                pb = np.searchsorted(ids_b, common)
                q = np.cross(da_ba[pa], db_ca[pb]) + np.cross(db_ba[pb], da_ca[pa])
                if not np.any(q):
                    continue
                self.pairs[(a, b)] = _scatter_blocks(f[common], q, n)
        self.acc_rest = ev._acc_rest
        self.acc = np.empty_like(self.acc_rest)
        self._scratch = np.empty((0, 3))  # axpy's fallback only: ``acc`` is contiguous
        self._length = np.empty((2, n))
        self._ranges: dict = {}

    def normals(self, coefs: dict, out: np.ndarray) -> np.ndarray:
        names = tuple(sorted(coefs))
        terms = [(self.linear[k], coefs[k]) for k in names] + [(self.square[k], coefs[k] ** 2) for k in names]
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                q = self.pairs.get((a, b)) or self.pairs.get((b, a))
                if q is not None:
                    terms.append((q, coefs[a] * coefs[b]))
        ranges = self._ranges.get(names)
        if ranges is None:
            ranges = _merge_ranges([(lo, hi) for blocks, _ in terms
                                    for lo, hi in zip(blocks.starts.tolist(), blocks.stops.tolist())])
            if len(self._ranges) > 256:
                self._ranges.clear()
            self._ranges[names] = ranges
        acc = self.acc
        for lo, hi in ranges:
            np.copyto(acc[lo:hi], self.acc_rest[lo:hi])
        for blocks, c in terms:
            blocks.axpy(c, acc, self._scratch)
        for lo, hi in ranges:
            _unit_rows(acc[lo:hi], out[lo:hi], self._length[:, : hi - lo])
        return out


def _scatter_blocks(faces: np.ndarray, per_face: np.ndarray, n: int) -> Blocks:
    """Sum ``per_face (f, 3)`` onto the faces' vertices; the result as ``Blocks``."""
    vertices, local = np.unique(faces, return_inverse=True)
    local = local.reshape(-1)
    acc = np.empty((len(vertices), 3))
    for c in range(3):
        acc[:, c] = np.bincount(local, weights=np.repeat(per_face[:, c], 3), minlength=len(vertices))
    return Blocks.from_sparse(vertices, acc)


def _merge_ranges(ranges: list[tuple[int, int]], gap: int = 512) -> list[tuple[int, int]]:
    """Union of ranges, bridging gaps of at most ``gap`` (cheaper than another slice)."""
    out: list[list[int]] = []
    for lo, hi in sorted(ranges):
        if out and lo <= out[-1][1] + gap:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(lo, hi) for lo, hi in out]


def _absolute_plan(faces: np.ndarray, n: int, rows: np.ndarray) -> "_NormalPlan":
    """Normal sums of ``rows`` from every face around them (no rest terms)."""
    member = np.zeros(n, dtype=bool)
    member[rows] = True
    ids = np.flatnonzero(member[faces].any(axis=1))
    vertices, local = np.unique(faces[ids], return_inverse=True)
    local = local.reshape(-1, 3)
    keep = member[vertices]  # incidence rows: only ``rows`` (their sums are complete)
    row_of = np.cumsum(keep) - 1
    flat_v = local.ravel()
    cols = np.repeat(np.arange(len(ids)), 3)
    sel = keep[flat_v]
    inc = sparse.csr_matrix((np.ones(int(sel.sum())), (row_of[flat_v[sel]], cols[sel])),
                            shape=(int(keep.sum()), len(ids)))
    out_rows = vertices[keep]
    r = _runs(out_rows)
    offsets = np.concatenate([[0], np.cumsum(r[:, 1] - r[:, 0])[:-1]]) if len(r) else np.zeros(0, np.int64)
    runs = tuple((int(a), int(b), int(o)) for (a, b), o in zip(r, offsets))
    return _NormalPlan(np.ascontiguousarray(local.T).astype(np.intp), np.zeros((3, len(ids))), vertices, inc,
                       np.zeros((3, int(keep.sum()))), runs, absolute=True)


def _cross_gathered(xs: np.ndarray, gather: np.ndarray, s: "_PlanScratch") -> np.ndarray:
    """``s.fn (3, f)``: area-weighted face normals from coordinate rows ``xs (3, k)`` and the
    flat corner indices ``gather (3, 3, f)``, by components into the plan's scratch."""
    g = s.g
    np.take(xs.reshape(-1), gather, out=g, mode="clip")
    e = g[1:]
    e -= g[0]
    (bx, by, bz), (cx, cy, cz) = e
    fn, tmp = s.fn, s.tmp
    np.multiply(by, cz, out=fn[0]); np.multiply(bz, cy, out=tmp); fn[0] -= tmp
    np.multiply(bz, cx, out=fn[1]); np.multiply(bx, cz, out=tmp); fn[1] -= tmp
    np.multiply(bx, cy, out=fn[2]); np.multiply(by, cx, out=tmp); fn[2] -= tmp
    return fn


def _cross(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) area-weighted face normals (twice the area) of ``faces`` over positions ``x``."""
    a = x[faces[:, 0]]
    e1 = x[faces[:, 1]]
    e1 -= a
    e2 = x[faces[:, 2]]
    e2 -= a
    return np.cross(e1, e2)


def _time_weight(t: float, n: float, order: int) -> float:
    """``R(t; n)`` of eq. 6 for a scalar t (the formula of ``blend``, without its array
    machinery: this runs per region per frame)."""
    a = 1.0 + n
    if a == 0.0:
        return 1.0 if t == 1.0 else 0.0
    p = a * t**order
    return p / (p + (1.0 - t) ** order)


def _unit_rows(acc: np.ndarray, out: np.ndarray, scratch: np.ndarray) -> np.ndarray:
    """``out (n, 3)``: the rows of ``acc (n, 3)`` normalised, zero rows (0, 0, 1) (never NaN).
    Works column by column (long loops) with ``scratch (2, >= n)``; no allocation of the
    rows' size."""
    length, sq = scratch[0, : len(acc)], scratch[1, : len(acc)]
    np.multiply(acc[:, 0], acc[:, 0], out=length)
    np.multiply(acc[:, 1], acc[:, 1], out=sq)
    length += sq
    np.multiply(acc[:, 2], acc[:, 2], out=sq)
    length += sq
    np.sqrt(length, out=length)
    zero = length == 0
    np.maximum(length, 1e-300, out=length)
    for c in range(3):
        np.divide(acc[:, c], length, out=out[:, c])
    if zero.any():
        out[zero] = (0.0, 0.0, 1.0)
    return out


def _unit(acc: np.ndarray) -> np.ndarray:
    """Rows of ``acc`` normalised in place; zero rows become (0, 0, 1) (never NaN)."""
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    zero = length == 0
    np.maximum(length, 1e-300, out=length)
    acc /= length[:, None]
    if zero.any():
        acc[zero] = (0.0, 0.0, 1.0)
    return acc
