"""Writing a stream of frames as a video: MP4 (H.264 through imageio-ffmpeg) or an animated
GIF (Pillow), chosen by the file's suffix, written atomically.

Frames are consumed one at a time from any iterable (a generator that renders each frame is
the intended use), so a long video never needs all its frames in memory. The output goes to a
temporary file beside the target and is renamed into place only once every frame is written:
if a frame fails to render, the error propagates and the target is left as it was.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ExportError, ShiwaError

__all__ = ["VIDEO_SUFFIXES", "write_video"]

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


def _write_mp4(frames: Iterator[np.ndarray], tmp: Path, fps: float) -> int:
    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # pragma: no cover - the 'video' extra is missing
        raise ExportError(f"writing MP4 needs imageio and imageio-ffmpeg (the 'video' extra): {exc}") from exc
    count = 0
    writer = imageio.get_writer(
        tmp,
        format="FFMPEG",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        quality=8,
        macro_block_size=1,  # we pad to even sizes ourselves; no silent rescale to 16s
        ffmpeg_log_level="error",
    )
    try:
        for a in frames:
            writer.append_data(_even(a))
            count += 1
    finally:
        writer.close()
    return count


def _write_gif(frames: Iterator[np.ndarray], tmp: Path, fps: float) -> int:
    from PIL import Image

    palette = None
    count = 0

    def paletted() -> Iterator[Image.Image]:
        nonlocal palette, count
        for a in frames:
            im = Image.fromarray(a)
            # one palette for the whole clip (from the first frame): no colour flicker; no
            # dithering: the noise it adds changes every frame, doubling the file for little gain
            if palette is None:
                palette = im.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
                yield palette
            else:
                yield im.quantize(palette=palette, dither=Image.Dither.NONE)
            count += 1

    stream = paletted()
    first = next(stream)
    # GIF delays are whole centiseconds; 1000/fps ms is rounded by Pillow
    first.save(tmp, format="GIF", save_all=True, append_images=stream, duration=1000.0 / fps, loop=0, optimize=False, disposal=1)
    return count


def write_video(frames: Iterable, path, *, fps: float, n_frames: int | None = None, progress: bool = True) -> Path:
    """Write ``frames`` (an iterable of ``(H, W, 3) uint8`` images, all the same size) to
    ``path`` as MP4 (H.264, yuv420p; odd sizes padded to even) or GIF (looping forever),
    by its suffix; ``fps`` frames per second. ``n_frames`` (or ``len(frames)``) sizes the
    progress bar. Atomic: the target is replaced only when the whole video is written.
    Returns the path.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ExportError(f"expected a video path ending in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not math.isfinite(fps) or fps <= 0:
        raise ShiwaError(f"expected fps as a positive finite number, got {fps!r}")
    if n_frames is None and hasattr(frames, "__len__"):
        n_frames = len(frames)  # type: ignore[arg-type]
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 0):
        raise ShiwaError(f"expected n_frames as a non-negative integer, got {n_frames!r}")
    from tqdm import tqdm

    with tqdm(total=n_frames, desc=f"writing {path.name}", unit="frame", disable=not progress) as bar:
        with atomic_path(path) as tmp:
            stream = _checked(frames, bar)
            if suffix == ".mp4":
                _write_mp4(stream, tmp, float(fps))
            else:
                _write_gif(stream, tmp, float(fps))
    return path
