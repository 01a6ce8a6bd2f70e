"""The paper's cylinder model (eq. 10-12) and the forehead cylinder (figure 8).

A cylinder model is a homotopy over circles about the y axis,
``C_i(θ, t) = (r_i(t) cos θ, y_i(t), r_i(t) sin θ)`` (eq. 10), with heights ``y_1 < y_2 < ...``
equally spaced (eq. 12: ``(y_2 - y_1) / (y_3 - y_2) = 1``). With eq. 7 in eq. 5 the surface
creases at the shared contours (figure 6); with eq. 8 it joins smoothly (figure 7, eq. 9).

The forehead cylinder is a frontal sector of such a model with more contours: at the target
their radii alternate (ridges out, furrows in) and their spacing compresses, as the skin of the
forehead does when the frontalis raises the brows; eq. 8 between neighbours makes the folds.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .contour import Arc, Circle
from .errors import ContourError
from .homotopy import GridMesh, Homotopy, HomotopyGrid

__all__ = ["CylinderModel", "SpacingWarning", "cylinder_model", "forehead_cylinder"]


class SpacingWarning(UserWarning):
    """The contours of a cylinder model are not equally spaced (eq. 12 does not hold)."""


def _row(values, k: int | None, name: str, *, minimum: float | None = None) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf":
        raise ContourError(f"expected {name} as a sequence of reals, got {values!r}")
    arr = arr.astype(np.float64)
    if arr.ndim != 1 or (k is not None and arr.shape != (k,)):
        want = "(K,)" if k is None else f"({k},)"
        raise ContourError(f"expected {name} of shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContourError(f"expected finite {name}, got {arr.tolist()}")
    if minimum is not None and np.any(arr < minimum):
        raise ContourError(f"expected {name} >= {minimum}, got {arr.tolist()}")
    return arr


def check_spacing(heights: np.ndarray, *, label: str, rtol: float = 1e-6) -> None:
    """Warn (:class:`SpacingWarning`) when the gaps between heights are not all equal (eq. 12)."""
    gaps = np.diff(heights)
    if gaps.size >= 2 and np.ptp(gaps) > rtol * np.abs(gaps).max():
        warnings.warn(
            f"cylinder contours unequally spaced at {label} (eq. 12 expects equal gaps), got gaps "
            f"{np.round(gaps, 9).tolist()}",
            SpacingWarning,
            stacklevel=3,
        )


@dataclass(frozen=True, eq=False)
class CylinderModel:
    """A cylinder model: the homotopy and the radii and heights of its contours.

    homotopy : the :class:`shiwa.homotopy.Homotopy` over the circles (or arcs)
    radii, heights : (2, K) float64 metres, row 0 at rest (t = 0), row 1 at the target (t = 1)
    """

    homotopy: Homotopy
    radii: np.ndarray
    heights: np.ndarray

    @property
    def domain(self) -> tuple[float, float]:
        """The range of θ (radians): ``(0, 2π)`` for circles, the sector for arcs."""
        return self.homotopy.domain

    def evaluate(self, theta, s, t) -> np.ndarray:
        """``(..., 3)`` points at broadcast angles ``θ`` (radians), stack coordinates ``s`` in
        ``[0, K - 1]`` and times ``t`` in ``[0, 1]`` (eq. 6 over eq. 10's circles)."""
        return self.homotopy.evaluate(theta, s, t)

    def profile(self, s, t) -> np.ndarray:
        """``(..., 2)`` the profile ``(r, y)``: distance from the axis and height, metres."""
        lo, hi = self.domain
        p = self.homotopy.evaluate(0.5 * (lo + hi), s, t)
        return np.stack([np.hypot(p[..., 0], p[..., 2]), p[..., 1]], axis=-1)

    def displacement(self, theta, s) -> np.ndarray:
        """``(..., 3)`` node displacement from rest to target, ``x(θ, s, 1) - x(θ, s, 0)`` (m)."""
        return self.homotopy.displacement(theta, s)

    def grid(self, count_theta: int = 48, per_segment: int = 8, *, dtype=np.float64) -> HomotopyGrid:
        """A precomputed :class:`shiwa.homotopy.HomotopyGrid` for per-frame evaluation."""
        u, s = self.homotopy.sample_grid(count_theta, per_segment)
        return self.homotopy.grid(u, s, dtype=dtype)

    def mesh(self, t: float, *, count_theta: int = 48, per_segment: int = 8) -> GridMesh:
        """The surface at time ``t`` as a quad mesh."""
        return self.grid(count_theta, per_segment).mesh(t)


def cylinder_model(
    heights, radii_rest, radii_target, *, order=2, n_s=0.0, n_t=0.0, order_t: int = 2
) -> CylinderModel:
    """The paper's cylinder model (eq. 10-12): circles about the y axis.

    heights : (K,) metres, the same at rest and target, or (2, K) rows for rest and target;
        strictly increasing; unequal spacing warns (:class:`SpacingWarning`), eq. 12
    radii_rest, radii_target : (K,) metres >= 0, the radii at t = 0 and t = 1
    order, n_s : eq. 5's blending (order 1 = eq. 7, order 2 = eq. 8), one or one per segment
    n_t, order_t : eq. 6's time blending
    """
    h = np.asarray(heights)
    if h.dtype.kind not in "biuf":
        raise ContourError(f"expected heights as reals, got {heights!r}")
    h = h.astype(np.float64)
    if h.ndim == 1:
        h = np.stack([h, h])
    if h.ndim != 2 or h.shape[0] != 2 or h.shape[1] < 2:
        raise ContourError(f"expected heights of shape (K,) or (2, K) with K >= 2, got {np.shape(heights)}")
    k = h.shape[1]
    _row(h[0], k, "rest heights")
    _row(h[1], k, "target heights")
    r = np.stack([_row(radii_rest, k, "radii_rest", minimum=0.0), _row(radii_target, k, "radii_target", minimum=0.0)])
    contours = [Circle((r[0, i], r[1, i]), (h[0, i], h[1, i])) for i in range(k)]
    homotopy = Homotopy(contours, order=order, n_s=n_s, order_t=order_t, n_t=n_t)
    check_spacing(h[0], label="t = 0 (rest)")
    check_spacing(h[1], label="t = 1 (target)")
    return CylinderModel(homotopy, r, h)


def forehead_cylinder(
    *,
    wrinkles: int = 3,
    spacing: float = 0.012,
    depth: float = 0.0015,
    radius: float = 0.085,
    sector: float = np.radians(110.0),
    compression: float = 0.75,
    base: float = 0.0,
    n_s: float = 0.0,
    n_t: float = 0.0,
    order: int = 2,
) -> CylinderModel:
    """The forehead cylinder of figure 8: a frontal sector (centred on +Z, ``θ = π/2``) with
    ``K = 2 * wrinkles + 3`` arc contours.

    At rest the contours lie on a plain cylinder of ``radius``, ``spacing`` apart from ``base``
    up. At the target the bottom and top contours keep their radius; between them the radii
    alternate ``radius + depth`` (ridges, odd contours) and ``radius - depth`` (furrows, the
    ``wrinkles`` even interior contours), and the spacing shrinks by ``compression`` toward the
    top contour (the brows rise, the skin is pushed up and folds).

    wrinkles : int >= 2 furrows (so K >= 7); spacing, depth, radius, base : metres;
    sector : angular width, radians in (0, π]; compression : target spacing / rest spacing, in
    (0, 1]; n_s, order : eq. 5 (fold profile); n_t : eq. 6 (timing).
    """
    if isinstance(wrinkles, bool) or not isinstance(wrinkles, (int, np.integer)) or wrinkles < 2:
        raise ContourError(f"expected an integer wrinkle count >= 2 (>= 7 contours), got {wrinkles!r}")
    values = {"spacing": spacing, "depth": depth, "radius": radius, "sector": sector, "compression": compression, "base": base}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
            raise ContourError(f"expected a finite real {name}, got {value!r}")
    if spacing <= 0:
        raise ContourError(f"expected spacing > 0 m, got {spacing}")
    if not 0 <= depth < radius:
        raise ContourError(f"expected 0 <= depth < radius ({radius} m), got {depth}")
    if not 0 < sector <= np.pi:
        raise ContourError(f"expected a sector width in (0, π] radians, got {sector}")
    if not 0 < compression <= 1:
        raise ContourError(f"expected compression in (0, 1], got {compression}")
    k = 2 * int(wrinkles) + 3
    idx = np.arange(k)
    rest_h = base + idx * spacing
    top = rest_h[-1]
    target_h = top - (k - 1 - idx) * spacing * compression
    target_r = np.where(idx % 2 == 1, radius + depth, radius - depth)
    target_r[0] = target_r[-1] = radius
    start, stop = 0.5 * np.pi - 0.5 * sector, 0.5 * np.pi + 0.5 * sector
    contours = [Arc((radius, target_r[i]), (rest_h[i], target_h[i]), start=start, stop=stop) for i in range(k)]
    homotopy = Homotopy(contours, order=order, n_s=n_s, order_t=2, n_t=n_t)
    return CylinderModel(homotopy, np.stack([np.full(k, float(radius)), target_r]), np.stack([rest_h, target_h]))
