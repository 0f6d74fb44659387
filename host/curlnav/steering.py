"""Steering: from the field's direction to left/right motor multipliers (paper, section II.H).

The paper's four pieces are written in the misalignment delta = theta_target - theta_0 (its
listing says theta_Target where it means delta). Each piece is linear in delta and the pieces
meet at -pi/2, 0 and pi/2, and at +-pi (both -1), so the command never jumps.
"""

from __future__ import annotations

import math

from curlnav.geometry import PI as _PI
from curlnav.geometry import TWO_PI as _TWO_PI
from curlnav.geometry import wrap_angle

_QUARTER = math.pi / 4.0
_HALF = math.pi / 2.0
_remainder = math.remainder  # curlnav.geometry.wrap_angle's float path, inlined in the hot path


def _fast(value) -> bool:
    """A finite Python float: the usual argument, taken without a conversion or a check call
    (x - x is 0.0 only for finite x; inf and NaN give NaN)."""
    return type(value) is float and value - value == 0.0


def misalignment(theta_target: float, heading: float) -> float:
    """delta = theta_target - heading, wrapped to [-pi, pi) (rad)."""
    if _fast(theta_target) and _fast(heading):
        delta = theta_target - heading
        if delta - delta == 0.0:  # else an overflow, left to the general path below
            delta = _remainder(delta, _TWO_PI)
            return -_PI if delta == _PI else delta
    a = _finite(theta_target, "theta_target")
    b = _finite(heading, "heading")
    return wrap_angle(a - b)


def wheel_multipliers(delta: float) -> tuple[float, float]:
    """(left, right) motor multipliers in [-1, 1] for a misalignment delta (rad, any finite
    value: it is wrapped to [-pi, pi) first). Positive delta (target to the left) slows the left
    wheel; beyond +-pi/2 the outer wheel reverses too, down to both -1 at +-pi."""
    d = _remainder(delta if _fast(delta) else _finite(delta, "delta"), _TWO_PI)  # +pi and -pi give the same (-1, -1)
    # In each piece one wheel is at +-1 and the other varies; rounding at the ends of a piece
    # must not take the varying one out of [-1, 1].
    if d < -_HALF:
        left = 2.0 + (d + _QUARTER) / _QUARTER
        return (1.0 if left > 1.0 else (-1.0 if left < -1.0 else left)), -1.0
    if d < 0.0:
        right = 1.0 + d / _QUARTER
        return 1.0, (1.0 if right > 1.0 else (-1.0 if right < -1.0 else right))
    if d < _HALF:
        left = 1.0 - d / _QUARTER
        return (1.0 if left > 1.0 else (-1.0 if left < -1.0 else left)), 1.0
    right = 2.0 - (d - _QUARTER) / _QUARTER
    return -1.0, (1.0 if right > 1.0 else (-1.0 if right < -1.0 else right))


def _finite(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number (rad), got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {number}")
    return number
