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
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import MeshError

__all__ = ["find_mouth_cover", "cover_vertices"]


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
