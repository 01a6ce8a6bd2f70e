"""Displacement fields that follow the skeleton: the jaw slid forward and sideways, the lips
closed against an open jaw, the lids and the skin around the eyes following the gaze, and the
tongue put out.

They are built after the skeleton (``skinning.build_skeleton``), from its jaw weights and
pivots, and are morph targets like the muscles' (exactly linear in their activation):

- ``jaw_forward`` / ``jaw_left`` / ``jaw_right`` (the lateral pterygoids protruding the
  mandible, or one of them swinging it to the other side): a translation of the jaw is exactly
  linear, so each is ``w_jaw(p) * direction * JAW_SLIDE_*`` with ``w_jaw`` the jaw's skin weight;
- ``orbicularis_oris_close`` (``mouthClose``): the lower lip turned back up about the jaw's
  hinge by the jaw's opening angle, ``w_jaw(p) * lip(p) * (R_x(-JAW_OPEN) - I)(p - hinge)``,
  and the upper lip lowered a little: with ``jawOpen`` at 1, skinning turns the lower lip back
  down by the same angle, so the lips meet over the open jaw. The jaw's own skin weight says
  which skin is the lower lip's (it parts the lips where the mesh parts them and meets smoothly
  at the corners), so the closing is as smooth as the opening; ``lip`` reaches the corners and
  the skin below the lip, as the lower face rises with the lip, and the corners take 30% of it
  (``CLOSE_CORNER``);
- ``lid_follow_<up|down|in|out>_<side>`` (with ``eyeLook*``): the lids ride on the eyeball as it
  turns, the upper one more than the lower, and the skin around the eye with them, fading out
  toward the brow and the cheek: ``w(p) * (R(k * angle) - I)(p - eye centre)`` with the gaze's
  own axis and angle, ``k`` the share each lid follows (``LID_FOLLOW``);
- ``tongue_out`` (genioglossus): the tongue part's vertices forward past the lips, the tip
  most, the root not at all; only on a rig with a ``tongue`` part.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..runtime.fields import Skeleton, axis_angle_matrix
from .falloff import raised_cos as _raised_cos
from .falloff import smoother as _smoother
from .landmarks import eye_distance

__all__ = ["JAW_SLIDE_FORWARD", "JAW_SLIDE_SIDE", "LID_FOLLOW", "FOLLOW_FIELDS", "follow_fields"]

JAW_SLIDE_FORWARD = 0.15
"""Jaw protrusion at ``jaw_forward`` 1, in eye distances (about 10 mm on an adult)."""
JAW_SLIDE_DROP = 0.17
"""How far the protruded jaw drops per unit forward: the condyles slide forward and down the
articular eminence, so the mandible moves along (0, -0.17, 1)."""
JAW_SLIDE_SIDE = 0.12
"""Lateral jaw excursion at ``jaw_left`` / ``jaw_right`` 1, in eye distances (about 8 mm)."""
CLOSE_CORNER = 0.3
"""The share of the lips' closing (``orbicularis_oris_close``) the mouth's corners take. At 0.4
the closing alone (``mouthClose`` on a closed jaw, where the lower lip passes through the upper
by design) bent the edges at the built-in "high" and "medium" heads' corner vertex 32-35
degrees; at 0.3 neither creases, and the ICT head folds 12 faces there, not 16."""
LID_FOLLOW = {"up": (0.5, 0.25), "down": (1.0, 0.45), "in": (0.35, 0.35), "out": (0.35, 0.35)}
"""Gaze direction -> (upper lid, lower lid) share of the eyeball's turn the lids follow."""

FOLLOW_FIELDS: tuple[str, ...] = (
    "jaw_forward", "jaw_left", "jaw_right", "orbicularis_oris_close",
    *(f"lid_follow_{g}_{s}" for s in ("left", "right") for g in ("up", "down", "in", "out")),
    "tongue_out",
)  # fmt: skip
"""The fields this module may place (``actuators.MUSCLES`` names); ``tongue_out`` only with a
tongue part."""


