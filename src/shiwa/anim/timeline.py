"""Keyframe timelines: control values over time, with the paper's time blending (eq. 6).

A timeline is a list of keyframes (time in seconds, named control values, optional n_s / n_t /
head) and, per transition from one keyframe to the next, either

- ``blend``: eq. 6 applied to the control values, ``x = (1 - R) x_a + R x_b`` with
  ``R = R_k(tau; n_t)`` (eq. 7 for ``order=1``, eq. 8 for ``order=2``, the family of
  ``shiwa.blend`` otherwise) and ``tau`` in [0, 1] the normalised time of the transition; or
- ``hold``: the values of the first keyframe until the next keyframe's time (a step).

The timeline starts at 0 s; before the first keyframe its values hold, after the last one the
last keyframe's values hold. ``duration`` is the last keyframe's time. The JSON file format is
described in docs/formats.md and, as a JSON Schema, in docs/timeline.schema.json;
``load_timeline`` checks the same rules without extra dependencies and names the key or the
keyframe at fault.
"""

from __future__ import annotations

import bisect
import difflib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from ..atomic import write_atomic
from ..blend import blend
from ..errors import ControlError, TimelineError
from ..runtime.controls import check_controls
from ..frame import Frame, check_head, check_homotopy_param
from ..jsontext import parse_json, read_json_text

__all__ = [
    "FORMAT_VERSION",
    "TRANSITION_KINDS",
    "Keyframe",
    "Timeline",
    "Transition",
    "demo_timeline",
    "load_timeline",
    "save_timeline",
    "timeline_from_dict",
]

TRANSITION_KINDS = ("blend", "hold")
FORMAT_VERSION = 1


MAX_ORDER = 16
"""The highest transition order. Order 16 is already a step in all but name; far past it
(order ~1000 and up) ``tau**order`` and ``(1 - tau)**order`` both underflow to 0 mid-transition
and eq. 6's weight would be 0 / 0."""


def _number(value, where: str) -> float:
    if isinstance(value, (bool, str, bytes)) or not hasattr(value, "__float__"):
        raise TimelineError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise TimelineError(f"{where}: expected a finite number, got {x!r}")
    return x


@dataclass(frozen=True)
class Transition:
    """How a keyframe goes to the next one.

    kind : ``"blend"`` (eq. 6 weight ``R_order(tau; n_t)``) or ``"hold"`` (step)
    n_t : float >= -1, the time parameter of the weight (0: symmetric; > 0: fast start,
        slow finish; < 0: slow start, fast finish)
    order : int in [1, MAX_ORDER] (2, eq. 8, is tangent-continuous at both keyframes: eq. 9)
    """

    kind: str = "blend"
    n_t: float = 0.0
    order: int = 2

    def __post_init__(self):
        if self.kind not in TRANSITION_KINDS:
            raise TimelineError(f"transition kind: expected one of {TRANSITION_KINDS}, got {self.kind!r}")
        n = _number(self.n_t, "transition n_t")
        if n < -1.0:
            raise TimelineError(f"transition n_t: expected a number >= -1, got {n!r}")
        order = self.order
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= MAX_ORDER:
            raise TimelineError(f"transition order: expected an integer in [1, {MAX_ORDER}], got {order!r}")
        object.__setattr__(self, "n_t", n)

    def weight(self, tau: float) -> float:
        """The weight of the next keyframe at normalised time ``tau`` in [0, 1] (eq. 6)."""
        if self.kind == "hold":
            return 1.0 if tau >= 1.0 else 0.0
        return float(blend(min(1.0, max(0.0, tau)), self.n_t, order=self.order))

    def to_dict(self) -> dict:
        if self.kind == "hold":
            return {"kind": "hold"}
        return {"kind": "blend", "n_t": self.n_t, "order": self.order}


