"""``shiwa render`` (one expression to a PNG) and ``shiwa animate`` (a timeline or captured
performance to MP4/GIF), and the frame-rendering generator both use.

    shiwa render --expression surprise --out surprise.png
    shiwa render --controls AU1=1,AU4=0.5 --view three-quarter --size 512 --out brow.png
    shiwa animate performance.json --out face.mp4 --fps 30 --size 640x640
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from ..atomic import check_writable
from ..errors import ShiwaError, TimelineError
from ..rig.albedo import (  # noqa: F401  (re-exported: rig_albedo lived here)
    IRIS_ALBEDO, IRIS_RADIUS, LIP_ALBEDO, MOUTH_ALBEDO, PUPIL_ALBEDO, PUPIL_RADIUS, SCLERA_ALBEDO, opaque_faces,
    rig_albedo,
)
from .camera import Camera, frame_face
from .offscreen import check_size

__all__ = ["cli_render", "cli_animate", "parse_controls", "parse_size", "load_rig", "load_performance", "render_frames", "rig_camera", "rig_albedo", "rig_colors"]

EMOTIONS = ("happiness", "sadness", "surprise", "anger", "fear", "disgust")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
MAX_FRAMES = 100_000
"""The most frames ``shiwa animate`` renders unless ``--max-frames`` says more (55 minutes of
video at 30 fps): past it a typo (a time in milliseconds, ``--fps 1e9``) is far likelier than
intent."""


def parse_size(text: str) -> tuple[int, int]:
    """``"768x768"`` -> (768, 768); ``"512"`` -> (512, 512)."""
    s = str(text).strip().lower()
    parts = s.split("x") if "x" in s else [s, s]
    try:
        if len(parts) != 2:
            raise ValueError
        w, h = (int(p) for p in parts)
    except ValueError:
        raise ShiwaError(f"--size: expected WIDTHxHEIGHT or one number (e.g. 768x768, 512), got {text!r}") from None
    return check_size((w, h))


def parse_controls(text: str) -> dict[str, float]:
    """``"AU1=1,AU4=0.5"`` -> {"AU1": 1.0, "AU4": 0.5}; names and values are checked by the
    controls table (unknown names get the closest known ones in the error)."""
    from ..runtime.controls import check_controls

    out: dict[str, float] = {}
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ShiwaError(f"--controls: expected NAME=VALUE, got {item!r}")
        if not _NUMBER.match(value):  # float() would also take "0_5" (as 5.0) and "inf"
            raise ShiwaError(f"--controls: expected a number after '=' in {item!r} (such as 0.5), got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise ShiwaError(f"--controls: expected a finite number in {item!r}, got {value!r}")
        if name in out:
            raise ShiwaError(f"--controls: {name!r} is given twice")
        out[name] = x
    if not out:
        raise ShiwaError(f"--controls: expected NAME=VALUE,... with at least one item, got {text!r}")
    return check_controls(out)


def load_rig(mesh=None, landmarks=None, quality=None, *, progress: bool = False):
    """The built-in head's rig, or one built from ``mesh`` (with ``landmarks``, else landmarks
    found by face tracking, ``build_rig``), at ``quality`` (default "high"); ``progress``: a
    progress bar while a mesh is rigged."""
    if mesh is None and landmarks is not None:
        raise ShiwaError("--landmarks needs --mesh as well (the landmarks of which mesh?)")
    if mesh is None:
        from ..rig.build import default_rig

        return default_rig(quality or "high")
    from ..rig.build import build_rig

    return build_rig(mesh, landmarks, quality=quality or "high", progress=progress)


def rig_camera(rig, *, view: str = "front", size=(768, 768)) -> Camera:
    """The camera for pictures of ``rig``: its rest head framed from ``view`` (``frame_face``)."""
    return frame_face(rig.rest_vertices, getattr(rig, "landmarks", {}) or {}, view=view, size=size)


def rig_colors(rig, *, paint: bool = False) -> np.ndarray | None:
    """The per-vertex albedo a picture of ``rig`` uses: ``rig_albedo`` (eyes and lips; with
    ``paint`` brows, lips and lash lines where the head has none, ``rig.paint``), unless the
    rig's surface has materials of its own (a library defines them: the user's look is drawn
    untinted), as the glTF export does."""
    surface = getattr(rig, "surface", None)
    if surface is not None and any(m.defined for m in surface.materials):
        return None
    return rig_albedo(rig, paint=paint)


def drawn_surface(rig):
    """The look a picture of ``rig`` draws: its surface (``rig.surface``, or None) with the eyes'
    corneas clear, pupils dark and lash cards a veil where the file's materials leave them to textures
    (``rig.eye_look``). Pictures only: the exports keep the file's own materials."""
    surface = getattr(rig, "surface", None)
    if surface is None:
        return None
    from ..rig.eye_look import with_cornea, with_lash_veil

    return with_lash_veil(with_cornea(surface, rig.rest_vertices))


