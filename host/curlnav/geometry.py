"""Small geometry helpers shared by every stage: one angle wrap for the whole package.

`wrap_angle` folds an angle (or an array of angles) into [-pi, pi): the IEEE remainder by 2 pi,
exact for any angle already inside (a difference of two headings keeps its last bit), with the
seam on one side only (+pi becomes -pi, as the modulo form (a + pi) % 2 pi - pi had it), so an
angle has one representative.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np

PI = math.pi
TWO_PI = 2.0 * math.pi

_remainder = math.remainder


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a):
    """`a` (rad) folded into [-pi, pi); a float for a number, an array for an array."""
    if type(a) is float or type(a) is int:
        w = _remainder(a, TWO_PI)  # exact, in [-pi, pi]
        return -PI if w == PI else w
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 0:
        w = _remainder(float(arr), TWO_PI)
        return -PI if w == PI else w
    # a - 2 pi round(a / 2 pi): exact where |a| < pi (the quotient rounds to zero); the rounding
    # of a / 2 pi can leave a value a hair beyond either end, which one more turn brings inside.
    q = arr / TWO_PI
    np.round(q, out=q)
    q *= TWO_PI
    w = arr - q
    if w.size and (w.max() >= PI or w.min() < -PI):  # rare: test first, fix only then
        w = np.where(w >= PI, w - TWO_PI, w)
        w = np.where(w < -PI, w + TWO_PI, w)
    return w
