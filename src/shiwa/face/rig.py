"""The face rig: any mesh + landmarks -> muscles, wrinkle regions, jaw/eye/lid joints.

``build_rig(mesh, landmarks)`` brings the mesh into the rig frame (glTF: +Y up, the face
toward +Z, metres, the subject's left = +X) by the similarity its landmarks imply
(``landmarks.mesh_to_rig``), refines the wrinkle areas of a coarse mesh, fits the wrinkle
regions (``wrinkles.fit_wrinkle_regions``), places the Waters muscles (``muscles``) and the
skeleton (``skinning``), and precomputes everything a frame needs (``runtime.RigRuntime``).

At build time the vertices are reordered so every field's support is (nearly) contiguous
(``stream.streaming_order``); ``FaceRig.evaluate`` then streams through memory. The order is
internal: ``rest_vertices``, ``faces``, ``parts`` and every field use it consistently, and
``to_mesh_frame`` / ``mesh_faces`` give results back in the input mesh's own order, units and
orientation (with the refinement's added vertices after the original ones).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ControlError, LandmarkError, MeshError, ShiwaError
from ..mesh import Mesh, load_mesh, vertex_normals
from .landmarks import Similarity, check_landmarks, load_landmarks, mesh_to_rig, TYPICAL_EYE_DISTANCE
from .muscles import muscle_fields
from .runtime import MuscleField, RigRuntime, WrinkleField
from .skinning import build_skeleton
from .stream import StreamEvaluator, check_normals_out, rotate, streaming_order

__all__ = ["FaceRig", "build_rig", "default_rig", "assemble_rig", "QUALITY_SPACING"]

QUALITY_SPACING = {"high": 0.0012, "medium": 0.002, "low": 0.0035}
"""Target vertex spacing (m) in the wrinkle areas when refining a coarse mesh, per quality."""


@dataclass(frozen=True, eq=False)
class FaceRig:
    """A rigged face. Everything is in the rig frame (metres) and the rig's vertex order.

    runtime : the ``RigRuntime`` (muscle and wrinkle fields, skeleton, drives)
    landmarks : name -> (3,) point, rig frame (the input's plus estimated ``eye_center_*``,
        ``jaw_hinge_*``)
    parts : name -> vertex indices (rig order), e.g. ``eyeball_left``, ``lid_upper_left``
    transform : the similarity mesh frame -> rig frame
    order : (V,) the rig's vertex r is vertex ``order[r]`` of the (refined) mesh
    parent_map : the refinement's map (refined mesh order), or None when not refined
    n_mesh_vertices : the input mesh's vertex count (the first ones of the refined mesh)
    eye_radius : metres

    Evaluation reuses scratch buffers held by the rig: evaluate one rig from one thread at a
    time (build one rig per thread otherwise).
    """

    runtime: RigRuntime
    landmarks: Mapping[str, np.ndarray]
    parts: Mapping[str, np.ndarray]
    transform: Similarity
    order: np.ndarray
    parent_map: object
    n_mesh_vertices: int
    eye_radius: float
    stream: StreamEvaluator

    # -- data -----------------------------------------------------------------------------
    @property
    def rest_vertices(self) -> np.ndarray:
        """(V, 3) m, rig frame."""
        return self.runtime.rest_vertices

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) int64 triangles (counter-clockwise seen from outside)."""
        return self.runtime.faces

    @property
    def rest_normals(self) -> np.ndarray:
        """(V, 3) unit vertex normals of the rest mesh."""
        return self.stream.rest_normals

    @property
    def muscle_fields(self) -> tuple[MuscleField, ...]:
        return self.runtime.muscles

    @property
    def wrinkle_regions(self) -> tuple[WrinkleField, ...]:
        return self.runtime.wrinkles

    @property
    def skeleton(self):
        return self.runtime.skeleton

    @property
    def controls(self) -> tuple[str, ...]:
        """Every accepted control name (``controls.ALL_CONTROLS``)."""
        from .controls import ALL_CONTROLS

        return ALL_CONTROLS

    # -- frames ---------------------------------------------------------------------------
    def activations(self, controls: Mapping[str, float]) -> dict[str, float]:
        """Actuator activations for named controls (``controls.resolve``)."""
        from .controls import resolve

        return resolve(controls)

    def evaluate(self, controls: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None) -> np.ndarray:
        """(V, 3) vertices (m, rig frame) for control values in [0, 1].

        n_s, n_t : None (each region's default), a number for every region, or a mapping
            region name -> value (the shape and time parameters of eq. 5 and eq. 6)
        head : optional (yaw, pitch, roll) radians, turning the head about the neck
        """
        return self.evaluate_actuators(self.activations(controls), n_s=n_s, n_t=n_t, head=head, out=out)

    def evaluate_actuators(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None) -> np.ndarray:
        """As ``evaluate``, from actuator activations (``actuators.ACTUATORS``)."""
        n_s, n_t, head = self._check_params(n_s, n_t, head)
        x, _, _ = self.stream.positions(activations, n_s=n_s, n_t=n_t, head=head, out=self._check_out(out))
        return x

    def evaluate_with_normals(self, controls: Mapping[str, float], *, n_s=None, n_t=None, head=None,
                              out=None, out_normals=None) -> tuple[np.ndarray, np.ndarray]:
        """((V, 3) float64 vertices, (V, 3) unit vertex normals) of the deformed mesh.

        The normals are float32 (within about 1e-6 of a float64 recompute), or float64 when
        ``out_normals`` is a float64 array."""
        return self.evaluate_actuators_with_normals(self.activations(controls), n_s=n_s, n_t=n_t, head=head,
                                                    out=out, out_normals=out_normals)

    def evaluate_actuators_with_normals(self, activations, *, n_s=None, n_t=None, head=None, out=None, out_normals=None):
        n_s, n_t, head = self._check_params(n_s, n_t, head)
        out = self._check_out(out)
        check_normals_out(out_normals, len(self.runtime.rest_vertices))  # before any work is done
        if out is not None and out is out_normals:
            raise MeshError("expected separate arrays for out and out_normals, got the same one")
        x, touched, head_rot = self.stream.positions(activations, n_s=n_s, n_t=n_t, head=head, out=out, apply_head=False)
        normals = self.stream.normals(x, touched, out=out_normals)
        if head_rot is not None:
            self.stream.apply_head(x, head_rot)
            normals[:] = rotate(normals, head_rot)
        return x, normals

    def _check_out(self, out):
        if out is not None:
            n = len(self.runtime.rest_vertices)
            if not isinstance(out, np.ndarray) or out.shape != (n, 3) or out.dtype != np.float64 \
                    or not out.flags.c_contiguous:
                got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
                raise MeshError(f"expected out as a C-contiguous ({n}, 3) float64 array, got {got}")
        return out

    def _check_params(self, n_s, n_t, head):
        names = {w.name for w in self.runtime.wrinkles}
        n_s = _check_shape_param(n_s, "n_s", names)
        n_t = _check_shape_param(n_t, "n_t", names)
        if head is not None:
            try:
                h = np.asarray(head, dtype=np.float64)
            except (TypeError, ValueError):
                raise ControlError(f"expected head as (yaw, pitch, roll) radians, got {head!r}") from None
            if h.shape != (3,) or not np.isfinite(h).all():
                raise ControlError(f"expected head as 3 finite numbers (yaw, pitch, roll) radians, got {head!r}")
            head = tuple(float(a) for a in h)
        return n_s, n_t, head

    # -- frames of reference --------------------------------------------------------------
    @property
    def mesh_faces(self) -> np.ndarray:
        """(F, 3) faces indexing the (refined) mesh in its own vertex order."""
        return self.order[self.runtime.faces]

    def to_mesh_frame(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) rig vertices -> the input mesh's units, orientation and vertex order (the
        refined mesh's order: the input's vertices first, then those refinement added)."""
        v = _check_count(vertices, len(self.order))
        out = np.empty_like(v)
        out[self.order] = self.transform.invert(v)
        return out

    def from_mesh_frame(self, vertices: np.ndarray) -> np.ndarray:
        """The inverse of ``to_mesh_frame``: (V, 3) in the mesh's frame and order -> rig."""
        v = _check_count(vertices, len(self.order))
        return self.transform.apply(v[self.order])

    def original_vertices(self, vertices: np.ndarray) -> np.ndarray:
        """(V0, 3) the input mesh's own vertices of a rig result, in the mesh's frame."""
        return self.to_mesh_frame(vertices)[: self.n_mesh_vertices]


