"""Small geometry helpers shared by every stage: one angle wrap for the whole package.

`wrap_angle` folds an angle (or an array of angles) into [-pi, pi]: the IEEE remainder by 2 pi,
exact for any angle already in range (a difference of two headings keeps its last bit) and
symmetric (+pi stays +pi, -pi stays -pi).
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np

TWO_PI = 2.0 * math.pi

_remainder = math.remainder


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a):
    """`a` (rad) folded into [-pi, pi]; a float for a number, an array for an array."""
    if type(a) is float or type(a) is int:
        return _remainder(a, TWO_PI)
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 0:
        return _remainder(float(arr), TWO_PI)
    # a - 2 pi round(a / 2 pi): exact where |a| < pi (the quotient rounds to zero), and the same
    # half-to-even choice as math.remainder at the ends.
    return arr - TWO_PI * np.round(arr / TWO_PI)
