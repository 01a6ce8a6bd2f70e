"""The capture file formats (docs/formats.md), each read into a columnar ``Capture``.

CSV files (Live Link Face, plain) are read line by line from the open file; JSON files
(MediaPipe, plain frames) are parsed whole (JSON has no streaming form in the standard
library) and turned into columns at once.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import TimelineError
from ..jsontext import parse_json, read_json_text
from ..runtime.controls import ARKIT_BLENDSHAPES, CONTROL_MAP, closest_controls
from .capture import Capture
from .capture_rows import (GAZE_NAMES, LIVE_LINK_FACE_ANGLES, LIVE_LINK_FACE_COLUMNS, Rows, Table, angle, arkit,
                           cell, gaze_columns, infer_timecode_fps, keep_increasing, parse_timecode, unit)

__all__ = ["read"]

_EYE_LOOK = tuple(n for n in ARKIT_BLENDSHAPES if n.startswith("eyeLook"))
_PLAIN_HEAD = ("head_yaw", "head_pitch", "head_roll")
_EYE_ANGLES = ("LeftEyeYaw", "LeftEyePitch", "RightEyeYaw", "RightEyePitch")


def read(p: Path, *, fps, on_error: str, format: str, angle_scale: float, eyes: str, eye_max_angle: float,
         tolerance: float, time_scale: float) -> Capture:
    """``load_capture``'s work once its arguments are checked."""
    name = p.name
    rows = Rows(on_error, name)
    kind = format
    if kind in ("auto", "livelinkface", "csv"):
        head = _peek(p)
        if kind == "auto":
            if p.suffix.lower() == ".json" or head.lstrip()[:1] in ("[", "{"):
                kind = "json"
            else:
                first = head.splitlines()[0] if head.strip() else ""
                kind = "livelinkface" if "Timecode" in [c.strip() for c in first.split(",")] else "csv"
    if kind in ("livelinkface", "csv"):
        with open(p, encoding="utf-8-sig", newline="") as fh:
            reader = csv.reader(fh)
            try:
                if kind == "livelinkface":
                    return _livelink(reader, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=angle_scale,
                                     eyes=eyes, eye_max_angle=eye_max_angle)
                return _plain_csv(reader, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=angle_scale,
                                  time_scale=time_scale)
            except UnicodeDecodeError as exc:
                raise TimelineError(f"{name}: expected UTF-8 text, got a byte 0x{exc.object[exc.start]:02x} that is "
                                    f"not UTF-8 after line {reader.line_num}") from None
    data = parse_json(read_json_text(p, error=TimelineError, what="capture"), name, error=TimelineError)
    items = data.get("frames") if isinstance(data, Mapping) else data
    if not isinstance(items, list):
        raise TimelineError(f"{name}: expected a list of frames or an object with 'frames'")
    if kind == "mediapipe" or (kind == "json" and _is_mediapipe(items)):
        return _mediapipe(items, name, fps=fps, rows=rows, tolerance=tolerance)
    return _plain_json(data, name, fps=fps, rows=rows, tolerance=tolerance, angle_scale=angle_scale,
                       time_scale=time_scale)


def _peek(p: Path, size: int = 4096) -> str:
    with open(p, "rb") as fh:
        raw = fh.read(size)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if exc.start >= len(raw) - 3:  # a character cut by the peek's end
            return raw[: exc.start].decode("utf-8-sig")
        raise TimelineError(f"{p.name}: expected UTF-8 text, got a byte 0x{raw[exc.start]:02x} that is not UTF-8 "
                            f"at offset {exc.start}") from None


def _finish(times, names, values, head, keep, fps, rows: Rows, source: str) -> Capture:
    times, values = times[keep], values[keep]
    head = None if head is None else head[keep]
    if not len(times):
        if rows.first_error:
            raise TimelineError(f"every row was malformed; the first: {rows.first_error}")
        raise TimelineError(f"{rows.name}: no frames")
    t = times - times[0]
    if fps is None:
        fps = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 30.0
    return Capture(t, tuple(names), values, head, float(fps), len(rows.skipped), tuple(sorted(rows.skipped)), source)


def _header(reader, name: str) -> list[str]:
    header = next(reader, None)
    if not header:
        raise TimelineError(f"{name}: empty file")
    header = [h.strip() for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise TimelineError(f"{name}: line 1: duplicate columns {dup}")
    return header


def _good_rows(reader, n_cells: int, rows: Rows, parse):
    """(line, parse(cells)) for each CSV row that is not blank, has ``n_cells`` cells and parses;
    a row that does not is bad (``rows``: raised or counted)."""
    for cells in reader:
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells):
            continue
        try:
            if len(cells) != n_cells:
                raise ValueError(f"expected {n_cells} cells, got {len(cells)}")
            parsed = parse(cells)
        except ValueError as e:
            rows.bad(line, "line", str(e))
            continue
        yield line, parsed


