"""``shiwa export``: the rig (and a timeline or captured performance) as a .glb, or as an
OBJ/PLY frame sequence."""

from __future__ import annotations

import math
from pathlib import Path

from ..atomic import check_writable
from ..errors import ExportError

__all__ = ["cli_export", "rig_from_args", "MAX_FRAMES"]

MAX_FRAMES = 100_000
"""The most frames an export samples unless ``--max-frames`` says more (as ``shiwa animate``)."""


def rig_from_args(mesh: str | None, landmarks: str | None, quality: str | None = None):
    """The built-in head's rig, or one built from ``--mesh`` (with ``--landmarks``, else
    landmarks found by face tracking, ``build_rig``), at ``--quality`` (default "high")."""
    if mesh is None and landmarks is not None:
        raise ExportError("expected --mesh with --landmarks (the landmarks of which mesh?), got --landmarks alone")
    from ..render.cli import load_rig

    return load_rig(mesh, landmarks, quality, progress=True)


def _animation(args):
    if getattr(args, "timeline", None):
        from ..anim.timeline import load_timeline

        return load_timeline(args.timeline)
    if getattr(args, "capture", None):
        from ..anim.capture import load_capture

        return load_capture(args.capture)
    return None


def cli_export(args) -> int:
    """Write ``args.out``: a .glb (default) or, with ``--frames obj|ply``, a folder of frames."""
    out = Path(args.out)
    fmt = getattr(args, "frames", None)
    if fmt is None and out.suffix.lower() != ".glb":
        raise ExportError(f"expected --out to name a .glb file (or pass --frames obj|ply), got {out}")
    if fmt is not None and out.suffix.lower() in (".glb", ".gltf", ".obj", ".ply"):
        raise ExportError(f"expected --out to name a folder for --frames {fmt}, got the file name {out}")
    if fmt is None:
        check_writable(out, what="--out .glb")
    elif out.exists() and not out.is_dir():
        raise ExportError(f"expected --out to name a folder for --frames {fmt}, got the file {out}")
    animation = _animation(args)
    fps = getattr(args, "fps", None)
    fps = float(getattr(animation, "fps", None) or 30.0) if fps is None else float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ExportError(f"--fps: expected a positive number, got {fps!r}")
    if animation is not None:
        n = math.floor(animation.duration * fps + 1e-9) + 1
        limit = int(getattr(args, "max_frames", None) or MAX_FRAMES)
        if n > limit:
            raise ExportError(f"{n:,} frames at {fps:g} fps ({animation.duration:,.1f} s) is more than --max-frames "
                              f"{limit:,}; check the times and --fps, or raise --max-frames")
    rig = rig_from_args(getattr(args, "mesh", None), getattr(args, "landmarks", None), getattr(args, "quality", None))
    if fmt is not None:
        from ..frame import Frame
        from .frames import write_frames

        paths = write_frames(rig, [Frame({})] if animation is None else animation, out, fmt=fmt, fps=fps)
        print(f"wrote {len(paths)} {fmt.upper()} frames to {out}")
        return 0
    from .gltf import export_gltf

    lean = bool(getattr(args, "lean", False))
    path = export_gltf(rig, out, animation=animation, fps=fps, targets=getattr(args, "targets", "rig"),
                       compress=bool(getattr(args, "compress", False)),
                       viewer_data=not (lean or getattr(args, "no_viewer_data", False)),
                       positions="int16" if lean else "float32",
                       wrinkle_maps=not getattr(args, "no_wrinkle_maps", False),
                       map_size=int(getattr(args, "map_size", None) or 1024),
                       wrinkle_shading=getattr(args, "wrinkle_shading", None) or "both", progress=True)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    maps_dir = getattr(args, "maps_dir", None)
    if maps_dir:
        from .gltf_maps import write_map_pngs

        paths = write_map_pngs(rig, maps_dir, size=int(getattr(args, "map_size", None) or 1024), progress=True)
        print(f"wrote {len(paths)} wrinkle map files to {maps_dir}")
    return 0
