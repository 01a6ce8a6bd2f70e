"""The built-in head's shape: an analytic surface swept by rays from the head's axis.

Every point of the skin is ``P(u, s) = O(s) + r(u, s) d(u, s)``:

- ``u`` is the azimuth about the vertical axis, from +Z (the face) toward +X (the subject's left);
- ``s`` is a height-like sweep parameter: for ``s <= Y_CAP`` the ray is horizontal at height
  ``y = s`` (a cylindrical sweep over neck and face); above, rays leave ``(0, Y_CAP, 0)`` at the
  elevation ``(s - Y_CAP) / RHO_CAP`` (a spherical sweep over the cranium, up to the vertex).

The radius is a stack of superellipse cross-sections (cranium, face, jaw, blended into the neck
along the jaw line) plus smooth analytic features (brow ridge, eye sockets, nose, alae, nostrils,
lips with the mouth crease, chin, cheekbones, nasolabial folds, ears) and, around each eye, a
smooth union with the lid shell: a sphere ``EYE_RADIUS + LID_THICKNESS`` about the eye centre,
so the lids rest on the eyeballs. Everything depends on ``|x|``, so the head is bilaterally
symmetric by construction.

Lengths in this module are centimetres (the numbers read like an anatomy table); ``head.py``
converts to metres. Frame: glTF (+Y up, face toward +Z, subject's left +X); the origin lies on
the mid-sagittal plane at the eyes' height and the ear canals' depth.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.ndimage import gaussian_filter1d

Y_CAP = 4.0
"""Height (cm) where the cylindrical sweep hands over to the spherical sweep of the cranium."""
RHO_CAP = 9.3
"""Arc-length scale (cm per radian) of the cranial sweep, so rows keep their spacing across."""
Y_VERTEX = 11.2
"""Height of the top of the head (cm)."""
Y_NECK_BASE = -19.5
"""Height of the neck's base, where the skin is closed by a flat disc (cm)."""

EYE_CENTER = np.array([3.1, 0.0, 7.15])
"""Left eye centre (cm); the right one mirrors x."""
EYE_RADIUS = 1.2
"""Eyeball radius (cm)."""
CORNEA_RISE = 0.045
"""How far the cornea rises above the eyeball's sphere at the pupil (cm): less than the lid's
distance from the eyeball, so closed lids still clear it."""
LID_THICKNESS = 0.13
"""The lid shell's distance from the eyeball (cm)."""

EYE_LINE_Y = 0.0
"""Height of the canthal line (cm): the row along which each palpebral fissure opens."""
CANTHUS_INNER_X = 1.86
CANTHUS_OUTER_X = 4.45
LID_CREASE_ELEVATION = np.radians(50.0)
"""Elevation about the eye centre (up from the gaze axis) of the upper lid's crease: between
the corners, the lid rests on the eyeball from its margin up to here."""
LID_LOWER_ELEVATION = np.radians(-40.0)
"""Elevation of the lower lid's edge on the cheek side."""
LID_UPPER_OPEN = 0.57
"""Height of the upper lid margin above the canthal line at its highest (cm)."""
LID_LOWER_OPEN = 0.42
"""Depth of the lower lid margin below the canthal line at its lowest (cm)."""

MOUTH_LINE_Y = -6.98
"""Height of the mouth line (cm): the row along which the lips part."""
MOUTH_CORNER_X = 2.46


