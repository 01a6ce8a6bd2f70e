"""The smooth steps the rig's fields are made of: compact (exactly 0 or 1 past their ends), so
a field's support is bounded, and smooth, so the skin they move stays smooth."""

from __future__ import annotations

import numpy as np

__all__ = ["raised_cos", "smoother"]


def raised_cos(x: np.ndarray) -> np.ndarray:
    """1 at x <= 0, 0 at x >= 1, C1: ``cos^2(pi x / 2)`` between."""
    x = np.asarray(x, dtype=np.float64)
    c = np.cos(0.5 * np.pi * np.clip(x, 0.0, 1.0))
    return np.where(x >= 1.0, 0.0, c * c)  # exactly zero past the border: compact support


def smoother(x):
    """C2 step 0 -> 1 on [0, 1], clamped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)
