"""Captured performances: Live Link Face CSV, plain ARKit-name CSV / JSON, MediaPipe output.

``load_capture(path)`` reads any of them into a ``Capture``: frame times (s, from 0) and the
control values of every captured frame as columns (one float32 column per control name, ARKit
blendshape names or any other name of ``shiwa.runtime.controls.ALL_CONTROLS``), plus the head
rotation and the gaze where the file has them. Columns are matched by NAME, never by position.

A capture is held as columns, not as one object per frame: a take of N frames of C controls
costs about ``N * (4 C + 24)`` bytes (float32 controls, float64 head angles), and CSV files are read line by line, never whole, so a
long take stays within about twice its numbers' own size while it loads. ``Capture.frames``
makes ``Frame`` objects on demand.

Malformed input is never turned into a silent wrong animation. With ``on_error="raise"`` (the
default) the first bad row raises a ``TimelineError`` naming the line (CSV) or the frame
index (JSON) and what is wrong; with ``on_error="skip"`` bad rows are left out and counted
(``Capture.skipped``, ``Capture.skipped_rows``). A missing or unknown column is always an
error. Values a hair outside [0, 1] (within ``tolerance``, float noise such as 1.0000001 or
-1e-8 from the tracker) are clipped; values further out are errors. Formats and conventions
are documented in docs/formats.md.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TimelineError
from ..frame import Frame
from .capture_rows import LIVE_LINK_FACE_ANGLES, LIVE_LINK_FACE_COLUMNS, STANDARD_FPS, parse_timecode

__all__ = ["LIVE_LINK_FACE_ANGLES", "LIVE_LINK_FACE_COLUMNS", "STANDARD_FPS", "Capture", "load_capture",
           "parse_timecode"]


class _Frames(Sequence):
    """A capture's frames, made on demand (``Capture.frames``)."""

    def __init__(self, capture: "Capture"):
        self._c = capture

    def __len__(self) -> int:
        return len(self._c.times)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"frame {i} of a capture of {n} frames")
        return self._c.frame(i % n)

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and len(self) == len(other) and all(a == b for a, b in zip(self, other))

    def __repr__(self) -> str:
        return f"<{len(self)} captured frames>"


@dataclass(frozen=True, eq=False)
class Capture:
    """A captured performance, held as columns.

    times : (N,) float64 seconds, strictly increasing, from 0 (read-only)
    names : the C control names, one per column of ``values``
    values : (N, C) float32 control values in [0, 1] (read-only)
    head : (N, 3) float64 head (yaw, pitch, roll) radians, NaN where a frame has none; or None
    fps : the capture's frame rate (given, inferred from the timecodes, or 1 / the median
        frame interval)
    skipped : how many rows or frames were left out (``on_error="skip"``; MediaPipe frames
        without a face)
    skipped_rows : their line numbers (CSV) or frame indices (JSON)
    source : the format read: ``"livelinkface"``, ``"csv"``, ``"json"`` or ``"mediapipe"``
    """

    times: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    head: np.ndarray | None
    fps: float
    skipped: int = 0
    skipped_rows: tuple[int, ...] = ()
    source: str = "csv"

    def __post_init__(self):
        t = np.array(self.times, dtype=np.float64)
        names = tuple(self.names)
        v = np.array(self.values, dtype=np.float32).reshape(len(t), len(names)) if len(t) else None
        if t.ndim != 1 or t.shape[0] == 0 or v is None:
            raise TimelineError(f"expected (N,) times for N >= 1 frames, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise TimelineError("expected finite, strictly increasing capture times")
        if len(set(names)) != len(names):
            raise TimelineError(f"expected distinct control names, got {list(names)}")
        h = None
        if self.head is not None:
            h = np.array(self.head, dtype=np.float64)
            if h.shape != (len(t), 3):
                raise TimelineError(f"expected head as ({len(t)}, 3) angles, got shape {h.shape}")
            h.setflags(write=False)
        for a in (t, v):
            a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "head", h)

    @staticmethod
    def from_frames(times, frames: Sequence[Frame], fps: float, **kwargs) -> "Capture":
        """A capture from ``Frame`` objects (their controls and heads; times from ``times``)."""
        frames = list(frames)
        if len(np.atleast_1d(times)) != len(frames):
            raise TimelineError(f"expected one time per frame, got {len(np.atleast_1d(times))} times for "
                                f"{len(frames)} frames")
        names: dict[str, int] = {}
        for f in frames:
            for n in f.controls:
                names.setdefault(n, len(names))
        values = np.zeros((len(frames), len(names)), dtype=np.float32)
        for i, f in enumerate(frames):
            for n, x in f.controls.items():
                values[i, names[n]] = x
        head = None
        if any(f.head is not None for f in frames):
            head = np.array([f.head if f.head is not None else (np.nan,) * 3 for f in frames], dtype=np.float64)
        return Capture(times, tuple(names), values, head, fps, **kwargs)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1] - self.times[0])

    @property
    def frames(self) -> Sequence[Frame]:
        """The captured frames as ``Frame`` objects, made when indexed."""
        return _Frames(self)

    def frame(self, i: int) -> Frame:
        """Captured frame ``i`` (zero values left out)."""
        row = self.values[i]
        nz = np.flatnonzero(row > 0.0)
        controls = {self.names[k]: float(row[k]) for k in nz}
        return Frame(controls, head=self._head(i), time=float(self.times[i]))

    def _head(self, i: int):
        if self.head is None or np.isnan(self.head[i, 0]):
            return None
        return tuple(float(a) for a in self.head[i])

    def at(self, time: float) -> Frame:
        """The Frame at ``time`` s: linear interpolation between the neighbouring captured
        frames (controls and head), clamped to the first / last frame outside the capture."""
        try:
            t = float(time)
        except (TypeError, ValueError):
            raise TimelineError(f"time: expected seconds, got {time!r}") from None
        if not math.isfinite(t):
            raise TimelineError(f"time: expected finite seconds, got {t!r}")
        times = self.times
        i = int(np.searchsorted(times, t, side="right")) - 1
        if i < 0 or i >= len(times) - 1:
            f = self.frame(0 if i < 0 else len(times) - 1)
            return Frame(f.controls, head=f.head, time=t)
        w = (t - times[i]) / (times[i + 1] - times[i])
        row = (1.0 - w) * self.values[i].astype(np.float64) + w * self.values[i + 1].astype(np.float64)
        controls = {self.names[k]: min(1.0, float(row[k])) for k in np.flatnonzero(row > 0.0)}
        a, b = self._head(i), self._head(i + 1)
        head = a if b is None else b if a is None else tuple((1.0 - w) * x + w * y for x, y in zip(a, b))
        return Frame(controls, head=head, time=t)

    def resample(self, fps: float) -> list[Frame]:
        """Frames at ``i / fps`` over [0, duration] (``at`` at each time)."""
        try:
            fps = float(fps)
        except (TypeError, ValueError):
            raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}") from None
        if not math.isfinite(fps) or fps <= 0:
            raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}")
        n = math.floor(self.duration * fps + 1e-9) + 1
        return [self.at(self.times[0] + i / fps) for i in range(n)]


