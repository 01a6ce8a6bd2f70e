"""A head's parts from its own file: eyeballs, teeth, gums, lashes and the eyes' thin shells.

A production head comes in parts, one material (OBJ ``usemtl``) or group (``g`` / ``o``) each:
the skin, the eyeballs (sclera, iris, cornea), the teeth, the gums and tongue, the eyelashes,
and thin shells around the eyes (tear lines, occlusion shells). They do not move like skin:

- **eyeballs** turn rigidly about the eye centres with the gaze (``eye_*`` joints), and
  neither a blink nor a muscle moves them;
- **upper teeth and gums** stay with the skull, **lower teeth and gums** (and the tongue)
  turn rigidly with the jaw; no muscle moves them (a smile does not push the teeth);
- **lashes, brows and the eyes' shells** ride on the skin they sit on: every vertex follows
  one skin vertex (its *anchor*): the same joint weights and the same muscle displacement, so
  the upper lashes turn with the closing lid as one piece and the tear line stays on the lid
  margin;
- **blend shells** (``eyeblend``: soft transitions drawn over the eye corners) stay where they
  are, as in the model they come from.

What a part is comes from its name (``PART_KINDS``: keywords, case and separators ignored);
which side, and upper or lower, from where it lies in the rig frame: left / right by the side
of the face's midline its connected piece is on (the subject's left is +X), upper / lower by
the eye corners' height (lashes) or the mouth's (teeth), and for the gums vertex by vertex,
by the nearer row of teeth (upper and lower gums and the tongue are often one piece). Whatever no keyword names is skin.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..errors import MeshError
from ..runtime.fields import MuscleField, Skeleton, WrinkleField

__all__ = ["PART_KINDS", "FileParts", "part_kind", "file_parts", "face_kinds", "ride_on_skin", "skin_regions"]

PART_KINDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # (kind, keywords) in the order they are tried: "eyelash" is a lash, not an eye
    ("lash", ("lash",)),
    ("brow", ("brow",)),
    ("blend", ("eyeblend",)),
    ("shell", ("lacrimal", "tear", "occlusion", "meniscus", "caruncle")),
    ("gums", ("gum", "tongue")),
    ("teeth", ("teeth", "tooth")),
    ("eyeball", ("sclera", "iris", "pupil", "cornea", "eyeball", "eyewhite", "eye")),
)
"""Kinds of part and the keywords that name them in a material or group name."""

_SKIN_WORDS = ("socket", "lid", "skin", "face", "head")  # "eyesocket", "eyelid": skin


def part_kind(name: str) -> str | None:
    """The kind of part (``PART_KINDS``) a material or group name names, or None for skin.

    >>> part_kind("M_IrisLeft"), part_kind("M_EyeLashes"), part_kind("M_Face")
    ('eyeball', 'lash', None)
    """
    key = re.sub(r"[^a-z]", "", name.lower())
    for kind, words in PART_KINDS:
        if any(w in key for w in words):
            if kind == "eyeball" and any(w in key for w in _SKIN_WORDS):
                return None
            return kind
    return None


def face_kinds(n_faces: int, *, face_material=None, materials: Sequence[str] = (), face_group=None,
               groups: Sequence[str] = ()) -> np.ndarray:
    """(F,) the kind of part each face belongs to (an index into ``PART_KINDS``; -1: skin),
    from its material's name, else its group's."""
    kinds = [k for k, _ in PART_KINDS]
    out = np.full(n_faces, -1, dtype=np.int64)
    for labels, names in ((face_group, groups), (face_material, materials)):  # material wins
        if labels is None or not len(names):
            continue
        labels = np.asarray(labels, dtype=np.int64)
        if labels.shape != (n_faces,):
            raise MeshError(f"expected ({n_faces},) face labels, got shape {labels.shape}")
        table = np.array([-1] + [(-1 if part_kind(n) is None else kinds.index(part_kind(n))) for n in names])
        named = table[labels + 1]
        out = np.where(labels >= 0, named, out)
    return out


@dataclass(frozen=True)
class FileParts:
    """The parts found in a mesh's file, rig vertex indices (the mesh's order).

    parts : name -> (k,) int64 sorted vertex indices: ``eyeball_left``, ``teeth_upper``,
        ``gums_lower``, ``lashes_upper_left``, ``eye_shell_right``, ``brows``, ...
    anchors : (V,) int64, for a vertex that rides on the skin the skin vertex it follows,
        else -1
    """

    parts: Mapping[str, np.ndarray]
    anchors: np.ndarray

    @property
    def not_skin(self) -> np.ndarray:
        """(V,) bool: the vertices of every part (none of them is moved by a muscle itself)."""
        mask = np.zeros(len(self.anchors), dtype=bool)
        for idx in self.parts.values():
            mask[idx] = True
        return mask


def file_parts(vertices: np.ndarray, faces: np.ndarray, kinds: np.ndarray,
               landmarks: Mapping[str, np.ndarray]) -> FileParts:
    """The parts of a mesh whose faces are labelled with ``kinds`` (``face_kinds``).

    vertices : (V, 3) m, rig frame; faces : (F, 3) int64; kinds : (F,) int64
    landmarks : rig frame, the required names (``landmarks.REQUIRED_LANDMARKS``)
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    kinds = np.asarray(kinds, dtype=np.int64)
    if kinds.shape != (len(f),):
        raise MeshError(f"expected ({len(f)},) face kinds, got shape {kinds.shape}")
    n = len(v)
    names = [k for k, _ in PART_KINDS]
    lm = {k: np.asarray(p, dtype=np.float64) for k, p in landmarks.items()}
    mid_x = 0.5 * float(lm["eye_inner_left"][0] + lm["eye_inner_right"][0])
    eye_y = {s: 0.5 * float(lm[f"eye_inner_{s}"][1] + lm[f"eye_outer_{s}"][1]) for s in ("left", "right")}
    mouth_y = float(np.mean([lm[k][1] for k in ("mouth_left", "mouth_right", "upper_lip", "lower_lip")]))
    # a vertex is in a part when every face around it is (a vertex a part shares with the skin is skin)
    skin_vertex = np.zeros(n, dtype=bool)
    skin_vertex[f[kinds < 0].ravel()] = True
    out: dict[str, list[np.ndarray]] = {}
    riders: list[np.ndarray] = []
    gums: list[np.ndarray] = []

    def add(name, idx):
        idx = idx[~skin_vertex[idx]]
        if idx.size:
            out.setdefault(name, []).append(idx)

    for kind_index, kind in enumerate(names):
        sel = kinds == kind_index
        if not sel.any():
            continue
        for piece in _pieces(f[sel], n):
            centre = v[piece].mean(axis=0)
            side = "left" if centre[0] >= mid_x else "right"
            if kind == "eyeball":
                add(f"eyeball_{side}", piece)
            elif kind == "teeth":
                add("teeth_upper" if centre[1] >= mouth_y else "teeth_lower", piece)
            elif kind == "gums":
                gums.append(piece)
            elif kind == "lash":
                add(f"lashes_{'upper' if centre[1] >= eye_y[side] else 'lower'}_{side}", piece)
                riders.append(piece)
            elif kind == "brow":
                add("brows", piece)
                riders.append(piece)
            elif kind == "shell":
                add(f"eye_shell_{side}", piece)
                riders.append(piece)
            else:  # blend
                add(f"eye_blend_{side}", piece)
    for piece in gums:  # after the teeth: a gum vertex goes with the nearest tooth
        upper = _upper_by_teeth(v, piece, out.get("teeth_upper", []), out.get("teeth_lower", []), mouth_y)
        add("gums_upper", piece[upper])
        add("gums_lower", piece[~upper])
    parts = {k: np.unique(np.concatenate(p)) for k, p in sorted(out.items())}
    anchors = np.full(n, -1, dtype=np.int64)
    skin = np.flatnonzero(~_mask(parts, n))
    riders = [p[~skin_vertex[p]] for p in riders]
    skin_faces = f[kinds < 0]
    if skin.size and len(skin_faces):
        for piece in riders:
            if piece.size:
                anchors[piece] = _anchors(v, f, piece, skin, skin_faces)
    return FileParts(parts, anchors)


