"""Face paint: brows, lip colour and upper lash lines drawn from the landmarks onto a head
whose look has none of them.

A face tracker finds a face by its features: the dark brows, the lids' lash lines, the lips'
colour. An untextured head (the built-in one, the canonical face, a bare scan) has only its
shading there, and the tracker then reads brows and lids that move as brows and lids that do
not (docs/benchmarks.md, the track benchmark). ``face_paint`` paints them onto a per-vertex
albedo, so pictures for tracking (the expression solver's observed basis, its accuracy
benchmark, the browser tests' camera video) show a face as a camera would:

- **brows** along each side's ``brow_inner`` -> ``brow_mid`` -> ``brow_outer`` landmarks (on
  the brow ridge, where the hand-made and the found landmarks lie), ``BROW_WIDTH`` eye
  distances wide at the inner end narrowing to the outer, the edge soft;
- **lips** where the head names no lip parts: the region between the mouth corners, up to the
  ``upper_lip`` landmark and down to the ``lower_lip`` one, both outlines falling to the
  corners as ``(1 - u^2)^LIP_SHAPE`` (``u`` the place between the corners);
- **upper lash lines** on the heads whose lid margins are parts (``lid_margin_upper_<side>``):
  the skin within ``LASH_WIDTH`` eye distances of the margin.

A head that names brows (a ``brows`` part) keeps its own; a part that is not skin (eyeballs,
teeth) is never painted. The paint is per rest vertex and moves with the skin.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShiwaError

__all__ = ["face_paint", "BROW_ALBEDO", "LASH_ALBEDO", "BROW_WIDTH", "LASH_WIDTH", "LIP_SHAPE"]

BROW_ALBEDO = (0.05, 0.03, 0.018)
"""Linear albedo of painted brows (dark brown)."""
LASH_ALBEDO = (0.02, 0.015, 0.012)
"""Linear albedo of painted lash lines."""
BROW_WIDTH = (0.075, 0.06, 0.03)
"""Half the brows' height at the inner, middle and outer landmarks, in eye distances (the outer
eye corners' distance): about 5, 4 and 2 mm on an adult face."""
LASH_WIDTH = 0.02
"""How far the upper lash line reaches from the lid margin, in eye distances (about 1.3 mm)."""
LIP_SHAPE = 0.6
"""How the lips' outlines fall toward the corners: ``(1 - u^2)^LIP_SHAPE``."""
NOT_SKIN = ("eyeball_", "teeth_", "gums_", "tongue", "lashes_", "brows", "mouth_", "shell_")
"""Part-name prefixes of what is not skin: never painted (the mouth's inside and cover keep
their own colour)."""
EDGE = 0.45
"""The soft edge of a painted feature, as a share of its half-width."""


def _smooth(k: np.ndarray) -> np.ndarray:
    k = np.clip(k, 0.0, 1.0)
    return k * k * (3.0 - 2.0 * k)


def _mix(albedo: np.ndarray, colour, k: np.ndarray, skin: np.ndarray) -> None:
    k = np.where(skin, k, 0.0)[:, None]
    albedo *= 1.0 - k
    albedo += k * np.asarray(colour, dtype=np.float64)


def _point(landmarks, name: str) -> np.ndarray | None:
    p = landmarks.get(name)
    return None if p is None else np.asarray(p, dtype=np.float64)


def _brows(albedo, rest, landmarks, d, skin) -> None:
    for side in ("left", "right"):
        pts = [_point(landmarks, f"brow_{k}_{side}") for k in ("inner", "mid", "outer")]
        if any(p is None for p in pts):
            continue
        near = np.full(len(rest), np.inf)  # distance to the brow's line over its half-width there
        for (p0, w0), (p1, w1) in zip(zip(pts, BROW_WIDTH), zip(pts[1:], BROW_WIDTH[1:])):
            seg = p1 - p0
            t = np.clip(((rest - p0) @ seg) / max(float(seg @ seg), 1e-18), 0.0, 1.0)
            dist = np.linalg.norm(rest - (p0 + t[:, None] * seg), axis=1)
            near = np.minimum(near, dist / ((w0 + t * (w1 - w0)) * d))
        # only the front of the head: not the skin behind the brow ridge seen through it
        front = rest[:, 2] > min(p[2] for p in pts) - 0.1 * d
        _mix(albedo, BROW_ALBEDO, _smooth((1.0 + EDGE - near) / (2 * EDGE)) * front, skin)


