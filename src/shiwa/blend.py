"""Blending functions of the time-varying homotopy (paper eq. 7-9).

The family is ``R_k(v) = a v^k / (a v^k + (1 - v)^k)`` with ``a = 1 + n``:
``order=1`` is eq. 7, ``order=2`` is eq. 8. For ``k >= 2`` the derivative vanishes at both
ends (eq. 9), so homotopy segments that share a contour meet tangent-continuously.

At ``n = -1`` (``a = 0``) the family collapses to ``R = 0`` on ``[0, 1)``; shiwa defines
``R(1) = 1`` there so that the end points always hold (METHOD.md), rather than rejecting
``n = -1``. The derivative at ``n = -1`` is 0 on ``[0, 1)``; at ``v = 1`` shiwa returns the
limit of ``R'(1)`` as ``n -> -1``: ``0`` for ``order >= 2`` (eq. 9 holds for every ``n``) and
``inf`` for ``order = 1`` (``R'(1) = 1 / (1 + n)``).
"""

from __future__ import annotations

import numpy as np

from .errors import BlendError

__all__ = ["blend", "blend_derivative", "blend_scalar", "check_blend_params"]


def check_blend_params(n: float, order: int) -> tuple[float, int]:
    """Validate the shape parameter ``n`` (>= -1, finite) and ``order`` (integer >= 1)."""
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise BlendError(f"expected an integer order >= 1, got {order!r}")
    if order < 1:
        raise BlendError(f"expected order >= 1, got {order}")
    try:
        n = float(n)
    except (TypeError, ValueError):
        raise BlendError(f"expected a real number n >= -1, got {n!r}") from None
    if not np.isfinite(n):
        raise BlendError(f"expected a finite n >= -1, got {n}")
    if n < -1.0:
        raise BlendError(f"expected n >= -1 (a = 1 + n >= 0), got n = {n}")
    return n, int(order)


def _as_v(v) -> np.ndarray:
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError):
        raise BlendError(f"expected real v in [0, 1], got {v!r}") from None
    if arr.dtype.kind not in "biuf":
        raise BlendError(f"expected real v in [0, 1], got an array of dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def blend_scalar(v: float, n: float = 0.0, order: int = 2) -> float:
    """``R_k(v; n)`` for one Python float, with no array allocation (per-frame time weights).

    The caller guarantees ``0 <= v <= 1``, ``n >= -1`` and an integer ``order >= 1``
    (validated once, e.g. by ``check_blend_params``).
    """
    a = 1.0 + n
    if a == 0.0:
        return 1.0 if v == 1.0 else 0.0
    p = a * v**order
    return p / (p + (1.0 - v) ** order)


def _check_v(v: np.ndarray) -> None:
    if not np.all(np.isfinite(v)):
        raise BlendError("expected finite v in [0, 1], got non-finite values")
    if v.size and (v.min() < 0.0 or v.max() > 1.0):
        raise BlendError(f"expected v in [0, 1], got values in [{v.min()}, {v.max()}]")


def blend(v, n: float = 0.0, *, order: int = 2, out: np.ndarray | None = None, check: bool = True):
    """The blending function ``R_k(v; n)`` (eq. 7 for ``order=1``, eq. 8 for ``order=2``).

    Parameters
    ----------
    v : float or (...) array_like in [0, 1]
    n : float >= -1, the shape parameter (``a = 1 + n``)
    order : int >= 1, the exponent k
    out : (...) float64 array, optional; receives the result (no allocation)
    check : validate ``v`` (set False only on hot paths whose input is known good)

    Returns
    -------
    float for scalar ``v`` without ``out``, else the (...) float64 array.
    """
    n, order = check_blend_params(n, order)
    v = _as_v(v)
    scalar = v.ndim == 0 and out is None
    if check:
        _check_v(v)
    a = 1.0 + n
    if out is None:
        out = np.empty(v.shape, dtype=np.float64)
    elif not isinstance(out, np.ndarray) or out.dtype.kind != "f":
        raise BlendError(f"expected out to be a float numpy array, got {type(out).__name__}")
    elif out.shape != v.shape:
        raise BlendError(f"expected out of shape {v.shape}, got {out.shape}")
    # a v^k / (a v^k + (1 - v)^k); the denominator is > 0 on [0, 1] whenever a > 0.
    if a == 0.0:
        out[...] = v == 1.0  # R = 0 on [0, 1), R(1) = 1 by definition
        return float(out) if scalar else out
    # (1 - v)^k first, so that ``out`` may be ``v`` itself (in-place evaluation).
    den = np.subtract(1.0, v, out=np.empty(v.shape))
    np.power(den, order, out=den)
    np.power(v, order, out=out)
    out *= a
    den += out
    np.divide(out, den, out=out)
    return float(out) if scalar else out


def blend_derivative(v, n: float = 0.0, *, order: int = 2):
    """Exact derivative ``dR_k/dv``.

    With ``p = v^k`` and ``q = (1 - v)^k``:
    ``R' = a k v^(k-1) (1-v)^(k-1) / (a p + q)^2`` (the numerator's cross terms reduce to
    ``a k [v^(k-1) (1-v)^k + v^k (1-v)^(k-1)] = a k v^(k-1) (1-v)^(k-1)``).
    For ``order=1`` this gives ``R'(0) = 1 + n`` and ``R'(1) = 1 / (1 + n)`` (eq. 9 fails);
    for ``order >= 2`` both ends are 0 (eq. 9 holds).
    """
    n, order = check_blend_params(n, order)
    v = _as_v(v)
    scalar = v.ndim == 0
    _check_v(v)
    a = 1.0 + n
    k = order
    p = v**k
    q = (1.0 - v) ** k
    den = (a * p + q) ** 2
    num = a * k * v ** (k - 1) * (1.0 - v) ** (k - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = num / den
    if a == 0.0:
        d = np.zeros_like(v)
        if k == 1:
            d[v == 1.0] = np.inf
    return float(d) if scalar else d
