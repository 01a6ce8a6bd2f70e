"""Frames and keyframe timelines (shiwa.frame, shiwa.anim.timeline)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.anim import timeline as T
from shiwa.anim.timeline import (
    Keyframe,
    Timeline,
    Transition,
    demo_timeline,
    load_timeline,
    save_timeline,
)
from shiwa.blend import blend
from shiwa.errors import ControlError, TimelineError
from shiwa.frame import Frame

SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "timeline.schema.json"


# -- Frame --------------------------------------------------------------------------------------
def test_frame_validates_and_freezes():
    f = Frame({"AU12": 0.5}, n_s=0.2, n_t={"forehead": 1.0}, head=(0.1, 0, 0), time=2)
    assert dict(f.controls) == {"AU12": 0.5}
    assert f.n_t["forehead"] == 1.0 and f.time == 2.0 and f.head == (0.1, 0.0, 0.0)
    with pytest.raises(TypeError):
        f.controls["AU12"] = 1.0  # read-only
    with pytest.raises(AttributeError):
        f.time = 3.0  # frozen
    assert f.activations() == {"zygomaticus_major_left": 0.5, "zygomaticus_major_right": 0.5}
    assert Frame().controls == {} and Frame().time is None


def test_frame_equality():
    assert Frame({"jaw": 0.5}, n_s={"a": 1}) == Frame({"jaw": 0.5}, n_s={"a": 1.0})
    assert Frame({"jaw": 0.5}) != Frame({"jaw": 0.6})


def test_frame_evaluate_calls_rig():
    seen = {}

    class Rig:
        def evaluate(self, controls, *, n_s=None, n_t=None, head=None):
            seen.update(controls=controls, n_s=n_s, n_t=n_t, head=head)
            return np.zeros((1, 3))

    Frame({"anger": 1.0}, n_s=0.5, head=(0, 0.1, 0)).evaluate(Rig())
    assert seen == {"controls": {"anger": 1.0}, "n_s": 0.5, "n_t": None, "head": (0.0, 0.1, 0.0)}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"controls": {"smile": 1}}, "unknown control 'smile'"),
        ({"controls": {"AU12": 1.5}}, r"control 'AU12': expected a value in \[0, 1\]"),
        ({"controls": [("AU12", 1)]}, "expected a mapping"),
        ({"n_s": -2}, "n_s: expected a finite number >= -1"),
        ({"n_t": float("nan")}, "n_t: expected a finite number >= -1"),
        ({"n_t": {"forehead": "x"}}, r"n_t\['forehead'\]: expected a number"),
        ({"n_s": {1: 0.5}}, "region names as strings"),
        ({"head": (0, 0)}, "head: expected .* got 2 values"),
        ({"head": (0, 0, float("inf"))}, "head: expected a finite roll"),
        ({"head": 5}, r"head: expected \(yaw, pitch, roll\)"),
        ({"time": float("nan")}, "time: expected finite seconds"),
        ({"time": "1"}, "time: expected finite seconds"),
    ],
)
def test_frame_bad_input(kwargs, match):
    with pytest.raises(ControlError, match=match):
        Frame(**kwargs)


# -- Transition ---------------------------------------------------------------------------------
def test_transition_weight_is_eq6_blend():
    tr = Transition("blend", n_t=1.5, order=2)
    for tau in (0.0, 0.1, 0.5, 0.9, 1.0):
        assert tr.weight(tau) == pytest.approx(blend(tau, 1.5, order=2), abs=1e-15)
    # eq. 8 closed form at tau = 0.5: a / (a + 1) with a = 1 + n
    assert tr.weight(0.5) == pytest.approx(2.5 / 3.5)
    assert Transition("blend", n_t=0.0, order=1).weight(0.3) == pytest.approx(0.3)  # eq. 7, n=0: linear
    hold = Transition("hold")
    assert [hold.weight(x) for x in (0.0, 0.5, 0.999, 1.0)] == [0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "ease"}, "transition kind"),
        ({"n_t": -1.5}, "transition n_t: expected a number >= -1"),
        ({"n_t": "fast"}, "transition n_t: expected a number"),
        ({"order": 0}, "transition order"),
        ({"order": 1.5}, "transition order"),
    ],
)
def test_transition_bad(kwargs, match):
    with pytest.raises(TimelineError, match=match):
        Transition(**kwargs)


# -- Timeline -----------------------------------------------------------------------------------
def _two(kind="blend", n_t=0.0, order=2):
    return Timeline(
        [
            Keyframe(1.0, {"AU1": 0.2, "jaw": 1.0}, n_s=0.0, head=(0.2, 0.0, 0.0), transition=Transition(kind, n_t=n_t, order=order) if kind == "blend" else Transition("hold")),
            Keyframe(3.0, {"AU1": 1.0, "AU12": 0.5}, n_s=1.0),
        ]
    )  # fmt: skip


def test_at_blends_controls_with_eq6_weight():
    tl = _two(n_t=2.0, order=2)
    for t in (1.0, 1.3, 2.0, 2.7, 3.0):
        tau = (t - 1.0) / 2.0
        r = blend(tau, 2.0, order=2)
        f = tl.at(t)
        assert f.time == t
        assert f.controls["AU1"] == pytest.approx((1 - r) * 0.2 + r * 1.0)
        assert f.controls.get("jaw", 0.0) == pytest.approx(1 - r)  # missing at b: 0
        assert f.controls.get("AU12", 0.0) == pytest.approx(0.5 * r)
        assert f.n_s == pytest.approx(r)  # both numbers: blended with the same weight
        assert f.head[0] == pytest.approx(0.2 * (1 - r))  # missing head: 0


def test_before_first_and_after_last_hold():
    tl = _two()
    assert dict(tl.at(0.0).controls) == {"AU1": 0.2, "jaw": 1.0}
    assert dict(tl.at(10.0).controls) == {"AU1": 1.0, "AU12": 0.5}
    assert tl.duration == 3.0


def test_hold_is_a_step():
    tl = _two("hold")
    assert dict(tl.at(2.999).controls) == {"AU1": 0.2, "jaw": 1.0}
    assert dict(tl.at(3.0).controls) == {"AU1": 1.0, "AU12": 0.5}


def test_sample_times_and_count():
    tl = _two()
    frames = tl.sample(10)
    assert len(frames) == 31
    np.testing.assert_allclose([f.time for f in frames], np.arange(31) / 10)
    assert len(tl.sample(7)) == 22  # 3 * 7 + 1
    assert tl.times(4) == [i / 4 for i in range(13)]


@settings(max_examples=40, deadline=None)
@given(st.floats(-1.0, 5.0), st.integers(1, 4), st.floats(0.0, 3.5))
def test_values_stay_in_range_and_continuous(n_t, order, t):
    tl = _two(n_t=n_t, order=order)
    f = tl.at(t)
    assert all(0.0 <= v <= 1.0 for v in f.controls.values())
    g = tl.at(min(t + 1e-7, 3.5))
    for k in set(f.controls) | set(g.controls):
        assert abs(f.controls.get(k, 0.0) - g.controls.get(k, 0.0)) < 1e-3 or n_t == -1.0


@pytest.mark.parametrize(
    "keys, match",
    [
        ([], "at least one keyframe"),
        ("abc", "expected a sequence of Keyframes"),
        ([Keyframe(0.0), {"time": 1}], r"keyframes\[1\]: expected a Keyframe"),
        ([Keyframe(1.0), Keyframe(1.0)], r"keyframes\[1\].time: expected times increasing"),
        ([Keyframe(2.0), Keyframe(1.0)], r"keyframes\[1\].time: expected times increasing"),
    ],
)
def test_timeline_bad(keys, match):
    with pytest.raises(TimelineError, match=match):
        Timeline(keys)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"time": -1.0}, "keyframe time: expected seconds >= 0"),
        ({"time": 0.0, "controls": {"AU99": 1}}, "unknown control 'AU99'"),
        ({"time": 0.0, "controls": {"AU1": -0.1}}, r"control 'AU1': expected a value in \[0, 1\]"),
        ({"time": 0.0, "n_s": -3}, "n_s"),
        ({"time": 0.0, "transition": 3}, "transition: expected"),
    ],
)
def test_keyframe_bad(kwargs, match):
    with pytest.raises(TimelineError, match=match):
        Keyframe(**kwargs)


def test_bad_fps():
    with pytest.raises(TimelineError, match="fps: expected a positive frame rate"):
        _two().sample(0)
    with pytest.raises(TimelineError, match="fps"):
        Timeline([Keyframe(0.0)], fps=-1)
    with pytest.raises(TimelineError, match="time: expected a finite number"):
        _two().at(float("nan"))


# -- file format --------------------------------------------------------------------------------
GOOD = {
    "format": "shiwa-timeline",
    "version": 1,
    "fps": 24,
    "keyframes": [
        {"time": 0, "controls": {}, "transition": "hold"},
        {"time": 0.5, "controls": {}, "transition": {"kind": "blend", "n_t": 1.0, "order": 2}},
        {"time": 1.5, "controls": {"surprise": 1}, "n_s": 0.5, "n_t": {"forehead_left": 2.0}, "head": [0, 0.1, 0]},
    ],
}


def test_round_trip(tmp_path):
    tl = load_timeline(GOOD)
    assert tl.fps == 24 and len(tl) == 3 and tl.duration == 1.5
    assert tl.keyframes[1].transition == Transition("blend", n_t=1.0, order=2)
    path = save_timeline(tl, tmp_path / "sub" / "t.json")
    again = load_timeline(path)
    assert again.to_dict() == tl.to_dict()
    assert [f.controls for f in again.sample()] == [f.controls for f in tl.sample()]
    assert load_timeline(str(path)).duration == 1.5
    assert load_timeline(json.dumps(GOOD)).fps == 24
    assert not list((tmp_path / "sub").glob(".*tmp*"))  # atomic write left nothing behind


def test_demo_timeline():
    tl = demo_timeline()
    assert 7.5 <= tl.duration <= 8.5
    assert dict(tl.at(0.0).controls) == {} and dict(tl.at(tl.duration).controls) == {}
    peaks = {name: max(f.controls.get(name, 0.0) for f in tl.sample(30)) for name in ("surprise", "anger", "happiness")}
    assert peaks == {"surprise": 1.0, "anger": 1.0, "happiness": 1.0}
    order = [max(("surprise", "anger", "happiness"), key=lambda n: tl.at(t).controls.get(n, 0.0)) for t in (2.0, 3.8, 5.6)]
    assert order == ["surprise", "anger", "happiness"]
    kinds = {k.transition.kind for k in tl.keyframes[:-1]}
    assert kinds == {"blend", "hold"}
    assert any(k.transition.kind == "blend" and k.transition.n_t != 0 for k in tl.keyframes)
    assert load_timeline(demo_timeline().to_dict()).to_dict() == tl.to_dict()


def _bad(**change):
    d = json.loads(json.dumps(GOOD))
    for path, value in change.items():
        *head, last = path.split("__")
        node = d
        for p in head:
            node = node[int(p)] if p.isdigit() else node[p]
        if value is _DEL:
            del node[int(last) if last.isdigit() else last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return d


_DEL = object()


@pytest.mark.parametrize(
    "data, match",
    [
        (_bad(keyframes__1__time=_DEL), r"keyframes\[1\]: missing 'time'"),
        (_bad(keyframes__2__time=0.2), r"keyframes\[2\].time: expected times increasing, got 0.2 s after 0.5 s"),
        (_bad(keyframes__1__time=0.0), r"keyframes\[1\].time: expected times increasing"),
        (_bad(keyframes__0__time=-1), r"keyframes\[0\].time: expected seconds >= 0"),
        (_bad(keyframes__0__time="0"), r"keyframes\[0\].time: expected a number"),
        (_bad(keyframes__2__controls={"suprise": 1}), r"keyframes\[2\].controls: unknown control 'suprise'; closest known: surprise"),
        (_bad(keyframes__2__controls={"surprise": 2}), r"keyframes\[2\].controls: control 'surprise': expected a value in \[0, 1\]"),
        (_bad(keyframes__2__controls=[1]), r"keyframes\[2\].controls: expected an object"),
        (_bad(keyframes__0__transition="ease"), r"keyframes\[0\].transition: expected one of \('blend', 'hold'\), got 'ease'"),
        (_bad(keyframes__1__transition__kind="step"), r"keyframes\[1\].transition.kind: expected one of"),
        (_bad(keyframes__1__transition__n_t=-2), r"keyframes\[1\].transition.n_t: expected a number >= -1"),
        (_bad(keyframes__1__transition__order=0), r"keyframes\[1\].transition.order: expected an integer in \[1, 16\]"),
        (_bad(keyframes__1__transition__speed=1), r"keyframes\[1\].transition: unknown key 'speed'"),
        (_bad(keyframes__0__transition={"kind": "hold", "n_t": 1}), r"keyframes\[0\].transition: a 'hold' transition takes no n_t"),
        (_bad(keyframes__2__n_s=-1.5), r"keyframes\[2\].n_s: expected a finite number >= -1"),
        (_bad(keyframes__2__n_t={"forehead_left": -7}), r"keyframes\[2\].n_t\['forehead_left'\]: expected a finite number >= -1"),
        (_bad(keyframes__2__head=[0, 1]), r"keyframes\[2\].head: expected .* got 2 values"),
        (_bad(keyframes__2__contrls={}), r"keyframes\[2\]: unknown key 'contrls' \(did you mean 'controls'\?\)"),
        (_bad(keyframes__1="x"), r"keyframes\[1\]: expected an object"),
        (_bad(keyframes=[]), "keyframes: expected at least one keyframe"),
        (_bad(keyframes={}), "keyframes: expected a list"),
        (_bad(keyframes=_DEL), "missing 'keyframes'"),
        (_bad(fps=0), "fps: expected a positive frame rate"),
        (_bad(version=2), "version: expected 1"),
        (_bad(format="other"), "format: expected 'shiwa-timeline'"),
        (_bad(frames=[]), "timeline: unknown key 'frames'"),
        ([1, 2], "expected a timeline object"),
    ],
)  # fmt: skip
def test_bad_files_name_the_fault(tmp_path, data, match):
    with pytest.raises(TimelineError, match=match):
        load_timeline(data)
    if isinstance(data, dict):  # the same from a file, prefixed with the file name
        path = tmp_path / "bad.json"
        path.write_text(json.dumps(data))
        with pytest.raises(TimelineError, match="bad.json: .*" + match.lstrip("^")):
            load_timeline(path)


def test_bad_json_and_missing_file(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"keyframes": [\n {"time": 0,}\n]}')
    with pytest.raises(TimelineError, match=r"broken.json: not valid JSON \(line 2"):
        load_timeline(p)
    with pytest.raises(TimelineError, match="not found"):
        load_timeline(tmp_path / "nope.json")
    with pytest.raises(TimelineError, match="expected a timeline path"):
        load_timeline(3.5)
    with pytest.raises(TimelineError, match="expected a Timeline"):
        save_timeline({"keyframes": []}, tmp_path / "x.json")


def test_schema_matches_loader():
    schema = json.loads(SCHEMA.read_text())
    assert set(schema["properties"]) == set(T._TOP_KEYS)
    key = schema["$defs"]["keyframe"]
    assert set(key["properties"]) == set(T._KEY_KEYS) and key["required"] == ["time"]
    tr = schema["$defs"]["transition"]["oneOf"]
    assert set(tr[0]["enum"]) == set(T.TRANSITION_KINDS)
    assert set(tr[1]["properties"]) == set(T._TRANSITION_KEYS)


def test_schema_accepts_what_loader_accepts():
    jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is not installed (optional check)")
    schema = json.loads(SCHEMA.read_text())
    jsonschema.validate(GOOD, schema)
    jsonschema.validate(demo_timeline().to_dict(), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(_bad(keyframes__1__time=_DEL), schema)


def test_docs_example_loads():
    doc = SCHEMA.parent / "formats.md"
    if not doc.is_file():
        pytest.skip("docs/formats.md is not in this checkout")
    block = doc.read_text().split("```json\n", 1)[1].split("```", 1)[0]
    tl = load_timeline(json.loads(block))
    assert tl.duration == 3.5 and tl.fps == 30
    assert tl.at(1.0).controls["surprise"] == pytest.approx(blend(0.5, 1.5, order=2))
