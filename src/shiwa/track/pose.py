"""The head's pose from tracked points: a robust similarity, and its (yaw, pitch, roll).

The tracked points of a face are, up to the expression, a similarity of the rig's rest points::

    camera_point = scale * rotation @ rig_point + translation

``camera_points`` turns the tracker's pixels (x right, y down, z away from the camera) into a
right-handed frame that agrees with the rig's when the face looks at the camera (x right in the
image = the subject's left = +X, y up, z toward the camera): ``(x, -y, -z)``, a proper rotation
of the pixel frame, so no reflection enters the fit.

``fit_similarity`` is the weighted least-squares similarity (Umeyama's closed form with weights)
inside iteratively reweighted least squares with Tukey's biweight on the residuals, so points
moved by the expression (an open mouth, raised brows) lose their say in the pose. The points'
prior weights (``SolverBasis.pose_weights``) already favour those few controls move.

``head_angles`` reads the rotation as ``shiwa.frame.Frame.head`` means it:
``R = Ry(yaw) @ Rx(pitch) @ Rz(roll)`` (``shiwa.runtime.fields.head_rotation_matrix``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesdd as _dgesdd

from ..errors import ShiwaError

__all__ = ["DEFAULT_FOV_Y", "PoseFit", "camera_points", "fit_similarity", "head_angles", "focal_pixels",
           "undo_perspective", "pose_face"]

DEFAULT_FOV_Y = 20.0
"""The camera's vertical field of view assumed unless told, degrees: shiwa's render camera's
(``shiwa.render.camera.DEFAULT_FOV_Y``). A webcam's is wider (40-60 degrees)."""
PERSPECTIVE_ROUNDS = 2
"""Rounds of undoing the perspective and fitting the pose again."""
WARM_ITERATIONS = 1
"""Reweighting rounds of a pose fit started from the last frame's (``pose_face``'s ``start``)."""
WARM_PERSPECTIVE_ROUNDS = 1
"""Rounds of undoing the perspective after a pose fit started from the last frame's (whose own
pose undid it once before the fit)."""
WARM_MIN_INLIERS = 0.5
"""A pose fit started from the last frame's that keeps less of the prior weight than this is
done again from the prior weights."""
TUKEY_C = 4.685
"""Tukey's biweight constant (95 % efficiency for Gaussian residuals), in robust scale units."""


@dataclass(frozen=True)
class PoseFit:
    """``camera ≈ scale * rig @ rotation.T + translation``.

    scale : camera units (pixels) per rig unit (metres)
    rotation : (3, 3) proper rotation
    translation : (3,) camera units
    weights : (N,) the final robust weights in [0, 1] times the prior weights
    inlier_fraction : share of the prior weight the robust weights kept, in [0, 1]
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    weights: np.ndarray
    inlier_fraction: float

    def to_rig(self, camera: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points -> the rig frame (the head's turn and place removed)."""
        return (camera - self.translation) @ self.rotation / self.scale


def camera_points(pixels: np.ndarray) -> np.ndarray:
    """(N, 3) tracker pixels (x right, y down, z away) -> (N, 3) (x, -y, -z), same units."""
    p = np.asarray(pixels, dtype=np.float64)
    out = p.copy()
    out[:, 1:] *= -1.0
    return out


def focal_pixels(image_size: tuple[int, int], fov_y: float) -> float:
    """A pinhole camera's focal length in pixels from its vertical field of view (degrees)."""
    if not 0.0 < fov_y < 179.0:
        raise ShiwaError(f"expected a vertical field of view in (0, 179) degrees, got {fov_y!r}")
    return 0.5 * image_size[1] / math.tan(math.radians(0.5 * fov_y))


