"""The fallback renderer: matplotlib's Agg canvas, flat-shaded triangles drawn back to front
(painter's algorithm) with the same camera and lights as the EGL renderer.

It needs no OpenGL, so it works anywhere matplotlib does, at the price of speed (seconds for
100k triangles) and of smooth shading: each triangle gets one colour from its face normal.
``offscreen.render`` switches to it, with a warning, when no EGL context can be made; set
``SHIWA_RENDER_BACKEND=matplotlib`` (or ``render(..., backend="matplotlib")``) to force it.
"""

from __future__ import annotations

import numpy as np

from ..mesh import face_normals
from .camera import Camera

__all__ = ["draw", "shade"]


def shade(normals: np.ndarray, positions: np.ndarray, albedo: np.ndarray, cam: Camera, lighting, mat) -> np.ndarray:
    """Display (sRGB) colours ``(n, 3)`` in [0, 1] for surface points with unit ``normals``
    ``(n, 3)`` at ``positions`` ``(n, 3)`` with linear ``albedo`` ``(n, 3)`` or ``(3,)``: the
    same skin model as the GL fragment shader."""
    from .offscreen import world_lights

    n = normals
    view = cam.eye - positions
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)
    # a triangle seen from behind is shaded as its visible side
    n = np.where((np.einsum("ij,ij->i", n, view) < 0)[:, None], -n, n)
    up = cam.basis[1]
    hemi = 0.5 + 0.5 * (n @ up)
    sky, ground = np.asarray(lighting.sky), np.asarray(lighting.ground)
    irradiance = ground + hemi[:, None] * (sky - ground)
    sheen = np.zeros_like(n)
    wrap = np.asarray(mat.wrap)
    for d, color in world_lights(cam, lighting):
        ndl = n @ d
        irradiance += color * np.clip((ndl[:, None] + wrap) / (1.0 + wrap), 0.0, 1.0)
        hv = d + view
        hv /= np.maximum(np.linalg.norm(hv, axis=1, keepdims=True), 1e-12)
        spec = np.maximum(np.einsum("ij,ij->i", n, hv), 0.0) ** mat.shininess * np.maximum(ndl, 0.0)
        sheen += color * spec[:, None]
    c = albedo * irradiance + mat.specular * sheen
    c = c / (1.0 + 0.12 * c)
    return np.clip(c, 0.0, 1.0) ** (1.0 / 2.2)


def draw(v: np.ndarray, f: np.ndarray, albedo: np.ndarray, cam: Camera, lighting, mat, bg, size: tuple[int, int], *, cull_back: bool = False) -> np.ndarray:
    """Render validated ``v (V, 3)``, ``f (F, 3)`` with linear ``albedo`` (``(V, 3)`` per
    vertex or ``(3,)``) to an ``(H, W, 3) uint8`` image.

    ``cull_back`` is accepted and ignored: the triangles behind fill the hairline seams Agg
    leaves between the ones in front, and saving time there matters little here."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    w, h = size
    xy, depth = cam.project(v, size)
    tri_depth = depth[f]
    visible = (tri_depth > cam.near).all(axis=1) & (tri_depth < cam.far).all(axis=1)
    f = f[visible]
    normals = face_normals(v, f)
    centres = v[f].mean(axis=1)
    face_albedo = albedo[f].mean(axis=1) if albedo.ndim == 2 else albedo
    colors = shade(normals, centres, face_albedo, cam, lighting, mat)
    order = np.argsort(-tri_depth[visible].mean(axis=1), kind="stable")  # far first
    polys = xy[f[order]]
    dpi = 100.0
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor=tuple(bg))
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)  # image rows run downward
    # edges in the face colour hide the hairline seams Agg leaves between adjacent triangles
    ax.add_collection(PolyCollection(polys, facecolors=colors[order], edgecolors=colors[order], linewidths=0.25, antialiased=True))
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[:h, :w, :3])
