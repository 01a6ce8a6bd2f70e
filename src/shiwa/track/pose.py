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

from ..errors import ShiwaError

__all__ = ["PoseFit", "camera_points", "fit_similarity", "head_angles"]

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


def _weighted_similarity(src: np.ndarray, dst: np.ndarray, w: np.ndarray):
    """Weighted Umeyama: ``dst ≈ s R src + t`` minimising ``sum w |.|^2``."""
    wsum = w.sum()
    ms = w @ src / wsum
    md = w @ dst / wsum
    a = src - ms
    b = dst - md
    cov = (b * w[:, None]).T @ a / wsum
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        d[2] = -1.0
    rot = (u * d) @ vt
    var = float((w * (a * a).sum(axis=1)).sum() / wsum)
    scale = float((sig * d).sum() / var)
    return scale, rot, md - scale * rot @ ms


def fit_similarity(rig: np.ndarray, camera: np.ndarray, prior: np.ndarray, *, iterations: int = 4,
                   noise_floor: float = 1e-4) -> PoseFit:
    """Robust similarity taking ``rig`` (N, 3) onto ``camera`` (N, 3).

    prior : (N,) non-negative weights (how far each point is trusted to be rigid)
    iterations : reweighting rounds after the first weighted fit (Tukey's biweight on the
        residuals, scaled by their weighted median absolute value)
    """
    rig = np.asarray(rig, dtype=np.float64)
    camera = np.asarray(camera, dtype=np.float64)
    prior = np.asarray(prior, dtype=np.float64)
    if rig.shape != camera.shape or rig.ndim != 2 or rig.shape[1] != 3 or prior.shape != rig.shape[:1]:
        raise ShiwaError(f"expected (N, 3) rig and camera points and (N,) weights, got {rig.shape}, "
                         f"{camera.shape} and {prior.shape}")
    if not (prior >= 0).all() or prior.sum() <= 0:
        raise ShiwaError("expected non-negative pose weights with a positive sum, got none positive")
    w = prior.copy()
    s, rot, t = _weighted_similarity(rig, camera, w)
    for _ in range(iterations):
        res = np.linalg.norm(camera - (s * rig @ rot.T + t), axis=1)
        used = prior > 0
        sigma = 1.4826 * float(np.median(res[used]))
        floor = noise_floor * s  # exact data must neither divide by zero nor drop good points
        u = res / (TUKEY_C * max(sigma, floor))
        robust = np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)
        w = prior * robust
        if w.sum() <= 1e-9 * prior.sum():
            w = prior.copy()
            break
        s, rot, t = _weighted_similarity(rig, camera, w)
    if not (math.isfinite(s) and s > 0):
        raise ShiwaError(f"expected a positive finite face scale from the pose fit, got {s!r}")
    return PoseFit(s, rot, t, w, float(w.sum() / prior.sum()))


def head_angles(rotation: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) radians with ``rotation = Ry(yaw) @ Rx(pitch) @ Rz(roll)``."""
    r = np.asarray(rotation, dtype=np.float64)
    # Ry(a) Rx(b) Rz(c): r[1,2] = -sin b, r[0,2] = sin a cos b, r[2,2] = cos a cos b,
    # r[1,0] = cos b sin c, r[1,1] = cos b cos c
    pitch = math.asin(max(-1.0, min(1.0, -float(r[1, 2]))))
    yaw = math.atan2(float(r[0, 2]), float(r[2, 2]))
    roll = math.atan2(float(r[1, 0]), float(r[1, 1]))
    return (yaw, pitch, roll)
