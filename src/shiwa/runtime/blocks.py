"""Streaming layout: contiguous blocks of a field's rows, the vertex order that makes them few,
and the checks shared by the evaluator (``stream``) and the compiled normals (``normals``).

- ``streaming_order``: vertices sorted by the reflected-Gray-code rank of their membership
  bits (the largest supports on the highest bits; vertices no field touches go last), so
  every field's support is one or a few contiguous ranges;
- ``Blocks``: a field stored as ``(lo, hi, data[hi - lo, 3])`` blocks, zero-padded across
  small gaps, so applying it is a BLAS axpy on a slice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy

from ..errors import MeshError

__all__ = ["streaming_order", "Blocks", "rotate", "NORMAL_DTYPES", "check_normals_out"]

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
