"""A perspective camera framed on a mesh's bounding box, for the three standard views.

The frame is glTF's (ARCHITECTURE.md): metres, +Y up, the face looks toward +Z, the
subject's left is +X. Seen from the front (camera on +Z looking toward -Z), the subject's
left therefore lands on the *viewer's right* of the image, as when facing a person.

Views (the camera orbits the bounding box centre about +Y):

``"front"``          camera on +Z.
``"three-quarter"``  rotated 35 degrees toward the subject's left (+X): more of the left cheek.
``"side"``           rotated 90 degrees: the subject's left profile, the face toward image left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..mesh import check_vertices

__all__ = ["VIEWS", "Camera", "frame_mesh", "frame_face", "look_at", "perspective"]

#: Azimuth of each view in degrees, toward the subject's left (+X) from +Z.
VIEWS: dict[str, float] = {"front": 0.0, "three-quarter": 35.0, "side": 90.0}

#: Default vertical field of view (degrees): a modest portrait lens (about 70 mm full-frame).
DEFAULT_FOV_Y = 20.0
#: Fraction of the image the framed box may fill along its tighter axis.
DEFAULT_FILL = 0.88


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera.

    eye, target, up : (3,) float64, metres (world frame)
    fov_y : vertical field of view, degrees
    near, far : clip distances, metres
    """

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov_y: float = DEFAULT_FOV_Y
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self) -> None:
        for name in ("eye", "target", "up"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (3,) or not np.isfinite(a).all():
                raise ShiwaError(f"expected a finite (3,) camera {name}, got {a!r}")
            object.__setattr__(self, name, a)
        if not (0.0 < self.fov_y < 179.0):
            raise ShiwaError(f"expected a camera fov_y in (0, 179) degrees, got {self.fov_y}")
        if not (0.0 < self.near < self.far):
            raise ShiwaError(f"expected 0 < near < far, got near={self.near}, far={self.far}")
        forward = self.target - self.eye
        if np.linalg.norm(forward) == 0:
            raise ShiwaError("expected a camera eye distinct from its target, got the same point")
        if np.linalg.norm(np.cross(forward, self.up)) < 1e-9 * np.linalg.norm(forward) * np.linalg.norm(self.up):
            raise ShiwaError("expected a camera up vector not parallel to the view direction")

    @property
    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit (right, up, back) vectors of the camera in world coordinates."""
        back = self.eye - self.target
        back = back / np.linalg.norm(back)
        right = np.cross(self.up, back)
        right /= np.linalg.norm(right)
        return right, np.cross(back, right), back

    def view_matrix(self) -> np.ndarray:
        """(4, 4) world -> camera (OpenGL: camera looks down its -Z)."""
        return look_at(self.eye, self.target, self.up)

    def projection_matrix(self, aspect: float) -> np.ndarray:
        """(4, 4) camera -> clip space for ``aspect`` = width / height."""
        return perspective(self.fov_y, aspect, self.near, self.far)

    def project(self, points, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates of world points.

        points : (n, 3) metres;  size : (width, height) pixels.
        Returns ``xy (n, 2)`` (x to the right, y *down*, pixel centres at .5) and ``depth (n,)``
        (distance in front of the camera along its axis, metres).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        w, h = size
        cam = p @ self.view_matrix()[:3, :3].T + self.view_matrix()[:3, 3]
        depth = -cam[:, 2]
        f = 1.0 / math.tan(math.radians(self.fov_y) / 2.0)
        safe = np.where(depth > 1e-12, depth, 1e-12)
        ndc_x = f * (h / w) * cam[:, 0] / safe
        ndc_y = f * cam[:, 1] / safe
        xy = np.stack([(ndc_x + 1.0) * 0.5 * w, (1.0 - ndc_y) * 0.5 * h], axis=1)
        return xy, depth


def look_at(eye, target, up) -> np.ndarray:
    """(4, 4) view matrix with the camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    back = eye - np.asarray(target, dtype=np.float64)
    back /= np.linalg.norm(back)
    right = np.cross(np.asarray(up, dtype=np.float64), back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = right, true_up, back
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL perspective projection (fov_y in degrees)."""
    f = 1.0 / math.tan(math.radians(fov_y) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def frame_mesh(
    vertices,
    *,
    view: str = "front",
    size: tuple[int, int] = (768, 768),
    fov_y: float = DEFAULT_FOV_Y,
    fill: float = DEFAULT_FILL,
) -> Camera:
    """A camera for ``view`` that frames ``vertices`` (n, 3) metres in an image of ``size``
    (width, height): aimed at the centre of their bounding box, from the direction of ``view``.

    The distance is the smallest at which every vertex projects inside ``fill`` of the image
    (per axis), so the framing is the same for any mesh size or units.
    """
    if view not in VIEWS:
        raise ShiwaError(f"expected a view among {sorted(VIEWS)}, got {view!r}")
    if not (0.0 < fill <= 1.0):
        raise ShiwaError(f"expected fill in (0, 1], got {fill}")
    v = check_vertices(vertices)
    w, h = size
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = float(np.linalg.norm(hi - lo))
    if extent <= 0:
        raise ShiwaError("expected vertices spanning a non-zero box, got a single point")
    az = math.radians(VIEWS[view])
    back = np.array([math.sin(az), 0.0, math.cos(az)])
    up = np.array([0.0, 1.0, 0.0])
    right = np.cross(up, back)
    # fit the points themselves (tighter than the box's corners when the view is oblique)
    rel = v - centre
    cx, cy, cz = rel @ right, rel @ up, rel @ back
    tan_y = math.tan(math.radians(fov_y) / 2.0) * fill
    tan_x = tan_y * w / h
    # corner at depth (d - cz) must satisfy |cx| <= tan_x (d - cz) and |cy| <= tan_y (d - cz)
    distance = float(np.max(np.maximum(np.abs(cx) / tan_x, np.abs(cy) / tan_y) + cz))
    distance = max(distance, float(cz.max()) + 1e-3 * extent)
    near = max(1e-4 * extent, distance - float(cz.max()) - 0.5 * extent) * 0.5
    far = distance + extent * 2.0
    return Camera(eye=centre + distance * back, target=centre, up=up, fov_y=fov_y, near=near, far=far)


#: How much of the neck a face framing keeps below the chin, as a fraction of chin-to-forehead.
NECK_MARGIN = 0.25


def frame_face(
    vertices,
    landmarks,
    *,
    view: str = "front",
    size: tuple[int, int] = (768, 768),
    fov_y: float = DEFAULT_FOV_Y,
    fill: float = DEFAULT_FILL,
) -> Camera:
    """A camera framing a head: like ``frame_mesh`` but on the vertices above a little below
    the chin, so a long neck or shoulders do not shrink the face in the picture.

    landmarks : mapping with ``"chin"`` and ``"forehead_top"`` (3,) points in the frame of
    ``vertices``; without them the whole mesh is framed.
    """
    v = check_vertices(vertices)
    try:
        chin = np.asarray(landmarks["chin"], dtype=np.float64)
        top = np.asarray(landmarks["forehead_top"], dtype=np.float64)
    except (KeyError, TypeError):
        return frame_mesh(v, view=view, size=size, fov_y=fov_y, fill=fill)
    if chin.shape != (3,) or top.shape != (3,) or not (np.isfinite(chin).all() and np.isfinite(top).all()):
        raise ShiwaError(f"expected (3,) finite chin and forehead_top landmarks, got {chin!r} and {top!r}")
    height = float(top[1] - chin[1])
    if height <= 0:
        raise ShiwaError(f"expected forehead_top above the chin (+Y up), got heights {top[1]} and {chin[1]}")
    keep = v[:, 1] >= chin[1] - NECK_MARGIN * height
    if keep.sum() < 3:
        return frame_mesh(v, view=view, size=size, fov_y=fov_y, fill=fill)
    return frame_mesh(v[keep], view=view, size=size, fov_y=fov_y, fill=fill)
