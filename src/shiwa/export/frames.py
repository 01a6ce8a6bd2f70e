"""An animation as a sequence of mesh files, one per frame (Wavefront OBJ or binary PLY), for
tools that read neither glTF morph targets nor skins (Blender's mesh-sequence cache or shape
keys, MeshLab, offline renderers). Each file holds shiwa's own evaluation of its frame, with
vertex normals.

``frame="mesh"`` (the default for a ``FaceRig``): the input file's own vertices, in its order,
units and orientation, over its own faces; an OBJ keeps the input's texture coordinates
(``vt``), materials (``usemtl``) and material libraries (``mtllib``). Each frame is then the
user's mesh, moved, ready to be loaded as a shape key onto it. Vertices that refinement added
are not in these files (the input has no place for them), so the detail of a wrinkle finer
than the input mesh shows only in ``frame="rig"``.

``frame="rig"``: the rig frame (metres, +Y up, the face toward +Z), the refined mesh (the
input's vertices first, in the input's order, then refinement's), without UVs. A bare
``RigRuntime`` has only this frame, in its own vertex order."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..errors import ExportError
from ..mesh import vertex_normals
from .samples import as_runtime, evaluate_sample, samples_from

__all__ = ["write_frames", "obj_bytes", "ply_bytes", "FORMATS"]

FORMATS = ("obj", "ply")


def obj_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None, *, uv=None,
              face_material=None, materials: tuple[str, ...] = (), libraries: tuple[str, ...] = ()) -> bytes:
    """Wavefront OBJ text: ``vertices (V, 3)``, ``faces (F, 3)`` 0-based, ``normals (V, 3)``;
    optionally corner UVs ``uv (F, 3, 2)`` (written as ``vt``, one per distinct value),
    ``face_material (F,)`` indices into the names ``materials`` (``usemtl`` before each run
    of faces; -1: none) and ``mtllib`` lines for ``libraries``."""
    # one %-format over a flat array: C-speed formatting, no per-vertex Python loop
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    parts = ["# shiwa frame\n"] + [f"mtllib {lib}\n" for lib in libraries]
    parts.append(("v %.9g %.9g %.9g\n" * len(v)) % tuple(v.ravel()))
    columns = [f]
    if uv is not None:
        table, t_index = np.unique(np.asarray(uv, dtype=np.float64).reshape(-1, 2), axis=0, return_inverse=True)
        parts.append(("vt %.9g %.9g\n" * len(table)) % tuple(table.ravel()))
        columns.append(t_index.reshape(-1, 3) + 1)
    if normals is not None:
        parts.append(("vn %.6f %.6f %.6f\n" * len(v)) % tuple(np.asarray(normals, dtype=np.float64).ravel()))
        columns.append(f)
    corner = {1: "%d", 2: "%d/%d" if uv is not None else "%d//%d", 3: "%d/%d/%d"}[len(columns)]
    row = "f " + " ".join([corner] * 3) + "\n"
    table = np.stack(columns, axis=2).reshape(len(f), -1)  # (F, 3 * len(columns)), corner by corner
    runs = [(0, len(f), -1)]
    if face_material is not None and len(materials):
        fm = np.asarray(face_material, dtype=np.int64)
        starts = np.flatnonzero(np.r_[True, fm[1:] != fm[:-1]])
        ends = np.r_[starts[1:], len(fm)]
        runs = [(int(a), int(b), int(fm[a])) for a, b in zip(starts, ends)]
    for a, b, m in runs:
        if m >= 0:
            parts.append(f"usemtl {materials[m]}\n")
        parts.append((row * (b - a)) % tuple(table[a:b].ravel()))
    return "".join(parts).encode("utf-8")


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY: float32 x y z (and nx ny nz), faces as uchar-counted int32 lists."""
    n_v, n_f = len(vertices), len(faces)
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    header = ["ply", "format binary_little_endian 1.0", "comment shiwa frame", f"element vertex {n_v}"]
    header += [f"property float {p}" for p in props]
    header += [f"element face {n_f}", "property list uchar int vertex_indices", "end_header"]
    vert = np.asarray(vertices, dtype="<f4")
    if normals is not None:
        vert = np.hstack([vert, np.asarray(normals, dtype="<f4")])
    face = np.zeros(n_f, dtype=[("n", "u1"), ("i", "<i4", 3)])
    face["n"] = 3
    face["i"] = faces
    return ("\n".join(header) + "\n").encode("ascii") + vert.tobytes() + face.tobytes()


FRAMES = ("mesh", "rig")


def write_frames(rig, frames, folder, *, fmt: str = "obj", fps: float = 30.0, normals: bool = True,
                 prefix: str = "frame", progress: bool = True, frame: str | None = None) -> list[Path]:
    """Write one mesh file per frame of ``frames`` into ``folder``; return the paths.

    rig : a FaceRig or RigRuntime
    frames : a Timeline (sampled at ``fps``), a Capture, or a list of Frames / Samples
    fmt : "obj" or "ply"
    frame : "mesh" (the input file's vertices, order, units, orientation, faces, UVs and
        materials; the default for a FaceRig) or "rig" (metres, glTF frame, the refined mesh
        in the input's order; the only one, and the default, for a bare RigRuntime)
    Files are named ``{prefix}_{i:05d}.{fmt}``, each written atomically; a tqdm bar shows progress.
    """
    if fmt not in FORMATS:
        raise ExportError(f"expected a frame format in {FORMATS}, got {fmt!r}")
    rt = as_runtime(rig)
    source = getattr(rig, "input_surface", None)
    if frame is None:
        frame = "mesh" if source is not None else "rig"
    if frame not in FRAMES:
        raise ExportError(f"expected frame in {FRAMES}, got {frame!r}")
    if frame == "mesh" and source is None:
        raise ExportError("expected a FaceRig built from a mesh for frame='mesh' (it knows the input's frame "
                          f"and faces), got {type(rig).__name__}; use frame='rig'")
    samples = samples_from(frames, fps=fps, regions=[w.name for w in rt.wrinkles])
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"expected a folder for the frames, got the file {folder}")
    extra: dict = {}
    if frame == "mesh":
        faces = source.faces
        place = rig.original_vertices
        if fmt == "obj":
            extra = {"uv": source.uv, "face_material": source.face_material,
                     "materials": tuple(m.name for m in source.materials),
                     "libraries": _relative(source.libraries, folder)}
    elif source is None:
        faces, place = np.asarray(rt.faces, dtype=np.int64), (lambda x: x)
    else:  # the refined mesh in the input's order
        faces, src = np.asarray(rig.mesh_faces, dtype=np.int64), rig.mesh_order
        place = lambda x: x[src]  # noqa: E731
    if fmt == "ply":
        extra = {}
    encode = obj_bytes if fmt == "obj" else ply_bytes
    from tqdm import tqdm

    paths = []
    for i, s in enumerate(tqdm(samples, desc=f"{fmt} frames", unit="frame", disable=not progress)):
        x = place(evaluate_sample(rt, s))
        n = vertex_normals(x, faces) if normals else None
        paths.append(write_atomic(folder / f"{prefix}_{i:05d}.{fmt}", encode(x, faces, n, **extra)))
    return paths


def _relative(libraries, folder: Path) -> tuple[str, ...]:
    """The material libraries' paths as seen from ``folder`` (so the frames find them)."""
    import os

    out = []
    for lib in libraries or ():
        try:
            out.append(Path(os.path.relpath(Path(lib).resolve(), folder.resolve())).as_posix())
        except ValueError:  # another drive
            out.append(Path(lib).resolve().as_posix())
    return tuple(out)
