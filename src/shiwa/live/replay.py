"""``shiwa send FILE``: a capture or a timeline replayed into a room at its recorded times.

A capture (Live Link Face CSV, plain CSV / JSON, MediaPipe JSON: ``shiwa.anim.capture``) is
sent frame by frame at its own times; a shiwa timeline (``.json`` with keyframes) is sampled at
``fps`` (default 60). The stream's names are every control name the file uses, in the order
they first appear; head rotation travels when the file has it. Each frame's capture time is
the wall clock when it is sent (microseconds), so a viewer's latency is the link's own.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TimelineError

__all__ = ["Replay", "load_replay", "replay"]


@dataclass(frozen=True, eq=False)
class Replay:
    """A performance ready to send.

    names : K control names
    times : (N,) float64 seconds from 0, increasing
    values : (N, K) float64 in [0, 1]
    head : (N, 3) float64 radians (yaw, pitch, roll), or None
    """

    label: str
    names: tuple[str, ...]
    times: np.ndarray
    values: np.ndarray
    head: np.ndarray | None

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0


def _from_frames(label: str, times, frames) -> Replay:
    names: dict[str, None] = {}
    for f in frames:
        for n in f.controls:
            names.setdefault(n, None)
    if not names:
        names["neutral"] = None  # a performance that never moves still starts a stream
    order = list(names)
    col = {n: i for i, n in enumerate(order)}
    values = np.zeros((len(frames), len(order)))
    for i, f in enumerate(frames):
        for n, v in f.controls.items():
            values[i, col[n]] = v
    has_head = any(f.head is not None for f in frames)
    head = np.array([f.head or (0.0, 0.0, 0.0) for f in frames], dtype=np.float64) if has_head else None
    if head is not None:
        head = np.clip(head, -math.pi, math.pi)
    return Replay(label, tuple(order), np.asarray(times, dtype=np.float64), values, head)


def load_replay(path, *, fps: float = 60.0) -> Replay:
    """The frames of a capture or timeline file (see the module's docstring)."""
    p = Path(path)
    if not p.is_file():
        raise TimelineError(f"expected a capture (.csv, .json) or timeline (.json) file, got {str(p)!r}, which does not exist")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise TimelineError(f"--fps: expected a positive frame rate, got {fps!r}")
    from ..anim.capture import load_capture

    if p.suffix.lower() == ".json":
        from ..anim.timeline import load_timeline

        try:
            timeline = load_timeline(p)
        except TimelineError as as_timeline:
            try:
                capture = load_capture(p)
            except TimelineError as as_capture:
                raise TimelineError(f"{p}: not a timeline ({as_timeline}) nor a capture ({as_capture})") from None
        else:
            times = timeline.times(fps)
            return _from_frames(p.name, times, [timeline.at(t) for t in times])
    else:
        capture = load_capture(p)
    return _from_frames(p.name, capture.times, list(capture.frames))


async def replay(perf: Replay, sender, *, loop: bool = False, speed: float = 1.0, stop: asyncio.Event | None = None) -> int:
    """Send ``perf`` through ``sender`` (a started ``LiveSender``) at its times (``speed`` x);
    with ``loop``, again and again until ``stop`` is set. Returns the frames handed over."""
    if not (math.isfinite(speed) and speed > 0):
        raise TimelineError(f"--speed: expected a positive factor, got {speed!r}")
    n = 0
    period = perf.duration + (float(np.median(np.diff(perf.times))) if len(perf.times) > 1 else 1 / 60)
    start = time.monotonic()
    lap = 0
    while True:
        for i, t in enumerate(perf.times):
            if stop is not None and stop.is_set():
                return n
            due = start + (lap * period + float(t)) / speed
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            head = tuple(perf.head[i]) if perf.head is not None else None
            await sender.send(perf.values[i], head=head)
            n += 1
        if not loop:
            return n
        lap += 1