def undo_perspective(camera: np.ndarray, depth: np.ndarray, *, scale: float, focal: float,
                     image_size: tuple[int, int]) -> np.ndarray:
    """The camera-frame points (``camera_points``) as a weak-perspective camera would see them.

    A pinhole camera magnifies a point nearer than the face's reference depth ``Z0`` by
    ``Z0 / (Z0 - d)``; the similarity fit assumes one magnification for all. With the face's
    fitted ``scale`` (pixels per metre at the reference depth), ``Z0 = focal / scale`` metres,
    and each point's image offset from the principal point (the image centre) is scaled back
    by ``(Z0 - d) / Z0``, ``d`` (N,) its depth toward the camera relative to the reference,
    metres (from the fitted model). Depth (z) is left as it is.
    """
    z0 = focal / scale
    factor = np.minimum(np.maximum(1.0 - np.asarray(depth, dtype=np.float64) / z0, 0.2), 5.0)
    centre = np.array([0.5 * image_size[0], -0.5 * image_size[1]])
    out = np.array(camera, dtype=np.float64)
    out[:, :2] = centre + (out[:, :2] - centre) * factor[:, None]
    return out


def _det3(m: np.ndarray) -> float:
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _moments(src: np.ndarray) -> np.ndarray:
    """(N, 5) ``[src, 1, |src|^2]``: one product with it gives all the weighted sums a
    similarity fit needs (``_weighted_similarity``)."""
    out = np.empty((len(src), 5))
    out[:, :3] = src
    out[:, 3] = 1.0
    out[:, 4] = np.einsum("ij,ij->i", src, src)
    return out


