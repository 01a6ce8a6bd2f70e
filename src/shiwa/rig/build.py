"""The face rig: any mesh + landmarks -> muscles, wrinkle regions, jaw/eye/lid joints.

``build_rig(mesh, landmarks)`` brings the mesh into the rig frame (glTF: +Y up, the face
toward +Z, metres, the subject's left = +X) by the similarity its landmarks imply
(``landmarks.mesh_to_rig``), refines the wrinkle areas of a coarse mesh, fits the wrinkle
regions (``wrinkles.fit_wrinkle_regions``), places the Waters muscles (``muscles``) and the
skeleton (``skinning``), and precomputes everything a frame needs (``runtime.RigRuntime``).

At build time the vertices are reordered so every field's support is (nearly) contiguous
(``runtime.blocks.streaming_order``); ``FaceRig.evaluate`` then streams through memory. The order is
internal: ``rest_vertices``, ``faces``, ``parts`` and every field use it consistently, and
``to_mesh_frame`` / ``mesh_faces`` give results back in the input mesh's own order, units and
orientation (with the refinement's added vertices after the original ones).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from ..errors import MeshError, ShiwaError
from ..mesh import Mesh, load_mesh, vertex_normals
from ..runtime.blocks import streaming_order
from ..runtime.face_rig import FaceRig
from ..runtime.fields import MuscleField, RigRuntime, WrinkleField
from ..runtime.stream import StreamEvaluator
from .landmarks import TYPICAL_EYE_DISTANCE, Similarity, check_landmarks, load_landmarks, mesh_to_rig
from .muscles import muscle_fields
from .skinning import build_skeleton

__all__ = ["FaceRig", "build_rig", "default_rig", "assemble_rig", "QUALITY_SPACING"]

QUALITY_SPACING = {"high": 0.0012, "medium": 0.002, "low": 0.0035}
"""Target vertex spacing (m) in the wrinkle areas when refining a coarse mesh, per quality."""


# -- building ------------------------------------------------------------------------------
def build_rig(mesh, landmarks, *, quality: str = "high", refine: bool = True, units="auto",
              parts: Mapping[str, np.ndarray] | None = None, parts_from_file: bool = True,
              eye_radius: float | None = None, wrinkles: bool = True, progress: bool = False) -> FaceRig:
    """Rig a face mesh from its landmarks.

    Parameters
    ----------
    mesh : a path (OBJ, PLY, GLB/glTF, STL), a ``Mesh``, or a ``(vertices, faces)`` pair, in
        any units and orientation
    landmarks : a landmarks.json path or mapping (names -> points and/or vertex indices) in the
        mesh's frame; at least ``landmarks.REQUIRED_LANDMARKS``
    quality : "high" | "medium" | "low": vertex spacing the wrinkle areas are refined to
        (``QUALITY_SPACING``) when the mesh is coarser
    refine : refine coarse wrinkle areas (needs ``shiwa.rig.refine``)
    units : "auto" (from the landmarks), "m", "cm", "mm", "in", or metres per unit
    parts : optional name -> vertex indices of the mesh (``eyeball_*``, ``lid_upper_*``,
        ``lips_upper``, ``lips_lower``, ...); they add to, and by name replace, the parts
        found in the file
    parts_from_file : find the parts the mesh's materials and groups name (eyeballs, teeth,
        gums, lashes, the eyes' shells: ``shiwa.rig.parts``), so they move as parts do
    eye_radius : optional, mesh units

    Raises
    ------
    MeshError : non-finite vertices, face indices out of range, an empty or degenerate mesh
    LandmarkError : missing or non-finite landmarks, landmarks far from the surface, landmarks
        inconsistent with a face, or a face looking the wrong way (mirrored landmarks, faces
        wound inward)
    """
    if quality not in QUALITY_SPACING:
        raise ShiwaError(f"expected quality among {sorted(QUALITY_SPACING)}, got {quality!r}")
    m = load_mesh(mesh)
    lm = load_landmarks(landmarks, m.vertices) if not _is_point_dict(landmarks) else dict(landmarks)
    normals = vertex_normals(m.vertices, m.faces)
    lm = check_landmarks(lm, m.vertices, m.faces, normals)
    transform = mesh_to_rig(lm, units=units)
    v = transform.apply(m.vertices)
    rig_lm = {k: transform.apply(p) for k, p in lm.items()}
    radius = None if eye_radius is None else float(eye_radius) * transform.scale
    kinds = None
    if parts_from_file:
        from .parts import face_kinds

        kinds = face_kinds(len(m.faces), face_material=m.face_material, materials=m.materials,
                           face_group=m.face_group, groups=m.groups)
    return _assemble(v, m.faces, rig_lm, transform=transform, parts=_check_parts(parts, len(v)),
                     kinds=kinds, eye_radius=radius, spacing=QUALITY_SPACING[quality] if refine else None,
                     wrinkles=wrinkles, progress=progress)


def _is_point_dict(landmarks) -> bool:
    return isinstance(landmarks, Mapping) and "landmarks" not in landmarks and all(
        isinstance(p, np.ndarray) for p in landmarks.values())


def _check_parts(parts, n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, idx in (parts or {}).items():
        a = np.asarray(idx)
        if a.ndim != 1 or (a.size and not np.issubdtype(a.dtype, np.integer)):
            raise MeshError(f"expected part {name!r} as 1-D integer vertex indices, got {a.dtype} shape {a.shape}")
        if a.size and (a.min() < 0 or a.max() >= n):
            raise MeshError(f"expected part {name!r} indices in [0, {n - 1}], got [{a.min()}, {a.max()}]")
        out[name] = a.astype(np.int64)
    return out


def _median_edge(v: np.ndarray, f: np.ndarray, mask: np.ndarray | None = None) -> float:
    faces = f if mask is None else f[mask[f].any(axis=1)]
    if len(faces) == 0:
        return 0.0
    tri = v[faces]
    return float(np.median(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)))


def _assemble(vertices, faces, landmarks, *, transform, parts, eye_radius, spacing, wrinkles=True,
              progress=False, jaw_weight=None, kinds=None) -> FaceRig:
    from tqdm import tqdm

    steps = tqdm(total=4, desc="rig", disable=not progress, leave=False)
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n_mesh = len(v)
    d = float(np.linalg.norm(0.5 * (landmarks["eye_inner_left"] + landmarks["eye_outer_left"])
                             - 0.5 * (landmarks["eye_inner_right"] + landmarks["eye_outer_right"])))
    scale = d / TYPICAL_EYE_DISTANCE
    parent_map = None
    normals = vertex_normals(v, f)
    if spacing is not None and wrinkles:
        v, f, parent_map = _refine(v, f, normals, landmarks, spacing * scale, scale)
        if parent_map is not None:
            normals = vertex_normals(v, f)
            if kinds is not None:
                if parent_map.face_origin is None:
                    raise ShiwaError("expected the refinement to record each face's original face, got none")
                kinds = kinds[parent_map.face_origin]
    found = None
    if kinds is not None and (kinds >= 0).any():
        from .parts import file_parts

        found = file_parts(v, f, kinds, landmarks)
        parts = {**found.parts, **parts}
    steps.update()
    regions: tuple[WrinkleField, ...] = ()
    if wrinkles:
        from .wrinkles import fit_wrinkle_regions

        regions = fit_wrinkle_regions(v, f, normals, landmarks, scale=scale)
    steps.update()
    movable = np.ones(len(v), dtype=bool)
    for name, idx in parts.items():
        if name.startswith("eyeball") or name.startswith("teeth") or name == "tongue":
            movable[idx] = False
    if found is not None:
        movable &= ~found.not_skin
    fields = muscle_fields(v, normals, landmarks, movable=movable, scale=scale)
    if jaw_weight is not None and len(jaw_weight) != len(v):
        jaw_weight = None  # refined: the built-in weights no longer match the vertices
    skeleton, drives = build_skeleton(v, landmarks, parts=parts, eye_radius=eye_radius, jaw_weight=jaw_weight)
    if found is not None:
        from .parts import ride_on_skin, skin_regions

        skeleton, fields = ride_on_skin(found, skeleton, fields, jaw=skeleton.index("jaw"))
        regions = skin_regions(found, regions)
    steps.update()
    rig = assemble_rig(v, f, landmarks, fields, regions, skeleton, drives, parts=parts, transform=transform,
                       eye_radius=eye_radius, parent_map=parent_map, n_mesh_vertices=n_mesh)
    steps.update()
    steps.close()
    return rig


def assemble_rig(vertices, faces, landmarks, fields, regions, skeleton, drives, *, parts, transform,
                 eye_radius=None, parent_map=None, n_mesh_vertices=None) -> FaceRig:
    """A ``FaceRig`` from precomputed parts (rig frame, the mesh's vertex order): reorders the
    vertices for streaming (``runtime.blocks.streaming_order``) and permutes every part consistently."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    supports = [m.indices for m in fields] + [w.indices for w in regions]
    for j in range(1, len(skeleton.names)):
        supports.append(np.flatnonzero(((skeleton.joints == j) & (skeleton.weights > 0)).any(axis=1)))
    # order by each support grown by one ring of faces: the normals' work covers that ring
    order = streaming_order(len(v), [_grow(s, f, len(v)) for s in supports])
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    faces_r = inverse[f]
    faces_r = faces_r[np.argsort(faces_r.min(axis=1), kind="stable")]
    fields = tuple(_permute_muscle(m, inverse) for m in fields)
    regions = tuple(_permute_wrinkle(w, inverse) for w in regions)
    skeleton = replace(skeleton, joints=skeleton.joints[order], weights=skeleton.weights[order])
    runtime = RigRuntime(np.ascontiguousarray(v[order]), faces_r, fields, regions, skeleton, tuple(drives))
    pivots = skeleton.pivots
    rig_lm = dict(landmarks)
    for key, p in (("eye_center_left", pivots[skeleton.index("eye_left")]),
                   ("eye_center_right", pivots[skeleton.index("eye_right")])):
        rig_lm.setdefault(key, p.copy())
    if "jaw_hinge_left" not in rig_lm:
        from .skinning import pivots_from_landmarks

        piv = pivots_from_landmarks(landmarks)
        rig_lm["jaw_hinge_left"], rig_lm["jaw_hinge_right"] = piv["jaw_hinge_left"], piv["jaw_hinge_right"]
    radius = eye_radius if eye_radius is not None else 0.4 * float(np.linalg.norm(
        landmarks["eye_outer_left"] - landmarks["eye_inner_left"]))
    return FaceRig(runtime, rig_lm, {k: np.sort(inverse[i]) for k, i in parts.items()}, transform, order,
                   parent_map, len(v) if n_mesh_vertices is None else n_mesh_vertices, radius,
                   StreamEvaluator(runtime))


def _refine(v, f, normals, landmarks, spacing, scale):
    """Refine the wrinkle areas when they are coarser than ``spacing``; (v, f, parent_map)."""
    try:
        from .refine import refine_wrinkle_areas
        from .wrinkles import wrinkle_support
    except ImportError:
        return v, f, None
    area = wrinkle_support(v, normals, landmarks, scale=scale, margin=2 * spacing)
    if not area.any() or _median_edge(v, f, area) <= 1.5 * spacing:
        return v, f, None
    rv, rf, parent_map = refine_wrinkle_areas(v, f, landmarks, spacing=spacing, scale=scale)
    rv = np.asarray(rv, dtype=np.float64)
    if len(rv) < len(v) or not np.allclose(rv[: len(v)], v):
        raise ShiwaError("refinement must keep the mesh's vertices first, in order")
    return rv, np.asarray(rf, dtype=np.int64), parent_map


def _grow(indices: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """The vertices of the faces touching ``indices``."""
    moved = np.zeros(n, dtype=bool)
    moved[indices] = True
    ring = np.zeros(n, dtype=bool)
    ring[faces[moved[faces].any(axis=1)]] = True
    return np.flatnonzero(ring | moved)


def _permute_muscle(m: MuscleField, inverse: np.ndarray) -> MuscleField:
    idx = inverse[m.indices]
    s = np.argsort(idx)
    return MuscleField(m.name, idx[s], np.ascontiguousarray(m.displacement[s]))


def _permute_wrinkle(w: WrinkleField, inverse: np.ndarray) -> WrinkleField:
    idx = inverse[w.indices]
    s = np.argsort(idx)
    return replace(w, indices=idx[s], v=w.v[s], rest_offset=w.rest_offset[s], target_lo=w.target_lo[s],
                   target_hi=w.target_hi[s], weight=w.weight[s], normal=np.ascontiguousarray(w.normal[s]),
                   shift=np.ascontiguousarray(w.shift[s]), _default=None)


@functools.lru_cache(maxsize=3)
def default_rig(quality: str = "high") -> FaceRig:
    """The rig of the built-in head (``shiwa.head.builtin.builtin_head``), cached per quality.
    The head is already in the rig frame: its landmarks, parts and eye radius are used as
    they are, without refinement."""
    if quality not in QUALITY_SPACING:
        raise ShiwaError(f"expected quality among {sorted(QUALITY_SPACING)}, got {quality!r}")
    from ..head.builtin import builtin_head

    head = builtin_head(quality)
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in head.landmarks.items()}
    mesh = Mesh(head.vertices, head.faces)
    lm = check_landmarks(lm, mesh.vertices, mesh.faces, vertex_normals(mesh.vertices, mesh.faces))
    parts = _check_parts(getattr(head, "parts", None), len(mesh.vertices))
    return _assemble(mesh.vertices, mesh.faces, lm, transform=Similarity.identity(), parts=parts,
                     eye_radius=getattr(head, "eye_radius", None), spacing=None,
                     jaw_weight=getattr(head, "jaw_weight", None))
