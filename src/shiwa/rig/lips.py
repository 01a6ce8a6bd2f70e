"""The lips' own actions and the cheeks: the parts of the orbicularis oris, the incisivus, the
buccinator, the depressor labii inferioris, and the mouth shifted sideways.

ARKit (ARFaceAnchor.BlendShapeLocation) names lip shapes that one sphincter pulling toward its
centre cannot make. They are the actions of the orbicularis oris' parts and its neighbours:

- **incisivus** (``mouthPucker``, AU18): the incisivi labii draw the corners toward the midline
  and push the closed lips forward: a Waters sphincter with a strong forward push;
- **orbicularis_oris_funnel** (``mouthFunnel``, AU22): the pars peripheralis everts the lips:
  forward like a pucker, less drawn in, and the two lips parted (upper up, lower down);
- **orbicularis_oris_roll_upper / _lower** (``mouthRoll*``, AU28): the pars marginalis curls the
  red lip in over the teeth: toward the mouth line and back;
- **orbicularis_oris_shrug_upper** (``mouthShrugUpper``): the upper lip pushed up as a whole
  (with the mentalis pushing from below);
- **orbicularis_oris_shrug_lower** (``mouthShrugLower``): the lower lip pushed up as a whole,
  the chin's skin below it carried up with it (the marginal orbicularis with the mentalis
  pushing from below): both sides' press as one field, so it is smooth across the midline;
- **depressor_labii_inferioris_*** (``mouthLowerDown*``, AU16): the lower lip drawn down and out;
- **buccinator_*** (``mouthDimple*``, AU14): the corner drawn straight back against the teeth;
- **cheek_puff** (``cheekPuff``): the cheeks blown out by air pressure (the buccinators
  relaxed): the cheek skin pushed out along its normal;
- **orbicularis_oris_press_*** (``mouthPress*``, one side of AU24): the lower lip pressed up
  against the upper one on one side, the corner and the chin's skin carried up with it (the
  marginal orbicularis with the mentalis pushing from below), fading across the midline, where
  each side gives half (the two sides together press the whole lip evenly: ``mouthShrugLower``);
- **mouth_shift_*** (``mouthLeft`` / ``mouthRight``): the closed mouth slid toward one side
  (that side's buccinator and risorius with the other side yielding), the lips as a whole,
  sliding round the dental arch.

Every field is a smooth, compact-support displacement (m, activation 1) placed from the
landmarks and scaled by the eye distance, so it holds on any head.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .falloff import raised_cos as _raised_cos
from .falloff import smoother as _smoother
from .mouth_line import below_mouth_line, line_distance
from .muscles import LinearMuscle, SphincterMuscle, linear_displacement, sphincter_displacement

__all__ = ["LIP_ACTIONS", "lip_fields", "mouth_frame"]

LIP_ACTIONS: tuple[str, ...] = (
    "incisivus",
    "orbicularis_oris_funnel",
    "orbicularis_oris_roll_upper",
    "orbicularis_oris_roll_lower",
    "orbicularis_oris_shrug_upper",
    "orbicularis_oris_shrug_lower",
    "depressor_labii_inferioris_left",
    "depressor_labii_inferioris_right",
    "buccinator_left",
    "buccinator_right",
    "cheek_puff",
    "mouth_shift_left",
    "mouth_shift_right",
    "orbicularis_oris_press_left",
    "orbicularis_oris_press_right",
)
"""The displacement fields this module places (``actuators.MUSCLES`` names)."""


ROLL_SHARE = 0.5
"""A lip roll draws the red lip toward the mouth line by this share of each point's height
above or below it."""
PRESS = 0.097
"""How far (eye distances) one side's press lifts the lower lip (``mouthPress*``)."""
SHRUG_LOWER = 0.14
"""How far (eye distances) the lower lip shrug lifts the lower lip and chin (``mouthShrugLower``:
ICT's own lifts them 9-11 mm)."""


def mouth_frame(lm: Mapping[str, np.ndarray]) -> tuple[np.ndarray, float, float, float]:
    """(centre (3,), half width, lip gap, eye distance d), metres: the mouth's centre is midway
    between ``upper_lip`` and ``lower_lip``, the half width half the corners' distance."""
    eye = {s: 0.5 * (lm[f"eye_inner_{s}"] + lm[f"eye_outer_{s}"]) for s in ("left", "right")}
    d = float(np.linalg.norm(eye["left"] - eye["right"]))
    centre = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    half = 0.5 * abs(float(lm["mouth_left"][0] - lm["mouth_right"][0]))
    gap = abs(float(lm["upper_lip"][1] - lm["lower_lip"][1]))
    return centre, half, gap, d


