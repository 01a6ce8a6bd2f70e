"""Streaming evaluation of a rig: the reference evaluator's math over contiguous vertex ranges.

``RigRuntime.evaluate`` (fields.py) is the reference: sparse fancy-indexed updates. Here the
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

Threads: one evaluator may be used from several threads at once. Positions take their scratch
rows from a per-thread buffer, so they run in parallel (numpy and BLAS release the GIL); the
normals' pass keeps its plans and tiles in the evaluator, so it is serialised by a lock (one
frame's normals at a time per rig: build one rig per thread where normals dominate).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np

from .blocks import Blocks, rotate
from .fields import RigRuntime, _pick, head_rotation_matrix

__all__ = ["StreamEvaluator"]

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
        self._longest = longest
        self._local = threading.local()  # per-thread scratch (``_buffers``)
        self._normals_lock = threading.Lock()
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        self.rest_sums = np.empty((n, 3))  # the normal sums (area-weighted, not normalised)
        for c in range(3):
            self.rest_sums[:, c] = np.bincount(f.ravel(), weights=np.repeat(fn[:, c], 3), minlength=n)
        self.rest_normals = _unit(self.rest_sums.copy())
        self._normals = None

    def _buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """This thread's scratch: ((longest, 3) rows, (5, longest) columns)."""
        local = self._local
        if not hasattr(local, "scratch"):
            local.scratch = np.empty((self._longest, 3))
            local.columns = np.empty((5, self._longest))
        return local.scratch, local.columns

    def _all_blocks(self):
        return list(self.muscles.values()) + list(self.wrinkles.values()) + list(self.joints.values())

    # -- positions ------------------------------------------------------------------------
    def positions(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None, apply_head=True):
        """(V, 3) vertices (the reference's result) and the list of touched ranges."""
        rt = self.runtime
        scratch, columns = self._buffers()
        if out is None:
            out = np.empty_like(rt.rest_vertices)
        np.copyto(out, rt.rest_vertices)
        touched = []
        for name, blocks in self.muscles.items():
            a = activations.get(name, 0.0)
            if a:
                blocks.axpy(float(a), out, scratch)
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
                blocks.axpy(float(weight), out, scratch)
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
                    r = columns[i, :n]
                    np.subtract(x[:, c], p[c], out=r)
                    rel[c] = r
                w = blocks.data[off:off + n]
                move = columns[3, :n]
                tmp = columns[4, :n]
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
            with self._normals_lock:
                if self._normals is None:
                    from .normals import FrameNormals  # compiled code: numba is imported on first need

                    self._normals = FrameNormals(self)
        return self._normals

    def normals(self, x: np.ndarray, touched, *, out=None) -> np.ndarray:
        """(V, 3) unit vertex normals of ``x`` (bind pose, before the head's turn), float32
        unless ``out`` is float64; see ``normals.FrameNormals``."""
        normals = self._frame_normals()
        with self._normals_lock:
            return normals.frame(x, touched, out)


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
