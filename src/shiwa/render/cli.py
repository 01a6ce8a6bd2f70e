"""``shiwa render`` (one expression to a PNG) and ``shiwa animate`` (a timeline or captured
performance to MP4/GIF), and the frame-rendering generator both use.

    shiwa render --expression surprise --out surprise.png
    shiwa render --controls AU1=1,AU4=0.5 --view three-quarter --size 512 --out brow.png
    shiwa animate performance.json --out face.mp4 --fps 30 --size 640x640
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from ..errors import ShiwaError, TimelineError
from ..rig.albedo import (  # noqa: F401  (re-exported: rig_albedo lived here)
    IRIS_ALBEDO, IRIS_RADIUS, LIP_ALBEDO, MOUTH_ALBEDO, PUPIL_ALBEDO, PUPIL_RADIUS, SCLERA_ALBEDO, opaque_faces,
    rig_albedo,
)
from .camera import Camera, frame_face
from .offscreen import check_size

__all__ = ["cli_render", "cli_animate", "parse_controls", "parse_size", "load_rig", "load_performance", "render_frames", "rig_camera", "rig_albedo", "rig_colors"]

EMOTIONS = ("happiness", "sadness", "surprise", "anger", "fear", "disgust")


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
        try:
            x = float(value)
        except ValueError:
            raise ShiwaError(f"--controls: expected a number after '=' in {item!r}, got {value!r}") from None
        if not math.isfinite(x):
            raise ShiwaError(f"--controls: expected a finite number in {item!r}, got {value!r}")
        if name in out:
            raise ShiwaError(f"--controls: {name!r} is given twice")
        out[name] = x
    if not out:
        raise ShiwaError(f"--controls: expected NAME=VALUE,... with at least one item, got {text!r}")
    return check_controls(out)


def load_rig(mesh=None, landmarks=None):
    """The built-in head's rig, or one built from ``mesh`` and ``landmarks`` (both needed)."""
    if (mesh is None) != (landmarks is None):
        given, missing = ("--mesh", "--landmarks") if landmarks is None else ("--landmarks", "--mesh")
        raise ShiwaError(f"{given} needs {missing} as well (a mesh's landmarks place its muscles)")
    if mesh is None:
        from ..rig.build import default_rig

        return default_rig()
    from ..rig.build import build_rig

    return build_rig(mesh, landmarks)


def rig_camera(rig, *, view: str = "front", size=(768, 768)) -> Camera:
    """The camera for pictures of ``rig``: its rest head framed from ``view`` (``frame_face``)."""
    return frame_face(rig.rest_vertices, getattr(rig, "landmarks", {}) or {}, view=view, size=size)


def rig_colors(rig) -> np.ndarray | None:
    """The per-vertex albedo a picture of ``rig`` uses: ``rig_albedo`` (eyes and lips), unless
    the rig's surface has materials of its own (a library defines them: the user's look is
    drawn untinted), as the glTF export does."""
    surface = getattr(rig, "surface", None)
    if surface is not None and any(m.defined for m in surface.materials):
        return None
    return rig_albedo(rig)


def render_frames(rig, frames: Iterable, *, view: str = "front", size=(768, 768), camera: Camera | None = None, **options) -> Iterator[np.ndarray]:
    """Render each ``Frame`` of ``frames`` on ``rig``, one image at a time (a generator: hand it
    to ``write_video`` and no more than one frame is held). The camera is fixed for the whole
    sequence, framed on the rig's rest head (``rig_camera``), so the picture does not breathe with the face.
    ``options`` go to ``offscreen.render`` (background, light, material, backend; ``colors``
    defaults to ``rig_albedo(rig)``: eyes and lips coloured)."""
    from .offscreen import render

    cam = camera if camera is not None else rig_camera(rig, view=view, size=size)
    if "colors" not in options:
        options["colors"] = rig_colors(rig)
    options.setdefault("surface", getattr(rig, "surface", None))
    options.setdefault("cull_back", True)  # a rig's mesh faces outward: its builder checks
    faces = opaque_faces(rig)
    for frame in frames:
        vertices, normals = rig.evaluate_with_normals(dict(frame.controls), n_s=frame.n_s, n_t=frame.n_t, head=frame.head)
        yield render(vertices, faces, normals, size=size, camera=cam, **options)


