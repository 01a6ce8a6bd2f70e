"""The 18 named landmarks of a head mesh, found by face tracking on renders of it.

``place_landmarks(mesh)`` renders the mesh offscreen, finds the face in the render with the
face tracker (``shiwa.track.tracker``), and casts the tracked points of the named landmarks back
onto the mesh's skin (``shiwa.track.cast``): no clicks.

1. **Which way is front.** The mesh is rendered from each of its six axis directions, +Z first
   (glTF's forward), then -Z, +Y, -Y, +X, -X, the image's up being +Y (+Z when looking along Y);
   a face the wrong way up in the picture is tried at the picture's four quarter turns. Every
   view where the tracker finds a face has its landmarks cast onto the mesh; a view is kept when
   they make a face (``rig.landmarks.check_landmarks``) and at least 16 of the 18 rays meet the
   mesh, and of those the one whose landmarks are the most mirror-symmetric (the pairs reflected
   across the face's midplane, in eye distances) wins. No view with a face:
   ``NoFaceFound``, listing what each view gave.
2. **Frontally, upright, many times.** From the first estimate's own frame (eye line, chin to
   forehead, the face's forward) the face is rendered again: centred, upright, straight on, the
   face filling about half the picture, and from four views a few degrees off (left, right, up,
   down). Each render is tracked as it is and mirrored (left and right swapped back, so the
   tracker's leanings to one side cancel) and cast; a landmark is the median of its casts, put
   back onto the skin. When those landmarks give the face a frame more than
   ``REFRAME_DEGREES`` from the one the views were made in (a head off its axes, seen
   obliquely by its axis view), the frontal views are made again in the new frame. The tracker's own depth (``z``) is never used: the ray cast gives depth.
3. **Skin, not parts.** The mesh's materials and groups name its parts (``rig.parts``:
   eyeballs, lashes, the eyes' shells, teeth; or ``parts=`` by vertex index). A ray whose first
   hit is on a part gives the skin point nearest that hit.
4. **forehead_top by its definition.** A bare forehead shows the tracker nothing where
   ``forehead_top`` is (its point there is a guess from a face's proportions, 5-9 mm low on
   shiwa's test heads); it is placed as the landmark files define it: on the face's midline,
   half an eye distance above the middle of the brows (``FOREHEAD_ABOVE_BROWS``), where a ray
   straight on meets the skin.
5. **The chin by its definition.** The tracker's chin point comes from the face's outline and
   lands on the front of an untextured chin; the chin is taken down the midline where the skin
   turns to face ``CHIN_FACING_DEG`` below forward, or the curve's lowest point where the skin
   ends first (``_chin``).
6. **The inner brows on the brow ridge.** The tracker reads brows from how they look, so an
   untextured head's come out low; the inner brows are moved up or down the face to the ridge's
   crest, the most forward skin within a tenth of an eye distance (``_onto_brow_ridge``).

Any units and orientation: the views are framed on the mesh's bounding box and then on the
face, so a head in millimetres, metres or centimetres, Z-up or Y-forward, is found the same.
The 18 names are all on the front of the face (none at the ears or under the chin), so the
frontal views see them all.

Which tracked point is which landmark: the tracker's first 468 points are in the vertex order of
MediaPipe's canonical face mesh (``mediapipe/modules/face_geometry/data/canonical_face_model.obj``,
Apache License 2.0); ``TRACKED_POINTS`` names the indices of that order the 18 landmarks are at
(indices only; no data of the mesh is copied).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import LandmarkError, ShiwaError
from ..render.camera import DEFAULT_FOV_Y, Camera, frame_mesh
from ..rig.landmarks import REQUIRED_LANDMARKS, check_landmarks, eye_distance, mesh_to_rig
from .cast import Skin, cast

__all__ = ["TRACKED_POINTS", "NoFaceFound", "Placement", "ViewTried", "place_landmarks", "skin_faces",
           "AXIS_VIEWS", "JITTER_DEGREES"]

TRACKED_POINTS: dict[str, int] = {
    "nose_tip": 4,
    "forehead_top": 10,
    "glabella": 168,
    "chin": 152,
    "eye_outer_right": 33,
    "eye_inner_right": 133,
    "eye_outer_left": 263,
    "eye_inner_left": 362,
    "mouth_right": 61,
    "mouth_left": 291,
    "upper_lip": 0,
    "lower_lip": 17,
    "brow_inner_right": 107,
    "brow_mid_right": 105,
    "brow_outer_right": 70,
    "brow_inner_left": 336,
    "brow_mid_left": 334,
    "brow_outer_left": 300,
}
"""Landmark name -> index of the tracked point (MediaPipe's canonical face vertex order; the
subject's own left and right)."""

# (label, forward axis, image-up axis): the directions tried, in order
AXIS_VIEWS: tuple[tuple[str, tuple[int, int, int], tuple[int, int, int]], ...] = (
    ("+Z", (0, 0, 1), (0, 1, 0)),
    ("-Z", (0, 0, -1), (0, 1, 0)),
    ("+Y", (0, 1, 0), (0, 0, 1)),
    ("-Y", (0, -1, 0), (0, 0, 1)),
    ("+X", (1, 0, 0), (0, 1, 0)),
    ("-X", (-1, 0, 0), (0, 1, 0)),
)
"""The views tried for "front": the mesh axis the face would look along, and the axis shown up."""

JITTER_DEGREES = 4.0
"""How far off straight-on the extra frontal views turn (yaw left and right, pitch up and down)."""

JITTER_VIEWS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (JITTER_DEGREES, 0.0), (-JITTER_DEGREES, 0.0),
                                                (0.0, JITTER_DEGREES), (0.0, -JITTER_DEGREES))
