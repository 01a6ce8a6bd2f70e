"""One tracked performance: frames -> face landmarks -> controls, calibrated and filtered.

``TrackingSession`` runs the tracker (``FaceTracker``) and the solver (``ExpressionSolver``,
or anything with its ``calibrate`` / ``solve`` / ``reset``) over frames in order. Each frame
gives a ``TrackedFrame``: the ARKit-52 controls in [0, 1] and the head pose, or no face (a
gap). After a gap the solver's temporal state and the filters restart
(``ExpressionSolver.reset``, ``FaceFilter.reset``), so the face returns where it is seen, not
swept from where it was lost.

Calibration: the first ``seconds`` of a performance, counted from the first frame with a
face, are the person's neutral (``neutral_samples``); the solver measures expressions from
there (``ExpressionSolver.calibrate``). With ``--calibrate-turns`` the seconds after that window
are the resting face turning slowly left, right, up and down: the tracker's change of the rest
shape with the head's turn is measured there and taken off later frames
(``ExpressionSolver.calibrate_turns``, ``shiwa.track.turns``). ``shiwa track`` reads the windows
first and then tracks the whole video from its start; ``shiwa send`` calibrates on the live
stream's first seconds before sending.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .filter import FaceFilter, OneEuroSettings

__all__ = ["TrackedFrame", "TrackingSession", "neutral_samples", "calibration_samples", "check_seconds"]


@dataclass(frozen=True, eq=False)
class TrackedFrame:
    """One frame's result.

    index, time : the video frame's number and its time (s)
    controls : ARKit name -> value in [0, 1] (every one of ``ARKIT_BLENDSHAPES``), or None
        where no face was found
    head : (yaw, pitch, roll) radians as ``Frame.head``, or None with no face
    confidence : the solver's confidence in [0, 1] (0 with no face)
    """

    index: int
    time: float
    controls: dict[str, float] | None
    head: tuple[float, float, float] | None
    confidence: float = 0.0

    @property
    def found(self) -> bool:
        return self.controls is not None


def check_seconds(seconds, what: str = "--calibrate") -> float:
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        raise ShiwaError(f"{what}: expected seconds >= 0, got {seconds!r}") from None
    if not (math.isfinite(s) and s >= 0):
        raise ShiwaError(f"{what}: expected seconds >= 0, got {seconds!r}")
    return s


def neutral_samples(frames: Iterable, tracker, seconds: float) -> list:
    """The ``FaceLandmarks`` of the frames (``VideoFrame``) in the ``seconds`` after the first
    frame with a face (at least that frame's); reads no further than the window."""
    return calibration_samples(frames, tracker, seconds)[0]


def calibration_samples(frames: Iterable, tracker, seconds: float, turn_seconds: float = 0.0) -> tuple[list, list]:
    """(neutral, turning): the ``FaceLandmarks`` of the frames (``VideoFrame``) in the
    ``seconds`` after the first frame with a face (at least that frame's), and those of the
    ``turn_seconds`` after them (the resting face turning, for ``ExpressionSolver.calibrate_turns``);
    reads no further than the two windows."""
    seconds = check_seconds(seconds)
    turn_seconds = check_seconds(turn_seconds, "--calibrate-turns")
    neutral, turning, start = [], [], None
    for f in frames:
        if start is not None and f.time - start >= seconds + turn_seconds:
            break
        lm = tracker.track(f.image)
        if lm is None:
            continue
        start = f.time if start is None else start
        if f.time - start < seconds or not neutral:
            neutral.append(lm)
        else:
            turning.append(lm)
        if seconds + turn_seconds == 0:
            break
    return neutral, turning


class TrackingSession:
    """Frames in, controls out: ``step(frame)`` per ``VideoFrame``, in order.

    tracker : a ``FaceTracker`` (``track(rgb) -> FaceLandmarks | None``) for this video
    solver : an ``ExpressionSolver`` (already calibrated, or see ``calibrate``)
    filtered : One-Euro filtering per channel group (``FaceFilter``); False passes the
        solver's values as they come
    filter_settings : group -> ``OneEuroSettings`` (see ``FaceFilter``)
    min_confidence : a solution less confident than this counts as no face (a gap)
    """

    def __init__(self, tracker, solver, *, filtered: bool = True,
                 filter_settings: Mapping[str, OneEuroSettings] | None = None, min_confidence: float = 0.0):
        if not (isinstance(min_confidence, (int, float)) and 0.0 <= min_confidence <= 1.0):
            raise ShiwaError(f"--min-confidence: expected a number in [0, 1], got {min_confidence!r}")
        self.tracker, self.solver = tracker, solver
        self.names = ARKIT_BLENDSHAPES
        self._index = {n: i for i, n in enumerate(self.names)}
        self.filter = FaceFilter(self.names, settings=filter_settings) if filtered else None
        self.min_confidence = float(min_confidence)
        self._values = np.zeros(len(self.names))
        self._lost = True
        self.found = 0
        self.lost = 0

    def calibrate(self, samples, turning=()) -> None:
        """The person's neutral from ``samples`` (``FaceLandmarks`` of a resting face), and
        with ``turning`` (the resting face as the head turns) the tracker's change of that
        shape with the head's turn (``ExpressionSolver.calibrate_turns``)."""
        samples = list(samples)
        if samples:
            self.solver.calibrate(samples)
        turning = list(turning)
        if turning:
            self.solver.calibrate_turns(turning)

    def _gap(self, frame) -> TrackedFrame:
        if not self._lost:
            self.solver.reset()
            if self.filter is not None:
                self.filter.reset()
        self._lost = True
        self.lost += 1
        return TrackedFrame(frame.index, frame.time, None, None, 0.0)

    def step(self, frame) -> TrackedFrame:
        """The controls of one ``VideoFrame`` (image, index, time)."""
        lm = self.tracker.track(frame.image)
        if lm is None:
            return self._gap(frame)
        sol = self.solver.solve(lm)
        confidence = float(sol.confidence)
        if confidence < self.min_confidence:
            return self._gap(frame)
        unknown = [n for n in sol.controls if n not in self._index]
        if unknown:
            raise ShiwaError(f"expected ARKit blendshape names from the solver, got {unknown[:5]}")
        v = self._values
        v[:] = 0.0
        for n, x in sol.controls.items():
            v[self._index[n]] = x
        np.clip(v, 0.0, 1.0, out=v)
        head = tuple(float(a) for a in sol.head)
        if len(head) != 3 or not (np.isfinite(v).all() and all(math.isfinite(a) for a in head)):
            raise ShiwaError(f"expected finite controls and a (yaw, pitch, roll) head from the solver, got head {head!r}")
        if self.filter is not None:
            v, head = self.filter.filter(v, head, frame.time)
        self._lost = False
        self.found += 1
        return TrackedFrame(frame.index, frame.time, dict(zip(self.names, (float(x) for x in v))), head, confidence)
