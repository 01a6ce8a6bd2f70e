"""The turn calibration: a face's tracked rest shape as the head turns (shiwa.track.turns,
``ExpressionSolver.calibrate_turns``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.track.basis import SOLVED_CONTROLS
from shiwa.track.solver import ExpressionSolver
from shiwa.track.tracker import N_MESH, FaceLandmarks
from shiwa.track.turns import MIN_TURN_DEG, TurnCorrection, turn_features

from test_solver import basis, iris_points, rig, rig_points, settled, to_pixels  # noqa: F401 (fixtures)


def sweep(n=60, amplitude=0.3):
    """(n, 3) head angles on a path that covers yaw, pitch and roll with distinct rhythms."""
    t = np.linspace(0.0, 1.0, n)
    return np.column_stack([amplitude * np.sin(2 * math.pi * t), 0.8 * amplitude * np.sin(2 * math.pi * 1.7 * t + 0.5),
                            0.4 * amplitude * np.sin(2 * math.pi * 2.9 * t + 1.3)])


def test_fit_recovers_a_quadratic_and_clips_to_the_calibrated_range():
    rng = np.random.default_rng(0)
    angles = sweep()
    coef = rng.normal(0, 1e-3, (9, 12))
    offsets = (turn_features(angles) @ coef).reshape(len(angles), 4, 3)
    t = TurnCorrection.fit(angles, offsets)
    assert t.frames == len(angles) and t.points == 4
    assert t.rms[1] < 0.01 * t.rms[0]
    probe = np.array([0.1, -0.05, 0.02])
    np.testing.assert_allclose(t.offsets(probe), (turn_features(probe) @ coef).reshape(4, 3), atol=2e-3 * np.abs(coef).max())
    # outside the range the calibration covered the quadratic is held at its edge, not extrapolated
    edge = angles.max(axis=0)
    np.testing.assert_allclose(t.offsets(edge * 3), t.offsets(edge))
    assert "turn calibration from 60 frames" in t.describe()


def test_fit_refuses_a_sweep_too_narrow_or_too_short():
    angles = sweep(amplitude=math.radians(MIN_TURN_DEG) / 3)  # spans 2/3 of the least turn
    with pytest.raises(ShiwaError, match="turning 6 degrees or more"):
        TurnCorrection.fit(angles, np.zeros((len(angles), 3, 3)))
    with pytest.raises(ShiwaError, match="at least 12 frames"):
        TurnCorrection.fit(sweep(n=5), np.zeros((5, 3, 3)))
    with pytest.raises(ShiwaError, match=r"expected \(N, 3\) angles and \(N, P, 3\) offsets"):
        TurnCorrection.fit(sweep(), np.zeros((7, 3, 3)))


def distortion(basis, head):
    """A tracker's change of the rest shape with the head's turn, not rigid: the lower face
    sheared sideways with the yaw, the brows pulled down with the pitch's square and the mouth
    corners apart with the roll (a few millimetres at 17 degrees)."""
    rest = basis.neutral
    size = basis.face_size
    yaw, pitch, roll = head
    out = np.zeros_like(rest)
    low = np.clip(-rest[:, 1] / (0.6 * size), 0.0, 1.0)
    out[:, 0] += 0.05 * size * yaw * low
    brow = np.clip((rest[:, 1] - 0.15 * size) / (0.3 * size), 0.0, 1.0)
    out[:, 1] -= 0.4 * size * pitch * pitch * brow
    out[:, 0] += 0.06 * size * roll * np.tanh(rest[:, 0] / (0.2 * size)) * low
    return out


def tracked(basis, expression, head, irises):
    pts = basis.neutral + expression + distortion(basis, head)
    return FaceLandmarks(to_pixels(np.concatenate([pts, irises]), head=head), (640, 480))


def test_calibrate_turns_takes_the_faces_own_change_off_the_solve(rig, basis):
    irises = iris_points(basis, ((0.0, 0.0), (0.0, 0.0)))
    zero = np.zeros_like(basis.neutral)
    rest = [tracked(basis, zero, (0.0, 0.0, 0.0), irises)] * 5
    calibration = [tracked(basis, zero, tuple(h), irises) for h in sweep()]
    truth = {"mouthSmileLeft": 0.6, "browInnerUp": 0.5}
    expression = rig_points(rig, truth) - basis.neutral
    heads = [(0.22, 0.18, -0.05), (-0.18, -0.2, 0.08)]

    plain = ExpressionSolver(basis, smoothness=0.0)
    plain.calibrate(rest)
    corrected = ExpressionSolver(basis, smoothness=0.0)
    corrected.calibrate(rest)
    turns = corrected.calibrate_turns(calibration)
    assert turns.frames == len(calibration) and turns.rms[1] < 0.2 * turns.rms[0]
    for head in heads:
        for solver in (plain, corrected):
            solver.reset()
        at_rest = tracked(basis, zero, head, irises)
        spurious = sum(settled(plain, at_rest).controls.values())
        assert spurious > 0.3  # the turn's change of shape reads as an expression
        assert sum(settled(corrected, at_rest).controls.values()) < 0.15 * spurious
        sol = settled(corrected, tracked(basis, expression, head, irises))
        for n in SOLVED_CONTROLS:
            assert sol.controls[n] == pytest.approx(truth.get(n, 0.0), abs=0.08), n
        assert np.degrees(np.abs(np.subtract(sol.head, head))).max() < 1.0
    # a new rest shape forgets the correction measured from the old one
    corrected.calibrate(rest)
    assert corrected.turns is None


def test_calibrate_turns_errors(basis):
    solver = ExpressionSolver(basis)
    with pytest.raises(ShiwaError, match="expected FaceLandmarks"):
        solver.calibrate_turns([np.zeros((N_MESH, 3))])
    still = [FaceLandmarks(to_pixels(basis.neutral), (640, 480))] * 20
    with pytest.raises(ShiwaError, match="spanning 0.0 degrees of yaw"):
        solver.calibrate_turns(still)
    assert solver.turns is None