@dataclass(frozen=True)
class Keyframe:
    """One keyframe: ``time`` s (>= 0), ``controls`` (names of ``ALL_CONTROLS`` -> [0, 1]),
    optional ``n_s`` / ``n_t`` / ``head`` as in ``Frame``, and the ``transition`` to the next
    keyframe (ignored on the last one)."""

    time: float
    controls: Mapping[str, float] = field(default_factory=dict)
    n_s: float | Mapping[str, float] | None = None
    n_t: float | Mapping[str, float] | None = None
    head: tuple[float, float, float] | None = None
    transition: Transition = field(default_factory=Transition)

    def __post_init__(self):
        t = _number(self.time, "keyframe time")
        if t < 0.0:
            raise TimelineError(f"keyframe time: expected seconds >= 0, got {t!r}")
        object.__setattr__(self, "time", t)
        try:
            controls = check_controls(self.controls)
            n_s = check_homotopy_param(self.n_s, "n_s")
            n_t = check_homotopy_param(self.n_t, "n_t")
            head = check_head(self.head)
        except ControlError as e:
            raise TimelineError(str(e)) from None
        object.__setattr__(self, "controls", MappingProxyType(controls))
        object.__setattr__(self, "n_s", n_s)
        object.__setattr__(self, "n_t", n_t)
        object.__setattr__(self, "head", head)
        tr = self.transition
        if isinstance(tr, str):
            tr = Transition(tr)
        elif isinstance(tr, Mapping):
            tr = _transition_from_dict(tr, "transition")
        elif not isinstance(tr, Transition):
            raise TimelineError(f"transition: expected a Transition, 'blend' or 'hold', got {tr!r}")
        object.__setattr__(self, "transition", tr)

    def to_dict(self) -> dict:
        d: dict = {"time": self.time, "controls": dict(self.controls)}
        for key in ("n_s", "n_t"):
            v = getattr(self, key)
            if v is not None:
                d[key] = dict(v) if isinstance(v, Mapping) else v
        if self.head is not None:
            d["head"] = list(self.head)
        d["transition"] = self.transition.to_dict()
        return d


def _mix(a, b, w: float):
    """(1 - w) a + w b for numbers, or for mappings with the same keys; else a (held)."""
    if w <= 0.0:
        return a
    if w >= 1.0:
        return b
    if isinstance(a, float) and isinstance(b, float):
        return (1.0 - w) * a + w * b
    if isinstance(a, Mapping) and isinstance(b, Mapping) and a.keys() == b.keys():
        return {k: (1.0 - w) * a[k] + w * b[k] for k in a}
    return a


class Timeline:
    """Keyframes in increasing time; ``at(time)`` and ``sample(fps)`` give Frames."""

    def __init__(self, keyframes: Sequence[Keyframe], *, fps: float | None = None):
        if isinstance(keyframes, (str, bytes, Mapping)) or not isinstance(keyframes, Sequence):
            raise TimelineError(f"expected a sequence of Keyframes, got {type(keyframes).__name__}")
        keys = list(keyframes)
        if not keys:
            raise TimelineError("expected at least one keyframe, got none")
        for i, k in enumerate(keys):
            if not isinstance(k, Keyframe):
                raise TimelineError(f"keyframes[{i}]: expected a Keyframe, got {type(k).__name__}")
            if i and k.time <= keys[i - 1].time:
                raise TimelineError(
                    f"keyframes[{i}].time: expected times increasing, got {k.time} s after {keys[i - 1].time} s"
                )
        if fps is not None:
            fps = _number(fps, "fps")
            if fps <= 0:
                raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}")
        self._keys = tuple(keys)
        self._times = [k.time for k in keys]
        # once any keyframe turns the head, a keyframe without a head means "straight ahead"
        self._head_default = (0.0, 0.0, 0.0) if any(k.head is not None for k in keys) else None
        self.fps = fps

    @property
    def keyframes(self) -> tuple[Keyframe, ...]:
        return self._keys

    @property
    def duration(self) -> float:
        """Seconds: the last keyframe's time (the timeline starts at 0)."""
        return self._keys[-1].time

    def __len__(self) -> int:
        return len(self._keys)

    def __repr__(self) -> str:
        return f"Timeline({len(self._keys)} keyframes, {self.duration:g} s)"

    def at(self, time: float) -> Frame:
        """The Frame at ``time`` seconds (clamped to [first, last] keyframe values)."""
        t = _number(time, "time")
        keys = self._keys
        i = bisect.bisect_right(self._times, t) - 1
        if i < 0 or i >= len(keys) - 1:
            k = keys[0] if i < 0 else keys[-1]
            head = self._head_default if k.head is None else k.head
            return Frame(k.controls, n_s=k.n_s, n_t=k.n_t, head=head, time=t)
        a, b = keys[i], keys[i + 1]
        tau = (t - a.time) / (b.time - a.time)
        w = a.transition.weight(tau)
        names = list(a.controls) + [n for n in b.controls if n not in a.controls]
        controls = {}
        for n in names:
            x = (1.0 - w) * a.controls.get(n, 0.0) + w * b.controls.get(n, 0.0)
            if x > 0.0:  # names that blend out to 0 are left out
                controls[n] = min(1.0, x)
        head = self._head_default
        if head is not None:
            ha = a.head or head
            hb = b.head or head
            head = tuple((1.0 - w) * x + w * y for x, y in zip(ha, hb))
        return Frame(controls, n_s=_mix(a.n_s, b.n_s, w), n_t=_mix(a.n_t, b.n_t, w), head=head, time=t)

    def times(self, fps: float | None = None) -> list[float]:
        """Sample times ``i / fps`` over [0, duration] (the end included when it falls on a
        frame). ``fps`` defaults to the timeline's own, else 30."""
        fps = self.fps if fps is None else fps
        fps = 30.0 if fps is None else _number(fps, "fps")
        if fps <= 0:
            raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}")
        n = math.floor(self.duration * fps + 1e-9) + 1
        return [i / fps for i in range(n)]

    def sample(self, fps: float | None = None) -> list[Frame]:
        """Frames at ``times(fps)``."""
        return [self.at(t) for t in self.times(fps)]

    def to_dict(self) -> dict:
        d: dict = {"format": "shiwa-timeline", "version": FORMAT_VERSION}
        if self.fps is not None:
            d["fps"] = self.fps
        d["keyframes"] = [k.to_dict() for k in self._keys]
        return d


