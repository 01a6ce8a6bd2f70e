"""The demo's .glb sizes, and what takes the bytes.

Exports the built-in head's demo performance (``demo_timeline``, 30 fps) at the demo's level of
detail (``shiwa.demo.GLB_QUALITY``) three ways: the full file (float32 positions, the viewer's
per-vertex wrinkle data), the lean file ``shiwa demo`` writes (``positions="int16"``, no viewer
data) and the lean file compressed (``EXT_meshopt_compression``), and prints for each the bytes
per kind of data: the mesh's attributes and indices, the morph targets' POSITION and NORMAL
values and their sparse indices, the viewer's wrinkle data, the clips. Compressed views count
their encoded bytes. The "high" head's lean files are measured too, for comparison.

Targets (issue 10): the demo's lean file <= 8 MB, compressed <= 3 MB. Not a speed benchmark:
sizes are deterministic; ``quick`` uses the built-in head's ``"low"`` quality only.
"""

from __future__ import annotations

import json
import struct
import tempfile
from collections import Counter
from pathlib import Path

TARGET_PLAIN_MB, TARGET_COMPRESSED_MB = 8.0, 3.0


def breakdown(path: Path) -> Counter:
    """Bytes per kind of data in a .glb (compressed views: their encoded bytes)."""
    data = path.read_bytes()
    n_json = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n_json])
    kinds: dict[int, str] = {}
    labels: dict[int, str] = {}
    for p in doc["meshes"][0]["primitives"]:
        for attr, i in p["attributes"].items():
            labels[i] = f"mesh {attr}"
        labels[p["indices"]] = "mesh indices"
        for t in p.get("targets", []):
            for attr, i in t.items():
                labels[i] = f"targets {attr}"
    for i, a in enumerate(doc["accessors"]):
        label = labels.get(i, "viewer data" if "." in a.get("name", "") and a.get("name", "").split(".")[-1]
                           in ("indices", "v", "rest_offset", "target_lo", "target_hi", "weight", "normal", "shift")
                           else "clips and skin")
        if "bufferView" in a:
            kinds.setdefault(a["bufferView"], label)
        if "sparse" in a:
            kinds.setdefault(a["sparse"]["indices"]["bufferView"], "targets sparse indices")
            kinds.setdefault(a["sparse"]["values"]["bufferView"], label)
    out: Counter = Counter()
    for i, view in enumerate(doc["bufferViews"]):
        view = view.get("extensions", {}).get("EXT_meshopt_compression", view)
        out[kinds.get(i, "images")] += view["byteLength"]
    out["JSON"] = n_json
    return out


def _measure(rig, timeline, tmp: Path, prefix: str, kinds=("full", "lean", "lean+compress")) -> dict:
    from shiwa.export.gltf import export_gltf

    lean = {"positions": "int16", "viewer_data": False}
    options = {"full": {}, "lean": lean, "lean+compress": {"compress": True, **lean}}
    results = {}
    for name in kinds:
        try:
            path = export_gltf(rig, tmp / f"{prefix}-{name}.glb", animation=timeline, fps=30, **options[name])
        except Exception as exc:  # no meshopt: the compressed size is not measured
            print(f"  {prefix} {name} skipped: {exc}")
            continue
        size = path.stat().st_size
        parts = breakdown(path)
        print(f"  {prefix} {name}: {size / 1e6:.2f} MB ({len(rig.rest_vertices):,} vertices)")
        for kind, n in parts.most_common():
            print(f"    {kind:26s} {n / 1e6:6.3f} MB")
        results[name] = {"bytes": size, "parts": dict(parts), "vertices": len(rig.rest_vertices)}
    return results


def main(quick: bool = False) -> dict:
    from shiwa.anim.timeline import demo_timeline
    from shiwa.demo import GLB_QUALITY
    from shiwa.rig.build import default_rig

    quality = "low" if quick else GLB_QUALITY
    timeline = demo_timeline()
    with tempfile.TemporaryDirectory(prefix="shiwa-bench-glb-") as tmp:
        results = _measure(default_rig(quality), timeline, Path(tmp), f"demo ({quality})")
        if not quick and quality != "high":
            results["high"] = _measure(default_rig("high"), timeline, Path(tmp), "high", kinds=("lean", "lean+compress"))
    results["quality"] = quality
    results["lean_within_target"] = results["lean"]["bytes"] <= TARGET_PLAIN_MB * 1e6
    if "lean+compress" in results:
        results["compressed_within_target"] = results["lean+compress"]["bytes"] <= TARGET_COMPRESSED_MB * 1e6
    return results


if __name__ == "__main__":
    main()
