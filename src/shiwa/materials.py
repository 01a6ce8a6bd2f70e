"""What a head looks like: its materials (OBJ MTL files) and its surface, per triangle.

A mesh names its materials (OBJ ``usemtl``) and its material libraries (``mtllib``);
:func:`read_mtl` reads a library into :class:`Material` objects: base colour, alpha, the
colour and normal textures (paths resolved beside the library), and the alpha mode. A
missing library or texture is warned about, naming the file, and the material falls back to
the default look; it never stops a rig from being built.

A :class:`Surface` is the per-triangle look of a mesh: corner texture coordinates
``uv (F, 3, 2)``, a material index per triangle and the materials. It follows the mesh
through refinement (:meth:`Surface.refined`: a new corner's UV is interpolated in its
original triangle's corner UVs, so a UV seam stays a seam) and through the rig's face sort
(:meth:`Surface.take`). :func:`split_seams` gives the per-vertex layout a GPU (and glTF)
needs: a vertex whose corners carry different UVs is duplicated, the duplicates appended
after every vertex of the mesh.

UVs are kept as the OBJ file gives them (origin at the image's bottom left); glTF and the
renderer flip ``v`` (origin top left) where they hand them over.

Transparent shells (the thin eye-blend / eye-occlusion / lacrimal-fluid layers of a
production head) are drawn blended: a material is ``"BLEND"`` when its MTL says ``d < 1``
(or ``Tr > 0``), or when :func:`shell_role` recognises it by name.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import MeshError, ShiwaError

__all__ = ["Material", "Surface", "read_mtl", "mesh_materials", "default_material", "named_color", "shell_role",
           "split_seams", "ALPHA_MODES", "SHELL_ALPHA"]

ALPHA_MODES = ("OPAQUE", "BLEND")
#: The opacity of a shell whose material no library defines (a light veil, never a lid).
SHELL_ALPHA = 0.2

# material names of the transparent shells of ICT-FaceKit-style heads, lower case
_SHELL_NAMES = {"m_eyeblend": "eye_blend", "m_eyeocclusion": "eye_occlusion", "m_lacrimalfluid": "lacrimal_fluid"}


def shell_role(name: str) -> str | None:
    """The transparent-shell role of a material (``"eye_blend"``, ``"eye_occlusion"``,
    ``"lacrimal_fluid"``) recognised by its name, or None. Part recognition may name the
    shells from the geometry instead; this is the material-name rule."""
    key = str(name).strip().lower()
    if key in _SHELL_NAMES:
        return _SHELL_NAMES[key]
    for tag, role in (("eyeblend", "eye_blend"), ("eyeocclusion", "eye_occlusion"), ("lacrimal", "lacrimal_fluid"),
                      ("tearline", "lacrimal_fluid")):
        if tag in key.replace("_", "").replace(" ", ""):
            return role
    return None


@dataclass(frozen=True)
class Material:
    """One material of a mesh.

    name : as the mesh names it (``usemtl``)
    base_color : (r, g, b, a) linear, in [0, 1] (MTL ``Kd``, taken as linear as Blender does,
        and ``d`` / ``1 - Tr``)
    texture : the colour texture (``map_Kd``), an existing file, or None
    normal_texture : the tangent-space normal map (``map_Bump`` / ``bump`` / ``norm``), or None
    alpha_mode : "OPAQUE" or "BLEND"
    role : a transparent shell's role (``shell_role``), or None
    defined : whether it has a colour of its own: a material library defined it, or its name
        says what it is (``named_color``: sclera, iris, teeth, ...); else the renderer and the
        exporter give it the default skin look (a shell a light veil of it)
    """

    name: str
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    texture: Path | None = None
    normal_texture: Path | None = None
    alpha_mode: str = "OPAQUE"
    role: str | None = None
    defined: bool = False

    def __post_init__(self) -> None:
        c = np.asarray(self.base_color, dtype=np.float64)
        if c.shape != (4,) or not np.isfinite(c).all() or c.min() < 0 or c.max() > 1:
            raise ShiwaError(f"expected base_color as (r, g, b, a) in [0, 1] for material {self.name!r}, "
                             f"got {self.base_color!r}")
        object.__setattr__(self, "base_color", tuple(float(x) for x in c))
        if self.alpha_mode not in ALPHA_MODES:
            raise ShiwaError(f"expected alpha_mode in {ALPHA_MODES} for material {self.name!r}, got {self.alpha_mode!r}")

    @property
    def blended(self) -> bool:
        return self.alpha_mode == "BLEND"


# linear albedos of the parts a material's name may say (as shiwa.rig.albedo's)
_NAMED_COLORS = (("sclera", (0.78, 0.74, 0.70)), ("iris", (0.16, 0.09, 0.05)), ("pupil", (0.01, 0.01, 0.01)),
                 ("teeth", (0.80, 0.76, 0.66)), ("tooth", (0.80, 0.76, 0.66)), ("gum", (0.42, 0.12, 0.12)),
                 ("tongue", (0.45, 0.15, 0.14)), ("lash", (0.03, 0.02, 0.02)), ("brow", (0.05, 0.03, 0.02)))


def named_color(name: str) -> tuple[float, float, float] | None:
    """The linear albedo a material's name says (``M_ScleraLeft`` -> sclera), or None."""
    key = str(name).lower()
    for tag, rgb in _NAMED_COLORS:
        if tag in key:
            return rgb
    return None


