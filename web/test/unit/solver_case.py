"""Python's answers for the TypeScript solver's unit test (ExpressionSolver.test.ts).

Prints one JSON object: the served basis (``default_basis().to_dict()``, what the page
fetches), a sequence of synthetic tracked faces (the basis's own points, expressions blended
with the jaw as the solver models them, turned, scaled into pixels, with noise) and what
``shiwa.track.solver.ExpressionSolver`` answers for each frame in order (its smoothness carries
over), then the same after ``calibrate`` on resting frames of a face of another shape.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from shiwa.runtime.fields import head_rotation_matrix
from shiwa.track.pose import DEFAULT_FOV_Y, focal_pixels
from shiwa.track.solver import ExpressionSolver, default_basis
from shiwa.track.tracker import FaceLandmarks

PIXELS_PER_METRE = 2500.0
CENTRE = np.array([320.0, 240.0, 0.0])


def pixels(points, head):
    """The points turned by ``head`` and seen through the pinhole the solver assumes (its
    default ``fov_y``, shiwa's render camera): a point nearer than the face's centre by ``d``
    is magnified by ``Z0 / (Z0 - d)``, ``Z0`` the distance at which the face is
    ``PIXELS_PER_METRE`` (``shiwa.track.pose.undo_perspective`` undoes exactly this). An
    orthographic view would be read, through the solver's perspective undo, as expressions
    that are not there (a neutral frame read as cheekSquintRight 0.99)."""
    p = points @ head_rotation_matrix(*head).T
    z0 = focal_pixels((640, 480), DEFAULT_FOV_Y) / PIXELS_PER_METRE
    depth = p[:, 2] - p[:, 2].mean()
    p = p * PIXELS_PER_METRE
    p[:, :2] *= (z0 / (z0 - depth))[:, None]
    p[:, 1:] *= -1.0
    return p + CENTRE


def main() -> int:
    basis = default_basis()
    rng = np.random.default_rng(7)
    names = list(basis.controls)
    k = len(names)
    jaw = names.index("jawOpen")

    def face(values, head, rest):
        c = np.zeros(k)
        for n, v in values.items():
            c[names.index(n)] = v
        j = c[jaw]
        d = np.tensordot(c * (1 - j), basis.displacements, 1) + np.tensordot(c * j, basis.open_displacements, 1)
        return pixels(rest + d, head) + rng.normal(0.0, 0.3, (468, 3))

    script = [
        ({}, (0.0, 0.0, 0.0)),
        ({"jawOpen": 0.6}, (0.1, -0.05, 0.02)),
        ({"jawOpen": 0.8, "mouthFunnel": 0.3}, (0.15, 0.0, -0.05)),
        ({"mouthSmileLeft": 0.7, "mouthSmileRight": 0.6, "browInnerUp": 0.5}, (-0.2, 0.1, 0.0)),
        ({"eyeBlinkLeft": 1.0, "eyeBlinkRight": 0.9}, (0.0, 0.0, 0.1)),
        ({"browDownLeft": 0.6, "browDownRight": 0.6, "jawOpen": 0.3}, (0.05, 0.05, 0.05)),
    ]
    solver = ExpressionSolver(basis)
    frames = []
    for values, head in script:
        pts = face(values, head, basis.neutral)
        s = solver.solve(FaceLandmarks(pts, (640, 480)))
        frames.append({"points": pts.ravel().tolist(), "truth": values, "head_truth": head,
                       "controls": s.controls, "head": list(s.head), "confidence": s.confidence, "residual": s.residual})
    # another person's rest shape: calibrate, then an expression
    other = basis.neutral * np.array([1.06, 0.95, 1.0]) + rng.normal(0.0, 0.0004, (468, 3))
    rest = [face({}, (0.02 * i, -0.01 * i, 0.0), other) for i in range(5)]
    calibrated = ExpressionSolver(basis)
    calibrated.calibrate([FaceLandmarks(p, (640, 480)) for p in rest])
    pts = face({"jawOpen": 0.5, "mouthPucker": 0.4}, (0.1, 0.0, 0.0), other)
    s = calibrated.solve(FaceLandmarks(pts, (640, 480)))
    json.dump({"basis": basis.to_dict(), "frames": frames,
               "calibration": {"rest": [p.ravel().tolist() for p in rest], "points": pts.ravel().tolist(),
                               "controls": s.controls, "head": list(s.head), "confidence": s.confidence, "residual": s.residual}},
              sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