def render_frames(rig, frames: Iterable, *, view: str = "front", size=(768, 768), camera: Camera | None = None,
                  paint: bool = False, **options) -> Iterator[np.ndarray]:
    """Render each ``Frame`` of ``frames`` on ``rig``, one image at a time (a generator: hand it
    to ``write_video`` and no more than one frame is held). The camera is fixed for the whole
    sequence, framed on the rig's rest head (``rig_camera``), so the picture does not breathe with the face.
    ``options`` go to ``offscreen.render`` (background, light, material, backend). Unless
    ``colors`` or ``texture`` are given, a rig with UVs in shiwa's part colours is drawn with
    its baked albedo (``rig.albedo_texture.rig_albedo_map``, the glTF export's base colour),
    else with ``rig_colors(rig, paint=paint)``: eyes and lips coloured, and with ``paint``
    brows, lips and lash lines painted where the head has none, as a face tracker needs
    (per vertex, so painted pictures keep the look the expression solver's basis was made on)."""
    from .offscreen import render

    cam = camera if camera is not None else rig_camera(rig, view=view, size=size)
    options.setdefault("surface", getattr(rig, "surface", None))
    if "colors" not in options and "texture" not in options:
        from ..rig.albedo_texture import rig_albedo_map

        # the parts' colours baked per texel (a smooth lip border); painted pictures (for a
        # face tracker, and the solver's basis made from them) keep the per-vertex paint
        own = options["surface"] is not None and options["surface"] is getattr(rig, "surface", None)
        texture = rig_albedo_map(rig) if own and not paint else None
        if texture is not None:
            options["texture"] = texture
        else:
            options["colors"] = rig_colors(rig, paint=paint)
    if options["surface"] is not None and options["surface"] is getattr(rig, "surface", None):
        options["surface"] = drawn_surface(rig)  # the same faces and UVs: the albedo map still fits
    options.setdefault("cull_back", True)  # a rig's mesh faces outward: its builder checks
    # with a surface the renderer draws the shells itself (blended, after the opaque faces);
    # without one they are left out, so they never cover the eyes as opaque skin
    faces = rig.faces if options["surface"] is not None else opaque_faces(rig)
    for frame in frames:
        vertices, normals = rig.evaluate_with_normals(dict(frame.controls), n_s=frame.n_s, n_t=frame.n_t, head=frame.head)
        yield render(vertices, faces, normals, size=size, camera=cam, **options)


class _Picked(Sequence):
    """Frames ``capture.frame(pick[i])`` at ``fps``, made when read (a long take is never held
    as frames)."""

    def __init__(self, capture, pick: np.ndarray, fps: float):
        self._capture, self._pick, self.fps = capture, pick, float(fps)

    def __len__(self) -> int:
        return len(self._pick)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return self._capture.frame(int(self._pick[i]))


def _capture_frames(capture, fps: float) -> Sequence:
    """The capture's frames at ``fps``: for each output instant, the recorded frame nearest in
    time (made one at a time as the render reads them)."""
    times = np.asarray(capture.times, dtype=np.float64)
    if not len(times):
        raise TimelineError("the capture has no frames")
    rate = float(getattr(capture, "fps", 0.0) or 0.0)
    # frame for frame only where the frames are evenly 1 / fps apart: a capture with frames left
    # out (a tracked take's gaps, skipped rows) is sampled by time, so what follows stays in time
    even = len(times) < 2 or bool(np.allclose(np.diff(times), 1.0 / fps, rtol=0.0, atol=0.25 / fps))
    if rate > 0 and abs(rate - fps) < 1e-9 and even:
        return _Picked(capture, np.arange(len(times)), fps)
    t0, t1 = float(times[0]), float(times[-1])
    out_times = t0 + np.arange(int(math.floor((t1 - t0) * fps + 1e-9)) + 1) / fps
    if len(times) > 1:
        right = np.clip(np.searchsorted(times, out_times), 1, len(times) - 1)
        left = right - 1
        pick = np.where(np.abs(times[left] - out_times) <= np.abs(times[right] - out_times), left, right)
    else:
        pick = np.zeros(len(out_times), dtype=np.int64)
    return _Picked(capture, pick, fps)


def _frame_count(duration: float, fps: float) -> int:
    return int(math.floor(duration * fps + 1e-9)) + 1


def _warn_if_keyframes(p: Path, capture) -> None:
    """A bare JSON list of frames is a capture (each output frame takes the nearest recorded
    one): when its frames are a quarter second or more apart it was most likely meant as a
    timeline's keyframes, which blend (eq. 6)."""
    if capture.source != "json" or len(capture.times) < 2:
        return
    step = float(np.median(np.diff(capture.times)))
    if step >= 0.25:
        warnings.warn(f"{p.name}: read as a captured performance (frames {step:g} s apart, each held until the "
                      "next nearest one); to blend between them as keyframes, write "
                      '{"keyframes": [...]} (docs/formats.md)', RuntimeWarning, stacklevel=3)


