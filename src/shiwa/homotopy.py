"""Time-varying homotopy over a stack of contours (paper eq. 4-6, METHOD.md's axis reading).

A stack of ``K >= 2`` contours ``C_0 .. C_{K-1}`` ordered up the y axis. A surface point is
named by ``u`` (along the contours), ``s`` in ``[0, K - 1]`` (up the stack: ``s = i`` on contour
``i``; between contours ``i`` and ``i + 1`` the fractional part is the paper's ``v``) and the
time ``t`` in ``[0, 1]``. For the segment ``C_i -> C_{i+1}`` (``lo``, ``hi``):

- eq. 4, rest:    ``x(u, v, 0) = (1 - v) lo(u, 0) + v hi(u, 0)``
- eq. 5, target:  across the axis ``(1 - R(v)) lo(u, 1) + R(v) hi(u, 1)``;
                  along the axis ``y = (1 - v) y_lo(1) + v y_hi(1)`` (the axis reading)
- eq. 6, time t:  ``x(u, v, t) = (1 - R(t)) x(u, v, 0) + R(t) x(u, v, 1)``

``R(v)`` is the segment's shape blending (``order``, ``n_s``; eq. 7 for order 1, eq. 8 for
order 2), ``R(t)`` the time blending (``order_t``, ``n_t``; eq. 8 by default).

For fixed shape parameters eq. 6 is ``x(t) = x0 + R(t) (x1 - x0)``: :class:`HomotopyGrid`
precomputes ``x0`` and ``D = x1 - x0`` on a grid once, and a frame is one fused multiply-add
into a preallocated output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .blend import blend, blend_derivative, blend_scalar, check_blend_params
from .contour import Contour, check_u
from .errors import ContourError, ShiwaError

__all__ = ["Homotopy", "HomotopyGrid", "GridMesh", "grid_quads"]

# Elements per block of the per-frame kernel: three float64 blocks of this size stay in L2.
_BLOCK = 1 << 14


def _per_segment(value, count: int, name: str) -> tuple:
    if np.ndim(value) == 0:
        return (value,) * count
    seq = tuple(np.asarray(value).tolist()) if isinstance(value, np.ndarray) else tuple(value)
    if len(seq) != count:
        raise ContourError(f"expected {name} as one value or {count} values (one per segment), got {len(seq)}")
    return seq


def _check_time(t) -> np.ndarray:
    try:
        arr = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise ContourError(f"expected real times t in [0, 1], got {t!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ContourError("expected finite times t in [0, 1], got non-finite values")
    if arr.size and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ContourError(f"expected t in [0, 1], got values in [{arr.min()}, {arr.max()}]")
    return arr


class Homotopy:
    """A time-varying homotopy over ``K >= 2`` contours (eq. 4-6).

    contours : sequence of :class:`shiwa.contour.Contour`, bottom to top; heights strictly
        increasing at rest and at the target, one shared parameter domain
    order, n_s : the shape blending of eq. 5, one value or one per segment (``K - 1``)
    order_t, n_t : the time blending of eq. 6 (default eq. 8 with ``n_t = 0``)
    """

    __slots__ = ("contours", "order", "n_s", "order_t", "n_t", "closed", "domain")

    def __init__(self, contours: Sequence[Contour], *, order=2, n_s=0.0, order_t: int = 2, n_t: float = 0.0):
        contours = tuple(contours)
        if len(contours) < 2:
            raise ContourError(f"expected a stack of at least 2 contours, got {len(contours)}")
        for i, c in enumerate(contours):
            if not isinstance(c, Contour):
                raise ContourError(f"expected contour {i} to be a shiwa Contour, got {type(c).__name__}")
        for i in range(len(contours) - 1):
            a, b = contours[i], contours[i + 1]
            if a.domain != b.domain:
                raise ContourError(
                    f"expected one parameter domain for all contours, got {a.domain} for contour {i} "
                    f"and {b.domain} for contour {i + 1}"
                )
            for state, label in ((0, "t = 0 (rest)"), (1, "t = 1 (target)")):
                if not b.heights[state] > a.heights[state]:
                    raise ContourError(
                        f"expected heights strictly increasing up the stack, got contour {i + 1} "
                        f"(y = {b.heights[state]}) not above contour {i} (y = {a.heights[state]}) at {label}"
                    )
        k = len(contours) - 1
        orders = _per_segment(order, k, "order")
        ns = _per_segment(n_s, k, "n_s")
        params = [check_blend_params(n, o) for n, o in zip(ns, orders)]
        n_t, order_t = check_blend_params(n_t, order_t)
        object.__setattr__(self, "contours", contours)
        object.__setattr__(self, "order", tuple(p[1] for p in params))
        object.__setattr__(self, "n_s", tuple(p[0] for p in params))
        object.__setattr__(self, "order_t", order_t)
        object.__setattr__(self, "n_t", n_t)
        object.__setattr__(self, "closed", all(c.closed for c in contours))
        object.__setattr__(self, "domain", contours[0].domain)

    def __setattr__(self, name, value):
        raise AttributeError("Homotopy is immutable; use .replace(...)")

    def __repr__(self) -> str:
        return (
            f"Homotopy(K={len(self.contours)}, order={self.order}, n_s={self.n_s}, "
            f"order_t={self.order_t}, n_t={self.n_t})"
        )

    @property
    def segments(self) -> int:
        """Number of segments, ``K - 1``."""
        return len(self.contours) - 1

    def replace(self, *, contours=None, order=None, n_s=None, order_t=None, n_t=None) -> Homotopy:
        """A copy with some parameters changed."""
        return Homotopy(
            self.contours if contours is None else contours,
            order=self.order if order is None else order,
            n_s=self.n_s if n_s is None else n_s,
            order_t=self.order_t if order_t is None else order_t,
            n_t=self.n_t if n_t is None else n_t,
        )

    # -- validation and stack bookkeeping -------------------------------------------------
    def _check_s(self, s) -> np.ndarray:
        try:
            arr = np.asarray(s, dtype=np.float64)
        except (TypeError, ValueError):
            raise ContourError(f"expected real stack coordinates s, got {s!r}") from None
        top = float(self.segments)
        if not np.all(np.isfinite(arr)):
            raise ContourError(f"expected finite s in [0, {top:g}], got non-finite values")
        if arr.size and (arr.min() < 0.0 or arr.max() > top):
            raise ContourError(f"expected s in [0, {top:g}] (K = {top + 1:g} contours), got values in [{arr.min()}, {arr.max()}]")
        return arr

    def split(self, s) -> tuple[np.ndarray, np.ndarray]:
        """``(segment index i, v)`` for stack coordinates ``s`` (``s = K - 1`` is ``i = K - 2, v = 1``)."""
        s = self._check_s(s)
        i = np.minimum(np.floor(s).astype(np.int64), self.segments - 1)
        return i, s - i

    def time_weight(self, t) -> np.ndarray | float:
        """``R(t; n_t)`` of eq. 6 with the time order."""
        return blend(_check_time(t), self.n_t, order=self.order_t)

    def _samples(self, u: np.ndarray, i: np.ndarray):
        """Contour points of both ends of each node's segment, both states: four (N, 3)."""
        lo0, hi0, lo1, hi1 = (np.empty(u.shape + (3,)) for _ in range(4))
        for seg in np.unique(i):
            m = i == seg
            a, b = self.contours[seg], self.contours[seg + 1]
            um = u[m]
            lo0[m], hi0[m] = a.rest(um), b.rest(um)
            lo1[m], hi1[m] = a.target(um), b.target(um)
        return lo0, hi0, lo1, hi1

    def _shape_weight(self, i: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``R(v)`` with each node's segment blending (eq. 5)."""
        r = np.empty(v.shape)
        for seg in np.unique(i):
            m = i == seg
            r[m] = blend(v[m], self.n_s[seg], order=self.order[seg], check=False)
        return r

    def _nodes(self, u, s):
        u = check_u(u, self.domain, closed=self.closed)
        i, v = self.split(s)
        u, i, v = np.broadcast_arrays(u, i, v)
        return u, i, v

    @staticmethod
    def _rest(lo0, hi0, v):
        # eq. 4, every component (the axis component is linear in v as well)
        return (1.0 - v)[..., None] * lo0 + v[..., None] * hi0

    @staticmethod
    def _target(lo1, hi1, v, r):
        # eq. 5 across the axis; the axis coordinate stays linear in v (METHOD.md)
        x1 = (1.0 - r)[..., None] * lo1 + r[..., None] * hi1
        x1[..., 1] = (1.0 - v) * lo1[..., 1] + v * hi1[..., 1]
        return x1

    # -- evaluation at arrays ---------------------------------------------------------------
    def rest_points(self, u, s) -> np.ndarray:
        """``(..., 3)`` eq. 4 (t = 0) at broadcast ``u``, ``s``."""
        u, i, v = self._nodes(u, s)
        lo0, hi0, _, _ = self._samples(u, i)
        return self._rest(lo0, hi0, v)

    def target_points(self, u, s) -> np.ndarray:
        """``(..., 3)`` eq. 5 (t = 1) at broadcast ``u``, ``s``."""
        u, i, v = self._nodes(u, s)
        _, _, lo1, hi1 = self._samples(u, i)
        return self._target(lo1, hi1, v, self._shape_weight(i, v))

    def displacement(self, u, s) -> np.ndarray:
        """``(..., 3)`` ``D = x(u, s, 1) - x(u, s, 0)``: eq. 6 is ``x0 + R(t) D`` (metres)."""
        return self.target_points(u, s) - self.rest_points(u, s)

    def evaluate(self, u, s, t) -> np.ndarray:
        """``(..., 3)`` float64 points ``x(u, s, t)`` (eq. 6) at broadcast arrays ``u, s, t``.

        ``t = 0`` gives eq. 4 and ``t = 1`` eq. 5 exactly (eq. 6 in its ``(1 - w) x0 + w x1`` form).
        """
        t = _check_time(t)
        u, i, v = self._nodes(u, s)
        u, i, v, t = np.broadcast_arrays(u, i, v, t)
        lo0, hi0, lo1, hi1 = self._samples(u, i)
        x0 = self._rest(lo0, hi0, v)
        x1 = self._target(lo1, hi1, v, self._shape_weight(i, v))
        w = np.asarray(blend(t, self.n_t, order=self.order_t, check=False))[..., None]
        return (1.0 - w) * x0 + w * x1

    def tangent_s(self, u, s, t, *, side: int = 1) -> np.ndarray:
        """``(..., 3)`` the exact derivative ``dx/dv`` along the stack (metres per unit ``s``).

        On a contour (integer ``s``) the surface has two one-sided tangents: ``side=+1`` takes
        the segment above, ``side=-1`` the one below (at the ends of the stack, the one there).
        """
        if side not in (1, -1):
            raise ContourError(f"expected side +1 (segment above) or -1 (below), got {side!r}")
        t = _check_time(t)
        u = check_u(u, self.domain, closed=self.closed)
        s = self._check_s(s)
        u, s, t = np.broadcast_arrays(u, s, t)
        if side == 1:
            i = np.minimum(np.floor(s).astype(np.int64), self.segments - 1)
        else:
            i = np.maximum(np.ceil(s).astype(np.int64) - 1, 0)
        v = s - i
        lo0, hi0, lo1, hi1 = self._samples(u, i)
        dr = np.empty(v.shape)
        for seg in np.unique(i):
            m = i == seg
            dr[m] = blend_derivative(v[m], self.n_s[seg], order=self.order[seg])
        w = np.asarray(blend(t, self.n_t, order=self.order_t, check=False))[..., None]
        d0 = hi0 - lo0
        d1 = hi1 - lo1
        inf = np.isinf(dr)
        d1xz = np.where(inf, 0.0, dr)[..., None] * d1
        d1xz[..., 1] = d1[..., 1]
        tangent = (1.0 - w) * d0 + w * d1xz
        # R'(v) = inf (n = -1, order 1, at v = 1): where the target weighs in, the tangent's
        # across-axis components are infinite in the direction of hi - lo
        hit = inf & (w[..., 0] > 0.0)
        if hit.any():
            for c in (0, 2):
                dc = d1[..., c]
                tangent[..., c] = np.where(hit & (dc != 0.0), np.copysign(np.inf, dc), tangent[..., c])
        return tangent

    def crease_angle(self, u, i: int, t=1.0) -> np.ndarray:
        """The angle (radians) between the surface's two one-sided tangents along the stack at
        interior contour ``i`` (``1 <= i <= K - 2``): 0 where the segments join smoothly (eq. 9
        holds, e.g. eq. 8), positive at a crease (eq. 7 with differing neighbouring radii)."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= i <= self.segments - 1:
            raise ContourError(f"expected an interior contour index 1..{self.segments - 1}, got {i!r}")
        below = self.tangent_s(u, float(i), t, side=-1)
        above = self.tangent_s(u, float(i), t, side=1)

        def unit(x):
            big = np.isinf(x)
            if big.any():  # an infinite component dominates the direction
                x = np.where(big.any(axis=-1, keepdims=True), np.where(big, np.sign(x), 0.0), x)
            return x / np.linalg.norm(x, axis=-1, keepdims=True)

        cos = np.clip(np.sum(unit(below) * unit(above), axis=-1), -1.0, 1.0)
        return np.arccos(cos)

    # -- grids --------------------------------------------------------------------------------
    def sample_grid(self, count_u: int = 48, per_segment: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Evenly spaced ``u`` (end point left out on closed stacks) and ``s`` with every contour
        on the grid (``per_segment`` intervals per segment)."""
        for name, value, low in (("count_u", count_u, 2), ("per_segment", per_segment, 1)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ContourError(f"expected an integer {name} >= {low}, got {value!r}")
        lo, hi = self.domain
        u = np.linspace(lo, hi, int(count_u), endpoint=not self.closed)
        s = np.linspace(0.0, float(self.segments), self.segments * int(per_segment) + 1)
        return u, s

    def grid(self, u, s, *, wrap: bool | None = None, dtype=np.float64) -> HomotopyGrid:
        """Precompute a :class:`HomotopyGrid` on ``u (nu,) x s (ns,)`` for per-frame evaluation."""
        return HomotopyGrid(self, u, s, wrap=wrap, dtype=dtype)

    def mesh(self, u, s, t: float, *, wrap: bool | None = None) -> GridMesh:
        """The surface at time ``t`` on the grid ``u x s`` as a quad mesh."""
        g = self.grid(u, s, wrap=wrap)
        return GridMesh(g.evaluate_grid(t), g.quads, g.shape)


def grid_quads(ns: int, nu: int, *, wrap: bool) -> np.ndarray:
    """``(Q, 4)`` int64 quads of an ``ns x nu`` node grid (row ``j`` up the stack, column ``k``
    along the contours, node ``j * nu + k``), counter-clockwise seen from outside a stack of
    circles; ``wrap`` joins column ``nu - 1`` back to column 0."""
    cols = nu if wrap else nu - 1
    j, k = np.meshgrid(np.arange(ns - 1), np.arange(cols), indexing="ij")
    a = j * nu + k
    b = j * nu + (k + 1) % nu
    return np.stack([a, a + nu, b + nu, b], axis=-1).reshape(-1, 4).astype(np.int64)


@dataclass(frozen=True, eq=False)
class GridMesh:
    """A homotopy surface on a grid. ``vertices (ns * nu, 3)`` m, ``quads (Q, 4)`` int64,
    ``shape = (ns, nu)``."""

    vertices: np.ndarray
    quads: np.ndarray
    shape: tuple[int, int]

    @property
    def triangles(self) -> np.ndarray:
        """``(2Q, 3)`` int64, each quad split along its diagonal, same orientation."""
        q = self.quads
        return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).reshape(-1, 3)

    def to_mesh(self):
        """A :class:`shiwa.mesh.Mesh` (triangles)."""
        from .mesh import Mesh

        return Mesh(self.vertices, self.triangles)


class HomotopyGrid:
    """A homotopy precomputed on a grid ``u (nu,) x s (ns,)`` for per-frame evaluation.

    Nodes are ordered ``j * nu + k`` (row ``j`` = ``s[j]``, column ``k`` = ``u[k]``).

    - :meth:`evaluate_grid` ``(t, out=)`` is the real-time kernel: ``x0 + R(t) D`` (eq. 6) with
      ``x0`` (eq. 4) and ``D = x1 - x0`` (eq. 5) precomputed; nothing is allocated per frame.
    - :meth:`set_shape` recomputes ``D`` in place for new shape parameters (``n_s``, ``order``),
      the general path when eq. 5 changes between frames.
    - :meth:`set_contours` resamples time-varying contours (the stack itself changing) into the
      same buffers.
    """

    def __init__(self, homotopy: Homotopy, u, s, *, wrap: bool | None = None, dtype=np.float64):
        if not isinstance(homotopy, Homotopy):
            raise ContourError(f"expected a Homotopy, got {type(homotopy).__name__}")
        u = check_u(u, homotopy.domain, closed=homotopy.closed)
        s = homotopy._check_s(s)
        if u.ndim != 1 or s.ndim != 1 or u.size < 2 or s.size < 2:
            raise ContourError(f"expected 1-D u and s with at least 2 values each, got shapes {u.shape} and {s.shape}")
        dtype = np.dtype(dtype)
        if dtype not in (np.float32, np.float64):
            raise ShiwaError(f"expected dtype float32 or float64, got {dtype}")
        if wrap is None:
            lo, hi = homotopy.domain
            step = float(np.min(np.abs(np.diff(u)))) if u.size > 1 else 0.0
            wrap = homotopy.closed and abs(float(u[-1] - u[0]) - (hi - lo)) > 0.5 * step
        if wrap and not homotopy.closed:
            raise ContourError("expected closed contours for wrap=True, got an open contour in the stack")
        self.homotopy = homotopy
        self.u, self.s = u, s
        self.shape = (s.size, u.size)
        self.wrap = bool(wrap)
        self.dtype = dtype
        self.size = s.size * u.size
        self.quads = grid_quads(s.size, u.size, wrap=self.wrap)
        self._i, self._v = homotopy.split(s)
        n = self.size
        self.x0 = np.empty((n, 3), dtype)
        self.D = np.empty((n, 3), dtype)
        self._lo1 = np.empty((n, 3))
        self._d1 = np.empty((n, 3))
        self._base = np.empty((n, 3))
        self._gain = np.empty((s.size, 1, 3))
        self._rv = np.empty(s.size)
        self._x0_blocks = self._blocks(self.x0)
        self._d_blocks = self._blocks(self.D)
        self._out = None
        self._out_blocks = ()
        self.set_contours(homotopy)

    @staticmethod
    def _blocks(a: np.ndarray) -> tuple[np.ndarray, ...]:
        flat = a.reshape(-1)
        return tuple(flat[k : k + _BLOCK] for k in range(0, flat.size, _BLOCK))

    def set_contours(self, homotopy: Homotopy) -> None:
        """Resample a homotopy with the same number of contours (and domain) on this grid:
        the general path when the contours themselves change from frame to frame."""
        if not isinstance(homotopy, Homotopy) or len(homotopy.contours) != len(self.homotopy.contours):
            raise ContourError(f"expected a Homotopy of {len(self.homotopy.contours)} contours, got {homotopy!r}")
        ns, nu = self.shape
        uu = np.broadcast_to(self.u, (ns, nu))
        ii = np.broadcast_to(self._i[:, None], (ns, nu))
        vv = np.broadcast_to(self._v[:, None], (ns, nu))
        lo0, hi0, lo1, hi1 = homotopy._samples(check_u(uu, homotopy.domain, closed=homotopy.closed), ii)
        x0 = Homotopy._rest(lo0, hi0, vv).reshape(-1, 3)
        self.x0[...] = x0
        self._lo1[...] = lo1.reshape(-1, 3)
        np.subtract(hi1.reshape(-1, 3), self._lo1, out=self._d1)
        np.subtract(self._lo1, x0, out=self._base)
        self.homotopy = homotopy
        self.set_shape()

    def set_shape(self, *, n_s=None, order=None) -> None:
        """Recompute ``D = x1 - x0`` in place for new eq. 5 parameters (one value or one per
        segment); ``None`` keeps the homotopy's."""
        h = self.homotopy
        if n_s is not None or order is not None:
            h = h.replace(n_s=n_s, order=order)
            self.homotopy = h
        for seg in np.unique(self._i):
            m = self._i == seg
            self._rv[m] = blend(self._v[m], h.n_s[seg], order=h.order[seg], check=False)
        # x1 = lo1 + G * (hi1 - lo1) with G = (R(v), v, R(v)) per row (eq. 5, axis reading)
        self._gain[:, 0, 0] = self._rv
        self._gain[:, 0, 1] = self._v
        self._gain[:, 0, 2] = self._rv
        ns, nu = self.shape
        d3 = self.D.reshape(ns, nu, 3)
        np.multiply(self._d1.reshape(ns, nu, 3), self._gain, out=d3)
        self.D += self._base.astype(self.dtype, copy=False)

    def output(self) -> np.ndarray:
        """A new ``(N, 3)`` output buffer of the grid's dtype, to pass as ``out=``."""
        return np.empty((self.size, 3), self.dtype)

    def _check_out(self, out) -> tuple[np.ndarray, ...]:
        if out is self._out:
            return self._out_blocks
        if not isinstance(out, np.ndarray) or out.shape != (self.size, 3) or out.dtype != self.dtype:
            got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
            raise ShiwaError(f"expected out as a ({self.size}, 3) {self.dtype} array, got {got}")
        if not out.flags.c_contiguous:
            raise ShiwaError("expected a C-contiguous out array, got a strided one")
        self._out = out
        self._out_blocks = self._blocks(out)
        return self._out_blocks

    def evaluate_grid(self, t: float, *, out: np.ndarray | None = None, n_t: float | None = None) -> np.ndarray:
        """``(N, 3)`` the surface at time ``t`` (eq. 6: ``x0 + R(t; n_t) D``) into ``out``.

        Per frame (with ``out`` given) this allocates no arrays: a scalar time weight, then a
        multiply-add in cache-sized blocks over views prepared for ``out``.
        """
        if isinstance(t, np.ndarray) and t.ndim == 0:
            t = t[()]
        if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise ContourError(f"expected a real time t in [0, 1], got {t!r}")
        t = float(t)
        if not 0.0 <= t <= 1.0:
            raise ContourError(f"expected t in [0, 1], got {t}")
        h = self.homotopy
        if n_t is None:
            n_t = h.n_t
        else:
            n_t, _ = check_blend_params(n_t, h.order_t)
        w = blend_scalar(t, n_t, h.order_t)
        if out is None:
            out = self.output()
        blocks = self._check_out(out)
        mul, add = np.multiply, np.add
        for d, x0, o in zip(self._d_blocks, self._x0_blocks, blocks):
            mul(d, w, out=o)
            add(o, x0, out=o)
        return out

    def mesh(self, t: float) -> GridMesh:
        """The surface at time ``t`` as a :class:`GridMesh` (new vertex array)."""
        return GridMesh(self.evaluate_grid(t).astype(np.float64), self.quads, self.shape)
