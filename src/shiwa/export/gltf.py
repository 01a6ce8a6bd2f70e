"""The rig (and an animation) as a binary glTF 2.0 file (.glb) that any glTF player shows.

Layout (docs/export.md): the vertex list in the mesh's own order (``layout``: the input's
vertices first, then refinement's, then a copy of each UV-seam vertex per extra UV); one mesh
node ``face`` with one primitive per material (``gltf_surface``), all sharing POSITION, NORMAL,
TEXCOORD_0, JOINTS_0, WEIGHTS_0 and, for a rig that names its parts, COLOR_0 (the linear
per-vertex albedo of ``rig.albedo.rig_albedo``: eyes and lips); one morph target per muscle field (POSITION deltas at
activation 1) and per wrinkle region (its ``D(n_s)``, eq. 4-5), then a NORMAL-only corrective per emotion preset
(``gltf_correctives``), as sparse accessors; a skin
with one joint node per skeleton joint; an optional animation ``performance`` of sampled
morph weights (a muscle's activation, a region's time weight ``R(t; n_t)``, eq. 6) and joint
rotations, LINEAR. glTF evaluates morphs in the bind pose and then skins, which is
``RigRuntime.evaluate``'s order, so a player reproduces shiwa's frames at the sample times.

The ``SHIWA_rig`` root extension carries what a player does not need but shiwa's viewer
does to rebuild the run time (controls, drivers, per-vertex wrinkle data for live ``n_s``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..errors import ExportError
from ..runtime.actuators import ACTUATORS
from ..runtime.fields import MuscleField, RigRuntime, WrinkleField
from ..mesh import vertex_normals
from .gltf_buffer import ARRAY_BUFFER as _ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER as _ELEMENT_ARRAY_BUFFER
from .gltf_buffer import MESHOPT, QUANTIZATION, GltfBuffer as _Buffer, cache_order
from .gltf_quantize import POSITION_CODINGS, position_grid
from .gltf_clips import arkit_weights, bake_animation, baked_n_s, preset_samples, rotation_quaternions
from .gltf_correctives import corrective_weights, mixed_pairs, preset_correctives
from .gltf_surface import TextureTable, gltf_material, primitive_groups
from .gltf_targets import arkit_targets, check_target_set, rig_targets
from .layout import VertexLayout, vertex_layout
from .samples import as_runtime, samples_from

__all__ = ["export_gltf", "bake_animation", "rotation_quaternions", "EXTENSION", "MESH_NODE"]

EXTENSION = "SHIWA_rig"
EXTENSION_VERSION = 1  # additions (targets, per-target normals) keep version 1 readable
MESH_NODE = "face"
ANIMATION = "performance"

def _skin_attributes(runtime: RigRuntime) -> tuple[np.ndarray, np.ndarray]:
    """JOINTS_0 (V, 4) and WEIGHTS_0 (V, 4) float32: duplicate joints merged (LBS is linear in
    the weights), unused slots on joint 0 with weight 0, each row's float32 sum 1."""
    sk = runtime.skeleton
    n_v, n_j = runtime.rest_vertices.shape[0], len(sk.names)
    joints = np.asarray(sk.joints)
    weights = np.asarray(sk.weights, dtype=np.float64)
    if joints.shape != (n_v, 4) or weights.shape != (n_v, 4):
        raise ExportError(f"expected (V, 4) skin joints and weights with V = {n_v}, got {joints.shape} and {weights.shape}")
    if joints.size and (joints.min() < 0 or joints.max() >= n_j):
        raise ExportError(f"expected skin joint indices in [0, {n_j}), got [{joints.min()}, {joints.max()}]")
    if not np.all(np.isfinite(weights)) or weights.min() < 0:
        raise ExportError("expected finite, non-negative skin weights")
    dense = np.zeros((n_v, max(n_j, 4)))  # at least 4 columns: four slots per vertex
    np.add.at(dense, (np.repeat(np.arange(n_v), 4), joints.ravel()), weights.ravel())
    total = dense.sum(axis=1)
    if np.any(np.abs(total - 1.0) > 1e-6):
        i = int(np.argmax(np.abs(total - 1.0)))
        raise ExportError(f"expected skin weights summing to 1 per vertex, got {total[i]} at vertex {i}")
    order = np.argsort(-dense, axis=1, kind="stable")[:, :4]
    w = np.take_along_axis(dense, order, axis=1) / total[:, None]
    j = np.where(w > 0, order, 0)
    w32 = w.astype(np.float32)
    w32[:, 0] += np.float32(1.0) - w32.sum(axis=1, dtype=np.float32)  # exact float32 sum
    jtype = np.uint8 if n_j <= 255 else np.uint16
    return j.astype(jtype), w32


