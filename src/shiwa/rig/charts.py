"""The charts of the wrinkle regions, placed from landmarks (see ``wrinkles.py``).

A chart maps a point ``x`` (with its normal ``n``) to ``(a, window)``: ``a`` the coordinate
across the contour stack and ``window`` in [0, 1] the smooth (C2) fall-off along the contours,
times a facing fade, zero outside the region. Contours sit at ``contours (N,)`` in ``a`` with
target offsets ``radii (N,)`` (metres, + out, - in, zero at both ends) and slides ``slide (N,)``
(metres along ``direction(x, n)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["Chart", "FaceFrame", "build_charts", "smoother", "band"]


def smoother(x):
    """C2 step 0 -> 1 on [0, 1] (``6x^5 - 15x^4 + 10x^3``), clamped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def band(s, lo: float, hi: float, ramp_lo: float, ramp_hi: float | None = None):
    """Smooth window: 0 outside ``[lo, hi]``, 1 inside once past the ramps."""
    ramp_hi = ramp_lo if ramp_hi is None else ramp_hi
    return smoother((s - lo) / ramp_lo) * smoother((hi - s) / ramp_hi)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _tangent(d, n):
    """Unit projection of direction(s) ``d`` onto the planes normal to ``n (k, 3)``."""
    d = np.broadcast_to(d, n.shape)
    t = d - np.sum(d * n, axis=1, keepdims=True) * n
    length = np.linalg.norm(t, axis=1, keepdims=True)
    return np.divide(t, length, out=np.zeros_like(t), where=length > 1e-12)


@dataclass(frozen=True)
class FaceFrame:
    """The face's own frame from landmarks: origin between the inner brows, ``ex`` to the
    subject's left, ``ey`` up, ``ez`` forward; ``iod`` the outer eye-corner distance (m)."""

    origin: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    ez: np.ndarray
    iod: float

    @classmethod
    def from_landmarks(cls, lm) -> FaceFrame:
        ex = _unit(lm["eye_outer_left"] - lm["eye_outer_right"])
        up = lm["forehead_top"] - lm["chin"]
        ey = _unit(up - np.dot(up, ex) * ex)
        ez = np.cross(ex, ey)
        origin = 0.5 * (lm["brow_inner_left"] + lm["brow_inner_right"])
        iod = float(np.linalg.norm(lm["eye_outer_left"] - lm["eye_outer_right"]))
        return cls(origin, ex, ey, ez, iod)

    def local(self, x):
        q = np.asarray(x) - self.origin
        return np.stack([q @ self.ex, q @ self.ey, q @ self.ez], axis=-1)

    def world_dir(self, d):
        d = np.asarray(d)
        return d[..., :1] * self.ex + d[..., 1:2] * self.ey + d[..., 2:3] * self.ez


@dataclass(frozen=True, eq=False)
class Chart:
    name: str
    drivers: dict
    contours: np.ndarray
    radii: np.ndarray
    slide: np.ndarray
    evaluate: Callable  # (x (k,3), n (k,3), margin) -> (a (k,), s (k,), window (k,))
    direction: Callable  # (x, n) -> (k, 3) unit tangents of the slide
    frame: FaceFrame | None = None
    disk: tuple[float, float, float] | None = None  # (x, y, radius) in the frame: holds the support
    modulate: Callable | None = None  # (contour index (k,), s (k,)) -> factor on that contour's radius

    def coords(self, x, n):
        """(a, s, window) of points ``x (k, 3)`` with normals ``n``."""
        return self.evaluate(x, n, 0.0)

    def contour_factor(self, i, s):
        """Factor (k,) on contour ``i``'s radius at ``s`` along it (1 where not modulated)."""
        return np.ones(np.shape(s)) if self.modulate is None else self.modulate(i, s)

    def window(self, x, n, margin: float = 0.0):
        a, _, w = self.evaluate(x, n, margin)
        lo, hi = self.contours[0] - margin, self.contours[-1] + margin
        return np.where((a >= lo) & (a <= hi), w, 0.0)

    def candidates(self, x, margin: float = 0.0):
        """Indices of the points that may lie in the support (a disk in the face's front view)."""
        if self.frame is None or self.disk is None:
            return np.arange(len(x))
        q = (np.asarray(x) - self.frame.origin) @ np.stack([self.frame.ex, self.frame.ey], axis=1)
        cx, cy, r = self.disk
        return np.flatnonzero((q[:, 0] - cx) ** 2 + (q[:, 1] - cy) ** 2 <= (r + margin) ** 2)

    def slide_direction(self, x, n):
        return self.direction(x, n)


