"""Run inside Blender's Python (bpy): import a .glb, wire its wrinkle maps with the script of the
maps folder, set one wrinkle shape key, print what was built as one JSON line (RESULT ...)."""
import json, sys, runpy
import bpy
glb, folder = sys.argv[1], sys.argv[2]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=glb)
face = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.data.shape_keys is not None][0]
mod = runpy.run_path(folder + "/blender_wrinkle_maps.py")
nodes = mod["wire"](face, __import__("pathlib").Path(folder))
g = bpy.data.node_groups["ShiwaWrinkleMaps"]
key = face.data.shape_keys.key_blocks["wrinkle_forehead_left"]
key.value = 0.7
bpy.context.view_layer.update()
node = nodes[0]
mat = node.id_data
bsdf = [n for n in mat.nodes if n.type == "BSDF_PRINCIPLED"][0]
out = {"placed": len(nodes), "inputs": [s.name for s in node.inputs],
       "types": sorted({n.type for n in g.nodes}), "normal_linked": bsdf.inputs["Normal"].is_linked,
       "drivers": len(mat.animation_data.drivers) if mat.animation_data else 0,
       "forehead_left": node.inputs["forehead_left"].default_value,
       "images": sorted(i.name for i in bpy.data.images)}
print("RESULT " + json.dumps(out))
