"""How one face's tracked rest shape changes as the head turns: a per-face correction.

The tracker's points change shape as a head turns, in ways a rigid pose with the camera's
perspective undone does not take back (docs/benchmarks.md, the track benchmark): the solver
would read that change as an expression. It is the face's own (a correction measured on one
face makes another face's readings worse), so it is measured per face: frames of the resting
face while the head turns slowly (``ExpressionSolver.calibrate_turns``).

``TurnCorrection`` models each point's offset from the rest shape, in the rig frame, as a
quadratic in the head's angles relative to the rest pose (yaw, pitch, roll, their squares and
their products: nine terms, no constant, since the rest pose itself is the zero), fitted by
ridge least squares over the calibration frames. Angles outside the range the calibration
covered are clipped to it, so the quadratic is never extrapolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError

__all__ = ["TurnCorrection", "MIN_TURN_DEG", "turn_features"]

MIN_TURN_DEG = 6.0
"""The least span of yaw and of pitch (degrees, largest minus smallest) a calibration must
cover: a narrower sweep does not tell the quadratic's terms apart."""
RIDGE = 1e-3
"""The ridge weight, relative to the mean of the features' squares."""


def turn_features(angles: np.ndarray) -> np.ndarray:
    """(N, 9) the quadratic's terms of (N, 3) (yaw, pitch, roll) radians."""
    a = np.atleast_2d(np.asarray(angles, dtype=np.float64))
    y, p, r = a[:, 0], a[:, 1], a[:, 2]
    return np.stack([y, p, r, y * y, p * p, r * r, y * p, y * r, p * r], axis=1)


@dataclass(frozen=True)
class TurnCorrection:
    """Per point, its offset from the rest shape as the head turns.

    coefficients : (9, P * 3) the quadratic's coefficients per coordinate (metres)
    low, high : (3,) the (yaw, pitch, roll) range the calibration covered, radians
    frames : how many frames it was fitted on
    rms : the calibration frames' rms offset before and after the correction, metres
    """

    coefficients: np.ndarray
    low: np.ndarray
    high: np.ndarray
    frames: int
    rms: tuple[float, float]

    @property
    def points(self) -> int:
        return self.coefficients.shape[1] // 3

    @classmethod
    def fit(cls, angles: np.ndarray, offsets: np.ndarray) -> TurnCorrection:
        """From (N, 3) head angles (radians, relative to the rest pose) and (N, P, 3) the
        points' offsets from the rest shape in the rig frame."""
        angles = np.asarray(angles, dtype=np.float64)
        offsets = np.asarray(offsets, dtype=np.float64)
        if angles.ndim != 2 or angles.shape[1] != 3 or offsets.ndim != 3 or offsets.shape[2] != 3 \
                or len(angles) != len(offsets):
            raise ShiwaError(f"turn calibration: expected (N, 3) angles and (N, P, 3) offsets, got "
                             f"{angles.shape} and {offsets.shape}")
        span = np.degrees(angles.max(axis=0) - angles.min(axis=0)) if len(angles) else np.zeros(3)
        if len(angles) < 12 or span[0] < MIN_TURN_DEG or span[1] < MIN_TURN_DEG:
            raise ShiwaError(
                f"turn calibration: expected at least 12 frames of the resting face with the head turning "
                f"{MIN_TURN_DEG:.0f} degrees or more left-right and up-down, got {len(angles)} frames spanning "
                f"{span[0]:.1f} degrees of yaw and {span[1]:.1f} of pitch")
        f = turn_features(angles)
        y = offsets.reshape(len(offsets), -1)
        lam = RIDGE * float((f * f).mean()) * len(f)
        coef = np.linalg.solve(f.T @ f + lam * np.eye(f.shape[1]), f.T @ y)
        before = float(np.sqrt((y * y).mean()))
        left = y - f @ coef
        after = float(np.sqrt((left * left).mean()))
        return cls(coef, angles.min(axis=0), angles.max(axis=0), len(angles), (before, after))

    def offsets(self, angles) -> np.ndarray:
        """(P, 3) the points' offsets (metres, rig frame) at (yaw, pitch, roll) radians, the
        angles first clipped to the calibrated range."""
        a = np.clip(np.asarray(angles, dtype=np.float64), self.low, self.high)
        if not np.isfinite(a).all():
            raise ShiwaError(f"expected finite head angles, got {angles!r}")
        return (turn_features(a) @ self.coefficients).reshape(-1, 3)

    def describe(self) -> str:
        lo, hi = np.degrees(self.low), np.degrees(self.high)
        return (f"turn calibration from {self.frames} frames (yaw {lo[0]:.0f} to {hi[0]:.0f}, pitch {lo[1]:.0f} to "
                f"{hi[1]:.0f}, roll {lo[2]:.0f} to {hi[2]:.0f} degrees): rest-shape change "
                f"{1e3 * self.rms[0]:.2f} -> {1e3 * self.rms[1]:.2f} mm rms")
