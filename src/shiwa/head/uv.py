"""The built-in head's texture layout: a face-centred projection of its (u, s) parameters.

The skin is swept by ``shape.surface(u, s)`` (azimuth ``u`` about the vertical axis, height-like
``s``), so the natural layout is the parameter rectangle itself, warped so the face gets most of
the texture: ``U`` runs with ``u`` from the back of the head (``u = -pi``, U = 0) round the face
(``u = 0``, U = 0.5) to the back again (U = 1), ``V`` with ``s`` from the neck's base up to the
crown (OBJ convention: V = 0 at the image's bottom). The density along each is 1 over the face
(``|u| < FACE_U``, ``FACE_S[0] < s < FACE_S[1]``) and ``BACK_DENSITY`` elsewhere, so at 1024
texels a texel is about 0.33 mm on the forehead, the eye corners and the nasolabial folds. The
seam runs down the back of the head (u = pi) and round the neck's base; the crown and the neck's
closing disc are fans whose centre corners take their triangle's own U.

Below the skin, the band ``V < SKIN_V0`` holds the rest: each eyeball as a disc (an azimuthal
projection about its gaze axis, the radius growing as the square root of the angle from the
front pole, so the iris and pupil get room: the back pole is the disc's rim), and one small
patch per part of a single colour (the mouth's inside, the teeth, the tongue), all corners of
the part on the patch's centre.
"""

from __future__ import annotations

import numpy as np

from . import shape as hs

__all__ = ["SKIN_V0", "EYE_DISCS", "EYE_DISC_RADIUS", "PATCHES", "PATCH_HALF", "skin_uv", "head_corner_uv"]

SKIN_V0 = 0.12
"""The skin's layout starts here (V); the band below holds the eyes and the part patches."""
_NECK_V = SKIN_V0 + 0.01
"""V of the neck's bottom row (the disc closing the neck fans in to SKIN_V0)."""
FACE_U = 1.45
FACE_S = (-14.0, 9.5)
BACK_DENSITY = 0.3
_RAMP_U, _RAMP_S = 0.3, 2.0

EYE_DISC_RADIUS = 0.055
EYE_DISCS = {"eyeball_left": (0.07, 0.06), "eyeball_right": (0.2, 0.06)}
"""Disc centres (U, V) of the eyeballs."""
PATCH_HALF = 0.02
PATCHES = {"mouth_inner": (0.32, 0.06), "teeth_upper": (0.38, 0.06), "teeth_lower": (0.44, 0.06),
           "tongue": (0.5, 0.06)}
"""Patch centres (U, V) of the parts drawn in one colour; each patch is 2 PATCH_HALF wide."""

S_POLE = hs.Y_CAP + hs.RHO_CAP * np.pi / 2
S_BOTTOM = hs.Y_NECK_BASE


def _window(x, lo, hi, ramp):
    return hs._smoothstep((x - lo) / ramp) * hs._smoothstep((hi - x) / ramp)


def _cumulative(grid, density):
    seg = 0.5 * (density[1:] + density[:-1]) * np.diff(grid)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return cum / cum[-1]


_U_GRID = np.linspace(-np.pi, np.pi, 4097)
_U_CUM = _cumulative(_U_GRID, BACK_DENSITY + (1 - BACK_DENSITY) * _window(_U_GRID, -FACE_U, FACE_U, _RAMP_U))
_S_GRID = np.linspace(S_BOTTOM, S_POLE, 4097)
_S_CUM = _cumulative(_S_GRID, BACK_DENSITY + (1 - BACK_DENSITY) * _window(_S_GRID, *FACE_S, _RAMP_S))


def skin_uv(u, s) -> np.ndarray:
    """(..., 2) texture coordinates (OBJ convention) of the skin point with parameters ``u``
    (rad, in [-pi, pi]) and ``s`` (cm)."""
    u, s = np.broadcast_arrays(np.asarray(u, float), np.asarray(s, float))
    big_u = np.interp(u, _U_GRID, _U_CUM)
    big_v = _NECK_V + (1.0 - _NECK_V) * np.interp(s, _S_GRID, _S_CUM)
    return np.stack([big_u, big_v], axis=-1)


