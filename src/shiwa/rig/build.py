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
from ..materials import Surface
from ..mesh import Mesh, load_mesh, vertex_normals
from ..runtime.blocks import streaming_order
from ..runtime.controls import CONTROL_MAP
from ..runtime.face_rig import FaceRig
from ..runtime.fields import MuscleField, RigRuntime, WrinkleField
from ..runtime.stream import StreamEvaluator
from .landmarks import TYPICAL_EYE_DISTANCE, Similarity, check_landmarks, eye_distance, load_landmarks, mesh_to_rig
from .follow import follow_fields
from .jaw_share import mouth_part_jaw_weights
from .muscles import as_field, muscle_fields
from .quality import skin_mask
from .relax import relax_fields, relax_joint_weights
from .mouth_cover import cover_vertices, find_mouth_cover, split_bare_cover
from .skinning import build_skeleton, lip_sides, lower_lip_side

__all__ = ["FaceRig", "build_rig", "default_rig", "assemble_rig", "QUALITY_SPACING"]

QUALITY_SPACING = {"high": 0.0012, "medium": 0.002, "low": 0.0035}
"""Target vertex spacing (m) in the wrinkle areas when refining a coarse mesh, per quality."""


# -- building ------------------------------------------------------------------------------
def build_rig(mesh, landmarks=None, *, quality: str = "high", refine: bool = True, units="auto",
              parts: Mapping[str, np.ndarray] | None = None, parts_from_file: bool = True,
              eye_radius: float | None = None, wrinkles: bool = True, progress: bool = False) -> FaceRig:
    """Rig a face mesh from its landmarks.

    Parameters
    ----------
    mesh : a path (OBJ, PLY, GLB/glTF, STL), a ``Mesh``, or a ``(vertices, faces)`` pair, in
        any units and orientation
    landmarks : a landmarks.json path or mapping (names -> points and/or vertex indices) in the
        mesh's frame; at least ``landmarks.REQUIRED_LANDMARKS``. None: found by face tracking
        on renders of the mesh (``shiwa.track.placement``, the ``track`` extra), with a warning
        that says so and how to write them to a file (``shiwa landmarks``) to check and reuse
    quality : "high" | "medium" | "low": vertex spacing the wrinkle areas are refined to
        (``QUALITY_SPACING``) when the mesh is coarser
    refine : refine coarse wrinkle areas (needs ``shiwa.rig.refine``)
    units : "auto" (from the landmarks), "m", "cm", "mm", "in", or metres per unit
    parts : optional name -> vertex indices of the mesh (``eyeball_*``, ``lid_upper_*``,
        ``lips_upper``, ``teeth_lower``, ``tongue``, ...); they win over the parts the
        landmarks file's ``"parts"`` map and the file's own names give (``shiwa.rig.parts``)
    parts_from_file : find the parts the mesh's materials and groups name by the common
        patterns (eyeballs, teeth, gums, tongue, lashes, the eyes' shells), else its connected
        components, and the mouth socket by its place, so they move as parts do; a landmarks
        file's ``"parts"`` map applies either way
    eye_radius : optional, mesh units

    Raises
    ------
    MeshError : non-finite vertices, face indices out of range, an empty or degenerate mesh
    LandmarkError : missing or non-finite landmarks, landmarks far from the surface, landmarks
        inconsistent with a face, or a face looking the wrong way (mirrored landmarks, faces
        wound inward)
    NoFaceFound : landmarks None and no view of the mesh shows the tracker a face
    TrackerUnavailable : landmarks None without the ``track`` extra (the message names it)
    """
    if quality not in QUALITY_SPACING:
        raise ShiwaError(f"expected quality among {sorted(QUALITY_SPACING)}, got {quality!r}")
    m = load_mesh(mesh)
    _check_welded(m)
    if landmarks is None:
        landmarks = _tracked_landmarks(mesh, m, parts, progress)
    lm = load_landmarks(landmarks, m.vertices) if not _is_point_dict(landmarks) else dict(landmarks)
    normals = vertex_normals(m.vertices, m.faces)
    lm = check_landmarks(lm, m.vertices, m.faces, normals)
    transform = mesh_to_rig(lm, units=units)
    v = transform.apply(m.vertices)
    rig_lm = {k: transform.apply(p) for k, p in lm.items()}
    radius = None if eye_radius is None else float(eye_radius) * transform.scale
    from .parts import face_labels, load_parts_map

    parts_map = None if _is_point_dict(landmarks) else load_parts_map(landmarks)
    labels, by_index = face_labels(len(m.faces), len(v), face_material=m.face_material, materials=m.materials,
                                   face_group=m.face_group, groups=m.groups, parts_map=parts_map,
                                   patterns=parts_from_file)
    return _assemble(v, m.faces, rig_lm, transform=transform, parts={**by_index, **_check_parts(parts, len(v))},
                     labels=labels, find_parts=parts_from_file, eye_radius=radius,
                     spacing=QUALITY_SPACING[quality] if refine else None, wrinkles=wrinkles, progress=progress,
                     surface=Surface.of_mesh(m))


