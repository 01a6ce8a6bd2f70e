"""The rig's skeleton: jaw, eyes and upper eyelids as joints, with smooth skin weights.

Rotations are not linear morphs, so these actuators drive joints (glTF skinning):

- ``jaw`` opens the mouth by rotating about the hinge axis (+X through the midpoint of
  ``jaw_hinge_left/right``, estimated from the face when absent) by up to ``JAW_OPEN`` rad.
  The lower lip, chin and jaw follow; the upper lip and everything above do not; the weights
  change smoothly across the cheeks toward the hinge and fade under the jaw into the neck.
  Whatever their source (derived here, or the mesh's own ``jaw_weight``), they are zero
  behind the hinge plane (ears, the neck behind the jaw, the nape) and on the throat.
- ``eyelid_*`` close the upper lid by rotating it about the eye centre (+X axis), so the lid
  stays on a sphere around the eyeball. The lid margin rotates fully; the weight fades toward
  the lid crease and the eye corners. With ``lid_margin_upper_*`` / ``lid_margin_lower_*``
  parts the angle brings the upper margin onto the lower one in the middle of the eye. On meshes without eyeball / lid parts (eyes covered
  by skin, e.g. the canonical face), the lid region is taken from the eye landmarks and the
  closure angle is smaller; the eye's skin then sweeps down over itself: a rough closure.
- ``levator_palpebrae_*`` raise the upper lid by rotating the same lid joint the other way
  (``LID_RAISE``; ``LID_RAISE_COVERED`` on covered eyes), for wide-open eyes.
- ``eye_look_*`` rotate the eyeball parts about the eye centres (no effect without them).
- ``head`` is the root; every vertex not otherwise weighted follows it with weight 1.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..runtime.actuators import JOINTS
from .mouth_line import below_mouth_line
from ..runtime.fields import JointDrive, Skeleton
from .landmarks import eye_distance

__all__ = ["JAW_OPEN", "GAZE_HORIZONTAL", "GAZE_VERTICAL", "pivots_from_landmarks", "build_skeleton", "lip_sides", "lower_lip_side"]

JAW_OPEN = 0.3
"""Jaw rotation at activation 1, radians (about 17 degrees: a wide-open mouth)."""
GAZE_HORIZONTAL = 0.5
"""Eye rotation for eye_look_in / eye_look_out at 1, radians."""
GAZE_VERTICAL = 0.4
"""Eye rotation for eye_look_up / eye_look_down at 1, radians."""
JAW_SMOOTHING = 0.15
"""Width (in eye distances) of the surface blur of the jaw's skin weights (``_surface_smoothing``)."""
JAW_SMOOTHING_CHIN = 0.6
"""The same under the chin, below the mouth."""
LIP_RAMP = 1.0
"""The share of each half-lip, from the corner, over which a lip part's jaw weight is eased (the upper
lip's up from 0, the lower lip's down from 1) to meet the other's at the corner."""
LIP_BORDER = 0.1
"""Eye distances past a lip part's border over which the lip's jaw weight meets the skin's."""
NECK_BORDER = 0.05
"""How far (eye distances) above the mesh's lowest point the jaw's weight in the neck reaches zero."""
_NOT_SMOOTHED = ("eyeball", "teeth", "tongue", "gums", "lash", "shell")
LID_BELOW = 0.0
"""Where the covered-eye lid weight starts, below the line through the eye corners (in units of
``0.12`` eye widths): 0, the upper lid's weight rises from that line (the lower lid, below
it, stays; a weight reaching under the line turned the lower lid down into the eye)."""
LID_FULL_COVERED = 0.12
"""Across a covered-eye lid (no lid parts), the weight is full over the middle of the eye out
to |x - middle| / half width = this and falls to nothing just past the corners: a lid full over
its middle half dipped into a notch there as it closed, the skin above following it; one that
falls from the very middle leaves the lashes near the corners behind (the ICT head's blink)."""
LID_CLOSE_COVERED = 0.45
"""Lid closure angle (rad) on meshes whose eyes are covered (no lid parts) and have no eyeball
part under the lid (an eye of skin alone, as on the MediaPipe canonical face)."""
LID_CLOSE_OVER_EYEBALL = 0.6
"""Lid closure angle (rad) on meshes with no lid parts whose lid skin runs over an eyeball part
(``eyeball_left`` / ``eyeball_right``). Measured on the ICT-FaceKit head, whose lid margins
meet at 0.65 rad in the eye's middle: at 0.45 a slit of the eyeball stays bare at ``eyeBlink``
1 (13% of its front bare; the blink's size 0.61 of ICT's own), at 0.6 all but a sliver at the
outer corner is covered (4%; size 0.80) and no control creases the skin; at 0.65 the lid's fold
creases 2 edges."""
LID_RAISE = 0.2
"""Upper-lid raise (``levator_palpebrae_*`` at 1), radians about the eye centre (about 11
degrees: the margin rises ~2.5 mm and bares more sclera above the iris)."""
LID_RAISE_COVERED = 0.2
"""Upper-lid raise (rad) on meshes whose eyes are covered (no lid parts): as far as with lid
parts (``eyeWide`` on the ICT head is then 0.9 of its artists' own, from 0.4 at 0.1 rad)."""


