"""Connectivity for the built-in head: the cut (u, s) grid of the skin, the eyeball spheres, and
closest points on a triangle mesh (to put landmarks onto the surface)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from ..mesh import closest_on_triangles


def grid_faces(vertices: np.ndarray, idx: np.ndarray, idx_up: np.ndarray, pole: int, bottom: int,
               mirror_half: np.ndarray) -> np.ndarray:
    """Triangles ``(F, 3)`` of a ring grid (rows bottom to top, columns by increasing azimuth),
    counter-clockwise seen from outside, with a fan to ``pole`` above the top row and a fan to
    ``bottom`` below the first row.

    ``idx (R, C)`` are the vertex indices used by the quads below each row; ``idx_up (R, C)``
    those used by the quads above it. They differ along a cut, whose two lips then move apart.
    Each quad is split along its shorter diagonal (``vertices (V, 3)``), a rule that mirrors
    onto itself; on a tie, ``mirror_half (C,)`` (True for the quads between column j and j + 1 on
    the -x half) picks the diagonal, so the triangulation stays the mirror image of the +x half's.
    """
    n_c = idx.shape[1]
    j = np.arange(n_c)
    jn = (j + 1) % n_c
    a = idx_up[:-1][:, j]
    b = idx_up[:-1][:, jn]
    c = idx[1:][:, jn]
    d = idx[1:][:, j]
    ac = np.linalg.norm(vertices[a] - vertices[c], axis=-1)
    bd = np.linalg.norm(vertices[b] - vertices[d], axis=-1)
    flip = (bd < ac) | ((bd == ac) & np.broadcast_to(mirror_half, a.shape))
    t1 = np.where(flip[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1))
    t2 = np.where(flip[..., None], np.stack([b, c, d], -1), np.stack([a, c, d], -1))
    quads = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    top = np.stack([idx_up[-1, j], idx_up[-1, jn], np.full(n_c, pole)], -1)
    low = np.stack([idx[0, jn], idx[0, j], np.full(n_c, bottom)], -1)
    return np.concatenate([quads, top, low]).astype(np.int64)


def mouth_pocket(rim: np.ndarray, rim_index: np.ndarray, first: int, n: int, *, depth: float = 2.8,
                 height: float = 1.4, loops: int = 6):
    """The inside of the mouth: a closed pocket behind the lips, glued to the mouth's rim.

    ``rim (2n + 2, 3)`` (cm) is the cut's loop, ``rim_index`` its vertex indices: right corner,
    the upper lip line toward +x (n points), left corner, the lower lip line back toward -x. The
    pocket is ``loops`` copies of the rim, each further back (up to ``depth``) and opening up
    (each line moves up to ``height`` away from the rim, soon behind the lips so the teeth have
    room, tapering to the corners), closed at the back by a wall
    between the last upper and lower lines. Its faces continue the skin's orientation, so
    their normals face into the mouth.

    Returns the new vertices ``(loops * (2n + 2), 3)``, faces ``(F, 3)`` (indices: the rim's,
    then ``first`` onward for the new vertices), and ``(loops * (2n + 2),)`` each new vertex's
    mirror twin as an index among the new vertices.
    """
    m = 2 * n + 2
    corner_x = abs(rim[n + 1, 0])
    along = np.sqrt(np.clip(1.0 - (rim[:, 0] / corner_x) ** 2, 0.0, 1.0))
    side = np.zeros(m)
    side[1:n + 1] = 1.0
    side[n + 2:] = -1.0
    tau = np.arange(1, loops + 1) / loops
    back = depth * tau**0.8
    open_ = height * tau**0.75
    v = np.repeat(rim[None], loops, axis=0).copy()
    v[..., 0] *= 1.0 - 0.18 * tau[:, None]
    v[..., 1] += open_[:, None] * side * along**0.5
    v[..., 2] -= back[:, None]
    v = v.reshape(-1, 3)
    ring = np.vstack([rim_index[None], first + np.arange(loops * m).reshape(loops, m)])
    j = np.arange(m)
    jn = (j + 1) % m
    a, b, c, d = ring[:-1][:, jn], ring[:-1][:, j], ring[1:][:, j], ring[1:][:, jn]
    f = [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    last = ring[-1]
    up = last[1:n + 1]
    down = last[n + 2:][::-1]  # down[i] sits under up[i]
    f.append(np.stack([up[1:], up[:-1], down[:-1]], -1))
    f.append(np.stack([up[1:], down[:-1], down[1:]], -1))
    f.append(np.array([[up[0], last[0], down[0]], [last[n + 1], up[-1], down[-1]]]))
    twin_rim = np.empty(m, dtype=np.int64)
    twin_rim[0], twin_rim[n + 1] = n + 1, 0
    twin_rim[1:n + 1] = np.arange(n, 0, -1)
    twin_rim[n + 2:] = np.arange(2 * n + 1, n + 1, -1)
    twin = (np.arange(loops)[:, None] * m + twin_rim[None]).ravel()
    return v, np.concatenate(f).astype(np.int64), twin


def tooth_row(centres: np.ndarray, tangents: np.ndarray, sizes: np.ndarray, *, rings: int = 4, segments: int = 8):
    """Closed rounded boxes, one per tooth, for the teeth of the +x half of a row.

    centres : (k, 3) cm; tangents : (k, 3) unit, along the row (the horizontal direction the
    arch runs in); sizes : (k, 3) cm, each tooth's width along the row, depth across it and
    height. Each tooth is a superellipsoid (a UV sphere whose coordinates are raised to the
    power 0.4, keeping their signs: a box with rounded edges), ``2 + (rings - 1) * segments``
    vertices, faces outward. Returns ``(k * m, 3)`` vertices and ``(F, 3)`` faces.
    """
    unit, f = sphere_mesh(np.zeros(3), 1.0, rings, segments)
    box = np.sign(unit) * np.abs(unit) ** 0.4
    verts, faces = [], []
    up = np.array([0.0, 1.0, 0.0])
    for i, (c, t, size) in enumerate(zip(centres, tangents, sizes)):
        across = np.cross(t, up)  # the row's outward normal (t runs toward +x on the front)
        frame = np.stack([t * size[0], up * size[2], across * size[1]]) * 0.5
        verts.append(c + box @ frame)
        faces.append(f + i * len(unit))
    v, f_all = np.concatenate(verts), np.concatenate(faces)
    tri = v[f_all]
    mid = np.repeat(np.asarray(centres), len(f), axis=0)
    if np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri.mean(axis=1) - mid).sum() < 0:
        f_all = f_all[:, ::-1].copy()
    return v, f_all.astype(np.int64)


def sphere_mirror(n_lat: int, n_lon: int) -> np.ndarray:
    """(V,) each vertex's twin under x -> -x on ``sphere_mesh(center on x = 0, ..., n_lat,
    n_lon)`` (``n_lon`` even): ring vertex at azimuth ``phi`` <-> ``pi - phi``."""
    j = np.arange(n_lon)
    ring = 1 + np.arange(n_lat - 1)[:, None] * n_lon + ((n_lon // 2 - j) % n_lon)[None]
    return np.concatenate([[0], ring.ravel(), [1 + (n_lat - 1) * n_lon]]).astype(np.int64)


def sphere_mesh(center: np.ndarray, radius: float, n_lat: int, n_lon: int, *, mirror: bool = False,
                cornea: float = 0.0, cornea_angle: float = 0.5):
    """A closed UV sphere with its poles on the z axis (the gaze): ``(V, 3)`` vertices and
    ``(F, 3)`` outward faces. ``cornea`` (a fraction of ``radius``) raises a smooth cap of
    half-angle ``cornea_angle`` (rad) around the front pole, ringed by a faint limbus groove;
    the rest stays on the sphere. With ``mirror`` the result is the x -> -x image of the eye
    about ``center``, vertex for vertex (vertex k mirrors vertex k)."""
    theta = np.pi * np.arange(1, n_lat) / n_lat
    phi = 2 * np.pi * np.arange(n_lon) / n_lon
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (n_lat - 1, n_lon))], -1)
    unit = np.concatenate([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]])
    polar = np.arccos(np.clip(unit[:, 2], -1.0, 1.0))
    t = np.clip(polar / cornea_angle, 0.0, 1.0)
    lift = cornea * ((1.0 - t * t) ** 2 - 0.12 * np.exp(-(((polar - cornea_angle) / 0.07) ** 2)))
    v = np.asarray(center, float) + radius * (1.0 + lift[:, None]) * unit
    back = unit.shape[0] - 1
    r = 1 + np.arange((n_lat - 1) * n_lon).reshape(n_lat - 1, n_lon)
    j = np.arange(n_lon)
    jn = (j + 1) % n_lon
    f = [np.stack([np.zeros(n_lon, int), r[0, j], r[0, jn]], -1)]
    a, b, cc, d = r[:-1, j], r[:-1, jn], r[1:, jn], r[1:, j]
    f.append(np.stack([a, d, cc], -1).reshape(-1, 3))
    f.append(np.stack([a, cc, b], -1).reshape(-1, 3))
    f.append(np.stack([np.full(n_lon, back), r[-1, jn], r[-1, j]], -1))
    faces = np.concatenate(f).astype(np.int64)
    if mirror:
        v = v * np.array([-1.0, 1.0, 1.0])
        faces = faces[:, ::-1].copy()
    return v, faces


def closest_points(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, *, k: int = 24) -> np.ndarray:
    """The closest point ``(n, 3)`` on the mesh to each of ``points (n, 3)``, searched among
    the faces around the ``k`` nearest vertices (exact for points near a fine mesh)."""
    used = np.unique(faces)
    tree = cKDTree(vertices[used])
    _, near = tree.query(points, k=min(k, used.size))
    n_v = vertices.shape[0]
    rows = faces.ravel()
    cols = np.repeat(np.arange(faces.shape[0]), 3)
    v2f = csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n_v, faces.shape[0]))
    out = np.empty_like(points)
    for i, p in enumerate(points):
        cand = np.unique(v2f[used[near[i]]].indices)
        tri = vertices[faces[cand]]
        q = closest_on_triangles(np.broadcast_to(p, (cand.size, 3)), tri[:, 0], tri[:, 1], tri[:, 2])
        out[i] = q[np.argmin(np.linalg.norm(q - p, axis=1))]
    return out
