"""shiwa (皺, "wrinkle"): facial expressions with wrinkles on 3D face meshes, in real time,
by time-varying homotopy (Kajiwara, Tanaka, Ohya, Kishino, ATR 1993)."""

from __future__ import annotations

from .blend import blend, blend_derivative
from .errors import (
    BlendError,
    ContourError,
    ControlError,
    ExportError,
    LandmarkError,
    MeshError,
    OutputError,
    ShiwaError,
    TimelineError,
)

__version__ = "0.1.0"

__all__ = [
    "blend",
    "blend_derivative",
    "ShiwaError",
    "BlendError",
    "ContourError",
    "MeshError",
    "LandmarkError",
    "ControlError",
    "TimelineError",
    "ExportError",
    "OutputError",
]

# Heavier parts of the API load on first use, so `import shiwa` stays light.
_LAZY = {
    "cylinder_model": ("shiwa.cylinder", "cylinder_model"),
    "forehead_cylinder": ("shiwa.cylinder", "forehead_cylinder"),
    "Homotopy": ("shiwa.homotopy", "Homotopy"),
    "build_rig": ("shiwa.rig.build", "build_rig"),
    "default_rig": ("shiwa.rig.build", "default_rig"),
    "FaceRig": ("shiwa.runtime.face_rig", "FaceRig"),
    "builtin_head": ("shiwa.head.builtin", "builtin_head"),
    "Timeline": ("shiwa.anim.timeline", "Timeline"),
    "load_timeline": ("shiwa.anim.timeline", "load_timeline"),
    "load_capture": ("shiwa.anim.capture", "load_capture"),
    "Capture": ("shiwa.anim.capture", "Capture"),
    "Keyframe": ("shiwa.anim.timeline", "Keyframe"),
    "Transition": ("shiwa.anim.timeline", "Transition"),
    "save_timeline": ("shiwa.anim.timeline", "save_timeline"),
    "demo_timeline": ("shiwa.anim.timeline", "demo_timeline"),
    "Frame": ("shiwa.frame", "Frame"),
    "resolve_controls": ("shiwa.runtime.controls", "resolve"),
    "export_gltf": ("shiwa.export.gltf", "export_gltf"),
    "write_frames": ("shiwa.export.frames", "write_frames"),
    "render": ("shiwa.render.offscreen", "render"),
    "save_png": ("shiwa.render.offscreen", "save_png"),
    "write_video": ("shiwa.render.video", "write_video"),
}
__all__ += sorted(_LAZY)


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'shiwa' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value