def _fade(n, d, lo=0.15, hi=0.55):
    """Facing fade: 0 where the normal turns away from ``d`` (per row or one vector)."""
    c = np.sum(n * np.broadcast_to(d, n.shape), axis=1)
    return smoother((c - lo) / (hi - lo))


def _stack(n_contours: int, depth: float, ridge: float, env=None):
    """Radii of an alternating stack ``[0, -depth, +ridge, -depth, ..., -depth, 0]`` under a
    smooth envelope over the stack (``env(u)``, u in [0, 1])."""
    u = np.linspace(0.0, 1.0, n_contours)
    r = np.where(np.arange(n_contours) % 2 == 1, -depth, ridge)
    e = np.sqrt(np.sin(np.pi * u)) if env is None else env(u)
    r = r * e
    r[0] = r[-1] = 0.0
    return r


def _forehead(lm, fr: FaceFrame, p, scale, edge):
    L = {k: fr.local(lm[k]) for k in lm}
    H = float(L["forehead_top"][1])
    if H <= 0:
        H = 0.35 * fr.iod
    # The paper's cylinder: vertical axis, circle (x, z) through the outer brows and the
    # forehead's midline (half-way between the inner brows and the forehead top).
    pts = np.array([[L["brow_outer_right"][0], L["brow_outer_right"][2]],
                    [L["brow_outer_left"][0], L["brow_outer_left"][2]],
                    [0.0, 0.5 * (L["forehead_top"][2] + 0.0)]])
    (x1, z1), (x2, z2), (x3, z3) = pts
    det = 2.0 * (x1 * (z2 - z3) + x2 * (z3 - z1) + x3 * (z1 - z2))
    if abs(det) < 1e-12:
        cx, cz, R = 0.0, z3 - 1.0 * fr.iod, 1.0 * fr.iod
    else:
        s1, s2, s3 = x1 * x1 + z1 * z1, x2 * x2 + z2 * z2, x3 * x3 + z3 * z3
        cx = (s1 * (z2 - z3) + s2 * (z3 - z1) + s3 * (z1 - z2)) / det
        cz = (s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1)) / det
        R = float(np.hypot(x3 - cx, z3 - cz))
    if not 0.5 * fr.iod <= R <= 5.0 * fr.iod:  # nearly flat or oddly curved: a plausible radius
        R = float(np.clip(R, 0.5 * fr.iod, 5.0 * fr.iod))
        cx, cz = 0.0, z3 - R

    s_mid = R * np.arctan2(0.0 - cx, z3 - cz)  # s = 0 on the face's midline, not the axis's

    def arc(q):
        return R * np.arctan2(q[..., 0] - cx, q[..., 2] - cz) - s_mid

    # The contours follow the brows' arch half-way: h(s) = c0 + c1 s^2 + c2 s^4 fitted.
    names = [f"brow_{k}_{side}" for k in ("inner", "mid", "outer") for side in ("left", "right")]
    bs = np.array([arc(L[k]) for k in names])
    by = np.array([L[k][1] for k in names])
    A = np.stack([np.ones_like(bs), bs**2, bs**4], axis=1)
    coef = np.linalg.lstsq(A, by, rcond=None)[0]
    s_outer = float(np.mean(np.abs(bs[4:])))
    s_inner = float(np.mean(np.abs(bs[:2])))
    kappa = 0.3  # the lines follow the brows' arch this much
    wobble = 0.0004 * scale / kappa

    def height(s):
        s = np.clip(np.abs(s), 0.0, s_outer)
        # a gentle waviness shared by all lines (even in s: the two sides mirror)
        return coef[1] * s**2 + coef[2] * s**4 + wobble * np.cos(2.0 * np.pi * s / (0.7 * s_outer))

    # The lines start just above the brows (the frontalis lifts the lowest with the brows and
    # compresses the rest toward the hairline) and reach most of the way up.
    a_lo, a_hi = 0.02 * H, 0.88 * H
    # Over the midline the two halves cross-fade; there the lines start higher (at a_mid),
    # leaving the glabella's lines room below (a vertex has two region slots).
    a_mid = 0.18 * H
    k = max(3, int(round((a_hi - a_lo) / (p.period * scale))))
    contours = np.linspace(a_lo, a_hi, 2 * k + 1)
    radii = _stack(2 * k + 1, p.depth * scale, p.ridge * scale,
                   env=lambda u: np.sqrt(np.sin(np.pi * u)) * (1.0 - 0.3 * u))
    u = np.linspace(0.0, 1.0, 2 * k + 1)
    # Skin pushed up by the brows: low contours slide most, the top one not at all.
    slide = p.shift * scale * smoother(u / 0.2) * np.clip((1.0 - u) / 0.8, 0.0, 1.0)
    m = max(0.1 * s_inner, 0.0015 * scale)  # half-width of the halves' cross-fade
    # the lowest lines fade out toward the midline over these (m): a soft break, not a notch
    ramp_a, ramp_s = 0.2 * H, 1.0 * s_inner
    s_out = 1.05 * s_outer
    # Lines vary in strength along their length, each with its own wavelength, so that they
    # break up as real forehead lines do instead of running as uniform stripes.
    wavelength = s_out * (0.55 + 0.5 * np.abs(np.sin(1.7 * np.arange(len(contours)) + 0.4)))

    def modulate(i, s):
        return 1.0 - 0.3 * (0.5 - 0.5 * np.cos(2.0 * np.pi * s / wavelength[i]))

    def make(sigma):
        def evaluate(x, n, margin):
            q = fr.local(x)
            s = arc(q)
            a = q[:, 1] - kappa * height(s)
            r = np.hypot(q[:, 0] - cx, q[:, 2] - cz)
            radial = fr.world_dir(np.stack([q[:, 0] - cx, np.zeros_like(r), q[:, 2] - cz], axis=1) / r[:, None])
            w = band(s, -s_out - margin, s_out + margin, 0.45 * s_out)
            w *= smoother((sigma * s + m + margin) / (2.0 * m + 2 * margin)) if margin else smoother((sigma * s + m) / (2.0 * m))
            w *= _fade(n, radial)
            w *= (r > 0.7 * R) & (np.abs(s / R) < 1.6)
            w *= 1.0 - (1.0 - smoother((a - a_mid) / ramp_a)) * (1.0 - smoother((np.abs(s) - m - 2.2 * edge) / ramp_s))
            return a, s, w

        def direction(x, n):
            return _tangent(fr.ey, n)

        side = "left" if sigma > 0 else "right"
        return Chart(f"forehead_{side}",
                     {f"frontalis_inner_{side}": 0.5, f"frontalis_outer_{side}": 0.5},
                     contours, radii, slide, evaluate, direction, fr,
                     (0.0, 0.5 * (a_lo + a_hi), float(np.hypot(1.1 * s_out, 0.5 * (a_hi - a_lo) + 0.5 * H))),
                     modulate)

    return [make(+1.0), make(-1.0)], (a_mid, m, H, arc)


