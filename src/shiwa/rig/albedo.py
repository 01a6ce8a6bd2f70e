"""Per-vertex albedo of a rig's named parts: skin, lips, the inside of the mouth, the
eyeballs' sclera, iris and pupil, and the parts a head's file names (``rig.parts``): teeth,
gums, tongue, lashes, brows and the mouth socket; and the faces drawn opaque
(``opaque_faces``: not the eyes' thin shells, ``shell_*``, which engines draw transparent).

The offscreen renderer draws it (``render(..., colors=rig_albedo(rig))``) and the glTF
export writes it as the vertex colour COLOR_0, so pictures and the viewer agree. All colours
are linear RGB in [0, 1] (glTF's vertex colours are linear too; no conversion is needed).
"""

from __future__ import annotations

import numpy as np

__all__ = ["rig_albedo", "opaque_faces", "SKIN_ALBEDO", "LIP_ALBEDO", "MOUTH_ALBEDO", "SCLERA_ALBEDO",
           "IRIS_ALBEDO", "PUPIL_ALBEDO", "IRIS_RADIUS", "PUPIL_RADIUS", "TEETH_ALBEDO", "GUM_ALBEDO", "TONGUE_ALBEDO",
           "HAIR_ALBEDO", "TRANSPARENT_PARTS"]

#: Linear albedos of the parts a rig may name.
SKIN_ALBEDO = (0.60, 0.36, 0.25)  # the offscreen renderer's skin material (``render.offscreen.SKIN``)
LIP_ALBEDO = (0.50, 0.22, 0.19)
MOUTH_ALBEDO = (0.22, 0.07, 0.07)
SCLERA_ALBEDO = (0.78, 0.74, 0.70)
IRIS_ALBEDO = (0.16, 0.09, 0.05)
PUPIL_ALBEDO = (0.01, 0.01, 0.01)
TEETH_ALBEDO = (0.72, 0.68, 0.58)
GUM_ALBEDO = (0.45, 0.13, 0.12)
TONGUE_ALBEDO = (0.52, 0.16, 0.15)
HAIR_ALBEDO = (0.03, 0.02, 0.015)  # lashes and brows
IRIS_RADIUS = 0.0058  # metres, a typical adult iris (about 11.7 mm across)
PUPIL_RADIUS = 0.0020


#: Part-name prefixes -> albedo, for the parts a head's file names (``shiwa.rig.parts``).
FILE_PART_ALBEDO = (("teeth_", TEETH_ALBEDO), ("gums_", GUM_ALBEDO), ("tongue", TONGUE_ALBEDO),
                    ("lashes_", HAIR_ALBEDO), ("brows", HAIR_ALBEDO), ("mouth_socket", MOUTH_ALBEDO),
                    ("mouth_cover", MOUTH_ALBEDO))

#: Parts drawn transparent in engines (thin shells over the eyes), left out of opaque pictures.
TRANSPARENT_PARTS = ("shell_",)  # ``shiwa.rig.parts.TRANSPARENT_ROLES``


def _has_coloured_parts(parts) -> bool:
    prefixes = ("eyeball_", "lips_") + tuple(p for p, _ in FILE_PART_ALBEDO)
    return any(k.startswith(prefixes) or k == "mouth_inner" for k in parts)


def opaque_faces(rig) -> np.ndarray:
    """(F', 3) the rig's faces but those of the parts engines draw transparent
    (``TRANSPARENT_PARTS``: the eyes' tear lines, occlusion and blend shells), which an opaque
    renderer would draw over the eyes."""
    faces = np.asarray(rig.faces)
    parts = getattr(rig, "parts", None) or {}
    hide = np.zeros(len(rig.rest_vertices), dtype=bool)
    for name, idx in parts.items():
        if name.startswith(TRANSPARENT_PARTS):
            hide[np.asarray(idx)] = True
    if not hide.any():
        return faces
    return faces[~hide[faces].all(axis=1)]


def rig_albedo(rig, *, skin=SKIN_ALBEDO, paint: bool = False) -> np.ndarray | None:
    """Per-vertex albedo ``(V, 3)`` (linear RGB) for a rig that names its parts (``rig.parts``:
    name -> vertex indices, over ``rig.rest_vertices``): ``skin`` everywhere, lips and the
    inside of the mouth tinted, eyeballs with sclera, iris and pupil (placed about each
    eyeball's forward (+Z) axis in the rest pose, through the landmark ``eye_center_<side>``
    when the rig has it, so they turn with the eyes). None when the rig names none of these
    parts (plain skin: the material's own colour). ``paint``: brows, lips and lash lines painted
    where the head has none (``paint.face_paint``; needs the eye corners' landmarks), so a
    face tracker sees them; never None then."""
    parts = getattr(rig, "parts", None) or {}
    rest = np.asarray(rig.rest_vertices)
    if not _has_coloured_parts(parts) and not paint:
        return None
    skin = np.asarray(skin, dtype=np.float64)
    if skin.shape != (3,) or not np.all(np.isfinite(skin)) or skin.min() < 0 or skin.max() > 1:
        from ..errors import ShiwaError

        raise ShiwaError(f"expected skin as linear RGB, three numbers in [0, 1], got {skin.tolist()}")
    albedo = np.tile(skin, (rest.shape[0], 1))
    for name in ("lips_upper", "lips_lower"):
        if name in parts:
            albedo[np.asarray(parts[name])] = LIP_ALBEDO
    if "mouth_inner" in parts:
        albedo[np.asarray(parts["mouth_inner"])] = MOUTH_ALBEDO
    for name, idx in parts.items():
        for prefix, colour in FILE_PART_ALBEDO:
            if name.startswith(prefix):
                albedo[np.asarray(idx)] = colour
    cover = parts.get("mouth_cover")
    if cover is not None and len(cover):
        # the lips' inner edge, where the cover sheet meets them, in the mouth's colour too:
        # across an open mouth the sheet then reads as the mouth's inside
        faces = np.asarray(rig.faces)
        on = np.zeros(len(rest), dtype=bool)
        on[np.asarray(cover)] = True
        rim = np.zeros(len(rest), dtype=bool)
        rim[faces[on[faces].any(axis=1)].ravel()] = True
        rim &= ~on
        albedo[rim] = MOUTH_ALBEDO
    for side in ("left", "right"):
        idx = parts.get(f"eyeball_{side}")
        if idx is None or len(idx) == 0:
            continue
        idx = np.asarray(idx)
        p = rest[idx]
        centre = np.asarray(getattr(rig, "landmarks", {}).get(f"eye_center_{side}", p.mean(axis=0)), dtype=np.float64)
        rel = p - centre
        # distance from the forward axis, on the front half of the ball only
        off_axis = np.hypot(rel[:, 0], rel[:, 1])
        front = rel[:, 2] > 0
        colour = np.where(front & (off_axis < IRIS_RADIUS), 1, 0) + np.where(front & (off_axis < PUPIL_RADIUS), 1, 0)
        albedo[idx] = np.choose(colour[:, None], [np.asarray(SCLERA_ALBEDO), np.asarray(IRIS_ALBEDO), np.asarray(PUPIL_ALBEDO)])
    if paint:
        from .paint import face_paint

        albedo = face_paint(rig, albedo)
    return albedo
