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
- normals: ``normals.FrameNormals``, one compiled pass over the rows, exact.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy

from ..errors import MeshError
from .runtime import RigRuntime, _pick, head_rotation_matrix

__all__ = ["streaming_order", "Blocks", "StreamEvaluator", "rotate", "NORMAL_DTYPES", "check_normals_out"]

NORMAL_DTYPES = (np.float32, np.float64)
"""The output types accepted for normals (float32 is the default)."""


def check_normals_out(out, n: int):
    """``out`` itself if it can take a frame's normals (C-contiguous (n, 3), a type of
    ``NORMAL_DTYPES``) or is None; ``MeshError`` otherwise."""
    if out is not None and not (isinstance(out, np.ndarray) and out.shape == (n, 3)
                                and out.dtype in NORMAL_DTYPES and out.flags.c_contiguous):
        got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
        raise MeshError(f"expected out_normals as a C-contiguous ({n}, 3) float32 or float64 array, got {got}")
    return out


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
        self.joints = {j: Blocks.from_sparse(idx, w[idx]) for j, w in runtime.skeleton.joint_weights().items()
                       if (idx := np.flatnonzero(w > 0)).size}
        longest = max([int((b.stops - b.starts).max(initial=0)) for b in self._all_blocks()] + [1])
        self._scratch = np.empty((longest, 3))
        self._columns = np.empty((5, longest))
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        self.rest_sums = np.empty((n, 3))  # the normal sums (area-weighted, not normalised)
        for c in range(3):
            self.rest_sums[:, c] = np.bincount(f.ravel(), weights=np.repeat(fn[:, c], 3), minlength=n)
        self.rest_normals = _unit(self.rest_sums.copy())
        self._normals = None

    def _all_blocks(self):
        return list(self.muscles.values()) + list(self.wrinkles.values()) + list(self.joints.values())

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
                touched.append((blocks, float(weight), ("n_s", w.name)))  # not the stored field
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

    def normal_rows(self, activations: Mapping[str, float], *, n_s=None) -> dict:
        """How many rows of each kind (``normals``: rest, morph, rigid, band, exact) a frame's
        normals have."""
        return self._frame_normals().plan_counts(activations, n_s=n_s)

    def _frame_normals(self):
        if self._normals is None:
            from .normals import FrameNormals  # compiled code: numba is imported on first need

            self._normals = FrameNormals(self)
        return self._normals

    def normals(self, x: np.ndarray, touched, *, out=None) -> np.ndarray:
        """(V, 3) unit vertex normals of ``x`` (bind pose, before the head's turn), float32
        unless ``out`` is float64; see ``normals.FrameNormals``."""
        return self._frame_normals().frame(x, touched, out)


def _time_weight(t: float, n: float, order: int) -> float:
    """``R(t; n)`` of eq. 6 for a scalar t (the formula of ``blend``, without its array
    machinery: this runs per region per frame)."""
    a = 1.0 + n
    if a == 0.0:
        return 1.0 if t == 1.0 else 0.0
    p = a * t**order
    return p / (p + (1.0 - t) ** order)


def _unit(acc: np.ndarray) -> np.ndarray:
    """Rows of ``acc`` normalised in place; zero rows become (0, 0, 1) (never NaN)."""
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    zero = length == 0
    np.maximum(length, 1e-300, out=length)
    acc /= length[:, None]
    if zero.any():
        acc[zero] = (0.0, 0.0, 1.0)
    return acc