def _weighted_similarity(src: np.ndarray, dst: np.ndarray, w: np.ndarray, moments: np.ndarray | None = None):
    """Weighted Umeyama: ``dst ≈ s R src + t`` minimising ``sum w |.|^2``.

    The moments come as sums over the points (``cov = sum w dst src^T / W - md ms^T``), two
    matrix products with ``moments`` (``_moments(src)``, computed once for a fit's rounds)
    rather than centred copies, and the 3 x 3 algebra on Python floats: this runs several
    times per tracked frame, where each small array operation costs more than its arithmetic."""
    aug = _moments(src) if moments is None else moments
    s0, s1, s2, wsum, sq = (w @ aug).tolist()  # sum w src, W, sum w |src|^2
    dw = ((dst.T * w) @ aug[:, :4]).tolist()  # sum w dst src^T | sum w dst
    ms = (s0 / wsum, s1 / wsum, s2 / wsum)
    md = [row[3] / wsum for row in dw]
    cov = np.array([[dw[r][c] / wsum - md[r] * ms[c] for c in range(3)] for r in range(3)])
    u, sig, vt, info = _dgesdd(cov)  # LAPACK directly: np.linalg.svd's checks cost more than a 3 x 3 SVD
    if info != 0:
        u, sig, vt = np.linalg.svd(cov)
    det = _det3(cov)  # the sign of det(u) det(vt), the singular values being >= 0
    g0, g1, g2 = sig.tolist()
    if det < 0.0 or (det == 0.0 and _det3(u) * _det3(vt) < 0.0):
        u = u * (1.0, 1.0, -1.0)
        g2 = -g2
    rot = u @ vt
    var = sq / wsum - (ms[0] * ms[0] + ms[1] * ms[1] + ms[2] * ms[2])
    scale = (g0 + g1 + g2) / var
    return scale, rot, np.array(md) - scale * (rot @ ms)


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D array, by partition (the same value, a fraction of the time)."""
    n = len(x)
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    p = np.partition(x, (k - 1, k))
    return 0.5 * float(p[k - 1] + p[k])


def fit_similarity(rig: np.ndarray, camera: np.ndarray, prior: np.ndarray, *, iterations: int = 3,
                   noise_floor: float = 1e-4, start: PoseFit | None = None) -> PoseFit:
    """Robust similarity taking ``rig`` (N, 3) onto ``camera`` (N, 3).

    prior : (N,) non-negative weights (how far each point is trusted to be rigid)
    iterations : reweighting rounds after the first weighted fit (Tukey's biweight on the
        residuals, scaled by their median)
    """
    rig = np.asarray(rig, dtype=np.float64)
    camera = np.asarray(camera, dtype=np.float64)
    prior = np.asarray(prior, dtype=np.float64)
    if rig.shape != camera.shape or rig.ndim != 2 or rig.shape[1] != 3 or prior.shape != rig.shape[:1]:
        raise ShiwaError(f"expected (N, 3) rig and camera points and (N,) weights, got {rig.shape}, "
                         f"{camera.shape} and {prior.shape}")
    if not (prior >= 0).all() or prior.sum() <= 0:
        raise ShiwaError("expected non-negative pose weights with a positive sum, got none positive")
    used = prior > 0
    if not used.all():  # points without a say cost nothing: fit on the others only
        full_prior = prior
        sub = None if start is None else PoseFit(start.scale, start.rotation, start.translation,
                                                 start.weights[used], start.inlier_fraction)
        fit = fit_similarity(rig[used], camera[used], prior[used], iterations=iterations, noise_floor=noise_floor,
                             start=sub)
        w = np.zeros_like(full_prior)
        w[used] = fit.weights
        return PoseFit(fit.scale, fit.rotation, fit.translation, w, fit.inlier_fraction)
    w = prior.copy() if start is None or start.weights.sum() <= 0 else np.asarray(start.weights, dtype=np.float64)
    return _robust_similarity(rig, camera, prior, w, iterations, noise_floor)


def _robust_similarity(rig: np.ndarray, camera: np.ndarray, prior: np.ndarray, w: np.ndarray, iterations: int,
                       noise_floor: float, aug: np.ndarray | None = None) -> PoseFit:
    """``fit_similarity``'s rounds on checked input, every ``prior`` positive, from weights ``w``
    (``aug``: ``_moments(rig)`` where the caller has it)."""
    aug = _moments(rig) if aug is None else aug
    s, rot, t = _weighted_similarity(rig, camera, w, aug)
    total = float(prior.sum())
    for _ in range(iterations):
        e = camera - rig @ (s * rot.T) - t
        res = np.sqrt(np.einsum("ij,ij->i", e, e))
        sigma = 1.4826 * _median(res)
        floor = noise_floor * s  # exact data must neither divide by zero nor drop good points
        u = res / (TUKEY_C * max(sigma, floor))
        w = prior * np.square(np.maximum(1.0 - u * u, 0.0))  # Tukey's biweight: (1 - u^2)^2 inside, 0 beyond
        if w.sum() <= 1e-9 * total:
            w = prior.copy()
            break
        s, rot, t = _weighted_similarity(rig, camera, w, aug)
    if not (math.isfinite(s) and s > 0):
        raise ShiwaError(f"expected a positive finite face scale from the pose fit, got {s!r}")
    return PoseFit(s, rot, t, w, float(w.sum()) / total)


def head_angles(rotation: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) radians with ``rotation = Ry(yaw) @ Rx(pitch) @ Rz(roll)``."""
    r = np.asarray(rotation, dtype=np.float64)
    # Ry(a) Rx(b) Rz(c): r[1,2] = -sin b, r[0,2] = sin a cos b, r[2,2] = cos a cos b,
    # r[1,0] = cos b sin c, r[1,1] = cos b cos c
    pitch = math.asin(max(-1.0, min(1.0, -float(r[1, 2]))))
    yaw = math.atan2(float(r[0, 2]), float(r[2, 2]))
    roll = math.atan2(float(r[1, 0]), float(r[1, 1]))
    return (yaw, pitch, roll)


