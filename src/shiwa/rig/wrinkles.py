"""Wrinkle regions fitted from landmarks: the paper's forehead cylinder and its kin.

Each region is a *chart* on the face with a stack of contours (METHOD.md, "Wrinkles on the
forehead"). A vertex of the region has chart coordinates ``(a, s)``: ``a`` across the contours
(the paper's axis coordinate; the contours sit at ``a_0 < a_1 < ... < a_{N-1}``) and ``s`` along
them (the paper's ``u``). Between contours ``i`` and ``i + 1`` the vertex sits at fraction
``v = (a - a_i) / (a_{i+1} - a_i)``.

At rest (t = 0) every contour lies on the mesh (eq. 4, offset 0). At the target (t = 1) the
contours' offsets along the surface normal alternate: ridges out, furrows in; the eq. 8 blend
between neighbours (eq. 5, shape parameter ``n_s``) turns that into smooth folds, and the
contours also slide along the chart (the axis-linear part, e.g. forehead skin pushed up and
compressed). Time enters through eq. 6 with the region's ``n_t``. The node displacement is stored
per vertex as a :class:`~shiwa.runtime.fields.WrinkleField`.

Regions (names as exported, ``wrinkle_<name>`` in glTF):

- ``forehead_left`` / ``forehead_right``: horizontal lines on a frontal sector of a cylinder
  about a vertical axis fitted to the brows; the two halves cross-fade over the midline (their
  sum is one field) so each side follows its own frontalis.
- ``glabella``: vertical lines between the brows (corrugators, procerus).
- ``crows_feet_left`` / ``_right``: rays from the outer eye corner (a polar chart).
- ``nasolabial_left`` / ``_right``: one deep fold from the nose wing to beyond the mouth corner.
- ``bunny_left`` / ``_right``: oblique lines on the sides of the nose bridge.

Every amplitude fades to zero at the region's border through smooth (C2) windows in both chart
directions, and the region includes a ring of zero-offset vertices around its support, so the
field is continuous into the untouched skin. Sizes are physical (metres), see
:class:`RegionParams`; ``scale`` multiplies them all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

import numpy as np

from ..errors import LandmarkError, MeshError, ShiwaError
from ..mesh import check_faces, check_normals, check_vertices
from ..runtime.fields import REGION_NAMES, WrinkleField
from .charts import Chart, build_charts

__all__ = [
    "REQUIRED_LANDMARKS",
    "REGION_NAMES",
    "RegionParams",
    "WrinkleParams",
    "fit_wrinkle_regions",
    "wrinkle_support",
    "check_landmarks",
    "chart_field",
]

REQUIRED_LANDMARKS: tuple[str, ...] = (
    "nose_tip", "forehead_top", "glabella", "chin",
    "eye_outer_left", "eye_outer_right", "eye_inner_left", "eye_inner_right",
    "mouth_left", "mouth_right", "upper_lip", "lower_lip",
    "brow_inner_left", "brow_inner_right", "brow_mid_left", "brow_mid_right",
    "brow_outer_left", "brow_outer_right",
)



@dataclass(frozen=True)
class RegionParams:
    """Physical sizes and blending of one kind of region (metres, before ``scale``).

    depth : furrow depth at full activation (offset into the skin along the normal)
    ridge : ridge height at full activation (offset out of the skin)
    period : furrow-to-furrow distance (for rays: at 15 mm from the eye corner)
    shift : the contours' slide along the chart at t = 1 (skin pushed up / together)
    n_s, order : the blend of eq. 5 (fold profile); n_t, order_t : of eq. 6 (timing)
    enabled : False leaves the region out
    """

    depth: float
    ridge: float
    period: float
    shift: float
    n_s: float = 0.0
    order: int = 2
    n_t: float = -0.3
    order_t: int = 2
    enabled: bool = True


@dataclass(frozen=True)
class WrinkleParams:
    """Parameters of every kind of region; the defaults are typical of an adult face."""

    forehead: RegionParams = RegionParams(depth=0.0010, ridge=0.0004, period=0.011, shift=0.001)
    glabella: RegionParams = RegionParams(depth=0.0009, ridge=0.0003, period=0.010, shift=0.0015)
    crows_feet: RegionParams = RegionParams(depth=0.00045, ridge=0.00015, period=0.0065, shift=0.001, n_t=-0.5)
    nasolabial: RegionParams = RegionParams(depth=0.0011, ridge=0.0007, period=0.010, shift=0.001, n_t=0.0)
    bunny: RegionParams = RegionParams(depth=0.0004, ridge=0.00015, period=0.005, shift=0.0008, n_t=-0.4)

    @classmethod
    def from_mapping(cls, spec: Mapping) -> WrinkleParams:
        """``{"forehead": {"depth": 0.0012}, ...}`` on top of the defaults."""
        base = cls()
        kinds = {f.name for f in fields(cls)}
        keys = {f.name for f in fields(RegionParams)}
        changes = {}
        for kind, sub in spec.items():
            if kind not in kinds:
                raise ShiwaError(f"expected a wrinkle kind among {sorted(kinds)}, got {kind!r}")
            if isinstance(sub, RegionParams):
                changes[kind] = sub
                continue
            if not isinstance(sub, Mapping):
                raise ShiwaError(f"expected a mapping of {sorted(keys)} for {kind!r}, got {type(sub).__name__}")
            bad = set(sub) - keys
            if bad:
                raise ShiwaError(f"expected keys among {sorted(keys)} for {kind!r}, got {sorted(bad)}")
            changes[kind] = replace(getattr(base, kind), **sub)
        out = replace(base, **changes)
        out.check()
        return out

    def check(self) -> None:
        for f in fields(self):
            p = getattr(self, f.name)
            for key in ("depth", "ridge", "period", "shift"):
                val = getattr(p, key)
                if not np.isfinite(val) or val < 0 or (key == "period" and val <= 0):
                    raise ShiwaError(f"expected a finite {'positive' if key == 'period' else 'non-negative'} "
                                     f"{f.name}.{key} in metres, got {val!r}")
            for key in ("n_s", "n_t"):
                val = getattr(p, key)
                if not np.isfinite(val) or val < -1:
                    raise ShiwaError(f"expected {f.name}.{key} >= -1, got {val!r}")
            for key in ("order", "order_t"):
                val = getattr(p, key)
                if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                    raise ShiwaError(f"expected an integer {f.name}.{key} >= 1, got {val!r}")


def check_landmarks(landmarks) -> dict[str, np.ndarray]:
    """The required landmarks as finite (3,) float64 points, or a ``LandmarkError``."""
    if not isinstance(landmarks, Mapping):
        raise LandmarkError(f"expected a mapping of landmark name -> (3,) point, got {type(landmarks).__name__}")
    missing = [n for n in REQUIRED_LANDMARKS if n not in landmarks]
    if missing:
        raise LandmarkError(f"expected landmarks {list(REQUIRED_LANDMARKS)}, missing {missing}")
    out = {}
    for name, p in landmarks.items():
        try:
            q = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            raise LandmarkError(f"expected landmark {name!r} as a (3,) point, got {p!r}") from None
        if q.shape != (3,):
            if name in REQUIRED_LANDMARKS:
                raise LandmarkError(f"expected landmark {name!r} of shape (3,), got {q.shape}")
            continue
        if not np.all(np.isfinite(q)):
            if name in REQUIRED_LANDMARKS:
                raise LandmarkError(f"expected a finite point for landmark {name!r}, got {q.tolist()}")
            continue
        out[name] = q
    iod = np.linalg.norm(out["eye_outer_left"] - out["eye_outer_right"])
    if iod <= 0:
        raise LandmarkError("expected distinct eye_outer_left and eye_outer_right, got the same point")
    return out


def _check_params(params) -> WrinkleParams:
    if params is None:
        return WrinkleParams()
    if isinstance(params, WrinkleParams):
        params.check()
        return params
    if isinstance(params, Mapping):
        return WrinkleParams.from_mapping(params)
    raise ShiwaError(f"expected WrinkleParams, a mapping or None for params, got {type(params).__name__}")


def _check_scale(scale) -> float:
    try:
        s = float(scale)
    except (TypeError, ValueError):
        raise ShiwaError(f"expected a positive finite scale, got {scale!r}") from None
    if not np.isfinite(s) or s <= 0:
        raise ShiwaError(f"expected a positive finite scale, got {scale!r}")
    return s


def _check_normals(normals, n_vertices: int) -> np.ndarray:
    n = check_normals(normals, n_vertices)
    length = np.linalg.norm(n, axis=1)
    if np.any(length < 1e-9):
        raise MeshError(f"expected non-zero normals, got {int((length < 1e-9).sum())} zero vectors")
    return n / length[:, None]


def _neighbour_graph(faces: np.ndarray, n_vertices: int):
    from scipy.sparse import coo_matrix

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    g = coo_matrix((np.ones(len(e), dtype=np.int8), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    return g.tocsr()


def _region_vertices(chart: Chart, vertices, normals, graph) -> np.ndarray:
    """Support (window > 0) restricted to its strongest connected piece, plus one ring."""
    from scipy.sparse.csgraph import connected_components

    cand = chart.candidates(vertices)
    if cand.size == 0:
        return cand
    w = chart.window(vertices[cand], normals[cand])
    sup = cand[w > 0]
    if sup.size == 0:
        return sup
    sub = graph[sup][:, sup]
    n_comp, label = connected_components(sub, directed=False)
    if n_comp > 1:
        strength = np.bincount(label, weights=w[w > 0], minlength=n_comp)
        sup = sup[label == int(np.argmax(strength))]
    mask = np.zeros(vertices.shape[0], dtype=bool)
    mask[sup] = True
    ring = graph[sup].indices
    mask[ring] = True
    return np.flatnonzero(mask)


def _field(chart: Chart, idx: np.ndarray, vertices, normals, p: RegionParams) -> WrinkleField:
    x = vertices[idx]
    n = normals[idx]
    a, s, window = chart.coords(x, n)
    c = chart.contours
    a = np.clip(a, c[0], c[-1])
    i = np.clip(np.searchsorted(c, a, side="right") - 1, 0, len(c) - 2)
    v = np.clip((a - c[i]) / (c[i + 1] - c[i]), 0.0, 1.0)
    # Contour radii at t = 1 vary along the contour through the window (the r_i1(u) of eq. 5).
    lo = chart.radii[i] * window * chart.contour_factor(i, s)
    hi = chart.radii[i + 1] * window * chart.contour_factor(i + 1, s)
    slide = ((1.0 - v) * chart.slide[i] + v * chart.slide[i + 1]) * window
    shift = chart.slide_direction(x, n) * slide[:, None]
    return WrinkleField(
        name=chart.name,
        drivers=dict(chart.drivers),
        indices=idx.astype(np.int64),
        v=v,
        rest_offset=np.zeros_like(v),
        target_lo=lo,
        target_hi=hi,
        weight=np.ones_like(v),
        normal=n.copy(),
        shift=shift,
        order=int(p.order),
        n_s=float(p.n_s),
        order_t=int(p.order_t),
        n_t=float(p.n_t),
    )


def chart_field(chart: Chart, points, normals, params: RegionParams) -> WrinkleField:
    """The region's homotopy (eq. 4-5) evaluated at any surface points ``points (k, 3)``
    with unit normals ``normals (k, 3)``, as a field over them (indices ``0 .. k - 1``): the
    same transfer as the mesh's vertices get, for the texels of a wrinkle map."""
    points = np.asarray(points, dtype=np.float64)
    return _field(chart, np.arange(len(points)), points, np.asarray(normals, dtype=np.float64), params)


