"""Videos of the built-in head with a known timeline, and a geometric stand-in for the
expression solver, for the tracking command tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FPS = 15
SIZE = (320, 240)
JAW_PEAK = 0.8
BLANK = range(31, 36)  # frames replaced by a blank picture (no face): 2.07 s to 2.33 s
N_FRAMES = 39  # 2.6 s


def jaw(t: float) -> float:
    """The timeline: rest for 1 s, the jaw opens to JAW_PEAK by 1.5 s and closes by 2 s."""
    if t < 1.0 or t >= 2.0:
        return 0.0
    return JAW_PEAK * (t - 1.0) / 0.5 if t < 1.5 else JAW_PEAK * (2.0 - t) / 0.5


def render_head_video(path, *, n_frames: int = N_FRAMES, blank=BLANK) -> list[float]:
    """Write the timeline as an MP4 (each distinct pose rendered once); returns each frame's jawOpen."""
    from shiwa.frame import Frame
    from shiwa.render.cli import load_rig, render_frames
    from shiwa.render.video import write_video

    values = [round(jaw(i / FPS), 4) for i in range(n_frames)]
    distinct = sorted(set(values))
    rig = load_rig()
    poses = [Frame({"jawOpen": v} if v > 0 else {}) for v in distinct]
    pictures = dict(zip(distinct, render_frames(rig, poses, size=SIZE)))
    grey = np.full((SIZE[1], SIZE[0], 3), 90, np.uint8)
    write_video([grey if i in blank else pictures[v] for i, v in enumerate(values)], path, fps=FPS, progress=False)
    return values


@dataclass
class Solution:
    controls: dict
    head: tuple
    confidence: float
    residual: float


class LipGapSolver:
    """Stands in for ``ExpressionSolver`` where only the plumbing is tested: jawOpen from the
    inner lips' gap over the face's height, above the calibrated rest. Records its calls."""

    def __init__(self):
        self.rest = 0.0
        self.calls: list = []

    @staticmethod
    def _gap(lm) -> float:
        p = lm.points
        return float((p[14, 1] - p[13, 1]) / (p[152, 1] - p[10, 1]))

    def calibrate(self, samples):
        self.calls.append(("calibrate", len(samples)))
        self.rest = float(np.mean([self._gap(s) for s in samples]))

    def solve(self, lm):
        self.calls.append("solve")
        x = min(1.0, max(0.0, 4.0 * (self._gap(lm) - self.rest)))
        return Solution({"jawOpen": x, "mouthClose": 0.0}, (0.01, -0.02, 0.03), 0.9, 0.0)

    def reset(self):
        self.calls.append("reset")
