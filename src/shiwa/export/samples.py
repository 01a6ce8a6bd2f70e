"""What the exporters evaluate: an animation (a timeline, a capture or frames) turned into
timed samples of actuator activations, shared by the glTF baker and the OBJ/PLY writer."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ExportError
from ..runtime.fields import RigRuntime

__all__ = ["Sample", "as_runtime", "samples_from", "evaluate_sample"]


@dataclass(frozen=True)
class Sample:
    """One evaluated instant: ``time`` s, actuator ``activations`` in [0, 1], the ``n_s`` /
    ``n_t`` overrides (None, a float, or region name -> value) and ``head`` (yaw, pitch,
    roll) radians or None; ``controls`` the control values it was resolved from (None for a
    Sample given as activations)."""

    time: float
    activations: Mapping[str, float]
    n_s: object = None
    n_t: object = None
    head: tuple[float, float, float] | None = None
    controls: Mapping[str, float] | None = None  # the frame's control values, when it had them


def as_runtime(rig_or_runtime) -> RigRuntime:
    """The ``RigRuntime`` of a ``FaceRig`` (its ``.runtime``), or the runtime itself."""
    if isinstance(rig_or_runtime, RigRuntime):
        return rig_or_runtime
    runtime = getattr(rig_or_runtime, "runtime", None)
    if isinstance(runtime, RigRuntime):
        return runtime
    raise ExportError(f"expected a FaceRig or a RigRuntime, got {type(rig_or_runtime).__name__}")


def _resolve(controls: Mapping[str, float]) -> dict[str, float]:
    from ..runtime.controls import resolve

    return resolve(controls)


def _head(head) -> tuple[float, float, float] | None:
    if head is None:
        return None
    h = np.asarray(head, dtype=np.float64)
    if h.shape != (3,) or not np.all(np.isfinite(h)):
        raise ExportError(f"expected a frame's head as finite (yaw, pitch, roll) radians, got {head!r}")
    return (float(h[0]), float(h[1]), float(h[2]))


def _check_regions(value, what: str, i: int, regions) -> None:
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - regions)
        if unknown:
            import difflib

            near = difflib.get_close_matches(str(unknown[0]), sorted(regions), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ExportError(f"frame {i}: expected {what} keys among the wrinkle regions {sorted(regions)}, got "
                              f"{unknown}{hint}")


def samples_from(animation, *, fps: float = 30.0, regions=None) -> list[Sample]:
    """Samples of ``animation``: a Timeline (sampled at ``fps``), a Capture (its own frames
    and times), or a sequence of Frames (their ``time``, else ``i / fps``; controls resolved
    by ``shiwa.runtime.controls.resolve``) or of Samples (activations already resolved).

    Times are shifted so that the first sample is at 0 s; they must increase strictly.
    ``regions``: the rig's wrinkle region names; a frame's ``n_s`` / ``n_t`` naming another
    region (a typo would otherwise bake the default) is an ``ExportError``.
    """
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ExportError(f"expected a positive frame rate, got {fps!r}") from None
    if not np.isfinite(fps) or fps <= 0:
        raise ExportError(f"expected a positive frame rate, got {fps}")
    times = None
    if hasattr(animation, "sample") and callable(animation.sample):
        frames = list(animation.sample(fps))
    elif hasattr(animation, "frames"):
        frames = list(animation.frames)
        times = getattr(animation, "times", None)
    elif isinstance(animation, Sequence) and not isinstance(animation, (str, bytes)):
        frames = list(animation)
    else:
        raise ExportError(
            f"expected an animation (a Timeline, a Capture or a list of Frames), got {type(animation).__name__}"
        )
    if not frames:
        raise ExportError("expected an animation with at least one frame, got none")
    if times is None:
        times = [getattr(f, "time", None) for f in frames]  # Frame.time may be None
        times = [i / fps if t is None else t for i, t in enumerate(times)]
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (len(frames),) or not np.all(np.isfinite(t)):
        raise ExportError(f"expected {len(frames)} finite frame times, got {times!r:.200}")
    t = t - t[0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ExportError(f"expected strictly increasing frame times, got frame {i} at {t[i]} s after {t[i - 1]} s")
    if regions is not None:
        from ..runtime.fields import REGION_NAMES

        known = set(regions) | set(REGION_NAMES)
        for i, f in enumerate(frames):
            _check_regions(getattr(f, "n_s", None), "n_s", i, known)
            _check_regions(getattr(f, "n_t", None), "n_t", i, known)
    out = []
    for f, ti in zip(frames, t):
        if isinstance(f, Sample):  # already resolved to actuator activations
            out.append(Sample(float(ti), dict(f.activations), n_s=f.n_s, n_t=f.n_t, head=_head(f.head), controls=f.controls))
            continue
        controls = getattr(f, "controls", None)
        if not isinstance(controls, Mapping):
            raise ExportError(f"expected frames with a controls mapping, got {type(f).__name__}")
        out.append(
            Sample(
                float(ti),
                _resolve(controls),
                n_s=getattr(f, "n_s", None),
                n_t=getattr(f, "n_t", None),
                head=_head(getattr(f, "head", None)),
                controls=dict(controls),
            )
        )
    return out


def evaluate_sample(runtime: RigRuntime, sample: Sample) -> np.ndarray:
    """(V, 3) m: shiwa's own evaluation of one sample (the reference the exports match)."""
    return runtime.evaluate(sample.activations, n_s=sample.n_s, n_t=sample.n_t, head=sample.head)