def _restrict(f: WrinkleField, keep: np.ndarray) -> WrinkleField:
    return WrinkleField(
        name=f.name, drivers=dict(f.drivers), indices=f.indices[keep], v=f.v[keep],
        rest_offset=f.rest_offset[keep], target_lo=f.target_lo[keep], target_hi=f.target_hi[keep],
        weight=f.weight[keep], normal=f.normal[keep], shift=f.shift[keep],
        order=f.order, n_s=f.n_s, order_t=f.order_t, n_t=f.n_t,
    )


def _limit_overlap(regions: list[WrinkleField], graph, max_slots: int = 2) -> list[WrinkleField]:
    """A vertex keeps at most ``max_slots`` regions: those that matter most there, ranked by
    the largest displacement at the vertex or its neighbours (so a zero-offset ring vertex
    that borders a region's moving part outranks one that borders nothing)."""
    n_vertices = graph.shape[0]
    count = np.zeros(n_vertices, dtype=np.int64)
    for f in regions:
        count[f.indices] += 1
    crowded = np.flatnonzero(count > max_slots)
    if crowded.size == 0:
        return regions
    rows = graph[crowded]
    rank = np.full((len(regions), crowded.size), -1.0)
    for r, f in enumerate(regions):
        mag = np.zeros(n_vertices)
        mag[f.indices] = np.linalg.norm(f.displacement(), axis=1)
        hit = np.isin(crowded, f.indices)
        near = rows.multiply(mag[None, :]).max(axis=1).toarray().ravel()
        rank[r] = np.where(hit, np.maximum(mag[crowded], near), -1.0)
    order = np.argsort(-rank, axis=0, kind="stable")
    drop = np.zeros_like(rank, dtype=bool)
    for k in range(max_slots, len(regions)):
        drop[order[k], np.arange(crowded.size)] = True
    drop &= rank >= 0
    out = []
    for r, f in enumerate(regions):
        gone = crowded[drop[r]]
        if gone.size:
            f = _restrict(f, ~np.isin(f.indices, gone))
        out.append(f)
    return out


