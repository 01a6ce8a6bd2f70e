"""The tracking session's plumbing with a scripted tracker and solver: gaps reset the solver and
the filters, low confidence is a gap, the calibration window, bad solver output."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.runtime.controls import ARKIT_BLENDSHAPES
from shiwa.track.session import TrackingSession, calibration_samples, check_seconds, neutral_samples
from shiwa.track.tracker import FaceLandmarks
from shiwa.track.video import VideoFrame
from track_support import Solution

FACE = FaceLandmarks(np.zeros((468, 3)), (64, 48))


class ScriptedTracker:
    """``track`` gives FACE where the frame's image is bright, else None."""

    def track(self, image):
        return FACE if image.mean() > 0 else None


class ScriptedSolver:
    def __init__(self, values, *, confidence=1.0, head=(0.0, 0.0, 0.0), extra=None):
        self.values, self.confidence, self.head, self.extra = list(values), confidence, head, extra or {}
        self.calls = []

    def calibrate(self, samples):
        self.calls.append(("calibrate", len(samples)))

    def calibrate_turns(self, samples):
        self.calls.append(("calibrate_turns", len(samples)))

    def solve(self, lm):
        self.calls.append("solve")
        return Solution({"jawOpen": self.values.pop(0), **self.extra}, self.head, self.confidence, 0.0)

    def reset(self):
        self.calls.append("reset")


def frames(faces, fps=30.0):
    return [VideoFrame(np.full((2, 2, 3), 200 if f else 0, np.uint8), i, i / fps) for i, f in enumerate(faces)]


def test_a_gap_resets_solver_and_filters_once():
    solver = ScriptedSolver([0.0, 0.0, 1.0, 1.0])
    s = TrackingSession(ScriptedTracker(), solver)
    out = [s.step(f) for f in frames([1, 1, 0, 0, 1, 1])]
    assert [t.found for t in out] == [True, True, False, False, True, True]
    assert solver.calls.count("reset") == 1 and s.found == 4 and s.lost == 2
    # after the gap the filter restarts: the face is where it is seen, not swept from 0
    assert out[4].controls["jawOpen"] == 1.0
    assert set(out[0].controls) == set(ARKIT_BLENDSHAPES) and out[2].controls is None and out[2].head is None


def test_without_the_gap_the_filter_lags_behind_a_jump():
    solver = ScriptedSolver([0.0, 0.0, 1.0])
    s = TrackingSession(ScriptedTracker(), solver)
    out = [s.step(f) for f in frames([1, 1, 1])]
    assert 0.0 < out[2].controls["jawOpen"] < 1.0
    raw = TrackingSession(ScriptedTracker(), ScriptedSolver([0.0, 0.0, 1.0]), filtered=False)
    assert [raw.step(f) for f in frames([1, 1, 1])][2].controls["jawOpen"] == 1.0


def test_low_confidence_is_a_gap():
    s = TrackingSession(ScriptedTracker(), ScriptedSolver([0.5], confidence=0.2), min_confidence=0.5)
    t = s.step(frames([1])[0])
    assert not t.found and s.lost == 1
    with pytest.raises(ShiwaError, match="min-confidence"):
        TrackingSession(ScriptedTracker(), ScriptedSolver([]), min_confidence=2)


def test_bad_solver_output_is_an_error():
    s = TrackingSession(ScriptedTracker(), ScriptedSolver([0.5], extra={"AU12": 0.3}))
    with pytest.raises(ShiwaError, match="ARKit blendshape names"):
        s.step(frames([1])[0])
    s = TrackingSession(ScriptedTracker(), ScriptedSolver([0.5], head=(0.0, float("nan"), 0.0)))
    with pytest.raises(ShiwaError, match="finite"):
        s.step(frames([1])[0])


def test_the_calibration_window_starts_at_the_first_face():
    tracker = ScriptedTracker()
    # no face for 0.5 s, then faces: a 1 s window holds the 30 frames from the first face
    got = neutral_samples(iter(frames([0] * 15 + [1] * 60)), tracker, 1.0)
    assert len(got) == 30
    assert len(neutral_samples(iter(frames([0] * 5 + [1] * 5)), tracker, 0.0)) == 1
    assert neutral_samples(iter(frames([0] * 5)), tracker, 1.0) == []
    # with a turn window: the 60 frames after the neutral's 30, and no further
    stream = iter(frames([0] * 15 + [1] * 120))
    neutral, turning = calibration_samples(stream, tracker, 1.0, 2.0)
    assert (len(neutral), len(turning)) == (30, 60)
    assert next(stream).index == 15 + 90 + 1  # the frame that ended the window was read, no more
    solver = ScriptedSolver([])
    s = TrackingSession(tracker, solver)
    s.calibrate([])  # nothing seen: the solver keeps its own neutral
    s.calibrate(got)
    assert solver.calls == [("calibrate", 30)]
    s.calibrate(neutral, turning)
    assert solver.calls[1:] == [("calibrate", 30), ("calibrate_turns", 60)]
    with pytest.raises(ShiwaError, match="seconds >= 0"):
        check_seconds("soon")
    with pytest.raises(ShiwaError, match="seconds >= 0"):
        check_seconds(float("inf"))