def _glabella(lm, fr: FaceFrame, p, scale, forehead, edge):
    """Vertical lines between the brows, reaching up into the forehead's lowest lines; there
    they leave the forehead halves' cross-fade band free (a vertex has two region slots)."""
    a_lo, m, H, arc = forehead
    L = {k: fr.local(lm[k]) for k in lm}
    P = p.period * scale
    # One furrow each side, ~0.85 P from the midline (the "11" lines), ridges outside them; the
    # middle (|a| < 0.55 P) stays flat, so the strip the forehead halves need above the brows
    # cuts nothing visible.
    contours = np.array([-1.5, -1.2, -0.85, -0.55, 0.55, 0.85, 1.2, 1.5]) * P
    radii = np.array([0.0, p.ridge, -p.depth, 0.0, 0.0, -p.depth, p.ridge, 0.0]) * scale
    # the skin is pushed toward the midline (the furrows most), not at all in the flat middle
    slide = -p.shift * scale * np.sign(contours) * np.array([0.0, 0.6, 1.0, 0.0, 0.0, 1.0, 0.6, 0.0])
    y_bot = 0.75 * float(L["glabella"][1])
    y_top = float(a_lo + 0.2 * H)
    # The gap keeps the glabella's support (and its ring of zero offset) two edges clear of the
    # forehead halves' cross-fade band (and theirs), so no vertex needs three regions.
    ramp = 0.0015 * scale
    y_gap, gap_x = a_lo - 2.0 * edge - ramp - 0.001 * scale, 1.1 * m + 2.2 * edge + 0.0005 * scale
    if y_top - y_bot < 0.5 * P:
        y_bot = y_top - 1.5 * P
    length = y_top - y_bot
    yc = 0.5 * (y_top + y_bot)
    tau = 0.35  # the lines fan out a little upward

    def evaluate(x, n, margin):
        q = fr.local(x)
        a = q[:, 0] / (1.0 + tau * (q[:, 1] - yc) / length)
        w = band(q[:, 1], y_bot - margin, y_top + margin, 0.3 * length, 0.35 * length)
        w *= _fade(n, fr.ez)
        w *= q[:, 2] > -0.2 * fr.iod
        w *= 1.0 - smoother((q[:, 1] - y_gap) / ramp) * (1.0 - smoother((np.abs(arc(q)) - gap_x) / ramp))
        return a, q[:, 1], w

    def direction(x, n):
        return _tangent(fr.ex, n)

    return Chart("glabella", {"corrugator_left": 0.45, "corrugator_right": 0.45, "procerus": 0.3},
                 contours, radii, slide, evaluate, direction, fr,
                 (0.0, yc, 1.2 * np.hypot(contours[-1] * (1.0 + tau), 0.5 * length)))


