"""Test vectors for the solver's TypeScript port: a basis, landmark inputs, expected Solutions.

``shiwa testvectors`` writes them beside the viewer's vectors as ``solver_vectors.json``::

    {"format": "shiwa-solver-vectors", "version": 1,
     "basis": SolverBasis.to_dict() of a reduced basis (the default basis's first controls of
              VECTOR_CONTROLS, all 8 gaze controls),
     "options": {"smoothness": s, "sparsity": s, "fov_y": degrees, "relinearise": true},
     "box_least_squares": [{"k": K, "h": [K*K], "g": [K], "x0": [K], "x": [K]}, ...],
     "calibration": [{"points": [478*3], "image_size": [w, h]}, ...],
     "sequence": [{"points": [478*3], "image_size": [w, h],
                   "expected": {"controls": {name: value}, "head": [yaw, pitch, roll],
                                "confidence": c, "residual": r}}, ...],
     "uncalibrated": [... as "sequence": each solved by a fresh solver, no calibration ...],
     "turning": [{"points": [478*3], "image_size": [w, h]}, ...],
     "turns": {"rms": [before, after], "low": [3], "high": [3]},
     "turned_sequence": [... as "sequence", solved after calibrate(calibration) and
                         calibrate_turns(turning) ...]}

``sequence`` is solved in order by one solver after ``calibrate(calibration)`` (so the
smoothness prior, the warm starts and the last frame's depths all play); points are the
tracker's pixels (x right, y down, z away), row-major. The landmarks are made from the basis
itself: a rest shape of another face (the canonical rest plus a smooth offset), expressions
``neutral + displacements . c``, turned by a head pose, seen by a ``fov_y`` pinhole camera,
with seeded noise. ``turning`` is the rest face turning with its shape sheared and sagging as
it turns (a stand-in for the tracker's change of shape; ``turns`` is what ``calibrate_turns``
makes of it). A port should reproduce every expected number to about 1e-6.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..runtime.fields import head_rotation_matrix
from .basis import SolverBasis, default_basis
from .pose import DEFAULT_FOV_Y
from .solver import ExpressionSolver, box_least_squares

__all__ = ["VECTOR_CONTROLS", "reduced_basis", "solver_vectors", "write_solver_vectors"]

VECTOR_CONTROLS = ("eyeBlinkLeft", "eyeBlinkRight", "jawOpen", "mouthSmileLeft", "mouthSmileRight",
                   "mouthFunnel", "mouthPucker", "browInnerUp", "browDownLeft", "browDownRight",
                   "mouthClose", "cheekPuff")
"""The controls of the reduced basis the vectors carry (the file stays small)."""
SIZE = (640, 480)


def reduced_basis(basis: SolverBasis, names=VECTOR_CONTROLS) -> SolverBasis:
    """``basis`` with only the controls ``names`` (in the basis's order)."""
    keep = [i for i, n in enumerate(basis.controls) if n in names]
    return SolverBasis(
        controls=tuple(basis.controls[i] for i in keep), neutral=basis.neutral,
        displacements=basis.displacements[keep], open_displacements=basis.open_displacements[keep],
        gaze_controls=basis.gaze_controls, gaze_displacements=basis.gaze_displacements,
        point_weights=basis.point_weights, pose_weights=basis.pose_weights, eye_centers=basis.eye_centers,
        eye_radius=basis.eye_radius, gaze_angles=basis.gaze_angles, face_size=basis.face_size,
        gaze_gains=basis.gaze_gains, key=basis.key,
    )


def _pixels(rig_points: np.ndarray, head, *, fov_y: float, scale: float, shift) -> np.ndarray:
    """Rig points turned by ``head``, moved by ``shift`` m, seen by a pinhole camera of
    ``fov_y`` degrees at ``scale`` px/m (the tracker's depth at the face's mean scale)."""
    p = rig_points @ head_rotation_matrix(*head).T + np.asarray(shift)
    f = 0.5 * SIZE[1] / math.tan(math.radians(fov_y / 2))
    z0 = f / scale
    xy = f * p[:, :2] / (z0 - p[:, 2:3])
    zs = f / (z0 - p[:, 2].mean())
    return np.column_stack([xy[:, 0] + SIZE[0] / 2, SIZE[1] / 2 - xy[:, 1], -p[:, 2] * zs])


def _face(basis: SolverBasis, rest: np.ndarray, controls: dict, gaze: tuple[float, float]) -> np.ndarray:
    """(478, 3) rig points: ``rest`` moved by the controls, irises turned by ``gaze``
    ((yaw, pitch) radians, both eyes)."""
    idx = {n: i for i, n in enumerate(basis.controls)}
    pts = rest.copy()
    for n, v in controls.items():
        pts += v * basis.displacements[idx[n]]
    rot = head_rotation_matrix(gaze[0], -gaze[1], 0.0)
    irises = []
    for c in basis.eye_centers:
        front = c + rot @ np.array([0.0, 0.0, basis.eye_radius])
        irises += [front] + [c + rot @ np.array([dx, dy, 0.9 * basis.eye_radius])
                             for dx, dy in ((0.005, 0), (0, 0.005), (-0.005, 0), (0, -0.005))]
    return np.concatenate([pts, np.array(irises)])


def _solution_dict(sol) -> dict:
    return {"controls": {n: float(v) for n, v in sol.controls.items()}, "head": [float(a) for a in sol.head],
            "confidence": float(sol.confidence), "residual": float(sol.residual)}


def _flat(a) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=np.float64).ravel()]