def ride_on_skin(file: FileParts, skeleton: Skeleton, fields: Sequence[MuscleField], *,
                 jaw: int) -> tuple[Skeleton, tuple[MuscleField, ...]]:
    """The skin weights and muscle fields with the file's parts moving as parts do.

    Riders (``file.anchors >= 0``) take their anchor's joints, weights and muscle
    displacement; eyeballs keep the eye joints ``build_skeleton`` gave them; upper teeth and
    gums and the blend shells move with the head only, lower teeth and gums with the jaw
    (joint index ``jaw``) at weight 1; no other part vertex is in any muscle field.
    """
    joints, weights = skeleton.joints.copy(), skeleton.weights.copy()
    for name, idx in file.parts.items():
        if name.startswith(("teeth_", "gums_", "eye_blend_")):
            joints[idx] = 0
            weights[idx] = 0.0
            if name.endswith("_lower"):
                joints[idx, 1] = jaw
                weights[idx, 1] = 1.0
            else:
                weights[idx, 0] = 1.0
    riders = np.flatnonzero(file.anchors >= 0)
    anchor = file.anchors[riders]
    joints[riders] = joints[anchor]
    weights[riders] = weights[anchor]
    not_skin = file.not_skin
    out = []
    for m in fields:
        keep = ~not_skin[m.indices]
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


