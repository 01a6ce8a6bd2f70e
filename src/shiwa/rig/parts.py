"""A head is skin plus parts: eyeballs, teeth, gums, tongue, lashes, the eyes' thin shells, and
the sockets of the mouth and the eyes.

Parts do not move like skin (``shiwa.rig.build`` and ``ride_on_skin``):

- **eyeballs** turn rigidly about their own centres (a sphere fitted to each, ``fit_sphere``)
  with the gaze (``eye_*`` joints); neither a blink nor a muscle moves them;
- **upper teeth and gums** stay with the skull; **lower teeth, lower gums and the tongue**
  turn rigidly with the jaw (weight 1); no muscle moves them;
- **lashes** (and brows) and the eyes' **shells** (tear lines, occlusion and blend shells,
  drawn transparent) ride on the skin they sit on: each vertex follows one skin vertex (its
  *anchor*): the same joints, weights and muscle displacement, so the upper lashes turn with
  the closing lid as one piece and a shell stays on the lid margin it touches;
- the **mouth socket** (the inside of the mouth behind the lips) follows the lips and the jaw:
  its upper half with the skull, its lower half with the jaw, graded as the lips are
  (``skinning.build_skeleton``); the **eye sockets** stay with the head.

No muscle or wrinkle field reaches a part, and refinement splits skin only.

Where the parts come from, by precedence:

1. ``build_rig(parts=...)``: role -> vertex indices;
2. a ``"parts"`` map in the landmarks JSON (``load_parts_map``): a material or group name ->
   role (``{"M_IrisLeft": "eyeball_left", "M_Teeth": "teeth"}``), or a role -> vertex indices
   (``{"tongue": [120, 121, ...]}``);
3. name patterns on the file's materials and groups (``label_of``), case and separators
   ignored: iris / sclera / cornea / eyeball, teeth / tooth, tongue, gum, lash, brow, eye blend /
   occlusion / tear / lacrimal / meniscus (shells), mouth socket / oral cavity, eye socket;
4. where the file names nothing: connected components (``component_labels``), conservatively:
   a sphere-like piece behind an eye is that eyeball; anything else stays skin; and the mouth
   socket found by its place (``find_mouth_socket``): the skin behind the lips.

A label may be a role (``ROLES``) or a kind to be split by place (``KINDS``): left / right by
the side of the face's midline a connected piece lies on (the subject's left is +X; a name's
own L / R / Left / Right wins), upper / lower teeth by the mouth's height, and gums and tongue
vertex by vertex: far from every tooth and in the middle of the mouth is tongue, the rest the
gums of the nearer tooth row.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import LandmarkError, MeshError
from ..mesh import closest_on_triangles
from ..runtime.fields import MuscleField, Skeleton, WrinkleField
from .landmarks import eye_distance

__all__ = ["ROLES", "KINDS", "TRANSPARENT_ROLES", "FileParts", "label_of", "load_parts_map", "face_labels",
           "component_labels", "find_parts", "find_mouth_socket", "fit_sphere", "ride_on_skin", "skin_regions"]

ROLES: tuple[str, ...] = (
    "eyeball_left", "eyeball_right", "teeth_upper", "teeth_lower", "gums_upper", "gums_lower", "tongue",
    "lashes_left", "lashes_right", "brows", "shell_left", "shell_right", "mouth_socket",
    "eye_socket_left", "eye_socket_right", "mouth_cover",
)
"""The parts a rig knows (``FaceRig.parts`` names; every other vertex is skin)."""

KINDS: tuple[str, ...] = ("eyeball", "teeth", "gums", "gums_tongue", "lashes", "shell", "eye_socket")
"""Labels that name a kind of part, split into roles by place (side, upper / lower)."""

TRANSPARENT_ROLES: tuple[str, ...] = ("shell_left", "shell_right")
"""Parts drawn transparent (eye blend, occlusion, lacrimal fluid): a renderer that draws
opaque faces only leaves them out (``albedo.opaque_faces``); an exporter gives them a
transparent material."""

LABELS: tuple[str, ...] = ROLES + KINDS + ("skin",)
"""Every label a face may carry (an index into this; -1: skin)."""

RIDERS = ("lashes_", "brows", "shell_")
"""Roles whose vertices ride on the skin they sit on."""

# (label, words any of which names it), tried in order: "eyelash" is a lash, not an eye
_PATTERNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("lashes", ("lash",)),
    ("brows", ("brow",)),
    ("shell", ("eyeblend", "occlusion", "lacrimal", "tear", "meniscus", "caruncle")),
    ("mouth_socket", ("mouthsocket", "oralcavity", "mouthcavity", "mouthinterior", "mouthinner", "mouthbag")),
    ("eye_socket", ("eyesocket", "orbit")),
    ("gums_tongue", ("gumstongue", "tonguegums")),
    ("tongue", ("tongue",)),
    ("gums", ("gum", "gingiva")),
    ("teeth", ("teeth", "tooth")),
    ("eyeball", ("sclera", "iris", "pupil", "cornea", "eyeball", "eyewhite")),
)


def _words(name: str) -> list[str]:
    """The lower-case words of a name: split at separators and at camel-case humps."""
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", " ", name)
    return [w for w in re.split(r"[^A-Za-z0-9]+", spaced.lower()) if w]


def label_of(name: str) -> str | None:
    """The role or kind a material or group name names by the common patterns, or None (skin).

    >>> label_of("M_IrisLeft"), label_of("M_EyeLashes"), label_of("M_Teeth"), label_of("M_Face")
    ('eyeball_left', 'lashes', 'teeth', None)
    """
    words = _words(name)
    key = "".join(words)
    side = "left" if ("left" in words or "l" in words) else "right" if ("right" in words or "r" in words) else None
    for label, keys in _PATTERNS:
        if any(k in key for k in keys):
            if label in ("eyeball", "eye_socket", "shell", "lashes") and side is not None:
                return f"{label}_{side}"
            if label in ("teeth", "gums"):
                vert = "upper" if ("upper" in words or "top" in words) else "lower" if (
                    "lower" in words or "bottom" in words) else None
                if vert:
                    return f"{label}_{vert}"
            return label
    return None


def load_parts_map(source) -> dict | None:
    """The ``"parts"`` map of a landmarks JSON (a path or its parsed mapping), or None.

    Its entries are either ``material or group name -> role or kind`` (a string, see
    ``ROLES`` / ``KINDS``; ``"skin"`` keeps a piece skin) or ``role -> vertex indices`` (a list
    of integers). Checked against a mesh by ``face_labels``.
    """
    if isinstance(source, (str, os.PathLike)):
        from ..jsontext import parse_json, read_json_text

        path = Path(source)
        source = parse_json(read_json_text(path, error=LandmarkError, what="landmarks"), str(path), error=LandmarkError)
    if not isinstance(source, Mapping) or "parts" not in source:
        return None
    table = source["parts"]
    if not isinstance(table, Mapping):
        raise LandmarkError(f"expected 'parts' to map names to roles or vertex indices, got {type(table).__name__}")
    return dict(table)


def face_labels(n_faces: int, n_vertices: int, *, face_material=None, materials: Sequence[str] = (),
                face_group=None, groups: Sequence[str] = (), parts_map: Mapping | None = None,
                patterns: bool = True) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Each face's label (``LABELS`` index; -1: skin) and the parts given by vertex index.

    A material's label wins over its group's (a material that names no part leaves the face
    its group's; a map entry ``name: "skin"`` makes it skin); the ``parts_map``'s name entries win over the
    patterns (``label_of``); its ``role -> indices`` entries come back as the second value.

    Raises ``LandmarkError`` for a map naming an unknown role, a material or group the mesh
    does not have, or vertex indices out of range.
    """
    out = np.full(n_faces, -1, dtype=np.int64)
    by_name: dict[str, str] = {}
    by_index: dict[str, np.ndarray] = {}
    known = set(materials) | set(groups)
    for key, value in (parts_map or {}).items():
        if isinstance(value, str):
            if value not in LABELS:
                raise LandmarkError(f"expected the role of parts entry {key!r} among {list(LABELS)}, got {value!r}")
            if key not in known:
                raise LandmarkError(f"expected parts entry {key!r} to name a material or group of the mesh "
                                    f"(it has {sorted(known)}), got no such name")
            by_name[key] = value
            continue
        if key not in ROLES:
            raise LandmarkError(f"expected parts entry {key!r} to be a role among {list(ROLES)} (with vertex "
                                f"indices) or a material / group name (with a role), got neither")
        try:
            idx = np.asarray(value)
        except (TypeError, ValueError):
            idx = np.asarray([None])
        if idx.ndim != 1 or (idx.size and (idx.dtype == bool or not np.issubdtype(idx.dtype, np.integer))):
            raise LandmarkError(f"expected parts entry {key!r} as a list of vertex indices, got {value!r:.80}")
        if idx.size and (idx.min() < 0 or idx.max() >= n_vertices):
            raise LandmarkError(f"expected the vertex indices of parts entry {key!r} in [0, {n_vertices - 1}], "
                                f"got [{int(idx.min())}, {int(idx.max())}]")
        by_index[key] = np.unique(idx.astype(np.int64))
    for labels, names in ((face_group, groups), (face_material, materials)):  # material wins
        if labels is None or not len(names):
            continue
        labels = np.asarray(labels, dtype=np.int64)
        if labels.shape != (n_faces,):
            raise MeshError(f"expected ({n_faces},) face labels, got shape {labels.shape}")
        table = np.full(len(names) + 1, -2, dtype=np.int64)  # -2: this source says nothing
        for i, name in enumerate(names):
            label = by_name.get(name, label_of(name) if patterns else None)
            if label is not None:
                table[i + 1] = LABELS.index(label)
        named = table[labels + 1]
        out = np.where(named != -2, named, out)
    out[out == LABELS.index("skin")] = -1
    return out, by_index


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre (3,), radius, rms residual) of the sphere fitted to ``points (n, 3)`` by least
    squares on |p|^2 = 2 p.c + (r^2 - |c|^2), refitted once without the fifth of the points
    farthest from the first sphere (an eyeball's cornea bulges out of it)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 4:
        raise MeshError(f"expected at least 4 points to fit a sphere, got {len(p)}")
    keep = np.ones(len(p), dtype=bool)
    for _ in range(2):
        q = p[keep]
        a = np.column_stack([2.0 * q, np.ones(len(q))])
        sol, *_ = np.linalg.lstsq(a, np.einsum("ij,ij->i", q, q), rcond=None)
        centre = sol[:3]
        radius = float(np.sqrt(max(sol[3] + centre @ centre, 0.0)))
        res = np.abs(np.linalg.norm(p - centre, axis=1) - radius)
        keep = res <= np.quantile(res, 0.8)
    rms = float(np.sqrt(np.mean(res[keep] ** 2)))
    return centre, radius, rms


SOCKETS = frozenset({"mouth_socket", "eye_socket_left", "eye_socket_right", "mouth_cover"})
"""Parts that are skin turned inward: moved by the fields like skin (``FileParts.not_skin``)."""


@dataclass(frozen=True)
class FileParts:
    """The parts of a head (``ROLES`` names -> (k,) int64 sorted vertex indices, the mesh's
    order) and, for each vertex that rides on the skin, the skin vertex it follows.

    anchors : (V,) int64, the anchor of a riding vertex, else -1
    eyes : side -> (centre (3,), radius) of the sphere fitted to each eyeball (rig frame, m)
    """

    parts: Mapping[str, np.ndarray]
    anchors: np.ndarray
    eyes: Mapping[str, tuple[np.ndarray, float]]

    @property
    def not_skin(self) -> np.ndarray:
        """(V,) bool: the vertices of every part that is not a socket. The mouth and eye
        sockets are the skin's own continuation inward (one sheet with the lips and lids), so
        the fields reaching them fade over them as over any skin; cut off at their rim, the
        lips' fields would fold the triangles there."""
        mask = np.zeros(len(self.anchors), dtype=bool)
        for name, idx in self.parts.items():
            if name in SOCKETS:
                continue
            mask[idx] = True
        return mask


def find_parts(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, landmarks: Mapping[str, np.ndarray],
               *, given: Mapping[str, np.ndarray] | None = None, components: bool = True,
               mouth_socket: bool = True) -> FileParts:
    """A head's parts from its faces' labels (``face_labels``), parts given by index, and, where
    the file names nothing, its connected components and the place of the mouth socket.

    vertices : (V, 3) m, rig frame; faces : (F, 3) int64; labels : (F,) int64 (``LABELS``)
    landmarks : rig frame, the required names (``landmarks.REQUIRED_LANDMARKS``)
    given : role -> vertex indices; they win over anything found
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    labels = np.asarray(labels, dtype=np.int64).copy()
    if labels.shape != (len(f),):
        raise MeshError(f"expected ({len(f)},) face labels, got shape {labels.shape}")
    n = len(v)
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in landmarks.items()}
    given = {k: np.asarray(i, dtype=np.int64) for k, i in (given or {}).items() if k in ROLES}
    if components and not (labels >= 0).any() and not given:
        labels = component_labels(v, f, lm)
    mid_x = 0.5 * float(lm["eye_inner_left"][0] + lm["eye_inner_right"][0])
    mouth_y = float(np.mean([lm[k][1] for k in ("mouth_left", "mouth_right", "upper_lip", "lower_lip")]))
    d = eye_distance(lm)
    # a vertex is in a part when every face around it is (a vertex a part shares with the skin is skin)
    skin_vertex = np.zeros(n, dtype=bool)
    skin_vertex[f[labels < 0].ravel()] = True
    out: dict[str, list[np.ndarray]] = {}
    gums: list[tuple[np.ndarray, bool]] = []

    def add(name, idx):
        idx = idx[~skin_vertex[idx]]
        if idx.size:
            out.setdefault(name, []).append(idx)

    for li in np.unique(labels[labels >= 0]):
        label = LABELS[li]
        for piece in _pieces(f[labels == li], n):
            centre = v[piece].mean(axis=0)
            side = "left" if centre[0] >= mid_x else "right"
            if label in ("eyeball", "lashes", "shell", "eye_socket"):
                add(f"{label}_{side}", piece)
            elif label == "teeth":
                add("teeth_upper" if centre[1] >= mouth_y else "teeth_lower", piece)
            elif label in ("gums", "gums_tongue"):
                gums.append((piece, label == "gums_tongue"))
            else:
                add(label, piece)
    teeth_up, teeth_lo = out.get("teeth_upper", []), out.get("teeth_lower", [])
    for piece, with_tongue in gums:  # after the teeth: a gum vertex goes with the nearer tooth row
        piece = piece[~skin_vertex[piece]]
        tongue = _tongue(v, f, piece, teeth_up + teeth_lo, mid_x, d) if with_tongue else np.zeros(len(piece), bool)
        add("tongue", piece[tongue])
        rest = piece[~tongue]
        upper = _upper_by_teeth(v, rest, teeth_up, teeth_lo, mouth_y)
        add("gums_upper", rest[upper])
        add("gums_lower", rest[~upper])
    parts = {k: np.unique(np.concatenate(p)) for k, p in out.items()}
    for k, idx in given.items():  # the caller's parts win: their vertices leave the others
        for other in list(parts):
            parts[other] = np.setdiff1d(parts[other], idx)
        parts[k] = np.unique(idx)
    if mouth_socket and "mouth_socket" not in parts:
        taken = _mask(parts, n)
        socket = find_mouth_socket(v, f[~taken[f].any(axis=1)], lm)
        if socket.size:
            parts["mouth_socket"] = socket
    parts = {k: p for k, p in sorted(parts.items()) if p.size}
    eyes = {}
    for side in ("left", "right"):
        idx = parts.get(f"eyeball_{side}")
        if idx is not None and idx.size >= 4:
            centre, radius, _ = fit_sphere(v[idx])
            eyes[side] = (centre, radius)
    anchors = np.full(n, -1, dtype=np.int64)
    part_mask = _mask(parts, n)
    skin = np.flatnonzero(~part_mask)
    skin_faces = f[~part_mask[f].any(axis=1)]
    if skin.size and len(skin_faces):
        for name, idx in parts.items():
            if name.startswith(RIDERS):  # each piece (a strand of lashes, a shell) on its own
                for piece in _pieces(f[np.isin(f, idx).all(axis=1)], n) or [idx]:
                    anchors[piece] = _anchors(v, f, piece, skin, skin_faces)
    return FileParts(parts, anchors, eyes)


def component_labels(vertices: np.ndarray, faces: np.ndarray, landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
    """(F,) labels (``LABELS``; -1 skin) of an unlabelled head from its connected components.

    Conservative: the largest piece is skin; a piece is an eyeball when a sphere fits it closely
    (rms under 3 % of its radius), its radius is an eyeball's (0.1 to 0.3 eye distances) and its
    centre lies behind that eye's corners, within a third of the eye's width of their midpoint.
    Every other piece stays skin."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    out = np.full(len(f), -1, dtype=np.int64)
    pieces = _pieces(f, len(v))
    if len(pieces) < 2:
        return out
    d = eye_distance(landmarks)
    biggest = int(np.argmax([len(p) for p in pieces]))
    face_piece = np.full(len(v), -1, dtype=np.int64)
    for i, p in enumerate(pieces):
        face_piece[p] = i
    owner = face_piece[f[:, 0]]
    for i, p in enumerate(pieces):
        if i == biggest or len(p) < 12:
            continue
        centre, radius, rms = fit_sphere(v[p])
        if rms > 0.03 * radius or not 0.1 * d <= radius <= 0.3 * d:
            continue
        for side in ("left", "right"):
            ei, eo = landmarks[f"eye_inner_{side}"], landmarks[f"eye_outer_{side}"]
            mid = 0.5 * (ei + eo)
            width = float(np.linalg.norm(eo - ei))
            if np.linalg.norm((centre - mid)[:2]) < width / 3 and centre[2] < mid[2]:
                out[owner == i] = LABELS.index("eyeball")
    return out


def find_mouth_socket(vertices: np.ndarray, skin_faces: np.ndarray, landmarks: Mapping[str, np.ndarray], *,
                      depth: float = 0.15) -> np.ndarray:
    """(k,) sorted vertex indices of the mouth socket: the skin inside the mouth, behind the lips.

    A skin vertex is a candidate when it lies between the mouth corners (widened by a half),
    within 0.5 eye distances of the mouth's height, and at least ``depth`` eye distances
    behind the front of the face at its (x, y) (the foremost skin there, on a grid of 0.03 eye
    distances, the 3 by 3 cells around it); the socket is the candidates connected, through
    candidates, to the one nearest the point between the lips pushed back by 0.3 eye
    distances (none within 0.4 of it: no socket). A closed mouth that is one sheet of skin
    has none: an empty array. (On ICT-FaceKit's head, whose socket is part of its back-head
    material: 1940 of its 2046 socket vertices, and 138 of the deepest inner-lip skin.)
    """
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(skin_faces, dtype=np.int64)
    if not len(f):
        return np.zeros(0, dtype=np.int64)
    lm = landmarks
    d = eye_distance(lm)
    used = np.unique(f)
    p = v[used]
    cl, cr = lm["mouth_left"], lm["mouth_right"]
    mid = 0.5 * (lm["upper_lip"] + lm["lower_lip"])
    half = 0.5 * abs(cl[0] - cr[0])
    mouth_y = 0.5 * (mid[1] + 0.5 * (cl[1] + cr[1]))
    cell = 0.03 * d
    gx = np.floor((p[:, 0] - mid[0]) / cell).astype(np.int64)
    gy = np.floor((p[:, 1] - mouth_y) / cell).astype(np.int64)
    gx -= gx.min()
    gy -= gy.min()
    front = np.full((gx.max() + 3, gy.max() + 3), -np.inf)
    np.maximum.at(front, (gx + 1, gy + 1), p[:, 2])
    ahead = front.copy()
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            ahead = np.maximum(ahead, np.roll(np.roll(front, dx, axis=0), dy, axis=1))
    behind = ahead[gx + 1, gy + 1] - p[:, 2]
    cand = ((np.abs(p[:, 0] - mid[0]) < 1.5 * half) & (np.abs(p[:, 1] - mouth_y) < 0.5 * d)
            & (behind > depth * d) & (p[:, 2] < mid[2]))
    if not cand.any():
        return np.zeros(0, dtype=np.int64)
    mask = np.zeros(len(v), dtype=bool)
    mask[used[cand]] = True
    seed_at = mid - np.array([0.0, 0.0, 0.3 * d])
    gap = np.linalg.norm(p[cand] - seed_at, axis=1)
    if gap.min() > 0.4 * d:
        return np.zeros(0, dtype=np.int64)
    seeds = used[cand][[int(np.argmin(gap))]]
    sub = f[mask[f].all(axis=1)]
    if not len(sub):
        return np.zeros(0, dtype=np.int64)
    keep = [piece for piece in _pieces(sub, len(v)) if np.isin(seeds, piece).any()]
    return np.unique(np.concatenate(keep)) if keep else np.zeros(0, dtype=np.int64)


PART_FIELDS = frozenset({"tongue_out", "jaw_forward", "jaw_left", "jaw_right"})
"""Fields that move a part rather than skin: they keep their part vertices (the tongue put out,
the lower teeth and gums slid with the mandible)."""


def ride_on_skin(found: FileParts, skeleton: Skeleton, fields: Sequence[MuscleField], *,
                 jaw: int, jaw_share: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[Skeleton, tuple[MuscleField, ...]]:
    """The skin weights and muscle fields with the parts moving as parts do.

    Riders (``found.anchors >= 0``) take their anchor's joints, weights and muscle
    displacement; eyeballs keep the eye joints ``build_skeleton`` gave them; the mouth socket
    keeps its graded jaw weight; upper teeth and gums and the eye sockets move with the head
    only, lower teeth, lower gums and the tongue with the jaw (joint ``jaw``) at weight 1
    (``jaw_share``, (indices, weights): those weights spread over a seam joining the two,
    ``jaw_share.mouth_part_jaw_weights``). No
    other part vertex is in any muscle field, except the fields of ``PART_FIELDS``, which move
    a part itself (the tongue put out).
    """
    joints, weights = skeleton.joints.copy(), skeleton.weights.copy()
    for name, idx in found.parts.items():
        if name.startswith(("teeth_", "gums_", "tongue", "eye_socket_")):
            joints[idx] = 0
            weights[idx] = 0.0
            if name.endswith("_lower") or name == "tongue":
                joints[idx, 1] = jaw
                weights[idx, 1] = 1.0
            else:
                weights[idx, 0] = 1.0
    if jaw_share is not None:
        idx, w = jaw_share
        joints[idx] = 0
        joints[idx, 1] = np.where(w > 0.0, jaw, 0)
        weights[idx] = 0.0
        weights[idx, 0], weights[idx, 1] = 1.0 - w, w
    riders = np.flatnonzero(found.anchors >= 0)
    anchor = found.anchors[riders]
    joints[riders] = joints[anchor]
    weights[riders] = weights[anchor]
    not_skin = found.not_skin
    out = []
    for m in fields:
        keep = ~not_skin[m.indices] if m.name not in PART_FIELDS else np.ones(len(m.indices), dtype=bool)
        idx, disp = m.indices[keep], m.displacement[keep]
        pos = np.searchsorted(idx, anchor)
        hit = pos < len(idx)
        hit[hit] = idx[pos[hit]] == anchor[hit]
        if hit.any():
            idx = np.concatenate([idx, riders[hit]])
            disp = np.concatenate([disp, disp[pos[hit]]])
            s = np.argsort(idx, kind="stable")
            idx, disp = idx[s], disp[s]
        out.append(MuscleField(m.name, idx, np.ascontiguousarray(disp)))
    return replace(skeleton, joints=joints, weights=weights), tuple(out)


def skin_regions(found: FileParts, regions: Sequence[WrinkleField]) -> tuple[WrinkleField, ...]:
    """The wrinkle regions on the skin only: a part's vertices (an eyeball or a lash a
    region's support reaches) are taken out of every region; a region left empty is dropped."""
    not_skin = found.not_skin
    out = []
    for w in regions:
        keep = ~not_skin[w.indices]
        if keep.all():
            out.append(w)
        elif keep.any():
            out.append(replace(w, indices=w.indices[keep], v=w.v[keep], rest_offset=w.rest_offset[keep],
                               target_lo=w.target_lo[keep], target_hi=w.target_hi[keep], weight=w.weight[keep],
                               normal=np.ascontiguousarray(w.normal[keep]), shift=np.ascontiguousarray(w.shift[keep]),
                               _default=None))
    return tuple(out)


def _mask(parts, n):
    mask = np.zeros(n, dtype=bool)
    for idx in parts.values():
        mask[idx] = True
    return mask


def _tongue(v, f, piece, teeth, mid_x, d) -> np.ndarray:
    """(k,) bool: the tongue among gum-and-tongue vertices: the largest connected set of those
    farther than 0.12 eye distances from every tooth whose middle lies within 0.1 eye
    distances of the midline (none without teeth)."""
    if not teeth or not piece.size:
        return np.zeros(len(piece), dtype=bool)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(v[np.concatenate(teeth)]).query(v[piece])
    far = np.zeros(len(v), dtype=bool)
    far[piece[dist > 0.12 * d]] = True
    sub = f[far[f].all(axis=1)]
    best = np.zeros(0, dtype=np.int64)
    for p in _pieces(sub, len(v)) if len(sub) else []:
        if abs(float(v[p, 0].mean()) - mid_x) < 0.1 * d and len(p) > len(best):
            best = p
    return np.isin(piece, best)


def _upper_by_teeth(v, piece, upper_teeth, lower_teeth, mouth_y) -> np.ndarray:
    """(k,) bool: the gum vertices nearer an upper tooth than a lower one (with teeth of
    one row only, or none: above the mouth's height)."""
    if not upper_teeth or not lower_teeth or not piece.size:
        return v[piece, 1] >= mouth_y
    from scipy.spatial import cKDTree

    d_up, _ = cKDTree(v[np.concatenate(upper_teeth)]).query(v[piece])
    d_lo, _ = cKDTree(v[np.concatenate(lower_teeth)]).query(v[piece])
    return d_up < d_lo


def _closest_on_skin(points: np.ndarray, v: np.ndarray, faces: np.ndarray, k: int = 8) -> np.ndarray:
    """(n, 3) the closest point to each of ``points`` on the triangles ``faces``, searched
    among the faces around its ``k`` nearest vertices (all points at once)."""
    from scipy.spatial import cKDTree

    used = np.unique(faces)
    _, near = cKDTree(v[used]).query(points, k=min(k, used.size))
    near = used[near.reshape(len(points), -1)]
    # each vertex's faces, padded to the largest valence (-1)
    corner_v = faces.ravel()
    order = np.argsort(corner_v, kind="stable")
    owner = (np.arange(corner_v.size) // 3)[order]
    start = np.searchsorted(corner_v[order], np.arange(len(v)))
    count = np.bincount(corner_v, minlength=len(v))
    width = int(count.max())
    slot = np.arange(width)
    table = np.where(slot < count[:, None], owner[np.minimum(start[:, None] + slot, corner_v.size - 1)], -1)
    cand = table[near].reshape(len(points), -1)  # (n, k * width) face ids or -1
    ok = cand >= 0
    row, col = np.nonzero(ok)
    tri = v[faces[cand[row, col]]]
    q = closest_on_triangles(points[row], tri[:, 0], tri[:, 1], tri[:, 2])
    d = np.full(cand.shape, np.inf)
    d[row, col] = np.linalg.norm(q - points[row], axis=1)
    best = np.argmin(d, axis=1)
    out = np.empty_like(points)
    pick = d[np.arange(len(points)), best]
    hit = np.isfinite(pick)
    flat = np.full(cand.shape, -1, dtype=np.int64)
    flat[row, col] = np.arange(len(row))
    out[hit] = q[flat[np.arange(len(points)), best][hit]]
    return out


def _pieces(faces: np.ndarray, n: int) -> list[np.ndarray]:
    """The connected pieces (vertex indices, sorted) of the triangles ``faces``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if not len(faces):
        return []
    a, b = faces.ravel(), np.roll(faces, 1, axis=1).ravel()
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    used = np.unique(faces)
    order = np.argsort(label[used], kind="stable")
    used, lab = used[order], label[used][order]
    cuts = np.flatnonzero(np.diff(lab)) + 1
    return np.split(used, cuts)


def _anchors(v: np.ndarray, f: np.ndarray, piece: np.ndarray, skin: np.ndarray, skin_faces: np.ndarray) -> np.ndarray:
    """The skin vertex each vertex of a riding piece follows.

    The piece's roots are its vertices closest to the skin's surface (within a quarter of the
    way from the closest to the farthest); a root follows the skin vertex nearest to its
    closest point on the skin; every other vertex follows the root it is nearest to through
    the piece, so a lash's tip follows the same skin as the lash's root, wherever the tip
    points."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    closest = _closest_on_skin(v[piece], v, skin_faces)
    dist = np.linalg.norm(closest - v[piece], axis=1)
    lo, hi = float(dist.min()), float(dist.max())
    roots = np.flatnonzero(dist <= lo + 0.25 * (hi - lo))
    _, near = cKDTree(v[skin]).query(closest)
    local = np.full(len(v), -1, dtype=np.int64)
    local[piece] = np.arange(len(piece))
    rows = f[(local[f] >= 0).all(axis=1)]
    if not len(rows):
        return skin[near]
    edges = np.sort(np.stack([local[rows].ravel(), local[np.roll(rows, 1, axis=1)].ravel()], axis=1), axis=1)
    a, b = np.unique(edges, axis=0).T  # each edge once (a COO matrix sums repeated entries)
    length = np.linalg.norm(v[piece[a]] - v[piece[b]], axis=1) + 1e-12
    graph = coo_matrix((length, (a, b)), shape=(len(piece),) * 2).tocsr()
    _, _, source = dijkstra(graph, directed=False, indices=roots, min_only=True, return_predecessors=True)
    source = np.where(source >= 0, source, np.arange(len(piece)))  # (a piece always reaches a root)
    return skin[near[source]]