def _smoothstep(t):
    """C2 step: 0 for t <= -1, 1 for t >= 1 (smootherstep on [-1, 1])."""
    x = np.clip(0.5 * (t + 1.0), 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _bump(*terms):
    """Gaussian bump exp(-sum t_i^2) of the scaled offsets ``t_i``."""
    acc = 0.0
    for t in terms:
        acc = acc + t * t
    return np.exp(-acc)


def _smax(a, b, k):
    """Smooth maximum of ``a`` and ``b`` with blend width ``k`` (polynomial, C1)."""
    h = np.clip(0.5 + 0.5 * (a - b) / k, 0.0, 1.0)
    return b + (a - b) * h + k * h * (1.0 - h)


def _pchip(points):
    ys, vs = np.array(points, dtype=float).T
    return PchipInterpolator(ys, vs, extrapolate=True)


def _arc(y, y0, v0, y1, p=2.0):
    """Quarter-superellipse profile (exponent ``p``): ``v0`` at ``y0`` with zero slope, falling
    to 0 at ``y1``."""
    t = np.clip((y - y0) / (y1 - y0), 0.0, 1.0)
    return v0 * np.maximum(1.0 - t**p, 0.0) ** (1.0 / p)


# Cross-section profiles of the head (cm), below the arcs that close the cranium.
_W = _pchip([(-14, 4.6), (-11, 5.0), (-8.5, 5.75), (-5, 6.7), (-2, 7.2), (0.5, 7.35), (3.2, 7.6), (3.7, 7.6)])
_ZF = _pchip([(-14, 8.4), (-12, 8.95), (-10, 9.25), (-7, 9.4), (-4.5, 9.15), (-2, 8.85),
              (0, 9.15), (1.2, 9.45), (2.3, 9.72), (2.8, 9.72)])
_ZB = _pchip([(-14, 8.4), (-5, 9.0), (-2.5, 9.75), (0.5, 10.05), (1.0, 10.05)])
_NF = _pchip([(-14, 2.1), (-9, 2.2), (-5, 2.4), (-1, 2.55), (3, 2.5), (8, 2.3)])
_NECK_W = _pchip([(-20, 7.3), (-18, 6.3), (-15.5, 5.7), (-10, 5.6)])
_NECK_ZF = _pchip([(-20, 6.2), (-18, 5.5), (-15, 5.2), (-10, 4.9)])
_NECK_ZB = _pchip([(-20, 7.6), (-18, 6.8), (-14, 6.5), (-9, 6.9), (-6, 7.6)])
# Jaw line (where the head gives way to the neck) over |u| in radians: chin, jaw angle, nape.
_JAW_Y = _pchip([(-0.35, -12.25), (0.0, -12.55), (0.35, -12.25), (0.7, -11.4), (1.0, -10.3), (1.2, -9.5),
                 (1.38, -7.4), (1.55, -5.2), (1.75, -4.6), (2.3, -5.0), (np.pi, -5.6),
                 (2 * np.pi - 2.3, -5.0)])  # mirrored end points: no crease at u = 0 or pi
_JAW_W = _pchip([(-0.9, 0.75), (0.0, 0.7), (0.9, 0.75), (1.2, 0.85), (1.6, 1.4), (2.2, 2.6), (np.pi, 3.0), (2 * np.pi - 2.2, 2.6)])


# Nose profile below the tip, over 0 (tip) .. 1 (subnasale): the lobule rounds, the columella
# slopes back to the lip.
_NOSE_UNDER = _pchip([(-0.1, 1.0), (0.0, 1.0), (0.25, 0.93), (0.45, 0.8), (0.7, 0.47), (0.9, 0.13),
                      (1.0, 0.03), (1.1, 0.0), (1.3, 0.0)])


def _c2_profile(raw, lo, hi, sigma, keep_above):
    """``raw`` (a function of y) made curvature-continuous: tabulated on [lo, hi], smoothed
    with a Gaussian of ``sigma`` (cm) below ``keep_above`` and splined, so the joints between
    control points and arcs leave no shading bands."""
    y = np.arange(lo, hi + 1e-9, 0.02)
    v = raw(y)
    smooth = gaussian_filter1d(v, sigma / 0.02, mode="nearest")
    keep = _smoothstep((y - keep_above) / 1.0)
    spline = CubicSpline(y, smooth + (v - smooth) * keep)
    return lambda q: spline(np.clip(q, lo, hi))


_W_C2 = _c2_profile(lambda y: np.where(y > 3.2, _arc(y, 3.2, 7.6, Y_VERTEX, 2.4), _W(np.minimum(y, 3.2))),
                    -22.0, Y_VERTEX, 0.45, Y_VERTEX - 3.0)
_ZF_C2 = _c2_profile(lambda y: np.where(y > 2.3, _arc(y, 2.3, 9.72, Y_VERTEX + 0.1), _ZF(np.minimum(y, 2.3))),
                     -22.0, Y_VERTEX, 0.45, Y_VERTEX - 3.0)
_ZB_C2 = _c2_profile(lambda y: np.where(y > 0.5, _arc(y, 0.5, 10.05, Y_VERTEX + 0.2), _ZB(np.minimum(y, 0.5))),
                     -22.0, Y_VERTEX, 0.45, Y_VERTEX - 3.0)


def _section(u, y):
    """Radius (cm) of the head's cross-section at height ``y`` toward azimuth ``u``."""
    yc = np.minimum(y, Y_VERTEX)
    w = _W_C2(yc)
    zf = _ZF_C2(yc)
    zb = _ZB_C2(yc)
    n_f = _NF(np.clip(yc, -14, 8))
    su, cu = np.abs(np.sin(u)), np.cos(u)
    front = cu >= 0
    depth = np.where(front, zf, zb)
    n = np.where(front, n_f, 2.0)
    w = np.maximum(w, 1e-6)
    depth = np.maximum(depth, 1e-6)
    head = (np.power(su / w, n) + np.power(np.abs(cu) / depth, n)) ** (-1.0 / n)
    yn = np.maximum(y, -22.0)
    nw, nzf, nzb = _NECK_W(np.minimum(yn, -10)), _NECK_ZF(np.minimum(yn, -10)), _NECK_ZB(np.minimum(yn, -6))
    ndepth = np.where(front, nzf, nzb)
    neck = ((su / nw) ** 2 + (cu / ndepth) ** 2) ** -0.5
    au = np.abs(np.arctan2(np.sin(u), np.cos(u)))
    blend = _smoothstep((y - _JAW_Y(au)) / _JAW_W(au))
    return neck + (head - neck) * blend


def rays(u, s):
    """Ray origins ``(..., 3)`` and unit directions ``(..., 3)`` for parameters ``(u, s)``."""
    u, s = np.broadcast_arrays(np.asarray(u, float), np.asarray(s, float))
    e = np.maximum(s - Y_CAP, 0.0) / RHO_CAP
    oy = np.minimum(s, Y_CAP)
    origin = np.stack([np.zeros_like(s), oy, np.zeros_like(s)], axis=-1)
    ce = np.cos(e)
    d = np.stack([np.sin(u) * ce, np.sin(e), np.cos(u) * ce], axis=-1)
    return origin, d


def base_radius(u, s):
    """Radius (cm) of the cross-section stack along each ray (no features)."""
    origin, d = rays(u, s)
    cap = s > Y_CAP
    r = np.array(_section(u, origin[..., 1]), dtype=float)
    if np.any(cap):
        uc, dc, oc = u[cap], d[cap], origin[cap]
        lo = np.zeros(uc.shape)
        hi = np.full(uc.shape, 14.0)
        for _ in range(40):  # bisection: the section shrinks with height, so the root is unique
            mid = 0.5 * (lo + hi)
            horiz = mid * np.hypot(dc[:, 0], dc[:, 2])
            height = oc[:, 1] + mid * dc[:, 1]
            inside = (horiz < _section(uc, height)) & (height < Y_VERTEX)
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        r[cap] = 0.5 * (lo + hi)
    return r


def _features(p):
    """Radial offsets (cm) of the face's features at base points ``p (..., 3)``."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    ax = np.sqrt(x * x + 0.05**2)  # a smooth |x|: no crease along the midline
    front = _smoothstep((z - 3.0) / 2.0)
    f = np.zeros(x.shape)
    # Brow ridge and the supraorbital overhang; glabella between the brows.
    f += 0.32 * _bump((ax - 3.2) / 2.2, (y - 2.05) / 0.75)
    f += 0.12 * _bump(ax / 1.1, (y - 1.8) / 0.8)
    # Eye sockets (the lids come from the eyeball shell), deeper at the inner corner.
    f -= 1.25 * _bump((ax - 3.15) / 1.75, (y - 0.2) / 1.25)
    f -= 0.45 * _bump((ax - 1.95) / 0.5, (y + 0.05) / 0.55)
    # Temples.
    f -= 0.2 * _bump((ax - 6.6) / 1.2, (y - 2.3) / 1.6, (z - 4.5) / 2.5)
    f += 0.25 * _bump((ax - 3.4) / 1.1, (y + 2.6) / 1.0)  # malar fat
    # Nose: dorsum from the nasion to the tip, lobule, alae, nostrils, columella.
    t = np.clip((1.2 - y) / 4.3, 0.0, 1.0)  # 0 at the nasion, 1 at the tip
    height = 0.2 + 2.45 * t ** 0.9
    width = 0.62 + 0.55 * t
    profile = np.where(y > -3.1, height, 2.65 * _NOSE_UNDER(np.clip((-3.1 - y) / 1.6, 0.0, 1.3)))
    nasion_fade = _smoothstep((1.3 - y) / 0.6)
    f += profile * np.exp(-(x / width) ** 2) * nasion_fade
    f += 0.4 * _bump(x / 0.85, (y + 3.2) / 0.75)  # lobule
    f += 0.85 * _bump((ax - 1.35) / 0.62, (y + 3.85) / 0.55)  # ala
    f -= 0.22 * _bump((ax - 1.95) / 0.18, (y + 3.7) / 0.7)  # alar crease
    f -= 0.45 * _bump((ax - 0.6) / 0.33, (y + 4.3) / 0.26)  # nostril
    # Upper lip: philtrum, vermilion; lower lip; the mouth crease between them.
    lip_x = _smoothstep((MOUTH_CORNER_X + 0.1 - ax) / 0.6)
    f += 0.85 * _bump(x / 1.9, (y + 6.0) / 1.7)  # the muzzle over the teeth
    f -= 0.1 * _bump(x / 0.28, (y + 5.4) / 0.6)  # philtrum groove
    f += 0.05 * _bump((ax - 0.4) / 0.2, (y + 5.4) / 0.6)  # philtral columns
    along = np.sqrt(np.clip(1.0 - (ax / MOUTH_CORNER_X) ** 2, 0.0, 1.0))
    v_up = (y - MOUTH_LINE_Y) / (0.12 + 0.85 * along)  # 0 on the mouth line, 1 at the border
    v_lo = (MOUTH_LINE_Y - y) / (0.15 + 0.95 * along)
    f += 0.34 * np.exp(-((v_up - 0.58) / 0.42) ** 2) * (v_up > 0) * lip_x * np.sqrt(along)
    f += 0.06 * np.exp(-((v_up - 1.02) / 0.1) ** 2) * lip_x * along  # white roll at the border  # upper vermilion
    f += 0.3 * np.exp(-((v_lo - 0.55) / 0.5) ** 2) * (v_lo > 0) * lip_x * np.sqrt(along)  # lower vermilion
    f -= 0.28 * _bump((y - MOUTH_LINE_Y) / 0.1) * lip_x  # mouth crease
    f -= 0.18 * _bump((ax - MOUTH_CORNER_X) / 0.35, (y - MOUTH_LINE_Y) / 0.3)  # commissures
    # Labiomental fold and chin.
    f -= 0.25 * _bump(x / 1.8, (y + 8.85) / 0.45)
    f += 0.35 * _bump(x / 1.5, (y + 10.4) / 0.9)
    # Cheekbones and the cheeks, bordered by the nasolabial folds.
    f += 0.32 * _bump((ax - 4.8) / 1.5, (y + 1.8) / 1.15, (z - 6.5) / 2.2)
    nl = (ax - 1.85) - 0.4 * (-4.0 - y)  # signed: > 0 lateral to the fold line
    cheek = _smoothstep(nl / 0.8) * _smoothstep((y + 8.2) / 1.2) * _smoothstep((-1.0 - y) / 1.5)
    f += 0.18 * cheek * _smoothstep((5.8 - ax) / 1.0)
    f -= 0.05 * np.exp(-(nl / 0.25) ** 2) * _smoothstep((y + 7.6) / 0.6) * _smoothstep((-3.8 - y) / 0.4)
    return f * front + _ear(ax, y, z)


EAR_CENTER = np.array([7.0, -1.1, -1.0])
"""Centre of the left ear's relief (cm); the ear canal lies in its concha."""


def _ear(ax, y, z):
    """The ear as a relief on the side of the head: a flap leaning out at the back and top,
    rimmed by the helix, with the concha hollow in front of the antihelix (cm)."""
    side = _smoothstep((ax - 5.0) / 1.0)
    tilt = np.deg2rad(15.0)
    dy, dz = y - EAR_CENTER[1], z - EAR_CENTER[2]
    a = dz * np.cos(tilt) + dy * np.sin(tilt)  # toward the face
    b = -dz * np.sin(tilt) + dy * np.cos(tilt)  # up the ear
    half_w = np.where(b > 0, 1.75, 1.75 - 0.45 * np.clip(-b / 3.0, 0, 1))
    rho = np.sqrt((a / half_w) ** 2 + (b / 3.1) ** 2)
    outline = _smoothstep((0.96 - rho) / 0.1)
    flare = 0.45 + 1.0 * np.clip((0.6 - a / 1.75) / 1.4, 0, 1) + 0.35 * np.clip(b / 3.1, 0, 1)
    lobe = np.clip((-b / 3.1 - 0.45) / 0.55, 0, 1)
    h = outline * (flare * (1.0 - 0.3 * lobe) + 0.3 * np.exp(-((rho - 0.86) / 0.07) ** 2))
    h -= 0.75 * _bump((a - 0.35) / 0.55, (b + 0.25) / 0.75) * outline  # concha
    h -= 0.35 * _bump((a + 0.2) / 0.3, (b - 1.6) / 0.9) * outline  # scaphoid fossa
    return h * side


def eye_shell(origin, d, eye_center):
    """Distance (cm) along each ray to the far side of the lid shell about ``eye_center``;
    ``-inf`` where the ray misses it."""
    rad = EYE_RADIUS + LID_THICKNESS
    oc = origin - eye_center
    b = np.einsum("...i,...i->...", oc, d)
    c = np.einsum("...i,...i->...", oc, oc) - rad * rad
    disc = b * b - c
    return np.where(disc > 0, -b + np.sqrt(np.maximum(disc, 0.0)), -np.inf)


def surface(u, s):
    """Skin points ``(..., 3)`` (cm) for parameters ``u`` (azimuth, rad) and ``s`` (cm)."""
    u, s = np.broadcast_arrays(np.asarray(u, float), np.asarray(s, float))
    origin, d = rays(u, s)
    r0 = base_radius(u, s)
    p0 = origin + r0[..., None] * d
    r = r0 + _features(p0)
    for sign in (1.0, -1.0):
        c = EYE_CENTER * np.array([sign, 1.0, 1.0])
        # Between the corners the socket gives way to the lid shell from the lower lid's edge
        # up to the crease, both at fixed elevations about the eye centre.
        rel = p0 - c
        elevation = np.arctan2(rel[..., 1], rel[..., 2])
        t = (sign * p0[..., 0] - CANTHUS_INNER_X) / (CANTHUS_OUTER_X - CANTHUS_INNER_X)
        across = _smoothstep((t - 0.02) / 0.1) * _smoothstep((0.98 - t) / 0.1)
        band = _smoothstep((LID_CREASE_ELEVATION - elevation) / 0.1) * _smoothstep(
            (elevation - LID_LOWER_ELEVATION) / 0.25)
        near = _smoothstep((2.1 - np.linalg.norm(rel, axis=-1)) / 0.4) * _smoothstep(rel[..., 2] / 0.3)
        r = r - 0.35 * across * band * near
        shell = eye_shell(origin, d, c)
        near = np.isfinite(shell)
        r = np.where(near, _smax(r, np.where(near, shell, 0.0), 0.18), r)
    return origin + r[..., None] * d