def _capture_frames(capture, fps: float) -> list:
    """The capture's frames at ``fps``: for each output instant, the recorded frame nearest in time."""
    frames = list(capture.frames)
    if not frames:
        raise TimelineError("the capture has no frames")
    times = getattr(capture, "times", None)
    if times is None:
        times = np.arange(len(frames)) / float(capture.fps)
    times = np.asarray(times, dtype=np.float64)
    rate = float(getattr(capture, "fps", 0.0) or 0.0)
    if rate > 0 and abs(rate - fps) < 1e-9:
        return frames
    t0, t1 = float(times[0]), float(times[-1])
    out_times = t0 + np.arange(int(math.floor((t1 - t0) * fps + 1e-9)) + 1) / fps
    right = np.clip(np.searchsorted(times, out_times), 1, len(times) - 1) if len(times) > 1 else np.zeros(len(out_times), int)
    if len(times) > 1:
        left = right - 1
        pick = np.where(np.abs(times[left] - out_times) <= np.abs(times[right] - out_times), left, right)
    else:
        pick = right
    return [frames[i] for i in pick]


def load_performance(path, fps: float) -> list:
    """Frames sampled at ``fps`` from a shiwa timeline (``.json``) or a captured performance
    (Live Link Face CSV, ARKit CSV/JSON, MediaPipe output). A ``.json`` is read as a timeline
    first and as a capture if it is not one."""
    p = Path(path)
    if not p.is_file():
        raise ShiwaError(f"expected a timeline or capture file, got {str(p)!r}, which does not exist")
    if not (math.isfinite(fps) and fps > 0):
        raise ShiwaError(f"--fps: expected a positive number, got {fps!r}")
    if p.suffix.lower() == ".json":
        from ..anim.timeline import load_timeline

        try:
            timeline = load_timeline(p)
        except TimelineError as as_timeline:
            from ..anim.capture import load_capture

            try:
                capture = load_capture(p)
            except TimelineError as as_capture:
                raise TimelineError(f"{p}: not a timeline ({as_timeline}) nor a capture ({as_capture})") from None
            return _capture_frames(capture, fps)
        return list(timeline.sample(fps))
    from ..anim.capture import load_capture

    return _capture_frames(load_capture(p), fps)


def cli_render(args) -> int:
    """``shiwa render``: one expression (a preset or ``--controls``) as a PNG."""
    from .offscreen import render, save_png

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ShiwaError(f"--out: expected a .png path, got {str(out)!r}")
    size = parse_size(args.size)
    if getattr(args, "controls", None):
        controls = parse_controls(args.controls)
    elif getattr(args, "expression", None):
        if args.expression not in EMOTIONS:
            raise ShiwaError(f"--expression: expected one of {', '.join(EMOTIONS)}, got {args.expression!r}")
        controls = {args.expression: 1.0}
    else:
        controls = {}
    rig = load_rig(getattr(args, "mesh", None), getattr(args, "landmarks", None))
    vertices, normals = rig.evaluate_with_normals(controls)
    image = render(vertices, rig.faces, normals, size=size, camera=rig_camera(rig, view=args.view, size=size),
                   colors=rig_colors(rig), surface=getattr(rig, "surface", None), cull_back=True)
    save_png(image, out)
    print(out)
    return 0


def cli_animate(args) -> int:
    """``shiwa animate``: a timeline or capture rendered frame by frame into an MP4 or GIF."""
    from .video import VIDEO_SUFFIXES, write_video

    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ShiwaError(f"--out: expected a path ending in {' or '.join(VIDEO_SUFFIXES)}, got {str(out)!r}")
    size = parse_size(args.size)
    fps = float(args.fps)
    frames = load_performance(args.source, fps)
    rig = load_rig(getattr(args, "mesh", None), getattr(args, "landmarks", None))
    write_video(render_frames(rig, frames, view=args.view, size=size), out, fps=fps, n_frames=len(frames))
    print(out)
    return 0
