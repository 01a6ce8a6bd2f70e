"""The rig's run time: what evaluating one frame needs, and the reference evaluator.

Everything here is precomputed at build time (``shiwa.rig.build.build_rig``); evaluating a
frame is sparse array arithmetic. The same data is exported to glTF (``shiwa.export.gltf``)
and evaluated again by the web viewer's shaders, so the order of operations is glTF's:

1. morph targets in the bind pose: ``x = rest + sum_m a_m * muscle_m + sum_r w_r * wrinkle_r``
   where ``a_m`` is a muscle activation and ``w_r = R(t_r; n_t)`` (eq. 6 with eq. 8) is the
   time weight of wrinkle region r at its activation ``t_r``;
2. linear blend skinning by the joints (head, jaw, eyes, eyelids): ``x' = sum_k w_k M_k x``.

Units are metres, the frame is glTF's (+Y up, the face looks toward +Z).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..blend import blend

__all__ = [
    "REGION_NAMES",
    "freeze",
    "MuscleField",
    "WrinkleField",
    "JointDrive",
    "Skeleton",
    "RigRuntime",
    "axis_angle_matrix",
    "head_rotation_matrix",
]


REGION_NAMES: tuple[str, ...] = (
    "forehead_left", "forehead_right", "glabella",
    "crows_feet_left", "crows_feet_right",
    "nasolabial_left", "nasolabial_right",
    "bunny_left", "bunny_right",
)
"""The wrinkle regions a rig may have (``shiwa.rig.wrinkles`` fits them), in their order."""


@dataclass(frozen=True, eq=False)
class MuscleField:
    """A muscle's displacement at activation 1, on the vertices it moves.

    indices : (k,) int64, sorted, unique vertex indices
    displacement : (k, 3) float64, metres
    """

    name: str
    indices: np.ndarray
    displacement: np.ndarray


@dataclass(frozen=True, eq=False)
class WrinkleField:
    """A wrinkle region: the homotopy model's node displacement transferred to vertices.

    Each vertex of the region sits in the region's chart between contour ``i`` and ``i + 1`` of
    the stack, at fraction ``v`` (METHOD.md). Its radial offsets from the region's base surface
    are ``r_i0, r_j0`` at rest (t = 0) and ``r_i1, r_j1`` at the target (t = 1). Then, for the
    shape parameter ``n_s``, the target-minus-rest displacement is (eq. 4, eq. 5)::

        D(n_s) = shift + weight * normal * ((1 - R(v; n_s)) r_i1 + R(v; n_s) r_j1 - rest_offset)

    with ``rest_offset = (1 - v) r_i0 + v r_j0`` and ``shift`` the axis-linear part (the
    contours' motion along the axis, linear in v, already multiplied by ``weight``). At time
    ``t`` (the region's activation) the displacement is ``R(t; n_t) * D(n_s)`` (eq. 6).

    indices : (k,) int64 sorted unique
    v, rest_offset, target_lo (r_i1), target_hi (r_j1), weight : (k,) float64 (offsets in m)
    normal : (k, 3) unit, the direction of radial offsets (mostly the surface normal)
    shift : (k, 3) float64 m
    drivers : muscle name -> weight; ``t = clip(sum_m weight_m * a_m, 0, 1)``
    order, n_s : the blending of eq. 5 (fold profile); order_t, n_t : of eq. 6 (timing)
    """

    name: str
    drivers: Mapping[str, float]
    indices: np.ndarray
    v: np.ndarray
    rest_offset: np.ndarray
    target_lo: np.ndarray
    target_hi: np.ndarray
    weight: np.ndarray
    normal: np.ndarray
    shift: np.ndarray
    order: int = 2
    n_s: float = 0.0
    order_t: int = 2
    n_t: float = 0.0
    _default: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_default", self.compute_displacement(self.n_s))

    def activation(self, activations: Mapping[str, float]) -> float:
        """The region's time parameter t in [0, 1] from muscle activations."""
        t = sum(w * activations.get(m, 0.0) for m, w in self.drivers.items())
        return min(max(float(t), 0.0), 1.0)

    def time_weight(self, t: float, n_t: float | None = None) -> float:
        """``R(t; n_t)`` of eq. 6, with this region's time order."""
        return blend(t, self.n_t if n_t is None else n_t, order=self.order_t)

    def compute_displacement(self, n_s: float, *, out: np.ndarray | None = None) -> np.ndarray:
        """``D(n_s)``, (k, 3) metres: the region's displacement at t = 1 (see the class)."""
        r = blend(self.v, n_s, order=self.order, check=False)
        radial = self.target_lo + r * (self.target_hi - self.target_lo) - self.rest_offset
        radial *= self.weight
        if out is None:
            out = np.empty_like(self.shift)
        np.multiply(self.normal, radial[:, None], out=out)
        out += self.shift
        return out

    def displacement(self, n_s: float | None = None) -> np.ndarray:
        """``D(n_s)``; the default ``n_s`` is cached (do not modify the returned array)."""
        if n_s is None or n_s == self.n_s:
            return self._default
        return self.compute_displacement(n_s)


@dataclass(frozen=True, eq=False)
class JointDrive:
    """An actuator rotating a joint: ``angle * activation`` radians about ``axis`` (unit,
    rig frame) through the joint's pivot."""

    actuator: str
    joint: str
    axis: np.ndarray
    angle: float


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joints and skin weights. ``names`` as in ``actuators.JOINTS``; ``parents[j]`` is the
    parent's index (-1 for the root); ``pivots (J, 3)`` the joints' rest positions (m);
    ``joints (V, 4) int64`` and ``weights (V, 4) float64`` (rows sum to 1) the skin."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    pivots: np.ndarray
    joints: np.ndarray
    weights: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)

    def joint_weights(self) -> dict[int, np.ndarray]:
        """Each non-root joint that moves any vertex -> its (V,) skin weight on every vertex."""
        out = {}
        for j, parent in enumerate(self.parents):
            if parent >= 0:
                w = np.where(self.joints == j, self.weights, 0.0).sum(axis=1)
                if np.any(w > 0):
                    out[j] = w
        return out


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about the unit ``axis`` (right-hand rule)."""
    x, y, z = np.asarray(axis, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def head_rotation_matrix(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Head rotation from yaw (about +Y), pitch (about +X), roll (about +Z), radians,
    applied as ``R = Ry(yaw) @ Rx(pitch) @ Rz(roll)``."""
    return (
        axis_angle_matrix((0.0, 1.0, 0.0), yaw)
        @ axis_angle_matrix((1.0, 0.0, 0.0), pitch)
        @ axis_angle_matrix((0.0, 0.0, 1.0), roll)
    )


@dataclass(frozen=True, eq=False)
class RigRuntime:
    """All a frame's evaluation needs. ``rest_vertices (V, 3)`` m, ``faces (F, 3)``."""

    rest_vertices: np.ndarray
    faces: np.ndarray
    muscles: tuple[MuscleField, ...]
    wrinkles: tuple[WrinkleField, ...]
    skeleton: Skeleton
    drives: tuple[JointDrive, ...]

    def __post_init__(self) -> None:
        # every array a frame reads is read-only: writing one would corrupt later frames
        # silently (a copy is what a caller who wants to edit should take)
        freeze(self.rest_vertices, self.faces, self.skeleton)
        for field in (*self.muscles, *self.wrinkles, *self.drives):
            freeze(field)

    # -- joints ---------------------------------------------------------------------------
    def local_rotations(self, activations: Mapping[str, float], head=None) -> np.ndarray:
        """(J, 3, 3) each joint's rotation about its own pivot."""
        sk = self.skeleton
        rot = np.repeat(np.eye(3)[None], len(sk.names), axis=0)
        for d in self.drives:
            a = activations.get(d.actuator, 0.0)
            if a:
                j = sk.index(d.joint)
                rot[j] = rot[j] @ axis_angle_matrix(d.axis, d.angle * a)
        if head is not None:
            rot[sk.index("head")] = head_rotation_matrix(*head) @ rot[sk.index("head")]
        return rot

    def joint_matrices(self, local: np.ndarray) -> np.ndarray:
        """(J, 4, 4) world-from-bind transforms: ``M_j = M_parent T(p_j) R_j T(-p_j)``."""
        sk = self.skeleton
        out = np.empty((len(sk.names), 4, 4))
        for j, parent in enumerate(sk.parents):
            m = np.eye(4)
            m[:3, :3] = local[j]
            m[:3, 3] = sk.pivots[j] - local[j] @ sk.pivots[j]
            out[j] = m if parent < 0 else out[parent] @ m
        return out

    # -- the frame ------------------------------------------------------------------------
    def morphed(self, activations: Mapping[str, float], *, n_s=None, n_t=None, out=None) -> np.ndarray:
        """Vertices after step 1 (muscle and wrinkle morphs), bind pose, (V, 3) m.

        ``n_s`` / ``n_t``: None (each region's default), a float for all regions, or a
        mapping region name -> value.
        """
        if out is None:
            out = self.rest_vertices.copy()
        else:
            np.copyto(out, self.rest_vertices)
        for m in self.muscles:
            a = activations.get(m.name, 0.0)
            if a:
                out[m.indices] += a * m.displacement
        for w in self.wrinkles:
            t = w.activation(activations)
            if t > 0.0:
                weight = w.time_weight(t, _pick(n_t, w.name))
                if weight:
                    out[w.indices] += weight * w.displacement(_pick(n_s, w.name))
        return out

    def skin(self, vertices: np.ndarray, matrices: np.ndarray) -> np.ndarray:
        """Step 2, in place: linear blend skinning of ``vertices`` by ``matrices (J, 4, 4)``."""
        moved = ~np.all(np.isclose(matrices, np.eye(4)[None], rtol=0.0, atol=0.0), axis=(1, 2))
        if not moved.any():
            return vertices
        sk = self.skeleton
        touched = np.isin(sk.joints, np.flatnonzero(moved)) & (sk.weights > 0)
        rows = np.flatnonzero(touched.any(axis=1))
        x = vertices[rows]
        acc = np.zeros_like(x)
        for k in range(sk.joints.shape[1]):
            m = matrices[sk.joints[rows, k]]
            w = sk.weights[rows, k][:, None]
            acc += w * (np.einsum("nij,nj->ni", m[:, :3, :3], x) + m[:, :3, 3])
        vertices[rows] = acc
        return vertices

    def evaluate(self, activations: Mapping[str, float], *, n_s=None, n_t=None, head=None, out=None) -> np.ndarray:
        """(V, 3) vertices for actuator activations (see ``actuators.ACTUATORS``).

        ``head``: optional (yaw, pitch, roll) radians, turning the head rigidly.
        """
        x = self.morphed(activations, n_s=n_s, n_t=n_t, out=out)
        return self.skin(x, self.joint_matrices(self.local_rotations(activations, head)))


def freeze(*items) -> None:
    """Mark arrays, and the array attributes of dataclasses, read-only (in place)."""
    for item in items:
        if isinstance(item, np.ndarray):
            item.flags.writeable = False
        elif hasattr(item, "__dataclass_fields__"):
            for name in item.__dataclass_fields__:
                value = getattr(item, name)
                if isinstance(value, np.ndarray):
                    value.flags.writeable = False


def _pick(value, name: str):
    if value is None or isinstance(value, (int, float)):
        return value
    return value.get(name)