def _tracked_landmarks(source, m: Mesh, parts, progress: bool) -> dict[str, np.ndarray]:
    """The landmarks of a mesh given without them, by face tracking, and a warning saying so."""
    import warnings
    from pathlib import Path

    from ..track.placement import place_landmarks

    placement = place_landmarks(m, parts=_check_parts(parts, len(m.vertices)), progress=progress)
    is_path = isinstance(source, (str, Path))
    name = Path(source).name if is_path else "head.obj"
    stem = Path(name).stem
    warnings.warn(
        f"build_rig: no landmarks given; placed the 18 by face tracking on {placement.renders} renders of "
        f"{name if is_path else 'the mesh'} (front: its {placement.view} axis). To check them and reuse them, "
        f"write them to a file: shiwa landmarks {name} --out {stem}.landmarks.json --preview {stem}.landmarks.png"
        + ("" if is_path else f" (with the mesh saved as {name})"), UserWarning, stacklevel=3)
    return dict(placement.landmarks)


SOUP_FRACTION = 0.2
"""A mesh whose vertices coincide with another this often is a triangle soup, not a surface."""


def _check_welded(m: Mesh) -> None:
    """A ``MeshError`` for a triangle soup (most vertices doubled at their neighbours'
    positions): rigged, every triangle would move alone and the face would tear open."""
    from ..mesh import coincident_vertices

    n = coincident_vertices(m.vertices)
    if n > SOUP_FRACTION * len(m.vertices):
        raise MeshError(
            f"expected a welded mesh (triangles sharing their vertices), got {n:,} of {len(m.vertices):,} vertices "
            "at the position of another: a triangle soup, which would rig torn apart at every edge. Weld it first "
            "(Blender: Merge by Distance; trimesh: merge_vertices); shiwa keeps a file's own vertices and does not "
            "merge them itself (an STL, which has no shared vertices, is welded when read)")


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
              progress=False, jaw_weight=None, labels=None, find_parts=False, surface=None) -> FaceRig:
    from tqdm import tqdm

    from .parts import ROLES

    steps = tqdm(total=4, desc="rig", disable=not progress, leave=False)
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n_mesh = len(v)
    d = float(np.linalg.norm(0.5 * (landmarks["eye_inner_left"] + landmarks["eye_outer_left"])
                             - 0.5 * (landmarks["eye_inner_right"] + landmarks["eye_outer_right"])))
    scale = d / TYPICAL_EYE_DISTANCE
    found = None
    if labels is not None or any(k in ROLES for k in parts):
        from .parts import find_parts as find

        found = find(v, f, np.full(len(f), -1) if labels is None else labels, landmarks, given=parts,
                     components=find_parts, mouth_socket=find_parts)
        parts = {**parts, **found.parts}
        landmarks = dict(landmarks)
        for side, (centre, radius) in found.eyes.items():  # the eyes turn about their own centres
            landmarks.setdefault(f"eye_center_{side}", centre)
        if eye_radius is None and found.eyes:
            eye_radius = float(np.mean([r for _, r in found.eyes.values()]))
    # a sheet of triangles closing the mouth is not skin (found before refinement splits it)
    cover = _mouth_cover(v, f, landmarks, found, parts)
    parent_map = None
    normals = vertex_normals(v, f)
    if spacing is not None and wrinkles:
        skin = None if found is None else ~found.not_skin
        v0, f0 = v, f
        v, f, parent_map = _refine(v, f, normals, landmarks, spacing * scale, scale, skin=skin)
        if parent_map is not None:
            if cover is not None and parent_map.face_origin is not None:
                # the cover's faces, refined; those left with no inner point split at their centres
                from .refine import surface_normals

                cover = cover[parent_map.face_origin]
                refined = np.ones(len(f0), dtype=bool) if skin is None else skin[f0].all(axis=1)
                v, f, parent_map, cover = split_bare_cover(v, f, cover, parent_map, f0,
                                                           surface_normals(v0, f0[refined]))
            normals = vertex_normals(v, f)
    input_surface = Surface(f) if surface is None else surface
    refined_surface = input_surface if parent_map is None else input_surface.refined(
        f, parent_map.triangles, parent_map.weights, parent_map.face_origin)
    steps.update()
    regions: tuple[WrinkleField, ...] = ()
    if wrinkles:
        from .wrinkles import fit_wrinkle_regions

        regions = fit_wrinkle_regions(v, f, normals, landmarks, scale=scale)
    steps.update()
    movable = np.ones(len(v), dtype=bool)
    if found is not None:
        movable[: n_mesh] &= ~found.not_skin
    # which lip each vertex is on, by where the surface parts them
    surface_faces = _surface_faces(f, found, len(v))
    sides = lip_sides(v, surface_faces, landmarks)  # shared by the fields and the skeleton
    side = lower_lip_side(v, landmarks, surface_faces, sides=sides)
    if cover is not None:  # the vertices only the cover's faces hold
        if len(cover) == len(f):
            idx = cover_vertices(f, cover, len(v))
            if idx.size:
                parts = {**parts, "mouth_cover": idx}
    fields = muscle_fields(v, normals, landmarks, movable=movable, scale=scale, lower_lip=side)
    if jaw_weight is not None and len(jaw_weight) != len(v):
        jaw_weight = None  # refined: the built-in weights no longer match the vertices
    skeleton, drives = build_skeleton(v, landmarks, parts=parts, eye_radius=eye_radius, jaw_weight=jaw_weight,
                                      faces=surface_faces, sides=sides)
    # the jaw's and the lids' weights eased where, on this mesh, their turns fold or crease it
    skin = skin_mask(parts, len(v))
    skeleton, _ = relax_joint_weights(v, f, skeleton, drives, measured=skin, movable=movable, regions=regions)
    # the mouth's rigid parts on the skull or the jaw, spread over a seam joining the two
    share = mouth_part_jaw_weights(v, f, parts, eye_distance(landmarks))
    fields = fields + tuple(as_field(name, disp) for name, disp in follow_fields(
        v, landmarks, skeleton, drives, parts=parts, movable=movable, jaw_share=share).items())
    # each field eased where, on this mesh, it folds or creases the skin at weight 1
    fields, _ = relax_fields(v, f, fields, measured=skin, movable=movable, regions=regions, mixes=CONTROL_MAP,
                             joints=(skeleton, drives))
    if found is not None:
        from .parts import ride_on_skin, skin_regions

        found = _grown(found, len(v))
        skeleton, fields = ride_on_skin(found, skeleton, fields, jaw=skeleton.index("jaw"), jaw_share=share)
        regions = skin_regions(found, regions)
    steps.update()
    rig = assemble_rig(v, f, landmarks, fields, regions, skeleton, drives, parts=parts, transform=transform,
                       eye_radius=eye_radius, parent_map=parent_map, n_mesh_vertices=n_mesh,
                       surface=refined_surface, input_surface=input_surface)
    steps.update()
    steps.close()
    return rig


