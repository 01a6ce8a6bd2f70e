"""How much of the jaw's motion each vertex of the mouth's rigid parts takes.

Upper teeth and gums sit on the maxilla (the skull), lower teeth, lower gums and the tongue on
the mandible: their jaw weights are 0 and 1. Many heads model the gums and the tongue as one
closed piece (the ICT-FaceKit head does: the palate runs back into the tongue, and the upper
gums join the lower behind the last molars). Split between the two bones by vertex, the
triangles joining the halves would stretch from the palate to the floor of the mouth as the jaw
opens: long spikes across the open mouth. Where such triangles exist, the weight steps from 0
to 1 across them; here it is spread smoothly over the piece's surface near the seam
(``SEAM_REACH``), so the join stretches as one sheet, as the soft tissue there does, while
everything farther from the seam (the tongue's tip) and the gums where they hold their teeth
(``ON_TEETH``) keep 0 or 1.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["ON_TEETH", "RIGID_ON_JAW", "SEAM_REACH", "mouth_part_jaw_weights"]

RIGID_ON_JAW: Mapping[str, float] = {"teeth_upper": 0.0, "gums_upper": 0.0, "teeth_lower": 1.0,
                                     "gums_lower": 1.0, "tongue": 1.0}
"""The mouth's rigid parts and the jaw's share of their motion, away from any seam."""

SEAM_REACH = 0.2
"""How far (eye distances) from a seam between a piece's upper and lower vertices the jaw's
weight is spread over the piece."""

ON_TEETH = 0.05
"""Gum vertices this near (eye distances) a tooth of their row keep their row's share."""

_ITERATIONS = 60


def mouth_part_jaw_weights(vertices: np.ndarray, faces: np.ndarray, parts: Mapping[str, np.ndarray],
                           eye_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices (k,) int64, weights (k,) in [0, 1]): every vertex of the ``RIGID_ON_JAW`` parts
    present and the jaw's share of its motion: 0 or 1 by its part, spread smoothly near a seam
    where triangles join vertices of a 0-part to vertices of a 1-part."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    w = np.full(n, np.nan)
    for name, share in RIGID_ON_JAW.items():
        if name in parts and len(parts[name]):
            w[np.asarray(parts[name], dtype=np.int64)] = share
    member = np.isfinite(w)
    idx = np.flatnonzero(member)
    if idx.size == 0:
        return idx, np.zeros(0)
    inside = f[member[f].all(axis=1)]
    fw = w[inside]
    seam_faces = inside[(fw.max(axis=1) - fw.min(axis=1)) > 0.5]
    if len(seam_faces) == 0:
        return idx, w[idx]
    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree

    seam = np.unique(seam_faces)
    reach = SEAM_REACH * float(eye_distance)
    to_seam = np.full(n, np.inf)
    to_seam[idx] = cKDTree(v[seam]).query(v[idx], distance_upper_bound=reach)[0]
    free = np.isfinite(to_seam)
    # the gums stay on their teeth where they hold them, but for the seam's own neighbourhood
    # (behind the last molars, where the two rows' gums join)
    hold = ON_TEETH * float(eye_distance)
    for gums, teeth in (("gums_upper", "teeth_upper"), ("gums_lower", "teeth_lower")):
        if gums in parts and teeth in parts and len(parts[gums]) and len(parts[teeth]):
            g = np.asarray(parts[gums], dtype=np.int64)
            near, _ = cKDTree(v[np.asarray(parts[teeth], dtype=np.int64)]).query(v[g], distance_upper_bound=hold)
            free[g[np.isfinite(near) & (to_seam[g] > 2.0 * hold)]] = False
    # the uniform graph Laplacian over the piece's own edges, relaxed on the vertices near the
    # seam with the rest held at their part's share
    e = np.concatenate([inside[:, [0, 1]], inside[:, [1, 2]], inside[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    x = np.where(member, w, 0.0)
    for _ in range(_ITERATIONS):
        avg = np.divide(adj @ x, deg, out=x.copy(), where=deg > 0)
        x = np.where(free, avg, x)
    return idx, np.clip(x[idx], 0.0, 1.0)
