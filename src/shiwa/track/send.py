"""``shiwa send --video FILE`` / ``--camera [/dev/videoN]``: a face tracked live into a room.

Frames are read in a thread (``LatestFrames``; a file is played at its own rate, as a camera
would give it), and the newest one is tracked (``TrackingSession``, in a worker thread so the
link's event loop keeps running) whenever the last one is done: a CPU slower than the camera
skips frames instead of falling behind. Each tracked face goes out through ``LatestOnly`` (as
the Live Link Face and VMC senders forward): a slow link skips frames instead of queueing
them. The stream carries the 52 ARKit names in ARKit's order and the head pose; each frame's
capture time is the wall clock when its picture arrived.

The first ``calibrate`` seconds with a face set the person's neutral (and with ``turns`` the
seconds after them the tracker's change of it with the head's turn), and nothing is sent
before. A frame without a face is not sent (counted in ``face_lost``): the viewer holds the
face, then eases it to neutral, as for any stalled stream; the solver and the filters restart
when the face is found again.
"""

from __future__ import annotations

import asyncio
import sys
import time

import numpy as np

from ..live.client import LatestOnly, now_us
from .session import TrackingSession, check_seconds

__all__ = ["send_tracked"]


async def send_tracked(frames, sender, tracker, solver, *, calibrate: float = 1.0, turns: float = 0.0,
                       filtered: bool = True, min_confidence: float = 0.0, report_every: float = 5.0,
                       label: str = "") -> dict:
    """Track ``frames`` (a ``LatestFrames``) and send each face through ``sender`` (a started
    ``LiveSender`` with ``ARKIT_BLENDSHAPES`` and head) until the frames end; ``turns``: the
    seconds after the neutral's in which the resting face turns (``ExpressionSolver.calibrate_turns``).
    Returns the counts: frames read, skipped (replaced before tracking), tracked, face_lost,
    forwarded, calibration and turns (samples)."""
    calibrate = check_seconds(calibrate)
    turns = check_seconds(turns, "--calibrate-turns")
    session = TrackingSession(tracker, solver, filtered=filtered, min_confidence=min_confidence)
    counts = {"read": 0, "skipped": 0, "tracked": 0, "face_lost": 0, "forwarded": 0, "calibration": 0, "turns": 0}
    clock: dict[str, float] = {}

    def capture_us(frame) -> int:
        if "t0" not in clock:
            clock["t0"] = now_us() - frame.time * 1e6
        return int(clock["t0"] + frame.time * 1e6)

    async def send(item) -> bool:
        values, head, time_us = item
        return await sender.send(values, head=head, time_us=time_us)

    latest = LatestOnly(send, counts)
    names = session.names

    pending = []

    def calibrate_now() -> bool:
        """Read frames until ``calibrate`` seconds of face (False: the frames ended first);
        the frame that ends the window is tracked next, as the first one sent."""
        samples, turning, start = [], [], None
        while True:
            f = frames.get()
            if f is not None and start is not None and f.time - start >= calibrate + turns:
                pending.append(f)
            if f is None or pending:
                session.calibrate(samples, turning if f is not None else ())
                counts["calibration"], counts["turns"] = len(samples), len(turning)
                return f is not None
            capture_us(f)
            lm = tracker.track(f.image)
            if lm is not None:
                start = f.time if start is None else start
                if f.time - start < calibrate:
                    samples.append(lm)
                else:
                    if not turning:
                        print(f"shiwa send: {label}: now turn your head slowly left, right, up and down for "
                              f"{turns:g} s", file=sys.stderr, flush=True)
                    turning.append(lm)

    def track_next():
        f = pending.pop() if pending else frames.get()
        if f is None:
            return None
        t = session.step(f)
        return f, t

    if calibrate > 0:
        print(f"shiwa send: {label}: calibrating: a resting face for {calibrate:g} s", file=sys.stderr, flush=True)
        going = await asyncio.to_thread(calibrate_now)
        turned = f", turns from {counts['turns']} ({solver.turns.describe()})" if counts["turns"] else ""
        print(f"shiwa send: {label}: neutral from {counts['calibration']} frames{turned}; sending", file=sys.stderr, flush=True)
    else:
        going = True
    last_report = time.monotonic()
    while going:
        if sender.error is not None:  # the relay refused the stream: stop, and say why
            raise sender.error
        got = await asyncio.to_thread(track_next)
        if got is None:
            break
        f, t = got
        if t.controls is None:
            counts["face_lost"] += 1
        else:
            counts["tracked"] += 1
            latest.put((np.fromiter((t.controls[n] for n in names), dtype=np.float64, count=len(names)), t.head,
                        capture_us(f)))
        if report_every and time.monotonic() - last_report >= report_every:
            last_report = time.monotonic()
            _update(counts, frames)
            print(f"shiwa send: {counts}", file=sys.stderr, flush=True)
        await asyncio.sleep(0)  # let the forwarder run between frames
    for _ in range(200):  # the last face still in flight
        if not latest.busy:
            break
        await asyncio.sleep(0.01)
    # a refusal that came while the last faces went out, or after a short video ended
    await sender.settle()
    _update(counts, frames)
    return counts


def _update(counts: dict, frames) -> None:
    counts["read"], counts["skipped"] = frames.read, frames.dropped
