"""Test vectors for the live protocol, shared by the Python and TypeScript codecs.

``python -m shiwa.live.vectors --out web/test/fixtures/live-vectors.json`` writes them:
messages (as hex) with what they decode to, and malformed messages with the fault each
decoder must name. ``tests/test_live_protocol.py`` checks the committed file is what this
module writes; ``web/test/unit/Protocol.test.ts`` checks the TypeScript codec against it.
"""

from __future__ import annotations

import argparse
import json
import math

from ..atomic import write_atomic
from .protocol import End, FrameMessage, Schema, encode_end, encode_frame, encode_schema

__all__ = ["reference_vectors", "write_vectors"]

VERSION = 1


def _frame(stream, seq, t, values, head=None, gaze=None):
    f = FrameMessage(stream, seq, t, values, head=head, gaze=gaze)
    return {"kind": "frame", "hex": encode_frame(f).hex(), "stream": stream, "seq": seq, "time_us": t,
            "quantized": [round(v * 65535) for v in values], "head": head, "gaze": gaze}


def reference_vectors() -> dict:
    ok = []
    for s in (Schema(1, ("AU1", "AU2")), Schema(0xDEADBEEF, ("browInnerUp", "jawOpen", "eyeBlinkLeft"), head=True, gaze=True),
              Schema(7, ("zygomaticus_major_left", "ünïcode"), head=True)):
        ok.append({"kind": "schema", "hex": encode_schema(s).hex(), "stream": s.stream, "names": list(s.names),
                   "head": s.head, "gaze": s.gaze})
    ok.append(_frame(1, 1, 0, [0.0, 1.0]))
    ok.append(_frame(1, 2, 16_667, [0.5, 0.25]))
    ok.append(_frame(0xDEADBEEF, 4_000_000_000, 1_765_000_000_123_456, [0.1, 0.9, 1 / 3],
                     head=[0.25, -0.5, math.pi], gaze=[-math.pi, 0.1, 0.0, -0.2]))
    ok.append(_frame(7, 3, 2**53 - 1, [1.0, 0.0], head=[0.0, 0.0, 0.0]))  # the largest time exact in JavaScript
    ok.append({"kind": "end", "hex": encode_end(End(42)).hex(), "stream": 42})
    schema = bytes.fromhex(ok[0]["hex"])
    frame = bytes.fromhex(ok[3]["hex"])
    headed = bytes.fromhex(ok[6]["hex"])
    bad = [
        ("", "truncated"),
        ("01", "truncated"),
        ("02" + schema.hex()[2:], "version"),
        (schema.hex()[:2] + "09" + schema.hex()[4:], "kind"),
        (schema.hex()[:4] + "0400" + schema.hex()[8:], "flags"),
        (schema.hex()[:-2], "truncated"),
        (schema.hex() + "00", "trailing"),
        (schema.hex()[:16] + "0000", "count"),
        (schema.hex()[:16] + "0101" + "00", "count"),
        (schema.hex()[:16] + "0100" + "00", "length"),
        (schema.hex()[:16] + "0100" + "41" + "41" * 65, "length"),
        (schema.hex()[:16] + "0100" + "02" + "c328", "UTF-8"),
        (schema.hex()[:16] + "0200" + "0141" + "0141", "duplicate"),
        (schema.hex()[:16] + "0100" + "0120", "printable"),
        (frame.hex()[:-2], "truncated"),
        (frame.hex() + "0000", "trailing"),
        (frame.hex()[:40] + "0000" + frame.hex()[44:], "count"),
        (frame.hex()[:24] + "ffffffffffffffff" + frame.hex()[40:], "time"),
        (headed.hex()[:-12] + "0080" + headed.hex()[-8:], "range"),
        (encode_end(End(1)).hex() + "00", "end"),
        ((bytes(4097)).hex(), "oversized"),
    ]
    return {"version": VERSION, "ok": ok, "bad": [{"hex": h, "fault": f} for h, f in bad]}


def write_vectors(path) -> None:
    write_atomic(path, (json.dumps(reference_vectors(), indent=1) + "\n").encode())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    write_vectors(ap.parse_args().out)
