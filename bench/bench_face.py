"""Face rig evaluation per frame, against same-process baselines.

For a typical emotion preset (happiness; surprise too) on the built-in head and on the head
subdivided to about a million vertices (its fields remapped onto the new vertices), this
measures:

- ``positions``: ``FaceRig.evaluate`` (muscle and wrinkle morphs, skinning);
- ``positions+normals``: ``FaceRig.evaluate_with_normals`` (exact vertex normals, float32 as
  returned by default; float64 normals are timed too), with how many rows of each kind the
  frame had (``shiwa.runtime.normals``) and the largest difference from a float64 recompute;
- ``memory bound``: ``np.copyto`` moving exactly the bytes a frame must read and write (rest
  vertices + the active fields' data + the skinned rows, read and written, with their weights +
  the output), half read, half written;
- ``dense``: the same morphs as dense blendshapes in numpy, one (V, 3) field per active field
  (and one for the joints' motion, as a blendshape rig would have),
  ``out = rest + sum a_i B_i`` (in place, no temporaries beyond one scratch array);
- ``full normals``: ``shiwa.mesh.vertex_normals`` recomputed over the whole mesh.

Times are the minimum over repeats (the least disturbed run on a shared machine); the targets
are ratios: >= 5x faster than dense, positions within 3x of the memory bound, normals no more
than 2x the cost of positions.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

PRESETS = ("happiness", "surprise")
EMOTIONS = ("happiness", "sadness", "surprise", "anger", "fear", "disgust")


def _best(fn, repeats: int) -> float:
    return _best_of({"": fn}, repeats)[""]


def _best_of(fns: dict, repeats: int, run: int = 3) -> dict:
    """The minimum time of each function over ``repeats`` rounds; in each round every
    function runs ``run`` times back to back (a frame loop's steady state, its first call
    paying for what the one before left in the caches), so that a slow stretch of a shared
    machine falls on all of them alike."""
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeats):
        for key, fn in fns.items():
            fn()
            for _ in range(run):
                t0 = time.perf_counter()
                fn()
                best[key] = min(best[key], time.perf_counter() - t0)
    return best


def subdivide(vertices, faces):
    """Midpoint subdivision (each triangle -> 4). Returns (vertices, faces, a, b): new vertex
    i sits at (v[a[i]] + v[b[i]]) / 2 (a == b for the original vertices)."""
    n = len(vertices)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(3, -1)
    mid = n + inv  # (3, F): the midpoints of edges 01, 12, 20
    v = np.vstack([vertices, 0.5 * (vertices[uniq[:, 0]] + vertices[uniq[:, 1]])])
    f0, f1, f2 = faces.T
    m01, m12, m20 = mid
    out = np.concatenate([np.stack([f0, m01, m20], 1), np.stack([m01, f1, m12], 1),
                          np.stack([m20, m12, f2], 1), np.stack([m01, m12, m20], 1)])
    a = np.concatenate([np.arange(n), uniq[:, 0]])
    b = np.concatenate([np.arange(n), uniq[:, 1]])
    return v, out, a, b


def _remap_dense(values, idx, n_old, a, b):
    dense = np.zeros((n_old,) + values.shape[1:])
    dense[idx] = values
    return 0.5 * (dense[a] + dense[b])


def subdivided_rig(rig, levels: int):
    """The rig on its mesh subdivided ``levels`` times, every field remapped (averaged from the
    two parents of each new vertex), reordered for streaming like any rig."""
    from shiwa.rig.build import assemble_rig
    from shiwa.runtime.fields import MuscleField

    rt = rig.runtime
    v, f = rt.rest_vertices, rt.faces
    muscles, wrinkles = list(rt.muscles), list(rt.wrinkles)
    sk = rt.skeleton
    weights = np.zeros((len(v), len(sk.names)))
    for k in range(sk.joints.shape[1]):
        np.add.at(weights, (np.arange(len(v)), sk.joints[:, k]), sk.weights[:, k])
    parts = dict(rig.parts)
    for _ in range(levels):
        n_old = len(v)
        v, f, a, b = subdivide(v, f)
        new_muscles = []
        for m in muscles:
            d = _remap_dense(m.displacement, m.indices, n_old, a, b)
            idx = np.flatnonzero(np.abs(d).max(axis=1) > 0)
            new_muscles.append(MuscleField(m.name, idx, d[idx]))
        muscles = new_muscles
        new_wrinkles = []
        for w in wrinkles:
            member = np.zeros(n_old, bool)
            member[w.indices] = True
            idx = np.flatnonzero(member[a] & member[b])
            pos = np.full(n_old, -1)
            pos[w.indices] = np.arange(len(w.indices))
            pa, pb = pos[a[idx]], pos[b[idx]]

            def avg(x):
                return 0.5 * (x[pa] + x[pb])

            normal = avg(w.normal)
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
            new_wrinkles.append(replace(w, indices=idx, v=avg(w.v), rest_offset=avg(w.rest_offset),
                                        target_lo=avg(w.target_lo), target_hi=avg(w.target_hi),
                                        weight=avg(w.weight), normal=normal, shift=avg(w.shift), _default=None))
        wrinkles = new_wrinkles
        weights = 0.5 * (weights[a] + weights[b])
        for name, idx in parts.items():
            member = np.zeros(n_old, bool)
            member[idx] = True
            parts[name] = np.flatnonzero(member[a] & member[b])
    joints = np.zeros((len(v), 4), dtype=np.int64)
    w4 = np.zeros((len(v), 4))
    other = weights.copy()
    other[:, 0] = 0.0
    k = np.argmax(other, axis=1)
    joints[:, 1] = k
    w4[:, 1] = other[np.arange(len(v)), k]
    w4[:, 0] = 1.0 - w4[:, 1]
    skeleton = replace(sk, joints=joints, weights=w4)
    return assemble_rig(v, f, rig.landmarks, muscles, wrinkles, skeleton, rt.drives, parts=parts,
                        transform=rig.transform, eye_radius=rig.eye_radius)


def _measure(rig, preset: str, repeats: int) -> dict:
    from shiwa.mesh import vertex_normals

    act = rig.activations({preset: 1.0})
    rt = rig.runtime
    rest = rt.rest_vertices
    out = np.empty_like(rest)
    normals = np.empty(rest.shape, dtype=np.float32)  # the normals' type (float64 on request)
    normals64 = np.empty_like(rest)
    kinds = rig.stream.normal_rows(act)
    # the active fields, dense, for the blendshape baseline; their sparse bytes for the bound
    active = [(a, m.indices, m.displacement) for m in rt.muscles if (a := act.get(m.name, 0.0))]
    for w in rt.wrinkles:
        t = w.activation(act)
        if t > 0:
            active.append((w.time_weight(t), w.indices, w.displacement()))
    field_bytes = sum(d.nbytes + idx.nbytes for _, idx, d in active)
    # skinned rows are read and written again, with their weights
    moved_joints = [b for j, b in rig.stream.joints.items()
                    if not np.array_equal(rt.local_rotations(act)[j], np.eye(3))]
    joint_bytes = sum(len(b.data) * (2 * 3 * 8 + 8) for b in moved_joints)
    traffic = rest.nbytes + field_bytes + joint_bytes + out.nbytes
    src = np.ones(traffic // 16)
    dst = np.empty_like(src)
    dense = []
    for a, idx, d in active:
        B = np.zeros_like(rest)
        B[idx] = d
        dense.append((a, B))
    if moved_joints:
        # a blendshape rig has the jaw and lids as morphs too: one dense field for the joints
        joints_only = {k: v for k, v in act.items() if k not in {m.name for m in rt.muscles}}
        B = rt.skin(rest.copy(), rt.joint_matrices(rt.local_rotations(joints_only))) - rest
        dense.append((1.0, B))
    scratch = np.empty_like(rest)

    def dense_eval():
        np.copyto(out, rest)
        for a, B in dense:
            np.multiply(B, a, out=scratch)
            np.add(out, scratch, out=out)

    t = _best_of({"pos": lambda: rig.evaluate_actuators(act, out=out),
                  "nrm": lambda: rig.evaluate_actuators_with_normals(act, out=out, out_normals=normals),
                  "nrm64": lambda: rig.evaluate_actuators_with_normals(act, out=out, out_normals=normals64),
                  "bound": lambda: np.copyto(dst, src), "dense": dense_eval}, repeats)
    t_pos, t_nrm, t_nrm64, t_bound, t_dense = t["pos"], t["nrm"], t["nrm64"], t["bound"], t["dense"]
    t_full_normals = _best(lambda: vertex_normals(out, rt.faces), max(2, repeats // 4))
    ref = rt.evaluate(act)
    x, normals = rig.evaluate_actuators_with_normals(act)
    return {
        "preset": preset,
        "vertices": int(len(rest)),
        "faces": int(len(rt.faces)),
        "active_fields": len(active),
        "frame_traffic_MB": traffic / 1e6,
        "positions_ms": t_pos * 1e3,
        "positions_normals_ms": t_nrm * 1e3,
        "memory_bound_ms": t_bound * 1e3,
        "dense_ms": t_dense * 1e3,
        "full_normals_ms": t_full_normals * 1e3,
        "speedup_vs_dense": t_dense / t_pos,
        "positions_vs_bound": t_pos / t_bound,
        "normals_vs_positions": t_nrm / t_pos,
        "normals_only_vs_positions": (t_nrm - t_pos) / t_pos,
        "positions_normals64_ms": t_nrm64 * 1e3,
        "normals64_vs_positions": t_nrm64 / t_pos,
        "normal_rows": kinds,
        "max_normal_error": float(np.abs(normals - vertex_normals(x, rt.faces)).max()),
        "max_error_vs_reference_m": float(np.abs(x - ref).max()),
    }


def main(quick: bool = False) -> dict:
    from shiwa.head.builtin import builtin_head
    from shiwa.rig.build import default_rig

    quality = "low" if quick else "high"
    repeats = 5 if quick else 30
    base = default_rig(quality)
    if quick:
        big_base, levels = base, 1
    else:
        # about a million vertices: the built-in head and subdivision level landing nearest
        sizes = {q: len(builtin_head(q).vertices) for q in ("medium", "high")}
        q, levels = min(((q, k) for q in sizes for k in (1, 2, 3)), key=lambda c: abs(np.log(sizes[c[0]] * 4 ** c[1] / 1e6)))
        big_base = default_rig(q)
    big = subdivided_rig(big_base, levels)
    results = {"targets": {"speedup_vs_dense": ">= 5", "positions_vs_bound": "<= 3", "normals_vs_positions": "<= 2"}}
    for label, rig in ((f"builtin_{quality}", base), (f"subdivided_x{levels}", big)):
        for preset in PRESETS:
            r = _measure(rig, preset, repeats if len(rig.rest_vertices) < 5e5 else max(5, repeats // 3))
            results[f"{label}/{preset}"] = r
            print(f"{label:>16s} {preset:>10s}  V={r['vertices']:>8d}  pos {r['positions_ms']:7.3f} ms  "
                  f"pos+n {r['positions_normals_ms']:7.3f} ms  bound {r['memory_bound_ms']:7.3f} ms  "
                  f"dense {r['dense_ms']:7.3f} ms  | x{r['speedup_vs_dense']:.1f} vs dense, "
                  f"{r['positions_vs_bound']:.2f}x bound, pos+n / pos {r['normals_vs_positions']:.2f}x "
                  f"(float64 normals {r['normals64_vs_positions']:.2f}x)", flush=True)
            print(f"{'':>28s} normal rows {r['normal_rows']}, max error {r['max_normal_error']:.1e}", flush=True)
        # the normals' ratio for every emotion preset (the heaviest moves 18 fields and 3 joints)
        by_preset = {}
        for preset in EMOTIONS:
            act = rig.activations({preset: 1.0})
            out = np.empty_like(rig.rest_vertices)
            normals = np.empty(out.shape, dtype=np.float32)
            t = _best_of({"pos": lambda: rig.evaluate_actuators(act, out=out),
                          "nrm": lambda: rig.evaluate_actuators_with_normals(act, out=out, out_normals=normals)},
                         repeats if len(out) < 5e5 else max(5, repeats // 3))
            by_preset[preset] = t["nrm"] / t["pos"]
        results[f"{label}/normals_vs_positions_by_preset"] = by_preset
        print(f"{label:>16s} pos+n / pos by preset: " + ", ".join(f"{k} {v:.2f}x" for k, v in by_preset.items()), flush=True)
    return results


if __name__ == "__main__":
    main()
