"""The rigged face at run time: a frame's controls in, vertices (and normals) out.

A ``FaceRig`` is what ``shiwa.rig.build.build_rig`` makes of a head: the precomputed fields
(``fields.RigRuntime``), the streaming evaluator over them (``stream``), and what it takes to
give results back in the user's own mesh frame and vertex order (``to_mesh_frame``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ControlError, MeshError, ShiwaError
from ..materials import Surface
from .actuators import check_activations
from .blocks import check_normals_out, rotate
from .fields import REGION_NAMES, MuscleField, RigRuntime, WrinkleField, freeze
from .stream import StreamEvaluator

if TYPE_CHECKING:
    from ..rig.landmarks import Similarity

__all__ = ["FaceRig"]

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
    surface : the look of ``faces`` (``materials.Surface``: corner UVs, per-face materials,
        in the rig's face order), or None
    input_surface : the input mesh's own faces (its vertex order) and their look, or None

    A rig may be evaluated from several threads at once: positions use per-thread scratch and
    run in parallel; normals are computed one frame at a time per rig (a lock).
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
    surface: Surface | None = None
    input_surface: Surface | None = None

    def __post_init__(self) -> None:
        # what a rig exposes is read-only (arrays and mappings): writing into it would change
        # every later frame; take a copy to edit
        object.__setattr__(self, "landmarks", MappingProxyType(dict(self.landmarks)))
        object.__setattr__(self, "parts", MappingProxyType(dict(self.parts)))
        freeze(self.order, *self.landmarks.values(), *self.parts.values(), self.stream.rest_normals,
               self.transform)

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
        return self._positions(self.activations(controls), n_s=n_s, n_t=n_t, head=head, out=out)

    def evaluate_actuators(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None) -> np.ndarray:
        """As ``evaluate``, from actuator activations (``actuators.ACTUATORS`` names, each in
        [0, 1]; anything else is a ``ControlError``)."""
        return self._positions(check_activations(activations), n_s=n_s, n_t=n_t, head=head, out=out)

    def _positions(self, activations, *, n_s, n_t, head, out) -> np.ndarray:
        n_s, n_t, head = self._check_params(n_s, n_t, head)
        x, _, _ = self.stream.positions(activations, n_s=n_s, n_t=n_t, head=head, out=self._check_out(out))
        return x

    def evaluate_with_normals(self, controls: Mapping[str, float], *, n_s=None, n_t=None, head=None,
                              out=None, out_normals=None) -> tuple[np.ndarray, np.ndarray]:
        """((V, 3) float64 vertices, (V, 3) unit vertex normals) of the deformed mesh.

        The normals are float32 (within about 1e-6 of a float64 recompute), or float64 when
        ``out_normals`` is a float64 array."""
        return self._with_normals(self.activations(controls), n_s=n_s, n_t=n_t, head=head, out=out,
                                  out_normals=out_normals)

    def evaluate_actuators_with_normals(self, activations, *, n_s=None, n_t=None, head=None, out=None, out_normals=None):
        """As ``evaluate_with_normals``, from actuator activations (checked as by
        ``evaluate_actuators``)."""
        return self._with_normals(check_activations(activations), n_s=n_s, n_t=n_t, head=head, out=out,
                                  out_normals=out_normals)

    def _with_normals(self, activations, *, n_s, n_t, head, out, out_normals):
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

    @property
    def mesh_order(self) -> np.ndarray:
        """(V,) the rig vertex of each vertex of the (refined) mesh, in the mesh's order: the
        inverse of ``order`` (``rest_vertices[mesh_order]`` lists the input's vertices first)."""
        inverse = np.empty_like(self.order)
        inverse[self.order] = np.arange(len(self.order))
        return inverse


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
        names = names | set(REGION_NAMES)  # any region the fitter knows: a rig may lack one
        unknown = sorted(set(value) - names)
        if unknown:
            raise ShiwaError(f"expected {what} keys among the wrinkle regions {sorted(names)}, got {unknown}")
        return {k: (None if x is None else one(x, f"[{k!r}]")) for k, x in value.items()}
    return one(value, "")
