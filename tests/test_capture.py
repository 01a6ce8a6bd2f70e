"""Captured performances (shiwa.anim.capture): Live Link Face CSV, plain CSV / JSON, MediaPipe."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from shiwa.anim.capture import (
    LIVE_LINK_FACE_COLUMNS,
    Capture,
    load_capture,
    parse_timecode,
)
from shiwa.errors import TimelineError
from shiwa.runtime.controls import ARKIT_BLENDSHAPES, MEDIAPIPE_BLENDSHAPES
from shiwa.frame import Frame

# The header Live Link Face writes, typed out on its own (63 columns; JawRight before JawLeft and
# MouthRight before MouthLeft, unlike ARKit's own order).
REAL_HEADER = (
    "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,"
    "EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,"
    "EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,"
    "MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,"
    "MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
    "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,"
    "MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,"
    "CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,"
    "LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll"
).split(",")


def test_header_constant_is_the_real_one():
    assert len(REAL_HEADER) == 63
    assert list(LIVE_LINK_FACE_COLUMNS) == REAL_HEADER
    shapes = {h[0].lower() + h[1:] for h in REAL_HEADER[2:54]}
    assert shapes == set(ARKIT_BLENDSHAPES)


def _llf_rows(n=6, fps=60, start=(14, 3, 52, 55)):
    """n rows: jawOpen ramps, browInnerUp = 0.5, head yaw ramps, left eye looks out."""
    h, m, s, ff = start
    rows = []
    for i in range(n):
        f = ff + i
        ss, f = s + f // fps, f % fps
        row = {c: 0.0 for c in REAL_HEADER[2:]}
        row["Timecode"] = f"{h:02d}:{m:02d}:{ss:02d}:{f:02d}.{(i * 37) % 1000:03d}"
        row["BlendShapeCount"] = 61
        row["JawOpen"] = i / (n - 1)
        row["BrowInnerUp"] = 0.5
        row["MouthSmileLeft"] = 0.25
        row["HeadYaw"] = 0.02 * i
        row["HeadPitch"] = -0.1
        row["LeftEyeYaw"] = math.radians(15)
        row["RightEyePitch"] = -math.radians(30)
        rows.append(row)
    return rows


def _write_csv(path, header, rows):
    lines = [",".join(header)] + [",".join(str(r[c]) for c in header) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def llf(tmp_path):
    return _write_csv(tmp_path / "take.csv", REAL_HEADER, _llf_rows())


def test_live_link_face(llf):
    cap = load_capture(llf)
    assert isinstance(cap, Capture) and cap.source == "livelinkface"
    assert len(cap) == 6 and cap.skipped == 0
    assert cap.fps == 60.0  # frame field reaches 59 and wraps: 60 fps
    # times: (FF + fraction) / fps from the first row, across the second boundary
    fracs = [(i * 37 % 1000) / 1000 for i in range(6)]
    expected = [(55 + i + fracs[i]) / 60 - (55 + fracs[0]) / 60 for i in range(6)]
    np.testing.assert_allclose(cap.times, expected, atol=1e-9)
    f = cap.frames[-1]
    assert isinstance(f, Frame) and f.time == cap.times[-1]
    assert f.controls["jawOpen"] == 1.0
    assert f.controls["browInnerUp"] == 0.5
    assert f.controls["mouthSmileLeft"] == 0.25
    assert "jawOpen" not in cap.frames[0].controls  # zeros are left out
    np.testing.assert_allclose(f.head, (0.1, -0.1, 0.0))
    # gaze from the eye angles: left yaw +15 deg = out, right pitch -30 deg = up (full)
    assert f.controls["eye_look_out_left"] == pytest.approx(0.5)
    assert f.controls["eye_look_up_right"] == pytest.approx(1.0)
    assert not any(k.startswith("eyeLook") for k in f.controls)
    assert cap.duration == pytest.approx(cap.times[-1])


def test_columns_matched_by_name_not_position(tmp_path, llf):
    rng = np.random.default_rng(7)
    header = list(REAL_HEADER)
    rng.shuffle(header)
    shuffled = load_capture(_write_csv(tmp_path / "shuffled.csv", header, _llf_rows()))
    plain = load_capture(llf)
    np.testing.assert_array_equal(shuffled.times, plain.times)
    assert shuffled.frames == plain.frames


def test_live_link_face_fps_given_and_inferred(tmp_path):
    rows30 = _llf_rows(n=40, fps=30, start=(0, 0, 1, 0))
    p = _write_csv(tmp_path / "t30.csv", REAL_HEADER, rows30)
    assert load_capture(p).fps == 30.0
    cap = load_capture(p, fps=30)
    assert cap.fps == 30.0 and cap.duration == pytest.approx((39 + 39 * 37 % 1000 / 1000) / 30, abs=1e-9)
    with pytest.raises(TimelineError, match="line 2: Timecode: frame 55 is not below the frame rate 30"):
        load_capture(_write_csv(tmp_path / "t60.csv", REAL_HEADER, _llf_rows()), fps=30)


def test_live_link_face_angle_units_and_eye_source(tmp_path):
    rows = _llf_rows()
    for r in rows:
        r["HeadYaw"] = 10.0  # degrees: not radians
    p = _write_csv(tmp_path / "deg.csv", REAL_HEADER, rows)
    with pytest.raises(TimelineError, match="line 2: HeadYaw: 10.0 is not a head or eye angle.*angle_unit='degrees'"):
        load_capture(p)
    cap = load_capture(p, angle_unit="degrees")
    assert cap.frames[0].head[0] == pytest.approx(math.radians(10))
    # gaze from the blendshapes instead
    rows = _llf_rows()
    for r in rows:
        r["EyeLookInLeft"] = 0.7
    cap = load_capture(_write_csv(tmp_path / "bs.csv", REAL_HEADER, rows), eyes="blendshapes")
    assert cap.frames[0].controls["eyeLookInLeft"] == pytest.approx(0.7, abs=1e-7)  # float32 columns
    assert not any(k.startswith("eye_look") for k in cap.frames[0].controls)
    # all eye angles zero: auto falls back to the blendshapes
    for r in rows:
        r["LeftEyeYaw"] = r["RightEyePitch"] = 0.0
    cap = load_capture(_write_csv(tmp_path / "zero.csv", REAL_HEADER, rows))
    assert cap.frames[0].controls["eyeLookInLeft"] == pytest.approx(0.7, abs=1e-7)


def test_live_link_face_without_angle_columns(tmp_path):
    header = REAL_HEADER[:54]
    cap = load_capture(_write_csv(tmp_path / "noangles.csv", header, _llf_rows()))
    assert cap.frames[0].head is None
    with pytest.raises(TimelineError, match="eyes='angles' needs the columns"):
        load_capture(tmp_path / "noangles.csv", eyes="angles")


def test_values_a_hair_out_of_range_are_clipped(tmp_path):
    rows = _llf_rows()
    rows[1]["JawOpen"] = 1.0000001
    rows[2]["BrowInnerUp"] = -1e-7
    cap = load_capture(_write_csv(tmp_path / "noise.csv", REAL_HEADER, rows))
    assert cap.frames[1].controls["jawOpen"] == 1.0
    assert "browInnerUp" not in cap.frames[2].controls


# -- malformed Live Link Face files: error with the line, or skip and count ------------------------
SHUFFLED_HEADER = [REAL_HEADER[i] for i in np.random.default_rng(11).permutation(len(REAL_HEADER))]


def _malformed(tmp_path, edit, header=SHUFFLED_HEADER):
    """The real header, columns reordered, with one row edited."""
    rows = _llf_rows()
    edit(rows)
    return _write_csv(tmp_path / "bad.csv", header, rows)


CASES = [
    ("non-numeric", lambda r: r[2].update(JawOpen="abc"), r"bad.csv: line 4: JawOpen: expected a number, got 'abc'"),
    ("nan", lambda r: r[1].update(MouthPucker="nan"), r"line 3: MouthPucker: expected a finite number"),
    ("out of range", lambda r: r[3].update(BrowDownLeft=1.5), r"line 5: BrowDownLeft: expected a value in \[0, 1\], got 1.5"),
    ("negative", lambda r: r[0].update(CheekPuff=-0.2), r"line 2: CheekPuff: expected a value in \[0, 1\], got -0.2"),
    ("backwards", lambda r: r[3].update(Timecode="14:03:52:50.000"), r"line 5: timecode 14:03:52:50 is not after the previous line's timecode 14:03:52:57"),
    ("repeated", lambda r: r[2].update(Timecode=r[1]["Timecode"]), r"line 4: timecode .* is not after the previous line's"),
    ("bad timecode", lambda r: r[4].update(Timecode="14:03:5"), r"line 6: Timecode: expected HH:MM:SS:FF.fff, got '14:03:5'"),
    ("bad minutes", lambda r: r[4].update(Timecode="14:73:52:01.000"), r"line 6: Timecode: minutes and seconds must be < 60"),
]


@pytest.mark.parametrize("label, edit, match", CASES, ids=[c[0] for c in CASES])
def test_malformed_rows_raise_with_line(tmp_path, label, edit, match):
    with pytest.raises(TimelineError, match=match):
        load_capture(_malformed(tmp_path, edit))


@pytest.mark.parametrize("label, edit, match", CASES, ids=[c[0] for c in CASES])
def test_malformed_rows_skip_and_count(tmp_path, label, edit, match):
    cap = load_capture(_malformed(tmp_path, edit), on_error="skip")
    assert cap.skipped == 1 and len(cap) == 5
    assert cap.skipped_rows[0] == int(match.split("line ")[1].split(":")[0])
    assert np.all(np.diff(cap.times) > 0)


def test_short_row(tmp_path):
    p = _write_csv(tmp_path / "short.csv", REAL_HEADER, _llf_rows())
    lines = p.read_text().splitlines()
    lines[3] = ",".join(lines[3].split(",")[:40])
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(TimelineError, match="line 4: expected 63 cells, got 40"):
        load_capture(p)
    assert load_capture(p, on_error="skip").skipped_rows == (4,)
    # a hiccup row as the app sometimes records it: BlendShapeCount 0, value cells missing
    lines[3] = lines[3].split(",")[0] + ",0"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(TimelineError, match="line 4: expected 63 cells, got 2"):
        load_capture(p)
    cap = load_capture(p, on_error="skip")
    assert cap.skipped == 1 and len(cap) == 5


def test_missing_and_unknown_columns_always_raise(tmp_path):
    header = [c for c in REAL_HEADER if c not in ("JawOpen", "EyeBlinkLeft")]
    p = _write_csv(tmp_path / "missing.csv", header, _llf_rows())
    for mode in ("raise", "skip"):
        with pytest.raises(TimelineError, match=r"line 1: missing columns \['EyeBlinkLeft', 'JawOpen'\]"):
            load_capture(p, on_error=mode)
    rows = _llf_rows()
    for r in rows:
        r["MouthSmile"] = 0.0
    p = _write_csv(tmp_path / "unknown.csv", REAL_HEADER + ["MouthSmile"], rows)
    with pytest.raises(TimelineError, match=r"line 1: unknown columns \['MouthSmile'\]"):
        load_capture(p, on_error="skip")
    p = _write_csv(tmp_path / "dup.csv", REAL_HEADER + ["JawOpen"], _llf_rows())
    with pytest.raises(TimelineError, match=r"duplicate columns \['JawOpen'\]"):
        load_capture(p)


def test_all_rows_bad(tmp_path):
    def edit(rows):
        for r in rows:
            r["JawOpen"] = "x"

    with pytest.raises(TimelineError, match="every row was malformed; the first: bad.csv: line 2"):
        load_capture(_malformed(tmp_path, edit), on_error="skip")
    (tmp_path / "header.csv").write_text(",".join(REAL_HEADER) + "\n")
    with pytest.raises(TimelineError, match="no frames"):
        load_capture(tmp_path / "header.csv")


def test_parse_timecode():
    assert parse_timecode("14:03:52:28.207") == (14, 3, 52, 28.207)
    assert parse_timecode("00:00:01:05") == (0, 0, 1, 5.0)
    with pytest.raises(ValueError, match="HH:MM:SS:FF"):
        parse_timecode("1:2:3")


# -- Capture ------------------------------------------------------------------------------------
def test_capture_at_interpolates(llf):
    cap = load_capture(llf)
    t0, t1 = cap.times[2], cap.times[3]
    mid = cap.at(0.5 * (t0 + t1))
    assert mid.controls["jawOpen"] == pytest.approx(0.5 * (0.4 + 0.6))
    assert mid.head[0] == pytest.approx(0.05)
    assert cap.at(-1.0).controls == cap.frames[0].controls
    assert cap.at(99.0).controls == cap.frames[-1].controls
    frames = cap.resample(120)
    assert len(frames) == int(cap.duration * 120 + 1e-9) + 1
    with pytest.raises(TimelineError, match="fps"):
        cap.resample(0)
    with pytest.raises(TimelineError, match="time"):
        cap.at(float("nan"))


def test_capture_checks_its_arrays():
    with pytest.raises(TimelineError, match="strictly increasing"):
        Capture.from_frames(np.array([0.0, 0.0]), (Frame(), Frame()), 30.0)
    with pytest.raises(TimelineError, match="one time per frame"):
        Capture.from_frames(np.array([0.0]), (Frame(), Frame()), 30.0)
    with pytest.raises(TimelineError, match="expected \\(N,\\) times"):
        Capture(np.zeros(0), (), np.zeros((0, 0)), None, 30.0)
    with pytest.raises(TimelineError, match=r"head as \(2, 3\)"):
        Capture(np.array([0.0, 1.0]), ("jawOpen",), np.zeros((2, 1)), np.zeros((2, 2)), 30.0)
    with pytest.raises(TimelineError, match="distinct control names"):
        Capture(np.array([0.0, 1.0]), ("jawOpen", "jawOpen"), np.zeros((2, 2)), None, 30.0)
    cap = Capture.from_frames([0.0, 0.5], (Frame({"jawOpen": 0.5}, head=(0.1, 0, 0)), Frame({"AU1": 1.0})), 2.0)
    assert cap.names == ("jawOpen", "AU1") and cap.values.shape == (2, 2)
    assert cap.frames[0].head == (0.1, 0.0, 0.0) and cap.frames[1].head is None
    assert cap.frames[1].controls == {"AU1": 1.0} and cap.frames[-1].time == 0.5
    with pytest.raises(ValueError, match="read-only"):
        cap.values[0, 0] = 1.0


# -- plain CSV / JSON ---------------------------------------------------------------------------
def test_plain_csv(tmp_path):
    p = tmp_path / "plain.csv"
    p.write_text("time,jawOpen,browInnerUp,AU12,head_yaw,head_pitch,head_roll\n0.0,0.0,1,0.5,0,0,0\n0.04,0.5,1,0.5,0.1,0,0\n")
    cap = load_capture(p)
    assert cap.source == "csv" and len(cap) == 2 and cap.fps == pytest.approx(25.0)
    assert dict(cap.frames[1].controls) == {"jawOpen": 0.5, "browInnerUp": 1.0, "AU12": 0.5}
    assert cap.frames[1].head == (0.1, 0.0, 0.0)
    p.write_text("jawOpen,mouthSmileRight\n0.1,0.2\n0.3,0.4\n0.5,0.6\n")
    with pytest.raises(TimelineError, match="no 'time' column; add one .* or pass fps="):
        load_capture(p)
    cap = load_capture(p, fps=10)
    np.testing.assert_allclose(cap.times, [0, 0.1, 0.2])
    p.write_text("time,JawOpen,browInnerUp\n0,0.5,0.25\n")  # Live Link Face's capitals accepted
    assert dict(load_capture(p).frames[0].controls) == {"jawOpen": 0.5, "browInnerUp": 0.25}
    p.write_text("time,JawOpen,jawOpen\n0,0.5,0.25\n")
    with pytest.raises(TimelineError, match="appears twice"):
        load_capture(p)


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,jawopen\n0,0.1\n", r"line 1: unknown control 'jawopen' \(closest known: jawOpen"),
        ("time,jawOpen\n0,0.1\n0.1,x\n", "line 3: jawOpen: expected a number"),
        ("time,jawOpen\n0,0.1\n0.1,2\n", r"line 3: jawOpen: expected a value in \[0, 1\]"),
        ("time,jawOpen\n0,0.1\n0.2,0.1\n0.1,0.2\n", r"line 4: time 0.1 s is not after the previous line's time 0.2 s"),
        ("time,jawOpen,head_yaw\n0,0.1,0\n", "head columns must come as all of"),
        ("time,jawOpen,jawOpen\n0,0.1,0.1\n", "duplicate columns"),
    ],
)
def test_plain_csv_bad(tmp_path, text, match):
    p = tmp_path / "plain.csv"
    p.write_text(text)
    with pytest.raises(TimelineError, match=match):
        load_capture(p)


def test_plain_json(tmp_path):
    p = tmp_path / "frames.json"
    p.write_text(json.dumps({"fps": 20, "frames": [{"jawOpen": 0.2}, {"jawOpen": 0.4, "head": [0, 0.1, 0]}]}))
    cap = load_capture(p)
    assert cap.source == "json" and cap.fps == 20 and cap.frames[1].head == (0.0, 0.1, 0.0)
    np.testing.assert_allclose(cap.times, [0.0, 0.05])
    p.write_text(json.dumps([{"time": 1.0, "controls": {"anger": 1}}, {"time": 1.5, "controls": {"anger": 0.5}}]))
    cap = load_capture(p)
    np.testing.assert_allclose(cap.times, [0.0, 0.5])  # shifted to start at 0
    assert cap.frames[1].controls["anger"] == 0.5


@pytest.mark.parametrize(
    "data, match",
    [
        ([{"time": 0, "jawOpn": 0.1}], r"frames\[0\]: unknown control 'jawOpn'"),
        ([{"jawOpen": 0.1}], r"frames\[0\]: no 'time'"),
        ([{"time": 0, "jawOpen": "0.1"}], r"frames 0: jawOpen: expected a number"),
        ([{"time": 0, "jawOpen": 0.1}, {"time": 0, "jawOpen": 0.1}], r"frames 1: time 0 s is not after"),
        ([{"time": 0, "jawOpen": 0.1, "head": [0, 0]}], r"frames 0: head: expected \[yaw, pitch, roll\]"),
        ({"fps": -3, "frames": []}, "fps: expected a positive frame rate"),
        ({"frames": 3}, "expected a list of frames"),
        ([3], "frames 0: expected an object"),
    ],
)
def test_plain_json_bad(tmp_path, data, match):
    p = tmp_path / "frames.json"
    p.write_text(json.dumps(data))
    with pytest.raises(TimelineError, match=match):
        load_capture(p)


# -- MediaPipe ----------------------------------------------------------------------------------
def _mp_frame(ms, scores=None, nested=False):
    scores = scores or {}
    cats = [{"index": i, "categoryName": n, "score": scores.get(n, 0.0), "displayName": ""} for i, n in enumerate(MEDIAPIPE_BLENDSHAPES)]
    if nested:
        return {"timestampMs": ms, "faceBlendshapes": [{"categories": cats, "headIndex": -1}]}
    return {"timestampMs": ms, "categories": cats}


def test_mediapipe(tmp_path):
    assert len(MEDIAPIPE_BLENDSHAPES) == 52
    frames = [
        _mp_frame(1000, {"_neutral": 0.9, "jawOpen": 0.3}),
        _mp_frame(1033, {"jawOpen": 0.6, "browInnerUp": 1.0000002}, nested=True),
        {"timestampMs": 1066, "faceBlendshapes": []},  # no face in this video frame
        _mp_frame(1100, {"mouthSmileLeft": 0.5}),
    ]
    p = tmp_path / "mp.json"
    p.write_text(json.dumps(frames))
    cap = load_capture(p)
    assert cap.source == "mediapipe" and len(cap) == 3
    assert cap.skipped == 1 and cap.skipped_rows == (2,)
    np.testing.assert_allclose(cap.times, [0.0, 0.033, 0.1])
    assert dict(cap.frames[0].controls) == {"jawOpen": pytest.approx(0.3, abs=1e-7)}  # _neutral drives nothing
    assert cap.frames[1].controls["browInnerUp"] == 1.0
    assert cap.fps == pytest.approx(1 / 0.05)


@pytest.mark.parametrize(
    "frame, match",
    [
        ({"timestampMs": 0, "categories": [{"categoryName": "jawOpne", "score": 0.1}]}, r"frames\[0\].categories\[0\]: unknown blendshape 'jawOpne' \(closest known: jawOpen"),
        ({"timestampMs": 0, "categories": [{"categoryName": "jawOpen", "score": "high"}]}, r"frames 0: categories\[0\] \(jawOpen\): expected a numeric score"),
        ({"timestampMs": 0, "categories": [{"categoryName": "jawOpen", "score": 1.2}]}, r"frames 0: jawOpen: expected a value in \[0, 1\]"),
        ({"categories": []}, r"frames\[0\]: no 'timestampMs'; pass fps="),
        ({"timestampMs": 0, "faceBlendshapes": {}}, "faceBlendshapes: expected a list"),
    ],
)  # fmt: skip
def test_mediapipe_bad(tmp_path, frame, match):
    p = tmp_path / "mp.json"
    p.write_text(json.dumps([frame]))
    with pytest.raises(TimelineError, match=match):
        load_capture(p)


def test_mediapipe_backwards_timestamps(tmp_path):
    p = tmp_path / "mp.json"
    p.write_text(json.dumps([_mp_frame(0), _mp_frame(40), _mp_frame(20), _mp_frame(60)]))
    with pytest.raises(TimelineError, match=r"frames 2: timestamp 20 ms is not after"):
        load_capture(p)
    cap = load_capture(p, on_error="skip")
    assert cap.skipped_rows == (2,) and len(cap) == 3


# -- arguments ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"on_error": "ignore"}, "on_error: expected 'raise' or 'skip'"),
        ({"format": "fbx"}, "format: expected one of"),
        ({"angle_unit": "grad"}, "angle_unit"),
        ({"eyes": "both"}, "eyes: expected"),
        ({"fps": 0}, "fps: expected a positive frame rate"),
        ({"eye_max_angle": 0}, "eye_max_angle"),
        ({"tolerance": -1}, "tolerance"),
    ],
)
def test_bad_arguments(llf, kwargs, match):
    with pytest.raises(TimelineError, match=match):
        load_capture(llf, **kwargs)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(TimelineError, match="capture file not found"):
        load_capture(tmp_path / "nope.csv")
    with pytest.raises(TimelineError, match="expected a capture file path"):
        load_capture(None)
    p = tmp_path / "broken.json"
    p.write_text("[{]")
    with pytest.raises(TimelineError, match="broken.json: not valid JSON"):
        load_capture(p)
    p = tmp_path / "empty.csv"
    p.write_text("")
    with pytest.raises(TimelineError, match="empty file"):
        load_capture(p)
    p = tmp_path / "binary.csv"
    p.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(TimelineError, match="expected UTF-8 text, got a byte 0xff"):
        load_capture(p)


def test_docs_examples_load(tmp_path):
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "formats.md"
    if not doc.is_file():
        pytest.skip("docs/formats.md is not in this checkout")
    text = doc.read_text()
    plain_csv = text.split("### Plain CSV of control names\n\n```\n", 1)[1].split("```", 1)[0]
    (tmp_path / "p.csv").write_text(plain_csv)
    assert load_capture(tmp_path / "p.csv").frames[1].head == (0.1, 0.0, 0.0)
    blocks = [b.split("```", 1)[0] for b in text.split("```json\n")[1:]]
    (tmp_path / "plain.json").write_text(blocks[1])
    assert load_capture(tmp_path / "plain.json").fps == 30
    (tmp_path / "mp.json").write_text(blocks[2])
    cap = load_capture(tmp_path / "mp.json")
    assert cap.source == "mediapipe" and cap.frames[1].controls["jawOpen"] == pytest.approx(0.6, abs=1e-7)


def test_docs_landmarks_example():
    from pathlib import Path

    landmarks = pytest.importorskip("shiwa.rig.landmarks", reason="the landmarks module is not in this checkout")
    doc = Path(__file__).resolve().parents[1] / "docs" / "formats.md"
    if not doc.is_file():
        pytest.skip("docs/formats.md is not in this checkout")
    text = doc.read_text().split("## Landmarks", 1)[1]
    block = text.split("```json\n", 1)[1].split("```", 1)[0]
    vertices = np.zeros((200, 3))
    vertices[168] = (0.0, 3.27, 5.24)
    got = landmarks.load_landmarks(json.loads(block), vertices)
    np.testing.assert_allclose(got["chin"], [0.0, -9.40, 4.26])
    np.testing.assert_allclose(got["glabella"], vertices[168])
    np.testing.assert_allclose(got["nose_tip"], vertices[4])  # the vertex wins over the point
    for name in landmarks.REQUIRED_LANDMARKS:
        assert f"`{name}`" in text


def test_a_long_take_loads_within_twice_its_numbers_size(tmp_path):
    """Measured in a fresh process: a 30,000-row Live Link Face take (61 numbers a row) grows
    the peak memory by less than twice its numbers as float64 (14.6 MB), where one Python
    object per frame took about ten times that."""
    import subprocess
    import sys
    import textwrap

    rows = 30_000
    path = tmp_path / "take.csv"
    rng = np.random.default_rng(0)
    vals = rng.random((rows, 61)) * 0.5
    fmt = "%02d:%02d:%02d:%02d.000,61," + ",".join(["%.5f"] * 61) + "\n"
    with open(path, "w") as fh:
        fh.write(",".join(LIVE_LINK_FACE_COLUMNS) + "\n")
        for i in range(rows):
            s, f = divmod(i, 60)
            fh.write(fmt % ((s // 3600, s // 60 % 60, s % 60, f) + tuple(vals[i])))
    script = textwrap.dedent(f"""
        import resource
        from shiwa.anim.capture import load_capture
        import shiwa.runtime.controls
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        cap = load_capture({str(path)!r}, fps=60)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(len(cap), (after - before) * 1024)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    n, grown = int(out[0]), int(out[1])
    numbers = rows * 61 * 8
    assert n == rows
    assert grown < 2 * numbers, f"peak grew {grown / 1e6:.1f} MB for {numbers / 1e6:.1f} MB of numbers"


def test_times_that_look_like_milliseconds_warn_and_time_unit_reads_them(tmp_path):
    p = tmp_path / "ms.csv"
    p.write_text("time,jawOpen\n" + "".join(f"{i * 33.3:.1f},0.5\n" for i in range(200)))
    with pytest.warns(RuntimeWarning, match="look like milliseconds"):
        cap = load_capture(p)
    assert cap.duration == pytest.approx(199 * 33.3)
    cap = load_capture(p, time_unit="ms")
    assert cap.duration == pytest.approx(199 * 0.0333)
    with pytest.raises(TimelineError, match="time_unit"):
        load_capture(p, time_unit="minutes")
