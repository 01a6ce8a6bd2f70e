"""The mouth line: where the lips meet at rest, as the landmarks place it.

The line is the parabola through the mouth corners and the point midway between ``upper_lip``
and ``lower_lip``, level beyond the corners (``mouth_line``). The lip fields and the jaw take
which lip a vertex is on from it where the surface does not say (``below_mouth_line``), the lip
muscles keep short of it (``short_of_line``), and ``lip_region`` is the zone around the lips.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .falloff import raised_cos, smoother

__all__ = ["LINE_SHARE", "below_mouth_line", "mouth_line", "line_distance", "short_of_line", "lip_region"]


def below_mouth_line(vertices: np.ndarray, landmarks: Mapping[str, np.ndarray], *, band: float,
                     corner_band: float | None = None) -> np.ndarray:
    """(V,) in [0, 1]: 1 below the mouth line (lower lip side), 0 above, a smooth step of
    width ``band`` (m) across it. The line is the parabola through the mouth corners and the
    point midway between ``upper_lip`` and ``lower_lip``; beyond the corners it is level.
    ``corner_band`` (m): the step widens to this from half-way out to the corners on, where
    the two lips are one sheet of skin (a step there shears the corner over itself when the
    two sides move apart); None keeps ``band`` everywhere."""
    mid = 0.5 * (landmarks["upper_lip"] + landmarks["lower_lip"])
    half = 0.5 * abs(landmarks["mouth_left"][0] - landmarks["mouth_right"][0])
    line = mouth_line(vertices, landmarks)
    if corner_band is not None:
        out = smoother((np.abs(vertices[:, 0] - mid[0]) / half - 0.5) / 0.6)
        band = band + out * (corner_band - band)
    s = np.clip((line - vertices[:, 1]) / band + 0.5, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def mouth_line(vertices: np.ndarray, landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
    """(V,) the mouth line's height at each vertex's x: the parabola through the mouth corners
    and the point midway between ``upper_lip`` and ``lower_lip``, level beyond the corners."""
    cl, cr = landmarks["mouth_left"], landmarks["mouth_right"]
    mid = 0.5 * (landmarks["upper_lip"] + landmarks["lower_lip"])
    half = 0.5 * abs(cl[0] - cr[0])
    t = np.clip((vertices[:, 0] - mid[0]) / half, -1.0, 1.0)
    return mid[1] + (0.5 * (cl[1] + cr[1]) - mid[1]) * t * t


def line_distance(vertices: np.ndarray, landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
    """(V,) metres: each vertex's height above or below the mouth line (``mouth_line``),
    unsigned."""
    return np.abs(vertices[:, 1] - mouth_line(vertices, landmarks))


def short_of_line(disp: np.ndarray, vertices: np.ndarray, landmarks, lip: str, side: np.ndarray) -> np.ndarray:
    """``disp`` with its motion toward the mouth line (up on the lower lip, down on the upper)
    kept short of it: softly capped at ``LINE_SHARE`` of each vertex's height from the line
    (``a b / (a + b)``, smooth, never past either), weighted by ``side``, (V,) in [0, 1], how
    much the vertex is on that lip. A lip muscle pushing its lip toward the other one (the
    mentalis, the lower lip up) then no longer drives the lip's edge through the other's."""
    sign = 1.0 if lip == "lower" else -1.0
    toward = np.clip(sign * disp[:, 1], 0.0, None)
    cap = LINE_SHARE * line_distance(vertices, landmarks)
    capped = np.divide(toward * cap, toward + cap, out=np.zeros_like(toward), where=(toward + cap) > 0)
    out = disp.copy()
    out[:, 1] -= sign * side * (toward - capped)
    return out


LINE_SHARE = 0.5
"""How far a lip muscle moves a vertex toward the mouth line at most: this share of its height
from the line (``short_of_line``)."""


def lip_region(vertices, landmarks, eye_distance) -> np.ndarray:
    """(V,) 1 around the lips, fading to 0 a little past the corners and above/below."""
    mid = 0.5 * (landmarks["upper_lip"] + landmarks["lower_lip"])
    half = 0.5 * abs(landmarks["mouth_left"][0] - landmarks["mouth_right"][0])
    gap = abs(landmarks["upper_lip"][1] - landmarks["lower_lip"][1])
    rel = vertices - mid
    ex = np.abs(rel[:, 0]) / (1.15 * half)
    ey = np.abs(rel[:, 1]) / (0.9 * gap + 0.05 * eye_distance)
    return raised_cos((np.maximum(ex, ey) - 1.0) / 0.3)