def _mean_normal(vertices, normals, centre, radius, fallback):
    d = np.linalg.norm(vertices - centre, axis=1)
    near = (d < radius) & (normals @ fallback > 0.0)
    if near.sum() < 3:
        return _unit(fallback)
    return _unit(normals[near].mean(axis=0))


def _crows_feet(lm, fr: FaceFrame, p, scale, vertices, normals):
    out = []
    rho0, rho1 = 0.07 * fr.iod, 0.28 * fr.iod
    phi0, phi1 = np.radians(-55.0), np.radians(40.0)
    dphi = 0.5 * p.period * scale / 0.015
    k = max(2, int(round((phi1 - phi0) / (2.0 * dphi))))
    contours = np.linspace(phi0, phi1, 2 * k + 1)
    radii = _stack(2 * k + 1, p.depth * scale, p.ridge * scale)
    slide = p.shift * scale * np.sqrt(np.sin(np.pi * np.linspace(0, 1, 2 * k + 1)))
    # rays of different lengths: the middle ones longest, others ending sooner
    ends = rho0 + (rho1 - rho0) * (0.6 + 0.4 * np.abs(np.cos(1.3 * np.arange(2 * k + 1) - 0.5)))

    def ray_length(i, rho):
        return smoother((ends[i] - rho) / (0.35 * (rho1 - rho0)))

    for sigma, side in ((1.0, "left"), (-1.0, "right")):
        c = lm[f"eye_outer_{side}"]
        guess = _unit(sigma * 0.6 * fr.ex + 0.8 * fr.ez)
        nc = _mean_normal(vertices, normals, c + sigma * 0.12 * fr.iod * fr.ex, 0.1 * fr.iod, guess)
        e1 = _unit(sigma * fr.ex - np.dot(sigma * fr.ex, nc) * nc)
        e2 = np.cross(nc, e1) * sigma
        e2 = e2 if np.dot(e2, fr.ey) > 0 else -e2

        def evaluate(x, n, margin, c=c, nc=nc, e1=e1, e2=e2):
            q = x - c
            u, w2, h = q @ e1, q @ e2, q @ nc
            rho = np.hypot(u, w2)
            phi = np.arctan2(w2, u)
            span = rho1 - rho0
            w = band(rho, rho0 - margin, rho1 + margin, 0.3 * span, 0.45 * span)
            w *= 1.0 - 0.4 * np.clip((rho - rho0) / span, 0.0, 1.0)
            w *= _fade(n, nc, 0.1, 0.45)
            w *= np.abs(h) < 0.15 * fr.iod
            return phi, rho, w

        def direction(x, n, c=c, e1=e1, e2=e2):
            q = x - c
            phi = np.arctan2(q @ e2, q @ e1)
            return _tangent(-(np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2), n)

        cl = fr.local(c)
        out.append(Chart(f"crows_feet_{side}", {f"orbicularis_oculi_{side}": 1.0},
                         contours, radii, slide, evaluate, direction, fr, (cl[0], cl[1], 1.05 * rho1),
                         ray_length))
    return out


