"""The mouth's cover: triangles that close the mouth opening, joining the two lips.

Some heads close the mouth with a sheet of triangles from the upper lip's inner edge to the
lower lip's: MediaPipe's canonical face (the tracker's own mesh) does, with 18 of its 898
triangles across a lip gap of about 5 mm. The sheet is not skin. As the jaw opens it stretches
over the opening, and as the lips roll or close it folds between them. Measured as skin, it
would put its folds on the face: most of that head's creases at an open jaw were there.

:func:`find_mouth_cover` finds those triangles. They are the triangles between the mouth
corners that bridge the parting of the lips: one corner on the upper lip's side, another on
the lower's (``skinning.lower_lip_side``, by the way over the surface). They must also touch
no vertex of another part: on a head with a mouth socket (ICT-FaceKit) or an inner pocket (the
built-in head), the lips part through that socket, not across the mouth.

The rig keeps the triangles, so an open mouth is not a hole through the head. It names the
vertices that lie on cover triangles only (after refinement, the sheet's inner points)
``mouth_cover``. That part is moved like skin, drawn in the mouth's colour, and left out of
the clean-geometry measure (``quality.NON_SKIN_PARTS``). A lip vertex at the sheet's edge
stays skin.

Refinement splits only the sheet's triangles near the corners (the wrinkle areas reach them);
those in the middle keep their three lip-edge corners and no inner point, so they were drawn
in the lips' colour across an open mouth, and measured as skin: as the lips close over each
other (``mouthClose`` on a closed jaw) they folded on the face. On a refined mesh, each such
triangle is split at its centre (:func:`split_bare_cover`), and the new point is the cover's.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import MeshError

__all__ = ["find_mouth_cover", "cover_vertices", "split_bare_cover"]


def find_mouth_cover(vertices: np.ndarray, faces: np.ndarray, landmarks: Mapping[str, np.ndarray],
                     lower_lip: np.ndarray, *, taken: np.ndarray | None = None) -> np.ndarray:
    """(F,) bool: the faces that close the mouth (see the module).

    vertices : (V, 3) m, rig frame; faces : (F, 3) int
    landmarks : rig frame, with ``mouth_left`` / ``mouth_right``
    lower_lip : (V,) in [0, 1], which lip each vertex is on (``skinning.lower_lip_side``)
    taken : optional (V,) bool, vertices of other parts (a face touching one is not cover)
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    side = np.asarray(lower_lip, dtype=np.float64)
    if side.shape != (len(v),):
        raise MeshError(f"expected lower_lip as ({len(v)},) weights, got shape {side.shape}")
    if not len(f):
        return np.zeros(0, dtype=bool)
    cl, cr = np.asarray(landmarks["mouth_left"]), np.asarray(landmarks["mouth_right"])
    cx, half = 0.5 * float(cl[0] + cr[0]), 0.5 * abs(float(cl[0] - cr[0]))
    s = side[f]
    bridging = (s.min(axis=1) < 0.25) & (s.max(axis=1) > 0.75)
    between = (np.abs(v[f][:, :, 0] - cx) < half).all(axis=1)
    out = bridging & between
    if taken is not None:
        t = np.asarray(taken, dtype=bool)
        if t.shape != (len(v),):
            raise MeshError(f"expected taken as a ({len(v)},) bool mask, got shape {t.shape}")
        out &= ~t[f].any(axis=1)
    return out


def cover_vertices(faces: np.ndarray, cover: np.ndarray, n_vertices: int) -> np.ndarray:
    """(k,) int64 sorted: the vertices every face around which is a cover face."""
    f = np.asarray(faces, dtype=np.int64)
    on_cover = np.zeros(n_vertices, dtype=bool)
    off_cover = np.zeros(n_vertices, dtype=bool)
    on_cover[f[cover].ravel()] = True
    off_cover[f[~cover].ravel()] = True
    return np.flatnonzero(on_cover & ~off_cover).astype(np.int64)


def split_bare_cover(vertices: np.ndarray, faces: np.ndarray, cover: np.ndarray, parent_map,
                     original_faces: np.ndarray, normals: np.ndarray):
    """Each cover face none of whose corners the cover alone holds, split in three at its
    centre; returns (vertices, faces, parent_map, cover) with the centres appended, each face
    split replaced in place by its first third and the other two appended.

    vertices : (V', 3), faces : (F', 3), a refined mesh; cover : (F',) bool, its cover faces
    parent_map : its ``refine.ParentMap``, with ``face_origin``
    original_faces : (F, 3), the faces ``face_origin`` indexes
    normals : the original vertices' normals the refinement's patches used
        (``refine.surface_normals``), so each centre lies on the refinement's own surface
    """
    from .refine import ParentMap, pn_points

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    f0 = np.asarray(original_faces, dtype=np.int64)
    cover = np.asarray(cover, dtype=bool)
    if cover.shape != (len(f),):
        raise MeshError(f"expected cover as a ({len(f)},) bool mask, got shape {cover.shape}")
    if parent_map.face_origin is None or len(parent_map.face_origin) != len(f):
        raise MeshError(f"expected a parent map giving each of the {len(f)} faces its original face")
    inner = np.zeros(len(v), dtype=bool)
    inner[cover_vertices(f, cover, len(v))] = True
    bare = np.flatnonzero(cover & ~inner[f].any(axis=1))
    if not bare.size:
        return v, f, parent_map, cover
    # a centre's barycentric weights in the original face its face lies in: the mean of its
    # corners' (each corner's parent triangle weighs only vertices of that face's closure)
    origin = parent_map.face_origin[bare]
    home = f0[origin]  # (k, 3) original vertices
    weights = np.zeros((bare.size, 3))
    for k in range(3):
        corner = f[bare, k]
        for j in range(3):
            parent, w = parent_map.triangles[corner, j], parent_map.weights[corner, j]
            match = home == parent[:, None]
            if not np.all(match.any(axis=1) | (np.abs(w) < 1e-9)):
                raise MeshError("expected every corner of a cover face inside its original face")
            # a parent triangle may name a vertex more than once (an original vertex: [i, i, i])
            first = np.argmax(match, axis=1)
            np.add.at(weights, (np.arange(bare.size), first), np.where(match.any(axis=1), w, 0.0) / 3.0)
    weights /= weights.sum(axis=1, keepdims=True)
    if parent_map.smooth:
        nrm = np.asarray(normals, dtype=np.float64)
        centres = pn_points(v[: len(nrm)], nrm, home, weights)  # the original vertices come first
    else:
        centres = v[f[bare]].mean(axis=1)
    n = len(v)
    c = n + np.arange(bare.size)
    a, b, d = f[bare, 0], f[bare, 1], f[bare, 2]
    out = f.copy()
    out[bare] = np.stack([a, b, c], axis=1)
    new_faces = np.concatenate([np.stack([b, d, c], axis=1), np.stack([d, a, c], axis=1)])
    pm = ParentMap(np.concatenate([parent_map.triangles, home]), np.concatenate([parent_map.weights, weights]),
                   parent_map.smooth, np.concatenate([parent_map.face_origin, origin, origin]))
    return (np.concatenate([v, centres]), np.concatenate([out, new_faces]), pm,
            np.concatenate([cover, np.ones(2 * bare.size, dtype=bool)]))
