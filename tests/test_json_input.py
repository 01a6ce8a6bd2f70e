"""JSON inputs (timelines, captures) that are not UTF-8, not JSON or absurdly nested get a
clear error naming the file; transition orders are
bounded so eq. 6 stays a number."""

import json

import pytest
from hypothesis import given, settings, strategies as st

from shiwa.anim.capture import load_capture
from shiwa.anim.timeline import MAX_ORDER, Timeline, load_timeline, timeline_from_dict
from shiwa.errors import ShiwaError, TimelineError
from shiwa.jsontext import parse_json


def keyframes(**extra):
    return {"keyframes": [{"time": 0.0, "controls": {"AU1": 1.0}, **extra}, {"time": 1.0, "controls": {}}]}


@pytest.mark.parametrize("loader", [load_timeline, load_capture])
def test_deep_nesting_is_a_clear_error_not_a_recursion_error(tmp_path, loader):
    p = tmp_path / "deep.json"
    p.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(TimelineError, match="nested deeper than the JSON parser can follow"):
        loader(p)


@pytest.mark.parametrize("loader", [load_timeline, load_capture])
def test_a_file_that_is_not_utf8_names_the_byte(tmp_path, loader):
    p = tmp_path / "latin1.json"
    p.write_bytes(b'{"keyframes": [{"time": 0, "controls": {}, "note": "caf\xe9"}]}')
    with pytest.raises(TimelineError, match="expected UTF-8 text, got a byte 0xe9"):
        loader(p)


def test_moderate_nesting_and_brackets_inside_strings_parse():
    inside = '{"a": "' + "[" * 200 + '\\"' + "{" * 200 + '"}'
    assert parse_json(inside, "x") == json.loads(inside)
    nested = "[" * 64 + "]" * 64
    assert parse_json(nested, "x") == json.loads(nested)
    with pytest.raises(ShiwaError, match=r"x: not valid JSON \(line 1, column 4: Expecting value"):
        parse_json("[1,", "x")


def test_transition_order_is_bounded():
    for bad in (0, MAX_ORDER + 1, 1_000_000):
        with pytest.raises(TimelineError, match=rf"order: expected an integer in \[1, {MAX_ORDER}\]"):
            timeline_from_dict(keyframes(transition={"kind": "blend", "order": bad}))


@settings(max_examples=60, deadline=None)
@given(order=st.integers(1, MAX_ORDER), n_t=st.floats(-1.0, 50.0), t=st.floats(0.0, 1.0))
def test_every_allowed_order_gives_finite_weights(order, n_t, t):
    tl = timeline_from_dict(keyframes(transition={"kind": "blend", "n_t": n_t, "order": order}))
    assert isinstance(tl, Timeline)
    v = tl.at(t).controls.get("AU1", 0.0)
    assert 0.0 <= v <= 1.0


_json = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=8),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                     max_leaves=20)


@settings(max_examples=150, deadline=None)
@given(data=_json)
def test_timeline_reader_raises_only_shiwa_errors(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("fuzz") / "t.json"
    p.write_text(json.dumps(data))
    for loader in (load_timeline, load_capture):
        try:
            loader(p)
        except ShiwaError:
            pass
