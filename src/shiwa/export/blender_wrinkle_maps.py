"""Blender: wire shiwa's wrinkle maps into an imported face (a script Blender runs).

``shiwa export --out face.glb --maps-dir maps/`` writes this file into ``maps/`` beside the
maps. Import ``face.glb`` (File > Import > glTF 2.0), select the face, then run this script
(Scripting > Open > Run Script, or ``blender --python maps/blender_wrinkle_maps.py -- FOLDER``).
It builds a node group ``ShiwaWrinkleMaps``: per normal map an Image Texture (Non-Color) and a
Normal Map node (tangent space, the file's UV map) whose strength is the map's factor, the sum
over its regions of ``weight * mask`` (each mask channel from the RGBA mask textures); the
maps' tilts added to the geometry normal and normalised. Each region's weight input is driven
by its shape key ``wrinkle_<region>`` (whose value is the region's time weight ``R(t; n_t)``,
animated by the file's clips), and the group's output feeds the Normal input of every
Principled BSDF of the face's materials.

Only Blender's own ``bpy`` is used; nothing here is imported by shiwa itself.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

GROUP = "ShiwaWrinkleMaps"


def _folder() -> Path:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if argv:
        return Path(argv[0])
    here = globals().get("__file__")
    return Path(here).parent if here else Path.cwd()


def build_group(meta: dict, folder: Path, uv_map: str):
    """The node group of the maps described by ``meta`` (``wrinkle_maps.json``)."""
    import bpy

    group = bpy.data.node_groups.get(GROUP) or bpy.data.node_groups.new(GROUP, "ShaderNodeTree")
    group.nodes.clear()
    group.interface.clear()
    for r in meta["regions"]:
        sock = group.interface.new_socket(r["region"], in_out="INPUT", socket_type="NodeSocketFloat")
        sock.default_value, sock.min_value, sock.max_value = 0.0, 0.0, 1.0
    group.interface.new_socket("Normal", in_out="OUTPUT", socket_type="NodeSocketVector")
    nodes, links = group.nodes, group.links
    inputs = nodes.new("NodeGroupInput")
    output = nodes.new("NodeGroupOutput")
    geometry = nodes.new("ShaderNodeNewGeometry")
    masks = []
    for m, name in enumerate(meta["masks"]):
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = bpy.data.images.load(str(folder / name), check_existing=True)
        tex.image.colorspace_settings.name = "Non-Color"
        tex.image.alpha_mode = "CHANNEL_PACKED"
        sep = nodes.new("ShaderNodeSeparateColor")
        links.new(tex.outputs["Color"], sep.inputs["Color"])
        masks.append((tex, sep))
    total = geometry.outputs["Normal"]
    for k, name in enumerate(meta["normals"]):
        factor = None
        for r in meta["regions"]:
            if r["normal"] != k:
                continue
            m, c = r["mask"]
            tex, sep = masks[m]
            channel = tex.outputs["Alpha"] if c == 3 else sep.outputs[c]
            mul = nodes.new("ShaderNodeMath")
            mul.operation = "MULTIPLY"
            links.new(inputs.outputs[r["region"]], mul.inputs[0])
            links.new(channel, mul.inputs[1])
            if factor is None:
                factor = mul.outputs[0]
            else:
                add = nodes.new("ShaderNodeMath")
                add.operation = "ADD"
                links.new(factor, add.inputs[0])
                links.new(mul.outputs[0], add.inputs[1])
                factor = add.outputs[0]
        if factor is None:
            continue
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = bpy.data.images.load(str(folder / name), check_existing=True)
        tex.image.colorspace_settings.name = "Non-Color"
        uv = nodes.new("ShaderNodeUVMap")
        uv.uv_map = uv_map
        links.new(uv.outputs["UV"], tex.inputs["Vector"])
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.space = "TANGENT"
        nmap.uv_map = uv_map
        links.new(tex.outputs["Color"], nmap.inputs["Color"])
        links.new(factor, nmap.inputs["Strength"])
        tilt = nodes.new("ShaderNodeVectorMath")  # this map's tilt of the normal
        tilt.operation = "SUBTRACT"
        links.new(nmap.outputs["Normal"], tilt.inputs[0])
        links.new(geometry.outputs["Normal"], tilt.inputs[1])
        add = nodes.new("ShaderNodeVectorMath")
        add.operation = "ADD"
        links.new(total, add.inputs[0])
        links.new(tilt.outputs["Vector"], add.inputs[1])
        total = add.outputs["Vector"]
    norm = nodes.new("ShaderNodeVectorMath")
    norm.operation = "NORMALIZE"
    links.new(total, norm.inputs[0])
    links.new(norm.outputs["Vector"], output.inputs["Normal"])
    return group


def wire(obj, folder: Path) -> list:
    """Build the group for ``obj`` (the imported face) and plug it into its materials;
    returns the group nodes placed."""
    import bpy

    meta = json.loads((folder / "wrinkle_maps.json").read_text())
    uv_map = obj.data.uv_layers.active.name if obj.data.uv_layers else "UVMap"
    group = build_group(meta, folder, uv_map)
    keys = obj.data.shape_keys
    placed = []
    for slot in obj.material_slots:
        mat = slot.material
        if mat is None or not mat.use_nodes:
            continue
        bsdfs = [n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED"]
        if not bsdfs:
            continue
        node = mat.node_tree.nodes.new("ShaderNodeGroup")
        node.node_tree = group
        node.label = "shiwa wrinkle maps"
        for bsdf in bsdfs:
            mat.node_tree.links.new(node.outputs["Normal"], bsdf.inputs["Normal"])
        for r in meta["regions"]:
            if keys is None or r["target"] not in keys.key_blocks:
                continue
            fcurve = node.inputs[r["region"]].driver_add("default_value")
            var = fcurve.driver.variables.new()
            var.name = "w"
            var.targets[0].id_type = "KEY"
            var.targets[0].id = keys
            var.targets[0].data_path = f'key_blocks["{r["target"]}"].value'
            fcurve.driver.expression = "w"
        placed.append(node)
    return placed


if __name__ == "__main__":
    import bpy

    face = bpy.context.active_object
    if face is None or face.type != "MESH":
        meshes = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.data.shape_keys is not None]
        face = meshes[0] if meshes else None
    if face is None:
        raise SystemExit("select the imported face (a mesh with shape keys) and run the script again")
    print(f"shiwa: wrinkle maps wired into {len(wire(face, _folder()))} material(s) of {face.name}")
