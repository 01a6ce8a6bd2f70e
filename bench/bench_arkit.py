"""The ARKit controls against a production head's own blendshapes of the same names.

The ICT-FaceKit generic head (``shared/data/meshes/ict-facekit``, see its SOURCE.txt) comes with
its artists' 57 ARKit-named blendshapes as displacements in the OBJ's ``v`` order. The head is
rigged with ``shiwa.build_rig``, its parts found from the file (the gaze turns the eyeballs;
no muscle moves what sits on bone; the lower teeth slide with the jaw), and
for each ARKit name the rig's displacement at weight 1 (``original_vertices(evaluate({name: 1}))
- original_vertices(rest)``, cm, the OBJ's order) is compared with ICT's:

- ``cosine``: of the two (V, 3) fields flattened, over every vertex but the eyeballs' (skin,
  mouth socket, teeth, lashes alike: a lid that moves without its lashes, or lips whose inner
  side stays behind, is rightly penalised). The eyeballs are left out because ICT's blendshapes
  never move them (its eyes turn by joints; the bench checks it), so its ``eyeLook*`` are the
  lids' share of a gaze only; the figures over all vertices are printed beside;
- ``ratio``: ``|shiwa| / |ICT|``, the norms of the flattened fields over the same vertices.

ICT's ``_L`` / ``_R`` are ARKit's ``Left`` / ``Right`` (the subject's own); ARKit's
``browInnerUp`` is ICT's ``browInnerUp_L + browInnerUp_R``; ICT has no ``tongueOut``.
Targets: median cosine >= 0.8, every control >= 0.5, every ratio within 0.7-1.4.

Not a speed benchmark, and not a test: a measure of how closely muscles placed from 18
landmarks come to what artists made for the same names on a real head.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ICT = REPO.parent / "shared" / "data" / "meshes" / "ict-facekit"
TARGET_MEDIAN, TARGET_MIN, TARGET_RATIO = 0.8, 0.5, (0.7, 1.4)

# 0-based inclusive vertex ranges from SOURCE.txt: the eyeballs (Sclera + Iris), left out of
# the comparison (ICT's blendshapes never move them)
EYEBALLS = {"eyeball_left": (21451, 23020), "eyeball_right": (23021, 24590)}
N_VERTICES = 26719
SKIN_END = 11248  # SOURCE.txt: the face, head and neck are vertices 0-11247 (the skin tests/test_quality.py measures)


def _missing() -> str | None:
    for name in ("generic_neutral_mesh.obj", "landmarks.json", "expression_deltas.npz"):
        if not (ICT / name).is_file():
            return f"the ICT-FaceKit head is not at {ICT} (missing {name})"
    return None


def ict_names(arkit: str, table) -> list[str]:
    """ICT's blendshape names summing to an ARKit one: ``eyeBlinkLeft`` -> ``eyeBlink_L``,
    ``jawLeft`` -> ``jawLeft`` (ICT keeps ARKit's name where the side is the motion's, not
    the face's), ``browInnerUp`` / ``cheekPuff`` -> their ``_L`` + ``_R`` halves; [] if none."""
    if arkit in table:
        return [arkit]
    for side, tag in (("Left", "_L"), ("Right", "_R")):
        if arkit.endswith(side) and arkit[: -len(side)] + tag in table:
            return [arkit[: -len(side)] + tag]
    halves = [arkit + "_L", arkit + "_R"]
    return halves if all(h in table for h in halves) else []


def reference_deltas() -> dict[str, np.ndarray]:
    """ARKit name -> ICT's (V, 3) displacement (cm, the OBJ's ``v`` order)."""
    data = np.load(ICT / "expression_deltas.npz")
    table = {str(n): d.astype(np.float64) for n, d in zip(data["names"], data["deltas"])}
    from shiwa.runtime.controls import ARKIT_BLENDSHAPES

    out = {}
    for a in ARKIT_BLENDSHAPES:
        names = ict_names(a, table)
        if names:
            out[a] = sum(table[n] for n in names)
    return out


def eyeball_vertices() -> np.ndarray:
    """(V,) bool: the eyeballs' vertices (SOURCE.txt's Sclera + Iris ranges)."""
    mask = np.zeros(N_VERTICES, dtype=bool)
    for lo, hi in EYEBALLS.values():
        mask[lo : hi + 1] = True
    return mask


def rig_ict(progress: bool = False):
    import shiwa

    # the head's parts (eyeballs, teeth, gums, tongue, lashes, shells) are found from the file
    # itself, as for any user's head; passing SOURCE.txt's ranges gives the same table
    return shiwa.build_rig(ICT / "generic_neutral_mesh.obj", ICT / "landmarks.json", progress=progress)


def _cos_ratio(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
    a, b = a.ravel(), b.ravel()
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    cos = float(a @ b / (na * nb)) if na > 0 and nb > 0 else 0.0
    return cos, (na / nb if nb > 0 else float("nan")), na, nb


def compare(rig, reference: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """ARKit name -> {"cosine", "ratio", "shiwa_cm", "ict_cm", "cosine_all", "ratio_all"}.

    ``cosine`` / ``ratio`` leave the eyeballs out: ICT's blendshapes never move an eyeball
    vertex (its eyes are turned by joints, outside the blendshapes; checked here), so its
    ``eyeLook*`` are the lids' and the skin's share of a gaze only, and comparing shiwa's turned
    eyeballs with ICT's still ones would measure that convention, not the face. Every other
    vertex (skin, mouth socket, teeth, lashes, the eye's shells) counts. ``*_all``: over every
    vertex, eyeballs included."""
    rest = rig.original_vertices(rig.rest_vertices)
    eyes = eyeball_vertices()
    out = {}
    for name, ref in reference.items():
        if np.abs(ref[eyes]).max() > 0:
            raise AssertionError(f"ICT's {name} moves an eyeball vertex: the comparison's premise fails")
        mine = rig.original_vertices(rig.evaluate({name: 1.0}))[:N_VERTICES] - rest[:N_VERTICES]
        cos, ratio, na, nb = _cos_ratio(mine[~eyes], ref[~eyes])
        cos_all, ratio_all, _, _ = _cos_ratio(mine, ref)
        out[name] = {"cosine": cos, "ratio": ratio, "shiwa_cm": na, "ict_cm": nb,
                     "cosine_all": cos_all, "ratio_all": ratio_all}
    return out


def reference_quality(reference: dict[str, np.ndarray]) -> dict[str, tuple[int, int]]:
    """ARKit name -> (folded faces, creased edges) of ICT's *own* blendshape on its skin, by the
    measure the rig is held to (``shiwa.rig.quality.measure_deformation``: a face whose normal
    turns past 90 degrees, an edge whose dihedral angle grows by more than 30): how an artist's
    shapes for the same names fare on it."""
    from shiwa.mesh import load_mesh
    from shiwa.rig.quality import measure_deformation

    m = load_mesh(ICT / "generic_neutral_mesh.obj")
    v = np.asarray(m.vertices, dtype=np.float64)[:N_VERTICES]
    f = np.asarray(m.faces)
    f = f[(f < SKIN_END).all(axis=1)]
    out = {}
    for name, d in reference.items():
        r = measure_deformation(v, v + d, f)
        out[name] = (int(len(r.folded_faces)), int(len(r.crease_edges)))
    return out


def summary(table: dict[str, dict[str, float]]) -> dict:
    cos = np.array([r["cosine"] for r in table.values()])
    ratio = np.array([r["ratio"] for r in table.values()])
    lo, hi = TARGET_RATIO
    return {
        "controls": len(table),
        "median_cosine": float(np.median(cos)),
        "min_cosine": float(cos.min()),
        "below_0.5": int((cos < TARGET_MIN).sum()),
        "median_ratio": float(np.median(ratio)),
        "ratio_out_of_range": int(((ratio < lo) | (ratio > hi)).sum()),
        "target_median_met": bool(np.median(cos) >= TARGET_MEDIAN),
        "target_min_met": bool(cos.min() >= TARGET_MIN),
        "target_ratio_met": bool(((ratio >= lo) & (ratio <= hi)).all()),
    }


def print_table(table, summ) -> None:
    print(f"  {'ARKit control':<22} {'cosine':>7} {'ratio':>6}   (all vertices: cosine ratio)")
    for name, r in table.items():
        flag = "" if r["cosine"] >= TARGET_MIN and TARGET_RATIO[0] <= r["ratio"] <= TARGET_RATIO[1] else " *"
        print(f"  {name:<22} {r['cosine']:7.3f} {r['ratio']:6.2f}{flag:2}   {r['cosine_all']:7.3f} {r['ratio_all']:6.2f}")
    print(f"  median cosine {summ['median_cosine']:.3f} (target >= {TARGET_MEDIAN}), min {summ['min_cosine']:.3f} "
          f"(target >= {TARGET_MIN}), {summ['below_0.5']} below {TARGET_MIN}; median ratio "
          f"{summ['median_ratio']:.2f}, {summ['ratio_out_of_range']} outside {TARGET_RATIO[0]}-{TARGET_RATIO[1]}")
    met = [k for k in ("target_median_met", "target_min_met", "target_ratio_met") if summ[k]]
    unmet = [k for k in ("target_median_met", "target_min_met", "target_ratio_met") if not summ[k]]
    print(f"  targets met: {', '.join(m[7:-4] for m in met) or 'none'}; not met: {', '.join(m[7:-4] for m in unmet) or 'none'}")


def main(quick: bool = False) -> dict:
    reason = _missing()
    if reason:
        print(f"arkit benchmark skipped: {reason}")
        return {"skipped": reason}
    t0 = time.perf_counter()
    rig = rig_ict()
    build_s = time.perf_counter() - t0
    reference = reference_deltas()
    table = compare(rig, reference)
    summ = summary(table)
    print(f"  ICT head rigged in {build_s:.1f} s; {len(table)} ARKit controls compared over its "
          f"{N_VERTICES - int(eyeball_vertices().sum())} vertices but the eyeballs (tongueOut: no ICT blendshape)")
    print_table(table, summ)
    own = reference_quality(reference)
    bad = {k: v for k, v in own.items() if v != (0, 0)}
    print(f"  ICT's own shapes by the rig's fold/crease measure: {len(bad)} of {len(own)} fold or crease its skin "
          f"({sum(1 for v in own.values() if v[0])} fold); the most: "
          + ", ".join(f"{k} {a}/{b}" for k, (a, b) in sorted(bad.items(), key=lambda kv: -kv[1][0])[:6]))
    return {"summary": summ, "controls": table, "reference_quality": own}


if __name__ == "__main__":  # python bench/bench_arkit.py [--json PATH]
    import json

    result = main()
    if "--json" in sys.argv:
        from shiwa.atomic import write_atomic

        write_atomic(sys.argv[sys.argv.index("--json") + 1], json.dumps(result, indent=2).encode())
