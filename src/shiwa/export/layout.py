"""The vertex list an export writes: the user's file's vertices first, in the file's order.

A ``FaceRig`` keeps its vertices in an internal streaming order (``FaceRig.order``); every
file shiwa writes lists them in the mesh's own order instead: the input's ``V0`` vertices as
the file gave them, then the ``V' - V0`` vertices refinement added, then (when the surface has
UVs, for glTF and the GPU, which need one UV per vertex) a copy of each vertex for every extra
UV it has on a seam (``materials.split_seams``). ``source[i]`` is the rig vertex that output
vertex ``i`` is (or copies), so any per-vertex array of the rig ``a`` is written as
``a[source]``, and a sparse field over rig vertices is remapped by :meth:`VertexLayout.sparse`.

A bare ``RigRuntime`` (or an object without ``order``) is written in its own order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..materials import Surface, split_seams
from .samples import as_runtime

__all__ = ["VertexLayout", "vertex_layout"]


@dataclass(frozen=True, eq=False)
class VertexLayout:
    """source : (N,) int64 rig vertex of each output vertex
    faces : (F, 3) int64 triangles over the output vertices, in the rig's face order
    uv : (N, 2) float64 per-vertex UVs (OBJ convention), or None
    n_mesh : V0, the input file's vertex count (the first output vertices)
    n_refined : V', the input's plus refinement's (the seam copies follow)
    surface : the per-face look (rig face order), or None
    """

    source: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    n_mesh: int
    n_refined: int
    surface: Surface | None

    @property
    def seam_sources(self) -> np.ndarray:
        """(N - V',) the output vertex (< V') each seam copy copies."""
        return self.mesh_index[self.source[self.n_refined:]]

    @property
    def mesh_index(self) -> np.ndarray:
        """(V,) the output (mesh-order) index of each rig vertex."""
        out = np.empty(self.n_refined, dtype=np.int64)
        out[self.source[: self.n_refined]] = np.arange(self.n_refined)
        return out

    def sparse(self, indices: np.ndarray, *values: np.ndarray) -> tuple[np.ndarray, ...]:
        """A field over sorted rig vertex ``indices`` with rows ``values``, remapped onto the
        output vertices: (sorted output indices, each ``values`` array's rows for them)."""
        indices = np.asarray(indices, dtype=np.int64)
        row = np.full(self.n_refined, -1, dtype=np.int64)
        row[indices] = np.arange(len(indices))
        hit = row[self.source]
        out = np.flatnonzero(hit >= 0)
        rows = hit[out]
        return (out, *(np.asarray(v)[rows] for v in values))


def vertex_layout(rig_or_runtime) -> VertexLayout:
    """The output vertex list of a ``FaceRig`` (mesh order, seam copies after) or of a
    ``RigRuntime`` (its own order)."""
    rt = as_runtime(rig_or_runtime)
    n = len(rt.rest_vertices)
    faces = np.asarray(rt.faces, dtype=np.int64)
    order = getattr(rig_or_runtime, "order", None)
    surface = getattr(rig_or_runtime, "surface", None)
    if surface is not None and len(surface.faces) != len(faces):
        surface = None
    if order is None or len(order) != n:
        source, n_mesh = np.arange(n), n
    else:
        source = np.empty(n, dtype=np.int64)
        source[np.asarray(order)] = np.arange(n)  # rig vertex r is mesh vertex order[r]
        n_mesh = int(getattr(rig_or_runtime, "n_mesh_vertices", n))
    mesh_index = np.empty(n, dtype=np.int64)
    mesh_index[source] = np.arange(n)
    out_faces = mesh_index[faces]
    uv = None
    if surface is not None and surface.uv is not None:
        out_faces, copies, uv = split_seams(out_faces, surface.uv, n)
        source = source[copies]
    return VertexLayout(source, out_faces, uv, n_mesh, n, surface)
