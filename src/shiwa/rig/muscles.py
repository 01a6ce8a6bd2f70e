"""Waters vector muscles, placed from landmarks and precomputed into sparse displacement fields.

Waters (1987) models a muscle of expression by where it acts on the skin, not by its anatomy:

- a **linear** muscle has an attachment ``A`` (on bone) and an insertion ``I`` (in the skin);
  a skin point ``p`` within the cone of half-angle ``cone`` about ``I - A`` and within the
  falloff radius ``r_f`` of ``A`` moves toward ``A`` by ``k * angular(α) * radial(D)``, with
  ``α`` the angle between ``p - A`` and ``I - A`` and ``D = |p - A|``. ``radial`` rises from 0
  at the attachment to 1 at ``r_s = |I - A|`` and falls back to 0 at ``r_f``;
- a **sphincter** (orbicularis oris, orbicularis oculi) pulls the skin toward its centre with an
  elliptical falloff about the centre (semi-axes along the face's X and Y);
- the **frontalis** is a sheet (``SheetMuscle``): its four parts share one smooth lift of the
  brows that decays to zero at the hairline, so the forehead compresses between.

Here every falloff is a C1 raised cosine that reaches exactly zero, so each muscle's support is
compact (the frontalis leaves the chin exactly still), and the motion is kept on the skin by
projecting it onto the local tangent plane of the muscle's insertion (plus an optional bulge
along that normal). At build time each muscle becomes a ``MuscleField``: the displacement of
the vertices it moves at activation 1, in metres. At run time a muscle costs one sparse axpy;
fields are summed on the rest mesh, so their order never matters.

Magnitudes at full activation (``k``, metres) follow measured facial motion: the frontalis
lifts the brows about 8.5 mm, the corrugator pulls the inner brow about 6 mm in and down, the
zygomaticus major pulls the mouth corner about 10 mm up and out, the others move the skin 4 to
7 mm.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..errors import MeshError
from ..runtime.actuators import MUSCLES
from ..runtime.fields import MuscleField
from .falloff import raised_cos as _raised_cos
from .falloff import smoother as _smoother
from .mouth_line import below_mouth_line, lip_region, short_of_line

__all__ = [
    "LinearMuscle",
    "SphincterMuscle",
    "SheetMuscle",
    "OrbicularisOculi",
    "orbicularis_oculi_displacement",
    "sheet_displacement",
    "place_muscles",
    "muscle_fields",
    "linear_displacement",
    "sphincter_displacement",
    "below_mouth_line",
    "as_field",
]

CORNER_BAND = 0.25
"""Eye distances: the width of the step between the upper and the lower lip's sides at the
mouth corners (``below_mouth_line``'s ``corner_band``), where the lips are one sheet."""

ONTO_SKIN_NEIGHBOURS = 24
"""How many rest vertices' tangent planes a moved vertex is put back onto (``_onto_skin``)."""

ONTO_SKIN_CAP = 0.2
"""``_onto_skin``'s correction, softly capped at this share of the step it corrects."""

NEGLIGIBLE = 1e-7
"""Displacements under this (metres, at activation 1) are dropped from a field's support."""


@dataclass(frozen=True, eq=False)
class LinearMuscle:
    """A Waters linear muscle (rig frame, metres). ``cone`` is the half-angle in radians,
    ``r_falloff`` how far past the insertion the influence reaches, ``k`` the skin motion at
    the insertion at activation 1, ``bulge`` motion along the insertion's normal,
    ``lip`` "upper" / "lower" / None: confine the muscle to that side of the mouth line;
    ``onto_skin_cap``: the slide's correction back onto the skin, capped at this share of the
    step (``_onto_skin``)."""

    name: str
    attachment: np.ndarray
    insertion: np.ndarray
    cone: float
    r_falloff: float
    k: float
    bulge: float = 0.0
    lip: str | None = None
    onto_skin_cap: float = ONTO_SKIN_CAP


@dataclass(frozen=True, eq=False)
class SphincterMuscle:
    """A Waters sphincter: ``centre``, semi-axes ``(a_x, a_y)`` in the face plane (m), ``k``
    the largest pull toward the centre, ``push`` motion along the face's forward axis at
    the centre (lip pucker), ``inner`` the fraction of the semi-axes inside which the skin
    stays still (the eyelids inside the orbicularis oculi's orbital ring). ``lid_lift`` (m):
    the lower lid, inside that still part, rises this much on the sphere about ``ball`` (the
    eyeball's centre), so it stays on the eye: the pars palpebralis narrowing the eye from
    below, as in a smile."""

    name: str
    centre: np.ndarray
    semi_axes: tuple[float, float]
    k: float
    push: float = 0.0
    inner: float = 0.0
    ball: np.ndarray | None = None
    lid_lift: float = 0.0


@dataclass(frozen=True, eq=False)
class OrbicularisOculi:
    """The orbicularis oculi of one eye, one of its two parts (rig frame, metres).

    ``centre`` the eye's midpoint (between its corners), ``width`` the corners' distance,
    ``sign`` +1 for the subject's left (+X), -1 for the right, ``ball`` the eyeball's centre,
    ``k`` the largest skin motion at activation 1 (m):

    - ``part="orbital"`` (AU6, cheek raiser): the ring round the orbit gathers the skin toward
      the eye: the cheek below rises (and bunches forward) over a broad area reaching down to
      the cheekbone and out past the eye's outer corner, the brow above is drawn down a little
      (``brow`` of ``k``); the lids inside stay, but the lower lid is turned up ``lid_lift``
      on the eyeball;
    - ``part="palpebral"`` (AU7, lid tightener): the lid part narrows the eye from below: the
      lower lid and the skin just under it rise and are drawn toward the inner corner, where
      the muscle is anchored (the medial palpebral ligament); the lid margin turned on the
      eyeball, so it stays on the eye; the upper lid stays.
    """

    name: str
    part: str
    centre: np.ndarray
    width: float
    sign: float
    ball: np.ndarray
    k: float
    brow: float = 0.0
    lid_lift: float = 0.0


@dataclass(frozen=True, eq=False)
class SheetMuscle:
    """One of the frontalis' four parts: a sheet that lifts the brow and the skin above it.

    The frontalis is a broad sheet running from the galea (at the hairline) down into the
    brows, so it is not placed as a Waters cone: its lift is ``k * lift(y) * lateral(|x|)`` along
    the skin's tangent toward +Y, with

    - ``lift`` 1 on the brow line ``brow_y(x)`` (piecewise linear through ``brow`` ``(3, 2)``:
      the inner, mid and outer brow as (|x|, y)), decaying smoothly and monotonically (a C2
      step) to 0 at ``top`` (y of the hairline, where the galea holds the skin: the forehead
      between compresses), and falling to 0 ``below`` metres under the brow line;
    - ``lateral`` 1 out to ``reach[0]`` (|x|), 0 from ``reach[1]``; ``back`` the z behind which
      nothing moves (the temples' sides), faded over ``0.5 * back_ramp``..``back_ramp``;
    - a partition of that one field among the four parts: left / right cross-fade over
      ``|x| < midline``, inner / outer over ``split = (x_inner, x_outer)``, so that the four
      parts at activation 1 sum to one smooth lift with no seam, hump or rim.

    ``sign`` is +1 for the subject's left (+X), -1 for the right; ``part`` "inner" or "outer".
    """

    name: str
    sign: float
    part: str
    brow: np.ndarray
    top: float
    below: float
    reach: tuple[float, float]
    split: tuple[float, float]
    midline: float
    back: float
    back_ramp: float
    k: float


def sheet_displacement(vertices: np.ndarray, normals: np.ndarray, muscle: SheetMuscle, *,
                       movable: np.ndarray) -> np.ndarray:
    """(V, 3) displacement (m) of one frontalis part at activation 1 (see ``SheetMuscle``):
    along the local tangent toward +Y, exactly zero above ``top``, below the brow band,
    beyond the lateral reach and behind ``back``, and on vertices not ``movable``."""
    m = muscle
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    ax = np.abs(x)
    bx, by = m.brow[:, 0], m.brow[:, 1]
    brow_y = np.interp(ax, bx, by)
    span = np.maximum(m.top - brow_y, 1e-6)
    above = 1.0 - _smoother((y - brow_y) / span)
    under = _smoother((y - brow_y + m.below) / m.below)
    lift = np.where(y >= brow_y, above, under)
    lateral = 1.0 - _smoother((ax - m.reach[0]) / (m.reach[1] - m.reach[0]))
    depth = _smoother((z - m.back) / m.back_ramp)
    xs = m.sign * x
    side = _smoother((xs + m.midline) / (2.0 * m.midline))
    inner = 1.0 - _smoother((xs - m.split[0]) / (m.split[1] - m.split[0]))
    share = inner if m.part == "inner" else 1.0 - inner
    weight = m.k * lift * lateral * depth * side * share * movable
    up = np.broadcast_to(np.array([0.0, 1.0, 0.0]), normals.shape)
    t = up - np.sum(up * normals, axis=1, keepdims=True) * normals
    length = np.linalg.norm(t, axis=1, keepdims=True)
    t = np.divide(t, length, out=np.zeros_like(t), where=length > 1e-9)
    return weight[:, None] * t


def _onto_skin(vertices: np.ndarray, normals: np.ndarray, disp: np.ndarray, movable: np.ndarray,
               tree=None, cap_share: float = ONTO_SKIN_CAP) -> np.ndarray:
    """``disp`` (V, 3) corrected so that moved vertices land back on the rest skin: a step along
    a tangent leaves a curved surface (the brow ridge, the cheek) by about ``|d|^2 / 2R``;
    each target is put back on the tangent planes of the rest vertices nearest to it
    (``ONTO_SKIN_NEIGHBOURS`` of them, weighted by how much farther than the nearest one each
    is, on the scale of half the step, and tapered to nothing at the farthest), so the correction varies smoothly where the nearest
    vertex jumps across a groove (the nose wing's, the brow's) and creases nothing; the
    correction is softly capped at ``cap_share`` of the step (``c / sqrt(1 + (|c| / cap)^2)``),
    so a target whose nearest skin is another surface is left nearly where the step put it. ``tree``:
    a ``cKDTree`` of ``vertices[movable]`` (built here when None)."""
    from scipy.spatial import cKDTree

    moved = np.flatnonzero(np.linalg.norm(disp, axis=1) > NEGLIGIBLE)
    skin = np.flatnonzero(movable)
    if moved.size == 0 or skin.size == 0:
        return disp
    target = vertices[moved] + disp[moved]
    tree = cKDTree(vertices[skin]) if tree is None else tree
    k = min(ONTO_SKIN_NEIGHBOURS, skin.size)
    dist, j = tree.query(target, k=k)
    dist, j = dist.reshape(len(moved), k), skin[j.reshape(len(moved), k)]
    scale = 0.5 * np.linalg.norm(disp[moved], axis=1, keepdims=True)
    # tapered to nothing at the farthest neighbour, so which of two equally far vertices the
    # query keeps never matters (a mirror-symmetric mesh keeps mirrored corrections)
    reach = np.maximum(dist[:, -1:] - dist[:, :1], 1e-12)
    w = np.exp(-(((dist - dist[:, :1]) / scale) ** 2)) * _raised_cos((dist - dist[:, :1]) / reach)
    w[:, 0] = np.maximum(w[:, 0], 1e-300)
    w /= w.sum(axis=1, keepdims=True)
    off = np.einsum("ikc,ikc->ik", target[:, None, :] - vertices[j], normals[j])
    target -= np.einsum("ik,ikc->ic", w * off, normals[j])
    out = disp.copy()
    # a correction far past the |d|^2 / 2R of a smooth surface means the nearest skin is
    # another surface (a nostril's far wall, the inside of the lip): softly capped there
    step = target - vertices[moved] - disp[moved]
    cap = np.maximum(cap_share * np.linalg.norm(disp[moved], axis=1, keepdims=True), 1e-30)
    step /= np.sqrt(1.0 + (np.linalg.norm(step, axis=1, keepdims=True) / cap) ** 2)
    target = vertices[moved] + disp[moved] + step
    out[moved] = target - vertices[moved]
    return out


def _plane_normal(vertices, normals, point, radius, movable) -> np.ndarray:
    """Unit normal of the plane fitted (least squares) to the skin around ``point``, facing
    where the vertex normals there face. Positions, not normals, set it, so a mirror-symmetric
    mesh gives mirrored planes whatever its triangulation."""
    d2 = np.sum((vertices - point) ** 2, axis=1)
    near = movable & (d2 < radius * radius)
    while near.sum() < 6 and near.sum() < movable.sum():
        radius *= 1.5  # grow the disc (not a nearest-k pick, whose ties break symmetry)
        near = movable & (d2 < radius * radius)
    pts = vertices[near]
    centred = pts - pts.mean(axis=0)
    n = np.linalg.eigh(centred.T @ centred)[1][:, 0]
    facing = normals[near].sum(axis=0)
    if n @ facing < 0:
        n = -n
    length = np.linalg.norm(n)
    return n / length if length > 0 else np.array([0.0, 0.0, 1.0])


def linear_displacement(vertices: np.ndarray, normals: np.ndarray, muscle: LinearMuscle, *, movable: np.ndarray,
                        lip_weight: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) displacement (m) of a Waters linear muscle at activation 1; exactly zero outside
    its cone and falloff radius, and on vertices not ``movable``."""
    a, i = muscle.attachment, muscle.insertion
    axis = i - a
    r_s = float(np.linalg.norm(axis))
    axis = axis / r_s
    r_f = r_s + muscle.r_falloff
    rel = vertices - a
    dist = np.linalg.norm(rel, axis=1)
    cos_alpha = np.divide(rel @ axis, dist, out=np.ones_like(dist), where=dist > 0)
    alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))
    angular = _raised_cos(alpha / muscle.cone)
    radial = np.where(dist < r_s, np.sin(0.5 * np.pi * np.clip(dist / r_s, 0.0, 1.0)),
                      _raised_cos((dist - r_s) / (r_f - r_s)))
    weight = angular * radial * movable
    if lip_weight is not None:
        weight = weight * lip_weight
    n = _plane_normal(vertices, normals, i, 0.3 * r_s, movable)
    pull = -rel
    pull -= (pull @ n)[:, None] * n
    length = np.linalg.norm(pull, axis=1)
    np.divide(pull, length[:, None], out=pull, where=length[:, None] > 0)
    out = (muscle.k * weight)[:, None] * pull
    if muscle.bulge:
        out += (muscle.bulge * weight)[:, None] * n
    return out


NO_OVERTAKE = 0.6
"""A sphincter's pull toward its centre grows, near the centre, at most this fraction as fast
as the distance to it (per semi-axis), so no skin is pulled past the centre."""


@lru_cache(maxsize=1)
def _ring_peak() -> float:
    """The peak of ``e cos^2(pi e / 2)`` over [0, 1] (about 0.26, near e = 0.4)."""
    s = np.linspace(0, 1, 20001)
    return float((s * _raised_cos(s)).max())


def _ring(e: np.ndarray) -> np.ndarray:
    """``e cos^2(pi e / 2)`` normalised to a peak of 1 (zero at the centre and at e = 1)."""
    return e * _raised_cos(e) / _ring_peak()


def sphincter_displacement(vertices: np.ndarray, normals: np.ndarray, muscle: SphincterMuscle, *,
                           movable: np.ndarray) -> np.ndarray:
    """(V, 3) displacement (m) of a Waters sphincter at activation 1 (elliptical falloff in the
    face plane, limited in depth to the skin in front of the centre)."""
    ax, ay = muscle.semi_axes
    rel = vertices - muscle.centre
    e = np.sqrt((rel[:, 0] / ax) ** 2 + (rel[:, 1] / ay) ** 2)
    depth = _raised_cos(np.clip(-rel[:, 2], 0.0, None) / max(ax, ay))
    weight = movable * depth * (e < 1.0)
    # toward the centre along the ellipse's own radius: (x / a_x, y / a_y) / e, a unit vector
    # in the ellipse's frame, so the pull grows smoothly from the centre (a pull straight at
    # the centre point turns with the direction there: a cone's tip, a crease down the lips'
    # midline)
    inward = np.zeros_like(rel)
    inward[:, 0] = -rel[:, 0] / ax
    inward[:, 1] = -rel[:, 1] / ay
    np.divide(inward, e[:, None], out=inward, where=e[:, None] > 0)
    e = np.minimum(e, 1.0)
    if muscle.inner > 0:
        # an orbital ring: still inside ``inner``, full from twice that, zero at the border
        lo, hi = muscle.inner, min(2.0 * muscle.inner, 0.8)
        s = np.clip((e - lo) / (hi - lo), 0.0, 1.0)
        ring = s * s * (3.0 - 2.0 * s) * _raised_cos((e - hi) / (1.0 - hi))
    else:
        ring = _ring(e)
    out = (muscle.k * weight * ring)[:, None] * inward
    if muscle.inner <= 0:
        # near the centre the pull grows as ``k e / peak``: where that outruns the distance to
        # the centre along an axis (k > peak * semi-axis) the skin there would pass through the
        # centre, the lips drawn to a point and through each other. Each axis' pull is capped
        # at NO_OVERTAKE of that, so the skin gathers toward the centre without overtaking it.
        for axis, a in ((0, ax), (1, ay)):
            out[:, axis] *= min(1.0, NO_OVERTAKE * _ring_peak() * a / muscle.k)
    if muscle.push:
        out[:, 2] += muscle.push * weight * _raised_cos(e)
    if muscle.lid_lift and muscle.ball is not None and muscle.inner > 0:
        out += _lower_lid_lift(vertices, muscle, e, weight)
    return out


def _ellipse(rel_x, rel_y, cx, cy, ax, ay) -> np.ndarray:
    return np.sqrt(((rel_x - cx) / ax) ** 2 + ((rel_y - cy) / ay) ** 2)


def _turn_on_ball(vertices, ball, lift) -> np.ndarray:
    """(V, 3): each vertex turned up about +X through ``ball`` by ``lift`` (V,) metres of arc,
    so it keeps its distance to the eyeball's centre."""
    rel = vertices - ball
    r = np.linalg.norm(rel, axis=1)
    theta = -lift / np.maximum(r, 1e-6)  # negative about +X turns the front up
    c, s_ = np.cos(theta), np.sin(theta)
    out = np.zeros_like(vertices)
    out[:, 1] = rel[:, 1] * c - rel[:, 2] * s_ - rel[:, 1]
    out[:, 2] = rel[:, 1] * s_ + rel[:, 2] * c - rel[:, 2]
    return out


def orbicularis_oculi_displacement(vertices: np.ndarray, muscle: OrbicularisOculi, *,
                                   movable: np.ndarray) -> np.ndarray:
    """(V, 3) displacement (m) of one part of the orbicularis oculi at activation 1 (see
    ``OrbicularisOculi``); exactly zero outside its compact support and on vertices not
    ``movable``. Placed in eye widths ``w`` about the eye's midpoint; ``x`` runs laterally."""
    m, w = muscle, muscle.width
    rel = vertices - m.centre
    x, y = m.sign * rel[:, 0] / w, rel[:, 1] / w
    depth = _raised_cos(np.clip(-rel[:, 2], 0.0, None) / (1.2 * w))  # the skin in front only
    front = (vertices[:, 2] > m.ball[2]).astype(np.float64)
    mov = movable * depth
    lid = _ellipse(x, y, 0.0, -0.02, 0.62, 0.32)  # the lids: inside 1
    out = np.zeros_like(vertices)
    if m.part == "orbital":
        # the cheek, out and down from the eye; the side of the nose stays
        cheek = _raised_cos((_ellipse(x, y, 0.55, -1.35, 1.35, 1.5) - 0.25) / 0.75) * _smoother((x + 0.3) / 0.5)
        # the lids stay (the lower one turned on the ball below), full from 1.6 lid radii
        outside = _smoother((lid - 1.0) / 1.3)
        below = 1.0 - _smoother(y / 0.5 + 0.5)
        up = np.array([0.0, 1.0, 0.4]) / np.linalg.norm([0.0, 1.0, 0.4])
        out += (m.k * cheek * outside * below * mov)[:, None] * up
        brow = _raised_cos((_ellipse(x, y, 0.2, 0.85, 1.4, 0.75) - 0.2) / 0.8) * (1.0 - below) * outside
        out[:, 1] -= m.brow * m.k * brow * mov
        lower = below * _raised_cos((lid - 0.6) / 0.6) * front
        out += _turn_on_ball(vertices, m.ball, m.lid_lift * lower * mov)
    else:
        zone = _raised_cos((_ellipse(x, y, -0.1, -0.55, 0.95, 0.75) - 0.2) / 0.8)
        below = 1.0 - _smoother(y / 0.3 + 0.5)  # 1 under the corners' line, 0 on the upper lid
        weight = m.k * zone * below * mov
        on_ball = _raised_cos((lid - 0.7) / 0.6) * front  # the lid margin: turned on the eye
        out[:, 0] = -m.sign * 0.75 * weight
        slide = np.zeros_like(vertices)
        slide[:, 1], slide[:, 2] = weight, 0.25 * weight
        out += (1.0 - on_ball)[:, None] * slide + _turn_on_ball(vertices, m.ball, weight * on_ball)
    return out


def _lower_lid_lift(vertices, muscle: SphincterMuscle, e, weight) -> np.ndarray:
    """(V, 3): the lower lid turned up about the eyeball's centre (a rotation about +X, so
    each lid vertex keeps its distance to the centre), by ``lid_lift`` at the margin, fading
    out toward the still part's border and toward the eye corners."""
    ax, ay = muscle.semi_axes
    rel_c = vertices - muscle.centre
    below = _smoother(-rel_c[:, 1] / (0.12 * ay))  # zero at the corners' level and above
    fade = 1.0 - _smoother((e / muscle.inner - 0.55) / 0.45)
    rel = vertices - muscle.ball
    r = np.linalg.norm(rel, axis=1)
    front = rel[:, 2] > 0
    w = weight * below * fade * front
    theta = -muscle.lid_lift * w / np.maximum(r, 1e-6)  # negative about +X turns the front up
    c, s_ = np.cos(theta), np.sin(theta)
    y = rel[:, 1] * c - rel[:, 2] * s_
    z = rel[:, 1] * s_ + rel[:, 2] * c
    out = np.zeros_like(vertices)
    out[:, 1] = y - rel[:, 1]
    out[:, 2] = z - rel[:, 2]
    return out


def place_muscles(landmarks: Mapping[str, np.ndarray]) -> tuple:
    """The rig's Waters muscles (the first 21 of ``actuators.MUSCLES``) placed from landmarks
    in the rig frame."""
    lm = {k: np.asarray(v, dtype=np.float64) for k, v in landmarks.items()}
    X, Y, Z = np.eye(3)
    eye = {s: 0.5 * (lm[f"eye_inner_{s}"] + lm[f"eye_outer_{s}"]) for s in ("left", "right")}
    d = float(np.linalg.norm(eye["left"] - eye["right"]))
    out: list = []
    for s, sign in (("left", 1.0), ("right", -1.0)):
        bi, bm, bo = lm[f"brow_inner_{s}"], lm[f"brow_mid_{s}"], lm[f"brow_outer_{s}"]
        ei, eo = lm[f"eye_inner_{s}"], lm[f"eye_outer_{s}"]
        ew = float(np.linalg.norm(eo - ei))
        corner = lm[f"mouth_{s}"]
        lateral = sign * X
        top = lm["forehead_top"][1]
        # the frontalis: one sheet over the whole brow, shared among its four parts
        brow = np.array([[0.0, bi[1]], [abs(bi[0]), bi[1]], [abs(bm[0]), bm[1]], [abs(bo[0]), bo[1]]])
        h = max(lm["forehead_top"][1] - bi[1], 0.3 * d)
        eye_y = 0.5 * (ei[1] + eo[1])
        for part in ("inner", "outer"):
            out.append(SheetMuscle(f"frontalis_{part}_{s}", sign, part, brow, bi[1] + 1.4 * h,
                                   0.55 * max(bi[1] - eye_y, 0.2 * d),
                                   (0.85 * abs(bo[0]), abs(bo[0]) + 0.4 * d),
                                   (abs(bi[0]), abs(bo[0])), 0.5 * abs(bi[0]),
                                   bo[2] - 0.5 * d, 0.3 * d, 0.0085))
        # the corrugator runs from the nasal end of the brow ridge out into the brow's skin and
        # pulls the inner brow in toward the midline and down (the vertical glabellar lines)
        ins = bi + 0.4 * (bm - bi)
        att = lm["glabella"] + lateral * 0.03 * d - Y * 0.05 * d
        # a wide cone and a long fall: the whole brow is drawn down and bunches forward, out
        # past its middle, as in ARKit's captures (a 45-degree cone over 0.35 eye distances
        # moved the inner third of the brow only)
        out.append(LinearMuscle(f"corrugator_{s}", att, ins, np.radians(60), 0.6 * d, 0.0075, bulge=0.003))
        # the orbital part only: the lids (inside ``inner``) stay on the eyeball; the ring lifts
        # the cheek toward the eye and draws the skin at the eye corner in (crow's feet)
        ball = lm.get(f"eye_center_{s}", eye[s] - Z * 0.25 * ew)
        out.append(OrbicularisOculi(f"orbicularis_oculi_{s}", "orbital", eye[s], ew, sign, ball, 0.0055,
                                    brow=0.2, lid_lift=0.0015))
        out.append(OrbicularisOculi(f"orbicularis_oculi_palpebral_{s}", "palpebral", eye[s], ew, sign, ball,
                                    0.0033))
        # a broad cone and fall (the upper lip rises as a whole, the skin beside the nose wing
        # with it, as the captures of AU10 show; a narrow one lifted a strip of lip)
        att = 0.6 * ei + 0.4 * eye[s] - Y * 0.3 * d
        ins = 0.55 * lm["upper_lip"] + 0.45 * corner + Y * 0.03 * d
        # (a fall of 0.3 eye distances creased the built-in "medium" head's upper lip inside,
        # at the midline: AU9 0 / 12, disgust 0 / 14). Its slide is kept on the skin at half
        # the usual cap: across the groove at the nose wing's base the nearest skin is the
        # wing, and a larger correction toward it creased the canonical face there (one edge
        # at 31 degrees in AU10, mouthUpperUp and noseSneer)
        out.append(LinearMuscle(f"levator_labii_superioris_{s}", att, ins, np.radians(30), 0.2 * d, 0.007,
                                lip="upper", onto_skin_cap=0.5 * ONTO_SKIN_CAP))
        att = eo + lateral * 0.25 * d - Y * 0.45 * d
        # a broad cone: the whole cheek mass rides up with the corner (a narrow one creases the
        # cheek along the muscle's line), and a long fall past the corner into the lips and the
        # chin, which are drawn along (a short one creased the skin under the corner); no bulge:
        # the cheek bunches under the eye by the orbital orbicularis
        out.append(LinearMuscle(f"zygomaticus_major_{s}", att, corner, np.radians(38), 0.75 * d, 0.010))
        att = corner + lateral * 1.0 * d - Z * 0.35 * d
        out.append(LinearMuscle(f"risorius_{s}", att, corner, np.radians(30), 0.25 * d, 0.007))
        # drawn over a long fall past the corner (the lips and the cheek beside go down with it)
        # rather than a high peak at the corner, which creased the skin just under it
        att = corner + lateral * 0.2 * d - Y * 0.65 * d
        # (a 40-degree cone over 0.7 eye distances at 4.5 mm: the cheek beside the chin goes
        # down with the corner; 25 degrees over 0.5 at 5.5 mm creased the skin under the corner)
        out.append(LinearMuscle(f"depressor_anguli_oris_{s}", att, corner, np.radians(40), 0.7 * d, 0.0045))
    glabella, nose = lm["glabella"], lm["nose_tip"]
    out.append(LinearMuscle("procerus", glabella + 0.45 * (nose - glabella), glabella + Y * 0.3 * d,
                            np.radians(40), 0.3 * d, 0.006))
    mouth = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    half = 0.5 * abs(lm["mouth_left"][0] - lm["mouth_right"][0])
    gap = abs(lm["upper_lip"][1] - lm["lower_lip"][1])
    # the ring reaches past the lips' own size (1.7 half-widths, 0.2 eye distances above and
    # below): the lips tighten with the skin round them (1.35 and 0.1 creased the built-in head)
    out.append(SphincterMuscle("orbicularis_oris", mouth, (1.7 * half, 1.0 * gap + 0.2 * d), 0.004, push=0.004))
    ins = 0.5 * (lm["lower_lip"] + lm["chin"])
    # a wide cone and a long fall, the chin's whole pad pushed up (a 35-degree cone over 0.3 eye
    # distances at 9 mm raised a ridge under the lower lip and deepened the groove below it)
    out.append(LinearMuscle("mentalis", lm["lower_lip"] + Y * 0.3 * d, ins, np.radians(50), 0.5 * d, 0.0075,
                            bulge=0.005, lip="lower"))
    order = {n: k for k, n in enumerate(MUSCLES)}
    return tuple(sorted(out, key=lambda m: order[m.name]))


def muscle_fields(vertices: np.ndarray, normals: np.ndarray, landmarks: Mapping[str, np.ndarray], *,
                  movable: np.ndarray | None = None, scale: float = 1.0,
                  lower_lip: np.ndarray | None = None) -> tuple[MuscleField, ...]:
    """Every muscle's and lip action's sparse ``MuscleField`` on a mesh in the rig frame, in
    ``MUSCLES`` order (the skeleton-following fields are ``shiwa.rig.follow``'s).

    Parameters
    ----------
    vertices, normals : (V, 3) rest positions (m) and unit vertex normals, rig frame
    landmarks : name -> (3,) rig frame (the required names)
    movable : (V,) bool, vertices muscles may move (eyeballs excluded); default all
    scale : multiplies every magnitude (1 = the adult values of the module docstring)
    lower_lip : optional (V,) in [0, 1], which lip a vertex is on (1 the lower;
        ``skinning.lower_lip_side``, which parts the lips where the surface parts them, as the
        jaw's weights do). Around the lips it takes
        the place of the mouth line's parabola (``below_mouth_line``), which on a head whose
        lower lip rises above that line put its top with the upper lip
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if v.shape != n.shape or v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"expected (V, 3) vertices and normals of one shape, got {v.shape} and {n.shape}")
    mov = np.ones(len(v), dtype=bool) if movable is None else np.asarray(movable, dtype=bool)
    eye = {s: 0.5 * (landmarks[f"eye_inner_{s}"] + landmarks[f"eye_outer_{s}"]) for s in ("left", "right")}
    d = float(np.linalg.norm(eye["left"] - eye["right"]))
    below = below_mouth_line(v, landmarks, band=0.04 * d, corner_band=CORNER_BAND * d)
    sharp = below_mouth_line(v, landmarks, band=0.04 * d)
    region = lip_region(v, landmarks, d)
    if lower_lip is not None:
        side = np.clip(np.asarray(lower_lip, dtype=np.float64), 0.0, 1.0)
        if side.shape != (len(v),):
            raise MeshError(f"expected lower_lip as ({len(v)},) weights, got shape {side.shape}")
        below = region * side + (1.0 - region) * below
        sharp = region * side + (1.0 - region) * sharp
    masks = {"upper": 1.0 - region * below, "lower": 1.0 - region * (1.0 - below)}
    from scipy.spatial import cKDTree

    tree = cKDTree(v[mov]) if mov.any() else None
    fields = []
    for m in place_muscles(landmarks):
        if isinstance(m, LinearMuscle):
            lip = None if m.lip is None else masks[m.lip]
            # the pull slides on the skin (kept on the rest surface, so a pull across a curved
            # cheek neither dents nor lifts it; not on the lips, whose nearest skin may be the
            # other lip); the bulge is added on top
            flat = replace(m, bulge=0.0)
            slide = linear_displacement(v, n, flat, movable=mov, lip_weight=lip)
            disp = slide + (_onto_skin(v, n, slide, mov, tree, m.onto_skin_cap) - slide) * (1.0 - region)[:, None]
            if m.bulge:
                disp += linear_displacement(v, n, m, movable=mov, lip_weight=lip) - slide
            if m.lip is not None:
                disp = short_of_line(disp, v, landmarks, m.lip, region * (below if m.lip == "lower" else 1.0 - below))
        elif isinstance(m, OrbicularisOculi):
            disp = orbicularis_oculi_displacement(v, m, movable=mov)
        elif isinstance(m, SheetMuscle):
            disp = _onto_skin(v, n, sheet_displacement(v, n, m, movable=mov), mov, tree)
        else:
            disp = sphincter_displacement(v, n, m, movable=mov)
        fields.append(as_field(m.name, disp * scale))
    from .lips import lip_fields

    # the lips' own actions are placed in eye distances already (no ``scale``)
    for name, disp in lip_fields(v, n, landmarks, mov, masks, tree, below=sharp).items():
        fields.append(as_field(name, disp))
    order = {name: k for k, name in enumerate(MUSCLES)}
    return tuple(sorted(fields, key=lambda f: order[f.name]))


def as_field(name: str, disp: np.ndarray) -> MuscleField:
    """A sparse ``MuscleField`` from a dense (V, 3) displacement (m): the vertices moved more
    than ``NEGLIGIBLE``."""
    idx = np.flatnonzero(np.linalg.norm(disp, axis=1) > NEGLIGIBLE)
    return MuscleField(name, idx.astype(np.int64), np.ascontiguousarray(disp[idx], dtype=np.float64))
