"""The One-Euro filter (Casiez, Roussel and Vogel, "1 Euro Filter", CHI 2012) for tracked faces.

A low-pass filter whose cutoff rises with the signal's speed: slow motion is smoothed (little
jitter from the tracker), fast motion follows (little lag). Per channel, with ``dt`` the
seconds since the previous sample and x^ the previous output:

    alpha(fc, dt) = 1 / (1 + 1 / (2 pi fc dt))
    dx^ = dx^_prev + alpha(d_cutoff, dt) (dx - dx^_prev),   dx = (x - x^_prev) / dt
    fc  = min_cutoff + beta |dx^|
    x^  = x^_prev + alpha(fc, dt) (x - x^_prev)

These are the formula and the semantics of the viewer's ``web/src/OneEuro.ts`` (same defaults:
min_cutoff 1.5 Hz, beta 0.3, d_cutoff 1 Hz; the first sample, or one with ``dt <= 0``, passes
unchanged and primes the filter), so a face filtered here and one filtered in the viewer agree.

A lost face is a gap, not a jump: ``reset()`` (or a sample more than ``max_gap`` seconds after
the previous one) restarts the filter, and the next sample passes unchanged instead of the
output sweeping from the value before the gap.

``FaceFilter`` filters a tracked face per channel group, with the viewer's live-link settings
(``web/src/LiveLink.ts``): ``face`` (the expression controls; 2 Hz, beta 0.5), ``eyes`` (gaze,
blinks, lids: names as the viewer picks them; 4 Hz, beta 1), ``head`` (the head pose, radians;
0.8 Hz, beta 0.2).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError

__all__ = ["OneEuro", "OneEuroSettings", "ONE_EURO_DEFAULTS", "FaceFilter", "FACE_FILTER_DEFAULTS", "is_eye_name"]


@dataclass(frozen=True)
class OneEuroSettings:
    """min_cutoff : Hz, the cutoff at rest (lower: smoother, more lag)
    beta : how fast the cutoff rises with speed, Hz per unit/s (higher: less lag in fast motion)
    d_cutoff : Hz, the cutoff of the speed estimate
    """

    min_cutoff: float = 1.5
    beta: float = 0.3
    d_cutoff: float = 1.0

    def __post_init__(self):
        for name in ("min_cutoff", "beta", "d_cutoff"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ShiwaError(f"One-Euro {name}: expected a finite number >= 0, got {v!r}")
        if self.min_cutoff <= 0 or self.d_cutoff <= 0:
            raise ShiwaError(f"One-Euro cutoffs: expected Hz > 0, got min_cutoff={self.min_cutoff!r}, "
                             f"d_cutoff={self.d_cutoff!r}")


ONE_EURO_DEFAULTS = OneEuroSettings()
"""The viewer's ``ONE_EURO_DEFAULTS``: min_cutoff 1.5 Hz, beta 0.3, d_cutoff 1 Hz."""


def _alpha(cutoff, dt: float):
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


