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
from scipy.linalg.blas import daxpy

from .runtime import RigRuntime, _pick, head_rotation_matrix

__all__ = ["streaming_order", "Blocks", "StreamEvaluator"]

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
    face_range: tuple[int, int]
    vertex_range: tuple[int, int]

    @staticmethod
    def from_sparse(indices: np.ndarray, values: np.ndarray, *, first_face: np.ndarray, faces: np.ndarray,
                    face_mask_of) -> "Blocks":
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
        frange, vrange = face_mask_of(idx)
        return Blocks(starts, stops, offsets, data, frange, vrange)

    def axpy(self, a: float, out: np.ndarray) -> None:
        """``out[support] += a * field`` block by block (out: C-contiguous (V, 3))."""
        for lo, hi, off in zip(self.starts.tolist(), self.stops.tolist(), self.offsets.tolist()):
            dst = out[lo:hi].reshape(-1)
            src = self.data[off:off + hi - lo].reshape(-1)
            daxpy(src, dst, a=a)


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


def _union(ranges: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Merge (face_lo, face_hi, vertex_lo, vertex_hi) groups that overlap in either range."""
    ranges = sorted(r for r in ranges if r[1] > r[0])
    out: list[list[int]] = []
    for r in ranges:
        for o in out:
            if r[0] < o[1] and o[0] < r[1] or r[2] < o[3] and o[2] < r[3]:
                o[0], o[1], o[2], o[3] = min(o[0], r[0]), max(o[1], r[1]), min(o[2], r[2]), max(o[3], r[3])
                break
        else:
            out.append(list(r))
    if len(out) > 1 and len(out) != len(ranges):
        return _union([tuple(o) for o in out])
    return [tuple(o) for o in out]


class StreamEvaluator:
    """The fast evaluator of a ``RigRuntime`` whose vertices are in streaming order and whose
    faces are sorted by their first vertex (``build`` checks the latter)."""

    def __init__(self, runtime: RigRuntime) -> None:
        self.runtime = runtime
        v, f = runtime.rest_vertices, runtime.faces
        self.n_vertices = len(v)
        first = f.min(axis=1)
        if np.any(np.diff(first) < 0):
            raise ValueError("StreamEvaluator expects faces sorted by their smallest vertex index")
        self._first = first
        # faces touching a vertex: incidence of the smallest/largest face index per vertex
        n = len(v)
        face_ids = np.repeat(np.arange(len(f)), 3)
        flat = f.ravel()
        self._face_lo = np.full(n, len(f), dtype=np.int64)
        np.minimum.at(self._face_lo, flat, face_ids)
        self._face_hi = np.full(n, -1, dtype=np.int64)
        np.maximum.at(self._face_hi, flat, face_ids)
        # per face: the smallest and largest vertex index, cumulative over face ranges
        self._fmin, self._fmax = first, f.max(axis=1)

        def ranges_of(idx):
            if idx.size == 0:
                return (0, 0), (0, 0)
            lo = int(self._face_lo[idx].min())
            hi = int(self._face_hi[idx].max()) + 1
            if lo >= hi:
                return (0, 0), (0, 0)
            return (lo, hi), (int(self._fmin[lo:hi].min()), int(self._fmax[lo:hi].max()) + 1)

        self.muscles = {m.name: Blocks.from_sparse(m.indices, m.displacement, first_face=first, faces=f, face_mask_of=ranges_of)
                        for m in runtime.muscles}
        self.wrinkles = {w.name: Blocks.from_sparse(w.indices, w.displacement(), first_face=first, faces=f, face_mask_of=ranges_of)
                         for w in runtime.wrinkles}
        self._wrinkle_idx = {w.name: w.indices for w in runtime.wrinkles}
        self._ranges_of = ranges_of
        sk = runtime.skeleton
        self.joints = {}
        for j, name in enumerate(sk.names):
            if sk.parents[j] < 0:
                continue
            w = np.where(sk.joints == j, sk.weights, 0.0).sum(axis=1)
            idx = np.flatnonzero(w > 0)
            if idx.size:
                self.joints[j] = Blocks.from_sparse(idx, w[idx], first_face=first, faces=f, face_mask_of=ranges_of)
        self._fn_rest = self._face_normals(v, 0, len(f))
        self._acc_rest = np.empty((n, 3))
        for c in range(3):
            self._acc_rest[:, c] = np.bincount(flat, weights=np.repeat(self._fn_rest[:, c], 3), minlength=n)
        self.rest_normals = _unit(self._acc_rest.copy())

    # -- positions ------------------------------------------------------------------------
    def _face_normals(self, x, lo, hi):
        f = self.runtime.faces[lo:hi]
        a = x[f[:, 0]]
        e1 = x[f[:, 1]] - a
        e2 = x[f[:, 2]] - a
        return np.cross(e1, e2)

    def positions(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None, apply_head=True):
        """(V, 3) vertices (the reference's result) and the list of touched ranges."""
        rt = self.runtime
        if out is None:
            out = np.empty_like(rt.rest_vertices)
        np.copyto(out, rt.rest_vertices)
        touched = []
        for name, blocks in self.muscles.items():
            a = activations.get(name, 0.0)
            if a:
                blocks.axpy(float(a), out)
                touched.append(blocks)
        for w in rt.wrinkles:
            t = w.activation(activations)
            if t <= 0.0:
                continue
            weight = w.time_weight(t, _pick(n_t, w.name))
            if not weight:
                continue
            blocks = self.wrinkles[w.name]
            ns = _pick(n_s, w.name)
            if ns is None or ns == w.n_s:
                blocks.axpy(float(weight), out)
            else:
                out[w.indices] += weight * w.compute_displacement(ns)
            touched.append(blocks)
        local = rt.local_rotations(activations)
        sk = rt.skeleton
        eye = np.eye(3)
        for j, blocks in self.joints.items():
            rot = local[j]
            if np.array_equal(rot, eye):
                continue
            delta = rot - eye
            p = sk.pivots[j]
            for lo, hi, off in zip(blocks.starts.tolist(), blocks.stops.tolist(), blocks.offsets.tolist()):
                x = out[lo:hi]
                move = (x - p) @ delta.T
                move *= blocks.data[off:off + hi - lo, None]
                x += move
            touched.append(blocks)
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
        x[:] = x @ head_rot.T
        x += p
        return x

    def normals(self, x: np.ndarray, touched, *, out=None) -> np.ndarray:
        """(V, 3) unit vertex normals of ``x`` (bind pose, before the head's turn): the rest
        normals, recomputed on the touched ranges only."""
        if out is None:
            out = np.empty_like(x)
        np.copyto(out, self.rest_normals)
        for flo, fhi, vlo, vhi in _union([b.face_range + b.vertex_range for b in touched]):
            f = self.runtime.faces[flo:fhi]
            fn = self._face_normals(x, flo, fhi)
            fn -= self._fn_rest[flo:fhi]
            idx = (f - vlo).ravel()
            acc = self._acc_rest[vlo:vhi].copy()
            for c in range(3):
                acc[:, c] += np.bincount(idx, weights=np.repeat(fn[:, c], 3), minlength=vhi - vlo)
            out[vlo:vhi] = _unit(acc)
        return out


def _unit(acc: np.ndarray) -> np.ndarray:
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    ok = length > 0
    acc[ok] /= length[ok, None]
    acc[~ok] = (0.0, 0.0, 1.0)
    return acc