# -- the file format --------------------------------------------------------------------------
_TOP_KEYS = ("format", "version", "fps", "description", "keyframes")
_KEY_KEYS = ("time", "controls", "n_s", "n_t", "head", "transition")
_TRANSITION_KEYS = ("kind", "n_t", "order")


def _unknown_key(key, allowed, where: str) -> TimelineError:
    near = difflib.get_close_matches(str(key), allowed, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return TimelineError(f"{where}: unknown key {key!r}{hint}; expected keys: {', '.join(allowed)}")


def _transition_from_dict(d, where: str) -> Transition:
    if isinstance(d, str):
        if d not in TRANSITION_KINDS:
            raise TimelineError(f"{where}: expected one of {TRANSITION_KINDS}, got {d!r}")
        return Transition(d)
    if not isinstance(d, Mapping):
        raise TimelineError(f"{where}: expected 'blend', 'hold' or an object, got {d!r}")
    for k in d:
        if k not in _TRANSITION_KEYS:
            raise _unknown_key(k, _TRANSITION_KEYS, where)
    kind = d.get("kind", "blend")
    if kind not in TRANSITION_KINDS:
        raise TimelineError(f"{where}.kind: expected one of {TRANSITION_KINDS}, got {kind!r}")
    if kind == "hold" and ("n_t" in d or "order" in d):
        raise TimelineError(f"{where}: a 'hold' transition takes no n_t or order")
    n_t = _number(d.get("n_t", 0.0), f"{where}.n_t")
    if n_t < -1.0:
        raise TimelineError(f"{where}.n_t: expected a number >= -1, got {n_t!r}")
    order = d.get("order", 2)
    if isinstance(order, float) and order.is_integer():
        order = int(order)
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= MAX_ORDER:
        raise TimelineError(f"{where}.order: expected an integer in [1, {MAX_ORDER}], got {order!r}")
    return Transition(kind, n_t=n_t, order=order)


def _keyframe_from_dict(d, i: int) -> Keyframe:
    where = f"keyframes[{i}]"
    if not isinstance(d, Mapping):
        raise TimelineError(f"{where}: expected an object, got {type(d).__name__}")
    for k in d:
        if k not in _KEY_KEYS:
            raise _unknown_key(k, _KEY_KEYS, where)
    if "time" not in d:
        raise TimelineError(f"{where}: missing 'time' (seconds)")
    t = _number(d["time"], f"{where}.time")
    if t < 0:
        raise TimelineError(f"{where}.time: expected seconds >= 0, got {t!r}")
    controls = d.get("controls", {})
    if not isinstance(controls, Mapping):
        raise TimelineError(f"{where}.controls: expected an object of name -> value, got {type(controls).__name__}")
    try:
        controls = check_controls(controls)
    except ControlError as e:
        raise TimelineError(f"{where}.controls: {e}") from None
    return Keyframe(
        t,
        controls,
        n_s=check_homotopy_param(d.get("n_s"), f"{where}.n_s", error=TimelineError),
        n_t=check_homotopy_param(d.get("n_t"), f"{where}.n_t", error=TimelineError),
        head=check_head(d.get("head"), error=TimelineError, where=f"{where}.head"),
        transition=_transition_from_dict(d.get("transition", "blend"), f"{where}.transition"),
    )


def timeline_from_dict(data) -> Timeline:
    """A Timeline from the JSON structure of docs/formats.md (an object with ``keyframes``)."""
    if not isinstance(data, Mapping):
        raise TimelineError(f"expected a timeline object with 'keyframes', got {type(data).__name__}")
    for k in data:
        if k not in _TOP_KEYS:
            raise _unknown_key(k, _TOP_KEYS, "timeline")
    if "format" in data and data["format"] != "shiwa-timeline":
        raise TimelineError(f"format: expected 'shiwa-timeline', got {data['format']!r}")
    if "version" in data and data["version"] != FORMAT_VERSION:
        raise TimelineError(f"version: expected {FORMAT_VERSION}, got {data['version']!r}")
    if "keyframes" not in data:
        raise TimelineError("timeline: missing 'keyframes' (a list of keyframe objects)")
    keys = data["keyframes"]
    if not isinstance(keys, list):
        raise TimelineError(f"keyframes: expected a list, got {type(keys).__name__}")
    if not keys:
        raise TimelineError("keyframes: expected at least one keyframe, got an empty list")
    frames = [_keyframe_from_dict(k, i) for i, k in enumerate(keys)]
    for i in range(1, len(frames)):
        if frames[i].time <= frames[i - 1].time:
            raise TimelineError(
                f"keyframes[{i}].time: expected times increasing, got {frames[i].time} s after {frames[i - 1].time} s"
            )
    fps = data.get("fps")
    if fps is not None:
        fps = _number(fps, "fps")
        if fps <= 0:
            raise TimelineError(f"fps: expected a positive frame rate, got {fps!r}")
    return Timeline(frames, fps=fps)


def load_timeline(source) -> Timeline:
    """A Timeline from a JSON file path, a JSON string, or an already parsed dict."""
    if isinstance(source, Timeline):
        return source
    if isinstance(source, (Mapping, list)):
        return timeline_from_dict(source)
    if isinstance(source, str) and source.lstrip().startswith("{"):
        text, name = source, "<string>"
    else:
        try:
            path = Path(source)
        except TypeError:
            raise TimelineError(f"expected a timeline path, JSON text or dict, got {type(source).__name__}") from None
        if not path.is_file():
            raise TimelineError(f"timeline file not found: {path}")
        text, name = read_json_text(path, error=TimelineError, what="timeline"), str(path)
    data = parse_json(text, name, error=TimelineError)
    try:
        return timeline_from_dict(data)
    except TimelineError as e:
        raise TimelineError(f"{name}: {e}") from None


def save_timeline(timeline: Timeline, path) -> Path:
    """Write ``timeline`` as JSON (atomically); return the path."""
    if not isinstance(timeline, Timeline):
        raise TimelineError(f"expected a Timeline, got {type(timeline).__name__}")
    text = json.dumps(timeline.to_dict(), indent=2) + "\n"
    return write_atomic(path, text.encode("utf-8"))


def demo_timeline() -> Timeline:
    """The demo performance, 8 s: neutral -> surprise -> anger -> happiness -> neutral.

    Each expression comes on in 1 s with a fast start (eq. 8, n_t = 1.5: the weight is 0.71
    at mid-transition), holds for 0.8 s, and the face returns to neutral at the end with a
    slow start (n_t = -0.5), so the wrinkles form and fade with the paper's non-linear timing.
    """
    onset = Transition("blend", n_t=1.5, order=2)
    change = Transition("blend", n_t=0.0, order=2)
    release = Transition("blend", n_t=-0.5, order=2)
    hold = Transition("hold")
    k = Keyframe
    return Timeline(
        [
            k(0.0, {}, transition=hold),
            k(0.6, {}, transition=onset),
            k(1.6, {"surprise": 1.0}, transition=hold),
            k(2.4, {"surprise": 1.0}, transition=change),
            k(3.4, {"anger": 1.0}, transition=hold),
            k(4.2, {"anger": 1.0}, transition=change),
            k(5.2, {"happiness": 1.0}, transition=hold),
            k(6.0, {"happiness": 1.0}, transition=release),
            k(7.2, {}, transition=hold),
            k(8.0, {}),
        ],
        fps=30.0,
    )