def head_corner_uv(faces, params, n_lattice, pole, neck, parts, vertices_cm, eye_centres) -> np.ndarray:
    """Corner UVs ``(F, 3, 2)`` of the whole head.

    faces : (F, 3) of the head; params : (n_lattice, 2) each skin lattice vertex's (u, s)
    (entries for ``pole`` and ``neck`` are ignored); parts : name -> vertex indices (the
    mouth's inside, eyeballs, teeth, tongue); vertices_cm : (V, 3); eye_centres : name ->
    (3,) cm centre of each eyeball.
    """
    f = np.asarray(faces, dtype=np.int64)
    out = np.zeros(f.shape + (2,))
    lattice = (f < n_lattice).all(axis=1)
    vuv = skin_uv(params[:, 0], params[:, 1])
    cuv = vuv[np.minimum(f, n_lattice - 1)]
    # The wrap column: in a triangle spanning the back seam, the u = pi corners take U = 0.
    span = cuv[..., 0].max(axis=1) - cuv[..., 0].min(axis=1)
    wrap = lattice & (span > 0.5)
    cuv[wrap, :, 0] = np.where(cuv[wrap, :, 0] > 0.5, cuv[wrap, :, 0] - 1.0, cuv[wrap, :, 0])
    for centre, v_centre in ((pole, skin_uv(0.0, S_POLE)[1]), (neck, SKIN_V0)):
        rows, cols = np.nonzero(f == centre)
        others = cuv[rows][:, :, 0].copy()
        others[np.arange(len(rows)), cols] = np.nan
        cuv[rows, cols, 0] = np.nanmean(others, axis=1)
        cuv[rows, cols, 1] = v_centre
    out[lattice] = cuv[lattice]
    taken = lattice.copy()
    pocket = np.zeros(len(vertices_cm), dtype=bool)
    pocket[np.asarray(parts["mouth_inner"])] = True
    for name, centre in PATCHES.items():
        member = np.zeros(len(vertices_cm), dtype=bool)
        member[np.asarray(parts[name])] = True
        rows = (pocket[f].any(axis=1) if name == "mouth_inner" else member[f].all(axis=1)) & ~taken
        out[rows] = centre
        taken |= rows
    for name, disc in EYE_DISCS.items():
        member = np.zeros(len(vertices_cm), dtype=bool)
        member[np.asarray(parts[name])] = True
        rows = np.flatnonzero(member[f].all(axis=1) & ~taken)
        out[rows] = _eye_disc(vertices_cm[f[rows]], eye_centres[name], disc)
        taken[rows] = True
    if not taken.all():
        raise RuntimeError(f"{int((~taken).sum())} faces of the built-in head got no UVs")  # a bug, not bad input
    return out


def _eye_disc(tri, centre, disc):
    """(k, 3, 2) disc coordinates of eyeball triangles ``tri (k, 3, 3)`` (cm) about
    ``centre``; a corner at the back pole takes its triangle's own azimuth."""
    rel = tri - np.asarray(centre)
    rel /= np.linalg.norm(rel, axis=-1, keepdims=True)
    theta = np.arccos(np.clip(rel[..., 2], -1.0, 1.0))
    rho = np.hypot(rel[..., 0], rel[..., 1])
    direction = np.where(rho[..., None] > 1e-9, rel[..., :2] / np.maximum(rho, 1e-12)[..., None], 0.0)
    at_pole = rho <= 1e-9
    mean = direction.sum(axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-12)
    direction = np.where(at_pole[..., None], mean[:, None, :], direction)
    r = EYE_DISC_RADIUS * np.sqrt(theta / np.pi)
    return np.asarray(disc) + r[..., None] * direction
