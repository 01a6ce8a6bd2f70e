"""Frames to track: any video ffmpeg reads, or a camera (``/dev/videoN`` through ffmpeg's
``v4l2`` input), decoded by the ffmpeg that ``imageio-ffmpeg`` ships.

``VideoFile(path).frames()`` yields every frame of a file as a ``VideoFrame``: the RGB image,
its index and its time in seconds on the video's clock. ffmpeg is asked for a constant frame
rate (``-fps_mode cfr`` at the stream's rate), so frame ``i`` is at ``i / fps`` exactly: a
variable-rate recording (phones make them) comes out with frames repeated or dropped to that
rate, as a player shows it. ``Camera(device).frames()`` yields a camera's frames with their
arrival times (seconds from the first frame, monotonic clock).

``LatestFrames`` reads a source in a thread and hands over only the newest frame, so a
consumer slower than the source (a tracker on a CPU) skips frames instead of falling behind;
``VideoFile.frames(realtime=True)`` paces a file at its own rate, as if it came from a camera.
"""

from __future__ import annotations

import math
import os
import stat
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ShiwaError

__all__ = ["VideoError", "VideoFrame", "VideoFile", "Camera", "LatestFrames", "DEFAULT_CAMERA", "cameras"]

DEFAULT_CAMERA = "/dev/video0"


class VideoError(ShiwaError):
    """A video or camera cannot be read: missing, not a video, no such device."""


@dataclass(frozen=True, eq=False)
class VideoFrame:
    """image : (H, W, 3) uint8 RGB; index : the frame's number from 0; time : seconds"""

    image: np.ndarray
    index: int
    time: float


def _ffmpeg_reason(exc: BaseException) -> str:
    """The telling line of an imageio-ffmpeg error (its last non-empty stderr line)."""
    text = str(exc).strip()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("===")]
    return lines[-1] if lines else type(exc).__name__


