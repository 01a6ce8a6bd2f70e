"""Facial landmarks: loading, validation, and the similarity transform into the rig frame.

Landmarks come in the format of ``landmarks.json`` (docs/rig.md): a mapping
``name -> {"vertex": i, "point": [x, y, z]}`` under a top-level ``"landmarks"`` key, or a flat
mapping ``name -> [x, y, z]`` / ``name -> vertex index``. A vertex index, when given, wins over
the point (it is exact on the mesh). Left and right are the subject's own.

The rig frame is glTF's: +Y up, the face looks toward +Z, metres, the subject's left = +X.
``mesh_to_rig`` derives the similarity ``x_rig = s R x_mesh + t`` from the landmarks:

- scale: the eye-centre distance (mean of each eye's corners) against the typical adult value
  (63 mm); when that lands within 30% of a common unit (m, cm, mm, inch) the unit is used, so
  real-size meshes keep their true size;
- rotation: +X along the eye line (right eye to left eye), +Y from the chin toward the forehead
  (made orthogonal to +X), +Z = X x Y, which must point where the nose points;
- translation: the point between the eyes goes to the origin (unless the mesh is already in the
  rig frame, then nothing moves).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LandmarkError

__all__ = [
    "REQUIRED_LANDMARKS",
    "OPTIONAL_LANDMARKS",
    "TYPICAL_EYE_DISTANCE",
    "Similarity",
    "load_landmarks",
    "check_landmarks",
    "mesh_to_rig",
    "eye_centres_surface",
    "eye_distance",
]

REQUIRED_LANDMARKS: tuple[str, ...] = (
    "nose_tip",
    "forehead_top",
    "glabella",
    "chin",
    "eye_outer_right",
    "eye_inner_right",
    "eye_outer_left",
    "eye_inner_left",
    "mouth_right",
    "mouth_left",
    "upper_lip",
    "lower_lip",
    "brow_inner_right",
    "brow_mid_right",
    "brow_outer_right",
    "brow_inner_left",
    "brow_mid_left",
    "brow_outer_left",
)
"""Names every landmark set must have (those of the canonical face's landmarks.json)."""

TYPICAL_EYE_DISTANCE = 0.063
"""Adult distance between the eye centres (about the interpupillary distance), metres."""

FAR_FROM_SURFACE = 0.08
"""A landmark farther than this fraction of the face height (chin to forehead top) from the
nearest mesh vertex (or than two local edge lengths, whichever is larger) is rejected."""

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_UNIT_TOLERANCE = 1.3


@dataclass(frozen=True, eq=False)
class Similarity:
    """``x_rig = scale * x_mesh @ rotation.T + translation``; ``rotation (3, 3)`` proper,
    ``scale`` metres per mesh unit, ``translation (3,)`` metres."""

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Mesh frame -> rig frame, ``(..., 3)``."""
        return self.scale * np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation

    def invert(self, points: np.ndarray) -> np.ndarray:
        """Rig frame -> mesh frame, ``(..., 3)``."""
        return (np.asarray(points, dtype=np.float64) - self.translation) @ self.rotation / self.scale

    def apply_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Directions (normals) mesh -> rig: rotation only."""
        return np.asarray(vectors, dtype=np.float64) @ self.rotation.T

    def invert_vectors(self, vectors: np.ndarray) -> np.ndarray:
        return np.asarray(vectors, dtype=np.float64) @ self.rotation

    @staticmethod
    def identity() -> "Similarity":
        return Similarity(1.0, np.eye(3), np.zeros(3))


def load_landmarks(source, vertices=None) -> dict[str, np.ndarray]:
    """Named landmark points from a path, a JSON string's parsed dict, or a mapping.

    Parameters
    ----------
    source : path to a landmarks.json, or a mapping (see the module docstring)
    vertices : optional (V, 3) mesh vertices; needed when landmarks are given as vertex indices

    Returns
    -------
    dict name -> (3,) float64 point, in the mesh's own units and frame.
    """
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.is_file():
            raise LandmarkError(f"expected a landmarks JSON file, got {str(path)!r}, which does not exist")
        from ..jsontext import parse_json, read_json_text

        source = parse_json(read_json_text(path, error=LandmarkError, what="landmarks"), str(path), error=LandmarkError)
    if not isinstance(source, Mapping):
        raise LandmarkError(f"expected landmarks as a path or a mapping, got {type(source).__name__}")
    table = source.get("landmarks", source)
    if not isinstance(table, Mapping):
        raise LandmarkError(f"expected 'landmarks' to map names to points, got {type(table).__name__}")
    verts = None if vertices is None else np.asarray(vertices, dtype=np.float64)
    out: dict[str, np.ndarray] = {}
    for name, entry in table.items():
        index = point = None
        if isinstance(entry, Mapping):
            index, point = entry.get("vertex"), entry.get("point")
            if index is None and point is None:
                raise LandmarkError(f"expected landmark {name!r} to have a 'vertex' or a 'point', got keys {sorted(entry)}")
        elif isinstance(entry, (int, np.integer)) and not isinstance(entry, bool):
            index = entry
        else:
            point = entry
        if index is not None and verts is not None:
            if not isinstance(index, (int, np.integer)) or isinstance(index, bool):
                raise LandmarkError(f"expected landmark {name!r}'s vertex to be an integer index, got {index!r}")
            if not 0 <= int(index) < len(verts):
                raise LandmarkError(
                    f"expected landmark {name!r}'s vertex index in [0, {len(verts) - 1}], got {int(index)}"
                )
            out[name] = verts[int(index)].copy()
            continue
        if point is None:
            raise LandmarkError(f"landmark {name!r} is a vertex index ({index}) but no mesh vertices were given")
        try:
            p = np.asarray(point, dtype=np.float64)
        except (TypeError, ValueError):
            raise LandmarkError(f"expected landmark {name!r} as 3 numbers, got {point!r}") from None
        if p.shape != (3,):
            raise LandmarkError(f"expected landmark {name!r} as a 3D point, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise LandmarkError(f"expected a finite point for landmark {name!r}, got {p.tolist()}")
        out[name] = p
    return out


def _eye_mid(lm, side: str) -> np.ndarray:
    return 0.5 * (lm[f"eye_inner_{side}"] + lm[f"eye_outer_{side}"])


def eye_centres_surface(landmarks: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) midpoints of each eye's corners (on the surface, not the eyeball centre)."""
    return _eye_mid(landmarks, "left"), _eye_mid(landmarks, "right")


def _frame(lm) -> tuple[np.ndarray, float]:
    """Rows +X, +Y, +Z of the rig frame in mesh coordinates, and the eye distance."""
    left, right = eye_centres_surface(lm)
    x = left - right
    eye_distance = float(np.linalg.norm(x))
    if eye_distance <= 0:
        raise LandmarkError("expected distinct left and right eyes, got both eyes at the same point")
    x /= eye_distance
    up = lm["forehead_top"] - lm["chin"]
    y = up - (up @ x) * x
    ny = float(np.linalg.norm(y))
    if ny <= 1e-6 * eye_distance:
        raise LandmarkError("expected the chin-to-forehead direction across the eye line, got it along the eye line")
    y /= ny
    z = np.cross(x, y)
    return np.stack([x, y, z]), eye_distance


def check_landmarks(landmarks: Mapping[str, np.ndarray], vertices=None, faces=None, normals=None) -> dict[str, np.ndarray]:
    """Validate landmarks (mesh frame); return a clean name -> (3,) dict.

    Checks: required names present (all missing ones listed), finite points, consistent
    geometry (eyes apart, forehead above the eyes, chin and mouth below, nose in front, left on
    the subject's left), and, with ``vertices``, every landmark near the surface. With
    ``normals`` (V, 3), the surface around the nose must face where the nose points (else the
    faces are wound inward, or the landmarks are mirrored).
    """
    if not isinstance(landmarks, Mapping):
        raise LandmarkError(f"expected a mapping of landmark names to points, got {type(landmarks).__name__}")
    missing = [n for n in REQUIRED_LANDMARKS if n not in landmarks]
    if missing:
        raise LandmarkError(f"missing required landmarks: {', '.join(missing)}")
    lm: dict[str, np.ndarray] = {}
    for name, p in landmarks.items():
        p = np.asarray(p, dtype=np.float64)
        if p.shape != (3,):
            raise LandmarkError(f"expected landmark {name!r} as a 3D point, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise LandmarkError(f"expected a finite point for landmark {name!r}, got {p.tolist()}")
        lm[name] = p
    axes, d = _frame(lm)
    local = {n: axes @ (p - 0.5 * sum(eye_centres_surface(lm))) / d for n, p in lm.items()}
    # Consistent geometry, in eye-distance units of the landmark frame.
    def need(cond: bool, what: str) -> None:
        if not cond:
            raise LandmarkError(f"inconsistent landmarks: expected {what}")

    need(local["forehead_top"][1] > 0.2, "forehead_top above the eyes")
    need(local["glabella"][1] > -0.3, "glabella near or above the eye line")
    need(local["chin"][1] < -0.8, "chin well below the eyes")
    need(local["nose_tip"][1] < 0.1, "nose tip below the eyes")
    for side, sign in (("left", 1.0), ("right", -1.0)):
        need(sign * local[f"eye_outer_{side}"][0] > sign * local[f"eye_inner_{side}"][0], f"eye_outer_{side} lateral to eye_inner_{side}")
        need(sign * local[f"mouth_{side}"][0] > 0, f"mouth_{side} on the subject's {side}")
        need(sign * local[f"brow_outer_{side}"][0] > sign * local[f"brow_inner_{side}"][0], f"brow_outer_{side} lateral to brow_inner_{side}")
        need(local[f"brow_mid_{side}"][1] > -0.1, f"brow_mid_{side} above the eye line")
    need(local["upper_lip"][1] > local["lower_lip"][1], "upper_lip above lower_lip")
    need(local["chin"][1] < local["lower_lip"][1] < local["nose_tip"][1], "nose, lips, chin in order from top to bottom")
    ratio = (local["forehead_top"][1] - local["chin"][1])
    need(1.2 < ratio < 6.0, f"face height 1.2 to 6 eye distances, got {ratio:.2f}")
    _check_optional(lm, local, need)
    nose_forward = local["nose_tip"][2] - 0.5 * (local["eye_inner_left"][2] + local["eye_inner_right"][2])
    if nose_forward <= 0:
        raise LandmarkError(
            "face looking the wrong way: the nose tip is behind the eyes in the frame of the landmarks "
            "(left and right landmarks swapped, i.e. mirrored, or a mirrored mesh)"
        )
    if vertices is not None:
        v = np.asarray(vertices, dtype=np.float64)
        from scipy.spatial import cKDTree

        tree = cKDTree(v)
        # only the face's own landmarks lie on the skin (eye centres and hinges are inside)
        names = [n for n in REQUIRED_LANDMARKS]
        pts = np.stack([lm[n] for n in names])
        dist, nearest = tree.query(pts)
        height = float(np.linalg.norm(lm["forehead_top"] - lm["chin"]))
        local_edge = _local_edge_length(v, faces, nearest)
        limit = np.maximum(FAR_FROM_SURFACE * height, 2.0 * local_edge)
        far = dist > limit
        if far.any():
            bad = ", ".join(f"{names[i]} ({dist[i] / height:.0%} of the face height)" for i in np.flatnonzero(far))
            raise LandmarkError(f"landmarks far from the mesh surface: {bad}; expected within {FAR_FROM_SURFACE:.0%}")
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64)
            forward = axes[2]
            near = tree.query_ball_point(lm["nose_tip"], r=0.35 * d)
            facing = float((n[near] @ forward).mean()) if len(near) else float(n[nearest[names.index("nose_tip")]] @ forward)
            if facing < 0:
                raise LandmarkError(
                    "face looking the wrong way: the mesh's normals at the nose point into the head "
                    "(faces wound clockwise seen from outside; flip the face winding)"
                )
    return lm


OPTIONAL_LANDMARKS: tuple[str, ...] = ("eye_center_left", "eye_center_right", "jaw_hinge_left", "jaw_hinge_right")
"""Landmarks a file may give (else the rig estimates them); checked like the required ones."""


def _check_optional(lm, local, need) -> None:
    """The optional landmarks where a face puts them (landmark frame, eye-distance units): an
    eye's centre behind its corners, within an eye's width of them; a jaw hinge on its own side,
    behind and below the outer eye corner, about where the condyle sits. A point given in other
    units than the rest (mm for a cm mesh) lands far outside these bounds."""
    for side, sign in (("left", 1.0), ("right", -1.0)):
        key = f"eye_center_{side}"
        if key in local:
            mid = 0.5 * (local[f"eye_inner_{side}"] + local[f"eye_outer_{side}"])
            width = float(np.linalg.norm(local[f"eye_outer_{side}"] - local[f"eye_inner_{side}"]))
            off = local[key] - mid
            need(float(np.linalg.norm(off)) < 1.2 * width and off[2] < 0.1 * width,
                 f"{key} behind the eye's corners, within an eye's width of them (got "
                 f"{np.linalg.norm(off) / width:.2g} eye widths away, {'in front' if off[2] >= 0.1 * width else 'behind'})")
        key = f"jaw_hinge_{side}"
        if key in local:
            p, eye = local[key], local[f"eye_outer_{side}"]
            ok = (0.3 < sign * p[0] < 1.6 and -1.2 < p[1] < 0.4 and -2.2 < p[2] - eye[2] < -0.2)
            need(ok, f"{key} on the subject's {side}, behind and below the outer eye corner, where the jaw's "
                     f"condyle sits (got x {p[0]:.2g}, y {p[1]:.2g}, z {p[2] - eye[2]:.2g} eye distances from it)")


def _local_edge_length(v: np.ndarray, faces, nearest: np.ndarray) -> np.ndarray:
    """Longest edge of the faces around each ``nearest`` vertex (0 without faces)."""
    if faces is None:
        return np.zeros(len(nearest))
    f = np.asarray(faces)
    out = np.zeros(len(nearest))
    for k, i in enumerate(nearest):
        around = f[(f == i).any(axis=1)]
        if len(around):
            tri = v[around]
            e = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
            out[k] = e.max()
    return out


def mesh_to_rig(landmarks: Mapping[str, np.ndarray], *, units="auto") -> Similarity:
    """The similarity taking the mesh (and its landmarks) into the rig frame.

    ``units``: "auto" (from the eye distance, snapped to m/cm/mm/in when within 30%), one of
    "m", "cm", "mm", "in", or a positive float (metres per mesh unit).
    """
    axes, d = _frame(landmarks)
    if isinstance(units, str):
        if units == "auto":
            scale = TYPICAL_EYE_DISTANCE / d
            for factor in _UNITS.values():
                if 1.0 / _UNIT_TOLERANCE < scale / factor < _UNIT_TOLERANCE:
                    scale = factor
                    break
        elif units in _UNITS:
            scale = _UNITS[units]
        else:
            raise LandmarkError(f"expected units 'auto', {', '.join(map(repr, _UNITS))} or metres per unit, got {units!r}")
    else:
        scale = float(units)
        if not np.isfinite(scale) or scale <= 0:
            raise LandmarkError(f"expected positive metres per mesh unit, got {units!r}")
    mid = 0.5 * sum(eye_centres_surface(landmarks))
    return Similarity(scale, axes, -scale * (axes @ mid))


def eye_distance(landmarks) -> float:
    """The distance between the eyes' middles (each midway between its corners): the face's
    unit of size for every field placed from landmarks."""
    left = 0.5 * (np.asarray(landmarks["eye_inner_left"]) + np.asarray(landmarks["eye_outer_left"]))
    right = 0.5 * (np.asarray(landmarks["eye_inner_right"]) + np.asarray(landmarks["eye_outer_right"]))
    return float(np.linalg.norm(left - right))
