"""A tiny hand-built rig for the export tests: a curved grid, one muscle field, one wrinkle
region, a head + jaw skeleton and a jaw drive (no dependency on the full face rig)."""

from __future__ import annotations

import numpy as np

from shiwa.export.samples import Sample
from shiwa.runtime.fields import JointDrive, MuscleField, RigRuntime, Skeleton, WrinkleField


def tiny_runtime(n: int = 9) -> RigRuntime:
    rng = np.random.default_rng(7)
    u = np.linspace(-0.04, 0.04, n)
    x, y = np.meshgrid(u, u)
    z = 0.06 - 8.0 * (x * x + y * y)  # a cap facing +Z
    rest = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    faces = []
    for r in range(n - 1):
        for c in range(n - 1):
            a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c, (r + 1) * n + c + 1
            faces += [(a, b, e), (a, e, d)]
    faces = np.array(faces, dtype=np.int64)
    n_v = rest.shape[0]

    left = np.flatnonzero(rest[:, 0] > 0.005)
    fall = np.exp(-((rest[left, 0] - 0.025) ** 2 + rest[left, 1] ** 2) / 0.0004)
    muscle = MuscleField("zygomaticus_major_left", left, np.outer(fall, [0.002, 0.004, 0.001]))

    top = np.flatnonzero(rest[:, 1] > 0.015)
    k = top.size
    normal = rest[top] * np.array([16.0, 16.0, 1.0])
    normal = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    wrinkle = WrinkleField(
        name="forehead",
        drivers={"frontalis_inner_left": 0.8, "frontalis_inner_right": 0.6},
        indices=top,
        v=(rest[top, 1] - 0.015) / 0.025,
        rest_offset=rng.uniform(0.0, 0.001, k),
        target_lo=rng.uniform(0.0, 0.003, k),
        target_hi=rng.uniform(-0.002, 0.002, k),
        weight=rng.uniform(0.5, 1.0, k),
        normal=normal,
        shift=rng.normal(0.0, 0.0005, (k, 3)),
        order=2,
        n_s=1.5,
        order_t=2,
        n_t=3.0,
    )

    joints = np.zeros((n_v, 4), dtype=np.int64)
    weights = np.zeros((n_v, 4))
    s = np.clip((0.0 - rest[:, 1]) / 0.02, 0.0, 1.0)  # the lower half follows the jaw
    joints[:, 1] = 1
    weights[:, 0] = 1.0 - s
    weights[:, 1] = s
    skeleton = Skeleton(
        names=("head", "jaw"),
        parents=(-1, 0),
        pivots=np.array([[0.0, -0.01, 0.0], [0.0, -0.005, -0.03]]),
        joints=joints,
        weights=weights,
    )
    drive = JointDrive("jaw", "jaw", np.array([1.0, 0.0, 0.0]), 0.35)
    return RigRuntime(rest, faces, (muscle,), (wrinkle,), skeleton, (drive,))


def tiny_samples(count: int = 12, fps: float = 10.0) -> list[Sample]:
    """Activations ramping up and back, the head turning, n_t changing at one sample."""
    out = []
    for i in range(count):
        ph = i / (count - 1)
        bump = np.sin(np.pi * ph)
        acts = {
            "zygomaticus_major_left": float(bump),
            "frontalis_inner_left": float(min(1.0, 1.4 * bump)),
            "frontalis_inner_right": float(0.5 * ph),
            "jaw": float(bump**2),
        }
        head = (0.3 * bump, -0.1 * ph, 0.05 * np.cos(3 * ph))
        out.append(Sample(i / fps, acts, n_t=(1.0 if i == 5 else None), head=head))
    return out
