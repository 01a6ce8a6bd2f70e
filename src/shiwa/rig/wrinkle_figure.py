"""Figure 9 of the paper: a forehead wrinkle forming over time on the face.

A row of renders of the forehead of the built-in head (or any ``FaceRig``) as the frontalis
contracts, at several times ``t`` (the region's activation; eq. 6 with its ``n_t``), lit from
above at a grazing angle so the furrows read, and under them the normal offset along the
forehead's midline at each ``t`` (the cross-section of the folds, as in the paper's figure 8).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ShiwaError

__all__ = ["fig9", "fig9_frames", "FRONTALIS", "forehead_camera", "midline_profile"]

FRONTALIS = ("frontalis_inner_left", "frontalis_inner_right", "frontalis_outer_left", "frontalis_outer_right")
DEFAULT_TIMES = (0.0, 0.25, 0.5, 0.75, 1.0)


def forehead_camera(landmarks):
    """A camera looking at the forehead from the front, framing brows to forehead top."""
    from ..render.camera import Camera

    top, g = np.asarray(landmarks["forehead_top"]), np.asarray(landmarks["glabella"])
    ol, orr = np.asarray(landmarks["eye_outer_left"]), np.asarray(landmarks["eye_outer_right"])
    width = float(np.linalg.norm(ol - orr))
    target = 0.6 * top + 0.4 * g
    ey = np.array([0.0, 1.0, 0.0])
    distance = 6.0 * width
    eye = target + np.array([0.0, 0.08, 1.0]) / np.linalg.norm([0.0, 0.08, 1.0]) * distance
    half_height = 0.75 * float(np.linalg.norm(top - g))
    fov = float(np.degrees(2.0 * np.arctan(half_height / distance)))
    return Camera(eye=eye, target=target, up=ey, fov_y=fov)


def _grazing_light():
    from ..render.offscreen import Light, Lighting

    return Lighting(key=Light((0.0, 0.97, 0.25), (2.3, 2.2, 2.05)),
                    fill=Light((0.0, -0.2, 1.0), (0.22, 0.22, 0.25)),
                    rim=Light((0.3, 0.4, -0.85), (0.3, 0.3, 0.32)))


def midline_profile(rest, deformed, normals, landmarks, *, band: float = 0.002):
    """(heights (k,), offsets (k,)) in metres: the normal offset of the vertices within
    ``band`` of the face's midline, between the inner brows and the forehead top, by height."""
    lo = float(np.mean([landmarks["brow_inner_left"][1], landmarks["brow_inner_right"][1]]))
    hi = float(landmarks["forehead_top"][1])
    sel = (np.abs(rest[:, 0]) < band) & (rest[:, 1] > lo) & (rest[:, 1] < hi) & (normals[:, 2] > 0.3)
    y = rest[sel, 1]
    off = np.sum((deformed[sel] - rest[sel]) * normals[sel], axis=1)
    bins = np.round(y / 0.0005).astype(np.int64)
    _, inv = np.unique(bins, return_inverse=True)
    count = np.bincount(inv)
    return np.bincount(inv, weights=y) / count, np.bincount(inv, weights=off) / count


def fig9_frames(rig, times, *, size=(400, 260)):
    """The renders ((H, W, 3) uint8 each) and midline profiles of figure 9, one per time."""
    from ..mesh import vertex_normals
    from ..render.offscreen import render

    rest = rig.rest_vertices
    rest_n = vertex_normals(rest, rig.faces)
    cam = forehead_camera(rig.landmarks)
    light = _grazing_light()
    from tqdm import tqdm

    images, profiles = [], []
    for t in tqdm(times, desc="fig9", leave=False, disable=None):
        v, n = rig.evaluate_with_normals({m: t for m in FRONTALIS})
        images.append(render(v, rig.faces, n, camera=cam, light=light, size=size))
        profiles.append(midline_profile(rest, v, rest_n, rig.landmarks))
    return images, profiles


def fig9(path, *, rig=None, times=DEFAULT_TIMES, size=(400, 260)) -> Path:
    """Write figure 9 to ``path`` (PNG) and return it.

    rig : a ``FaceRig`` (default: ``shiwa.rig.build.default_rig()``, the built-in head)
    times : the frontalis activations shown, each in [0, 1]
    size : (width, height) pixels of each render
    """
    times = tuple(float(t) for t in times)
    if not times or not all(np.isfinite(t) and 0.0 <= t <= 1.0 for t in times):
        raise ShiwaError(f"expected times in [0, 1], got {times!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if rig is None:
        from .build import default_rig

        rig = default_rig()
    images, profiles = fig9_frames(rig, times, size=size)

    k = len(times)
    fig = plt.figure(figsize=(2.4 * k, 4.0))
    grid = fig.add_gridspec(2, k, height_ratios=[size[1] / size[0] * 1.0, 0.75], hspace=0.25, wspace=0.04)
    for j, (t, img) in enumerate(zip(times, images)):
        ax = fig.add_subplot(grid[0, j])
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"t = {t:g}", fontsize=10)
    ax = fig.add_subplot(grid[1, :])
    cmap = plt.get_cmap("viridis")
    for j, (t, (y, off)) in enumerate(zip(times, profiles)):
        ax.plot(1000 * y, 1000 * off, color=cmap(j / max(k - 1, 1)), lw=1.4, label=f"t = {t:g}")
    ax.set_xlabel("height on the forehead's midline (mm)")
    ax.set_ylabel("offset along the normal (mm)")
    ax.legend(fontsize=7, ncol=k, loc="lower left", frameon=False)
    ax.grid(alpha=0.3)
    fig.suptitle("Fig. 9: forehead wrinkles forming as the frontalis contracts (time-varying homotopy, eq. 4-6, 8)",
                 fontsize=10)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png", facecolor="white")
    plt.close(fig)
    return path