def _polyline_coords(q2, curve):
    """Arc length ``s`` and signed distance ``d`` (+ to the left of travel) of 2-D points
    ``q2 (k, 2)`` to the polyline ``curve (m, 2)``; also the unit left normal there."""
    a, b = curve[:-1], curve[1:]
    seg = b - a
    seg_len = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    rel = q2[:, None, :] - a[None]
    t = np.clip(np.einsum("kmj,mj->km", rel, seg) / seg_len**2, 0.0, 1.0)
    foot = a[None] + t[..., None] * seg[None]
    dist = np.linalg.norm(q2[:, None, :] - foot, axis=2)
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(q2))
    tj = t[rows, j]
    s = cum[j] + tj * seg_len[j]
    # Beyond the ends, continue the end segments straight so s and d stay smooth.
    dirs = seg[j] / seg_len[j, None]
    left = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    r = q2 - a[j]
    s = np.where((j == 0) & (tj == 0.0), np.sum(r * dirs, axis=1), s)
    r_end = q2 - b[j]
    s = np.where((j == len(seg) - 1) & (tj == 1.0), cum[-1] + np.sum(r_end * dirs, axis=1), s)
    d = np.sum(r * left, axis=1)
    return s, d, left, cum[-1]


def _nasolabial(lm, fr: FaceFrame, p, scale):
    L = {k: fr.local(lm[k]) for k in lm}
    out = []
    mw = 0.5 * abs(L["mouth_left"][0] - L["mouth_right"][0])
    nt, ul = L["nose_tip"], L["upper_lip"]
    w = p.period * scale
    # A soft fold: a broad furrow with the cheek's bulge rolling over it from the lateral side
    # (the medial side, by the lip, stays nearly flat).
    contours = np.array([-1.0, -0.45, 0.0, 0.55, 1.15, 1.9]) * w
    radii = np.array([0.0, 0.1 * p.ridge, -p.depth, p.ridge, 0.55 * p.ridge, 0.0]) * scale
    slide = -p.shift * scale * np.array([0.0, 0.0, 0.3, 1.0, 0.7, 0.0])
    for sigma, side in ((1.0, "left"), (-1.0, "right")):
        mouth = L[f"mouth_{side}"]
        # from the nose wing, curving out around the mouth corner, ending beside and a little
        # below it
        A = np.array([sigma * 0.22 * fr.iod, nt[1] - 0.25 * (nt[1] - ul[1])])
        B = np.array([sigma * 1.2 * mw, mouth[1] - 0.12 * mw])
        d = B - A
        perp = sigma * np.array([-d[1], d[0]]) / np.linalg.norm(d)
        C = 0.5 * (A + B) + 0.2 * np.linalg.norm(d) * perp
        tt = np.linspace(0.0, 1.0, 64)[:, None]
        curve = (1 - tt) ** 2 * A + 2 * (1 - tt) * tt * C + tt**2 * B
        # signed distance positive toward the cheek (lateral)
        sign = sigma  # travel is downward, so left of travel is lateral on the left side
        z_min = float(mouth[2]) - 0.25 * fr.iod
        outward = _unit(fr.ez + sigma * 0.5 * fr.ex)

        def evaluate(x, n, margin, curve=curve, sign=sign, z_min=z_min, outward=outward):
            q = fr.local(x)
            s, dd, _, total = _polyline_coords(q[:, :2], curve)
            win = band(s, -margin, total + margin, 0.25 * total, 0.45 * total)
            win *= _fade(n, outward, 0.05, 0.4)
            win *= q[:, 2] > z_min
            return sign * dd, s, win

        def direction(x, n, curve=curve, sign=sign):
            q = fr.local(x)
            _, _, left, _ = _polyline_coords(q[:, :2], curve)
            lateral = sign * np.concatenate([left, np.zeros((len(left), 1))], axis=1)
            return _tangent(fr.world_dir(lateral), n)

        out.append(Chart(f"nasolabial_{side}",
                         {f"zygomaticus_major_{side}": 0.7, f"levator_labii_superioris_{side}": 0.5},
                         contours, radii, slide, evaluate, direction, fr,
                         (C[0], C[1], 0.5 * np.linalg.norm(d) + 0.15 * np.linalg.norm(d) + 1.5 * contours[-1])))
    return out


