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
]