def _zone(v, centre, ax, ay, depth, core=0.0):
    """(V,) 1 inside the ellipse fraction ``core``, a raised cosine to 0 at the ellipse
    (semi-axes ax, ay in the face plane); faded over ``depth`` behind the centre."""
    rel = v - centre
    e = np.sqrt((rel[:, 0] / ax) ** 2 + (rel[:, 1] / ay) ** 2)
    w = _raised_cos((e - core) / (1.0 - core))
    return w * _raised_cos(np.clip(centre[2] - v[:, 2], 0.0, None) / depth)


def _round_mouth(v, mouth, d, direction):
    """(V, 3): ``direction`` (horizontal) turned round the dental arch: projected off the
    horizontal radius from a vertical axis ``0.6 d`` behind the mouth, so a sideways slide
    follows the curve of the teeth (set by positions only: mirror images on a mirrored mesh)."""
    radial = v - np.array([mouth[0], 0.0, mouth[2] - 0.6 * d])
    radial[:, 1] = 0.0
    radial /= np.maximum(np.linalg.norm(radial, axis=1), 1e-9)[:, None]
    return direction[None, :] - (radial @ direction)[:, None] * radial


def lip_fields(v: np.ndarray, n: np.ndarray, lm: Mapping[str, np.ndarray], movable: np.ndarray,
               masks: Mapping[str, np.ndarray], tree=None, below: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """name -> (V, 3) displacement (m, activation 1) of every ``LIP_ACTIONS`` field.

    ``v``, ``n``: (V, 3) rest vertices and unit normals (rig frame, m); ``movable`` (V,) bool;
    ``masks``: ``"upper"`` / ``"lower"`` (V,) lip-side weights as in ``muscles.muscle_fields``;
    ``below``: (V,) in [0, 1], 1 on the lower lip (default ``below_mouth_line`` with a step
    0.04 eye distances wide).
    """
    X, Y, Z = np.eye(3)
    mouth, half, gap, d = mouth_frame(lm)
    below = below_mouth_line(v, lm, band=0.04 * d) if below is None else below
    soft_below = below_mouth_line(v, lm, band=0.3 * d)  # across the lips and their neighbours
    mov = movable.astype(np.float64)
    ay = gap + 0.12 * d
    lips = _zone(v, mouth, 1.25 * half, ay, 0.45 * d, core=0.3) * mov
    out: dict[str, np.ndarray] = {}

    # pucker: the incisivi draw the corners in and push the lips forward (a Waters sphincter)
    # over a zone reaching the cheeks beside the corners and the skin above and below the lips,
    # which the pucker draws in with them (a zone of the lips' own size kept the cheeks still:
    # cosine 0.68 against ICT's mouthPucker, now 0.79)
    pucker = SphincterMuscle("incisivus", mouth, (2.0 * half, ay + 0.2 * d), 0.12 * d, push=0.22 * d)
    out["incisivus"] = sphincter_displacement(v, n, pucker, movable=movable)

    # funnel: forward, less drawn in, the lips parted about the mouth line
    funnel = SphincterMuscle("orbicularis_oris_funnel", mouth, (1.4 * half, ay + 0.05 * d), 0.06 * d,
                             push=0.2 * d)
    part = (1.0 - 2.0 * below) * lips
    out["orbicularis_oris_funnel"] = (sphincter_displacement(v, n, funnel, movable=movable)
                                      + (0.16 * d * part * _raised_cos(np.abs(v[:, 0] - mouth[0]) / (1.2 * half)))[:, None] * Y)

    # lip rolls: the red lip curled in, toward the mouth line and back
    red = _zone(v, mouth, 1.1 * half, gap + 0.05 * d, 0.4 * d, core=0.35) * mov
    upper, lower = red * (1.0 - below), red * below
    # each point curls toward the mouth line by a share of its height above or below it, so
    # no skin overtakes the line or the lip's edge (a lift of a fixed height, reached at half
    # the lip gap, folded the ICT head's lower lip over its own top), and back (as far as the
    # lip's own thickness: 0.17 eye distances back, as large as ICT's own rolls, took the ICT
    # head's upper lip through its teeth)
    h = line_distance(v, lm)
    out["orbicularis_oris_roll_upper"] = (upper * np.minimum(ROLL_SHARE * h, 0.1 * d))[:, None] * -Y + upper[:, None] * (-0.11 * d * Z)
    out["orbicularis_oris_roll_lower"] = (lower * np.minimum(ROLL_SHARE * h, 0.16 * d))[:, None] * Y + lower[:, None] * (-0.10 * d * Z)

    # upper lip shrug: the upper lip up as a whole
    out["orbicularis_oris_shrug_upper"] = (0.09 * d * lips * (1.0 - below))[:, None] * Y

    for s, sign in (("left", 1.0), ("right", -1.0)):
        corner, lateral = lm[f"mouth_{s}"], sign * X
        # lower lip depressor: from the jaw's edge below and beside the lip into the lower lip
        ins = lm["lower_lip"] + lateral * 0.45 * half
        att = ins + lateral * 0.2 * d - Y * 0.55 * d
        m = LinearMuscle(f"depressor_labii_inferioris_{s}", att, ins, np.radians(35), 0.25 * d, 0.12 * d)
        out[m.name] = linear_displacement(v, n, m, movable=movable, lip_weight=masks["lower"])
        # buccinator: from the molars' ridge, deep and behind, straight into the corner
        att = corner + lateral * 0.35 * d - Z * 0.7 * d + Y * 0.05 * d
        m = LinearMuscle(f"buccinator_{s}", att, corner, np.radians(30), 0.25 * d, 0.10 * d)
        out[m.name] = _buccinator(v, n, m, movable)
        # the mouth slid toward this side: the lips as a whole, fading into the cheeks
        # (a zone 2 half-widths wide, rounded from its middle: one with a flat top out to a
        # third of 1.7 creased the cheek where it fell away; at 2.4 it took the cheeks the
        # expression solver fits the head's pose on)
        shift = _zone(v, mouth, 2.0 * half, ay + 0.2 * d, 0.8 * d) * mov
        out[f"mouth_shift_{s}"] = (0.26 * d * shift)[:, None] * _round_mouth(v, mouth, d, lateral)
        # one side pressed: the lower lip, the corner and the chin below up and a little forward;
        # the sides' shares sum to 1 across the midline (no dip there when both press)
        side = _smoother(sign * (v[:, 0] - mouth[0]) / (0.7 * half) + 0.5)
        press = _zone(v, lm["lower_lip"] + lateral * 0.7 * half - Y * 0.15 * d, 1.3 * half, 0.5 * d, 0.5 * d,
                      core=0.3) * mov
        w = PRESS * d * press * side * (0.15 + 0.85 * soft_below)
        out[f"orbicularis_oris_press_{s}"] = w[:, None] * (np.array([0.0, 1.0, 0.55]) / np.hypot(1.0, 0.55))

    # the lower lip shrugged: the lower lip, the corners and the chin below up and a little
    # forward, as both sides pressed at once (one zone, smooth across the midline)
    # (over a zone taller than a press's, 0.8 eye distances: the chin goes up with the lip; the
    # upper lip takes 0.4 of it, so the lips' meeting line is not sheared)
    shrug = _zone(v, lm["lower_lip"] - Y * 0.15 * d, 2.0 * half, 0.8 * d, 0.5 * d, core=0.3) * mov
    w = SHRUG_LOWER * d * shrug * (0.4 + 0.6 * soft_below)
    out["orbicularis_oris_shrug_lower"] = w[:, None] * (np.array([0.0, 1.0, 0.55]) / np.hypot(1.0, 0.55))

    # the cheeks blown out: the mouth's walls (skin and the socket inside alike) pushed away
    # from a vertical axis behind the mouth, the lips forward a little
    puff = np.zeros(len(v))
    for s, sign in (("left", 1.0), ("right", -1.0)):
        c = lm[f"mouth_{s}"] + sign * X * 0.3 * d + Y * 0.1 * d
        puff += _zone(v, c, 0.6 * d, 0.6 * d, 1.0 * d)
    # the two joined smoothly (a maximum would put a kink, a crease down through both lips,
    # where the cheeks' slope meets the lips' plateau)
    # (the lips' share over a taller zone: cut off at the lips' own height, it creased the
    # skin under the nose and over the chin)
    blown = _zone(v, mouth, 1.25 * half, ay + 0.1 * d, 0.45 * d, core=0.3)
    puff = (1.0 - (1.0 - np.minimum(puff, 1.0)) * (1.0 - 0.6 * blown)) * mov
    axis = np.array([mouth[0], 0.0, mouth[2] - 0.6 * d])
    away = v - axis
    away[:, 1] = 0.0
    away /= np.maximum(np.linalg.norm(away, axis=1), 1e-9)[:, None]
    out["cheek_puff"] = (0.3 * d * puff)[:, None] * away
    return out


def _buccinator(v, n, m: LinearMuscle, movable) -> np.ndarray:
    """The corner pulled straight back toward a deep attachment: a Waters linear muscle whose
    pull is not flattened onto the insertion's tangent plane (the corner sinks back along the
    teeth), exactly zero outside its cone and falloff radius."""
    axis = m.insertion - m.attachment
    r_s = float(np.linalg.norm(axis))
    axis = axis / r_s
    rel = v - m.attachment
    dist = np.linalg.norm(rel, axis=1)
    cos_a = np.divide(rel @ axis, dist, out=np.ones_like(dist), where=dist > 0)
    angular = _raised_cos(np.arccos(np.clip(cos_a, -1.0, 1.0)) / m.cone)
    radial = np.where(dist < r_s, np.sin(0.5 * np.pi * np.clip(dist / r_s, 0.0, 1.0)),
                      _raised_cos((dist - r_s) / m.r_falloff))
    w = angular * radial * movable
    pull = -rel / np.maximum(dist, 1e-9)[:, None]
    return (m.k * w)[:, None] * pull
