"""``shiwa landmarks``: the 18 named landmarks of a head mesh, found by face tracking, written as
a landmarks file (``docs/formats.md``), with a picture of them to check.

    shiwa landmarks head.obj --out head.landmarks.json --preview head.landmarks.png
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from ..atomic import check_writable, write_atomic
from ..errors import ShiwaError

__all__ = ["cli_landmarks", "write_landmarks"]

HELP = """Find the 18 landmarks build_rig needs (nose_tip, forehead_top, glabella, chin, the eyes'
corners, the mouth's corners, the lips, three points along each brow) without clicks: the mesh
is rendered from its six axis directions (+Z first, glTF's forward) and the view where the
face tracker finds the most symmetric face is taken as the front; then the face is rendered
straight on and from four views a few degrees off, tracked in each, and the tracked points are
cast back onto the mesh's skin (a ray landing on an eyeball, a lash or an eye's shell gives the
skin nearest it). Each landmark is the median of its casts. Any units (m, cm, mm) and any
orientation. Needs the track extra (pip install 'shiwa[track]')."""


def write_landmarks(placement, path, *, mesh_name: str | None = None) -> Path:
    """Write a ``Placement``'s landmarks as a landmarks JSON file, atomically."""
    text = json.dumps(placement.as_json(mesh_name=mesh_name), indent=1) + "\n"
    return write_atomic(Path(path), text.encode("utf-8"))


def distances_mm(found, reference) -> dict[str, float]:
    """Each landmark's distance from the ``reference`` one (both name -> (3,) points in one
    mesh's frame), in millimetres at head scale: scaled so the reference's eye distance (between
    the means of each eye's corners) is the adult 63 mm."""
    import numpy as np

    from ..rig.landmarks import REQUIRED_LANDMARKS, TYPICAL_EYE_DISTANCE

    eyes = float(np.linalg.norm(0.5 * (reference["eye_inner_left"] + reference["eye_outer_left"])
                                - 0.5 * (reference["eye_inner_right"] + reference["eye_outer_right"])))
    if not eyes > 0:
        raise ShiwaError("--compare: expected reference landmarks with the eyes apart, got both eyes at one point")
    scale = 1000.0 * TYPICAL_EYE_DISTANCE / eyes
    return {n: float(np.linalg.norm(np.asarray(found[n]) - np.asarray(reference[n]))) * scale for n in REQUIRED_LANDMARKS}


def cli_landmarks(args) -> int:
    from ..render.offscreen import save_png
    from .placement import place_landmarks
    from .landmarks_preview import preview_image

    out = Path(args.out)
    if out.suffix.lower() != ".json":
        raise ShiwaError(f"--out: expected a .json path, got {str(out)!r}")
    check_writable(out, what="--out landmarks file")
    preview = None if getattr(args, "preview", None) is None else Path(args.preview)
    if preview is not None:
        if preview.suffix.lower() != ".png":
            raise ShiwaError(f"--preview: expected a .png path, got {str(preview)!r}")
        check_writable(preview, what="--preview PNG")
    mesh = Path(args.mesh)
    placement = place_landmarks(mesh, size=int(args.size), jitter=not args.no_jitter, progress=True)
    write_landmarks(placement, out, mesh_name=mesh.name)
    spread = max(placement.spread.values()) / placement.eye_distance
    print(f"{mesh.name}: 18 landmarks from {placement.renders} renders (front: the mesh's {placement.view} axis; "
          f"the views agree within {spread:.1%} of the eye distance) -> {out}")
    reference = None
    if getattr(args, "compare", None) is not None:
        from ..mesh import load_mesh
        from ..rig.landmarks import load_landmarks

        reference = load_landmarks(args.compare, load_mesh(mesh).vertices)
        err = distances_mm(placement.landmarks, reference)
        print(f"distance from {args.compare}, mm at head scale (its eye distance = 63 mm):")
        for name, e in err.items():
            print(f"  {name:18s} {e:5.1f}")
        values = list(err.values())
        print(f"  median {statistics.median(values):.1f}, mean {statistics.fmean(values):.1f}, largest "
              f"{max(values):.1f}; {sum(v <= 3.0 for v in values)} of {len(values)} within 3 mm")
    if preview is not None:
        save_png(preview_image(placement, reference=reference), preview)
        print(preview)
    return 0
