"""Per-frame homotopy evaluation on a 1,000,000-node grid (eq. 6 as x0 + R(t) D).

Each frame changes t and writes the surface into a preallocated (N, 3) output. The bound it
is compared with, in the same process: a numpy copy of an array of the output's size (the
memory traffic of writing the output once from one source). Target: a frame <= 3x that copy,
and no allocation per frame (measured with tracemalloc).

Also measured: the general paths (new shape parameter n_s every frame: ``set_shape`` then the
frame; and the full eq. 4-6 evaluation from the contours, ``Homotopy.evaluate``).
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from shiwa.cylinder import cylinder_model


def _per_frame(fn, frames: int, repeats: int) -> float:
    """Best-of-``repeats`` mean seconds per call of ``fn(k)`` over ``frames`` calls."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for k in range(frames):
            fn(k)
        best = min(best, (time.perf_counter() - start) / frames)
    return best


def main(quick: bool = False) -> dict:
    side = 316 if quick else 1000  # ~100k or 1,000,000 nodes
    frames = 20 if quick else 60
    repeats = 3 if quick else 5
    model = cylinder_model([0.0, 0.5, 1.0], [0.3, 0.3, 0.3], [0.2, 0.45, 0.2], order=2, n_s=0.5, n_t=0.0)
    h = model.homotopy
    u = np.linspace(0.0, 2 * np.pi, side, endpoint=False)
    s = np.linspace(0.0, 2.0, side)
    grid = h.grid(u, s)
    nodes = grid.size
    out = grid.output()
    times = np.linspace(0.0, 1.0, frames)

    src = np.random.default_rng(0).random(out.shape)
    dst = np.empty_like(src)

    def copy(k):
        np.copyto(dst, src)

    def frame(k):
        grid.evaluate_grid(times[k], out=out)

    frame(0)
    copy(0)
    t_copy = _per_frame(copy, frames, repeats)
    t_frame = _per_frame(frame, frames, repeats)
    t_copy = min(t_copy, _per_frame(copy, frames, repeats))  # bracket the kernel with the bound

    tracemalloc.start()
    frame(1)
    base, _ = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    for k in range(frames):
        frame(k)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    alloc_per_frame = max(0, peak - base)

    # float32 output (what a GPU upload wants), against a float32 copy of the same size
    grid32 = h.grid(u, s, dtype=np.float32)
    out32 = grid32.output()
    src32, dst32 = src.astype(np.float32), np.empty(out.shape, np.float32)
    t_copy32 = _per_frame(lambda k: np.copyto(dst32, src32), frames, repeats)
    t_frame32 = _per_frame(lambda k: grid32.evaluate_grid(times[k], out=out32), frames, repeats)

    # general path 1: the shape parameter n_s changes every frame
    n_values = np.linspace(-0.5, 3.0, frames)

    def reshaped(k):
        grid.set_shape(n_s=float(n_values[k]))
        grid.evaluate_grid(times[k], out=out)

    t_reshape = _per_frame(reshaped, max(3, frames // 4), 2)

    # general path 2: eq. 4-6 evaluated from the contours (any time-varying stack)
    uu, ss = np.meshgrid(u, s)
    t_full = _per_frame(lambda k: h.evaluate(uu, ss, times[k]), 2, 1)

    result = {
        "nodes": nodes,
        "frames": frames,
        "frame_ms": 1e3 * t_frame,
        "copy_ms": 1e3 * t_copy,
        "ratio_to_copy": t_frame / t_copy,
        "target_ratio": 3.0,
        "meets_target": bool(t_frame / t_copy <= 3.0),
        "nodes_per_s": nodes / t_frame,
        "alloc_bytes_per_frame_peak": int(alloc_per_frame),
        "float32_frame_ms": 1e3 * t_frame32,
        "float32_ratio_to_copy": t_frame32 / t_copy32,
        "set_shape_frame_ms": 1e3 * t_reshape,
        "set_shape_ratio_to_copy": t_reshape / t_copy,
        "full_evaluate_ms": 1e3 * t_full,
        "full_evaluate_ratio_to_copy": t_full / t_copy,
    }
    print(
        f"homotopy grid: {nodes:,} nodes, frame {result['frame_ms']:.2f} ms, copy {result['copy_ms']:.2f} ms, "
        f"ratio {result['ratio_to_copy']:.2f} (target <= 3), {result['nodes_per_s'] / 1e6:.0f} M nodes/s, "
        f"peak allocation during frames {alloc_per_frame} B"
    )
    print(
        f"  float32: ratio {result['float32_ratio_to_copy']:.2f}; new n_s per frame: "
        f"{result['set_shape_frame_ms']:.1f} ms ({result['set_shape_ratio_to_copy']:.1f}x); "
        f"full eq. 4-6 from contours: {result['full_evaluate_ms']:.0f} ms ({result['full_evaluate_ratio_to_copy']:.0f}x)",
        flush=True,
    )
    return result


if __name__ == "__main__":
    main()