def default_material(name: str) -> Material:
    """A material the mesh names but no library defines: a shell blended at ``SHELL_ALPHA``
    over the default look, a part its name says (``named_color``) in that colour, anything
    else the default look."""
    role = shell_role(name)
    if role is not None:
        return Material(name, (1.0, 1.0, 1.0, SHELL_ALPHA), alpha_mode="BLEND", role=role)
    rgb = named_color(name)
    if rgb is not None:
        return Material(name, (*rgb, 1.0), defined=True)
    return Material(name)


def _numbers(rest: str, count: int, where: str) -> list[float]:
    try:
        values = [float(x) for x in rest.split()[:count]]
    except ValueError:
        raise ShiwaError(f"{where}: expected {count} numbers, got {rest.strip()!r}") from None
    if len(values) == 1 and count == 3:
        values *= 3  # "Kd 0.5" is grey
    if len(values) != count:
        raise ShiwaError(f"{where}: expected {count} numbers, got {rest.strip()!r}")
    return values


def _texture(path: Path, rest: str, where: str) -> Path | None:
    """The file of a ``map_*`` statement (its options, such as ``-bm 1``, skipped)."""
    words = rest.split()
    if not words:
        return None
    # options come first and take arguments; the file name is what is left at the end
    name = words[-1]
    k = len(words) - 1
    while k > 0 and not words[k - 1].startswith("-") and not _is_number(words[k - 1]):
        name = words[k - 1] + " " + name  # a file name with spaces
        k -= 1
    target = (path.parent / name.replace("\\", "/")).resolve()
    if not target.is_file():
        warnings.warn(f"{where}: texture {str(target)!r} does not exist; drawn without it", RuntimeWarning,
                      stacklevel=3)
        return None
    return target


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def read_mtl(path) -> dict[str, Material]:
    """The materials of a Wavefront MTL file, by name: ``newmtl``, ``Kd`` (base colour),
    ``d`` / ``Tr`` (opacity), ``map_Kd`` (colour texture), ``map_Bump`` / ``bump`` / ``norm``
    (normal map), paths relative to the file. Other statements are ignored. A missing file
    gives a warning naming it and no materials."""
    path = Path(path)
    if not path.is_file():
        warnings.warn(f"material library {str(path)!r} does not exist; its materials get the default look",
                      RuntimeWarning, stacklevel=2)
        return {}
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    found: dict[str, dict] = {}
    current: dict | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line[0] == "#":
            continue
        head, _, rest = line.partition(" ")
        head = head.lower()
        where = f"{path.name}:{number}"
        if head == "newmtl":
            current = found.setdefault(rest.strip(), {"name": rest.strip()})
        elif current is None:
            continue
        elif head == "kd":
            current["rgb"] = [min(max(x, 0.0), 1.0) for x in _numbers(rest, 3, where)]
        elif head == "d":
            current["alpha"] = min(max(_numbers(rest.replace("-halo", ""), 1, where)[0], 0.0), 1.0)
        elif head == "tr" and "alpha" not in current:
            current["alpha"] = 1.0 - min(max(_numbers(rest, 1, where)[0], 0.0), 1.0)
        elif head == "map_kd":
            current["texture"] = _texture(path, rest, where)
        elif head in ("map_bump", "bump", "norm", "map_normal"):
            current["normal"] = _texture(path, rest, where)
    out = {}
    for name, m in found.items():
        alpha = m.get("alpha", 1.0)
        role = shell_role(name)
        blend = alpha < 1.0 or role is not None
        if role is not None and alpha >= 1.0:
            alpha = SHELL_ALPHA  # a shell drawn opaque would hide the eyes
        out[name] = Material(name, (*m.get("rgb", (1.0, 1.0, 1.0)), alpha), texture=m.get("texture"),
                             normal_texture=m.get("normal"), alpha_mode="BLEND" if blend else "OPAQUE", role=role,
                             defined=True)
    return out


