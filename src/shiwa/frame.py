"""The frame: one instant of a performance, the unit every part of shiwa passes around.

Timelines (``shiwa.anim.timeline``) and captured performances (``shiwa.anim.capture``) make
frames; the rig, the renderers and the exporters consume them::

    frame = Frame({"surprise": 1.0, "AU12": 0.3}, n_t=2.0, head=(0.1, 0.0, 0.0), time=1.5)
    vertices = rig.evaluate(frame.controls, n_s=frame.n_s, n_t=frame.n_t, head=frame.head)
    # or: frame.evaluate(rig)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from .errors import ControlError

__all__ = ["Frame", "check_head", "check_homotopy_param"]


def check_homotopy_param(value, what: str, *, error=ControlError):
    """``value`` as None, a float >= -1, or a read-only mapping region -> float >= -1.

    ``what`` names the parameter in the error (``"n_s"``, ``"n_t"``). The domain is eq. 7/8's:
    ``a = 1 + n >= 0``.
    """
    if value is None:
        return None
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise error(f"{what}: expected region names as strings, got {k!r}")
            out[k] = _check_n(v, f"{what}[{k!r}]", error)
        return MappingProxyType(out)
    return _check_n(value, what, error)


def _check_n(value, what: str, error) -> float:
    if isinstance(value, (bool, str, bytes)) or not hasattr(value, "__float__"):
        raise error(f"{what}: expected a number >= -1, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or x < -1.0:
        raise error(f"{what}: expected a finite number >= -1, got {x!r}")
    return x


def check_head(head, *, error=ControlError, where: str = "head") -> tuple[float, float, float] | None:
    """``head`` as None or a (yaw, pitch, roll) tuple of finite floats, radians; ``where``
    names it in the error."""
    if head is None:
        return None
    try:
        h = tuple(head)
    except TypeError:
        raise error(f"{where}: expected (yaw, pitch, roll) radians, got {head!r}") from None
    if len(h) != 3:
        raise error(f"{where}: expected (yaw, pitch, roll) radians, got {len(h)} values")
    out = []
    for name, v in zip(("yaw", "pitch", "roll"), h):
        if isinstance(v, (bool, str, bytes)) or not hasattr(v, "__float__") or not math.isfinite(float(v)):
            raise error(f"{where}: expected a finite {name} in radians, got {v!r}")
        out.append(float(v))
    return (out[0], out[1], out[2])


@dataclass(frozen=True)
class Frame:
    """One instant: named control values plus the homotopy parameters.

    controls : mapping name -> value in [0, 1], any name of ``shiwa.runtime.controls.ALL_CONTROLS``
        (validated; stored read-only)
    n_s : None (each wrinkle region's default), a float >= -1 for every region, or a mapping
        region name -> float: the shape parameter of eq. 5 (fold profile)
    n_t : the same for the time parameter of eq. 6 (timing of the wrinkles)
    head : None or (yaw, pitch, roll) radians, the rigid head rotation
    time : seconds from the start of the performance, or None for a frame on its own
    """

    controls: Mapping[str, float] = field(default_factory=dict)
    n_s: float | Mapping[str, float] | None = None
    n_t: float | Mapping[str, float] | None = None
    head: tuple[float, float, float] | None = None
    time: float | None = None

    def __post_init__(self):
        from .runtime.controls import check_controls

        object.__setattr__(self, "controls", MappingProxyType(check_controls(self.controls)))
        object.__setattr__(self, "n_s", check_homotopy_param(self.n_s, "n_s"))
        object.__setattr__(self, "n_t", check_homotopy_param(self.n_t, "n_t"))
        object.__setattr__(self, "head", check_head(self.head))
        if self.time is not None:
            t = self.time
            if isinstance(t, (bool, str, bytes)) or not hasattr(t, "__float__") or not math.isfinite(float(t)):
                raise ControlError(f"time: expected finite seconds, got {t!r}")
            object.__setattr__(self, "time", float(t))

    def activations(self) -> dict[str, float]:
        """Actuator activations of ``controls`` (``shiwa.runtime.controls.resolve``)."""
        from .runtime.controls import resolve

        return resolve(self.controls)

    def evaluate(self, rig):
        """``rig.evaluate`` of this frame: (V, 3) vertices, metres."""
        return rig.evaluate(dict(self.controls), n_s=self.n_s, n_t=self.n_t, head=self.head)

    def __eq__(self, other):
        if not isinstance(other, Frame):
            return NotImplemented
        return (
            dict(self.controls) == dict(other.controls)
            and _plain(self.n_s) == _plain(other.n_s)
            and _plain(self.n_t) == _plain(other.n_t)
            and self.head == other.head
            and self.time == other.time
        )

    __hash__ = None  # mappings inside: not hashable


def _plain(v):
    return dict(v) if isinstance(v, Mapping) else v
