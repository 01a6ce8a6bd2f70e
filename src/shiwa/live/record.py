"""``shiwa serve --record DIR``: each stream written as a capture file.

One plain CSV of control names per stream (docs/formats.md, "Plain CSV of control names"),
``DIR/<room>-<stream id>-<UTC start>.csv``, which ``shiwa animate`` and ``shiwa export
--capture`` read: ``time`` in seconds from the stream's first frame (the sender's capture
clock), one column per schema name that shiwa knows (ARKit names as Live Link Face
capitalises them are accepted; other names are left out and listed in the log), the head as
``head_yaw, head_pitch, head_roll`` and the gaze as the ``eye_look_*`` actuators.

Rows go to a temporary file beside the target, renamed into place when the stream ends (or
the relay stops): a reader never sees a half-written capture.
"""

from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path

from ..runtime.controls import ARKIT_BLENDSHAPES, CONTROL_MAP
from .protocol import FrameMessage, ProtocolError, Schema, decode

__all__ = ["Recorder", "gaze_controls", "capture_name"]

log = logging.getLogger("shiwa.live")
EYE_MAX_ANGLE = math.radians(30.0)
GAZE_COLUMNS = ("eye_look_out_left", "eye_look_in_left", "eye_look_up_left", "eye_look_down_left",
                "eye_look_out_right", "eye_look_in_right", "eye_look_up_right", "eye_look_down_right")


def capture_name(name: str) -> str | None:
    """The control name a schema name stands for, or None (unknown to shiwa)."""
    if name in CONTROL_MAP:
        return name
    lower = name[:1].lower() + name[1:]
    return lower if lower in ARKIT_BLENDSHAPES else None


def gaze_controls(gaze, max_angle: float = EYE_MAX_ANGLE) -> dict[str, float]:
    """(left yaw, left pitch, right yaw, right pitch) radians -> ``eye_look_*`` activations,
    |angle| / max_angle clipped to [0, 1] (positive yaw: toward the subject's left; positive
    pitch: down), as ``shiwa.anim.capture`` reads Live Link Face's eye angles."""
    yl, pl, yr, pr = gaze
    out = dict.fromkeys(GAZE_COLUMNS, 0.0)
    out["eye_look_out_left" if yl > 0 else "eye_look_in_left"] = min(1.0, abs(yl) / max_angle)
    out["eye_look_in_right" if yr > 0 else "eye_look_out_right"] = min(1.0, abs(yr) / max_angle)
    out["eye_look_down_left" if pl > 0 else "eye_look_up_left"] = min(1.0, abs(pl) / max_angle)
    out["eye_look_down_right" if pr > 0 else "eye_look_up_right"] = min(1.0, abs(pr) / max_angle)
    return out


class _Take:
    def __init__(self, folder: Path, room: str, schema: Schema):
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        self.path = folder / f"{room}-{schema.stream:08x}-{stamp}.csv"
        self.tmp = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}.csv")
        self.schema = schema
        names = [capture_name(n) for n in schema.names]
        seen: set[str] = set()
        self.keep = []
        for i, n in enumerate(names):
            if n is not None and n not in seen:
                seen.add(n)
                self.keep.append((i, n))
        dropped = [schema.names[i] for i, n in enumerate(names) if n is None]
        if dropped:
            log.warning("recording %s: leaving out names shiwa does not know: %s", self.path.name, ", ".join(dropped[:10]))
        header = ["time"] + [n for _, n in self.keep]
        if schema.head:
            header += ["head_yaw", "head_pitch", "head_roll"]
        if schema.gaze:
            header += [c for c in GAZE_COLUMNS if c not in seen]
        self.file = open(self.tmp, "w", encoding="utf-8", newline="")
        self.file.write(",".join(header) + "\n")
        self.t0: int | None = None
        self.last_t = -1.0
        self.rows = 0

    def add(self, f: FrameMessage) -> None:
        if self.t0 is None:
            self.t0 = f.time_us
        t = (f.time_us - self.t0) / 1e6
        if t <= self.last_t:
            return  # the capture format needs increasing times
        self.last_t = t
        cells = [f"{t:.6f}"] + [f"{f.values[i]:.5f}" for i, _ in self.keep]
        if self.schema.head:
            cells += [f"{a:.6f}" for a in f.head]
        if self.schema.gaze:
            g = gaze_controls(f.gaze)
            named = {n for _, n in self.keep}
            cells += [f"{g[c]:.5f}" for c in GAZE_COLUMNS if c not in named]
        self.file.write(",".join(cells) + "\n")
        self.rows += 1

    def finish(self) -> Path | None:
        self.file.close()
        if self.rows == 0:
            self.tmp.unlink(missing_ok=True)
            return None
        os.replace(self.tmp, self.path)
        log.info("recorded %s (%d frames)", self.path, self.rows)
        return self.path


class Recorder:
    """Writes every stream the relay carries to ``folder`` (one capture file per stream)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._takes: dict[str, _Take] = {}
        self.finished: list[Path] = []

    def write(self, room: str, data: bytes) -> None:
        try:
            m = decode(data)
        except ProtocolError:
            return
        take = self._takes.get(room)
        if isinstance(m, Schema):
            if take is not None and take.schema == m:
                return  # the same stream, announced again (a reconnect)
            self.end(room)
            self._takes[room] = _Take(self.folder, room, m)
        elif isinstance(m, FrameMessage):
            if take is not None and m.stream == take.schema.stream:
                take.add(m)
        else:
            self.end(room)

    def end(self, room: str, stream: int | None = None) -> None:
        take = self._takes.get(room)
        if take is None or (stream is not None and take.schema.stream != stream):
            return
        del self._takes[room]
        path = take.finish()
        if path is not None:
            self.finished.append(path)

    def close_all(self) -> None:
        for room in list(self._takes):
            self.end(room)
