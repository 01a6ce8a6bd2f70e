"""Writing a stream of frames as a video: MP4 (H.264 through imageio-ffmpeg) or an animated
GIF (Pillow), chosen by the file's suffix, written atomically.

Frames are consumed one at a time from any iterable (a generator that renders each frame is
the intended use), so a long video never needs all its frames in memory. The output goes to a
temporary file beside the target and is renamed into place only once every frame is written:
if a frame fails to render, the error propagates and the target is left as it was.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ExportError, ShiwaError

__all__ = ["VIDEO_SUFFIXES", "write_video", "write_videos"]

VIDEO_SUFFIXES = (".mp4", ".gif")


def _check_frame(frame, index: int, shape: tuple[int, ...] | None) -> np.ndarray:
    a = np.asarray(frame)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ShiwaError(f"expected frame {index} as an (H, W, 3) uint8 image, got shape {a.shape} dtype {a.dtype}")
    if shape is not None and a.shape != shape:
        raise ShiwaError(f"expected every frame of shape {shape} (as frame 0), got {a.shape} at frame {index}")
    return a


def _checked(frames: Iterable, bar) -> Iterator[np.ndarray]:
    shape = None
    for i, frame in enumerate(frames):
        a = _check_frame(frame, i, shape)
        shape = a.shape
        yield a
        bar.update(1)
    if shape is None:
        raise ShiwaError("expected at least one frame, got none")


def _even(a: np.ndarray) -> np.ndarray:
    """Pad to even width and height (H.264 with 4:2:0 chroma needs both even) by repeating
    the last row/column, so nothing is cropped or rescaled."""
    h, w = a.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return a
    return np.pad(a, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def _die_with_parent() -> None:
    """In the encoder's child process, before it runs: ask Linux to kill it when shiwa dies
    (``PR_SET_PDEATHSIG``), so a killed render never leaves an ffmpeg behind. Elsewhere the
    closed pipe ends it."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class _Mp4Writer:
    """H.264 in an MP4: raw RGB frames piped into the ffmpeg that imageio-ffmpeg ships, one
    frame at a time. The encoder is a child that dies with shiwa (``_die_with_parent``)."""

    def __init__(self, tmp: Path, fps: float) -> None:
        try:
            import imageio_ffmpeg
        except ImportError as exc:  # pragma: no cover - the 'video' extra is missing
            raise ExportError(f"writing MP4 needs imageio-ffmpeg (the 'video' extra): {exc}") from exc
        self.exe = imageio_ffmpeg.get_ffmpeg_exe()
        self.tmp, self.fps = tmp, fps
        self.proc = None
        self.shape = None

    def _start(self, h: int, w: int) -> None:

        cmd = [self.exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", f"{self.fps:.9g}", "-i", "pipe:0", "-an", "-c:v", "libx264",
               "-pix_fmt", "yuv420p", "-crf", "18", "-preset", "medium", "-movflags", "+faststart", str(self.tmp)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)

    def append(self, a: np.ndarray) -> None:
        a = _even(a)
        if self.proc is None:
            self.shape = a.shape
            self._start(a.shape[0], a.shape[1])
        try:
            self.proc.stdin.write(np.ascontiguousarray(a).tobytes())
        except BrokenPipeError:
            raise ExportError(f"the video encoder stopped: {self._stderr()}") from None

    def _stderr(self) -> str:
        """Closes the pipe, waits for the encoder, and returns what it said."""
        try:
            _, err = self.proc.communicate(timeout=600)
        except (OSError, ValueError, subprocess.TimeoutExpired) as exc:
            self.proc.kill()
            return f"({type(exc).__name__})"
        return (err or b"").decode("utf-8", "replace").strip() or f"exit status {self.proc.returncode}"

    def close(self) -> None:
        if self.proc is None:
            return
        err = self._stderr()
        if self.proc.returncode != 0:
            raise ExportError(f"the video encoder failed: {err}")

    def abort(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


class _GifWriter:
    """An animated GIF through Pillow. Frames are kept as paletted images (one byte per
    pixel) until ``close`` writes the file; Pillow needs them all to write one anyway."""

    def __init__(self, tmp: Path, fps: float) -> None:
        self.tmp, self.fps = tmp, fps
        self.images: list = []
        self.written = False

    def append(self, a: np.ndarray) -> None:
        from PIL import Image

        im = Image.fromarray(a)
        # one palette for the whole clip (from the first frame): no colour flicker; no
        # dithering: the noise it adds changes every frame, doubling the file for little gain
        if not self.images:
            self.images.append(im.quantize(colors=255, method=Image.Quantize.MEDIANCUT))
        else:
            self.images.append(im.quantize(palette=self.images[0], dither=Image.Dither.NONE))

    def close(self) -> None:
        if self.images and not self.written:
            first, rest = self.images[0], self.images[1:]
            # GIF delays are whole centiseconds; Pillow rounds 1000/fps ms
            first.save(self.tmp, format="GIF", save_all=True, append_images=rest, duration=1000.0 / self.fps, loop=0, optimize=False, disposal=1)
            self.written = True
        self.images = []

    def abort(self) -> None:
        self.images = []


def _check_target(path) -> Path:
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ExportError(f"expected a video path ending in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}")
    return path


def _check_fps(fps, what: str = "fps") -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not math.isfinite(fps) or fps <= 0:
        raise ShiwaError(f"expected {what} as a positive finite number, got {fps!r}")
    return float(fps)


def _check_count(frames, n_frames):
    if n_frames is None and hasattr(frames, "__len__"):
        n_frames = len(frames)
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 0):
        raise ShiwaError(f"expected n_frames as a non-negative integer, got {n_frames!r}")
    return n_frames