# -- the file ----------------------------------------------------------------------------------
def _controls_metadata() -> tuple[dict, list]:
    """``controls.CONTROL_MAP`` as plain floats, and the emotion preset names."""
    from ..runtime.controls import CONTROL_MAP, PRESETS

    table = {name: {a: float(c) for a, c in row.items()} for name, row in CONTROL_MAP.items()}
    return table, list(PRESETS)


_WRINKLE_KEYS = ("v", "rest_offset", "target_lo", "target_hi", "weight", "normal", "shift")


def _wrinkle_accessors(buf: _Buffer, w: WrinkleField, layout: VertexLayout) -> dict[str, int]:
    """The region's per-vertex data (``WrinkleField`` fields, onto the file's vertices) as
    accessors; name -> index."""
    idx, *rows = layout.sparse(w.indices, *(getattr(w, key) for key in _WRINKLE_KEYS))
    arrays = {"indices": (idx.astype(np.uint32), "SCALAR")}
    for key, a in zip(_WRINKLE_KEYS, rows):
        if key in ("normal", "shift"):
            arrays[key] = (np.asarray(a, dtype=np.float32).reshape(-1, 3), "VEC3")
        else:
            arrays[key] = (np.asarray(a, dtype=np.float32), "SCALAR")
    return {k: buf.accessor(a, kind, name=f"{w.name}.{k}") for k, (a, kind) in arrays.items()}


def _vertices_metadata(buf: _Buffer, layout: VertexLayout, *, seams: bool = True) -> dict:
    """``SHIWA_rig.vertices``: how the file's vertex list relates to the user's mesh (with
    ``seams``, the accessor of each seam copy's source vertex, which no player reads)."""
    out = {"mesh": int(layout.n_mesh), "refined": int(layout.n_refined), "total": int(len(layout.source))}
    seams = layout.seam_sources if seams else np.zeros(0)
    if seams.size:
        out["seams"] = buf.accessor(seams.astype(np.uint32), "SCALAR", name="seams")
    return out


