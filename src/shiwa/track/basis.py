"""The solver's basis: what each ARKit control does to the 468 tracked points.

The canonical face (MediaPipe's ``canonical_face_model.obj``, shipped in ``track/data`` with
its licence) has the tracker's topology, so once shiwa rigs it every control's effect on the
468 points is known. ``basis_from_rig`` evaluates the rig and keeps, per control, the
displacement of the points at weight 1 (the rig is close to linear in each control alone: the
jaw's arc and the blink's lid turn depart from the chord by under 6 % of the displacement at
weight 1), and, because the jaw is a joint applied after the muscle fields, the same
displacement with the jaw wide open (``open_displacements``): the solver blends the two by
the jaw opening it reads (``solver``).

That geometric basis is built at first use and cached on disk keyed on the hash of shiwa's own
source and the shipped mesh (``cache_key``), so a change to the rig gives a new basis, never a
stale one. A build takes about 6 s (rigging the canonical face); a cached load about 30 ms.
The tracker does not see every vertex motion the geometry holds, so the default basis is the
observed one (``shiwa.track.observed``: the tracker's readings of shiwa's renders), shipped
as package data and rebuilt with ``make solver-basis``; without it the geometric basis serves.
The cache folder is ``$SHIWA_CACHE_DIR``, else ``$XDG_CACHE_HOME/shiwa``, else
``~/.cache/shiwa``; where none is writable the basis is built in memory for the process.
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .tracker import N_MESH

__all__ = [
    "BASIS_FORMAT",
    "GAZE_CONTROLS",
    "SOLVED_CONTROLS",
    "UNSEEN_CONTROLS",
    "SolverBasis",
    "basis_from_rig",
    "cache_key",
    "canonical_face_paths",
    "default_basis",
    "geometric_basis",
    "load_basis",
    "observed_basis_path",
    "save_basis",
]

BASIS_FORMAT = "shiwa-solver-basis"
BASIS_VERSION = 1

UNSEEN_CONTROLS: dict[str, str] = {
    "tongueOut": "the tracker's 468 points lie on the skin and lips: the tongue has none "
                 "(and the canonical face has no tongue part to rig)",
}
"""ARKit controls the tracked points cannot see -> why; the solver leaves them at 0."""

GAZE_CONTROLS: tuple[str, ...] = tuple(
    f"eyeLook{d}{s}" for s in ("Left", "Right") for d in ("Down", "In", "Out", "Up")
)
"""Controls read from the iris points (the eyeball's turn), not from the mesh points."""

SOLVED_CONTROLS: tuple[str, ...] = tuple(
    n for n in ARKIT_BLENDSHAPES if n not in UNSEEN_CONTROLS and n not in GAZE_CONTROLS
)
"""Controls found by the bounded least squares on the 468 points."""

# MediaPipe face-mesh indices (the canonical face's vertex order)
EYE_OUTER_RIGHT, EYE_OUTER_LEFT = 33, 263

Z_WEIGHT = 0.3
"""Weight of a point's depth relative to its image coordinates: the tracker's z is a model's
guess, noisier than x and y."""

_DATA = Path(__file__).with_name("data")


def canonical_face_paths() -> tuple[Path, Path]:
    """(mesh, landmarks) paths of the shipped canonical face."""
    return _DATA / "canonical_face_model.obj", _DATA / "landmarks.json"


@dataclass(frozen=True, eq=False)
class SolverBasis:
    """What the solve needs, in the rig frame of the canonical face (metres).

    controls : the K solved control names (``SOLVED_CONTROLS`` order)
    neutral : (468, 3) the rest points
    displacements : (K, 468, 3) each control's displacement of the points at weight 1
    open_displacements : (K, 468, 3) the same with jawOpen at 1 (from the jaw-open shape);
        jawOpen's own row equals its ``displacements`` row
    gaze_controls : the 8 ``GAZE_CONTROLS``
    gaze_displacements : (8, 468, 3) the lids' follow of each gaze control at 1 (the eyeball
        itself is not among the points)
    point_weights : (468, 3) weight of each coordinate in the solve (z is trusted less)
    pose_weights : (468,) prior weight of each point in the head-pose fit (high where the
        controls move the point little)
    eye_centers : (2, 3) the eyeballs' centres, the subject's right then left
    eye_radius : metres
    gaze_angles : (horizontal, vertical) eye turn at a gaze control of 1, radians
    face_size : metres, the distance between the outer eye corners (points 33 and 263): the
        unit of ``Solution.residual``
    gaze_gains : (horizontal, vertical) how far the tracked iris centre moves for an eye turn,
        as a share of ``eye_radius * sin(turn)`` (1 for the geometric basis; measured on
        renders for the observed one)
    key : the ``cache_key`` of the shiwa source the basis was built from ("" when unknown)
    """

    controls: tuple[str, ...]
    neutral: np.ndarray
    displacements: np.ndarray
    open_displacements: np.ndarray
    gaze_controls: tuple[str, ...]
    gaze_displacements: np.ndarray
    point_weights: np.ndarray
    pose_weights: np.ndarray
    eye_centers: np.ndarray
    eye_radius: float
    gaze_angles: tuple[float, float]
    face_size: float
    gaze_gains: tuple[float, float] = (1.0, 1.0)
    key: str = field(default="")

    def __post_init__(self):
        k = len(self.controls)
        g = len(self.gaze_controls)
        shapes = {
            "neutral": (np.asarray(self.neutral), (N_MESH, 3)),
            "displacements": (np.asarray(self.displacements), (k, N_MESH, 3)),
            "open_displacements": (np.asarray(self.open_displacements), (k, N_MESH, 3)),
            "gaze_displacements": (np.asarray(self.gaze_displacements), (g, N_MESH, 3)),
            "point_weights": (np.asarray(self.point_weights), (N_MESH, 3)),
            "pose_weights": (np.asarray(self.pose_weights), (N_MESH,)),
            "eye_centers": (np.asarray(self.eye_centers), (2, 3)),
        }
        for name, (a, shape) in shapes.items():
            if a.shape != shape:
                raise ShiwaError(f"solver basis {name}: expected shape {shape}, got {a.shape}")
            a = np.array(a, dtype=np.float64)
            if not np.isfinite(a).all():
                raise ShiwaError(f"solver basis {name}: expected finite numbers, got NaN or infinity")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        unknown = [c for c in (*self.controls, *self.gaze_controls) if c not in ARKIT_BLENDSHAPES]
        if unknown:
            raise ShiwaError(f"solver basis: expected ARKit control names, got {unknown}")
        if (self.point_weights < 0).any() or (self.pose_weights < 0).any() or self.pose_weights.sum() <= 0:
            raise ShiwaError("solver basis: expected non-negative weights (some pose weight positive)")
        for name in ("eye_radius", "face_size"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise ShiwaError(f"solver basis {name}: expected a positive length in metres, got {v!r}")
            object.__setattr__(self, name, v)
        ga = tuple(float(a) for a in self.gaze_angles)
        if len(ga) != 2 or not all(np.isfinite(a) and a > 0 for a in ga):
            raise ShiwaError(f"solver basis gaze_angles: expected two positive angles, got {self.gaze_angles!r}")
        object.__setattr__(self, "gaze_angles", ga)
        gg = tuple(float(a) for a in self.gaze_gains)
        if len(gg) != 2 or not all(np.isfinite(a) and a > 0 for a in gg):
            raise ShiwaError(f"solver basis gaze_gains: expected two positive numbers, got {self.gaze_gains!r}")
        object.__setattr__(self, "gaze_gains", gg)
        object.__setattr__(self, "controls", tuple(self.controls))
        object.__setattr__(self, "gaze_controls", tuple(self.gaze_controls))

    # -- serialisation --------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-able dict (what the browser fetches)::

            {"format": "shiwa-solver-basis", "version": 1, "key": str,
             "units": "metres, the rig frame of the canonical face (+Y up, the face looks toward +Z, "
                      "the subject's left at +X)",
             "n_points": 468,
             "controls": [K names], "gaze_controls": [8 names],
             "neutral": [468*3 numbers]                      # point-major: x0, y0, z0, x1, ...
             "displacements": [K * 468*3 numbers]            # control-major, then as neutral
             "open_displacements": [K * 468*3 numbers],
             "gaze_displacements": [8 * 468*3 numbers],
             "point_weights": [468*3 numbers], "pose_weights": [468 numbers],
             "eye_centers": [[x, y, z] right, [x, y, z] left], "eye_radius": m,
             "gaze_angles": [horizontal, vertical] radians, "face_size": m,
             "gaze_gains": [horizontal, vertical]}

        Every array is flattened in C order (the numpy shapes of the attributes).
        """

        def flat(a):
            return [float(x) for x in np.round(np.asarray(a, dtype=np.float64).ravel(), 9)]

        return {
            "format": BASIS_FORMAT,
            "version": BASIS_VERSION,
            "key": self.key,
            "units": "metres, the rig frame of the canonical face (+Y up, the face looks toward +Z, "
                     "the subject's left at +X)",
            "n_points": N_MESH,
            "controls": list(self.controls),
            "gaze_controls": list(self.gaze_controls),
            "neutral": flat(self.neutral),
            "displacements": flat(self.displacements),
            "open_displacements": flat(self.open_displacements),
            "gaze_displacements": flat(self.gaze_displacements),
            "point_weights": flat(self.point_weights),
            "pose_weights": flat(self.pose_weights),
            "eye_centers": [flat(c) for c in self.eye_centers],
            "eye_radius": float(self.eye_radius),
            "gaze_angles": [float(a) for a in self.gaze_angles],
            "face_size": float(self.face_size),
            "gaze_gains": [float(a) for a in self.gaze_gains],
        }

    @classmethod
    def from_dict(cls, d) -> "SolverBasis":
        """The basis ``to_dict`` wrote; ``ShiwaError`` naming what is missing or malformed."""
        if not isinstance(d, dict) or d.get("format") != BASIS_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ShiwaError(f"expected a dict with format {BASIS_FORMAT!r}, got {got!r}")
        if d.get("version") != BASIS_VERSION:
            raise ShiwaError(f"expected solver basis version {BASIS_VERSION}, got {d.get('version')!r}")
        need = ("controls", "gaze_controls", "neutral", "displacements", "open_displacements",
                "gaze_displacements", "point_weights", "pose_weights", "eye_centers", "eye_radius",
                "gaze_angles", "face_size")
        missing = [k for k in need if k not in d]
        if missing:
            raise ShiwaError(f"solver basis: expected keys {list(need)}, missing {missing}")
        k, g = len(d["controls"]), len(d["gaze_controls"])

        def arr(name, shape):
            a = np.asarray(d[name], dtype=np.float64)
            if a.size != int(np.prod(shape)):
                raise ShiwaError(f"solver basis {name}: expected {int(np.prod(shape))} numbers, got {a.size}")
            return a.reshape(shape)

        return cls(
            controls=tuple(str(c) for c in d["controls"]),
            neutral=arr("neutral", (N_MESH, 3)),
            displacements=arr("displacements", (k, N_MESH, 3)),
            open_displacements=arr("open_displacements", (k, N_MESH, 3)),
            gaze_controls=tuple(str(c) for c in d["gaze_controls"]),
            gaze_displacements=arr("gaze_displacements", (g, N_MESH, 3)),
            point_weights=arr("point_weights", (N_MESH, 3)),
            pose_weights=arr("pose_weights", (N_MESH,)),
            eye_centers=arr("eye_centers", (2, 3)),
            eye_radius=float(d["eye_radius"]),
            gaze_angles=tuple(d["gaze_angles"]),
            face_size=float(d["face_size"]),
            gaze_gains=tuple(d.get("gaze_gains", (1.0, 1.0))),
            key=str(d.get("key", "")),
        )


def basis_from_rig(rig, *, key: str = "") -> SolverBasis:
    """The basis of a rig of the canonical face (or any rig whose first 468 mesh vertices have
    the tracker's topology, in its order)."""
    if rig.n_mesh_vertices < N_MESH:
        raise ShiwaError(f"expected a rig of a mesh with the tracker's {N_MESH} vertices first, got "
                         f"{rig.n_mesh_vertices} mesh vertices")
    idx = np.asarray(rig.mesh_order[:N_MESH])

    def points(controls):
        return rig.evaluate(controls)[idx]

    rest = points({})
    opened = points({"jawOpen": 1.0})
    disp = np.stack([points({c: 1.0}) - rest for c in SOLVED_CONTROLS])
    open_disp = np.stack([
        opened - rest if c == "jawOpen" else points({c: 1.0, "jawOpen": 1.0}) - opened
        for c in SOLVED_CONTROLS
    ])
    gaze = np.stack([points({c: 1.0}) - rest for c in GAZE_CONTROLS])
    face_size = float(np.linalg.norm(rest[EYE_OUTER_LEFT] - rest[EYE_OUTER_RIGHT]))

    # pose prior: a point's largest move under any one control (gaze included), in face sizes;
    # points that stay within 1 % of the face size weigh fully, those moving 4 % or more not at all
    motion = np.linalg.norm(np.concatenate([disp, gaze]), axis=2).max(axis=0) / face_size
    pose_w = np.clip((0.04 - motion) / 0.03, 0.0, 1.0) ** 2
    if pose_w.sum() < 20:  # a rig that moves everything: fall back on the least moving points
        pose_w = (motion <= np.quantile(motion, 0.3)).astype(np.float64)
    point_w = np.ones((N_MESH, 3))
    point_w[:, 2] = Z_WEIGHT

    from ..rig.skinning import GAZE_HORIZONTAL, GAZE_VERTICAL

    eyes = np.stack([np.asarray(rig.landmarks["eye_center_right"]), np.asarray(rig.landmarks["eye_center_left"])])
    return SolverBasis(
        controls=SOLVED_CONTROLS,
        neutral=rest,
        displacements=disp,
        open_displacements=open_disp,
        gaze_controls=GAZE_CONTROLS,
        gaze_displacements=gaze,
        point_weights=point_w,
        pose_weights=pose_w,
        eye_centers=eyes,
        eye_radius=float(rig.eye_radius),
        gaze_angles=(GAZE_HORIZONTAL, GAZE_VERTICAL),
        face_size=face_size,
        key=key,
    )


def cache_key() -> str:
    """sha256 (hex, 16 digits) of shiwa's source outside ``track`` (what builds a rig), this
    module, and the shipped canonical face: a new key whenever any of them changes."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(f"{BASIS_FORMAT}/{BASIS_VERSION}".encode())
    files = [p for p in sorted(root.rglob("*.py")) if p.parent.name != "track" and "static" not in p.parts]
    files += [Path(__file__).resolve(), *canonical_face_paths()]
    for p in files:
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> Path:
    if os.environ.get("SHIWA_CACHE_DIR"):
        return Path(os.environ["SHIWA_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "shiwa"
    return Path.home() / ".cache" / "shiwa"


def build_default_basis(*, progress: bool = False, key: str | None = None) -> SolverBasis:
    """Rig the shipped canonical face and take its basis (a few seconds; no cache)."""
    from ..rig.build import build_rig

    mesh, landmarks = canonical_face_paths()
    rig = build_rig(mesh, landmarks, progress=progress)
    return basis_from_rig(rig, key=cache_key() if key is None else key)


def load_basis(path) -> SolverBasis:
    """The basis ``save_basis`` wrote (``ShiwaError`` when the file is unreadable)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ShiwaError(f"expected a solver basis .npz at {str(path)!r}, got an unreadable file ({exc})") from None
    try:
        return SolverBasis(
            controls=tuple(str(c) for c in d["controls"]),
            neutral=d["neutral"], displacements=d["displacements"], open_displacements=d["open_displacements"],
            gaze_controls=tuple(str(c) for c in d["gaze_controls"]), gaze_displacements=d["gaze_displacements"],
            point_weights=d["point_weights"], pose_weights=d["pose_weights"], eye_centers=d["eye_centers"],
            eye_radius=float(d["eye_radius"]), gaze_angles=tuple(d["gaze_angles"]),
            face_size=float(d["face_size"]), key=str(d["key"]),
            gaze_gains=tuple(d["gaze_gains"]) if "gaze_gains" in d else (1.0, 1.0),
        )
    except KeyError as exc:
        raise ShiwaError(f"expected a solver basis .npz at {str(path)!r}, missing {exc}") from None


def save_basis(path, b: SolverBasis, *, dtype=np.float64) -> None:
    """Write ``b`` to ``path`` (.npz, atomically); ``dtype`` of the displacement arrays."""
    from ..atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f, controls=np.array(b.controls), neutral=b.neutral,
                displacements=b.displacements.astype(dtype), open_displacements=b.open_displacements.astype(dtype),
                gaze_controls=np.array(b.gaze_controls), gaze_displacements=b.gaze_displacements.astype(dtype),
                point_weights=b.point_weights, pose_weights=b.pose_weights, eye_centers=b.eye_centers,
                eye_radius=b.eye_radius, gaze_angles=np.array(b.gaze_angles), face_size=b.face_size,
                gaze_gains=np.array(b.gaze_gains),
                key=np.array(b.key))


def _load_cached(path: Path, key: str) -> SolverBasis | None:
    try:
        b = load_basis(path)
    except ShiwaError:
        return None
    return b if b.key == key else None


def _save_cached(path: Path, b: SolverBasis) -> None:
    from ..errors import OutputError

    try:
        save_basis(path, b)
    except OutputError:
        pass  # no writable cache: the basis lives for this process only


@functools.lru_cache(maxsize=1)
def geometric_basis() -> SolverBasis:
    """The canonical face's geometric basis (the rig's own vertex motion), from the disk cache
    when it matches the source, else built (rigging the shipped canonical face, a few
    seconds) and cached."""
    key = cache_key()
    path = _cache_dir() / f"solver-basis-{key}.npz"
    cached = _load_cached(path, key)
    if cached is not None:
        return cached
    b = build_default_basis(progress=True, key=key)
    _save_cached(path, b)
    return b


def observed_basis_path() -> Path:
    """The shipped observed basis (``shiwa.track.observed``)."""
    return _DATA / "observed_basis.npz"


@functools.lru_cache(maxsize=1)
def default_basis() -> SolverBasis:
    """The basis the solver uses by default: the shipped observed basis (the tracker's own
    readings of shiwa's renders, ``shiwa.track.observed``) where it is present, else the
    geometric one (``geometric_basis``)."""
    path = observed_basis_path()
    if path.is_file():
        return load_basis(path)
    return geometric_basis()