def _check_names(names, name: str, where: str):
    for n in names:
        if n not in CONTROL_MAP:
            near = closest_controls(n)
            hint = f" (closest known: {', '.join(near)})" if near else ""
            raise TimelineError(f"{name}: {where}: unknown control {n!r}{hint}")


# -- Live Link Face -----------------------------------------------------------------------------
def _livelink(reader, name: str, *, fps, rows: Rows, tolerance, angle_scale, eyes, eye_max_angle) -> Capture:
    header = _header(reader, name)
    known = set(LIVE_LINK_FACE_COLUMNS)
    unknown = [h for h in header if h not in known]
    if unknown:
        raise TimelineError(f"{name}: line 1: unknown columns {unknown} (expected the Live Link Face header)")
    required = [c for c in LIVE_LINK_FACE_COLUMNS if c not in ("BlendShapeCount",) + LIVE_LINK_FACE_ANGLES]
    missing = [c for c in required if c not in header]
    if missing:
        raise TimelineError(f"{name}: line 1: missing columns {missing}")
    col = {h: i for i, h in enumerate(header)}
    shapes = [(h, col[h]) for h in header if arkit(h) in CONTROL_MAP and h != "Timecode"]
    names = [arkit(h) for h, _ in shapes]
    has_head = all(c in col for c in LIVE_LINK_FACE_ANGLES[:3])
    has_eyes = all(c in col for c in _EYE_ANGLES)
    angle_cols = ([(c, col[c]) for c in LIVE_LINK_FACE_ANGLES[:3]] if has_head else []) + \
        ([(c, col[c]) for c in _EYE_ANGLES] if has_eyes else [])
    fps = None if fps is None else float(fps)  # checked by load_capture
    values = Table(len(shapes))
    angles = Table(len(angle_cols), dtype=np.float64)
    codes = Table(2, dtype=np.float64)  # whole seconds, frame field
    tc = col["Timecode"]

    def parse(cells):
        h, m, s, ff = parse_timecode(cells[tc])
        if fps is not None and ff >= fps:
            raise ValueError(f"Timecode: frame {ff:g} is not below the frame rate {fps:g}")
        return ((h * 3600 + m * 60 + s, ff), [unit(cell(cells[i], c), c, tolerance) for c, i in shapes],
                [angle(cell(cells[i], c), c, angle_scale) for c, i in angle_cols])

    where: list[int] = []
    for line, (code, row, arow) in _good_rows(reader, len(header), rows, parse):
        values.append(row)
        angles.append(arow)
        codes.append(code)
        where.append(line)
    v, a, c = values.array(), angles.array(), codes.array()
    if not len(v):
        return _finish(np.zeros(0), names, v, None, np.zeros(0, bool), fps, rows, "livelinkface")
    head = a[:, :3] if has_head else None
    eye = a[:, -4:] if has_eyes else None
    use_angles = eyes == "angles" or (eyes == "auto" and has_eyes and bool(np.any(eye != 0.0)))
    if eyes == "angles" and not has_eyes:
        raise TimelineError(f"{name}: eyes='angles' needs the columns {list(_EYE_ANGLES)}")
    if use_angles:
        keep_cols = [k for k, n in enumerate(names) if n not in _EYE_LOOK]
        v = np.hstack([v[:, keep_cols], gaze_columns(eye, eye_max_angle).astype(np.float32)])
        names = [names[k] for k in keep_cols] + list(GAZE_NAMES)
    rate = fps if fps is not None else infer_timecode_fps(c[:, 0], c[:, 1])
    times = c[:, 0] + c[:, 1] / rate
    where_a = np.asarray(where, dtype=np.int64)

    def describe(i):
        whole, ff = int(c[i, 0]), float(c[i, 1])
        return f"timecode {whole // 3600:02d}:{whole // 60 % 60:02d}:{whole % 60:02d}:{ff:g}"

    keep = keep_increasing(times, where_a, rows, "line", describe)
    return _finish(times, names, v, head, keep, rate, rows, "livelinkface")