def _check_runtime(rt: RigRuntime) -> None:
    n_v = rt.rest_vertices.shape[0]
    if rt.rest_vertices.ndim != 2 or rt.rest_vertices.shape[1] != 3 or n_v == 0:
        raise ExportError(f"expected (V, 3) rest vertices, got {rt.rest_vertices.shape}")
    if not np.all(np.isfinite(rt.rest_vertices)):
        raise ExportError("expected finite rest vertices, got non-finite values")
    faces = np.asarray(rt.faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.size == 0 or faces.min() < 0 or faces.max() >= n_v:
        raise ExportError(f"expected (F, 3) faces indexing {n_v} vertices, got shape {faces.shape}")
    for field in (*rt.muscles, *rt.wrinkles):
        idx = np.asarray(field.indices)
        if idx.ndim != 1 or (idx.size and (np.any(np.diff(idx) <= 0) or idx[0] < 0 or idx[-1] >= n_v)):
            raise ExportError(f"expected sorted unique vertex indices in [0, {n_v}) for {field.name!r}")
        d = np.asarray(field.displacement if isinstance(field, MuscleField) else field.displacement())
        if d.shape != (idx.size, 3) or not np.all(np.isfinite(d)):
            raise ExportError(f"expected finite ({idx.size}, 3) displacements for {field.name!r}, got shape {d.shape}")
    for w in rt.wrinkles:
        k = np.asarray(w.indices).size
        for key in ("v", "rest_offset", "target_lo", "target_hi", "weight", "normal", "shift"):
            a = np.asarray(getattr(w, key))
            want = (k,) if a.ndim == 1 else (k, 3)
            if a.shape != want or key in ("normal", "shift") and a.ndim != 2 or not np.all(np.isfinite(a)):
                raise ExportError(f"expected finite {want} values for {w.name}.{key}, got shape {a.shape}")
        v = np.asarray(w.v)
        if v.size and (v.min() < 0.0 or v.max() > 1.0):
            raise ExportError(f"expected {w.name}.v in [0, 1], got values in [{v.min()}, {v.max()}]")
    if rt.wrinkles:
        count = np.bincount(np.concatenate([np.asarray(w.indices) for w in rt.wrinkles]), minlength=n_v)
        if count.max() > 2:
            i = int(np.argmax(count))
            regions = [w.name for w in rt.wrinkles if i in set(np.asarray(w.indices).tolist())]
            raise ExportError(f"expected each vertex in at most 2 wrinkle regions, got vertex {i} in {regions}")
    sk = rt.skeleton
    if "head" not in sk.names or sk.parents[sk.index("head")] != -1:
        raise ExportError(f"expected a skeleton whose root is 'head', got joints {sk.names}")
    names = [m.name for m in rt.muscles] + [f"wrinkle_{w.name}" for w in rt.wrinkles]
    if len(set(names)) != len(names):
        raise ExportError(f"expected unique muscle and wrinkle region names, got {names}")


def _vertex_colors(rig_or_runtime, colors, n_v: int, surface=None) -> np.ndarray | None:
    """COLOR_0 ``(V, 3)`` float32 linear RGB (rig order), or None: ``"auto"`` takes
    ``rig_albedo`` of a rig that names its parts (a bare ``RigRuntime`` has none), unless the
    rig's surface has materials of its own (a material library defines them: the user's look
    is not tinted)."""
    if isinstance(colors, str) and colors == "auto":
        if isinstance(rig_or_runtime, RigRuntime):
            return None
        if surface is not None and any(m.defined for m in surface.materials):
            return None
        from ..rig.albedo import rig_albedo

        colors = rig_albedo(rig_or_runtime)
    if colors is None:
        return None
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != (n_v, 3):
        raise ExportError(f"expected colors of shape {(n_v, 3)} (linear RGB per vertex), got {c.shape}")
    if not np.all(np.isfinite(c)) or c.min() < 0.0 or c.max() > 1.0:
        raise ExportError("expected colors as finite linear RGB values in [0, 1]")
    return c.astype(np.float32)


def _landmarks(rig_or_runtime) -> dict[str, list[float]] | None:
    """The rig's named rest points (rig frame, metres) as plain lists, or None."""
    lm = getattr(rig_or_runtime, "landmarks", None)
    if isinstance(rig_or_runtime, RigRuntime) or not lm:
        return None
    out = {}
    for key, p in lm.items():
        q = np.asarray(p, dtype=np.float64)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ExportError(f"expected landmark {key!r} as a finite (3,) point, got shape {q.shape}")
        out[str(key)] = [float(x) for x in q]
    return out


def export_gltf(rig_or_runtime, path, *, animation=None, fps: float = 30.0, name: str = MESH_NODE,
                colors="auto", targets: str = "rig", presets: bool = True, compress: bool = False,
                viewer_data: bool = True, positions: str = "float32", correctives: bool = True,
                wrinkle_maps: bool = True, map_size: int = 1024, wrinkle_shading: str = "both",
                progress: bool = False) -> Path:
    """Write the rig (a ``FaceRig`` or ``RigRuntime``) as a .glb at ``path``; return the path.

    animation : None, a Timeline (sampled at ``fps``), a Capture, or a list of Frames (or of
        ``Sample``) baked as the clip ``performance``.
    name : the mesh node's name (the viewer looks for ``face``).
    colors : vertex colours COLOR_0: "auto" (``rig.albedo.rig_albedo`` of a rig that names
        its parts: eyes and lips), None (none), or ``(V, 3)`` linear RGB in [0, 1]. With
        colours the material's base colour is white, so COLOR_0 is the albedo.
    targets : "rig" (one morph target per muscle and wrinkle region, and a skin: exact for any
        mix of controls) or "arkit" (the 52 ARKit blendshapes, each the rig's response at 1,
        joint motion included; no skin). Every target has POSITION and NORMAL deltas
        (``gltf_targets``).
    presets : with rig targets, one clip per emotion preset (``PRESET_CLIP_S`` long, named
        as the preset) after ``performance``.
    compress : encode the buffer with ``EXT_meshopt_compression`` (needs ``meshopt``).
    viewer_data : write the wrinkle regions' per-vertex data that only shiwa's viewer reads
        (live ``n_s``); without it no accessor is left that the validator reports unused,
        and the viewer plays the file with the baked targets.
    positions : "float32" (metres) or "int16": POSITION and the morph POSITION deltas as
        normalised shorts on a 10 um grid (``gltf_quantize``; 5 um rounding), the grid undone
        by the inverse bind matrices (by the node transform without a skin); needs
        ``viewer_data=False`` (the viewer's per-vertex wrinkle data is in metres). A mesh too
        large for the grid within 0.01 mm keeps float32.
    correctives : with rig targets, one NORMAL-only target per emotion preset, and one per pair
        of presets the animation mixes (``gltf_correctives``), correcting what a player's
        linear blend of normal deltas gets wrong where the targets overlap; weighted in the
        clips by the presets' values.

    wrinkle_maps : for a rig whose surface has UVs (the built-in head's, or a user's mesh's)
        and wrinkle regions, embed each region's fold at weight 1 as a tangent-space normal
        map with a mask (``gltf_maps``, ``SHIWA_rig.wrinkleMaps``). Whenever the surface has
        UVs, ``colors="auto"`` and shiwa's part colours give the albedo as the skin's base
        colour texture instead of COLOR_0. ``map_size``: their texels per side (a power of
        two).
    wrinkle_shading : "both" (the wrinkle targets keep their NORMAL deltas, so players that do
        not blend the maps still shade the folds), or "maps" (with maps: the wrinkle targets
        carry positions only, for an engine whose material blends the maps, which would
        otherwise add the fold's slope twice where the mesh resolves it).
    progress : a progress bar while the wrinkle maps are baked.

    A ``FaceRig``'s ``landmarks`` go into ``SHIWA_rig.landmarks`` (rig frame, metres).

    Units metres, glTF frame. Written atomically.
    """
    check_target_set(targets)
    if positions not in POSITION_CODINGS:
        raise ExportError(f"expected positions among {list(POSITION_CODINGS)}, got {positions!r}")
    if positions == "int16" and viewer_data:
        raise ExportError("expected viewer_data=False with positions='int16' (the viewer's per-vertex wrinkle "
                          "data is in metres, not on the position grid), got viewer_data=True")
    if wrinkle_shading not in ("both", "maps"):
        raise ExportError(f"expected wrinkle_shading 'both' or 'maps', got {wrinkle_shading!r}")
    rt = as_runtime(rig_or_runtime)
    _check_runtime(rt)
    samples = None if animation is None else samples_from(animation, fps=fps, regions=[w.name for w in rt.wrinkles])
    n_s = {w.name: w.n_s for w in rt.wrinkles} if samples is None else baked_n_s(rt, samples)
    skinned = targets == "rig"

    buf = _Buffer()
    layout = vertex_layout(rig_or_runtime)
    src = layout.source
    rest_rig = np.asarray(rt.rest_vertices, dtype=np.float64)
    rest = rest_rig[src]
    n_v = rest.shape[0]
    normals = vertex_normals(rest_rig, np.asarray(rt.faces, dtype=np.int64))[src]
    textured = layout.uv is not None and not isinstance(rig_or_runtime, RigRuntime)
    if textured:
        from .gltf_maps import check_map_size

        map_size = check_map_size(map_size)
    albedo_image = _albedo_image(rig_or_runtime, colors, layout.surface, map_size) if textured else None
    vertex_colors = None if albedo_image is not None else _vertex_colors(rig_or_runtime, colors, len(rest_rig),
                                                                         layout.surface)
    if vertex_colors is not None:
        vertex_colors = vertex_colors[src]
    landmarks = _landmarks(rig_or_runtime)
    target_list = rig_targets(rt, n_s) if skinned else arkit_targets(rt)
    fixes = preset_correctives(rt, target_list, mixed_pairs(samples)) if skinned and correctives else []
    target_list = [*target_list, *(c.target for c in fixes)]
    reach = max((float(np.abs(t.position).max()) for t in target_list if t.position.size), default=0.0)
    grid = position_grid(rest, reach) if positions == "int16" else None
    attributes = {
        "POSITION": buf.positions(rest, grid),
        "NORMAL": buf.unit_vectors(normals),
    }
    if skinned:
        joints, weights = _skin_attributes(rt)
        attributes["JOINTS_0"], attributes["WEIGHTS_0"] = buf.skin(joints[src], weights[src])
    if layout.uv is not None:  # glTF's UV origin is the image's top left: v flipped
        attributes["TEXCOORD_0"] = buf.texcoords(np.column_stack([layout.uv[:, 0], 1.0 - layout.uv[:, 1]]))
    if vertex_colors is not None:
        attributes["COLOR_0"] = buf.colors(vertex_colors)
    itype = np.uint16 if n_v <= 0xFFFF else np.uint32
    textures = TextureTable(buf)
    albedo = None if albedo_image is None else textures.image(albedo_image, "albedo")
    primitives, materials = [], []
    for m, rows in primitive_groups(layout.surface, len(layout.faces)):
        material = None if m < 0 else layout.surface.materials[m]
        materials.append(gltf_material(material, vertex_colors=vertex_colors is not None,
                                       textures=textures if layout.uv is not None else None, albedo=albedo))
        tris = cache_order(layout.faces[rows]) if compress else layout.faces[rows]
        indices = buf.accessor(tris.astype(itype).ravel(), "SCALAR", target=_ELEMENT_ARRAY_BUFFER)
        primitives.append({"attributes": attributes, "indices": indices, "mode": 4, "material": len(materials) - 1})

    maps_entry = None
    if textured and wrinkle_maps and rt.wrinkles:
        maps_entry = _wrinkle_maps(buf, textures, rig_or_runtime, rt, map_size, progress=progress)
    gltf_targets, target_names = [], []
    fold_targets = {f"wrinkle_{w.name}" for w in rt.wrinkles} if maps_entry and wrinkle_shading == "maps" else set()
    for t in target_list:
        idx, d, dn = layout.sparse(t.indices, t.position, t.normal)
        gltf_targets.append(buf.sparse_target(n_v, idx, d, None if t.name in fold_targets else dn, name=t.name,
                                              grid=grid))
        target_names.append(t.name)

    mesh = {"name": name, "primitives": primitives}
    if gltf_targets:
        for primitive in primitives:
            primitive["targets"] = gltf_targets
        mesh["weights"] = [0.0] * len(gltf_targets)
        mesh["extras"] = {"targetNames": target_names}

    # joints: node 0 is the mesh, nodes 1 + j the joints; translation = pivot - parent pivot
    sk = rt.skeleton
    pivots = np.asarray(sk.pivots, dtype=np.float64)
    nodes = [{"name": name, "mesh": 0}]
    if grid is not None and not skinned:  # the grid back to metres (a skinned mesh: in the IBMs)
        nodes[0]["translation"] = [float(x) for x in grid.offset]
        nodes[0]["scale"] = [float(grid.scale)] * 3
    roots: list[int] = []
    if skinned:
        nodes[0]["skin"] = 0
        for j, (jname, parent) in enumerate(zip(sk.names, sk.parents)):
            rel = pivots[j] - (pivots[parent] if parent >= 0 else 0.0)
            node = {"name": jname, "translation": [float(x) for x in rel]}
            children = [1 + c for c, p in enumerate(sk.parents) if p == j]
            if children:
                node["children"] = children
            nodes.append(node)
        roots = [1 + j for j, p in enumerate(sk.parents) if p < 0]

    doc: dict = {
        "asset": {"version": "2.0", "generator": "shiwa"},
        "scene": 0,
        "scenes": [{"name": "shiwa", "nodes": [0, *roots]}],
        "nodes": nodes,
        "meshes": [mesh],
        "materials": materials,
    }
    if skinned:
        ibm = np.repeat(np.eye(4)[None], len(sk.names), axis=0)
        ibm[:, :3, 3] = -pivots  # inverse bind = T(-pivot): the joints are unrotated at bind
        if grid is not None:  # ... applied to the grid's metres: T(-pivot) M
            ibm = ibm @ grid.matrix()
        ibm_acc = buf.accessor(ibm.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), "MAT4")
        doc["skins"] = [{"joints": [1 + j for j in range(len(sk.names))], "inverseBindMatrices": ibm_acc,
                         "skeleton": 1 + sk.index("head"), "name": "skeleton"}]
    textures.write_into(doc)
    animations = _animations(buf, rt, samples, fps, skinned=skinned, presets=presets and skinned,
                             n_targets=len(gltf_targets), target_names=tuple(target_names),
                             corrected=fixes)
    if animations:
        doc["animations"] = animations

    controls, preset_names = _controls_metadata()
    doc["extensionsUsed"] = [EXTENSION]
    ext = {
        "version": EXTENSION_VERSION,
        "targets": targets,
        "actuators": list(ACTUATORS),
        "controls": controls,
        "presets": preset_names,
        "drives": [{"actuator": d.actuator, "joint": d.joint,
                    "axis": [float(x) for x in np.asarray(d.axis)], "angle": float(d.angle)} for d in rt.drives],
        "joints": [{"name": jn, "parent": None if p < 0 else sk.names[p], "node": 1 + j if skinned else None,
                    "pivot": [float(x) for x in pivots[j]]} for j, (jn, p) in enumerate(zip(sk.names, sk.parents))],
    }
    if skinned:  # the run time shiwa's viewer rebuilds (muscle + wrinkle targets only)
        ext["muscles"] = [{"name": m.name, "target": k} for k, m in enumerate(rt.muscles)]
        ext["wrinkles"] = [{
            "name": w.name,
            "target": len(rt.muscles) + k,
            "drivers": {m: float(c) for m, c in w.drivers.items()},
            "order": int(w.order), "n_s": float(n_s[w.name]),
            "order_t": int(w.order_t), "n_t": float(w.n_t),
            **({"accessors": _wrinkle_accessors(buf, w, layout)} if viewer_data else {}),
        } for k, w in enumerate(rt.wrinkles)]
        first = len(rt.muscles) + len(rt.wrinkles)
        ext["correctives"] = [{"name": c.target.name, "target": first + k, "controls": list(c.controls)}
                              for k, c in enumerate(fixes)]
    if maps_entry is not None:
        names = {w.name: len(rt.muscles) + k for k, w in enumerate(rt.wrinkles)} if skinned else {}
        for region in maps_entry["regions"]:
            region["target"] = names.get(region["region"])
        maps_entry["shading"] = wrinkle_shading
        ext["wrinkleMaps"] = maps_entry
    doc["extensions"] = {EXTENSION: ext}
    if landmarks is not None:
        ext["landmarks"] = landmarks
    ext["vertices"] = _vertices_metadata(buf, layout, seams=viewer_data)
    if grid is not None:
        ext["vertices"]["grid"] = grid.metadata()
    if buf.quantized:
        doc["extensionsUsed"].append(QUANTIZATION)
        doc["extensionsRequired"] = [QUANTIZATION]

    doc["accessors"] = buf.accessors
    if compress:
        blob, views, buffers = buf.compressed()
        doc["extensionsUsed"].append(MESHOPT)
        doc["extensionsRequired"] = [*doc.get("extensionsRequired", []), MESHOPT]
        doc["buffers"], doc["bufferViews"] = buffers, views
    else:
        blob = buf.blob()
        doc["buffers"] = [{"byteLength": len(blob)}]
        doc["bufferViews"] = buf.views
    return write_atomic(path, _glb(doc, blob))


