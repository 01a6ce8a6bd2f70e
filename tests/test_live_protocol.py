"""The live protocol: known bytes, round trips, the shared vectors, and fuzzed decoders."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.errors import ShiwaError
from shiwa.live import protocol as P
from shiwa.live.vectors import reference_vectors

VECTORS = Path(__file__).resolve().parents[1] / "web" / "test" / "fixtures" / "live-vectors.json"


def test_known_bytes_of_a_schema_and_a_frame():
    s = P.encode_schema(P.Schema(5, ("AU1", "jawOpen"), head=True))
    assert s == bytes([1, 1, 1, 0, 5, 0, 0, 0, 2, 0, 3]) + b"AU1" + bytes([7]) + b"jawOpen"
    f = P.encode_frame(P.FrameMessage(5, 9, 1000, [0.0, 1.0], head=(math.pi, -math.pi / 2, 0.0)))
    assert f[:8] == bytes([1, 2, 1, 0, 5, 0, 0, 0])
    assert struct.unpack_from("<IQH", f, 8) == (9, 1000, 2)
    assert struct.unpack_from("<2H3h", f, 22) == (0, 65535, 32767, -16384, 0)
    assert len(f) == P.frame_size(2, head=True, gaze=False) == 32


def test_round_trip_within_quantization():
    values = np.linspace(0, 1, 52)
    m = P.FrameMessage(3, 77, 123_456_789, values, head=(0.1, -0.2, 0.3), gaze=(0.05, -0.05, 0.5, -1.0))
    out = P.decode(P.encode_frame(m))
    assert (out.stream, out.seq, out.time_us) == (3, 77, 123_456_789)
    assert np.abs(out.values - values).max() <= 0.5 / 65535 + 1e-12
    assert np.abs(np.array(out.head + out.gaze) - np.array(m.head + m.gaze)).max() <= math.pi / 32767
    s = P.Schema(3, tuple(f"n{i}" for i in range(52)), head=True, gaze=True)
    assert P.decode(P.encode_schema(s)) == s
    assert P.decode(P.encode_end(P.End(3))) == P.End(3)


def test_the_largest_frame_fits_a_datagram():
    assert P.MAX_FRAME_BYTES < 1200
    m = P.FrameMessage(1, 1, 1, np.ones(P.MAX_NAMES), head=(0, 0, 0), gaze=(0, 0, 0, 0))
    assert len(P.encode_frame(m)) == P.MAX_FRAME_BYTES


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: P.encode_frame(P.FrameMessage(1, 1, 0, [1.5])), r"values\[0\]: expected a value in \[0, 1\], got 1.5"),
        (lambda: P.encode_frame(P.FrameMessage(1, 1, 0, [float("nan")])), r"values\[0\]"),
        (lambda: P.encode_frame(P.FrameMessage(1, 1, 0, [])), "1 to 256 values, got 0"),
        (lambda: P.encode_frame(P.FrameMessage(1, 2**32, 0, [0.5])), "seq"),
        (lambda: P.encode_frame(P.FrameMessage(1, 1, -1, [0.5])), "time_us"),
        (lambda: P.encode_frame(P.FrameMessage(1, 1, 0, [0.5], head=(4.0, 0, 0))), r"\[-pi, pi\]"),
        (lambda: P.encode_frame(P.FrameMessage(1, 1, 0, [0.5], gaze=(0, 0))), "4 angles"),
        (lambda: P.encode_schema(P.Schema(1, ())), "1 to 256 control names"),
        (lambda: P.encode_schema(P.Schema(1, ("a", "a"))), "duplicates"),
        (lambda: P.encode_schema(P.Schema(1, ("x" * 65,))), "64 UTF-8 bytes"),
        (lambda: P.encode_schema(P.Schema(1, (" a",))), "printable"),
        (lambda: P.encode_schema(P.Schema(1, tuple(f"{'n' * 60}{i:03d}" for i in range(100)))), "at most 4096 bytes"),
    ],
)
def test_encoders_reject_bad_input(make, match):
    with pytest.raises(P.ProtocolError, match=match):
        make()
    assert issubclass(P.ProtocolError, ShiwaError)


def test_shared_vectors_are_current_and_decode():
    """The committed file (read by the TypeScript tests) is what the Python codec writes."""
    data = json.loads(VECTORS.read_text())
    assert data == json.loads(json.dumps(reference_vectors())), "regenerate: python -m shiwa.live.vectors --out " + str(VECTORS)
    for v in data["ok"]:
        m = P.decode(bytes.fromhex(v["hex"]))
        assert m.stream == v["stream"]
        if v["kind"] == "frame":
            assert (m.seq, m.time_us) == (v["seq"], v["time_us"])
            assert np.array_equal(np.rint(m.values * 65535).astype(int), v["quantized"])
            assert (m.head is None) == (v["head"] is None) and (m.gaze is None) == (v["gaze"] is None)
        elif v["kind"] == "schema":
            assert list(m.names) == v["names"] and (m.head, m.gaze) == (v["head"], v["gaze"])
    assert len(data["bad"]) >= 15
    for b in data["bad"]:
        with pytest.raises(P.ProtocolError) as e:
            P.decode(bytes.fromhex(b["hex"]))
        assert b["fault"].lower() in str(e.value).lower()


def test_decode_rejects_non_bytes():
    with pytest.raises(P.ProtocolError, match="expected bytes, got str"):
        P.decode("hello")


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_fuzz_random_bytes_raise_only_protocol_errors(data):
    try:
        P.decode(data)
    except P.ProtocolError:
        pass


_VALID = [bytes.fromhex(v["hex"]) for v in reference_vectors()["ok"]]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(_VALID), st.lists(st.tuples(st.integers(0, 80), st.integers(0, 255)), max_size=4),
       st.integers(-3, 3))
def test_fuzz_mutated_messages_raise_only_protocol_errors(msg, flips, cut):
    b = bytearray(msg)
    for at, value in flips:
        if at < len(b):
            b[at] = value
    if cut < 0:
        b = b[:cut]
    elif cut > 0:
        b += bytes(cut)
    try:
        m = P.decode(bytes(b))
    except P.ProtocolError:
        return
    if isinstance(m, P.FrameMessage):  # what decodes is in range
        assert ((m.values >= 0) & (m.values <= 1)).all()
        for a in (m.head or ()) + (m.gaze or ()):
            assert abs(a) <= math.pi


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=P.MAX_NAMES), st.integers(0, 2**32 - 1), st.integers(0, 2**63 - 1),
       st.booleans(), st.booleans())
def test_fuzz_round_trips(values, seq, t, head, gaze):
    m = P.FrameMessage(9, seq, t, values, head=(0.5, -0.5, 0.0) if head else None, gaze=(0.1, 0.2, 0.3, 0.4) if gaze else None)
    out = P.decode(P.encode_frame(m))
    assert (out.seq, out.time_us, out.head is None, out.gaze is None) == (seq, t, not head, not gaze)
    assert np.abs(out.values - np.asarray(values)).max() <= 0.5 / 65535 + 1e-12