def _warn_if_milliseconds(cap: Capture, name: str, time_unit: str) -> None:
    """A take whose frames are 5 to 100 'seconds' apart and that lasts over an hour was
    almost certainly written in milliseconds."""
    if time_unit != "s" or len(cap.times) < 3 or cap.source == "livelinkface":
        return
    step = float(np.median(np.diff(cap.times)))
    if 5.0 <= step <= 100.0 and cap.duration > 3600.0:
        warnings.warn(f"{name}: frames are a median {step:g} s apart over {cap.duration / 3600:.1f} h; the "
                      "times look like milliseconds: pass time_unit='ms' (shiwa animate --time-unit ms)",
                      RuntimeWarning, stacklevel=3)


# -- entry point --------------------------------------------------------------------------------
def load_capture(
    path,
    *,
    fps: float | None = None,
    on_error: str = "raise",
    format: str = "auto",
    angle_unit: str = "radians",
    eyes: str = "auto",
    eye_max_angle: float = math.radians(30.0),
    tolerance: float = 1e-3,
    time_unit: str = "s",
) -> Capture:
    """Read a captured performance.

    Parameters
    ----------
    path : a ``.csv`` (Live Link Face, recognised by its ``Timecode`` column, or a plain CSV
        with a ``time`` column and control-name columns) or ``.json`` (MediaPipe Face
        Landmarker frames, or plain frames of control names)
    fps : the capture rate; Live Link Face: the rate of the timecode's frame field (inferred
        from the frame numbers when None); plain files without times: required
    on_error : ``"raise"`` (first bad row -> TimelineError naming its line / frame) or
        ``"skip"`` (bad rows left out and counted in ``Capture.skipped``)
    format : ``"auto"`` or one of ``"livelinkface"``, ``"csv"``, ``"json"``, ``"mediapipe"``
    angle_unit : ``"radians"`` or ``"degrees"``: the unit of head / eye angle columns
    eyes : Live Link Face gaze from ``"angles"`` (LeftEyeYaw, ...), ``"blendshapes"``
        (eyeLook*), or ``"auto"`` (the angles unless they are all zero)
    eye_max_angle : radians of eye rotation that give an eye_look_* activation of 1
    tolerance : how far outside [0, 1] a value may be and still be clipped into it
    time_unit : ``"s"`` or ``"ms"``: the unit of a plain file's ``time`` values (a take whose
        times look like milliseconds read as seconds gets a warning)
    """
    from . import capture_readers as readers

    formats = ("auto", "livelinkface", "csv", "json", "mediapipe")
    if format not in formats:
        raise TimelineError(f"format: expected one of {formats}, got {format!r}")
    if angle_unit not in ("radians", "degrees"):
        raise TimelineError(f"angle_unit: expected 'radians' or 'degrees', got {angle_unit!r}")
    if eyes not in ("auto", "angles", "blendshapes"):
        raise TimelineError(f"eyes: expected 'auto', 'angles' or 'blendshapes', got {eyes!r}")
    if time_unit not in ("s", "ms"):
        raise TimelineError(f"time_unit: expected 's' or 'ms', got {time_unit!r}")
    for label, v in (("eye_max_angle", eye_max_angle), ("tolerance", tolerance)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise TimelineError(f"{label}: expected a finite number >= 0, got {v!r}")
    if eye_max_angle <= 0:
        raise TimelineError(f"eye_max_angle: expected radians > 0, got {eye_max_angle!r}")
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0 or not math.isfinite(fps)):
        raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}")
    try:
        p = Path(path)
    except TypeError:
        raise TimelineError(f"expected a capture file path, got {type(path).__name__}") from None
    if not p.is_file():
        raise TimelineError(f"capture file not found: {p}")
    cap = readers.read(p, fps=fps, on_error=on_error, format=format,
                       angle_scale=1.0 if angle_unit == "radians" else math.pi / 180.0, eyes=eyes,
                       eye_max_angle=eye_max_angle, tolerance=tolerance,
                       time_scale=1.0 if time_unit == "s" else 1e-3)
    _warn_if_milliseconds(cap, p.name, time_unit)
    return cap
