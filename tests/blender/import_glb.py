"""Run by a Python with the ``bpy`` wheel: import a .glb with Blender's bundled glTF importer
and write what Blender made of it as JSON: the importer's result, the face's vertex count, its
shape keys, armatures, actions, and the face's world-space vertices (metres, Blender's Z-up
frame) at the given scene frames, raw float32 (frames x vertices x 3) to OUT.f32.

Usage: python import_glb.py FILE.glb OUT [FRAME ...]
"""

import json
import sys

import bpy
import numpy as np

path, out, *frames = sys.argv[1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
try:
    result = sorted(bpy.ops.import_scene.gltf(filepath=path))
    error = None
except RuntimeError as exc:  # the importer refuses the file (e.g. an extension it lacks)
    result, error = [], str(exc)
report = {"result": result, "error": error, "blender": bpy.app.version_string}
faces = [o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys]
if faces:
    face = faces[0]
    report["vertices"] = len(face.data.vertices)
    report["shape_keys"] = [k.name for k in face.data.shape_keys.key_blocks][1:]  # after "Basis"
    report["armatures"] = [o.name for o in bpy.data.objects if o.type == "ARMATURE"]
    report["actions"] = sorted(a.name for a in bpy.data.actions)
    report["fps"] = bpy.context.scene.render.fps
    rows = []
    for f in map(int, frames or ["0"]):
        bpy.context.scene.frame_set(f)
        ev = face.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mw = np.array(face.matrix_world)
        co = np.array([v.co for v in ev.data.vertices], dtype=np.float64)
        rows.append(co @ mw[:3, :3].T + mw[:3, 3])
    np.asarray(rows, dtype=np.float32).tofile(out + ".f32")
with open(out + ".json", "w") as fh:
    json.dump(report, fh)
