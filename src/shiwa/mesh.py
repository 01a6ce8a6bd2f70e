"""Triangle meshes: validation at the boundary, vertex normals, file I/O.

Vertices are ``(V, 3) float64`` (metres once inside a rig), faces ``(F, 3) int64``
counter-clockwise seen from outside (glTF's winding).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MeshError

__all__ = ["Mesh", "check_vertices", "check_faces", "check_normals", "face_normals", "vertex_normals", "load_mesh"]


def check_vertices(vertices, *, name: str = "vertices") -> np.ndarray:
    """``(V, 3)`` finite float64, V >= 3, or a ``MeshError`` saying what came."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"expected (n, 3) {name}, got shape {v.shape}")
    if v.shape[0] < 3:
        raise MeshError(f"expected at least 3 {name}, got {v.shape[0]}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshError(f"expected finite {name}, got {int(bad.sum())} non-finite (first at index {first})")
    return v


def check_faces(faces, n_vertices: int) -> np.ndarray:
    """``(F, 3)`` int64 triangles indexing ``n_vertices`` vertices, F >= 1."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"expected (n, 3) triangle faces, got shape {f.shape}")
    if f.shape[0] == 0:
        raise MeshError("expected at least one face, got an empty face list")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise MeshError(f"expected integer face indices, got dtype {f.dtype} with non-integer values")
    f = f.astype(np.int64)
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= n_vertices:
        raise MeshError(f"expected face indices in [0, {n_vertices - 1}], got values in [{lo}, {hi}]")
    return f


def check_normals(normals, n_vertices: int) -> np.ndarray:
    """``(V, 3)`` finite float64 normals, one per vertex (not necessarily unit length)."""
    n = np.asarray(normals, dtype=np.float64)
    if n.shape != (n_vertices, 3):
        raise MeshError(f"expected normals of shape {(n_vertices, 3)} (one per vertex), got {n.shape}")
    if not np.isfinite(n).all():
        raise MeshError("expected finite normals, got non-finite values")
    return n


def face_normals(vertices: np.ndarray, faces: np.ndarray, *, unit: bool = True) -> np.ndarray:
    """``(F, 3)`` face normals (area-weighted, i.e. twice the area, when ``unit=False``)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    if unit:
        length = np.linalg.norm(n, axis=1, keepdims=True)
        np.divide(n, length, out=n, where=length > 0)
    return n


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """``(V, 3)`` unit vertex normals, area-weighted from the faces around each vertex.

    A vertex in no face (or only degenerate ones) gets ``(0, 0, 1)``, never NaN.
    """
    n_v = vertices.shape[0]
    fn = face_normals(vertices, faces, unit=False)
    if out is None:
        out = np.empty((n_v, 3), dtype=np.float64)
    flat = faces.ravel()
    for c in range(3):
        w = np.repeat(fn[:, c], 3)
        out[:, c] = np.bincount(flat, weights=w, minlength=n_v)
    length = np.linalg.norm(out, axis=1)
    ok = length > 0
    out[ok] /= length[ok, None]
    out[~ok] = (0.0, 0.0, 1.0)
    return out


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated triangle mesh. ``vertices (V, 3) float64``, ``faces (F, 3) int64``."""

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = check_vertices(self.vertices)
        f = check_faces(self.faces, v.shape[0])
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        area = np.linalg.norm(face_normals(v, f, unit=False), axis=1)
        scale = float(np.ptp(v, axis=0).max())
        if scale <= 0 or not (area > 1e-12 * scale * scale).any():
            raise MeshError("expected a mesh with non-zero area, got a degenerate mesh (all faces have zero area)")

    @property
    def vertex_normals(self) -> np.ndarray:
        return vertex_normals(self.vertices, self.faces)


def load_mesh(source) -> Mesh:
    """A ``Mesh`` from a path (OBJ, PLY, GLB/glTF, STL, anything trimesh reads) or a
    ``(vertices, faces)`` pair. Scenes are flattened into one mesh."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.is_file():
            raise MeshError(f"expected a mesh file, got {str(path)!r}, which does not exist")
        import trimesh

        try:
            loaded = trimesh.load(path, process=False, force="mesh")
        except Exception as exc:  # trimesh raises many kinds
            raise MeshError(f"could not read {str(path)!r} as a mesh: {exc}") from exc
        if not hasattr(loaded, "faces") or len(getattr(loaded, "faces", [])) == 0:
            raise MeshError(f"expected a triangle mesh in {str(path)!r}, got no faces")
        return Mesh(np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64))
    if isinstance(source, Mesh):
        return source
    try:
        vertices, faces = source
    except (TypeError, ValueError):
        raise MeshError(f"expected a mesh path or a (vertices, faces) pair, got {type(source).__name__}") from None
    return Mesh(vertices, faces)
