"""Animations of a .glb: the sampled clip ``performance`` and one short clip per emotion preset.

Rig targets: per sample, a muscle target's weight is its activation and a wrinkle target's the
region's time weight ``R(t_r; n_t)`` (eq. 6); every joint gets its rotation about its pivot.
ARKit targets: a target's weight is the frame's value of that control (no joints: the jaw and
eye motion is in the shapes).
"""

from __future__ import annotations

import numpy as np

from ..errors import ExportError
from ..runtime.fields import RigRuntime, _pick
from .samples import Sample, samples_from

__all__ = ["rotation_quaternions", "bake_animation", "baked_n_s", "arkit_weights", "preset_samples",
           "PRESET_CLIP_S", "PRESET_RISE_S"]

PRESET_CLIP_S = 1.0  # s: each preset clip's length
PRESET_RISE_S = 0.5  # s: neutral -> the preset at full strength (smoothstep), then held


def rotation_quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` as glTF stores them (x, y, z, w) from rotation matrices
    ``(..., 3, 3)``, with ``w >= 0``."""
    m = np.asarray(rotations, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    tr = np.trace(m, axis1=1, axis2=2)
    for i, r in enumerate(m):
        # pick the largest of w, x, y, z to divide by (numerically stable, Shepperd)
        cand = (tr[i], r[0, 0], r[1, 1], r[2, 2])
        k = int(np.argmax(cand))
        if k == 0:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            q[i] = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4)
        elif k == 1:
            s = 2.0 * np.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0))
            q[i] = (s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s)
        elif k == 2:
            s = 2.0 * np.sqrt(max(1.0 + r[1, 1] - r[0, 0] - r[2, 2], 0.0))
            q[i] = ((r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s)
        else:
            s = 2.0 * np.sqrt(max(1.0 + r[2, 2] - r[0, 0] - r[1, 1], 0.0))
            q[i] = ((r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(*shape, 4)


def baked_n_s(runtime: RigRuntime, samples: list[Sample]) -> dict[str, float]:
    """Each region's n_s for its morph target: its default, or the one value the animation
    uses. A morph target is one fixed shape, so an n_s changing over time cannot be baked."""
    out = {}
    for w in runtime.wrinkles:
        values = {w.n_s if v is None else float(v) for v in (_pick(s.n_s, w.name) for s in samples)}
        if len(values) > 1:
            raise ExportError(
                f"expected one n_s per wrinkle region over the animation (a glTF morph target is one "
                f"fixed shape), got region {w.name!r} with n_s in [{min(values)}, {max(values)}]"
            )
        out[w.name] = values.pop() if values else w.n_s
    return out


def bake_animation(runtime: RigRuntime, samples: list[Sample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled glTF animation values for the rig targets.

    Returns ``times (T,)`` s, ``weights (T, M + W)`` (muscle activations, then each wrinkle
    region's time weight ``R(t_r; n_t)``, eq. 6) and ``rotations (T, J, 4)`` joint quaternions
    (x, y, z, w), hemisphere-continuous so that LINEAR (slerp) keeps the short way.
    """
    times = np.array([s.time for s in samples])
    weights = np.zeros((len(samples), len(runtime.muscles) + len(runtime.wrinkles)))
    rot = np.empty((len(samples), len(runtime.skeleton.names), 3, 3))
    for i, s in enumerate(samples):
        a = s.activations
        for k, m in enumerate(runtime.muscles):
            weights[i, k] = a.get(m.name, 0.0)
        for k, w in enumerate(runtime.wrinkles, start=len(runtime.muscles)):
            t = w.activation(a)
            weights[i, k] = w.time_weight(t, _pick(s.n_t, w.name)) if t > 0.0 else 0.0
        rot[i] = runtime.local_rotations(a, s.head)
    quat = rotation_quaternions(rot)
    for i in range(1, len(samples)):
        flip = np.einsum("jc,jc->j", quat[i], quat[i - 1]) < 0
        quat[i, flip] *= -1.0
    if not np.all(np.isfinite(weights)):
        raise ExportError("expected finite morph weights, got non-finite values (check the activations)")
    return times, weights, quat


def arkit_weights(samples: list[Sample], names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``times (T,)`` and ``weights (T, 52)`` for ARKit targets: each frame's control values,
    which must all be ARKit names (a preset or FACS unit is no sum of ARKit targets)."""
    index = {n: k for k, n in enumerate(names)}
    weights = np.zeros((len(samples), len(names)))
    for i, s in enumerate(samples):
        if s.controls is None:
            raise ExportError("expected frames with control values for ARKit targets, got resolved activations")
        if s.head is not None and any(s.head):
            raise ExportError("expected no head rotation with ARKit targets (the file has no skin), "
                              f"got {s.head} at {s.time} s")
        for name, value in s.controls.items():
            if name not in index:
                raise ExportError(f"expected ARKit control names with ARKit targets, got {name!r} at {s.time} s "
                                  "(export the rig targets for presets and FACS units)")
            weights[i, index[name]] = float(value)
    return np.array([s.time for s in samples]), weights


def preset_samples(preset: str, fps: float) -> list[Sample]:
    """A ``PRESET_CLIP_S`` clip: neutral rising (smoothstep) to ``preset`` at 1 by
    ``PRESET_RISE_S``, then held."""
    from ..frame import Frame

    n = int(round(PRESET_CLIP_S * fps))
    frames = []
    for i in range(n + 1):
        t = i / fps
        u = min(t / PRESET_RISE_S, 1.0)
        frames.append(Frame({preset: u * u * (3.0 - 2.0 * u)}, time=t))
    return samples_from(frames, fps=fps)