def _check_count(vertices, n: int) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.shape != (n, 3):
        raise MeshError(f"expected ({n}, 3) vertices of this rig, got shape {v.shape}")
    return v


def _check_shape_param(value, what: str, names: set[str]):
    def one(x, key):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
            raise ShiwaError(f"expected {what}{key} as a number >= -1, got {x!r}")
        x = float(x)
        if not np.isfinite(x) or x < -1.0:
            raise ShiwaError(f"expected {what}{key} as a finite number >= -1, got {x!r}")
        return x

    if value is None:
        return None
    if isinstance(value, Mapping):
        try:  # any region the fitter knows: a rig may lack one its mesh had no room for
            from .wrinkles import REGION_NAMES

            names = names | set(REGION_NAMES)
        except ImportError:
            pass
        unknown = sorted(set(value) - names)
        if unknown:
            raise ShiwaError(f"expected {what} keys among the wrinkle regions {sorted(names)}, got {unknown}")
        return {k: (None if x is None else one(x, f"[{k!r}]")) for k, x in value.items()}
    return one(value, "")


# -- building ------------------------------------------------------------------------------
def build_rig(mesh, landmarks, *, quality: str = "high", refine: bool = True, units="auto",
              parts: Mapping[str, np.ndarray] | None = None, eye_radius: float | None = None,
              wrinkles: bool = True, progress: bool = False) -> FaceRig:
    """Rig a face mesh from its landmarks.

    Parameters
    ----------
    mesh : a path (OBJ, PLY, GLB/glTF, STL), a ``Mesh``, or a ``(vertices, faces)`` pair, in
        any units and orientation
    landmarks : a landmarks.json path or mapping (names -> points and/or vertex indices) in the
        mesh's frame; at least ``landmarks.REQUIRED_LANDMARKS``
    quality : "high" | "medium" | "low": vertex spacing the wrinkle areas are refined to
        (``QUALITY_SPACING``) when the mesh is coarser
    refine : refine coarse wrinkle areas (needs ``shiwa.face.refine``)
    units : "auto" (from the landmarks), "m", "cm", "mm", "in", or metres per unit
    parts : optional name -> vertex indices of the mesh (``eyeball_*``, ``lid_upper_*``,
        ``lips_upper``, ``lips_lower``, ...)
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
    return _assemble(v, m.faces, rig_lm, transform=transform, parts=_check_parts(parts, len(v)),
                     eye_radius=radius, spacing=QUALITY_SPACING[quality] if refine else None,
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
              progress=False, jaw_weight=None) -> FaceRig:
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
    fields = muscle_fields(v, normals, landmarks, movable=movable, scale=scale)
    if jaw_weight is not None and len(jaw_weight) != len(v):
        jaw_weight = None  # refined: the built-in weights no longer match the vertices
    skeleton, drives = build_skeleton(v, landmarks, parts=parts, eye_radius=eye_radius, jaw_weight=jaw_weight)
    steps.update()
    rig = assemble_rig(v, f, landmarks, fields, regions, skeleton, drives, parts=parts, transform=transform,
                       eye_radius=eye_radius, parent_map=parent_map, n_mesh_vertices=n_mesh)
    steps.update()
    steps.close()
    return rig


def assemble_rig(vertices, faces, landmarks, fields, regions, skeleton, drives, *, parts, transform,
                 eye_radius=None, parent_map=None, n_mesh_vertices=None) -> FaceRig:
    """A ``FaceRig`` from precomputed parts (rig frame, the mesh's vertex order): reorders the
    vertices for streaming (``stream.streaming_order``) and permutes every part consistently."""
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
    """The rig of the built-in head (``shiwa.face.head.builtin_head``), cached per quality.
    The head is already in the rig frame: its landmarks, parts and eye radius are used as
    they are, without refinement."""
    if quality not in QUALITY_SPACING:
        raise ShiwaError(f"expected quality among {sorted(QUALITY_SPACING)}, got {quality!r}")
    from .head import builtin_head

    head = builtin_head(quality)
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in head.landmarks.items()}
    mesh = Mesh(head.vertices, head.faces)
    lm = check_landmarks(lm, mesh.vertices, mesh.faces, vertex_normals(mesh.vertices, mesh.faces))
    parts = _check_parts(getattr(head, "parts", None), len(mesh.vertices))
    return _assemble(mesh.vertices, mesh.faces, lm, transform=Similarity.identity(), parts=parts,
                     eye_radius=getattr(head, "eye_radius", None), spacing=None,
                     jaw_weight=getattr(head, "jaw_weight", None))