def solver_vectors(basis: SolverBasis | None = None, *, seed: int = 0) -> dict:
    """The vectors (see the module) from ``basis`` (default: the default basis, reduced)."""
    from .tracker import FaceLandmarks

    b = reduced_basis(default_basis() if basis is None else basis)
    # the file carries the basis as JSON numbers: solve from the same rounded basis
    b = SolverBasis.from_dict(json.loads(json.dumps(b.to_dict())))
    rng = np.random.default_rng(seed)
    size = b.face_size
    offset = 0.04 * b.neutral * (1.0, 0.5, 0.3)
    for c in b.neutral[rng.choice(len(b.neutral), 4, replace=False)]:
        bump = np.exp(-np.sum((b.neutral - c) ** 2, axis=1) / (0.3 * size) ** 2)
        offset += 0.02 * size * bump[:, None] * rng.normal(size=3)
    rest = b.neutral + offset
    options = {"smoothness": 0.1, "sparsity": 0.002, "fov_y": DEFAULT_FOV_Y, "relinearise": True}
    scale = 2600.0

    def marks(controls, head, gaze, noise=0.25):
        px = _pixels(_face(b, rest, controls, gaze), head, fov_y=DEFAULT_FOV_Y, scale=scale, shift=(0.004, -0.003, 0.0))
        return FaceLandmarks(px + rng.normal(0.0, noise, px.shape), SIZE)

    calibration = [marks({}, (0.0, 0.0, 0.0), (0.0, 0.0)) for _ in range(4)]
    frames = []
    for i in range(12):
        t = i / 11
        controls = {"jawOpen": 0.6 * math.sin(math.pi * t), "mouthSmileLeft": 0.7 * t, "mouthSmileRight": 0.5 * t,
                    "browInnerUp": 0.4 * (1 - t), "eyeBlinkLeft": 0.9 if i == 7 else 0.0}
        head = (0.25 * math.sin(2 * t), 0.1 * t, -0.05 * t)
        frames.append(marks(controls, head, (0.15 * math.sin(3 * t), -0.1 * t)))

    solver = ExpressionSolver(b, smoothness=options["smoothness"], sparsity=options["sparsity"])
    solver.calibrate(calibration)
    sequence = [{"points": _flat(f.points), "image_size": list(f.image_size), "expected": _solution_dict(solver.solve(f))}
                for f in frames]
    # the turn calibration: the rest face turning, its shape sheared and sagging with the turn
    # (a stand-in for the tracker's change of shape), then the sequence solved through it
    def bent(head):
        yaw, pitch, roll = head
        out = np.zeros_like(rest)
        low = np.clip(-rest[:, 1] / (0.6 * size), 0.0, 1.0)
        out[:, 0] += 0.05 * size * (yaw + 0.5 * roll) * low
        out[:, 1] -= 0.3 * size * pitch * pitch * np.clip(rest[:, 1] / (0.4 * size), 0.0, 1.0)
        return out

    turn_heads = [(0.3 * math.sin(2 * math.pi * i / 16), 0.2 * math.sin(2 * math.pi * 1.7 * i / 16 + 0.5),
                   0.08 * math.sin(2 * math.pi * 2.9 * i / 16 + 1.3)) for i in range(16)]
    turning = []
    for head in turn_heads:
        px = _pixels(_face(b, rest + bent(head), {}, (0.0, 0.0)), head, fov_y=DEFAULT_FOV_Y, scale=scale,
                     shift=(0.004, -0.003, 0.0))
        turning.append(FaceLandmarks(px + rng.normal(0.0, 0.25, px.shape), SIZE))
    turned = ExpressionSolver(b, smoothness=options["smoothness"], sparsity=options["sparsity"])
    turned.calibrate(calibration)
    correction = turned.calibrate_turns(turning)
    turned_sequence = [{"points": _flat(f.points), "image_size": list(f.image_size),
                        "expected": _solution_dict(turned.solve(f))} for f in frames]

    uncal = []
    for f in frames[::4]:
        fresh = ExpressionSolver(b, smoothness=options["smoothness"], sparsity=options["sparsity"])
        uncal.append({"points": _flat(f.points), "image_size": list(f.image_size), "expected": _solution_dict(fresh.solve(f))})

    boxes = []
    for k in (3, 6, 12):
        a = rng.normal(size=(2 * k, k))
        h = a.T @ a + 1e-3 * np.eye(k)
        g = a.T @ rng.normal(size=2 * k) * 2.0
        x0 = rng.uniform(-0.3, 1.3, k)
        boxes.append({"k": k, "h": _flat(h), "g": _flat(g), "x0": _flat(x0), "x": _flat(box_least_squares(h, g, x0))})

    return {
        "format": "shiwa-solver-vectors", "version": 1, "basis": b.to_dict(), "options": options,
        "box_least_squares": boxes,
        "calibration": [{"points": _flat(f.points), "image_size": list(f.image_size)} for f in calibration],
        "sequence": sequence, "uncalibrated": uncal,
        "turning": [{"points": _flat(f.points), "image_size": list(f.image_size)} for f in turning],
        "turns": {"rms": list(correction.rms), "low": _flat(correction.low), "high": _flat(correction.high)},
        "turned_sequence": turned_sequence,
    }


def write_solver_vectors(path, *, seed: int = 0) -> Path:
    """Write ``solver_vectors`` as JSON to ``path`` (atomically); return the path."""
    text = json.dumps(solver_vectors(seed=seed), separators=(",", ":"), allow_nan=False)
    return write_atomic(Path(path), text.encode("utf-8"))
