"""The paper's figures 3-8, reproduced as PNGs in its wireframe style (matplotlib, Agg).

``shiwa figures --out DIR [--only fig6 fig7]``. Figure 9 (a wrinkle on the face) comes from
``shiwa.rig.wrinkle_figure.fig9(path)`` when that module is installed with the face rig.

The plots put the model's y axis (up) vertical: a point ``(x, y, z)`` is drawn at
matplotlib's ``(x, z, y)``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .blend import blend
from .contour import Circle, Spline
from .cylinder import cylinder_model, forehead_cylinder
from .errors import ShiwaError
from .homotopy import Homotopy

__all__ = ["FIGURES", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "write_figures", "cli_figures"]

DPI = 110
INK = "#111111"
GREY = "#8a8a8a"
ACCENT = "#c0392b"


def _figure(width: float, height: float):
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # matplotlib comes with the render extra
        raise ShiwaError("expected matplotlib for the figures (install shiwa[render]), found none") from None
    fig = Figure(figsize=(width, height), facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png", facecolor="white")
    return path


def _axes3d(fig, pos, *, elev: float = 12.0, azim: float = -60.0):
    ax = fig.add_subplot(*pos, projection="3d")
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    ax.set_proj_type("ortho")
    return ax


def _wire(ax, pts: np.ndarray, *, color=INK, lw=0.6, close_u: bool = False) -> None:
    """Draw an ``(ns, nu, 3)`` node grid as wireframe lines (contours and rulings)."""
    if close_u:
        pts = np.concatenate([pts, pts[:, :1]], axis=1)
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    ax.plot_wireframe(x, z, y, color=color, linewidth=lw, rstride=1, cstride=1)


def _equal(ax, pts: np.ndarray, *, zoom: float = 1.0) -> None:
    lo, hi = pts.reshape(-1, 3).min(axis=0), pts.reshape(-1, 3).max(axis=0)
    c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[2] - half, c[2] + half)
    ax.set_zlim(c[1] - half, c[1] + half)
    ax.set_box_aspect((1, 1, 1), zoom=zoom)


def _grid_points(h: Homotopy, t: float, count_u: int, per_segment: int) -> np.ndarray:
    u, s = h.sample_grid(count_u, per_segment)
    return h.grid(u, s).evaluate_grid(t).reshape(len(s), len(u), 3)


def concept_homotopy() -> Homotopy:
    """The two contours of figure 3: a rounded closed spline below, a circle above; both
    change between rest and target (n_s = 2 pulls the transition toward the lower contour)."""
    th = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    bump = 1.0 + 0.25 * np.cos(2 * th)
    lower_rest = np.c_[1.1 * bump * np.cos(th), 0.8 * bump * np.sin(th)]
    lower_target = np.c_[1.35 * np.cos(th), 1.0 * np.sin(th) + 0.15]
    lower = Spline(lower_rest, lower_target, height=(0.0, 0.1), closed=True, domain=(0.0, 2 * np.pi))
    upper = Circle((0.9, 0.45), (1.6, 1.5), center=[(0.0, 0.0), (0.25, 0.1)])
    return Homotopy([lower, upper], order=2, n_s=2.0, n_t=0.0)


def fig3(path) -> Path:
    """Figure 3: the concept - two contours and the surface between them over time."""
    h = concept_homotopy()
    ts = (0.0, 0.5, 1.0)
    fig = _figure(11.0, 4.4)
    allpts = np.stack([_grid_points(h, t, 36, 10) for t in ts])
    for k, (t, pts) in enumerate(zip(ts, allpts)):
        ax = _axes3d(fig, (1, 3, k + 1), elev=18)
        _wire(ax, pts, color=GREY, lw=0.5, close_u=True)
        for row, label in ((0, "C1"), (-1, "C2")):
            ring = np.concatenate([pts[row], pts[row][:1]])
            ax.plot(ring[:, 0], ring[:, 2], ring[:, 1], color=ACCENT, lw=2.0)
            ax.text(ring[0, 0] * 1.1, ring[0, 2], ring[0, 1], f"{label}(u, t)", color=ACCENT, fontsize=9)
        _equal(ax, allpts)
        ax.set_title(f"t = {t:g}", fontsize=12)
    fig.suptitle(
        "Fig. 3  Time-varying homotopy x(u, v, t) between contours C1 and C2 (eq. 4-6)\n"
        f"t = 0: ruled surface (eq. 4);  t = 1: eq. 5 with eq. 8, n_s = {h.n_s[0]:g};  eq. 6 with eq. 8, n_t = {h.n_t:g}",
        fontsize=11,
    )
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.84, wspace=0.0)
    return _save(fig, path)


def _blend_plot(path, order: int, title: str) -> Path:
    fig = _figure(6.2, 5.6)
    ax = fig.add_subplot(1, 1, 1)
    v = np.linspace(0.0, 1.0, 401)
    for n in (-0.9, -0.6, 0.0, 1.0, 4.0, 19.0):
        r = blend(v, n, order=order)
        color = ACCENT if n == 0 else INK
        ax.plot(v, r, "-", color=color, lw=1.4 if n else 1.8, label=f"n = {n:g}")
        # label each curve where it crosses the anti-diagonal R = 1 - v
        k = int(np.argmin(np.abs(r - (1.0 - v))))
        ax.text(v[k] + 0.015, r[k] + 0.015, f"n = {n:g}", color=color, fontsize=9, ha="left", va="bottom",
                bbox=dict(facecolor="white", edgecolor="none", pad=0.5))
    ax.plot([0, 1], [1, 0], color="#cccccc", lw=0.6, ls=":")
    ax.set_xlabel("v")
    ax.set_ylabel("R(v)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_aspect("equal")
    ax.grid(True, color="#dddddd", lw=0.5)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def fig4(path) -> Path:
    """Figure 4: eq. 7 for several n (negative ones included)."""
    return _blend_plot(path, 1, "Fig. 4  Eq. 7:  R(v) = (1+n) v / (1 + n v)\nR'(0) = 1+n, R'(1) = 1/(1+n): eq. 9 fails")


def fig5(path) -> Path:
    """Figure 5: eq. 8 for several n."""
    return _blend_plot(
        path, 2, "Fig. 5  Eq. 8:  R(v) = (1+n) v² / ((2+n) v² - 2v + 1)\nR'(0) = R'(1) = 0: eq. 9 holds"
    )


# The cylinder of figures 6-7: the middle contour widens, the outer ones narrow.
CYLINDER_HEIGHTS = (0.0, 1.0, 2.0)
CYLINDER_REST = (1.0, 1.0, 1.0)
CYLINDER_TARGET = (0.45, 1.5, 0.45)


def _cylinder_series(path, order: int, label: str) -> Path:
    model = cylinder_model(CYLINDER_HEIGHTS, CYLINDER_REST, CYLINDER_TARGET, order=order, n_s=0.0, n_t=0.0)
    ts = (0.0, 0.25, 0.5, 0.75, 1.0)
    fig = _figure(13.0, 6.4)
    gs = fig.add_gridspec(2, 5, height_ratios=(1.5, 1.0))
    s_fine = np.linspace(0.0, 2.0, 401)
    allpts = np.stack([_grid_points(model.homotopy, t, 28, 8) for t in ts])
    for k, (t, pts) in enumerate(zip(ts, allpts)):
        ax = _axes3d(fig, (gs[0, k],), elev=10)
        _wire(ax, pts, lw=0.55, close_u=True)
        mid = pts[8]
        ring = np.concatenate([mid, mid[:1]])
        ax.plot(ring[:, 0], ring[:, 2], ring[:, 1], color=ACCENT, lw=1.6)
        _equal(ax, allpts, zoom=1.45)
        ax.set_title(f"t = {t:g}", fontsize=12)
        prof = model.profile(s_fine, t)
        ax2 = fig.add_subplot(gs[1, k])
        for sign in (1, -1):
            ax2.plot(sign * prof[:, 0], prof[:, 1], color=INK, lw=1.2)
        rm = model.profile(1.0, t)
        ax2.plot([-rm[0], rm[0]], [rm[1], rm[1]], color=ACCENT, lw=1.0, ls="--")
        ax2.set_xlim(-1.65, 1.65)
        ax2.set_ylim(-0.1, 2.1)
        ax2.set_aspect("equal")
        ax2.set_xticks([])
        ax2.set_yticks([0, 1, 2])
        if k == 0:
            ax2.set_ylabel("profile r(y)")
        angle = float(np.degrees(model.homotopy.crease_angle(0.0, 1, t)))
        ax2.set_title(f"crease at C2: {angle:.0f}°", fontsize=9)
    fig.suptitle(
        f"{label}  Cylinder model (eq. 10-12), radii {CYLINDER_REST} -> {CYLINDER_TARGET}; "
        f"eq. 5 with eq. {6 + order} (order {order}), n_s = 0; eq. 6 with eq. 8, n_t = 0\n"
        "red: the middle contour C2",
        fontsize=11,
    )
    fig.subplots_adjust(left=0.03, right=0.99, bottom=0.02, top=0.88, wspace=0.05, hspace=0.12)
    return _save(fig, path)


def fig6(path) -> Path:
    """Figure 6: the cylinder's time series with eq. 7 - creases at the middle contour."""
    return _cylinder_series(path, 1, "Fig. 6")