def _smoothstep(x: np.ndarray) -> np.ndarray:
    s = np.clip(x, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def pivots_from_landmarks(landmarks: Mapping[str, np.ndarray], *, eye_radius: float | None = None) -> dict[str, np.ndarray]:
    """Joint pivots (rig frame, m): ``eye_left``/``eye_right`` (eyeball centres),
    ``jaw_hinge_left``/``jaw_hinge_right``, ``jaw`` (their midpoint) and ``head`` (the
    neck pivot). Given landmarks (``eye_center_*``, ``jaw_hinge_*``) are used; missing ones
    are estimated from the eye corners, the mouth and the chin."""
    lm = landmarks
    d = eye_distance(lm)
    out: dict[str, np.ndarray] = {}
    for s, sign in (("left", 1.0), ("right", -1.0)):
        key = f"eye_center_{s}"
        if key in lm:
            out[f"eye_{s}"] = np.asarray(lm[key], dtype=np.float64)
        else:
            mid = 0.5 * (lm[f"eye_inner_{s}"] + lm[f"eye_outer_{s}"])
            ew = float(np.linalg.norm(lm[f"eye_outer_{s}"] - lm[f"eye_inner_{s}"]))
            out[f"eye_{s}"] = mid - np.array([0.0, 0.0, 0.25 * ew])
        key = f"jaw_hinge_{s}"
        if key in lm:
            out[key] = np.asarray(lm[key], dtype=np.float64)
        else:
            eo = lm[f"eye_outer_{s}"]
            corner_y = 0.5 * (lm["mouth_left"][1] + lm["mouth_right"][1])
            eye_y = 0.5 * (lm["eye_outer_left"][1] + lm["eye_outer_right"][1])
            # the condyle sits in front of the ear, a little below the eye line, well behind
            # the outer eye corner
            out[key] = np.array([sign * 0.8 * d, eye_y + 0.3 * (corner_y - eye_y), eo[2] - 1.1 * d])
    out["jaw"] = 0.5 * (out["jaw_hinge_left"] + out["jaw_hinge_right"])
    out["head"] = out["jaw"] + np.array([0.0, -0.2 * d, -0.25 * d])
    return out


def _lip_sides(v: np.ndarray, faces: np.ndarray, lm, d: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Which lip each vertex near the mouth belongs to, by the way over the surface: ((V,) in
    [0, 1], 1 nearer the lower lip; (V,) bool, where that is known; (V,) in [0, 1], how far
    to trust it: 1 up to 0.6 ``d`` from the nearer lip, fading to 0 at ``d``).

    The geodesic distances (along the mesh's edges, up to ``d``) from the vertices at
    ``upper_lip`` and ``lower_lip`` part the lips where they part: the inner skin of the lower
    lip, and the floor of the mouth behind it, are nearer the lower lip however high they
    curl, the upper lip's inner skin and the palate nearer the upper one. The step across the
    parting is ``band`` wide."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    n = len(v)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) + 1e-12
    graph = coo_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    used = np.unique(faces)
    seeds = [int(used[np.argmin(np.linalg.norm(v[used] - lm[k], axis=1))]) for k in ("upper_lip", "lower_lip")]
    dist = dijkstra(graph, directed=False, indices=seeds, limit=d)
    # known where either lip is within reach: one out of reach is farther than d (the built-in
    # high head's lower lip, between the corners, is 6.6 cm from the upper lip's landmark round
    # the corners; taken for unknown, its middle went with the upper lip in the funnel)
    known = np.isfinite(dist).any(axis=0)
    gap = np.zeros(n)
    capped = np.minimum(dist[:, known], d)
    gap[known] = capped[0] - capped[1]
    near = np.full(n, np.inf)
    near[known] = dist[:, known].min(axis=0)
    return _smoothstep(gap / band + 0.5), known, 1.0 - _smoothstep((near - 0.6 * d) / (0.4 * d))


def lip_sides(vertices: np.ndarray, faces: np.ndarray, landmarks: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``_lip_sides`` with the rig's step (0.04 eye distances): (side, known, trust), each
    (V,), for ``lower_lip_side`` and ``build_skeleton`` to share (one geodesic search, about
    1 s on a 170 k-vertex head)."""
    v = np.asarray(vertices, dtype=np.float64)
    d = eye_distance(landmarks)
    return _lip_sides(v, np.asarray(faces, dtype=np.int64), landmarks, d, 0.04 * d)


def lower_lip_side(vertices: np.ndarray, landmarks: Mapping[str, np.ndarray], faces: np.ndarray | None = None,
                   *, sides: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(V,) in [0, 1]: which lip each vertex is on, 1 the lower. Between the corners the lips
    part where the surface parts, not at a height (``_lip_sides``: the inner skin of the lower
    lip is the lower lip's however high it curls); toward the corners, and without ``faces``,
    the mouth line's parabola (``mouth_line.below_mouth_line``), a step 0.04 eye distances wide.
    ``sides``: ``lip_sides(vertices, faces, landmarks)`` when already computed."""
    v = np.asarray(vertices, dtype=np.float64)
    lm = landmarks
    d = eye_distance(lm)
    cl, cr = lm["mouth_left"], lm["mouth_right"]
    half = 0.5 * abs(cl[0] - cr[0])
    lips = below_mouth_line(v, lm, band=0.04 * d)
    if faces is not None and len(faces):
        split, known, trust = lip_sides(v, faces, lm) if sides is None else sides
        # continuous at the reach, and toward the corners back to the mouth line (which the
        # cheeks' weights continue)
        trust = trust * (1.0 - _smoothstep((np.abs(v[:, 0] - 0.5 * (cl[0] + cr[0])) - 0.6 * half) / (0.4 * half)))
        lips = np.where(known, trust * split + (1.0 - trust) * lips, lips)
    return lips


def _jaw_weights(v: np.ndarray, lm, piv, d: float, faces: np.ndarray | None = None, sides=None) -> np.ndarray:
    hinge = piv["jaw"]
    cl, cr = lm["mouth_left"], lm["mouth_right"]
    half = 0.5 * abs(cl[0] - cr[0])
    hinge_x = max(0.5 * abs(piv["jaw_hinge_left"][0] - piv["jaw_hinge_right"][0]), 1.5 * half)
    corner_y = 0.5 * (cl[1] + cr[1])
    # an open jaw takes the lower lip's inner skin along and leaves the upper's
    lips = lower_lip_side(v, lm, faces, sides=sides)
    t = np.clip((np.abs(v[:, 0] - 0.5 * (cl[0] + cr[0])) - half) / (hinge_x - half), 0.0, 1.0)
    line = corner_y + t * (hinge[1] - 0.3 * d - corner_y)
    band = 0.04 * d + np.sqrt(t) * 0.4 * d
    cheeks = _smoothstep((line - v[:, 1]) / band + 0.5)
    w = np.where(t > 0.0, cheeks, lips)
    # under the jaw, fade into the neck: the mandible's lower border runs from the chin back
    # to the jaw angle below the hinge
    chin = lm["chin"]
    angle = np.array([0.0, hinge[1] - 1.1 * d, hinge[2] + 0.15 * d])
    f = np.clip((v[:, 2] - angle[2]) / (chin[2] - angle[2]), 0.0, 1.0)
    border = angle[1] + f * (chin[1] - angle[1])
    w *= _smoothstep((v[:, 1] - border) / (0.4 * d) + 1.0)
    return w * _jaw_region(v, lm, piv, d)


def _surface_smoothing(w: np.ndarray, v: np.ndarray, faces: np.ndarray, keep: np.ndarray, sigma: float,
                       cut: np.ndarray | None = None, fixed: np.ndarray | None = None) -> np.ndarray:
    """(V,) ``w`` diffused over the surface (heat flow for the time that blurs by a Gaussian of
    width ``sigma``, m) so that it varies slowly over the skin, whatever the mesh's density.

    One implicit step ``(M + t L) w' = M w`` with ``t = sigma^2 / 2``: ``L`` the cotangent
    Laplacian (negative cotangents clipped to 0, so the flow never overshoots [0, 1]) and ``M``
    the lumped (barycentric) vertex areas, over the faces whose three vertices are in ``keep``
    ((V,) bool); the other vertices keep their weights. An edge whose two ends ``cut`` ((V,)
    int, optional: 0 unlabelled, else a side) puts on two sides is left out: that is where
    the lips part, and the step stays a step."""
    from scipy.sparse import coo_matrix, diags
    from scipy.sparse.linalg import spsolve

    n = len(v)
    f = faces[keep[faces].all(axis=1)]
    if not len(f):
        return w
    rows, cols, vals = [], [], []
    area = np.zeros(n)
    p = v[f]
    double_area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    np.add.at(area, f.ravel(), np.repeat(double_area / 6.0, 3))
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]
        a, b = v[i] - v[o], v[j] - v[o]
        cot = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-30)
        c = 0.5 * np.clip(cot, 0.0, None)
        if cut is not None:
            c = c * ~((cut[i] > 0) & (cut[j] > 0) & (cut[i] != cut[j]))
        rows += [i, j]
        cols += [j, i]
        vals += [c, c]
    W = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    L = diags(np.asarray(W.sum(axis=1)).ravel()) - W
    used = np.zeros(n, dtype=bool)
    used[f] = True
    m = np.where(used, area, 1.0)
    A = (diags(m) + 0.5 * sigma ** 2 * L).tocsr()
    free = used if fixed is None else used & ~fixed
    out = w.astype(np.float64).copy()
    fi, pi = np.flatnonzero(free), np.flatnonzero(~free)
    rhs = m[fi] * w[fi] - A[fi][:, pi] @ w[pi]
    out[fi] = spsolve(A[fi][:, fi].tocsc(), rhs)
    return np.where(free, np.clip(out, 0.0, 1.0), w)


def _part_spread(v: np.ndarray, idx: np.ndarray, width: float) -> np.ndarray:
    """(V,) 1 on the part's vertices ``idx``, falling smoothly to 0 at ``width`` (m) from the
    nearest of them."""
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(v[idx]).query(v, distance_upper_bound=width)
    return np.where(np.isfinite(dist), _smoothstep(1.0 - 2.0 * np.minimum(dist, width) / width), 0.0)


def _mirror_mean(w: np.ndarray, v: np.ndarray, faces: np.ndarray, d: float) -> np.ndarray:
    """(V,) ``w`` made mirror-symmetric (about the rig frame's x = 0) where the mesh is: a
    vertex whose mirror image is a vertex (within ``1e-6 d``; of two there, as where the lips
    meet, the one whose normal mirrors its own) takes the mean of the two. The surface flow
    follows the triangulation, and a symmetric head is seldom triangulated symmetrically (the
    diagonals of its quads lean one way)."""
    from scipy.spatial import cKDTree

    flip = np.array([-1.0, 1.0, 1.0])
    tri = v[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-30)
    dist, j = cKDTree(v).query(v * flip, k=2)
    near = dist < 1e-6 * d
    facing = np.einsum("ikj,ij->ik", vn[j], vn * flip)
    pick = np.where(near[:, 1] & (facing[:, 1] > facing[:, 0]), 1, 0)
    rows = np.arange(len(v))
    pair = near[rows, pick]
    partner = j[rows, pick]
    out = w.copy()
    out[pair] = 0.5 * (w[pair] + w[partner[pair]])
    return out


def _jaw_region(v: np.ndarray, lm, piv, d: float) -> np.ndarray:
    """(V,) in [0, 1]: where the jaw may move the skin, and how much at most. Nothing behind
    the hinge follows the jaw (the ears, the neck behind the jaw, the nape, the back of the
    head): the factor is zero from ``0.2 d`` behind the hinge plane and rises smoothly to 1
    ``0.9 d`` in front of it, so the skin over the ramus shears over centimetres; and below the chin it fades
    into the neck: full ``0.4 d`` under the chin, reaching zero ``1.4 d`` under it or just above the mesh's
    lowest point, whichever is higher (so a neck cut short, where a body joins it, keeps its border still),
    but never less than ``0.8 d`` under it (the throat below stays put). The open jaw turns the chin's
    underside back into the neck; a neck whose weight fell within a few centimetres kinked there (the built-in
    head's under-chin creased 52 edges, bending up to 100 degrees further), a long fall tilts the throat
    instead."""
    hinge = piv["jaw"]
    behind = _smoothstep((v[:, 2] - (hinge[2] - 0.2 * d)) / (1.1 * d))
    chin_y = float(lm["chin"][1])
    zero = float(np.clip(v[:, 1].min() + NECK_BORDER * d, chin_y - 1.4 * d, chin_y - 0.8 * d))
    neck = _smoothstep((v[:, 1] - zero) / max(0.5 * d, chin_y - 0.4 * d - zero))
    return behind * neck


def _closure_angle(v: np.ndarray, centre: np.ndarray, mid_x: float, half: float, upper, lower) -> float | None:
    """The rotation (rad) bringing the upper lid margin onto the lower one, measured on the
    middle of the eye (elevations about the eye centre); None without margin parts."""
    if upper is None or lower is None or not len(upper) or not len(lower):
        return None
    out = []
    for idx in (upper, lower):
        rel = v[np.asarray(idx, dtype=np.int64)] - centre
        middle = np.abs(rel[:, 0] - (mid_x - centre[0])) < 0.3 * half
        rel = rel[middle] if middle.any() else rel
        out.append(float(np.median(np.arctan2(rel[:, 1], rel[:, 2]))))
    return float(np.clip(out[0] - out[1], 0.2, 1.4))


def _closure_profile(v: np.ndarray, centre: np.ndarray, x_inner: float, x_outer: float, upper, lower,
                     bins: int = 24):
    """(x (k,), angle (k,)): along the eye, the rotation (rad) that brings the upper lid margin
    down onto the lower one (elevations about the eye centre), smoothed, zero at the corners
    and beyond; None without margin parts."""
    if upper is None or lower is None or not len(upper) or not len(lower):
        return None
    lo_x, hi_x = sorted((float(x_inner), float(x_outer)))
    edges = np.linspace(lo_x, hi_x, bins + 1)
    mid = 0.5 * (edges[:-1] + edges[1:])
    elev = []
    for idx in (upper, lower):
        p = v[np.asarray(idx, dtype=np.int64)]
        rel = p - centre
        e = np.arctan2(rel[:, 1], rel[:, 2])
        k = np.clip(np.searchsorted(edges, p[:, 0]) - 1, 0, bins - 1)
        inside = (p[:, 0] >= lo_x) & (p[:, 0] <= hi_x)
        med = np.full(bins, np.nan)
        for b in range(bins):
            sel = inside & (k == b)
            if sel.any():
                med[b] = np.median(e[sel])
        elev.append(med)
    need = elev[0] - elev[1]
    ok = np.isfinite(need)
    if ok.sum() < 3:
        return None
    need = np.interp(mid, mid[ok], need[ok])
    need = np.convolve(np.pad(need, 1, mode="edge"), np.ones(3) / 3.0, mode="valid")
    x = np.concatenate([[lo_x], mid, [hi_x]])
    a = np.clip(np.concatenate([[0.0], need, [0.0]]), 0.0, None)
    return x, a


def _lid_weights(v: np.ndarray, lm, centre: np.ndarray, side: str, part: np.ndarray | None,
                 margins=(None, None), *, over_eyeball: bool = False) -> tuple[np.ndarray, float]:
    ei, eo = lm[f"eye_inner_{side}"], lm[f"eye_outer_{side}"]
    half = 0.5 * abs(eo[0] - ei[0])
    mid_x = 0.5 * (eo[0] + ei[0])
    q = np.abs(v[:, 0] - mid_x) / half
    horizontal = 1.0 - _smoothstep((q - 0.55) / 0.4)
    rel = v - centre
    elevation = np.arctan2(rel[:, 1], rel[:, 2])
    if part is not None and len(part):
        mask = np.zeros(len(v), dtype=bool)
        mask[part] = True
        front = mask & (rel[:, 2] > 0)
        e = elevation[front] if front.any() else elevation[mask]
        lo, hi = float(e.min()), float(e.max())
        span = max(hi - lo, 1e-6)
        vertical = 1.0 - _smoothstep((elevation - lo - 0.5 * span) / (0.5 * span))
        angle = _closure_angle(v, centre, mid_x, half, *margins)
        if angle is None:
            # close until the margin is about 20 degrees below the eye's axis
            angle = float(np.clip(lo + np.radians(20.0), 0.3, 1.3))
        else:
            # across the eye each column of the lid turns just as far as its margin needs to
            # meet the lower one, so the lid closes out to the corners instead of leaving the
            # sclera bare there
            need = _closure_profile(v, centre, ei[0], eo[0], *margins)
            if need is not None:
                # (the angle itself stays the middle's: a weight under 1 blends linearly
                # between rest and turned, which cuts the chord into the eyeball, so the middle
                # keeps weight 1; where a corner would need more it gets 1 as well)
                horizontal = np.clip(np.interp(v[:, 0], *need) / angle, 0.0, 1.0)
        w = mask * horizontal * vertical
        return w, angle
    corner_y = 0.5 * (ei[1] + eo[1])
    horizontal = 1.0 - _smoothstep((q - LID_FULL_COVERED) / (1.05 - LID_FULL_COVERED))
    h = max(float(lm[f"brow_mid_{side}"][1] - corner_y), 1e-6)
    ew = 2.0 * half
    above = 1.0 - _smoothstep((v[:, 1] - corner_y - 0.35 * h) / (0.4 * h))
    below = _smoothstep((v[:, 1] - corner_y) / (0.12 * ew) + LID_BELOW)
    front = _smoothstep(rel[:, 2] / (0.15 * ew))
    return horizontal * above * below * front, (LID_CLOSE_OVER_EYEBALL if over_eyeball else LID_CLOSE_COVERED)


def build_skeleton(vertices: np.ndarray, landmarks: Mapping[str, np.ndarray], *,
                   parts: Mapping[str, np.ndarray] | None = None,
                   eye_radius: float | None = None,
                   jaw_weight: np.ndarray | None = None,
                   faces: np.ndarray | None = None,
                   sides: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> tuple[Skeleton, tuple[JointDrive, ...]]:
    """The skeleton (``actuators.JOINTS``) and its drives for a mesh in the rig frame.

    Parameters
    ----------
    vertices : (V, 3) m, rig frame
    landmarks : rig frame; the required names, optionally ``eye_center_*``, ``jaw_hinge_*``
    parts : optional name -> vertex indices: ``eyeball_*`` (rotate with the eye joints),
        ``lid_upper_*`` (the lids), ``lips_upper`` / ``lips_lower``, ``teeth_lower``,
        ``tongue`` (follow the jaw), ``teeth_upper``
    jaw_weight : optional (V,) in [0, 1], the jaw's skin weight when the mesh knows it (the
        built-in head does, by construction); else it is derived from the landmarks (and,
        with ``faces``, between the mouth corners from the way over the surface to each lip,
        ``_lip_sides``, so the lips part where the mesh parts them)
    faces : optional (F, 3) int64, the mesh's triangles
    sides : optional ``lip_sides(vertices, faces, landmarks)``, when the caller has it
    """
    v = np.asarray(vertices, dtype=np.float64)
    parts = dict(parts or {})
    piv = pivots_from_landmarks(landmarks, eye_radius=eye_radius)
    d = eye_distance(landmarks)
    n = len(v)
    other = np.zeros((n, len(JOINTS)))
    if faces is not None and len(faces) and sides is None:
        sides = lip_sides(v, faces, landmarks)
    if jaw_weight is not None:
        jaw = np.clip(np.asarray(jaw_weight, dtype=np.float64), 0.0, 1.0).copy()
    else:
        jaw = _jaw_weights(v, landmarks, piv, d, None if faces is None else np.asarray(faces, dtype=np.int64), sides)
    if faces is not None and len(faces):
        # the weights vary slowly over the skin: a band of partial weight a centimetre wide
        # under the chin or at the lip corners shears the skin over itself as the jaw turns
        fc = np.asarray(faces, dtype=np.int64)
        keep = np.ones(n, dtype=bool)
        for name, idx in parts.items():
            if name.startswith(_NOT_SMOOTHED):
                keep[np.asarray(idx, dtype=np.int64)] = False
        # where the lips part (between the corners), the weights keep their step: the edges
        # joining the two lips' sides are left out of the flow
        split, known, trust = sides
        cx = 0.5 * float(landmarks["mouth_left"][0] + landmarks["mouth_right"][0])
        half_w = 0.5 * abs(float(landmarks["mouth_left"][0] - landmarks["mouth_right"][0]))
        parting = known & (trust > 0.5) & (np.abs(v[:, 0] - cx) < 0.8 * half_w)
        side = np.where(parting, np.where(split > 0.5, 1, 2), 0)
        # what the jaw leaves still stays still: above the nose tip, and the upper lip's
        # middle (the flow reaches these from the cheeks and the corners)
        still = (jaw == 0.0) & ((v[:, 1] > float(landmarks["nose_tip"][1]))
                                | ((v[:, 1] > float(landmarks["upper_lip"][1])) & (np.abs(v[:, 0] - cx) < 0.8 * half_w)))
        fine = _surface_smoothing(jaw, v, fc, keep, JAW_SMOOTHING * d, cut=side, fixed=still)
        # under the chin the jaw turns the skin back into the neck: there the weight must fall
        # over the whole submental skin (a fall over a centimetre overtakes itself and folds),
        # so it is blurred more below the mouth (not above: the lids keep clear of it)
        corner_y = 0.5 * float(landmarks["mouth_left"][1] + landmarks["mouth_right"][1])
        low = _smoothstep((corner_y - 0.3 * d - v[:, 1]) / (0.3 * d))
        # (the mandible itself keeps its full weight: the fall widens into the neck)
        wide = _surface_smoothing(jaw, v, fc, keep, JAW_SMOOTHING_CHIN * d, cut=side,
                                  fixed=still | ((jaw >= 1.0 - 1e-9) & (low > 0.0)))
        jaw = _mirror_mean(low * wide + (1.0 - low) * fine, v, fc, d)
        # the flow reaches everywhere: a trace of weight far from the jaw (the lids, the brow)
        # goes smoothly to nothing
        jaw *= _smoothstep(jaw / 0.05)
        jaw[jaw < 1e-4] = 0.0
    for name, value in (("teeth_upper", 0.0), ("teeth_lower", 1.0), ("tongue", 1.0)):
        if name in parts:
            jaw[np.asarray(parts[name], dtype=np.int64)] = value
    # the lips follow the jaw (lower) or stay (upper) fully in the middle, but toward the
    # corners, where upper and lower lip skin is one sheet, the weights meet smoothly (a step
    # there folds the corner over as the mouth opens), over the whole half-lip (over its outer
    # 0.3 the lower lip's line kept its full weight where the smoothed lip below it had 0.84 and
    # the line ran down into it: 8 creases on the built-in head's open jaw; over its outer half
    # the lower lip's inner skin creased where the ease began, 26 edges on the "high" head)
    cl, cr = landmarks["mouth_left"], landmarks["mouth_right"]
    half = 0.5 * abs(float(cl[0] - cr[0]))
    lip = _smoothstep((half - np.abs(v[:, 0] - 0.5 * float(cl[0] + cr[0]))) / (LIP_RAMP * half))
    for name, lower in (("lips_upper", False), ("lips_lower", True)):
        if name in parts and len(parts[name]):
            idx = np.asarray(parts[name], dtype=np.int64)
            target = np.maximum(jaw, lip) if lower else np.minimum(jaw, 1.0 - lip)
            # past the part's border the override fades out over LIP_BORDER eye distances (a
            # step there, 1 on the lip against 0.97 on the smoothed skin under it, folded the
            # built-in high head's half-millimetre triangles along the lower lip's border)
            share = _part_spread(v, idx, LIP_BORDER * d)
            other_lip = parts.get("lips_lower" if not lower else "lips_upper")
            if other_lip is not None:
                share[np.asarray(other_lip, dtype=np.int64)] = 0.0
            share[idx] = 1.0
            jaw += share * (target - jaw)
    # kept to the jaw's region, whatever the source (a neck or nape vertex a mesh's weights or
    # parts give the jaw by mistake does not swing with the mouth), and graded smoothly behind
    # the ramus, where the rotation moves the skin most
    jaw *= _jaw_region(v, landmarks, piv, d)
    other[:, JOINTS.index("jaw")] = jaw
    drives = [JointDrive("jaw", "jaw", np.array([1.0, 0.0, 0.0]), JAW_OPEN)]
    for s, sign in (("left", 1.0), ("right", -1.0)):
        lid, angle = _lid_weights(v, landmarks, piv[f"eye_{s}"], s, parts.get(f"lid_upper_{s}"),
                                  (parts.get(f"lid_margin_upper_{s}"), parts.get(f"lid_margin_lower_{s}")),
                                  over_eyeball=len(parts.get(f"eyeball_{s}", ())) > 0)
        col = JOINTS.index(f"lid_upper_{s}")
        other[:, col] = np.where(other.sum(axis=1) > 0, 0.0, lid)
        drives.append(JointDrive(f"eyelid_{s}", f"lid_upper_{s}", np.array([1.0, 0.0, 0.0]), angle))
        # the levator lifts the same lid the other way (its weights fade toward the crease,
        # so the lid folds up under it)
        raise_angle = LID_RAISE if parts.get(f"lid_upper_{s}") is not None else LID_RAISE_COVERED
        drives.append(JointDrive(f"levator_palpebrae_{s}", f"lid_upper_{s}", np.array([1.0, 0.0, 0.0]), -raise_angle))
        up_axis = np.array([0.0, 1.0, 0.0])
        x_axis = np.array([1.0, 0.0, 0.0])
        # the left eye looks out toward +X (rotation +angle about +Y); the right one toward -X
        drives.append(JointDrive(f"eye_look_in_{s}", f"eye_{s}", up_axis, -sign * GAZE_HORIZONTAL))
        drives.append(JointDrive(f"eye_look_out_{s}", f"eye_{s}", up_axis, sign * GAZE_HORIZONTAL))
        drives.append(JointDrive(f"eye_look_up_{s}", f"eye_{s}", x_axis, -GAZE_VERTICAL))
        drives.append(JointDrive(f"eye_look_down_{s}", f"eye_{s}", x_axis, GAZE_VERTICAL))
        if f"eyeball_{s}" in parts:
            idx = np.asarray(parts[f"eyeball_{s}"], dtype=np.int64)
            other[idx] = 0.0
            other[idx, JOINTS.index(f"eye_{s}")] = 1.0
    other[other < 1e-6] = 0.0
    other = np.minimum(other, 1.0)
    total = other.sum(axis=1)
    over = total > 1.0
    other[over] /= total[over, None]
    # at most one non-root influence per vertex (the regions do not overlap); slot 0 = head
    joints = np.zeros((n, 4), dtype=np.int64)
    weights = np.zeros((n, 4))
    k = np.argmax(other, axis=1)
    wk = other[np.arange(n), k]
    joints[:, 1] = np.where(wk > 0, k, 0)
    weights[:, 1] = wk
    weights[:, 0] = 1.0 - wk
    pivots = np.stack([piv["head"], piv["jaw"], piv["eye_left"], piv["eye_right"], piv["eye_left"], piv["eye_right"]])
    skeleton = Skeleton(JOINTS, (-1, 0, 0, 0, 0, 0), pivots, joints, weights)
    order = {a: i for i, a in enumerate(_drive_order())}
    return skeleton, tuple(sorted(drives, key=lambda dr: order[dr.actuator]))


def _drive_order():
    from ..runtime.actuators import JOINT_ACTUATORS

    return JOINT_ACTUATORS