def _animations(buf: _Buffer, rt: RigRuntime, samples, fps: float, *, skinned: bool, presets: bool,
                n_targets: int, target_names: tuple[str, ...], corrected: list) -> list[dict]:
    """``performance`` (from ``samples``) and, with ``presets``, one clip per emotion preset;
    the ``corrected`` targets (``gltf_correctives.Corrective``) weighted by their presets' values."""
    from ..runtime.controls import PRESETS

    out = []
    shared_time: dict[bytes, int] = {}

    def clip(name: str, times: np.ndarray, w_t: np.ndarray, quat: np.ndarray | None) -> dict:
        t32 = times.astype(np.float32)
        key = t32.tobytes()
        if key not in shared_time:
            shared_time[key] = buf.accessor(t32, "SCALAR", bounds=True, name="time")
        t_acc = shared_time[key]
        samplers, channels = [], []
        if n_targets:
            samplers.append({"input": t_acc, "interpolation": "LINEAR",
                             "output": buf.accessor(w_t.astype(np.float32).ravel(), "SCALAR", name=f"{name}.weights")})
            channels.append({"sampler": 0, "target": {"node": 0, "path": "weights"}})
        if quat is not None:
            for j, jname in enumerate(rt.skeleton.names):
                samplers.append({"input": t_acc, "interpolation": "LINEAR",
                                 "output": buf.accessor(quat[:, j].astype(np.float32), "VEC4", name=f"{name}.{jname}.rotation")})
                channels.append({"sampler": len(samplers) - 1, "target": {"node": 1 + j, "path": "rotation"}})
        return {"name": name, "samplers": samplers, "channels": channels}

    def baked(s):
        times, w_t, quat = bake_animation(rt, s)
        return times, np.hstack([w_t, corrective_weights(s, corrected)]), quat

    if samples is not None:
        if skinned:
            times, w_t, quat = baked(samples)
        else:
            (times, w_t), quat = arkit_weights(samples, target_names), None
        out.append(clip(ANIMATION, times, w_t, quat))
    if presets:
        for preset in PRESETS:
            times, w_t, quat = baked(preset_samples(preset, fps))
            out.append(clip(preset, times, w_t, quat))
    return [c for c in out if c["channels"]]