def write_video(frames: Iterable, path, *, fps: float, n_frames: int | None = None, progress: bool = True) -> Path:
    """Write ``frames`` (an iterable of ``(H, W, 3) uint8`` images, all the same size) to
    ``path`` as MP4 (H.264, yuv420p; odd sizes padded to even) or GIF (looping forever),
    by its suffix; ``fps`` frames per second. ``n_frames`` (or ``len(frames)``) sizes the
    progress bar. Atomic: the target is replaced only when the whole video is written.
    Returns the path.
    """
    path = _check_target(path)
    return write_videos(frames, {path: 1}, fps=fps, n_frames=n_frames, progress=progress)[0]


def write_videos(frames: Iterable, targets, *, fps: float, n_frames: int | None = None, progress: bool = True) -> list[Path]:
    """Write one stream of frames to several videos at once, each rendering used once.

    targets : mapping path -> stride: the video at ``path`` gets every ``stride``-th frame
    (frames 0, stride, 2 stride, ...) at ``fps / stride`` frames per second; e.g.
    ``{"face.mp4": 1, "face.gif": 2}`` for a 30 fps MP4 and a 15 fps GIF of the same take.
    Every target is written atomically, and none is replaced unless all are complete.
    Returns the paths in the order given.
    """
    import contextlib

    items = []
    for path, stride in dict(targets).items():
        path = _check_target(path)
        if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
            raise ShiwaError(f"expected the stride of {str(path)!r} as an integer >= 1, got {stride!r}")
        items.append((path, int(stride)))
    if not items:
        raise ShiwaError("expected at least one video path, got none")
    if len({p.resolve() for p, _ in items}) != len(items):
        raise ShiwaError(f"expected distinct video paths, got {[str(p) for p, _ in items]}")
    fps = _check_fps(fps)
    n_frames = _check_count(frames, n_frames)
    from tqdm import tqdm

    names = ", ".join(p.name for p, _ in items)
    with tqdm(total=n_frames, desc=f"writing {names}", unit="frame", disable=not progress) as bar:
        with contextlib.ExitStack() as stack:
            writers = []
            for path, stride in items:
                tmp = stack.enter_context(atomic_path(path))
                kind = _Mp4Writer if path.suffix.lower() == ".mp4" else _GifWriter
                writers.append((kind(tmp, fps / stride), stride))
            try:
                for i, a in enumerate(_checked(frames, bar)):
                    for writer, stride in writers:
                        if i % stride == 0:
                            writer.append(a)
            except BaseException:
                for writer, _ in writers:
                    writer.abort()
                raise
            for writer, _ in writers:
                writer.close()
    return [p for p, _ in items]
