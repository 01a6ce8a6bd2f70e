"""``shiwa check``: what a rig makes of a head, before anything is exported from it.

A technical artist bringing their own head wants to know, in one run: which parts the file's
groups and materials were read as, how far the mesh was refined, and which controls fold a
triangle over or crease the skin outside the wrinkle lines at full weight (``rig.quality``),
and where: near which landmark, on which of *their* file's vertices (its own order, so they
can be selected in Blender or Maya). ``--json`` keeps all of it for a pipeline, ``--strict``
fails the run when anything folds or creases, ``--where`` draws the worst controls with the
trouble in red, ``--sheet`` the six presets to look at.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ..errors import ShiwaError

__all__ = ["CONTROL_SETS", "check_report", "cli_check", "control_set", "write_trouble_sheet"]

CONTROL_SETS = ("all", "presets", "arkit", "facs", "actuators")
"""The names ``--controls`` accepts for a whole set (else a comma-separated list of controls)."""


def control_set(spec: str | None) -> tuple[str, ...]:
    """The control names ``spec`` stands for: one of ``CONTROL_SETS`` or ``NAME,NAME,...``."""
    from ..runtime.actuators import ACTUATORS
    from ..runtime.controls import ACTION_UNITS, ALL_CONTROLS, ARKIT_BLENDSHAPES, CONTROL_MAP, PRESETS

    sets = {"all": ALL_CONTROLS, "presets": PRESETS, "arkit": ARKIT_BLENDSHAPES, "facs": ACTION_UNITS,
            "actuators": ACTUATORS}
    if spec is None or spec == "":
        return tuple(ALL_CONTROLS)
    if spec in sets:
        return tuple(sets[spec])
    names = tuple(n.strip() for n in spec.split(",") if n.strip())
    unknown = [n for n in names if n not in CONTROL_MAP]
    if not names or unknown:
        import difflib

        bad = unknown[0] if unknown else spec
        near = difflib.get_close_matches(bad, list(CONTROL_MAP), n=3)
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise ShiwaError(f"--controls: expected one of {', '.join(CONTROL_SETS)} or control names separated by "
                         f"commas, got {bad!r}{hint}")
    return names


def _nearest_landmarks(points: np.ndarray, landmarks: Mapping[str, np.ndarray], most: int = 2) -> list[str]:
    """The landmarks nearest the points, the one nearest most of them first (at most ``most``:
    a fault on both sides of the face names both sides)."""
    names = sorted(landmarks)
    where = np.array([landmarks[n] for n in names], dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    nearest = np.argmin(np.linalg.norm(p[:, None, :] - where[None, :, :], axis=2), axis=1)
    count = np.bincount(nearest, minlength=len(names))
    order = [int(k) for k in np.argsort(-count, kind="stable") if count[k] > 0]
    return [names[k] for k in order[:most]]


def check_report(rig, controls: Iterable[str] | None = None, *, progress: bool = False) -> dict:
    """A JSON-ready account of ``rig``: its mesh, its parts and, for every control of
    ``controls`` (default all) that folds or creases at weight 1, the counts, the largest
    normal turn and crease growth, the landmark nearest the trouble and the input file's own
    vertex indices there (vertices refinement added are counted, not listed)."""
    from .quality import rig_quality

    report = rig_quality(rig, controls, progress=progress)
    n_file = int(rig.n_mesh_vertices)
    file_index = rig.order  # rig vertex -> the (refined) mesh's own index; < n_file: the file's
    failing = []
    for r in sorted(report.failing(), key=lambda r: (-(r.folds + r.creases), -r.max_growth)):
        verts = r.vertices(rig.faces)
        mesh_idx = np.asarray(file_index)[verts]
        own = np.sort(mesh_idx[mesh_idx < n_file])
        failing.append({
            "control": r.control, "folded_faces": r.folds, "creased_edges": r.creases,
            "max_turn_deg": round(r.max_turn, 2), "max_growth_deg": round(r.max_growth, 2),
            "near": _nearest_landmarks(rig.rest_vertices[verts], rig.landmarks),
            "file_vertices": own.tolist(), "refined_vertices": int(len(verts) - len(own)),
        })
    return {
        "vertices": int(len(rig.rest_vertices)), "file_vertices": n_file,
        "triangles": int(len(rig.faces)),
        "parts": {name: int(len(idx)) for name, idx in sorted(rig.parts.items())},
        "crease_limit_deg": report.crease_limit,
        "controls_checked": len(report.results),
        "clean": len(report.results) - len(failing),
        "failing": failing,
    }


def write_trouble_sheet(rig, report: dict, path, *, count: int = 4, tile: int = 384) -> Path:
    """A PNG of the ``count`` worst failing controls of ``report`` (``check_report``; one per
    distinct motion), each at weight 1: the whole face, then the trouble close up from the
    front and three-quarter, the vertices of its folded faces and creased edges in red,
    labelled; None when nothing fails."""
    from PIL import Image, ImageDraw

    from ..render.cli import opaque_faces, rig_camera, rig_colors
    from ..render.offscreen import render, save_png

    from ..render.camera import frame_mesh
    from .landmarks import eye_distance
    from .quality import rig_quality

    # one picture per distinct motion (jaw, AU27 and jawOpen are one and the same)
    worst, seen = [], []
    for item in report["failing"]:
        act = rig.activations({item["control"]: 1.0})
        if act not in seen:
            seen.append(act)
            worst.append(item)
        if len(worst) == count:
            break
    if not worst:
        return None
    base = rig_colors(rig)
    base = np.full((len(rig.rest_vertices), 3), 0.72) if base is None else np.asarray(base, dtype=np.float64)
    faces = opaque_faces(rig)
    pad = 0.35 * eye_distance(rig.landmarks)
    sheet = Image.new("RGB", (tile * 3, tile * len(worst)), (24, 26, 30))
    draw = ImageDraw.Draw(sheet)
    for row, item in enumerate(worst):
        r = rig_quality(rig, [item["control"]]).results[0]
        x, n = rig.evaluate_with_normals({item["control"]: 1.0})
        col = base.copy()
        trouble = r.vertices(rig.faces)
        col[trouble] = (0.9, 0.05, 0.05)
        lo, hi = x[trouble].min(axis=0) - pad, x[trouble].max(axis=0) + pad
        box = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
        # the whole face to see what the control does, then the trouble close up
        cams = [rig_camera(rig, view="three-quarter", size=(tile, tile))]
        cams += [frame_mesh(box, view=v, size=(tile, tile)) for v in ("front", "three-quarter")]
        for k, cam in enumerate(cams):
            img = render(x, faces, n, camera=cam, size=(tile, tile), colors=col, cull_back=True)
            sheet.paste(Image.fromarray(img), (k * tile, row * tile))
        draw.text((10, row * tile + 8), f"{item['control']}: {item['folded_faces']} folded, "
                  f"{item['creased_edges']} creased", fill=(235, 235, 235))
    return save_png(np.asarray(sheet), path)


def _print(report: dict, source: str, top: int) -> None:
    refined = report["vertices"] - report["file_vertices"]
    print(f"head: {source}: {report['file_vertices']:,} vertices in the file"
          + (f", {report['vertices']:,} once refined" if refined > 0 else "")
          + f", {report['triangles']:,} triangles")
    parts = report["parts"]
    print("parts: " + (", ".join(f"{k} {v:,}" for k, v in parts.items()) if parts else "none (all skin)"))
    n, bad = report["controls_checked"], report["failing"]
    print(f"checked {n} controls at weight 1: {report['clean']} clean, {len(bad)} fold a triangle or crease the "
          f"skin (> {report['crease_limit_deg']:g} deg outside the wrinkle lines)")
    for r in bad[:top]:
        print(f"  {r['control']:32s} {r['folded_faces']:5d} folded {r['creased_edges']:5d} creased  "
              f"max growth {r['max_growth_deg']:6.1f} deg  near {', '.join(r['near'])}")
    if len(bad) > top:
        print(f"  ... and {len(bad) - top} more (--json lists them all, with the file's vertices)")


def cli_check(args) -> int:
    """``shiwa check``: the rig's reading of a head and the controls that fold or crease it."""
    from ..atomic import check_writable, write_atomic
    from ..render.cli import load_rig

    controls = control_set(getattr(args, "controls", None))
    json_out = Path(args.json) if getattr(args, "json", None) else None
    sheet = Path(args.sheet) if getattr(args, "sheet", None) else None
    where = Path(args.where) if getattr(args, "where", None) else None
    if where is not None:
        if where.suffix.lower() != ".png":
            raise ShiwaError(f"--where: expected a .png path, got {str(where)!r}")
        check_writable(where, what="--where PNG")
    if json_out is not None:
        check_writable(json_out, what="--json")
    if sheet is not None:
        if sheet.suffix.lower() != ".png":
            raise ShiwaError(f"--sheet: expected a .png path, got {str(sheet)!r}")
        check_writable(sheet, what="--sheet PNG")
    mesh = getattr(args, "mesh", None)
    rig = load_rig(mesh, getattr(args, "landmarks", None), getattr(args, "quality", None), progress=True)
    report = check_report(rig, controls, progress=True)
    report["head"] = str(mesh) if mesh else f"the built-in head ({getattr(args, 'quality', None) or 'high'})"
    _print(report, report["head"], int(getattr(args, "top", 12)))
    if json_out is not None:
        write_atomic(json_out, (json.dumps(report, indent=1) + "\n").encode())
        print(f"wrote {json_out}")
    if where is not None:
        if write_trouble_sheet(rig, report, where) is None:
            print(f"nothing folds or creases: {where} not written")
        else:
            print(f"wrote {where}")
    if sheet is not None:
        from ..demo import write_expression_sheet

        write_expression_sheet(rig, sheet, view="front")
        print(f"wrote {sheet}")
    return 1 if getattr(args, "strict", False) and report["failing"] else 0
