"""Triangle meshes: validation at the boundary, vertex normals, file I/O.

Vertices are ``(V, 3) float64`` (metres once inside a rig), faces ``(F, 3) int64``
counter-clockwise seen from outside (glTF's winding).

A mesh read from a file keeps the file's own vertex list, in the file's order: an OBJ's ``v``
lines are the vertices, whatever its ``vt`` and ``vn`` lines say (texture coordinates are
corner data, ``Mesh.uv``, so a UV seam never splits a vertex). Polygons are fanned into
triangles; each triangle remembers its material (``usemtl``) and group (``g`` / ``o``), which
is where a head's parts (eyes, teeth, lashes) are usually found.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MeshError

__all__ = ["Mesh", "check_vertices", "check_faces", "check_normals", "face_normals", "vertex_normals", "load_mesh",
           "read_obj", "weld", "coincident_vertices", "closest_on_triangles"]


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


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points ``(n, 3)`` on the triangles ``(a[i], b[i], c[i])`` to the points ``p[i]``
    (all ``(n, 3)``, any one length unit), each pair on its own."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + ab * v[:, None] + ac * w[:, None]
        # Edge and vertex regions (Ericson, Real-Time Collision Detection, 5.1.5).
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    on_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out = np.where(on_bc[:, None], b + (c - b) * t_bc[:, None], out)
    out = np.where(on_ac[:, None], a + ac * t_ac[:, None], out)
    out = np.where(on_ab[:, None], a + ab * t_ab[:, None], out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    return out


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated triangle mesh. ``vertices (V, 3) float64``, ``faces (F, 3) int64``.

    Optional per-triangle data, as read from a file:

    uv : (F, 3, 2) float64 texture coordinates of each triangle's corners, or None
    face_material : (F,) int64 index into ``materials`` (-1: none), or None
    materials : material names (OBJ ``usemtl``, glTF materials)
    face_group : (F,) int64 index into ``groups`` (-1: none), or None
    groups : group or object names (OBJ ``g`` / ``o``, glTF nodes)
    material_libraries : paths of the material files the mesh names (OBJ ``mtllib``)
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    face_material: np.ndarray | None = None
    materials: tuple[str, ...] = ()
    face_group: np.ndarray | None = None
    groups: tuple[str, ...] = ()
    material_libraries: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        v = check_vertices(self.vertices)
        f = check_faces(self.faces, v.shape[0])
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        area = np.linalg.norm(face_normals(v, f, unit=False), axis=1)
        scale = float(np.ptp(v, axis=0).max())
        if scale <= 0 or not (area > 1e-12 * scale * scale).any():
            raise MeshError("expected a mesh with non-zero area, got a degenerate mesh (all faces have zero area)")
        if self.uv is not None:
            uv = np.asarray(self.uv, dtype=np.float64)
            if uv.shape != (len(f), 3, 2):
                raise MeshError(f"expected uv of shape {(len(f), 3, 2)} (each triangle's corners), got {uv.shape}")
            object.__setattr__(self, "uv", uv)
        for what, names in (("face_material", self.materials), ("face_group", self.groups)):
            a = getattr(self, what)
            if a is None:
                continue
            a = np.asarray(a, dtype=np.int64)
            if a.shape != (len(f),) or (a.size and (a.min() < -1 or a.max() >= len(names))):
                raise MeshError(f"expected {what} as ({len(f)},) indices in [-1, {len(names) - 1}], got shape {a.shape}")
            object.__setattr__(self, what, a)
        object.__setattr__(self, "materials", tuple(self.materials))
        object.__setattr__(self, "groups", tuple(self.groups))
        object.__setattr__(self, "material_libraries", tuple(self.material_libraries))

    @property
    def vertex_normals(self) -> np.ndarray:
        return vertex_normals(self.vertices, self.faces)

    def vertex_labels(self, kind: str = "material") -> tuple[np.ndarray, tuple[str, ...]]:
        """((V,) int64 label per vertex, names): the material (or ``kind="group"``) of the
        faces around each vertex (the most frequent one; -1 for a vertex in no labelled face)."""
        labels, names = (self.face_material, self.materials) if kind == "material" else (self.face_group, self.groups)
        out = np.full(len(self.vertices), -1, dtype=np.int64)
        if labels is None or not len(names):
            return out, tuple(names)
        counts = np.zeros((len(self.vertices), len(names) + 1), dtype=np.int64)
        np.add.at(counts, (self.faces.ravel(), np.repeat(labels + 1, 3)), 1)
        counts[:, 0] = 0  # unlabelled faces never win over labelled ones
        best = np.argmax(counts, axis=1)
        out[counts[np.arange(len(out)), best] > 0] = best[counts[np.arange(len(out)), best] > 0] - 1
        return out, tuple(names)


def read_obj(path) -> Mesh:
    """A Wavefront OBJ with its own vertex list and order (one vertex per ``v`` line).

    Polygons are fanned into triangles (``f a b c d`` -> ``a b c``, ``a c d``); negative
    (relative) indices are resolved; ``vt`` coordinates become ``Mesh.uv`` (corner data),
    ``usemtl`` and ``g`` / ``o`` become per-triangle labels. Comments and lines of other kinds
    (``vn``, ``s``, ``l``, ``p``) are ignored; bytes that are not UTF-8 (in comments, names)
    are read as Latin-1 rather than refused.
    """
    path = Path(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    v_rows: list[str] = []
    vt_rows: list[str] = []
    tri_v: list[int] = []
    tri_t: list[int] = []
    tri_m: list[int] = []
    tri_g: list[int] = []
    materials: dict[str, int] = {}
    groups: dict[str, int] = {}
    libraries: list[str] = []
    material, group = -1, -1
    has_uv = True
    for number, line in enumerate(text.splitlines(), start=1):
        if not line or line[0] == "#":
            continue
        head, _, rest = line.strip().partition(" ")
        if head == "v":
            v_rows.append(rest)
        elif head == "vt":
            vt_rows.append(rest)
        elif head == "f":
            corners = rest.split()
            if len(corners) < 3:
                raise MeshError(f"{path.name}:{number}: expected a face of at least 3 vertices, got {line.strip()!r}")
            vi, ti = [], []
            for c in corners:
                fields = c.split("/")
                try:
                    a = int(fields[0])
                    b = int(fields[1]) if len(fields) > 1 and fields[1] else 0
                except ValueError:
                    raise MeshError(f"{path.name}:{number}: expected integer vertex indices, got {c!r}") from None
                if a == 0:
                    raise MeshError(f"{path.name}:{number}: expected 1-based vertex indices (OBJ has no index 0), got 0")
                vi.append(a - 1 if a > 0 else len(v_rows) + a)
                if b == 0:
                    has_uv = False
                ti.append(b - 1 if b > 0 else len(vt_rows) + b)
            for k in range(1, len(vi) - 1):
                tri_v.extend((vi[0], vi[k], vi[k + 1]))
                tri_t.extend((ti[0], ti[k], ti[k + 1]))
                tri_m.append(material)
                tri_g.append(group)
        elif head == "usemtl":
            material = materials.setdefault(rest.strip(), len(materials))
        elif head in ("g", "o"):
            name = rest.strip() or "default"
            group = groups.setdefault(name, len(groups))
        elif head == "mtllib":
            libraries.extend(str(path.parent / name) for name in rest.split())
    if not v_rows:
        raise MeshError(f"expected vertices ('v' lines) in {str(path)!r}, got none")
    if not tri_v:
        raise MeshError(f"expected a triangle mesh in {str(path)!r}, got no faces ('f' lines)")
    try:
        vertices = np.array(" ".join(" ".join(r.split()[:3]) for r in v_rows).split(), dtype=np.float64).reshape(-1, 3)
    except (ValueError, IndexError):
        raise MeshError(f"expected 3 numbers on every 'v' line of {str(path)!r}") from None
    faces = np.asarray(tri_v, dtype=np.int64).reshape(-1, 3)
    bad = (faces < 0) | (faces >= len(vertices))
    if bad.any():
        raise MeshError(f"expected face indices in [1, {len(vertices)}] in {str(path)!r}, got "
                        f"{int(faces[bad][0]) + 1} (face {int(np.flatnonzero(bad.any(axis=1))[0]) + 1})")
    uv = None
    if has_uv and vt_rows:
        try:
            table = np.array(" ".join(" ".join(r.split()[:2]) for r in vt_rows).split(), dtype=np.float64).reshape(-1, 2)
        except (ValueError, IndexError):
            raise MeshError(f"expected 2 numbers on every 'vt' line of {str(path)!r}") from None
        t_idx = np.asarray(tri_t, dtype=np.int64)
        if t_idx.min() < 0 or t_idx.max() >= len(table):
            raise MeshError(f"expected texture indices in [1, {len(table)}] in {str(path)!r}")
        uv = table[t_idx].reshape(-1, 3, 2)
    return Mesh(vertices, faces, uv=uv,
                face_material=np.asarray(tri_m, dtype=np.int64) if materials else None, materials=tuple(materials),
                face_group=np.asarray(tri_g, dtype=np.int64) if groups else None, groups=tuple(groups),
                material_libraries=tuple(libraries))


def weld(vertices: np.ndarray, faces: np.ndarray, *, tolerance: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V', 3), faces) with vertices closer than ``tolerance`` times the mesh's size
    merged into one (the first of them, in order of first appearance)."""
    v = np.asarray(vertices, dtype=np.float64)
    size = float(np.ptp(v, axis=0).max()) or 1.0
    key = np.round(v / (tolerance * size)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return v[np.sort(first)], rank[inverse.ravel()][np.asarray(faces, dtype=np.int64)]


def coincident_vertices(vertices: np.ndarray, *, tolerance: float = 1e-7) -> int:
    """How many vertices share their position with an earlier one (within ``tolerance`` of the
    mesh's size): a welded mesh has few (UV-seam copies in some formats), a triangle soup most."""
    v = np.asarray(vertices, dtype=np.float64)
    size = float(np.ptp(v, axis=0).max()) or 1.0
    key = np.round(v / (tolerance * size)).astype(np.int64)
    return len(v) - len(np.unique(key, axis=0))


def load_mesh(source) -> Mesh:
    """A ``Mesh`` from a path (OBJ, PLY, GLB/glTF, STL, anything trimesh reads) or a
    ``(vertices, faces)`` pair. Scenes are flattened into one mesh.

    OBJ files are read by ``read_obj`` (the file's own vertices, in order, with UVs as corner
    data); other formats through trimesh without merging or reordering vertices, except STL,
    whose triangles carry their own corners: those are welded (``weld``)."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.is_file():
            raise MeshError(f"expected a mesh file, got {str(path)!r}, which does not exist")
        if path.suffix.lower() == ".obj":
            return read_obj(path)
        import trimesh

        try:
            if path.suffix.lower() in (".glb", ".gltf"):
                return _read_gltf(path, trimesh.load(path, process=False))
            loaded = trimesh.load(path, process=False, force="mesh")
        except MeshError:
            raise
        except Exception as exc:  # trimesh raises many kinds
            raise MeshError(f"could not read {str(path)!r} as a mesh: {exc}") from exc
        if not hasattr(loaded, "faces") or len(getattr(loaded, "faces", [])) == 0:
            raise MeshError(f"expected a triangle mesh in {str(path)!r}, got no faces")
        faces = np.asarray(loaded.faces, dtype=np.int64)
        vertices = np.asarray(loaded.vertices, dtype=np.float64)
        if path.suffix.lower() == ".stl":
            # an STL has no shared vertices (each triangle lists its own corners): there is no
            # vertex order of the user's to keep, so its coincident corners are welded
            vertices, faces = weld(vertices, faces)
            return Mesh(vertices, faces)
        uv = None
        visual_uv = getattr(getattr(loaded, "visual", None), "uv", None)
        if visual_uv is not None and len(visual_uv) == len(loaded.vertices):
            uv = np.asarray(visual_uv, dtype=np.float64)[faces]
        return Mesh(vertices, faces, uv=uv)
    if isinstance(source, Mesh):
        return source
    try:
        vertices, faces = source
    except (TypeError, ValueError):
        raise MeshError(f"expected a mesh path or a (vertices, faces) pair, got {type(source).__name__}") from None
    return Mesh(vertices, faces)


def _read_gltf(path: Path, loaded) -> Mesh:
    """A glTF/GLB scene as one mesh: its primitives' vertices one after another (in the scene's
    node order, each placed by its node's transform, none merged or reordered), each triangle
    labelled with its node (``groups``) and its primitive's material (``materials``): a head's
    parts, the way an OBJ's groups and materials name them."""
    import trimesh

    if isinstance(loaded, trimesh.Trimesh):
        pieces = [(getattr(loaded, "metadata", {}).get("name", "mesh"), loaded)]
    else:
        pieces = []
        for node in loaded.graph.nodes_geometry:
            transform, geometry = loaded.graph[node]
            g = loaded.geometry[geometry]
            if not hasattr(g, "faces") or len(g.faces) == 0:
                continue
            g = g.copy()
            g.apply_transform(transform)
            pieces.append((str(node), g))
    if not pieces:
        raise MeshError(f"expected a triangle mesh in {str(path)!r}, got no faces")
    verts, faces, uvs, f_group, f_mat = [], [], [], [], []
    groups: dict[str, int] = {}
    materials: dict[str, int] = {}
    base = 0
    for name, g in pieces:
        f = np.asarray(g.faces, dtype=np.int64)
        verts.append(np.asarray(g.vertices, dtype=np.float64))
        faces.append(f + base)
        base += len(g.vertices)
        visual = getattr(g, "visual", None)
        uv = getattr(visual, "uv", None)
        uvs.append(None if uv is None or len(uv) != len(g.vertices) else np.asarray(uv, dtype=np.float64)[f])
        f_group.append(np.full(len(f), groups.setdefault(name, len(groups))))
        material = getattr(getattr(visual, "material", None), "name", None)
        f_mat.append(np.full(len(f), -1 if not material else materials.setdefault(str(material), len(materials))))
    uv = None if any(u is None for u in uvs) else np.concatenate(uvs)
    return Mesh(np.concatenate(verts), np.concatenate(faces), uv=uv,
                face_material=np.concatenate(f_mat) if materials else None, materials=tuple(materials),
                face_group=np.concatenate(f_group), groups=tuple(groups))

