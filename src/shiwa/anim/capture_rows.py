"""What every capture reader shares: the Live Link Face header and timecodes, cell checks,
bad-row accounting, and the column table rows are appended to (``Table``).

Readers append each good row to a ``Table`` of float32 columns held in fixed-size chunks, so
a take of millions of rows never holds a Python object per row or per value.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import TimelineError

__all__ = ["LIVE_LINK_FACE_COLUMNS", "LIVE_LINK_FACE_ANGLES", "STANDARD_FPS", "parse_timecode", "infer_timecode_fps",
           "Rows", "Table", "cell", "unit", "angle", "gaze_columns", "keep_increasing", "arkit"]

# The Live Link Face CSV header (63 columns), as the app writes it. Note the app's own
# order (JawRight before JawLeft, MouthRight before MouthLeft) differs from ARKit's and from
# its UDP packets; shiwa matches by name only.
LIVE_LINK_FACE_COLUMNS: tuple[str, ...] = tuple(
    (
        "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,"
        "EyeLookUpLeft,EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,"
        "EyeLookOutRight,EyeLookUpRight,EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,"
        "JawOpen,MouthClose,MouthFunnel,MouthPucker,MouthRight,MouthLeft,MouthSmileLeft,"
        "MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,MouthDimpleRight,"
        "MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
        "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,"
        "MouthUpperUpLeft,MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,"
        "BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,CheekSquintLeft,CheekSquintRight,"
        "NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,"
        "LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll"
    ).split(",")
)
LIVE_LINK_FACE_ANGLES: tuple[str, ...] = LIVE_LINK_FACE_COLUMNS[-9:]
"""Head and eye rotation columns (radians by default; see ``angle_unit``)."""

STANDARD_FPS: tuple[int, ...] = (24, 25, 30, 48, 50, 60, 120)
"""Frame rates a Live Link Face timecode's frame field is checked against when inferring."""

_TIMECODE = re.compile(r"^\s*(\d{1,2}):(\d{2}):(\d{2})[:;](\d+(?:\.\d*)?)\s*$")


def arkit(livelink_name: str) -> str:
    """``EyeBlinkLeft`` -> ``eyeBlinkLeft``."""
    return livelink_name[:1].lower() + livelink_name[1:]


def parse_timecode(text: str) -> tuple[int, int, int, float]:
    """``HH:MM:SS:FF.fff`` -> (hours, minutes, seconds, frame); the frame may be fractional
    (the digits after the point are a fraction of a frame). Raises ValueError."""
    m = _TIMECODE.match(str(text))
    if not m:
        raise ValueError(f"Timecode: expected HH:MM:SS:FF.fff, got {text!r}")
    h, mi, s, ff = int(m[1]), int(m[2]), int(m[3]), float(m[4])
    if mi >= 60 or s >= 60:
        raise ValueError(f"Timecode: minutes and seconds must be < 60, got {text!r}")
    return h, mi, s, ff


def infer_timecode_fps(seconds: np.ndarray, frame_field: np.ndarray) -> float:
    """The frame rate of timecodes given as whole ``seconds`` (h * 3600 + m * 60 + s) and their
    frame fields."""
    max_ff = int(np.floor(frame_field.max()))
    several = len(np.unique(seconds)) > 1
    for rate in STANDARD_FPS:
        if rate > max_ff and (several or rate >= 60):
            return float(rate)
    if max_ff < 60:  # the whole take inside one second: the app's default rate
        return 60.0
    raise TimelineError(f"cannot infer the frame rate from timecode frame numbers up to {max_ff}; pass fps=")


class Rows:
    """Counts bad rows (``on_error``) and remembers the first one's message."""

    def __init__(self, on_error: str, name: str):
        if on_error not in ("raise", "skip"):
            raise TimelineError(f"on_error: expected 'raise' or 'skip', got {on_error!r}")
        self.skip = on_error == "skip"
        self.name = name
        self.skipped: list[int] = []
        self.first_error: str | None = None

    def bad(self, where: int, label: str, msg: str):
        text = f"{self.name}: {label} {where}: {msg}"
        if not self.skip:
            raise TimelineError(text) from None
        self.skipped.append(where)
        if self.first_error is None:
            self.first_error = text