def _open(source: str, input_params: list[str], output_params: list[str], what: str):
    """(the frame generator, its metadata) of one ffmpeg input; ``VideoError`` if ffmpeg can't."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(source, input_params=input_params, output_params=output_params)
    try:
        meta = next(gen)
        w, h = (int(v) for v in meta["size"])
    except StopIteration:
        raise VideoError(f"expected {what}, got no video stream from {source!r}") from None
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, TypeError) as exc:
        gen.close()
        raise VideoError(f"expected {what}, got {source!r}, which ffmpeg cannot read as one: {_ffmpeg_reason(exc)}") from None
    if w <= 0 or h <= 0:
        gen.close()
        raise VideoError(f"expected {what} with a picture, got {source!r} of size {w}x{h}")
    return gen, meta


def _frames_of(gen, w: int, h: int) -> Iterator[np.ndarray]:
    try:
        for raw in gen:
            yield np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)
    finally:
        gen.close()


class VideoFile:
    """A video file ffmpeg reads (MP4, MOV, MKV, WebM, AVI, ...).

    fps : the stream's frame rate (30 with a warning when the file gives none)
    size : (width, height), pixels
    duration : seconds (0 when the file gives none)
    expected_frames : about how many frames ``frames()`` yields (for progress bars), or None
    """

    def __init__(self, path):
        p = Path(path)
        if not p.exists():
            raise VideoError(f"expected a video file, got {str(p)!r}, which does not exist")
        if not p.is_file():
            raise VideoError(f"expected a video file, got {str(p)!r}, which is not a file")
        self.path = p
        gen, meta = _open(str(p), [], [], "a video file")
        gen.close()
        self.size = tuple(int(v) for v in meta["size"])
        fps = float(meta.get("fps") or 0.0)
        if not (math.isfinite(fps) and fps > 0):
            warnings.warn(f"{p.name}: the video gives no frame rate; reading it at 30 fps", RuntimeWarning, stacklevel=2)
            fps = 30.0
        self.fps = fps
        d = float(meta.get("duration") or 0.0)
        self.duration = d if math.isfinite(d) and d > 0 else 0.0
        self.expected_frames = int(round(self.duration * self.fps)) or None

    @property
    def label(self) -> str:
        return self.path.name

    def frames(self, *, realtime: bool = False) -> Iterator[VideoFrame]:
        """Every frame, in order, at ``i / fps`` s. ``realtime``: each is yielded no earlier
        than its time after the first (the file played as a camera would give it)."""
        gen, _ = _open(str(self.path), [], ["-fps_mode", "cfr", "-r", f"{self.fps:.6f}"], "a video file")
        w, h = self.size
        start = time.monotonic()
        for i, image in enumerate(_frames_of(gen, w, h)):
            t = i / self.fps
            if realtime:
                wait = start + t - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            yield VideoFrame(image, i, t)


def cameras() -> list[str]:
    """The ``/dev/video*`` devices present, sorted."""
    dev = Path("/dev")
    try:
        return sorted(str(p) for p in dev.glob("video*") if p.name[5:].isdigit())
    except OSError:
        return []


class Camera:
    """A camera through ffmpeg's ``v4l2`` input (Linux).

    device : ``/dev/videoN`` (default ``/dev/video0``)
    size : (width, height) to ask the camera for, or None (its default)
    fps : the frame rate to ask for, or None (its default)
    """

    def __init__(self, device: str = DEFAULT_CAMERA, *, size: tuple[int, int] | None = None, fps: float | None = None):
        device = str(device)
        present = cameras()
        listed = ", ".join(present) if present else "none"
        if not os.path.exists(device):
            raise VideoError(f"expected a camera at {device}, got no such device (cameras present: {listed})")
        if not stat.S_ISCHR(os.stat(device).st_mode):
            raise VideoError(f"expected a camera device (/dev/videoN), got {device}, which is not a device "
                             f"(cameras present: {listed}); for a video file use --video")
        self.device = device
        params = ["-f", "v4l2"]
        if fps is not None:
            if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
                raise VideoError(f"expected a camera frame rate > 0, got {fps!r}")
            params += ["-framerate", f"{float(fps):g}"]
        if size is not None:
            params += ["-video_size", f"{int(size[0])}x{int(size[1])}"]
        self._params = params
        # opened once to check it and read its size, then closed: frames() opens it afresh, so
        # no picture waits in a buffer from before the take
        gen, meta = _open(device, params, [], f"a camera ({device} as a v4l2 video device)")
        gen.close()
        self.size = tuple(int(v) for v in meta["size"])
        rate = float(meta.get("fps") or 0.0)
        self.fps = rate if math.isfinite(rate) and rate > 0 else 30.0
        self.expected_frames = None

    @property
    def label(self) -> str:
        return self.device

    def frames(self) -> Iterator[VideoFrame]:
        """The camera's frames as they come, timed by their arrival (seconds from the first)."""
        gen, _ = _open(self.device, self._params, [], f"a camera ({self.device})")
        w, h = self.size
        start = None
        for i, image in enumerate(_frames_of(gen, w, h)):
            now = time.monotonic()
            start = now if start is None else start
            yield VideoFrame(image, i, now - start)

class LatestFrames:
    """Reads ``frames`` (an iterator of ``VideoFrame``) in a thread; ``get()`` gives the newest
    frame not yet taken, waiting for one, or None once the source has ended. Frames that a
    newer one replaced before they were taken are counted in ``dropped``. Use as a context
    manager, or call ``close()``."""

    def __init__(self, frames: Iterator[VideoFrame]):
        self._frames = frames
        self._cond = threading.Condition()
        self._latest: VideoFrame | None = None
        self._ended = False
        self._stop = False
        self.error: BaseException | None = None
        self.read = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="shiwa-frames", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for f in self._frames:
                with self._cond:
                    if self._stop:
                        break
                    if self._latest is not None:
                        self.dropped += 1
                    self._latest = f
                    self.read += 1
                    self._cond.notify_all()
        except BaseException as exc:  # handed to the consumer by get()
            self.error = exc
        finally:
            close = getattr(self._frames, "close", None)
            if close is not None:
                close()
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def get(self, timeout: float | None = None) -> VideoFrame | None:
        """The newest untaken frame; None when the source ended (or ``timeout`` passed)."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest is not None or self._ended, timeout):
                return None
            f, self._latest = self._latest, None
            if f is None and self.error is not None:
                raise self.error
            return f

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._latest = None
            self._cond.notify_all()
        self._thread.join(5.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