def fit_wrinkle_regions(vertices, faces, normals, landmarks, *, scale: float = 1.0, params=None) -> tuple[WrinkleField, ...]:
    """Fit every wrinkle region to a face and transfer its homotopy displacement to vertices.

    Parameters
    ----------
    vertices : (V, 3) float64, metres, rig frame (+Y up, face toward +Z, subject's left +X)
    faces : (F, 3) int triangles
    normals : (V, 3) vertex normals (any length > 0; normalised here)
    landmarks : name -> (3,) point, metres; at least :data:`REQUIRED_LANDMARKS`
    scale : multiplies every physical size in ``params`` (1 for an adult face)
    params : :class:`WrinkleParams`, a mapping ``{"forehead": {"depth": ...}}``, or None

    Returns
    -------
    tuple of :class:`~shiwa.runtime.fields.WrinkleField`, one per enabled region that found
    vertices, in the order of :data:`REGION_NAMES`. A vertex belongs to at most two regions.
    """
    v = check_vertices(vertices)
    f = check_faces(faces, v.shape[0])
    n = _check_normals(normals, v.shape[0])
    lm = check_landmarks(landmarks)
    s = _check_scale(scale)
    p = _check_params(params)
    graph = _neighbour_graph(f, v.shape[0])
    regions = []
    for chart, rp in build_charts(v, n, lm, p, s):
        idx = _region_vertices(chart, v, n, graph)
        if idx.size == 0:
            continue
        regions.append(_field(chart, idx, v, n, rp))
    return tuple(_limit_overlap(regions, graph))


def wrinkle_support(vertices, normals, landmarks, *, scale: float = 1.0, params=None, margin: float = 0.0) -> np.ndarray:
    """(V,) bool: points inside some region's support (window > 0), optionally grown by
    ``margin`` metres in the chart. Used to decide where to refine a coarse mesh."""
    v = check_vertices(vertices)
    n = _check_normals(normals, v.shape[0])
    lm = check_landmarks(landmarks)
    out = np.zeros(v.shape[0], dtype=bool)
    for chart, _ in build_charts(v, n, lm, _check_params(params), _check_scale(scale)):
        cand = chart.candidates(v, margin=margin)
        if cand.size:
            out[cand[chart.window(v[cand], n[cand], margin=margin) > 0]] = True
    return out