def mesh_materials(mesh) -> tuple[Material, ...]:
    """One ``Material`` per name of ``mesh.materials`` (a ``shiwa.mesh.Mesh``), from its
    material libraries; names no library defines get ``default_material``."""
    library: dict[str, Material] = {}
    for lib in getattr(mesh, "material_libraries", ()):
        for name, m in read_mtl(lib).items():
            library.setdefault(name, m)
    return tuple(library.get(name) or default_material(name) for name in mesh.materials)


@dataclass(frozen=True, eq=False)
class Surface:
    """The look of a mesh's triangles.

    faces : (F, 3) int64, the triangles this describes (vertex order of their mesh)
    uv : (F, 3, 2) float64 corner texture coordinates (OBJ convention), or None
    face_material : (F,) int64 index into ``materials`` (-1: the default look), or None
    materials : the ``Material`` objects
    libraries : the material files they came from (OBJ ``mtllib``), for writing the mesh again
    """

    faces: np.ndarray
    uv: np.ndarray | None = None
    face_material: np.ndarray | None = None
    materials: tuple[Material, ...] = ()
    libraries: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        f = np.asarray(self.faces, dtype=np.int64)
        if f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"expected (F, 3) faces for a surface, got shape {f.shape}")
        object.__setattr__(self, "faces", f)
        if self.uv is not None:
            uv = np.asarray(self.uv, dtype=np.float64)
            if uv.shape != (len(f), 3, 2) or not np.isfinite(uv).all():
                raise MeshError(f"expected finite uv of shape {(len(f), 3, 2)}, got {uv.shape}")
            object.__setattr__(self, "uv", uv)
        mats = tuple(self.materials)
        if any(not isinstance(m, Material) for m in mats):
            raise MeshError("expected Material objects in a surface's materials")
        object.__setattr__(self, "materials", mats)
        object.__setattr__(self, "libraries", tuple(str(p) for p in self.libraries))
        if self.face_material is not None:
            fm = np.asarray(self.face_material, dtype=np.int64)
            if fm.shape != (len(f),) or (fm.size and (fm.min() < -1 or fm.max() >= len(mats))):
                raise MeshError(f"expected face_material as ({len(f)},) indices in [-1, {len(mats) - 1}], "
                                f"got shape {fm.shape}")
            object.__setattr__(self, "face_material", fm)

    @classmethod
    def of_mesh(cls, mesh) -> Surface:
        """The surface of a ``shiwa.mesh.Mesh``: its corner UVs, materials (``mesh_materials``)."""
        mats = mesh_materials(mesh) if mesh.face_material is not None else ()
        return cls(mesh.faces, mesh.uv, mesh.face_material if mats else None, mats,
                   tuple(str(p) for p in mesh.material_libraries))

    @property
    def textured(self) -> bool:
        return self.uv is not None

    def material_groups(self) -> list[tuple[int, np.ndarray]]:
        """(material index or -1, face rows) per material used: opaque ones first, then the
        blended ones (drawn over the rest), each in face order."""
        if self.face_material is None:
            return [(-1, np.arange(len(self.faces)))]
        fm = self.face_material
        used = [int(m) for m in np.unique(fm)]
        used.sort(key=lambda m: (m >= 0 and self.materials[m].blended, m))
        return [(m, np.flatnonzero(fm == m)) for m in used]

    def with_faces(self, faces) -> Surface:
        """The same per-triangle data over renumbered ``faces`` (same triangles, new vertex indices)."""
        return replace(self, faces=faces)

    def take(self, rows) -> Surface:
        """The triangles ``rows`` (an index array), e.g. a sort of the faces."""
        rows = np.asarray(rows, dtype=np.int64)
        return Surface(self.faces[rows], None if self.uv is None else self.uv[rows],
                       None if self.face_material is None else self.face_material[rows], self.materials, self.libraries)

    def refined(self, faces, triangles, weights, face_origin) -> Surface:
        """This surface carried onto a refinement of its mesh.

        faces : (F', 3) the refined triangles; triangles, weights : (V', 3) each refined
        vertex's original triangle (vertex indices) and barycentric weights there
        (``ParentMap``); face_origin : (F',) the original face each refined face lies in.
        A refined corner's UV is its weights re-expressed on the original face's corners,
        applied to that face's corner UVs (a corner on a seam takes its own face's side)."""
        faces = np.asarray(faces, dtype=np.int64)
        origin = np.asarray(face_origin, dtype=np.int64)
        if origin.shape != (len(faces),) or (origin.size and (origin.min() < 0 or origin.max() >= len(self.faces))):
            raise MeshError(f"expected face_origin as ({len(faces)},) indices of the {len(self.faces)} original faces")
        fm = None if self.face_material is None else self.face_material[origin]
        uv = None
        if self.uv is not None:
            tri = np.asarray(triangles, dtype=np.int64)[faces]  # (F', 3 corners, 3 parents)
            w = np.asarray(weights, dtype=np.float64)[faces]
            own = self.faces[origin]  # (F', 3) the original face's corners
            on_corner = np.zeros(faces.shape + (3,))  # weight of each original corner, per refined corner
            for j in range(3):
                for k in range(3):
                    on_corner[:, :, k] += np.where(tri[:, :, j] == own[:, None, k], w[:, :, j], 0.0)
            total = on_corner.sum(axis=2)
            if np.abs(total - 1.0).max(initial=0.0) > 1e-6:
                bad = int(np.argmax(np.abs(total - 1.0).max(axis=1)))
                raise MeshError(f"expected each refined corner inside its original face, got refined face {bad} "
                                f"with weights summing to {total[bad].tolist()} there")
            uv = np.einsum("fck,fkd->fcd", on_corner, self.uv[origin])
        return Surface(faces, uv, fm, self.materials, self.libraries)