def assemble_rig(vertices, faces, landmarks, fields, regions, skeleton, drives, *, parts, transform,
                 eye_radius=None, parent_map=None, n_mesh_vertices=None, surface=None, input_surface=None) -> FaceRig:
    """A ``FaceRig`` from precomputed parts (rig frame, the mesh's vertex order): reorders the
    vertices for streaming (``runtime.blocks.streaming_order``) and permutes every part consistently.
    ``surface`` (a ``materials.Surface`` over ``faces``) follows the faces' sort; ``input_surface``
    (over the input mesh's own faces) is kept as it is."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    supports = [m.indices for m in fields] + [w.indices for w in regions]
    for j in range(1, len(skeleton.names)):
        supports.append(np.flatnonzero(((skeleton.joints == j) & (skeleton.weights > 0)).any(axis=1)))
    # order by each support grown by one ring of faces: the normals' work covers that ring
    order = streaming_order(len(v), [_grow(s, f, len(v)) for s in supports])
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    faces_r = inverse[f]
    face_sort = np.argsort(faces_r.min(axis=1), kind="stable")
    faces_r = faces_r[face_sort]
    surface = None if surface is None else surface.take(face_sort).with_faces(faces_r)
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
                   StreamEvaluator(runtime), surface, input_surface)


def _refine(v, f, normals, landmarks, spacing, scale, skin=None):
    """Refine the wrinkle areas when they are coarser than ``spacing``; (v, f, parent_map).

    skin : optional (V,) bool; only the faces all of whose vertices are skin are refined (a
        part is never split): the refined mesh is the refined skin faces, then the others as
        they were, and keeps every original vertex first, in order."""
    try:
        from .refine import ParentMap, refine_wrinkle_areas
        from .wrinkles import wrinkle_support
    except ImportError:
        return v, f, None
    area = wrinkle_support(v, normals, landmarks, scale=scale, margin=2 * spacing)
    if not area.any() or _median_edge(v, f, area) <= 1.5 * spacing:
        return v, f, None
    if skin is None or skin.all():
        rv, rf, parent_map = refine_wrinkle_areas(v, f, landmarks, spacing=spacing, scale=scale)
        rv = np.asarray(rv, dtype=np.float64)
        if len(rv) < len(v) or not np.allclose(rv[: len(v)], v):
            raise ShiwaError("refinement must keep the mesh's vertices first, in order")
        return rv, np.asarray(rf, dtype=np.int64), parent_map
    n = len(v)
    inside = skin[f].all(axis=1)
    own = np.flatnonzero(inside)
    used = np.unique(f[own])
    local = np.full(n, -1, dtype=np.int64)
    local[used] = np.arange(len(used))
    rv, rf, pm = refine_wrinkle_areas(v[used], local[f[own]], landmarks, spacing=spacing, scale=scale)
    rv = np.asarray(rv, dtype=np.float64)
    if len(rv) < len(used) or not np.allclose(rv[: len(used)], v[used]):
        raise ShiwaError("refinement must keep the mesh's vertices first, in order")
    k = len(used)
    back = np.concatenate([used, n + np.arange(len(rv) - k)])  # refined skin index -> refined mesh index
    tri = np.concatenate([np.repeat(np.arange(n)[:, None], 3, axis=1), used[pm.triangles[k:]]])
    w = np.zeros((n, 3))
    w[:, 0] = 1.0
    origin = None if pm.face_origin is None else np.concatenate([own[pm.face_origin], np.flatnonzero(~inside)])
    parent_map = ParentMap(tri, np.concatenate([w, pm.weights[k:]]), pm.smooth, origin)
    faces = np.concatenate([back[np.asarray(rf, dtype=np.int64)], f[~inside]])
    return np.concatenate([v, rv[k:]]), faces, parent_map


def _mouth_cover(v, f, landmarks, found, parts) -> np.ndarray | None:
    """(F,) bool, the faces closing the mouth (``mouth_cover.find_mouth_cover``), or None
    where the head names its cover itself or has none."""
    if "mouth_cover" in parts:
        return None
    taken = np.zeros(len(v), dtype=bool)
    for idx in parts.values():
        taken[np.asarray(idx, dtype=np.int64)] = True
    side = lower_lip_side(v, landmarks, _surface_faces(f, found, len(v)))
    cover = find_mouth_cover(v, f, landmarks, side, taken=taken)
    return cover if cover.any() else None


def _surface_faces(f: np.ndarray, found, n: int) -> np.ndarray:
    """The faces of the skin and the mouth socket (the surface the lips part over)."""
    if found is None:
        return f
    part = np.zeros(n, dtype=bool)
    for name, idx in found.parts.items():
        if name != "mouth_socket":
            part[idx] = True
    return f[~part[f].any(axis=1)]


def _grown(found, n: int):
    """``found`` (``parts.FileParts``) over a refined mesh of ``n`` vertices (the added ones
    are skin: refinement splits skin only)."""
    extra = n - len(found.anchors)
    if extra <= 0:
        return found
    return replace(found, anchors=np.concatenate([found.anchors, np.full(extra, -1, dtype=np.int64)]))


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
    they are, without refinement; its UV layout (``shiwa.head.uv``) is the rig's surface."""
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
                     jaw_weight=getattr(head, "jaw_weight", None), surface=Surface(mesh.faces, uv=head.uv))