def load_performance(path, fps: float | None = None, *, max_frames: int = MAX_FRAMES, time_unit: str = "s") -> Sequence:
    """Frames sampled at ``fps`` from a shiwa timeline (``.json``) or a captured performance
    (Live Link Face CSV, ARKit CSV/JSON, MediaPipe output). A ``.json`` is read as a timeline
    first and as a capture if it is not one. ``fps`` None: the source's own rate (a timeline's
    ``fps``, a capture's), else 30. More than ``max_frames`` frames is refused, before any is
    made, with the count and the length they would have."""
    p = Path(path)
    if not p.is_file():
        raise ShiwaError(f"expected a timeline or capture file, got {str(p)!r}, which does not exist")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ShiwaError(f"--fps: expected a positive number, got {fps!r}")
    timeline = capture = None
    if p.suffix.lower() == ".json":
        from ..anim.timeline import load_timeline

        try:
            timeline = load_timeline(p)
        except TimelineError as as_timeline:
            from ..anim.capture import load_capture

            try:
                capture = load_capture(p, time_unit=time_unit)
            except TimelineError as as_capture:
                raise TimelineError(f"{p}: not a timeline ({as_timeline}) nor a capture ({as_capture})") from None
            _warn_if_keyframes(p, capture)
    else:
        from ..anim.capture import load_capture

        capture = load_capture(p, time_unit=time_unit)
    source = timeline if timeline is not None else capture
    rate = fps if fps is not None else float(getattr(source, "fps", None) or 30.0)
    n = _frame_count(source.duration, rate)
    if n > max_frames:
        raise ShiwaError(f"{p.name}: {n:,} frames at {rate:g} fps ({source.duration:,.1f} s of video) is more than "
                         f"--max-frames {max_frames:,}; check the times and --fps (times in milliseconds? pass "
                         "--time-unit ms), or raise --max-frames")
    if timeline is not None:
        return _Sampled(timeline, rate, n)
    return _capture_frames(capture, rate)


class _Sampled(Sequence):
    """A timeline's frames at ``i / fps``, made when read."""

    def __init__(self, timeline, fps: float, n: int):
        self._timeline, self.fps, self._n = timeline, fps, n

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        if not -self._n <= i < self._n:
            raise IndexError(i)
        return self._timeline.at((i % self._n) / self.fps)


def cli_render(args) -> int:
    """``shiwa render``: one expression (a preset or ``--controls``) as a PNG."""
    from .offscreen import render, save_png

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ShiwaError(f"--out: expected a .png path, got {str(out)!r}")
    check_writable(out, what="--out PNG")
    size = parse_size(args.size)
    if getattr(args, "controls", None) is not None:
        controls = parse_controls(args.controls)
    elif getattr(args, "expression", None) is not None:
        if args.expression not in EMOTIONS:
            raise ShiwaError(f"--expression: expected one of {', '.join(EMOTIONS)}, got {args.expression!r}")
        controls = {args.expression: 1.0}
    else:
        controls = {}
    rig = load_rig(getattr(args, "mesh", None), getattr(args, "landmarks", None), getattr(args, "quality", None))
    vertices, normals = rig.evaluate_with_normals(controls)
    image = render(vertices, rig.faces, normals, size=size, camera=rig_camera(rig, view=args.view, size=size),
                   colors=rig_colors(rig, paint=bool(getattr(args, "paint", False))), surface=drawn_surface(rig),
                   cull_back=True)
    save_png(image, out)
    print(out)
    return 0


def cli_animate(args) -> int:
    """``shiwa animate``: a timeline or capture rendered frame by frame into an MP4 or GIF."""
    from .video import VIDEO_SUFFIXES, write_video

    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ShiwaError(f"--out: expected a path ending in {' or '.join(VIDEO_SUFFIXES)}, got {str(out)!r}")
    check_writable(out, what="--out video")
    size = parse_size(args.size)
    fps = None if getattr(args, "fps", None) is None else float(args.fps)
    max_frames = int(getattr(args, "max_frames", None) or MAX_FRAMES)
    if max_frames < 1:
        raise ShiwaError(f"--max-frames: expected a positive number, got {max_frames}")
    frames = load_performance(args.source, fps, max_frames=max_frames, time_unit=getattr(args, "time_unit", "s"))
    rate = frames.fps
    print(f"{len(frames):,} frames at {rate:g} fps: {len(frames) / rate:,.1f} s of video -> {out}")
    rig = load_rig(getattr(args, "mesh", None), getattr(args, "landmarks", None), getattr(args, "quality", None))
    write_video(render_frames(rig, frames, view=args.view, size=size, paint=bool(getattr(args, "paint", False))), out,
                fps=rate, n_frames=len(frames))
    print(out)
    return 0