def skin_regions(file: FileParts, regions: Sequence[WrinkleField]) -> tuple[WrinkleField, ...]:
    """The wrinkle regions on the skin only: a part's vertices (an eyeball or a lash a
    region's support reaches) are taken out of every region; a region left empty is dropped."""
    not_skin = file.not_skin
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


def _upper_by_teeth(v, piece, upper_teeth, lower_teeth, mouth_y) -> np.ndarray:
    """(k,) bool: the gum vertices nearer an upper tooth than a lower one (with teeth of
    one row only, or none: above the mouth's height)."""
    if not upper_teeth or not lower_teeth:
        return v[piece, 1] >= mouth_y
    from scipy.spatial import cKDTree

    d_up, _ = cKDTree(v[np.concatenate(upper_teeth)]).query(v[piece])
    d_lo, _ = cKDTree(v[np.concatenate(lower_teeth)]).query(v[piece])
    return d_up < d_lo


def _closest_on_skin(points: np.ndarray, v: np.ndarray, faces: np.ndarray, k: int = 8) -> np.ndarray:
    """(n, 3) the closest point to each of ``points`` on the triangles ``faces``, searched
    among the faces around its ``k`` nearest vertices (all points at once)."""
    from scipy.spatial import cKDTree

    from ..head.topology import _closest_on_triangles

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
    q = _closest_on_triangles(points[row], tri[:, 0], tri[:, 1], tri[:, 2])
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
    edges = np.sort(np.stack([local[rows].ravel(), local[np.roll(rows, 1, axis=1)].ravel()], axis=1), axis=1)
    a, b = np.unique(edges, axis=0).T  # each edge once (a COO matrix sums repeated entries)
    length = np.linalg.norm(v[piece[a]] - v[piece[b]], axis=1) + 1e-12
    graph = coo_matrix((length, (a, b)), shape=(len(piece),) * 2).tocsr()
    _, _, source = dijkstra(graph, directed=False, indices=roots, min_only=True, return_predecessors=True)
    source = np.where(source >= 0, source, np.arange(len(piece)))  # (a piece always reaches a root)
    return skin[near[source]]
