"""The accuracy harness's performances (shiwa.track.accuracy.random_sequence)."""

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.track.accuracy import EXCLUSIVE_PAIRS, random_sequence, turn_sequence


def _pulse_starts(column: np.ndarray) -> int:
    """How many times a control rises from rest (0) to a value."""
    on = column > 0.0
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + on[0])


def test_repeats_moves_every_control_and_the_rest_second_is_still():
    fps, seconds = 10.0, 40.0
    c, heads, names = random_sequence(int((seconds + 1) * fps), fps=fps, repeats=3, active=4.0, seed=3)
    rest = int(fps)
    assert np.all(c[:rest] == 0.0) and np.all(heads[:rest] == 0.0)
    peaks = dict(zip(names, c[rest:].max(axis=0)))
    low = [n for n, p in peaks.items() if p < 0.3 and n != "mouthClose"]
    assert not low  # every pulse peaks at 0.3 or more
    assert peaks["mouthClose"] > 0.0  # capped by jawOpen, so it may peak lower
    starts = np.array([_pulse_starts(c[:, k]) for k in range(len(names))])
    # three pulses each; two of them may overlap and read as one rise
    assert starts.min() >= 1 and starts.max() <= 3
    assert np.mean(starts) > 2.3


def test_repeats_keeps_the_sequence_rules():
    c, _, names = random_sequence(300, fps=10.0, repeats=2, seed=4)
    for a, b in EXCLUSIVE_PAIRS:
        assert not np.any((c[:, names.index(a)] > 0) & (c[:, names.index(b)] > 0)), (a, b)
    assert np.all(c[:, names.index("mouthClose")] <= c[:, names.index("jawOpen")] + 1e-12)
    assert c.min() >= 0.0 and c.max() <= 1.0


def test_turn_sequence_is_a_resting_face_turning_after_its_rest():
    fps = 10.0
    c, heads, names = turn_sequence(int(21 * fps), fps=fps, amplitude=0.3, seed=5)
    assert c.shape == (210, len(names)) and not c.any()
    assert np.all(heads[: int(fps) + 1] == 0.0)
    span = np.degrees(np.ptp(heads, axis=0))
    assert span[0] > 15 and span[1] > 15 and span[2] > 5  # wide enough for calibrate_turns
    assert np.abs(heads[:, :2]).max() < 0.3 * 1.5 + 1e-9
    assert np.abs(np.diff(heads, axis=0)).max() < 0.1  # slow: under 6 degrees a frame at 10 fps
    with pytest.raises(ShiwaError, match="at least 2 frames"):
        turn_sequence(1)


def test_repeats_must_be_positive():
    with pytest.raises(ShiwaError, match="repeats"):
        random_sequence(50, repeats=0)


# -- the signal-to-noise ratio (AccuracyReport.snr) ------------------------------------------
PIXELS_PER_METRE = 2500.0  # a face about 220 px wide on a 640 x 480 frame


def _landmarks(points):
    """Rig-frame points (metres) as an orthographic tracker reports them on a 640 x 480 image."""
    from shiwa.track.tracker import FaceLandmarks

    pix = np.column_stack([points[:, 0], -points[:, 1], -points[:, 2]]) * PIXELS_PER_METRE + (320.0, 240.0, 0.0)
    return FaceLandmarks(pix, (640, 480))


def _synthetic_report(noise_px: float):
    """A sequence made from the basis itself (so the solver's model is exact) with Gaussian
    pixel noise, solved by an orthographic solver."""
    from shiwa.track.accuracy import solve_sequence
    from shiwa.track.basis import default_basis
    from shiwa.track.solver import ExpressionSolver

    basis = default_basis()
    names = ["jawOpen", "mouthSmileLeft", "mouthPucker", "browInnerUp"]
    fps, n = 10.0, 80
    c, heads, _ = random_sequence(n, fps=fps, names=names, repeats=3, active=2.0, head_amplitude=0.0, seed=9)
    rng = np.random.default_rng(10)
    rows = [basis.controls.index(x) for x in names]
    marks = []
    for frame in c:
        pts = basis.neutral + np.tensordot(frame, basis.displacements[rows], axes=1)
        marks.append(_landmarks(pts + rng.normal(0.0, noise_px / PIXELS_PER_METRE, pts.shape)))
    solver = ExpressionSolver(basis)
    solver.fov_y = None
    return solve_sequence(marks, c, heads, names, fps=fps, solver=solver), names


def test_snr_falls_as_the_points_get_noisier():
    quiet, names = _synthetic_report(1.0)
    loud, _ = _synthetic_report(4.0)
    assert np.all(np.isfinite(quiet.snr)) and np.all(np.isfinite(loud.snr))
    # four times the noise: about a quarter of the ratio (the pose fit's own misfit adds a
    # floor that noise-free points show as ratios of 70 to 500; from 0.5 to 2 pixels it held
    # jawOpen's fall to 2.4-2.7 times, from 1 to 4 pixels it is 3.3)
    ratio = quiet.snr / loud.snr
    assert np.all((ratio > 2.5) & (ratio < 4.5)), dict(zip(names, ratio))
    assert quiet.visible.all() and loud.visible.all()
    assert np.argmax(quiet.snr) == names.index("jawOpen")  # the jaw moves the points most
    blurred, _ = _synthetic_report(30.0)  # noise of a tenth of the face size
    weakest = int(np.argmin(quiet.snr))  # the control that moves the points least
    assert not blurred.visible[weakest], dict(zip(names, blurred.snr))
    assert blurred.corr[weakest] < quiet.corr[weakest]


def test_visible_takes_the_snr_and_the_gaze_as_told():
    from shiwa.track.accuracy import AccuracyReport

    names = ("jawOpen", "browInnerUp", "eyeLookUpLeft")
    z = np.zeros(3)
    common = dict(names=names, mae=z, corr=z, moved=np.ones(3, bool), head_error=z, head_max=z, lost=0, frames=10,
                  seconds=1.0, snr=np.array([5.0, 2.0, np.nan]))
    assert AccuracyReport(**common).visible.tolist() == [True, False, True]
    assert AccuracyReport(**common, gaze_visible=False).visible.tolist() == [True, False, False]