def _bunny(lm, fr: FaceFrame, p, scale):
    L = {k: fr.local(lm[k]) for k in lm}
    out = []
    alpha = np.radians(45.0)
    h = 0.5 * p.period * scale
    contours = np.arange(-3, 4) * h
    radii = _stack(7, p.depth * scale, p.ridge * scale)
    slide = p.shift * scale * np.sqrt(np.sin(np.pi * np.linspace(0, 1, 7)))
    for sigma, side in ((1.0, "left"), (-1.0, "right")):
        ei = L[f"eye_inner_{side}"]
        centre = np.array([sigma * 0.42 * abs(ei[0]), ei[1] + 0.28 * (L["nose_tip"][1] - ei[1])])
        along = np.array([sigma * np.cos(alpha), -np.sin(alpha)])
        across = np.array([sigma * np.sin(alpha), np.cos(alpha)])
        z_min = float(ei[2]) - 0.06 * fr.iod
        outward = _unit(fr.ez + sigma * 0.6 * fr.ex)
        length = 4.0 * h

        def evaluate(x, n, margin, centre=centre, along=along, across=across, z_min=z_min, outward=outward, sigma=sigma):
            q = fr.local(x)
            q2 = q[:, :2] - centre
            a = q2 @ across
            s = q2 @ along
            w = band(s, -length - margin, length + margin, 0.6 * length)
            w *= smoother((sigma * q[:, 0] - 0.1 * h) / (0.6 * h))
            w *= _fade(n, outward, 0.05, 0.4)
            w *= q[:, 2] > z_min
            return a, s, w

        def direction(x, n, across=across):
            return _tangent(fr.world_dir(np.append(across, 0.0)), n)

        out.append(Chart(f"bunny_{side}",
                         {f"levator_labii_superioris_{side}": 0.6, "procerus": 0.4},
                         contours, radii, slide, evaluate, direction, fr,
                         (centre[0], centre[1], 1.2 * np.hypot(length, contours[-1]))))
    return out


def _local_spacing(vertices, fr: FaceFrame) -> float:
    """About the longest edge length (m) between the brows, from nearest-neighbour distances."""
    from scipy.spatial import cKDTree

    near = vertices[np.linalg.norm(vertices - fr.origin, axis=1) < 0.25 * fr.iod]
    if len(near) < 8:
        return 0.1 * fr.iod
    d, _ = cKDTree(near).query(near, k=2)
    return float(1.5 * np.median(d[:, 1]))


def build_charts(vertices, normals, lm, params, scale, *, edge: float | None = None):
    """[(Chart, RegionParams)] of every enabled region, in ``REGION_NAMES`` order. ``edge``:
    the mesh's edge length between the brows (m), estimated from ``vertices`` when None."""
    fr = FaceFrame.from_landmarks(lm)
    out = []
    edge = _local_spacing(vertices, fr) if edge is None else float(edge)
    fh, fh_geometry = _forehead(lm, fr, params.forehead, scale, edge)
    if params.forehead.enabled:
        out += [(c, params.forehead) for c in fh]
    if params.glabella.enabled:
        out.append((_glabella(lm, fr, params.glabella, scale, fh_geometry, edge), params.glabella))
    if params.crows_feet.enabled:
        out += [(c, params.crows_feet) for c in _crows_feet(lm, fr, params.crows_feet, scale, vertices, normals)]
    if params.nasolabial.enabled:
        out += [(c, params.nasolabial) for c in _nasolabial(lm, fr, params.nasolabial, scale)]
    if params.bunny.enabled:
        out += [(c, params.bunny) for c in _bunny(lm, fr, params.bunny, scale)]
    return out