def _albedo_image(rig, colors, surface, size: int) -> bytes | None:
    """The baked albedo (``rig.albedo_texture``) as PNG bytes, for ``colors="auto"`` on a rig
    drawn in shiwa's part colours (no materials of its own), else None."""
    if not (isinstance(colors, str) and colors == "auto"):
        return None
    if surface is not None and any(m.defined for m in surface.materials):
        return None
    from ..rig.albedo import rig_albedo

    if getattr(rig, "parts", None) is None or rig_albedo(rig) is None:
        return None
    from ..rig.albedo_texture import albedo_texture, srgb8
    from .gltf_maps import png_bytes

    return png_bytes(srgb8(albedo_texture(rig, size)))


def _wrinkle_maps(buf: _Buffer, textures: TextureTable, rig, rt: RigRuntime, size: int, *, progress: bool = False) -> dict:
    """Embed the packed wrinkle maps; the extension's ``wrinkleMaps`` entry (targets filled
    in by the caller)."""
    from .gltf_maps import maps_metadata, png_bytes, wrinkle_map_images

    packed = wrinkle_map_images(rig, size, progress=progress)
    normals = [textures.image(png_bytes(img), f"wrinkle_normal_{k}") for k, img in enumerate(packed.normals)]
    masks = [textures.image(png_bytes(img), f"wrinkle_mask_{m}") for m, img in enumerate(packed.masks)]
    return maps_metadata(packed, normals, masks, {}, {w.name: (w.n_s, w.n_t) for w in rt.wrinkles}, size)


def _glb(doc: dict, blob: bytes) -> bytes:
    """The GLB container: 12-byte header, JSON chunk (space-padded), BIN chunk (zero-padded)."""
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(text) + 8 + len(blob)
    out = bytearray()
    out += np.array([0x46546C67, 2, total], dtype="<u4").tobytes()
    out += np.array([len(text), 0x4E4F534A], dtype="<u4").tobytes() + text
    out += np.array([len(blob), 0x004E4942], dtype="<u4").tobytes() + blob
    return bytes(out)
