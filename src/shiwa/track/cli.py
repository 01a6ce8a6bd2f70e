"""``shiwa landmarks``: the 18 named landmarks of a head mesh, found by face tracking, written as
a landmarks file (``docs/formats.md``), with a picture of them to check.

    shiwa landmarks head.obj --out head.landmarks.json --preview head.landmarks.png
"""

from __future__ import annotations

import json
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


def cli_landmarks(args) -> int:
    from ..render.offscreen import save_png
    from .placement import place_landmarks
    from .preview import preview_image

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
    if preview is not None:
        save_png(preview_image(placement), preview)
        print(preview)
    return 0