def follow_fields(v: np.ndarray, lm: Mapping[str, np.ndarray], skeleton: Skeleton, drives, *,
                  parts: Mapping[str, np.ndarray], movable: np.ndarray,
                  jaw_share: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """name -> (V, 3) displacement (m, activation 1) for ``FOLLOW_FIELDS``.

    ``v`` (V, 3) rest vertices, rig frame, m, in the skeleton's vertex order; ``drives`` the
    skeleton's ``JointDrive`` s (the gaze and jaw angles are read from them); ``movable`` (V,)
    bool, vertices muscles may move (the eyeballs, teeth and tongue are not)."""
    X, Y, Z = np.eye(3)
    d = eye_distance(lm)
    sk = skeleton
    jaw_j = sk.index("jaw")
    w_jaw = np.where(sk.joints == jaw_j, sk.weights, 0.0).sum(axis=1)
    angle = {dr.actuator: (dr.axis, dr.angle) for dr in drives}
    w_slide = _slide_weight(v, lm, w_jaw, d)
    # what sits on the mandible (lower teeth, lower gums, the tongue) slides with it whole; what
    # sits on the maxilla (upper teeth and gums) stays
    # (``jaw_share``: ``jaw_share.mouth_part_jaw_weights``, the same spread over a seam joining
    # the two, as the skin weights have it)
    if jaw_share is None:
        from .jaw_share import RIGID_ON_JAW

        for name, on_jaw in RIGID_ON_JAW.items():
            if name in parts and len(parts[name]):
                w_slide[np.asarray(parts[name], dtype=np.int64)] = on_jaw
    else:
        w_slide[jaw_share[0]] = jaw_share[1]
    out: dict[str, np.ndarray] = {
        "jaw_forward": (JAW_SLIDE_FORWARD * d * w_slide)[:, None] * (Z - JAW_SLIDE_DROP * Y),
        "jaw_left": (JAW_SLIDE_SIDE * d * w_slide)[:, None] * X,
        "jaw_right": (-JAW_SLIDE_SIDE * d * w_slide)[:, None] * X,
    }
    # the lips closed over the open jaw (see the module doc)
    hinge = sk.pivots[jaw_j]
    axis, theta = angle.get("jaw", (X, 0.3))
    back = axis_angle_matrix(axis, -theta) - np.eye(3)
    mouth = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    half = 0.5 * abs(float(lm["mouth_left"][0] - lm["mouth_right"][0]))
    rel = v - mouth
    e = np.sqrt((rel[:, 0] / (1.6 * half)) ** 2 + (rel[:, 1] / (0.7 * d)) ** 2)
    lip = _raised_cos((e - 0.25) / 0.75) * _raised_cos(np.clip(mouth[2] - v[:, 2], 0.0, None) / (0.6 * d))
    # the corners, where the lips' inner skin turns tightly into the mouth, take a share only
    corner = 1.0 - (1.0 - CLOSE_CORNER) * _smoother((np.abs(rel[:, 0]) / half - 0.6) / 0.6)
    close = (w_jaw * lip * corner * movable)[:, None] * ((v - hinge) @ back.T)
    upper = _raised_cos((e - 0.2) / 0.5) * (1.0 - w_jaw) * movable
    close -= (0.02 * d * upper)[:, None] * Y
    out["orbicularis_oris_close"] = close
    for s in ("left", "right"):
        out.update(_lid_follow(v, lm, sk.pivots[sk.index(f"eye_{s}")], s, angle, movable, d))
    if "tongue" in parts and len(parts["tongue"]):
        out["tongue_out"] = _tongue_out(v, np.asarray(parts["tongue"], dtype=np.int64), lm, d)
    return out


def _slide_weight(v, lm, w_jaw, d) -> np.ndarray:
    """(V,) the jaw's weight for a slide: ``w_jaw``, but across the lips a smooth ramp in
    height (the lips in contact slide together, the upper one carried along by a fraction, as
    the lower one drags it), so the lip line's triangles shear gently instead of folding."""
    mouth = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    half = 0.5 * abs(float(lm["mouth_left"][0] - lm["mouth_right"][0]))
    rel = v - mouth
    lips = _raised_cos((np.sqrt((rel[:, 0] / (1.4 * half)) ** 2 + (rel[:, 1] / (0.35 * d)) ** 2) - 0.5) / 0.5)
    lips = lips * _raised_cos(np.clip(mouth[2] - v[:, 2], 0.0, None) / (0.8 * d))
    ramp = _smoother(0.5 - rel[:, 1] / (0.3 * d))  # 0.5 on the mouth line, 1 below the lower lip
    return (1.0 - lips) * w_jaw + lips * np.maximum(ramp * np.maximum(w_jaw, 0.35), 0.0)


def _lid_follow(v, lm, centre, side, angle, movable, d) -> dict[str, np.ndarray]:
    ei, eo = lm[f"eye_inner_{side}"], lm[f"eye_outer_{side}"]
    ew = float(np.linalg.norm(eo - ei))
    mid = 0.5 * (ei + eo)
    brow_h = max(float(lm[f"brow_mid_{side}"][1] - mid[1]), 0.3 * ew)
    rel = v - mid
    up_side = _smoother(rel[:, 1] / (0.15 * ew) + 0.5)  # 1 on the upper lid, 0 on the lower
    ay = up_side * 0.85 * brow_h + (1.0 - up_side) * 0.6 * ew
    # toward the corners, where the two lids are one sheet of skin, their shares meet (an upper
    # lid turning further than the lower one beside it shears the corner into a crease)
    across = 1.0 - _smoother((np.abs(rel[:, 0]) / (0.5 * ew) - 0.4) / 0.6)
    up_side = 0.5 + (up_side - 0.5) * across
    e = np.sqrt((rel[:, 0] / (0.8 * ew)) ** 2 + (rel[:, 1] / ay) ** 2)
    fall = _raised_cos((e - 0.4) / 0.6)
    r = v - centre
    front = _smoother(r[:, 2] / (0.2 * ew) + 0.5)  # the skin in front of the eye's centre
    base = fall * front * movable
    out = {}
    for g, (k_up, k_low) in LID_FOLLOW.items():
        axis, a = angle[f"eye_look_{g}_{side}"]
        w = base * (k_up * up_side + k_low * (1.0 - up_side))
        # each vertex turned about the eye's centre by its own share of the gaze (Rodrigues'
        # formula), so the lid rides on the sphere it rests on
        phi = (a * w)[:, None]
        u = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        disp = (r * (np.cos(phi) - 1.0) + np.cross(u, r) * np.sin(phi)
                + np.outer(r @ u, u) * (1.0 - np.cos(phi)))
        out[f"lid_follow_{g}_{side}"] = disp
    return out


def _tongue_out(v, idx, lm, d) -> np.ndarray:
    """The tongue forward (and a little down) past the lips: weight 0 at its root (its
    backmost vertices), 1 at its tip (the frontmost), by depth."""
    p = v[idx]
    z0, z1 = float(p[:, 2].min()), float(p[:, 2].max())
    w = _smoother((p[:, 2] - z0) / max(z1 - z0, 1e-9))
    lips_z = float(0.5 * (lm["upper_lip"][2] + lm["lower_lip"][2]))
    reach = max(lips_z - z1, 0.0) + 0.25 * d  # the tip ends 0.25 d in front of the lips
    out = np.zeros_like(v)
    out[idx] = w[:, None] * np.array([0.0, -0.08 * d, reach])
    return out
