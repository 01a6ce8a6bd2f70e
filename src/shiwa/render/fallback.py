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


def _face_albedo_alpha(draw) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) linear albedo and (F,) alpha of each face of a ``surface.DrawList``: the
    per-vertex albedo averaged, times the group's base colour and the texel at the face's
    centre UV (nearest texel)."""
    from .surface import load_texture

    f = draw.faces
    albedo = draw.albedo[f].mean(axis=1) if draw.albedo.ndim == 2 else np.tile(draw.albedo, (len(f), 1))
    alpha = np.ones(len(f))
    for g in draw.groups:
        rows = slice(g.start, g.start + g.count)
        if g.own:
            albedo[rows] = 1.0
        albedo[rows] *= np.asarray(g.base[:3])
        alpha[rows] = g.base[3]
        if g.texture is not None and draw.uv is not None:
            tex = g.texture if isinstance(g.texture, np.ndarray) else load_texture(g.texture)
            h, w = tex.shape[:2]
            uv = draw.uv[f[rows]].mean(axis=1) % 1.0
            texel = tex[np.clip(((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1), np.clip((uv[:, 0] * w).astype(int), 0, w - 1)]
            albedo[rows] *= texel[:, :3]
            alpha[rows] *= texel[:, 3]
    return albedo, alpha


def draw(draw, cam: Camera, lighting, mat, bg, size: tuple[int, int], *, cull_back: bool = False) -> np.ndarray:
    """Render a validated ``surface.DrawList`` (vertices, faces, per-vertex or one linear
    albedo, draw groups) to an ``(H, W, 3) uint8`` image. Blended groups are drawn with
    their alpha in the same back-to-front order as everything else.

    ``cull_back`` is accepted and ignored: the triangles behind fill the hairline seams Agg
    leaves between the ones in front, and saving time there matters little here."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    w, h = size
    v, f = draw.vertices, draw.faces
    face_albedo, alpha = _face_albedo_alpha(draw)
    xy, depth = cam.project(v, size)
    tri_depth = depth[f]
    visible = (tri_depth > cam.near).all(axis=1) & (tri_depth < cam.far).all(axis=1)
    f = f[visible]
    normals = face_normals(v, f)
    centres = v[f].mean(axis=1)
    colors = np.column_stack([shade(normals, centres, face_albedo[visible], cam, lighting, mat), alpha[visible]])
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
    edges = colors[order].copy()
    edges[:, 3] = np.where(edges[:, 3] < 1.0, 0.0, 1.0)  # no seam-hiding edges on see-through faces
    ax.add_collection(PolyCollection(polys, facecolors=colors[order], edgecolors=edges, linewidths=0.25, antialiased=True))
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[:h, :w, :3])