def split_seams(faces, uv, n_vertices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-vertex UV layout of a mesh with corner UVs.

    faces : (F, 3) int64; uv : (F, 3, 2) corner UVs; n_vertices : V.

    Returns ``(corners (F, 3) int64, source (V + D,) int64, vertex_uv (V + D, 2) float64)``:
    the faces over the extended vertex list, the vertex each extended vertex copies (the
    first V are the vertices themselves, in order; the D duplicates follow, by source vertex
    and then by first use), and each extended vertex's UV. A vertex keeps the UV of its first
    corner; every other distinct UV at it (a seam) is a duplicate. A vertex in no face gets
    UV (0, 0).
    """
    f = np.asarray(faces, dtype=np.int64)
    uv = np.asarray(uv, dtype=np.float64)
    flat_v = f.ravel()
    flat_uv = uv.reshape(-1, 2)
    # distinct (vertex, uv) pairs, exactly (a seam is where the file gives different numbers)
    key = np.empty(len(flat_v), dtype=[("v", "<i8"), ("u", "<f8"), ("w", "<f8")])
    key["v"], key["u"], key["w"] = flat_v, flat_uv[:, 0], flat_uv[:, 1]
    pairs, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    # order the pairs of one vertex by first use: the first-used one is the vertex itself
    order = np.lexsort((first, pairs["v"]))
    rank = np.empty(len(pairs), dtype=np.int64)
    rank[order] = np.arange(len(pairs))
    pv = pairs["v"][order]
    is_first = np.ones(len(pv), dtype=bool)
    is_first[1:] = pv[1:] != pv[:-1]
    index_of_sorted = np.empty(len(pv), dtype=np.int64)
    index_of_sorted[is_first] = pv[is_first]
    dup = ~is_first
    index_of_sorted[dup] = n_vertices + np.arange(int(dup.sum()))
    corners = index_of_sorted[rank[inverse]].reshape(f.shape)
    source = np.concatenate([np.arange(n_vertices), pv[dup]])
    vertex_uv = np.zeros((n_vertices + int(dup.sum()), 2))
    sorted_uv = np.stack([pairs["u"][order], pairs["w"][order]], axis=1)
    vertex_uv[index_of_sorted] = sorted_uv
    return corners, source.astype(np.int64), vertex_uv
