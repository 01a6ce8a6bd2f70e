"""An animation as a sequence of mesh files, one per frame (Wavefront OBJ or binary PLY), for
tools that read neither glTF morph targets nor skins (Blender's mesh-sequence cache,
MeshLab, offline renderers). Each file holds shiwa's own evaluation of its frame, with
vertex normals, in the rig frame (metres, +Y up, the face toward +Z)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..errors import ExportError
from ..mesh import vertex_normals
from .samples import as_runtime, evaluate_sample, samples_from

__all__ = ["write_frames", "obj_bytes", "ply_bytes", "FORMATS"]

FORMATS = ("obj", "ply")


def obj_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    """Wavefront OBJ text: ``vertices (V, 3)`` m, ``faces (F, 3)`` 0-based, ``normals (V, 3)``."""
    # one %-format over the flat array: C-speed formatting, no per-vertex Python loop
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    parts = ["# shiwa frame\n", ("v %.9g %.9g %.9g\n" * len(v)) % tuple(v.ravel())]
    if normals is not None:
        parts.append(("vn %.6f %.6f %.6f\n" * len(v)) % tuple(np.asarray(normals, dtype=np.float64).ravel()))
        parts.append(("f %d//%d %d//%d %d//%d\n" * len(f)) % tuple(np.repeat(f, 2, axis=1).ravel()))
    else:
        parts.append(("f %d %d %d\n" * len(f)) % tuple(f.ravel()))
    return "".join(parts).encode("ascii")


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


def write_frames(rig, frames, folder, *, fmt: str = "obj", fps: float = 30.0, normals: bool = True,
                 prefix: str = "frame", progress: bool = True) -> list[Path]:
    """Write one mesh file per frame of ``frames`` into ``folder``; return the paths.

    rig : a FaceRig or RigRuntime
    frames : a Timeline (sampled at ``fps``), a Capture, or a list of Frames / Samples
    fmt : "obj" or "ply"
    Files are named ``{prefix}_{i:05d}.{fmt}``, each written atomically; a tqdm bar shows progress.
    """
    if fmt not in FORMATS:
        raise ExportError(f"expected a frame format in {FORMATS}, got {fmt!r}")
    rt = as_runtime(rig)
    samples = samples_from(frames, fps=fps)
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"expected a folder for the frames, got the file {folder}")
    encode = obj_bytes if fmt == "obj" else ply_bytes
    faces = np.asarray(rt.faces, dtype=np.int64)
    from tqdm import tqdm

    paths = []
    for i, s in enumerate(tqdm(samples, desc=f"{fmt} frames", unit="frame", disable=not progress)):
        x = evaluate_sample(rt, s)
        n = vertex_normals(x, faces) if normals else None
        paths.append(write_atomic(folder / f"{prefix}_{i:05d}.{fmt}", encode(x, faces, n)))
    return paths