def pose_face(points: np.ndarray, image_size: tuple[int, int], template: np.ndarray, prior: np.ndarray, *,
              fov_y: float | None = DEFAULT_FOV_Y, noise_floor: float = 1e-4, eye_centers: np.ndarray | None = None,
              eye_radius: float = 0.0, expression: np.ndarray | None = None, start: PoseFit | None = None):
    """(PoseFit, (N, 3) the points in the rig frame) of tracked pixel ``points`` (468, or 478
    with irises) against the rest ``template`` (468, 3) metres.

    The pose is fitted on the mesh points; then, with ``fov_y`` (degrees; None: weak
    perspective), the perspective is undone (``undo_perspective``: each point's depth from the
    posed template plus ``expression`` (468, 3) m, the irises' from ``eye_centers`` (2, 3)
    right then left, one ``eye_radius`` forward) and the pose fitted again, ``PERSPECTIVE_ROUNDS``
    times. The iris points' own depth is replaced by their eye front's under the fitted pose.

    ``start``: the last frame's fit (a tracked face moves little between frames). The
    perspective is then undone with its pose first, the robust fit starts from its weights with
    ``WARM_ITERATIONS`` reweighting rounds, and ``WARM_PERSPECTIVE_ROUNDS`` rounds follow: three
    weighted fits a frame instead of five (a fit that keeps under ``WARM_MIN_INLIERS`` of the
    prior weight is done again from the prior weights).
    """
    cam = camera_points(points)
    n = len(template)
    used = np.flatnonzero(prior > 0)
    if len(used) == 0 or (prior < 0).any():
        raise ShiwaError("expected non-negative pose weights with a positive sum, got none positive")
    tpl, pr = template[used], prior[used]
    aug = _moments(tpl)
    if len(cam) > n and eye_centers is None:
        raise ShiwaError("expected eye centres with iris points, got none")
    warm = start is not None and len(start.weights) == n and float(start.weights.take(used).sum()) > 0.0
    seen = cam
    if fov_y is not None:
        focal = focal_pixels(image_size, fov_y)
        model = template if expression is None else template + expression
        if len(cam) > n:
            front = np.asarray(eye_centers) + (0.0, 0.0, eye_radius)
            model = np.concatenate([model, np.repeat(front, (len(cam) - n) // 2, axis=0)])
        centroid = pr @ tpl / pr.sum()

        def undone(scale, rotation):
            depth = ((model - centroid) @ rotation.T)[:, 2]
            return undo_perspective(seen, depth, scale=scale, focal=focal, image_size=image_size)

    if warm:
        if fov_y is not None:
            cam = undone(start.scale, start.rotation)
        fit = _robust_similarity(tpl, cam.take(used, axis=0), pr, start.weights.take(used), WARM_ITERATIONS,
                                 noise_floor, aug)
        if fit.inlier_fraction < WARM_MIN_INLIERS:  # the face jumped or the last pose was poor: start afresh
            warm, cam = False, seen
    if not warm:
        fit = _robust_similarity(tpl, cam.take(used, axis=0), pr, pr.copy(), 3 if fov_y is None else 2, noise_floor,
                                 aug)
    if fov_y is not None:
        s, rot = fit.scale, fit.rotation
        for _ in range(WARM_PERSPECTIVE_ROUNDS if warm else PERSPECTIVE_ROUNDS):  # the scale and turn improve
            cam = undone(s, rot)
            s, rot, t = _weighted_similarity(tpl, cam.take(used, axis=0), fit.weights, aug)  # the robust weights kept
        fit = PoseFit(s, rot, t, fit.weights, fit.inlier_fraction)
    w = np.zeros(n)
    w[used] = fit.weights
    fit = PoseFit(fit.scale, fit.rotation, fit.translation, w, fit.inlier_fraction)
    if len(cam) > n and eye_centers is not None:
        # the tracker's iris depth is a guess that, through a turned head, would leak into the
        # iris's place across the face: take the depth of the eye's front from the pose instead
        front = np.asarray(eye_centers) + (0.0, 0.0, eye_radius)
        z = (fit.scale * front @ fit.rotation.T + fit.translation)[:, 2]
        cam = cam.copy()
        cam[n:, 2] = np.repeat(z, (len(cam) - n) // 2)
    return fit, fit.to_rig(cam)