def fig7(path) -> Path:
    """Figure 7: the same with eq. 8 - smooth at the middle contour (eq. 9)."""
    return _cylinder_series(path, 2, "Fig. 7")


def fig8(path) -> Path:
    """Figure 8: the forehead cylinder deforming over time into wrinkles."""
    model = forehead_cylinder(wrinkles=3, spacing=0.012, depth=0.0025, radius=0.085, compression=0.75)
    h = model.homotopy
    k = len(h.contours)
    ts = (0.0, 0.33, 0.67, 1.0)
    fig = _figure(13.0, 7.6)
    gs = fig.add_gridspec(2, 4, height_ratios=(1.5, 1.0))
    allpts = np.stack([_grid_points(h, t, 16, 5) for t in ts])
    s_fine = np.linspace(0.0, k - 1.0, 801)
    for j, (t, pts) in enumerate(zip(ts, allpts)):
        ax = _axes3d(fig, (gs[0, j],), elev=6, azim=-30)
        _wire(ax, pts, lw=0.5)
        _equal(ax, allpts, zoom=1.5)
        ax.set_title(f"t = {t:g}", fontsize=12)
        ax2 = fig.add_subplot(gs[1, j])
        prof = model.profile(s_fine, t)
        ax2.plot(1e3 * (prof[:, 0] - 0.085), 1e3 * prof[:, 1], color=INK, lw=1.3)
        nodes = model.profile(np.arange(k, dtype=float), t)
        ax2.plot(1e3 * (nodes[:, 0] - 0.085), 1e3 * nodes[:, 1], "o", color=ACCENT, ms=3)
        ax2.set_xlim(-4.0, 4.0)
        ax2.set_ylim(-3, 100)
        ax2.set_xlabel("r - R (mm)")
        if j == 0:
            ax2.set_ylabel("height y (mm)")
        ax2.grid(True, color="#e5e5e5", lw=0.5)
    fig.suptitle(
        f"Fig. 8  Forehead cylinder: {k} contours, frontal sector; at t = 1 radii alternate (ridges/furrows, "
        f"±2.5 mm) and spacing compresses to 75 %\n eq. 5 with eq. 8, n_s = {h.n_s[0]:g}; eq. 6 with eq. 8, "
        f"n_t = {h.n_t:g}   (profiles below: red dots = contours)",
        fontsize=11,
    )
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.07, top=0.89, wspace=0.25, hspace=0.08)
    return _save(fig, path)


