"""Contour curves of the time-varying homotopy (paper eq. 1-3, eq. 10).

Every contour lies in a plane perpendicular to the model's axis (the y axis, +Y up) and has
two states: the rest state (t = 0) and the target state (t = 1). A state is a height ``y``
(metres) and a planar curve ``(x(u), z(u))`` over the contour's parameter ``u`` in its
``domain``. The contour at an intermediate weight ``w`` (``w = R(t; n_t)`` of eq. 6) is the
point-wise mix ``(1 - w) C(u, 0) + w C(u, 1)``; for a circle that is again a circle, with the
mixed radius and height.

Kinds of contour:

- :class:`Circle` - the paper's ``C(θ) = (r cos θ, y, r sin θ)`` about a centre; ``u = θ`` in
  ``[0, 2π]``, closed.
- :class:`Arc` - a circular arc ``θ`` in ``[start, stop]``, open (a frontal sector).
- :class:`Polyline` - straight segments through points, closed or open, parameterised by
  chord length.
- :class:`Spline` - a cubic spline through points: periodic when closed, natural when open,
  parameterised by chord length.

All contours of one homotopy must share the same ``domain`` so that one ``u`` names matching
nodes on every contour; point curves take ``domain=`` for that (e.g. ``(0, 2π)`` to stack a
spline with circles).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
import numpy as np

from .errors import ContourError

__all__ = ["Contour", "Circle", "Arc", "Polyline", "Spline", "check_u"]

TWO_PI = 2.0 * np.pi


def _pair(value, name: str, *, minimum: float | None = None) -> tuple[float, float]:
    """A (rest, target) pair of finite reals from a scalar or a length-2 sequence."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ContourError(f"expected {name} as a real number or a (rest, target) pair, got {value!r}")
    arr = arr.astype(np.float64)
    if arr.ndim == 0:
        arr = np.array([arr, arr])
    if arr.shape != (2,):
        raise ContourError(f"expected {name} as a real number or a (rest, target) pair, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContourError(f"expected finite {name}, got {arr.tolist()}")
    if minimum is not None and np.any(arr < minimum):
        raise ContourError(f"expected {name} >= {minimum}, got {arr.tolist()}")
    return float(arr[0]), float(arr[1])


def _center_pair(value) -> np.ndarray:
    """``(2, 2)`` array: the (x, z) centre at rest and at the target."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ContourError(f"expected a centre (x, z) or a (rest, target) pair of them, got {value!r}")
    arr = arr.astype(np.float64)
    if arr.shape == (2,):
        arr = np.stack([arr, arr])
    if arr.shape != (2, 2):
        raise ContourError(f"expected a centre of shape (2,) or (2, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContourError(f"expected a finite centre, got {arr.tolist()}")
    return arr


def check_u(u, domain: tuple[float, float], *, closed: bool) -> np.ndarray:
    """Validate contour parameters: finite, and inside ``domain`` unless the contour is closed
    (closed contours are periodic in ``u``). Returns a float64 array."""
    try:
        arr = np.asarray(u, dtype=np.float64)
    except (TypeError, ValueError):
        raise ContourError(f"expected real contour parameters u, got {u!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ContourError("expected finite contour parameters u, got non-finite values")
    if not closed and arr.size:
        lo, hi = domain
        span = hi - lo
        eps = 1e-12 * max(1.0, abs(span))
        if arr.min() < lo - eps or arr.max() > hi + eps:
            raise ContourError(
                f"expected u in the open contour's domain [{lo}, {hi}], got values in [{arr.min()}, {arr.max()}]"
            )
    return arr


class Contour(ABC):
    """A contour with a rest (t = 0) and a target (t = 1) state, in planes ``y = const``.

    Subclasses provide ``closed``, ``domain``, ``heights`` and ``planar(u, state)``.
    """

    closed: bool
    domain: tuple[float, float]
    heights: tuple[float, float]

    @abstractmethod
    def _planar(self, u: np.ndarray, state: int) -> np.ndarray:
        """``(..., 2)`` (x, z) at validated parameters ``u`` for state 0 (rest) or 1 (target)."""

    def planar(self, u, state: int) -> np.ndarray:
        """``(..., 2)`` float64 (x, z) in metres of the rest (``state=0``) or target (1) curve."""
        if state not in (0, 1):
            raise ContourError(f"expected state 0 (rest) or 1 (target), got {state!r}")
        return self._planar(check_u(u, self.domain, closed=self.closed), state)

    def height(self, state: int) -> float:
        """The plane's height ``y`` (metres) at rest (0) or at the target (1)."""
        if state not in (0, 1):
            raise ContourError(f"expected state 0 (rest) or 1 (target), got {state!r}")
        return self.heights[state]

    def point(self, u, state: int) -> np.ndarray:
        """``(..., 3)`` float64 points ``C(u, state)``."""
        xz = self.planar(u, state)
        out = np.empty(xz.shape[:-1] + (3,))
        out[..., 0] = xz[..., 0]
        out[..., 1] = self.heights[state]
        out[..., 2] = xz[..., 1]
        return out

    def rest(self, u) -> np.ndarray:
        """``(..., 3)`` points of the rest state ``C(u, 0)``."""
        return self.point(u, 0)

    def target(self, u) -> np.ndarray:
        """``(..., 3)`` points of the target state ``C(u, 1)``."""
        return self.point(u, 1)

    def evaluate(self, u, w: float = 0.0) -> np.ndarray:
        """``(..., 3)`` points of the contour at time weight ``w`` in [0, 1] (eq. 6's ``R(t)``):
        ``(1 - w) C(u, 0) + w C(u, 1)``."""
        w = float(w)
        if not (0.0 <= w <= 1.0):
            raise ContourError(f"expected a time weight w in [0, 1], got {w}")
        return (1.0 - w) * self.rest(u) + w * self.target(u)

    def sample(self, count: int) -> np.ndarray:
        """``(count,)`` evenly spaced parameters over the domain (the end point left out when
        the contour is closed, since it repeats the start)."""
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 2:
            raise ContourError(f"expected an integer count >= 2, got {count!r}")
        lo, hi = self.domain
        return np.linspace(lo, hi, int(count), endpoint=not self.closed)


class _Immutable:
    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable")


class Circle(_Immutable, Contour):
    """A circle ``(cx + r cos θ, y, cz + r sin θ)``, ``θ`` in ``[0, 2π]`` (eq. 10).

    radius : float m >= 0, or a (rest, target) pair
    height : float m, or a (rest, target) pair
    center : (x, z) m, or a (rest, target) pair of them; default the y axis
    """

    def __init__(self, radius, height, *, center=(0.0, 0.0)):
        object.__setattr__(self, "radius", _pair(radius, "radius", minimum=0.0))
        object.__setattr__(self, "heights", _pair(height, "height"))
        object.__setattr__(self, "center", _center_pair(center))
        object.__setattr__(self, "closed", True)
        object.__setattr__(self, "domain", (0.0, TWO_PI))

    def _planar(self, u, state):
        r = self.radius[state]
        cx, cz = self.center[state]
        out = np.empty(u.shape + (2,))
        np.cos(u, out=out[..., 0])
        np.sin(u, out=out[..., 1])
        out *= r
        out[..., 0] += cx
        out[..., 1] += cz
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(radius={self.radius}, heights={self.heights}, domain={self.domain})"


class Arc(Circle):
    """A circular arc, ``θ`` in ``[start, stop]`` (radians, ``0 < stop - start <= 2π``); open.

    The frontal sector of a cylinder about the y axis faces +Z around ``θ = π/2``.
    """

    def __init__(self, radius, height, *, start: float, stop: float, center=(0.0, 0.0)):
        super().__init__(radius, height, center=center)
        try:
            start, stop = float(start), float(stop)
        except (TypeError, ValueError):
            raise ContourError(f"expected real angles start, stop, got {start!r}, {stop!r}") from None
        if not (np.isfinite(start) and np.isfinite(stop) and 0.0 < stop - start <= TWO_PI + 1e-12):
            raise ContourError(f"expected finite angles with 0 < stop - start <= 2π, got start={start}, stop={stop}")
        object.__setattr__(self, "closed", False)
        object.__setattr__(self, "domain", (start, stop))


class _PointState:
    """One state of a point curve: chord-length parameter ``s`` in [0, 1] -> (x, z)."""

    def __init__(self, points: np.ndarray, *, closed: bool, smooth: bool):
        pts = np.vstack([points, points[:1]]) if closed else points
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(seg <= 0.0):
            i = int(np.flatnonzero(seg <= 0.0)[0])
            raise ContourError(f"expected distinct consecutive points, got points {i} and {(i + 1) % len(points)} equal")
        knots = np.concatenate([[0.0], np.cumsum(seg)])
        knots /= knots[-1]
        self.knots = knots
        self.points = pts
        self.closed = closed
        self.spline = None
        if smooth:
            from scipy.interpolate import CubicSpline

            self.spline = CubicSpline(knots, pts, axis=0, bc_type="periodic" if closed else "natural")

    def __call__(self, s: np.ndarray) -> np.ndarray:
        if self.closed:
            s = np.mod(s, 1.0)
        else:
            s = np.clip(s, 0.0, 1.0)
        if self.spline is not None:
            return self.spline(s)
        flat = s.ravel()
        out = np.empty(flat.shape + (2,))
        out[:, 0] = np.interp(flat, self.knots, self.points[:, 0])
        out[:, 1] = np.interp(flat, self.knots, self.points[:, 1])
        return out.reshape(s.shape + (2,))


def _planar_points(points, height, name: str) -> tuple[np.ndarray, float | None]:
    arr = np.asarray(points)
    if arr.dtype.kind not in "biuf":
        raise ContourError(f"expected {name} as an (m, 2) (x, z) or (m, 3) array of reals, got {points!r}")
    arr = arr.astype(np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ContourError(f"expected {name} as an (m, 2) (x, z) or (m, 3) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContourError(f"expected finite {name}, got non-finite values")
    if arr.shape[1] == 2:
        return arr, None
    y = arr[:, 1]
    if np.ptp(y) > 1e-9 * max(1.0, float(np.abs(y).max())):
        raise ContourError(
            f"expected {name} in one plane perpendicular to the y axis, got y from {y.min()} to {y.max()}"
        )
    return arr[:, [0, 2]], float(y.mean())


class _PointCurve(_Immutable, Contour):
    _smooth = False

    def __init__(self, rest, target=None, *, height=None, closed: bool = False, domain=(0.0, 1.0)):
        closed = bool(closed)
        minimum = 3 if closed else 2
        states, ys = [], []
        for name, pts in (("rest points", rest), ("target points", rest if target is None else target)):
            xz, y = _planar_points(pts, height, name)
            if len(xz) < minimum:
                kind = "closed" if closed else "open"
                raise ContourError(f"expected at least {minimum} {name} for a {kind} curve, got {len(xz)}")
            states.append(xz)
            ys.append(y)
        if height is None:
            if ys[0] is None or ys[1] is None:
                raise ContourError("expected height= (or (m, 3) points carrying their y), got neither")
            heights = (ys[0], ys[1])
        else:
            heights = _pair(height, "height")
            for state, y in enumerate(ys):
                if y is not None and abs(y - heights[state]) > 1e-9 * max(1.0, abs(y)):
                    raise ContourError(f"expected points at height {heights[state]}, got y = {y}")
        dom = np.asarray(domain, dtype=np.float64)
        if dom.shape != (2,) or not np.all(np.isfinite(dom)) or not dom[1] > dom[0]:
            raise ContourError(f"expected domain (lo, hi) with lo < hi, got {domain!r}")
        object.__setattr__(self, "closed", closed)
        object.__setattr__(self, "domain", (float(dom[0]), float(dom[1])))
        object.__setattr__(self, "heights", heights)
        object.__setattr__(self, "points", tuple(s.copy() for s in states))
        object.__setattr__(
            self, "_states", tuple(_PointState(s, closed=closed, smooth=self._smooth) for s in states)
        )

    def _planar(self, u, state):
        lo, hi = self.domain
        return self._states[state]((u - lo) / (hi - lo))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({len(self.points[0])} points, closed={self.closed}, "
            f"heights={self.heights}, domain={self.domain})"
        )


class Polyline(_PointCurve):
    """Straight segments through points in a plane ``y = const``, closed or open.

    rest, target : (m, 2) (x, z) or (m, 3) points, metres (target defaults to rest; the two
        may have different counts: each is parameterised by its own chord length)
    height : float or (rest, target) pair; required for (m, 2) points
    closed : join the last point to the first (u is then periodic)
    domain : the parameter range (lo, hi), default (0, 1)
    """


class Spline(_PointCurve):
    """A cubic spline through points in a plane ``y = const``: periodic when closed, natural
    (zero curvature at the ends) when open. Arguments as :class:`Polyline`."""

    _smooth = True
