"""Positions and morph position deltas on a grid of normalised shorts (``KHR_mesh_quantization``).

glTF has no dequantisation field of its own: a quantised mesh is brought back to metres by a
transform the player applies anyway. Here the vertex list is stored as normalised ``SHORT``
values ``q`` (the player reads ``q / 32767`` in [-1, 1]) with

    metres = offset + scale * (q / 32767)                 (one uniform scale, no rotation)

and a morph delta (added to the stored position before the transform) as ``scale * (dq /
32767)``. For a skinned mesh the transform ``M = T(offset) S(scale)`` goes into every inverse
bind matrix (``IBM_j M``: the node transform of a skinned mesh is ignored by glTF); an unskinned
mesh gets it as the mesh node's ``translation`` and ``scale``. Normals are unchanged by a
uniform scale, and the skin's normal matrix is normalised by every player.

The grid's step is ``2 * SHORT_ERROR_M`` (10 um: a position or delta off by at most 5 um per
component, the same bound as the compressed file's EXPONENTIAL filter) whenever the mesh and its
largest delta fit within ``32767`` steps of the centre of the mesh's box; a larger mesh gets a
coarser step, and one whose step would put the error past ``MAX_ERROR_M`` (0.01 mm) keeps float32
positions (``position_grid`` returns None).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PositionGrid", "position_grid", "SHORT_ERROR_M", "MAX_ERROR_M", "POSITION_CODINGS"]

#: m: the rounding error of a quantised position or delta per component, when the mesh fits
SHORT_ERROR_M = 5e-6
#: m: the most rounding error a quantised file may have; past it positions stay float32
MAX_ERROR_M = 1e-5
#: ``export_gltf(..., positions=...)``: float32 metres, or normalised shorts on a grid
POSITION_CODINGS = ("float32", "int16")
_UNIT = 32767.0


@dataclass(frozen=True)
class PositionGrid:
    """``metres = offset + scale * value`` with ``value = q / 32767`` (q an int16)."""

    offset: np.ndarray  # (3,) m: the centre of the mesh's box
    scale: float  # m per normalised unit (32767 steps)

    @property
    def step(self) -> float:
        return self.scale / _UNIT

    def positions(self, x: np.ndarray) -> np.ndarray:
        """``x (n, 3)`` m -> (n, 3) int16."""
        return self._round((np.asarray(x, dtype=np.float64) - self.offset) / self.step)

    def deltas(self, d: np.ndarray) -> np.ndarray:
        """A morph delta ``d (n, 3)`` m -> (n, 3) int16."""
        return self._round(np.asarray(d, dtype=np.float64) / self.step)

    def matrix(self) -> np.ndarray:
        """(4, 4) float64: the stored (de-normalised) position to metres."""
        m = np.eye(4) * self.scale
        m[3, 3] = 1.0
        m[:3, 3] = self.offset
        return m

    def metadata(self) -> dict:
        return {"offset": [float(x) for x in self.offset], "scale": float(self.scale)}

    @staticmethod
    def _round(v: np.ndarray) -> np.ndarray:
        return np.clip(np.round(v), -_UNIT, _UNIT).astype(np.int16)


def position_grid(rest: np.ndarray, reach: float) -> PositionGrid | None:
    """The grid for rest positions ``rest (V, 3)`` m whose morph deltas reach at most ``reach`` m
    per component, or None where its rounding would exceed ``MAX_ERROR_M``."""
    rest = np.asarray(rest, dtype=np.float64)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    offset = (lo + hi) / 2.0
    need = max(float(np.max(hi - lo)) / 2.0, float(reach)) * (1.0 + 1e-9)
    scale = max(2.0 * SHORT_ERROR_M * _UNIT, need)
    if scale / _UNIT / 2.0 > MAX_ERROR_M:
        return None
    return PositionGrid(offset=offset, scale=scale)