FIGURES: dict[str, Callable] = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8}
_FIG9_MODULE = "shiwa.rig.wrinkle_figure"


def _fig9() -> Callable | None:
    """``shiwa.rig.wrinkle_figure.fig9`` if that module exists, else None."""
    try:
        module = importlib.import_module(_FIG9_MODULE)
    except ModuleNotFoundError as exc:
        if exc.name in (_FIG9_MODULE, "shiwa.rig"):
            return None
        raise
    return module.fig9


def available_figures() -> dict[str, Callable]:
    """All figures this installation can draw, by name."""
    figs = dict(FIGURES)
    fig9 = _fig9()
    if fig9 is not None:
        figs["fig9"] = fig9
    return figs


def write_figures(out_dir, *, only=None) -> list[Path]:
    """Write the figures (``only``: names such as ``["fig6", "fig7"]``) as ``DIR/<name>.png``."""
    figs = available_figures()
    names = list(figs) if not only else list(only)
    unknown = [n for n in names if n not in figs]
    if unknown:
        hint = " (fig9 needs shiwa.rig.wrinkle_figure)" if "fig9" in unknown else ""
        raise ShiwaError(f"expected figure names among {sorted(figs)}, got {unknown}{hint}")
    out_dir = Path(out_dir)
    return [Path(figs[name](out_dir / f"{name}.png")) for name in names]


def cli_figures(args) -> int:
    """``shiwa figures --out DIR [--only NAMES]``: write the PNGs and print their paths."""
    for path in write_figures(args.out, only=args.only):
        print(path, flush=True)
    return 0