class Table:
    """Rows of ``width`` float64 numbers appended one at a time, kept as float32 (or float64
    with ``dtype``) in chunks of ``chunk`` rows; ``array()`` joins them."""

    def __init__(self, width: int, *, dtype=np.float32, chunk: int = 16384):
        self.width, self.dtype, self.chunk = int(width), dtype, int(chunk)
        self._chunks: list[np.ndarray] = []
        self.n = 0

    def append(self, row) -> None:
        k = self.n % self.chunk
        if k == 0:
            self._chunks.append(np.empty((self.chunk, self.width), dtype=self.dtype))
        self._chunks[-1][k] = row
        self.n += 1

    def array(self) -> np.ndarray:
        if not self._chunks:
            return np.zeros((0, self.width), dtype=self.dtype)
        last = self.n - self.chunk * (len(self._chunks) - 1)
        parts = self._chunks[:-1] + [self._chunks[-1][:last]]
        out = np.concatenate(parts) if len(parts) > 1 else parts[0].copy()
        self._chunks = []
        return out


def cell(text, column: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{column}: expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{column}: expected a finite number, got {text!r}")
    return x


def unit(x: float, column: str, tolerance: float) -> float:
    if x < -tolerance or x > 1.0 + tolerance:
        raise ValueError(f"{column}: expected a value in [0, 1], got {x!r}")
    return min(1.0, max(0.0, x))


def angle(x: float, column: str, scale: float) -> float:
    a = x * scale
    if abs(a) > math.pi:
        hint = "; if the file is in degrees pass angle_unit='degrees'" if scale == 1.0 else ""
        raise ValueError(f"{column}: {x!r} is not a head or eye angle (|angle| > pi rad){hint}")
    return a


GAZE_NAMES = ("eye_look_out_left", "eye_look_in_left", "eye_look_in_right", "eye_look_out_right",
              "eye_look_down_left", "eye_look_up_left", "eye_look_down_right", "eye_look_up_right")


def gaze_columns(eyes: np.ndarray, max_angle: float) -> np.ndarray:
    """(N, 4) eye angles (yaw_l, pitch_l, yaw_r, pitch_r), radians -> (N, 8) eye_look_*
    activations in the order of ``GAZE_NAMES`` (angle / max_angle, clipped to [0, 1]).

    Right-handed face frame (+X the subject's left, +Y up, +Z forward, as the rig's): yaw is
    about +Y (positive turns the gaze toward the subject's left), pitch about +X (positive
    turns it down).
    """
    e = np.asarray(eyes, dtype=np.float64)
    v = np.minimum(1.0, np.abs(e) / max_angle)
    yl, pl, yr, pr = (e[:, k] for k in range(4))
    out = np.zeros((len(e), 8))
    out[:, 0] = np.where(yl > 0, v[:, 0], 0.0)   # left eye toward +X: out
    out[:, 1] = np.where(yl < 0, v[:, 0], 0.0)
    out[:, 2] = np.where(yr > 0, v[:, 2], 0.0)   # right eye toward +X: in
    out[:, 3] = np.where(yr < 0, v[:, 2], 0.0)
    out[:, 4] = np.where(pl > 0, v[:, 1], 0.0)
    out[:, 5] = np.where(pl < 0, v[:, 1], 0.0)
    out[:, 6] = np.where(pr > 0, v[:, 3], 0.0)
    out[:, 7] = np.where(pr < 0, v[:, 3], 0.0)
    return out


def keep_increasing(times: np.ndarray, where: np.ndarray, rows: Rows, label: str, describe) -> np.ndarray:
    """(N,) bool: the rows kept so that times strictly increase (a row not after the last kept
    one is bad: raised or counted by ``rows``). ``describe(i)`` names row i's time."""
    n = len(times)
    keep = np.ones(n, dtype=bool)
    if n > 1:
        running = np.maximum.accumulate(times)
        keep[1:] = times[1:] > running[:-1]
    if not keep.all():
        last_kept = np.maximum.accumulate(np.where(keep, np.arange(n), 0))
        for i in np.flatnonzero(~keep):
            j = int(last_kept[i - 1])
            rows.bad(int(where[i]), label, f"{describe(i)} is not after the previous {label}'s {describe(j)}")
    return keep