def _lips(albedo, rest, landmarks, d, skin) -> None:
    right, left = _point(landmarks, "mouth_right"), _point(landmarks, "mouth_left")
    upper, lower = _point(landmarks, "upper_lip"), _point(landmarks, "lower_lip")
    if right is None or left is None or upper is None or lower is None:
        return
    half = 0.5 * abs(left[0] - right[0])
    if half <= 0:
        return
    cx = 0.5 * (left[0] + right[0])
    u = (rest[:, 0] - cx) / half
    mouth_y = right[1] + (left[1] - right[1]) * 0.5 * (u + 1.0)
    mid_y = 0.5 * (left[1] + right[1])
    fall = np.clip(1.0 - u * u, 0.0, 1.0) ** LIP_SHAPE
    top = mouth_y + (upper[1] - mid_y) * fall
    bottom = mouth_y + (lower[1] - mid_y) * fall
    edge = 0.02 * d
    k = _smooth((top - rest[:, 1]) / edge + 0.5) * _smooth((rest[:, 1] - bottom) / edge + 0.5)
    k *= _smooth((1.0 - np.abs(u)) * half / edge + 0.5)
    front = rest[:, 2] > min(left[2], right[2]) - 0.1 * d
    from .albedo import LIP_ALBEDO

    _mix(albedo, LIP_ALBEDO, k * front, skin)


def _lashes(albedo, rest, parts, d, skin) -> None:
    for side in ("left", "right"):
        margin = parts.get(f"lid_margin_upper_{side}")
        if margin is None or len(margin) == 0:
            continue
        m = rest[np.asarray(margin)]
        lo, hi = m.min(axis=0) - LASH_WIDTH * d * 2, m.max(axis=0) + LASH_WIDTH * d * 2
        box = np.flatnonzero(np.all((rest >= lo) & (rest <= hi), axis=1))
        if not len(box):
            continue
        dist = np.min(np.linalg.norm(rest[box, None, :] - m[None, :, :], axis=2), axis=1)
        k = np.zeros(len(rest))
        # only at or above the margin: the lash line sits on the upper lid
        above = rest[box, 1] >= np.interp(rest[box, 0], *_sorted(m[:, 0], m[:, 1])) - 0.25 * LASH_WIDTH * d
        k[box] = _smooth((LASH_WIDTH * d - dist) / (EDGE * LASH_WIDTH * d)) * above
        _mix(albedo, LASH_ALBEDO, k, skin)


def _sorted(x, y):
    order = np.argsort(x)
    return x[order], y[order]


def face_paint(rig, albedo: np.ndarray) -> np.ndarray:
    """A copy of ``albedo`` ((V, 3) linear RGB over ``rig.rest_vertices``) with brows, lips and
    lash lines painted where the head has none (see the module). Needs the rig's eye corners
    (``eye_outer_left`` / ``eye_outer_right``) for the scale; a feature whose landmarks are
    missing is left unpainted."""
    rest = np.asarray(rig.rest_vertices, dtype=np.float64)
    albedo = np.array(albedo, dtype=np.float64)
    if albedo.shape != rest.shape:
        raise ShiwaError(f"face paint: expected an albedo of shape {rest.shape} (one RGB per rest vertex), got {albedo.shape}")
    landmarks = getattr(rig, "landmarks", None) or {}
    parts = getattr(rig, "parts", None) or {}
    a, b = _point(landmarks, "eye_outer_left"), _point(landmarks, "eye_outer_right")
    if a is None or b is None:
        raise ShiwaError("face paint: expected the landmarks eye_outer_left and eye_outer_right, got "
                         f"{sorted(landmarks) or 'none'}")
    d = float(np.linalg.norm(a - b))
    skin = np.ones(len(rest), dtype=bool)
    for name, idx in parts.items():
        if name.startswith(NOT_SKIN):
            skin[np.asarray(idx, dtype=np.int64)] = False
    if "brows" not in parts:
        _brows(albedo, rest, landmarks, d, skin)
    if "lips_upper" not in parts and "lips_lower" not in parts:
        _lips(albedo, rest, landmarks, d, skin)
    _lashes(albedo, rest, parts, d, skin)
    np.clip(albedo, 0.0, 1.0, out=albedo)
    return albedo
