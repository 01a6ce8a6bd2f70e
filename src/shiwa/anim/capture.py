"""Captured performances: Live Link Face CSV, plain ARKit-name CSV / JSON, MediaPipe output.

``load_capture(path)`` reads any of them into a ``Capture``: frame times (s, from 0) and one
``Frame`` per captured frame, whose controls are ARKit blendshape names (or any other name of
``shiwa.runtime.controls.ALL_CONTROLS``), plus the head rotation and the gaze where the file
has them. Columns are matched by NAME, never by position.

Malformed input is never turned into a silent wrong animation. With ``on_error="raise"`` (the
default) the first bad row raises a ``TimelineError`` naming the line (CSV) or the frame
index (JSON) and what is wrong; with ``on_error="skip"`` bad rows are left out and counted
(``Capture.skipped``, ``Capture.skipped_rows``). A missing or unknown column is always an
error. Values a hair outside [0, 1] (within ``tolerance``, float noise such as 1.0000001 or
-1e-8 from the tracker) are clipped; values further out are errors. Formats and conventions
are documented in docs/formats.md.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TimelineError
from ..runtime.controls import ARKIT_BLENDSHAPES, CONTROL_MAP, closest_controls
from ..frame import Frame
from ..jsontext import parse_json, read_json_text

__all__ = ["LIVE_LINK_FACE_ANGLES", "LIVE_LINK_FACE_COLUMNS", "STANDARD_FPS", "Capture", "load_capture", "parse_timecode"]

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

_EYE_LOOK = tuple(n for n in ARKIT_BLENDSHAPES if n.startswith("eyeLook"))
_TIMECODE = re.compile(r"^\s*(\d{1,2}):(\d{2}):(\d{2})[:;](\d+(?:\.\d*)?)\s*$")
_PLAIN_HEAD = ("head_yaw", "head_pitch", "head_roll")


def _arkit(livelink_name: str) -> str:
    """``EyeBlinkLeft`` -> ``eyeBlinkLeft``."""
    return livelink_name[:1].lower() + livelink_name[1:]


@dataclass(frozen=True, eq=False)
class Capture:
    """A captured performance.

    times : (N,) float64 seconds, strictly increasing, from 0 (read-only)
    frames : N Frames (``Frame.time`` equals ``times``)
    fps : the capture's frame rate (given, inferred from the timecodes, or 1 / the median
        frame interval)
    skipped : how many rows or frames were left out (``on_error="skip"``; MediaPipe frames
        without a face)
    skipped_rows : their line numbers (CSV) or frame indices (JSON)
    source : the format read: ``"livelinkface"``, ``"csv"``, ``"json"`` or ``"mediapipe"``
    """

    times: np.ndarray
    frames: tuple[Frame, ...]
    fps: float
    skipped: int = 0
    skipped_rows: tuple[int, ...] = ()
    source: str = "csv"

    def __post_init__(self):
        t = np.array(self.times, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] != len(self.frames) or t.shape[0] == 0:
            raise TimelineError(f"expected (N,) times for N >= 1 frames, got {t.shape} for {len(self.frames)}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise TimelineError("expected finite, strictly increasing capture times")
        t.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "frames", tuple(self.frames))

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1] - self.times[0])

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
            f = self.frames[0 if i < 0 else -1]
            return Frame(f.controls, n_s=f.n_s, n_t=f.n_t, head=f.head, time=t)
        a, b = self.frames[i], self.frames[i + 1]
        w = (t - times[i]) / (times[i + 1] - times[i])
        controls = {}
        for n in list(a.controls) + [n for n in b.controls if n not in a.controls]:  # a stable order
            x = (1.0 - w) * a.controls.get(n, 0.0) + w * b.controls.get(n, 0.0)
            if x > 0.0:
                controls[n] = min(1.0, x)
        head = a.head if b.head is None else b.head if a.head is None else tuple(
            (1.0 - w) * x + w * y for x, y in zip(a.head, b.head)
        )
        return Frame(controls, n_s=a.n_s, n_t=a.n_t, head=head, time=t)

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


# -- shared row handling ------------------------------------------------------------------------
class _Rows:
    """Collects good rows and counts bad ones (``on_error``)."""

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


def _cell(text, column: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{column}: expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{column}: expected a finite number, got {text!r}")
    return x


def _unit(x: float, column: str, tolerance: float) -> float:
    if x < -tolerance or x > 1.0 + tolerance:
        raise ValueError(f"{column}: expected a value in [0, 1], got {x!r}")
    return min(1.0, max(0.0, x))


def _angle(x: float, column: str, scale: float) -> float:
    a = x * scale
    if abs(a) > math.pi:
        hint = "; if the file is in degrees pass angle_unit='degrees'" if scale == 1.0 else ""
        raise ValueError(f"{column}: {x!r} is not a head or eye angle (|angle| > pi rad){hint}")
    return a


def _gaze(yaw_l: float, pitch_l: float, yaw_r: float, pitch_r: float, max_angle: float) -> dict[str, float]:
    """Eye angles (rad) -> eye_look_* activations (angle / max_angle, clipped to [0, 1]).

    Right-handed face frame (+X the subject's left, +Y up, +Z forward, as the rig's): yaw is
    about +Y (positive turns the gaze toward the subject's left), pitch about +X (positive
    turns it down).
    """
    out: dict[str, float] = {}

    def put(name, angle):
        v = min(1.0, abs(angle) / max_angle)
        if v > 0.0:
            out[name] = v

    put("eye_look_out_left" if yaw_l > 0 else "eye_look_in_left", yaw_l)
    put("eye_look_in_right" if yaw_r > 0 else "eye_look_out_right", yaw_r)
    put("eye_look_down_left" if pitch_l > 0 else "eye_look_up_left", pitch_l)
    put("eye_look_down_right" if pitch_r > 0 else "eye_look_up_right", pitch_r)
    return out


def _finish(times, frames, fps, rows: _Rows, source: str) -> Capture:
    if not frames:
        if rows.first_error:
            raise TimelineError(f"every row was malformed; the first: {rows.first_error}")
        raise TimelineError(f"{rows.name}: no frames")
    t = np.asarray(times, dtype=np.float64)
    t = t - t[0]
    frames = [Frame(f.controls, head=f.head, time=float(ti)) for f, ti in zip(frames, t)]
    if fps is None:
        fps = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 30.0
    return Capture(t, tuple(frames), float(fps), len(rows.skipped), tuple(rows.skipped), source)


def _keep_increasing(times, frames, where, rows: _Rows, label: str, describe):
    kt, kf, kw = [], [], []
    for t, f, w in zip(times, frames, where):
        if kt and t <= kt[-1]:
            rows.bad(w, label, f"{describe(w)} is not after the previous {label}'s {describe(kw[-1])}")
            continue
        kt.append(t)
        kf.append(f)
        kw.append(w)
    return kt, kf


# -- Live Link Face -----------------------------------------------------------------------------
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


def _infer_timecode_fps(codes) -> float:
    max_ff = max(int(ff) for _, _, _, ff in codes)
    seconds = {(h, m, s) for h, m, s, _ in codes}
    for rate in STANDARD_FPS:
        if rate > max_ff and (len(seconds) > 1 or rate >= 60):
            return float(rate)
    if max_ff < 60:  # the whole take inside one second: the app's default rate
        return 60.0
    raise TimelineError(f"cannot infer the frame rate from timecode frame numbers up to {max_ff}; pass fps=")


def _load_livelink(text: str, name: str, *, fps, rows: _Rows, tolerance, angle_scale, eyes, eye_max_angle):
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if not header:
        raise TimelineError(f"{name}: empty file")
    header = [h.strip() for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise TimelineError(f"{name}: line 1: duplicate columns {dup}")
    known = set(LIVE_LINK_FACE_COLUMNS)
    unknown = [h for h in header if h not in known]
    if unknown:
        raise TimelineError(f"{name}: line 1: unknown columns {unknown} (expected the Live Link Face header)")
    required = [c for c in LIVE_LINK_FACE_COLUMNS if c not in ("BlendShapeCount",) + LIVE_LINK_FACE_ANGLES]
    missing = [c for c in required if c not in header]
    if missing:
        raise TimelineError(f"{name}: line 1: missing columns {missing}")
    col = {h: i for i, h in enumerate(header)}
    shapes = [(h, _arkit(h), col[h]) for h in header if _arkit(h) in CONTROL_MAP and h != "Timecode"]
    has_head = all(c in col for c in LIVE_LINK_FACE_ANGLES[:3])
    eye_cols = ("LeftEyeYaw", "LeftEyePitch", "RightEyeYaw", "RightEyePitch")
    has_eyes = all(c in col for c in eye_cols)
    fps = None if fps is None else float(fps)  # checked by load_capture
    parsed = []  # (line, timecode tuple, controls, head, eye angles)
    for cells in reader:
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells):
            continue
        try:
            if len(cells) != len(header):
                raise ValueError(f"expected {len(header)} cells, got {len(cells)}")
            code = parse_timecode(cells[col["Timecode"]])
            if fps is not None and code[3] >= fps:
                raise ValueError(f"Timecode: frame {code[3]:g} is not below the frame rate {fps:g}")
            controls = {}
            for h, arkit, i in shapes:
                v = _unit(_cell(cells[i], h), h, tolerance)
                if v > 0.0:
                    controls[arkit] = v
            head = tuple(_angle(_cell(cells[col[c]], c), c, angle_scale) for c in LIVE_LINK_FACE_ANGLES[:3]) if has_head else None
            eye = tuple(_angle(_cell(cells[col[c]], c), c, angle_scale) for c in eye_cols) if has_eyes else None
        except ValueError as e:
            rows.bad(line, "line", str(e))
            continue
        parsed.append((line, code, controls, head, eye))
    if not parsed:
        return _finish([], [], fps, rows, "livelinkface")

    use_angles = eyes == "angles" or (eyes == "auto" and has_eyes and any(any(p[4]) for p in parsed))
    if eyes == "angles" and not has_eyes:
        raise TimelineError(f"{name}: eyes='angles' needs the columns {list(eye_cols)}")
    rate = fps if fps is not None else _infer_timecode_fps([p[1] for p in parsed])
    times, frames, where = [], [], []
    for line, (h, m, s, ff), controls, head, eye in parsed:
        if use_angles:
            controls = {k: v for k, v in controls.items() if k not in _EYE_LOOK}
            controls.update(_gaze(*eye, eye_max_angle))
        times.append(h * 3600 + m * 60 + s + ff / rate)
        frames.append(Frame(controls, head=head))
        where.append(line)
    codes = {p[0]: p[1] for p in parsed}

    def describe(line):
        h, m, s, ff = codes[line]
        return f"timecode {h:02d}:{m:02d}:{s:02d}:{ff:g}"

    times, frames = _keep_increasing(times, frames, where, rows, "line", describe)
    return _finish(times, frames, rate, rows, "livelinkface")


# -- plain CSV / JSON of control names ----------------------------------------------------------
def _check_names(names, name: str, where: str):
    for n in names:
        if n not in CONTROL_MAP:
            near = closest_controls(n)
            hint = f" (closest known: {', '.join(near)})" if near else ""
            raise TimelineError(f"{name}: {where}: unknown control {n!r}{hint}")


def _load_plain_csv(text: str, name: str, *, fps, rows: _Rows, tolerance, angle_scale):
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if not header:
        raise TimelineError(f"{name}: empty file")
    header = [h.strip() for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise TimelineError(f"{name}: line 1: duplicate columns {dup}")
    has_time = "time" in header
    if not has_time and fps is None:
        raise TimelineError(f"{name}: line 1: no 'time' column; add one (seconds) or pass fps=")
    heads = [h for h in _PLAIN_HEAD if h in header]
    if heads and len(heads) != 3:
        raise TimelineError(f"{name}: line 1: head columns must come as all of {list(_PLAIN_HEAD)}, got {heads}")
    columns = [h for h in header if h != "time" and h not in _PLAIN_HEAD]
    # ARKit names also as Live Link Face capitalises them (EyeBlinkLeft)
    as_name = {h: _arkit(h) if h not in CONTROL_MAP and _arkit(h) in ARKIT_BLENDSHAPES else h for h in columns}
    _check_names(as_name.values(), name, "line 1")
    if len(set(as_name.values())) != len(columns):
        raise TimelineError(f"{name}: line 1: a blendshape appears twice (in two spellings)")
    col = {h: i for i, h in enumerate(header)}
    times, frames, where = [], [], []
    for cells in reader:
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells):
            continue
        try:
            if len(cells) != len(header):
                raise ValueError(f"expected {len(header)} cells, got {len(cells)}")
            t = _cell(cells[col["time"]], "time") if has_time else len(frames) / fps
            controls = {}
            for h, n in as_name.items():
                v = _unit(_cell(cells[col[h]], h), h, tolerance)
                if v > 0.0:
                    controls[n] = v
            head = tuple(_angle(_cell(cells[col[c]], c), c, angle_scale) for c in _PLAIN_HEAD) if heads else None
        except ValueError as e:
            rows.bad(line, "line", str(e))
            continue
        times.append(t)
        frames.append(Frame(controls, head=head))
        where.append(line)
    tt = dict(zip(where, times))
    times, frames = _keep_increasing(times, frames, where, rows, "line", lambda w: f"time {tt[w]:.6g} s")
    return _finish(times, frames, fps, rows, "csv")


def _load_plain_json(data, name: str, *, fps, rows: _Rows, tolerance, angle_scale):
    if isinstance(data, Mapping):
        if "fps" in data and fps is None:
            fps = data["fps"]
            if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0 or not math.isfinite(fps):
                raise TimelineError(f"{name}: fps: expected a positive frame rate, got {fps!r}")
        items = data.get("frames")
        if not isinstance(items, list):
            raise TimelineError(f"{name}: expected 'frames': a list of frame objects")
    else:
        items = data
    times, frames, where = [], [], []
    for i, item in enumerate(items):
        try:
            if not isinstance(item, Mapping):
                raise ValueError(f"expected an object, got {type(item).__name__}")
            if "controls" in item:
                values = item["controls"]
                extra = set(item) - {"time", "head", "controls"}
                if extra or not isinstance(values, Mapping):
                    raise ValueError(f"expected keys time, head, controls (an object), got {sorted(item)}")
            else:
                values = {k: v for k, v in item.items() if k not in ("time", "head")}
            _check_names(values, name, f"frames[{i}]")
            if "time" in item:
                t = _cell(item["time"], "time")
            elif fps is not None:
                t = i / float(fps)
            else:
                raise TimelineError(f"{name}: frames[{i}]: no 'time'; give every frame a time or pass fps=")
            controls = {}
            for n, v in values.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"{n}: expected a number, got {v!r}")
                v = _unit(_cell(v, n), n, tolerance)
                if v > 0.0:
                    controls[n] = v
            head = item.get("head")
            if head is not None:
                if not isinstance(head, list) or len(head) != 3:
                    raise ValueError(f"head: expected [yaw, pitch, roll], got {head!r}")
                head = tuple(_angle(_cell(x, "head"), "head", angle_scale) for x in head)
        except TimelineError:
            raise  # structural: an unknown name or a missing time is never skipped
        except ValueError as e:
            rows.bad(i, "frames", str(e))
            continue
        times.append(t)
        frames.append(Frame(controls, head=head))
        where.append(i)
    tt = dict(zip(where, times))
    times, frames = _keep_increasing(times, frames, where, rows, "frames", lambda w: f"time {tt[w]:.6g} s")
    return _finish(times, frames, fps, rows, "json")


# -- MediaPipe Face Landmarker ------------------------------------------------------------------
def _mediapipe_categories(item):
    """The blendshape categories of one frame (first face), or None when no face."""
    if "categories" in item:
        return item["categories"]
    shapes = item.get("faceBlendshapes", item.get("face_blendshapes"))
    if shapes is None:
        raise ValueError("expected 'categories' or 'faceBlendshapes'")
    if not isinstance(shapes, list):
        raise ValueError(f"faceBlendshapes: expected a list (one entry per face), got {type(shapes).__name__}")
    if not shapes:
        return None
    first = shapes[0]
    return first.get("categories") if isinstance(first, Mapping) else first


def _is_mediapipe(items) -> bool:
    return bool(items) and isinstance(items[0], Mapping) and any(
        k in items[0] for k in ("categories", "faceBlendshapes", "face_blendshapes", "timestampMs", "timestamp_ms")
    )


def _load_mediapipe(items, name: str, *, fps, rows: _Rows, tolerance):
    times, frames, where = [], [], []
    no_face = []
    for i, item in enumerate(items):
        try:
            if not isinstance(item, Mapping):
                raise ValueError(f"expected an object, got {type(item).__name__}")
            cats = _mediapipe_categories(item)
            if cats is None:
                no_face.append(i)
                continue
            if not isinstance(cats, list):
                raise ValueError(f"categories: expected a list, got {type(cats).__name__}")
            ts = item.get("timestampMs", item.get("timestamp_ms"))
            if ts is not None:
                t = _cell(ts, "timestampMs") / 1000.0
            elif fps is not None:
                t = i / float(fps)
            else:
                raise TimelineError(f"{name}: frames[{i}]: no 'timestampMs'; pass fps=")
            controls = {}
            for j, c in enumerate(cats):
                if not isinstance(c, Mapping):
                    raise ValueError(f"categories[{j}]: expected an object, got {c!r}")
                n = c.get("categoryName", c.get("category_name"))
                if n not in CONTROL_MAP:
                    near = closest_controls(str(n))
                    hint = f" (closest known: {', '.join(near)})" if near else ""
                    raise TimelineError(f"{name}: frames[{i}].categories[{j}]: unknown blendshape {n!r}{hint}")
                s = c.get("score")
                if isinstance(s, bool) or not isinstance(s, (int, float)):
                    raise ValueError(f"categories[{j}] ({n}): expected a numeric score, got {s!r}")
                v = _unit(_cell(s, n), n, tolerance)
                if v > 0.0 and n != "_neutral":
                    controls[n] = v
        except TimelineError:
            raise  # structural: an unknown name or a missing timestamp is never skipped
        except ValueError as e:
            rows.bad(i, "frames", str(e))
            continue
        times.append(t)
        frames.append(Frame(controls))
        where.append(i)
    rows.skipped.extend(no_face)
    tt = dict(zip(where, times))
    times, frames = _keep_increasing(times, frames, where, rows, "frames", lambda w: f"timestamp {tt[w] * 1000:.6g} ms")
    rows.skipped.sort()
    return _finish(times, frames, fps, rows, "mediapipe")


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
    """
    formats = ("auto", "livelinkface", "csv", "json", "mediapipe")
    if format not in formats:
        raise TimelineError(f"format: expected one of {formats}, got {format!r}")
    if angle_unit not in ("radians", "degrees"):
        raise TimelineError(f"angle_unit: expected 'radians' or 'degrees', got {angle_unit!r}")
    if eyes not in ("auto", "angles", "blendshapes"):
        raise TimelineError(f"eyes: expected 'auto', 'angles' or 'blendshapes', got {eyes!r}")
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
    name = p.name
    rows = _Rows(on_error, name)
    scale = 1.0 if angle_unit == "radians" else math.pi / 180.0
    text = read_json_text(p, error=TimelineError, what="capture")
    kind = format
    if kind == "auto":
        if p.suffix.lower() == ".json" or text.lstrip()[:1] in ("[", "{"):
            kind = "json"
        else:
            first = text.splitlines()[0] if text.strip() else ""
            kind = "livelinkface" if "Timecode" in [c.strip() for c in first.split(",")] else "csv"
    if kind == "livelinkface":
        return _load_livelink(
            text, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=scale, eyes=eyes, eye_max_angle=eye_max_angle
        )
    if kind == "csv":
        return _load_plain_csv(text, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=scale)
    data = parse_json(text, name, error=TimelineError)
    items = data.get("frames") if isinstance(data, Mapping) else data
    if not isinstance(items, list):
        raise TimelineError(f"{name}: expected a list of frames or an object with 'frames'")
    if kind == "mediapipe" or (kind == "json" and _is_mediapipe(items)):
        return _load_mediapipe(items, name, fps=fps, rows=rows, tolerance=tolerance)
    return _load_plain_json(data, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=scale)
