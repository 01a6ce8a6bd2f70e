"""The exceptions shiwa raises. Every one is a ``ValueError`` subclass, so callers that
already catch ``ValueError`` for bad input keep working."""

from __future__ import annotations


class ShiwaError(ValueError):
    """Base class: bad input to shiwa. The message says what was expected and what came."""


class BlendError(ShiwaError):
    """A blending-function argument (v, n, order) is out of its domain."""


class ContourError(ShiwaError):
    """A contour or a stack of contours is malformed (shapes, ordering along the axis)."""


class MeshError(ShiwaError):
    """A mesh is unusable: non-finite vertices, bad face indices, empty or degenerate."""


class LandmarkError(ShiwaError):
    """Landmarks are missing, malformed, far from the surface or inconsistent."""


class ControlError(ShiwaError):
    """A control name is unknown or its value is outside [0, 1]."""


class TimelineError(ShiwaError):
    """A timeline or captured performance is malformed (names the key, keyframe or line)."""


class ExportError(ShiwaError):
    """An export target cannot be written as asked."""


class OutputError(ShiwaError):
    """An output file cannot be written: a directory in the way, no permission, no space."""
