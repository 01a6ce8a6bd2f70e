"""The eyes of a production head in pictures, where their look is in textures: the cornea, the
pupil and the lashes.

A production eyeball is often two balls: an outer one named for the sclera, whose front arches
over the iris as the cornea, and an inner one named for the iris (ICT-FaceKit's
``M_ScleraLeft`` and ``M_IrisLeft``). Engines draw the cornea clear and paint the iris and pupil
from textures. Drawn in the materials' own colours (``materials.named_color``), the opaque
outer ball hides the iris and the eye reads as a white ball.

:func:`with_cornea` finds, for each sclera-named shell (a connected patch of faces with a
sclera material), its eyeball's centre (a least-squares sphere through its vertices) and marks
the shell's faces within ``CORNEA_DEG`` of the eye's rest gaze (toward the cornea's bulge
where the shell has one, else +Z, the rig frame's ahead) as the cornea: a blended copy of the sclera's material (``role="cornea"``). Where the iris material
under it has no texture of its own, the iris faces within ``PUPIL_DEG`` become the pupil (the
``pupil`` colour), and so do those on its back half, the eye's inside, which a pupil modelled as
a hole in the iris shows. It does this only where the shell covers the iris from the front (its
frontmost point is ahead of the iris's): an iris drawn in front of its sclera is left alone.

Lashes are cards (strips of a few triangles along each lid) whose hairs are a texture's alpha;
without that texture a card is a solid dark band under the eye. :func:`with_lash_veil` draws a
lash-named material that has no texture of its own blended at ``LASH_ALPHA``.

Both are for shiwa's pictures (``shiwa.render.cli.drawn_surface``); the exports keep the file's
own materials, so a user's engine applies its textures to them as before.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..materials import Material, Surface, named_color

__all__ = ["CORNEA_ALPHA", "CORNEA_DEG", "LASH_ALPHA", "PUPIL_DEG", "with_cornea", "with_lash_veil"]

CORNEA_DEG = 28.0
"""The cornea's half-angle seen from the eyeball's centre, degrees (a cornea about 11.5 mm
across on an eyeball of 12 mm radius)."""
PUPIL_DEG = 9.0
"""The pupil's half-angle seen from the eyeball's centre, degrees (about 3.5 mm across)."""
CORNEA_ALPHA = 0.08
"""The cornea's opacity: a faint sheen over the iris."""
LASH_ALPHA = 0.2
"""The opacity of a lash card without its texture: the hairs cover a small share of it."""
BULGE = 0.02
"""How far (a share of the eyeball's radius) a shell's point must stand out of its sphere to be
taken for the cornea's bulge, which gives the eye's rest gaze (``_gaze_axis``)."""
_MIN_SHELL = 20  # vertices: a smaller sclera patch is not an eyeball


def _sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre, radius) of the least-squares sphere ``|p - c|^2 = r^2`` (algebraic fit)."""
    a = np.column_stack([2.0 * points, np.ones(len(points))])
    x, *_ = np.linalg.lstsq(a, np.einsum("ij,ij->i", points, points), rcond=None)
    c = x[:3]
    return c, float(np.sqrt(max(x[3] + c @ c, 0.0)))


def _patches(faces: np.ndarray, n: int) -> list[np.ndarray]:
    """The connected patches of ``faces`` (rows of an (F, 3) array): each an array of rows."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if not len(faces):
        return []
    rows = np.repeat(np.arange(len(faces)), 3)
    incidence = coo_matrix((np.ones(rows.size), (rows, faces.ravel())), shape=(len(faces), n)).tocsr()
    _, label = connected_components(incidence @ incidence.T, directed=False)
    return [np.flatnonzero(label == k) for k in range(label.max() + 1)]


