"""Compiled loops of `CurlGuidance.step` (numba, plain loops, no fast-math).

A step looks at every hit a few times: where it is from the robot, whether it is in front of
the motion, how far along and across the robot-to-target line it lies, which hits are nearest
that line on either side, how wide the passage they leave is, and the D factor and weight of
each. As numpy expressions that is some forty array calls a step, each costing its call more
than its arithmetic at a LIDAR's few hundred hits; here it is two loops. The exponential and
the weighted sum stay numpy's (its vectorised exp and the BLAS dot product), so the field comes
out as numpy has always computed it.

Inputs are float64 arrays (C-contiguous; (N, 2) for points) and Python numbers; the buffers the
loops write are the caller's (made once per size, reused). `ensure_ready()` compiles or loads
both once per process.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

_INF = math.inf
_jit = numba.njit(cache=True, nogil=True)


@_jit
def look(pts, x0, y0, tx, ty, mx, my, k_fall, d, exponent, along, side, ahead):
    """Each hit of `pts` (N, 2) seen from the robot at (x0, y0), into the first N rows of the
    buffers (which may be longer): d = hit - robot (into `d`, (>= N, 2)), the
    exponent -|d|^2 / sigma^2 (k_fall = -1 / sigma^2), whether it is in front of the motion
    (mx, my) (d . m > 0), and its coordinates along and across (left positive) the unit
    robot-to-target direction (tx, ty). Returns (all finite, i_left, i_right): whether every
    squared distance is below infinity (a NaN or infinite coordinate, or one whose square
    overflows, makes it NaN or inf), and the hits nearest the line on each side: the smallest
    side with its sign bit clear (+0 first) and the one with its sign bit set closest to zero
    (-0 first), -1 where there is none; ties go to the first."""
    finite = True
    i_left = -1
    i_right = -1
    best_left = _INF
    best_right = -_INF
    for i in range(pts.shape[0]):
        ex = pts[i, 0] - x0
        ey = pts[i, 1] - y0
        d[i, 0] = ex
        d[i, 1] = ey
        q = ex * ex + ey * ey
        if not q < _INF:
            finite = False
        exponent[i] = q * k_fall
        ahead[i] = ex * mx + ey * my > 0.0
        along[i] = ex * tx + ey * ty
        s = ey * tx - ex * ty
        side[i] = s
        if math.copysign(1.0, s) > 0.0:
            if i_left < 0 or s < best_left:
                i_left, best_left = i, s
        elif i_right < 0 or s > best_right:
            i_right, best_right = i, s
    return finite, i_left, i_right


@_jit
def decide(d, fade, along, side, ahead, n_hard, i_left, i_right, half, sparse, pass_width, exit_width,
           sign, h0, s0, tie, tx, ty, mx, my, d_all, weight):  # fmt: skip
    """The rest of the step, after `look` and fade = exp(exponent), for the first len(d_all)
    hits of the buffers (`look`'s, which may be longer): the mode switch, the sign a
    dense spell starts with, each hit's D factor (into `d_all`) and weight k_i D_i fade_i (into
    the first column of `weight`, (>= N, 2), the real parts of a complex array whose imaginary
    parts stay zero; k_i left out, and returned as the common factor, unless hard and soft hits
    of different weights are mixed). `half`: half the distance to the target; `sparse`: the
    mode before this step; `sign`: the held dense rotation. Returns (dense, sign, k).

    The switch (CurlGuidance.step): the width of the passage the robot-to-target line crosses
    (`gap`) against `pass_width` in sparse mode and `exit_width` in dense mode. Usually the
    nearest hits on each side lie between robot and target, and then they are the passage's
    references: the gap is their distance when that is at least the width, else their lateral
    spacing, and only when neither settles it is the band of candidates searched."""
    n = d_all.shape[0]
    width = pass_width if sparse else exit_width
    gap = _INF
    if i_left >= 0 and i_right >= 0 and side[i_left] <= width and side[i_right] >= -width:
        if abs(along[i_left] - half) <= half and abs(along[i_right] - half) <= half:
            gap = math.hypot(d[i_left, 0] - d[i_right, 0], d[i_left, 1] - d[i_right, 1])  # above the gap
            if gap >= width:
                gap = side[i_left] - side[i_right]  # below it
                if gap <= width:
                    gap = _gap(d, along, side, n, half, width)
        else:
            gap = _gap(d, along, side, n, half, width)  # a nearest hit is beyond an end
    dense = not sparse
    if sparse:
        if gap < pass_width:
            dense = True
            sign = _first_sign(d, fade, side, ahead, n, n_hard, h0, s0, tie, tx, ty, mx, my)
    elif gap > exit_width:
        dense = False
        sign = 0.0
    mixed = 0 < n_hard < n and h0 != s0
    for i in range(n):
        a = 1.0 if ahead[i] else 0.0
        # +1 left of the line, -1 right (the sign of the side, zeros included), 0 behind
        di = a * sign if dense else math.copysign(a, side[i])
        d_all[i] = di
        w = di * fade[i]
        if mixed:
            w *= h0 if i < n_hard else s0
        weight[i, 0] = w
    if mixed:
        return dense, sign, 1.0
    return dense, sign, (h0 if n_hard == n else s0)


@_jit
def _gap(d, along, side, n, half, width):
    """CurlGuidance's passage width when the nearest hits do not settle it: of the hits between
    robot and target (|along - half| <= half), the nearest the line on each side are the
    references; the gap is the smallest distance from a reference to a candidate (a hit in that
    band within `width` of the line) on the other side. It lies between the references' lateral
    spacing and their distance, so when those bounds already settle the comparison with the
    width, the bound is returned. inf when no hit on one side is within the width. (The first
    `n` hits of the buffers.)"""
    il = -1
    ir = -1
    for i in range(n):
        if abs(along[i] - half) <= half:
            s = side[i]
            if math.copysign(1.0, s) > 0.0:
                if il < 0 or s < side[il]:
                    il = i
            elif ir < 0 or s > side[ir]:
                ir = i
    if il < 0 or ir < 0 or not (side[il] <= width and side[ir] >= -width):
        return _INF  # no candidate on one side: the line is open
    upper = math.hypot(d[il, 0] - d[ir, 0], d[il, 1] - d[ir, 1])
    if upper < width:
        return upper
    lower = side[il] - side[ir]
    if lower > width:
        return lower
    best = _INF
    for i in range(n):
        if abs(along[i] - half) <= half and abs(side[i]) <= width:
            ref = il if math.copysign(1.0, side[i]) < 0.0 else ir  # the other side's reference
            g = math.hypot(d[i, 0] - d[ref, 0], d[i, 1] - d[ref, 1])
            if g < best:
                best = g
    return best


@_jit
def _first_sign(d, fade, side, ahead, n, n_hard, h0, s0, tie, tx, ty, mx, my):
    """The rotation a dense spell starts with: the one most of the field already has. Each hit
    in front votes with its sparse sign, weighted by its field's strength k_i |d_i| fade_i;
    below `tie` of the total it is a tie, and a tie follows the motion: moving to the left of
    the target line keeps obstacles on the right (-1), otherwise +1. (The first `n` hits.)"""
    total = 0.0
    vote = 0.0  # left minus right
    for i in range(n):
        if ahead[i]:
            strength = math.hypot(d[i, 0], d[i, 1]) * fade[i]
            if n_hard < n:
                strength *= h0 if i < n_hard else s0
            total += strength
            vote += math.copysign(strength, side[i])
    if abs(vote) > tie * total:
        return 1.0 if vote > 0.0 else -1.0
    return -1.0 if tx * my - ty * mx > 0.0 else 1.0


_ready_s: float | None = None


def ensure_ready() -> float:
    """Compile (or load from __pycache__) both loops once per process, on tiny inputs of the
    types a step passes, so that no control cycle waits for it; returns the seconds the first
    call took."""
    global _ready_s
    if _ready_s is None:
        t0 = time.perf_counter()
        p = np.zeros((1, 2))
        v = np.zeros(1)
        ahead = np.zeros(1, dtype=np.bool_)
        look(p, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, p, v, v, v, ahead)
        decide(p, v, v, v, ahead, 1, 0, -1, 1.0, True, 0.5, 0.75, 0.0, 1.0, 1.0, 1e-9, 1.0, 0.0, 1.0, 0.0, v, p)
        _ready_s = time.perf_counter() - t0
    return _ready_s


def dispatchers() -> list:
    """The compiled functions a step calls (for counting their compiled versions)."""
    return [look, decide]