# -- plain CSV / JSON of control names ----------------------------------------------------------
def _plain_csv(reader, name: str, *, fps, rows: Rows, tolerance, angle_scale, time_scale) -> Capture:
    header = _header(reader, name)
    has_time = "time" in header
    if not has_time and fps is None:
        raise TimelineError(f"{name}: line 1: no 'time' column; add one (seconds) or pass fps=")
    heads = [h for h in _PLAIN_HEAD if h in header]
    if heads and len(heads) != 3:
        raise TimelineError(f"{name}: line 1: head columns must come as all of {list(_PLAIN_HEAD)}, got {heads}")
    columns = [h for h in header if h != "time" and h not in _PLAIN_HEAD]
    # ARKit names also as Live Link Face capitalises them (EyeBlinkLeft)
    as_name = {h: arkit(h) if h not in CONTROL_MAP and arkit(h) in ARKIT_BLENDSHAPES else h for h in columns}
    _check_names(as_name.values(), name, "line 1")
    if len(set(as_name.values())) != len(columns):
        raise TimelineError(f"{name}: line 1: a blendshape appears twice (in two spellings)")
    col = {h: i for i, h in enumerate(header)}
    cols = [(h, col[h]) for h in columns]
    head_cols = [(c, col[c]) for c in _PLAIN_HEAD] if heads else []
    values, angles = Table(len(cols)), Table(len(head_cols), dtype=np.float64)
    times: list[float] = []
    where: list[int] = []

    def parse(cells):
        t = cell(cells[col["time"]], "time") * time_scale if has_time else len(times) / fps
        return (t, [unit(cell(cells[i], h), h, tolerance) for h, i in cols],
                [angle(cell(cells[i], c), c, angle_scale) for c, i in head_cols])

    for line, (t, row, arow) in _good_rows(reader, len(header), rows, parse):
        times.append(t)
        values.append(row)
        angles.append(arow)
        where.append(line)
    t = np.asarray(times, dtype=np.float64)
    keep = keep_increasing(t, np.asarray(where, dtype=np.int64), rows, "line", lambda i: f"time {t[i]:.6g} s")
    head = angles.array() if heads else None
    return _finish(t, [as_name[h] for h in columns], values.array(), head, keep, fps, rows, "csv")


def _plain_json(data, name: str, *, fps, rows: Rows, tolerance, angle_scale, time_scale) -> Capture:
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
    parsed = []  # (time, controls, head) of the good frames: the JSON objects are in memory anyway
    where: list[int] = []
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
                t = cell(item["time"], "time") * time_scale
            elif fps is not None:
                t = i / float(fps)
            else:
                raise TimelineError(f"{name}: frames[{i}]: no 'time'; give every frame a time or pass fps=")
            controls = {}
            for n, v in values.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"{n}: expected a number, got {v!r}")
                x = unit(cell(v, n), n, tolerance)
                if x > 0.0:
                    controls[n] = x
            head = item.get("head")
            if head is not None:
                if not isinstance(head, list) or len(head) != 3:
                    raise ValueError(f"head: expected [yaw, pitch, roll], got {head!r}")
                head = tuple(angle(cell(x, "head"), "head", angle_scale) for x in head)
        except TimelineError:
            raise  # structural: an unknown name or a missing time is never skipped
        except ValueError as e:
            rows.bad(i, "frames", str(e))
            continue
        parsed.append((t, controls, head))
        where.append(i)
    return _columns(parsed, where, name, fps, rows, "json", "frames", lambda t: f"time {t:.6g} s")


def _columns(parsed, where, name, fps, rows: Rows, source: str, label: str, describe_time) -> Capture:
    """(time, controls, head) rows -> a columnar Capture (columns in first-seen order)."""
    names: dict[str, int] = {}
    for _, controls, _ in parsed:
        for n in controls:
            names.setdefault(n, len(names))
    values = np.zeros((len(parsed), len(names)), dtype=np.float32)
    for r, (_, controls, _) in enumerate(parsed):
        for n, x in controls.items():
            values[r, names[n]] = x
    head = None
    if any(h is not None for _, _, h in parsed):
        head = np.array([h if h is not None else (np.nan,) * 3 for _, _, h in parsed], dtype=np.float64)
    t = np.array([p[0] for p in parsed], dtype=np.float64)
    keep = keep_increasing(t, np.asarray(where, dtype=np.int64), rows, label, lambda i: describe_time(t[i]))
    return _finish(t, list(names), values, head, keep, fps, rows, source)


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


def _mediapipe(items, name: str, *, fps, rows: Rows, tolerance) -> Capture:
    parsed, where, no_face = [], [], []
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
                t = cell(ts, "timestampMs") / 1000.0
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
                x = unit(cell(s, n), n, tolerance)
                if x > 0.0 and n != "_neutral":
                    controls[n] = x
        except TimelineError:
            raise  # structural: an unknown name or a missing timestamp is never skipped
        except ValueError as e:
            rows.bad(i, "frames", str(e))
            continue
        parsed.append((t, controls, None))
        where.append(i)
    rows.skipped.extend(no_face)
    return _columns(parsed, where, name, fps, rows, "mediapipe", "frames", lambda t: f"timestamp {t * 1000:.6g} ms")
