"""A tracked take written as a capture file: the plain JSON capture of docs/formats.md, which
``shiwa animate``, ``shiwa export --capture`` and ``shiwa send`` read (``load_capture``).

    {"fps": 30.0, "source": "shiwa track", "video": "take.mp4",
     "frames": [{"time": 0.0, "head": [yaw, pitch, roll], "controls": {"jawOpen": 0.41, ...}},
                ...],
     "gaps": [[1.2, 1.5]], "frames_total": 90, "frames_tracked": 80}

``time`` is the frame's time on the video's clock (s), ``head`` the head pose in radians as
``Frame.head``, ``controls`` the ARKit-52 blendshape values in [0, 1].

A frame with no face is a gap: it is left out of ``frames``, so a reader sees no data there
(``Capture.at`` interpolates across it, ``shiwa animate`` holds the nearest tracked frame,
``shiwa send`` sends nothing for that time, and a viewer shows a stalled stream), rather than
a neutral face or a held pose the file would claim was seen. ``gaps`` lists each run of lost
frames as [time of its first frame, time of its last frame] (s, the video's clock), and
``frames_total`` / ``frames_tracked`` count the video's frames and those with a face. Readers
start a capture's clock at its first frame, so when a take starts with a gap its capture's
time 0 is the first tracked frame, at video time ``frames[0].time``.

The file is written as it goes to a temporary file beside the target, renamed into place by
``close()`` (``shiwa.atomic``): an interrupted take leaves no half-written capture.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..atomic import atomic_path
from ..errors import ShiwaError

__all__ = ["TakeWriter"]


def _num(x: float, digits: int) -> str:
    r = round(float(x), digits)
    return "0" if r == 0 else repr(r)


class TakeWriter:
    """Writes a take frame by frame: ``add(time, controls, head)`` for each video frame (``None``
    controls: no face), then ``close()``; or use as a context manager (an exception inside
    leaves the target as it was).

    names : the control names every tracked frame gives, in the file's order
    fps : the video's frame rate
    video : the source's name, recorded in the file
    """

    def __init__(self, path, *, names: Sequence[str], fps: float, video: str = ""):
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ShiwaError(f"expected the take's fps as a positive number, got {fps!r}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".json":
            raise ShiwaError(f"expected a capture path ending in .json, got {str(self.path)!r}")
        self.names = tuple(names)
        self.fps = float(fps)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        self._file = self._stack.enter_context(open(tmp, "w", encoding="utf-8"))
        head = {"fps": self.fps, "source": "shiwa track", "video": str(video)}
        self._file.write(json.dumps(head)[:-1] + ', "frames": [')
        self.total = 0
        self.tracked = 0
        self.gaps: list[list[float]] = []
        self._last_time = -math.inf
        self._in_gap = False
        self._closed = False

    def add(self, time: float, controls: Mapping[str, float] | None, head=None) -> None:
        """One video frame at ``time`` s: its controls (name -> [0, 1]) and head pose
        (yaw, pitch, roll radians, or None), or ``controls=None`` where no face was found."""
        if self._closed:
            raise ShiwaError("expected an open take, got one already closed")
        t = float(time)
        if not (math.isfinite(t) and t > self._last_time):
            raise ShiwaError(f"expected frame times increasing, got {t!r} s after {self._last_time!r} s")
        self._last_time = t
        self.total += 1
        if controls is None:
            if self._in_gap:
                self.gaps[-1][1] = t
            else:
                self.gaps.append([t, t])
                self._in_gap = True
            return
        self._in_gap = False
        missing = [n for n in self.names if n not in controls]
        if missing:
            raise ShiwaError(f"expected a value for every control of the take, got none for {missing[:5]}")
        cells = []
        for n in self.names:
            v = float(controls[n])
            if not (0.0 <= v <= 1.0):
                raise ShiwaError(f"{n}: expected a value in [0, 1], got {v!r}")
            cells.append(f'"{n}": {_num(v, 5)}')
        item = '{"time": ' + _num(t, 6)
        if head is not None:
            h = [float(a) for a in head]
            if len(h) != 3 or not all(math.isfinite(a) and abs(a) <= math.pi for a in h):
                raise ShiwaError(f"head: expected (yaw, pitch, roll) radians in [-pi, pi], got {head!r}")
            item += ', "head": [' + ", ".join(_num(a, 6) for a in h) + "]"
        item += ', "controls": {' + ", ".join(cells) + "}}"
        self._file.write(("\n  " if self.tracked == 0 else ",\n  ") + item)
        self.tracked += 1

    def close(self) -> Path:
        """Finish the file and rename it into place; a take with no face at all is an error
        (a capture needs at least one frame) and writes nothing."""
        if self._closed:
            return self.path
        self._closed = True
        if self.tracked == 0:
            self._stack.__exit__(ShiwaError, None, None)
            raise ShiwaError(f"expected a face in at least one frame, got none in {self.total} frames: nothing written")
        tail = {"gaps": [[float(_num(a, 6)), float(_num(b, 6))] for a, b in self.gaps],
                "frames_total": self.total, "frames_tracked": self.tracked}
        self._file.write("\n], " + json.dumps(tail)[1:] + "\n")
        self._stack.close()
        return self.path

    def abort(self) -> None:
        """Give up: the target is left as it was."""
        if not self._closed:
            self._closed = True
            self._stack.__exit__(ShiwaError, None, None)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