def _angles(points: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
    d = points - centre
    return np.degrees(np.arccos(np.clip(d @ axis / np.maximum(np.linalg.norm(d, axis=1), 1e-30), -1.0, 1.0)))


def _gaze_axis(shell: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """The eye's rest gaze: toward the cornea's bulge (the shell's points standing out of its
    sphere, in front of the centre) where the shell has one, else +Z (the rig frame's ahead)."""
    d = shell - centre
    r = np.linalg.norm(d, axis=1)
    out = (r > radius * (1.0 + BULGE)) & (d[:, 2] > 0.5 * r)
    if out.sum() >= 3:
        a = (d[out] / r[out, None]).mean(axis=0)
        if np.linalg.norm(a) > 0.5:
            return a / np.linalg.norm(a)
    return np.array([0.0, 0.0, 1.0])


def with_cornea(surface: Surface, vertices) -> Surface:
    """``surface`` with its eyes' corneas drawn clear and their pupils dark (see the module);
    ``vertices`` (V, 3) in the rig frame. The same surface where it has no sclera and iris
    materials, or none that needs it."""
    if surface.face_material is None or not surface.materials:
        return surface
    names = [m.name.lower() for m in surface.materials]
    sclera = [i for i, n in enumerate(names) if "sclera" in n]
    iris = [i for i, n in enumerate(names) if "iris" in n]
    if not sclera or not iris:
        return surface
    v = np.asarray(vertices, dtype=np.float64)
    f = surface.faces
    fm = surface.face_material.copy()
    mats = list(surface.materials)
    iris_rows = np.flatnonzero(np.isin(fm, iris))
    iris_vertices = np.unique(f[iris_rows])
    added: dict[tuple[int, str], int] = {}

    def material_for(base: int, kind: str) -> int:
        key = (base, kind)
        if key not in added:
            m = mats[base]
            if kind == "cornea":
                rgb = m.base_color[:3] if m.defined else (named_color("sclera") or (1.0, 1.0, 1.0))
                mats.append(Material(f"{m.name} cornea", (*rgb, CORNEA_ALPHA), alpha_mode="BLEND", role="cornea",
                                     defined=True))
            else:
                mats.append(Material(f"{m.name} pupil", (*named_color("pupil"), 1.0), defined=True))
            added[key] = len(mats) - 1
        return added[key]

    centroids = v[f].mean(axis=1)
    sclera_rows = np.flatnonzero(np.isin(fm, sclera))
    for rows in _patches(f[sclera_rows], len(v)):
        rows = sclera_rows[rows]
        shell = np.unique(f[rows])
        if len(shell) < _MIN_SHELL:
            continue
        centre, radius = _sphere(v[shell])
        axis = _gaze_axis(v[shell], centre, radius)
        near = iris_vertices[np.linalg.norm(v[iris_vertices] - centre, axis=1) < 2.0 * radius]
        if not len(near) or (v[shell] - centre).dot(axis).max() <= (v[near] - centre).dot(axis).max():
            continue  # no iris inside this ball, or the iris is in front of it
        cornea = rows[_angles(centroids[rows], centre, axis) < CORNEA_DEG]
        for base in np.unique(fm[cornea]):
            fm[cornea[fm[cornea] == base]] = material_for(int(base), "cornea")
        inner = iris_rows[np.linalg.norm(centroids[iris_rows] - centre, axis=1) < 1.2 * radius]
        ang = _angles(centroids[inner], centre, axis)
        pupil = inner[(ang < PUPIL_DEG) | (ang > 90.0)]  # and the inside seen through it (a pupil may be a hole)
        for base in np.unique(fm[pupil]):
            if mats[int(base)].texture is None:
                fm[pupil[fm[pupil] == base]] = material_for(int(base), "pupil")
    if not added:
        return surface
    return replace(surface, face_material=fm, materials=tuple(mats))


def with_lash_veil(surface: Surface) -> Surface:
    """``surface`` with each lash-named material (``lash`` in its name) that has no texture of its
    own drawn blended at ``LASH_ALPHA`` (see the module); the same surface where there is none."""
    if surface.face_material is None:
        return surface
    mats = list(surface.materials)
    changed = False
    for i, m in enumerate(mats):
        if "lash" in m.name.lower() and m.texture is None and not m.blended:
            rgb = m.base_color[:3] if m.defined else (named_color("lash") or (0.03, 0.02, 0.02))
            mats[i] = replace(m, base_color=(*rgb, min(m.base_color[3], LASH_ALPHA)), alpha_mode="BLEND", defined=True)
            changed = True
    return replace(surface, materials=tuple(mats)) if changed else surface