class OneEuro:
    """One-Euro filtering of ``channels`` values at once (one filter per channel).

    settings : ``OneEuroSettings`` (default ``ONE_EURO_DEFAULTS``)
    max_gap : seconds; a sample later than this after the previous one restarts the filter
        (None: never)
    """

    def __init__(self, channels: int, settings: OneEuroSettings = ONE_EURO_DEFAULTS, *, max_gap: float | None = 0.5):
        if isinstance(channels, bool) or not isinstance(channels, (int, np.integer)) or channels < 0:
            raise ShiwaError(f"expected a channel count >= 0, got {channels!r}")
        if not isinstance(settings, OneEuroSettings):
            raise ShiwaError(f"expected OneEuroSettings, got {type(settings).__name__}")
        if max_gap is not None and not (isinstance(max_gap, (int, float)) and math.isfinite(max_gap) and max_gap > 0):
            raise ShiwaError(f"max_gap: expected seconds > 0 or None, got {max_gap!r}")
        self.settings = settings
        self.max_gap = max_gap
        self._x = np.zeros(int(channels))
        self._dx = np.zeros(int(channels))
        self._speed = np.zeros(int(channels))
        self.primed = False

    @property
    def channels(self) -> int:
        return len(self._x)

    def reset(self) -> None:
        """Forget the past: the next sample passes unchanged (after a lost face)."""
        self.primed = False

    def filter(self, values, dt: float, *, out: np.ndarray | None = None) -> np.ndarray:
        """The filtered ``values`` ((channels,) numbers), ``dt`` seconds after the previous
        sample. Written to ``out`` when given (it may be ``values`` itself)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != self._x.shape:
            raise ShiwaError(f"expected {self.channels} values, got shape {v.shape}")
        if not np.isfinite(v).all():
            raise ShiwaError("expected finite values to filter, got NaN or infinity")
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ShiwaError(f"dt: expected seconds, got {dt!r}") from None
        if math.isnan(dt):
            raise ShiwaError("dt: expected seconds, got NaN")
        if out is None:
            out = np.empty_like(self._x)
        gap = self.max_gap is not None and dt > self.max_gap
        if not self.primed or not dt > 0 or gap:
            self._x[:] = v
            self._dx[:] = 0.0
            self.primed = True
            out[:] = v
            return out
        s = self.settings
        speed = self._speed
        np.subtract(v, self._x, out=speed)
        speed /= dt
        speed -= self._dx
        speed *= _alpha(s.d_cutoff, dt)
        self._dx += speed                      # dx^ = dx^_prev + alpha(d_cutoff) (dx - dx^_prev)
        np.abs(self._dx, out=speed)
        speed *= s.beta
        speed += s.min_cutoff                  # fc = min_cutoff + beta |dx^|
        a = _alpha(speed, dt)
        np.subtract(v, self._x, out=speed)
        speed *= a
        self._x += speed                       # x^ = x^_prev + alpha(fc) (x - x^_prev)
        out[:] = self._x
        return out


_EYE = re.compile(r"^eye|^eye_|blink|lid", re.IGNORECASE)


def is_eye_name(name: str) -> bool:
    """Whether ``name`` is filtered with the eyes (the viewer's ``isEyeName``)."""
    return bool(_EYE.search(name))


FACE_FILTER_DEFAULTS: Mapping[str, OneEuroSettings] = {
    "face": OneEuroSettings(2.0, 0.5, 1.0),
    "eyes": OneEuroSettings(4.0, 1.0, 1.0),
    "head": OneEuroSettings(0.8, 0.2, 1.0),
}
"""Per group, the viewer's ``LIVE_LINK_DEFAULTS`` (``d_cutoff`` as ``ONE_EURO_DEFAULTS``)."""


class FaceFilter:
    """A tracked face filtered per channel group: ``filter(controls, head, time)``.

    names : the control names of every frame, in order; eye names (``is_eye_name``) form the
        ``eyes`` group, the others the ``face`` group
    settings : group -> ``OneEuroSettings`` (missing groups: ``FACE_FILTER_DEFAULTS``)
    max_gap : seconds without a face after which the filters restart (see ``OneEuro``)
    """

    def __init__(self, names: Sequence[str], *, settings: Mapping[str, OneEuroSettings] | None = None,
                 max_gap: float | None = 0.5):
        settings = dict(FACE_FILTER_DEFAULTS) | dict(settings or {})
        unknown = set(settings) - set(FACE_FILTER_DEFAULTS)
        if unknown:
            raise ShiwaError(f"expected filter groups among {sorted(FACE_FILTER_DEFAULTS)}, got {sorted(unknown)}")
        self.names = tuple(names)
        eye = np.array([is_eye_name(n) for n in self.names], dtype=bool)
        self._eye_index = np.flatnonzero(eye)
        self._face_index = np.flatnonzero(~eye)
        self._face = OneEuro(len(self._face_index), settings["face"], max_gap=max_gap)
        self._eyes = OneEuro(len(self._eye_index), settings["eyes"], max_gap=max_gap)
        self._head = OneEuro(3, settings["head"], max_gap=max_gap)
        self._last_time: float | None = None

    def reset(self) -> None:
        """A lost face: every group restarts at the next frame."""
        for f in (self._face, self._eyes, self._head):
            f.reset()
        self._last_time = None

    def filter(self, values, head, time: float) -> tuple[np.ndarray, tuple[float, float, float]]:
        """(the filtered values, (len(names),) in [0, 1]; the filtered head (yaw, pitch, roll))
        of a face seen at ``time`` seconds."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (len(self.names),):
            raise ShiwaError(f"expected {len(self.names)} control values, got shape {v.shape}")
        dt = 0.0 if self._last_time is None else float(time) - self._last_time
        self._last_time = float(time)
        out = np.empty_like(v)
        out[self._face_index] = self._face.filter(v[self._face_index], dt)
        out[self._eye_index] = self._eyes.filter(v[self._eye_index], dt)
        np.clip(out, 0.0, 1.0, out=out)
        h = self._head.filter(np.asarray(head, dtype=np.float64).reshape(3), dt)
        return out, (float(h[0]), float(h[1]), float(h[2]))