"""(yaw, pitch) in degrees of the frontal views, straight on first."""

REFRAME_DEGREES = 3.0
"""When the frontal views' landmarks give the face a frame turned more than this from the one
they were rendered in (a head off its axes: the axis view saw it obliquely), the frontal views
are made again in the new frame."""

MAX_PASSES = 3
"""The most rounds of frontal views."""

MIN_HITS = 16
"""A view is kept when at least this many of the 18 landmark rays meet the mesh."""

FACE_FILL = 0.5
"""The fraction of the picture's height the face (chin to forehead top) fills in the frontal views."""

SEARCH_SIZE = 512
"""Pixels (square) of the renders that look for the face."""


class NoFaceFound(ShiwaError):
    """The tracker found no face in any view of the mesh."""


@dataclass(frozen=True)
class ViewTried:
    """What one axis view gave: ``label`` (+Z, ...), ``turn`` (quarter turns of the picture the
    face was found at, or None: no face), ``asymmetry`` (eye distances; None without a face)
    and ``note`` (why it was not kept, or "")."""

    label: str
    turn: int | None
    asymmetry: float | None
    note: str = ""


@dataclass(frozen=True, eq=False)
class Placement:
    """Landmarks found on a mesh.

    landmarks : name -> (3,) float64 point on the skin, the mesh's own units and frame
    spread : name -> the largest distance of one frontal view's cast from the landmark, mesh units
    view : the axis view that found the face (``AXIS_VIEWS`` label)
    image : (H, W, 3) uint8, the straight-on render the landmarks were tracked in
    pixels : name -> (2,) the landmark's tracked point in ``image`` (x right, y down; for
        ``forehead_top`` the tracker's own point, which the landmark does not use)
    camera : the camera of ``image``; ``frame`` : (3, 3) rotation mesh -> the face's frame
    views : every axis view tried, in order
    renders : how many renders were tracked
    """

    landmarks: dict[str, np.ndarray]
    spread: dict[str, float]
    view: str
    image: np.ndarray
    pixels: dict[str, np.ndarray]
    camera: Camera
    views: tuple[ViewTried, ...]
    renders: int
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def eye_distance(self) -> float:
        """Distance between the eye centres (each eye's corners' mean), mesh units."""
        lm = self.landmarks
        return float(np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                                    - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"])))

    def as_json(self, *, mesh_name: str | None = None) -> dict:
        """The landmarks file's content (``docs/formats.md``): points, no vertex indices."""
        out = {}
        if mesh_name:
            out["mesh"] = mesh_name
        out["source"] = (f"placed by face tracking on {self.renders} renders of the mesh (front: its {self.view} "
                         "axis); points are on the skin, in the mesh's units and frame")
        out["view"] = self.view
        out["left_right"] = "'left' and 'right' are the subject's own"
        out["landmarks"] = {n: {"point": [round(float(c), 6) for c in self.landmarks[n]]} for n in REQUIRED_LANDMARKS}
        return out


def skin_faces(mesh, parts: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """(F,) bool: the faces of the skin, every vertex outside the parts (``rig.parts``) the
    file's materials and groups name, and outside ``parts`` (role -> vertex indices)."""
    from ..rig.parts import ROLES, face_labels

    labels, _ = face_labels(len(mesh.faces), len(mesh.vertices), face_material=mesh.face_material,
                            materials=mesh.materials, face_group=mesh.face_group, groups=mesh.groups)
    skin = labels < 0
    if parts:
        part = np.zeros(len(mesh.vertices), dtype=bool)
        for name, idx in parts.items():
            if name in ROLES:
                part[np.asarray(idx, dtype=np.int64)] = True
        skin &= ~part[mesh.faces].any(axis=1)
    return skin


class _Scene:
    """One mesh, rendered and cast from any camera: its look, its skin, its normals."""

    def __init__(self, mesh, skin: np.ndarray, colors=None):
        from ..materials import Surface
        from ..mesh import vertex_normals

        self.v = mesh.vertices
        self.f = mesh.faces
        self.skin = skin
        self.skin_surface = Skin(self.v, self.f, skin) if skin.any() else None
        self.colors = colors
        self.surface = Surface.of_mesh(mesh)
        self.normals = vertex_normals(self.v, self.f)
        lo, hi = self.v.min(axis=0), self.v.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        self.extent = float(np.linalg.norm(hi - lo))

    def render(self, camera: Camera, size: tuple[int, int]) -> np.ndarray:
        from ..render.offscreen import render

        return render(self.v, self.f, self.normals, camera=camera, size=size, surface=self.surface,
                      colors=self.colors)

    def cast_landmarks(self, camera: Camera, pixels: np.ndarray, size) -> tuple[np.ndarray, np.ndarray]:
        """((18, 3) points on the skin, (18,) bool hit) of the named landmarks' pixels."""
        hits = cast(self.v, self.f, camera, pixels, size)
        points = hits.points.copy()
        on_part = hits.hit & ~self.skin[np.maximum(hits.faces, 0)]
        if on_part.any():
            points[on_part] = self.skin_surface.closest(points[on_part])
        return points, hits.hit


def _turned_back(points: np.ndarray, turns: int, size: tuple[int, int]) -> np.ndarray:
    """Points found in ``np.rot90(image, turns)`` in the coordinates of ``image`` (size w, h)."""
    p = np.asarray(points, dtype=np.float64)[:, :2].copy()
    w, h = size
    for k in reversed(range(turns % 4)):
        # undo the turn of the image turned k times (its width w for even k, else h): a turn
        # counter-clockwise takes (x, y) to (y, width - x)
        width = w if k % 2 == 0 else h
        p = np.stack([width - p[:, 1], p[:, 0]], axis=1)
    return p


def _track(tracker, image: np.ndarray, turns=(0, 1, 3, 2)) -> tuple[np.ndarray | None, int | None]:
    """The named landmarks' pixels (18, 2) in ``image`` (trying the given quarter turns), and the
    turn it was found at; (None, None) without a face."""
    h, w = image.shape[:2]
    idx = np.array([TRACKED_POINTS[n] for n in REQUIRED_LANDMARKS])
    for k in turns:
        found = tracker.track(np.ascontiguousarray(np.rot90(image, k)))
        if found is not None:
            return _turned_back(found.points[idx], k, (w, h)), k
    return None, None


MIRROR = True
"""Also track each frontal render mirrored (left and right swapped back): the tracker's own
leanings to one side cancel."""

_SWAPPED = [REQUIRED_LANDMARKS.index(n.replace("_left", "_R").replace("_right", "_left").replace("_R", "_right"))
            for n in REQUIRED_LANDMARKS]


def _track_mirrored(tracker, image: np.ndarray) -> np.ndarray | None:
    """The named landmarks' pixels (18, 2) in ``image`` found in its mirror image: the mirror's
    subject's left is the image's right, so each name takes its twin's point, mirrored back."""
    w = image.shape[1]
    pixels, _ = _track(tracker, np.ascontiguousarray(image[:, ::-1]), turns=(0,))
    if pixels is None:
        return None
    out = pixels[_SWAPPED].copy()
    out[:, 0] = w - out[:, 0]
    return out


def _asymmetry(lm: Mapping[str, np.ndarray]) -> float:
    """RMS distance, in eye distances, between each left landmark and its right twin reflected
    across the face's midplane (through the eyes' midpoint, normal to the eye line), with the
    midline landmarks' distances from that plane."""
    axes = mesh_to_rig(lm, units=1.0).rotation
    mid = 0.5 * (0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"]) + 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"]))
    d = float(np.linalg.norm(0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
                             - 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"])))
    local = {n: axes @ (p - mid) / d for n, p in lm.items()}
    err = []
    for n in REQUIRED_LANDMARKS:
        if n.endswith("_left"):
            a, b = local[n], local[n[: -len("left")] + "right"] * (-1.0, 1.0, 1.0)
            err.append(float(np.sum((a - b) ** 2)))
        elif not n.endswith("_right"):
            err.append(float(local[n][0] ** 2))
    return math.sqrt(sum(err) / len(err))


def _axis_camera(scene: _Scene, forward, up, size) -> Camera:
    """A camera looking at the mesh from its ``forward`` axis with ``up`` shown up."""
    back = np.asarray(forward, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64)
    right = np.cross(up, back)
    rot = np.stack([right, up, back])  # mesh -> view frame rows
    local = frame_mesh((scene.v - scene.centre) @ rot.T, view="front", size=size)
    eye = scene.centre + local.eye @ rot
    return Camera(eye=eye, target=scene.centre + local.target @ rot, up=up, fov_y=local.fov_y,
                  near=local.near, far=local.far)


def _face_camera(scene: _Scene, lm: Mapping[str, np.ndarray], axes: np.ndarray, size, *, yaw=0.0, pitch=0.0) -> Camera:
    """A camera straight on the face of ``lm`` (its frame ``axes`` rows x, y, z in mesh
    coordinates), turned by ``yaw`` and ``pitch`` (degrees) about the face's centre."""
    x, y, z = axes
    centre = (lm["forehead_top"] + lm["chin"] + 0.5 * (lm["eye_outer_left"] + lm["eye_outer_right"])) / 3.0
    height = float(np.linalg.norm(lm["forehead_top"] - lm["chin"]))
    a, b = math.radians(yaw), math.radians(pitch)
    back = math.cos(b) * (math.cos(a) * z + math.sin(a) * x) + math.sin(b) * y
    distance = 0.5 * height / FACE_FILL / math.tan(math.radians(DEFAULT_FOV_Y) / 2.0)
    eye = centre + distance * back
    nearest = float(np.min(np.linalg.norm(scene.v - eye, axis=1)))
    near = max(1e-6 * scene.extent, 0.5 * nearest)
    return Camera(eye=eye, target=centre, up=y, fov_y=DEFAULT_FOV_Y, near=near, far=distance + 2.0 * scene.extent)


def _as_dict(points: np.ndarray) -> dict[str, np.ndarray]:
    return {n: points[i] for i, n in enumerate(REQUIRED_LANDMARKS)}


def place_landmarks(mesh, *, parts: Mapping[str, np.ndarray] | None = None, colors=None, size: int = 512,
                    jitter: bool = True, progress: bool = False) -> Placement:
    """The 18 named landmarks of a head mesh, by face tracking on its renders (module docstring).

    mesh : a path (OBJ, PLY, GLB/glTF, STL), a ``shiwa.mesh.Mesh`` or ``(vertices, faces)``, any
        units and orientation
    parts : optional role -> vertex indices of parts that are not skin (``rig.parts.ROLES``),
        besides those the file's materials and groups name
    colors : optional (V, 3) albedo in [0, 1] for the renders (else the file's materials, or skin)
    size : pixels (square) of the frontal renders
    jitter : also track four views a few degrees off straight-on (each render is tracked as it
        is and mirrored) and take the median

    Raises ``NoFaceFound`` when no view shows a face, ``TrackerUnavailable`` without the
    ``track`` extra, ``MeshError`` for a mesh that is not one.
    """
    from tqdm import tqdm

    from ..mesh import load_mesh
    from .tracker import FaceTracker

    m = load_mesh(mesh)
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 128 <= size <= 4096:
        raise ShiwaError(f"expected size as an integer number of pixels in [128, 4096], got {size!r}")
    scene = _Scene(m, skin_faces(m, parts), colors)
    if not scene.skin.any():
        raise ShiwaError("expected a mesh with skin to place landmarks on, got every face in a part (eyes, teeth, ...)")
    offsets = JITTER_VIEWS if jitter else JITTER_VIEWS[:1]
    bar = tqdm(total=len(AXIS_VIEWS) + len(offsets), desc="landmarks", disable=not progress, leave=False)
    search = (SEARCH_SIZE, SEARCH_SIZE)
    tried: list[ViewTried] = []
    best = None
    renders = 0
    with FaceTracker(video=False, iris=False) as tracker:
        for label, forward, up in AXIS_VIEWS:
            camera = _axis_camera(scene, forward, up, search)
            image = scene.render(camera, search)
            renders += 1
            pixels, turn = _track(tracker, image)
            bar.update()
            if pixels is None:
                tried.append(ViewTried(label, None, None, "no face"))
                continue
            points, hit = scene.cast_landmarks(camera, pixels, search)
            if hit.sum() < MIN_HITS:
                tried.append(ViewTried(label, turn, None, f"only {int(hit.sum())} of 18 rays meet the mesh"))
                continue
            for i in np.flatnonzero(~hit):  # a point just past the silhouette
                points[i] = _nearest_along_ray(scene, camera, pixels[i], search, points[hit])
            lm = _as_dict(points)
            try:
                check_landmarks(lm)
            except LandmarkError as exc:
                tried.append(ViewTried(label, turn, None, f"not a face: {exc}"))
                continue
            asym = _asymmetry(lm)
            tried.append(ViewTried(label, turn, asym))
            if best is None or asym < best[1]:
                best = (label, asym, lm)
        bar.update(len(AXIS_VIEWS) - len(tried))
        if best is None:
            bar.close()
            said = "; ".join(f"{t.label}: {t.note}" for t in tried)
            raise NoFaceFound(f"expected a face in one of the mesh's six axis views, got none ({said})")
        label, _, lm = best
        full = (int(size), int(size))
        axes = mesh_to_rig(lm, units=1.0).rotation
        previous: tuple[list, tuple | None] = ([], None)
        for round_ in range(MAX_PASSES):
            if round_:
                bar.total += len(offsets)
                bar.refresh()
            casts, first = [], None
            for yaw, pitch in offsets:
                camera = _face_camera(scene, lm, axes, full, yaw=yaw, pitch=pitch)
                image = scene.render(camera, full)
                renders += 1
                bar.update()
                for mirrored in (False, True) if MIRROR else (False,):
                    pixels = _track_mirrored(tracker, image) if mirrored else _track(tracker, image, turns=(0,))[0]
                    if pixels is None:
                        continue
                    points, hit = scene.cast_landmarks(camera, pixels, full)
                    if hit.sum() < MIN_HITS:
                        continue
                    for i in np.flatnonzero(~hit):
                        points[i] = _nearest_along_ray(scene, camera, pixels[i], full, points[hit])
                    casts.append(points)
                    if first is None and (yaw, pitch) == (0.0, 0.0) and not mirrored:
                        first = (image, pixels, camera)
            if not casts:  # this round lost the face: keep the last round's
                casts, first = previous
                break
            previous = casts, first
            lm = _as_dict(np.median(np.stack(casts), axis=0))
            moved, axes = axes, mesh_to_rig(lm, units=1.0).rotation
            if _angle(moved, axes) <= REFRAME_DEGREES:
                break
        bar.close()
    if not casts:
        raise NoFaceFound(f"expected the face found in the mesh's {label} view in the frontal views of it too, "
                          f"got no face in any of the {len(offsets)}")
    stack = np.stack(casts)
    median = scene.skin_surface.closest(np.median(stack, axis=0))
    spread = np.linalg.norm(stack - median[None], axis=2).max(axis=0)
    if first is None:  # the straight-on view lost the face: show it with the landmarks projected
        camera = _face_camera(scene, lm, axes, full)
        image = scene.render(camera, full)
        first = (image, camera.project(median, full)[0], camera)
    image, pixels, camera = first
    found = _as_dict(median)
    found = _onto_brow_ridge(scene, found, axes, camera, full)
    found["chin"] = _chin(scene, found, axes, camera, full)
    found["forehead_top"] = _forehead_top(scene, found, camera, full)
    spreads = {n: float(spread[i]) for i, n in enumerate(REQUIRED_LANDMARKS)}
    spreads["forehead_top"] = max(spreads["brow_mid_left"], spreads["brow_mid_right"])  # placed from them
    return Placement(found, spreads, label, image,
                     {n: pixels[i] for i, n in enumerate(REQUIRED_LANDMARKS)}, camera, tuple(tried), renders,
                     mesh_to_rig(found, units=1.0).rotation)


RIDGE_BROWS = ("brow_inner_left", "brow_inner_right")
"""The found landmarks moved onto the brow ridge's crest (``_onto_brow_ridge``)."""
BROW_RIDGE_REACH = 0.1
"""How far (eye distances) up and down the face the crest is looked for."""
_RIDGE_SAMPLES = 21


def _onto_brow_ridge(scene: _Scene, lm: Mapping[str, np.ndarray], axes: np.ndarray, camera: Camera,
                     size) -> dict[str, np.ndarray]:
    """``lm`` with each ``RIDGE_BROWS`` landmark moved along the face's up axis (``axes[1]``),
    within ``BROW_RIDGE_REACH`` eye distances, to the most forward point of the skin there
    (along ``axes[2]``), seen by rays from ``camera``; kept where the most forward point is the
    end of the reach (no crest within it) or the rays miss.

    The tracker finds the brows from how they look: on an untextured head it reads them low
    (the ICT head's by 3-6 mm). The inner brow's hand-made landmark lies on the ridge's crest on
    every head measured (the built-in head, the canonical face, ICT: the crest's height within
    1.3 mm of it); the middle and outer brows' do not (0-2.5 and -6 to +2.5 mm from it), and
    moved there ICT's middle brows went from 5.7 to 8 mm off, so they stay as found."""
    d = eye_distance(lm)
    up, forward = axes[1], axes[2]
    heights = np.linspace(-BROW_RIDGE_REACH, BROW_RIDGE_REACH, _RIDGE_SAMPLES) * d
    out = dict(lm)
    for name in RIDGE_BROWS:
        line = np.asarray(lm[name])[None] + heights[:, None] * up[None]
        points, hit = scene.cast_landmarks(camera, camera.project(line, size)[0], size)
        points = points[hit]
        if len(points) < 5:
            continue
        k = int(np.argmax(points @ forward))
        if 0 < k < len(points) - 1:
            out[name] = points[k]
    return out


CHIN_FACING_DEG = 50.0
"""The chin landmark is the point of the chin's curve, on the midline, whose skin faces this many
degrees below the face's forward direction (the hand-made chins face 40, 43 and 53 degrees down
on the built-in head, the canonical face and ICT; at 45 ICT's found chin was 3.0 mm off, at 50
1.5 mm, the built-in head's 1.2-1.3 either way)."""
CHIN_REACH = (0.1, 0.35)
"""How far (eye distances) above and below the found chin its curve is followed."""
_CHIN_SAMPLES = 46


def _chin(scene: _Scene, lm: Mapping[str, np.ndarray], axes: np.ndarray, camera: Camera, size) -> np.ndarray:
    """The chin by its definition: down the face's midline from ``CHIN_REACH[0]`` eye distances
    above the found chin to ``CHIN_REACH[1]`` below, cast from ``camera``, the first point where
    the skin (its normal interpolated from the vertices' over the triangle hit) faces
    ``CHIN_FACING_DEG`` below forward, interpolated between the two casts either side. Where
    the skin ends first (a face mesh cut off under the chin) or the rays leave it (passing the
    chin onto the neck, a jump back), the lowest point of the curve seen, if it is below the
    found chin; else the found chin.

    The tracker places its chin point from the face's outline; on an untextured head it lands on
    the front of the chin: 6 mm above and 6 mm ahead of the hand-made chin on the canonical face."""
    d = eye_distance(lm)
    x, up, forward = axes
    chin = np.asarray(lm["chin"], dtype=np.float64)
    mid = 0.5 * (np.asarray(lm["eye_inner_left"]) + np.asarray(lm["eye_inner_right"]))
    start = chin + float((mid - chin) @ x) * x  # onto the midline
    heights = np.linspace(CHIN_REACH[0], -CHIN_REACH[1], _CHIN_SAMPLES) * d
    line = start[None] + heights[:, None] * up[None]
    hits = cast(scene.v, scene.f, camera, camera.project(line, size)[0], size, face_mask=scene.skin)
    step = float(heights[0] - heights[1])
    last = None  # (angle below forward, point) of the previous cast on the curve
    for k in range(len(line)):
        if not hits.hit[k]:
            break
        p = hits.points[k]
        if last is not None:
            move = p - last[1]
            if float(move @ up) >= 0 or float(np.linalg.norm(move)) > 4 * step:  # off the chin's curve
                break
        tri = scene.f[hits.faces[k]]
        corners = scene.v[tri]
        # barycentric weights of the hit in its triangle, for the interpolated normal
        e1, e2, r = corners[1] - corners[0], corners[2] - corners[0], p - corners[0]
        g = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
        try:
            b1, b2 = np.linalg.solve(g, np.array([r @ e1, r @ e2]))
        except np.linalg.LinAlgError:
            b1 = b2 = 1.0 / 3.0
        n = (1.0 - b1 - b2) * scene.normals[tri[0]] + b1 * scene.normals[tri[1]] + b2 * scene.normals[tri[2]]
        angle = math.degrees(math.atan2(-float(n @ up), float(n @ forward)))
        if angle >= CHIN_FACING_DEG:
            if last is None:
                return chin  # already facing that far down above the found chin: no turn within reach
            a0, p0 = last
            t = (CHIN_FACING_DEG - a0) / max(angle - a0, 1e-9)
            return scene.skin_surface.closest(((1 - t) * p0 + t * p)[None])[0]
        last = (angle, p)
    if last is not None and float((last[1] - chin) @ up) < 0:
        return last[1]
    return chin


FOREHEAD_ABOVE_BROWS = 0.5
"""``forehead_top`` lies on the midline this many eye distances above the brows' middle points."""


def _forehead_top(scene: _Scene, lm: Mapping[str, np.ndarray], camera: Camera, size) -> np.ndarray:
    """The skin point on the face's midline ``FOREHEAD_ABOVE_BROWS`` eye distances above the
    mean height of ``brow_mid_*`` (the landmark files' definition of ``forehead_top``), cast from
    ``camera``: the forehead shows no feature there for the tracker to find."""
    t = mesh_to_rig(lm, units=1.0)
    x, y, z = t.rotation
    left = 0.5 * (lm["eye_inner_left"] + lm["eye_outer_left"])
    right = 0.5 * (lm["eye_inner_right"] + lm["eye_outer_right"])
    mid, d = 0.5 * (left + right), float(np.linalg.norm(left - right))
    brows = 0.5 * (lm["brow_mid_left"] + lm["brow_mid_right"])
    height = float((brows - mid) @ y) + FOREHEAD_ABOVE_BROWS * d
    front = float((lm["glabella"] - mid) @ z)
    target = mid + height * y + front * z
    pixel, _ = camera.project(target[None], size)
    hit = cast(scene.v, scene.f, camera, pixel, size, face_mask=scene.skin)
    if not hit.hit[0]:
        return scene.skin_surface.closest(target[None])[0]
    return hit.points[0]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle in degrees of the rotation between two frames (rows x, y, z)."""
    c = (float(np.trace(a @ b.T)) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _nearest_along_ray(scene: _Scene, camera: Camera, pixel, size, others: np.ndarray) -> np.ndarray:
    """For a ray that misses the mesh (a point tracked just past the silhouette): the skin
    point nearest the ray at the depth of the other landmarks."""
    from .cast import pixel_rays

    origin, d = pixel_rays(camera, np.asarray(pixel)[None], size)
    depth = float(np.median((others - origin) @ d[0]))
    return scene.skin_surface.closest((origin + depth * d[0])[None])[0]
