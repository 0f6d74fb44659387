"""The compiled guidance step: `CurlGuidance.step`'s arithmetic in one call (numba, plain loops,
no fast-math).

A step looks at every hit a few times: where it is from the robot, whether it is in front of
the motion, how far along and across the robot-to-target line it lies, which hits are nearest
that line on either side, how wide the passage they leave is, the D factor and Gaussian weight
of each, and the weighted sum that is the obstacles' field. At a LIDAR's few hundred hits the
cost of a step is the number of distinct calls it makes more than its arithmetic (and between
two control cycles the rest of the robot's work evicts the caches, so each call also pays its
cold misses): here it is one call, from the input arrays to the field, its direction, the mode
and the D factors. The exponentials are the C library's exp (math.exp), the sum a plain loop in
hit order (the hard hits, then the soft ones); see docs/algorithm.md section 7.

`step` is compiled for the types a planner passes (float64 arrays, C-contiguous and writable;
Python or numpy floats) and for no other: `ensure_ready()` compiles (or loads) it once per
process and then locks it, so a call with other types raises TypeError at once instead of
compiling in a control cycle. `CurlGuidance.step` then converts its inputs and calls `step_at`,
the same step with the robot's state and the target as numbers.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

_INF = math.inf
_jit = numba.njit(cache=True, nogil=True)
# exp(x) is 0.0 below this (the smallest subnormal is 2^-1074, exp(-745.14) / 2): those hits are
# given their 0.0 without the call (the C library's exp is slow where it underflows).
_EXP_ZERO = -746.0

# What `step` says about its inputs (its first result).
OK = 0
UNUSUAL = 1  # an input of another shape, a NaN or infinity, or coordinates whose squares overflow
OVERFLOW = 2  # finite inputs whose field overflows (the mode and the sign are still the step's)

# The constants of a configuration, in the order of `step`'s `params` (CurlGuidance makes them).
PARAMS = ("t0", "h0", "s0", "standstill_speed", "pass_width", "exit_width", "k_fall", "tie")


@_jit
def step(hard, soft, position, velocity, target, heading, sparse, sign, params):
    """One guidance step, the whole of CurlGuidance.step's arithmetic: where each hit is, the
    mode switch, the D factors and the field G = T + H + S with its direction.

    hard (N, 2), soft (M, 2): world-frame hits; position, velocity, target: (2,); heading: rad;
    `sparse`: the mode before this step; `sign`: the held dense rotation; `params`: the
    configuration's constants in the order of PARAMS (k_fall = -1 / sigma^2; `tie`: the share of
    the vote below which the first dense sign is a tie).

    Returns (status, dense, sign, field, theta, d_hard, d_soft): `status` OK, UNUSUAL (an input
    of another shape, not finite, or a squared distance that overflows: nothing else is valid)
    or OVERFLOW (the field is not finite); the mode (dense or not) and the rotation held from now
    on; the field (2,); its direction atan2(G_y, G_x), NaN where the field is zero (the caller
    keeps the heading); the D factors of the hard and of the soft hits (views of one array).

    With d_i = r_i - r_0 the hit seen from the robot and fade_i = exp(-|d_i|^2 / sigma^2):
        T     = T0 (r_T - r_0) / |r_T - r_0|   (zero on the target)
        H + S = sum_i k_i D_i fade_i (dy_i, -dx_i)   (k_i = H0, or S0 for soft hits)
    summed in hit order, hits behind the motion (D = 0) left out; fade_i = math.exp (the C
    library's), computed for the hits in front only. It replaces numpy's vectorised exp and the
    BLAS dot product the step used to make, which summed in another order."""
    if position.shape[0] != 2 or velocity.shape[0] != 2 or target.shape[0] != 2:
        no = np.empty(0)
        return UNUSUAL, False, sign, np.zeros(2), math.nan, no, no
    return step_at(
        hard, soft, position[0], position[1], heading, velocity[0], velocity[1], target[0], target[1], sparse, sign,
        params,
    )  # fmt: skip


@_jit
def step_at(hard, soft, x0, y0, theta0, vx, vy, xt, yt, sparse, sign, params):
    """`step` with the robot's position (x0, y0), heading theta0, velocity (vx, vy) and the
    target (xt, yt) as numbers (the entry for inputs that were not float64 arrays)."""
    n = hard.shape[0]
    m = soft.shape[0]
    count = n + m
    field = np.zeros(2)
    d_all = np.empty(count)
    if hard.shape[1] != 2 or soft.shape[1] != 2 or params.shape[0] != len(PARAMS):
        return UNUSUAL, False, sign, field, math.nan, d_all[:n], d_all[n:]
    if not (
        math.isfinite(x0)
        and math.isfinite(y0)
        and math.isfinite(theta0)
        and math.isfinite(vx)
        and math.isfinite(vy)
        and math.isfinite(xt)
        and math.isfinite(yt)
    ):
        return UNUSUAL, False, sign, field, math.nan, d_all[:n], d_all[n:]
    t0, h0, s0, standstill, pass_width, exit_width, k_fall, tie = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7],
    )  # fmt: skip

    # T = T0 (r_T - r_0) / |r_T - r_0|: constant norm; zero on the target itself.
    ux = xt - x0
    uy = yt - y0
    distance = math.hypot(ux, uy)
    cos0 = math.cos(theta0)
    sin0 = math.sin(theta0)
    if distance > 0.0:
        tx = ux / distance
        ty = uy / distance
        gx = t0 * tx
        gy = t0 * ty
    else:
        tx = cos0  # the line to the target degenerates: look along the heading
        ty = sin0
        gx = 0.0
        gy = 0.0
    # "Behind" is judged against the velocity, or the heading when standing still.
    if math.hypot(vx, vy) < standstill:
        mx = cos0
        my = sin0
    else:
        mx = vx
        my = vy

    dense = not sparse
    if m == 0:
        pts = hard
    elif n == 0:
        pts = soft
    else:
        pts = np.concatenate((hard, soft))
    if count == 0:
        if dense:  # no hits: the line is open
            dense = False
            sign = 0.0
    else:
        # Every squared distance finite (a NaN or infinite coordinate, or one whose square
        # overflows, makes it NaN or inf), and the hits nearest the line on each side: the
        # smallest side with its sign bit clear (+0 first) and the one with its sign bit set
        # closest to zero (-0 first); ties go to the first.
        i_left = -1
        i_right = -1
        best_left = _INF
        best_right = -_INF
        for i in range(count):
            ex, ey, along, s = _seen(pts, i, x0, y0, tx, ty)
            if not ex * ex + ey * ey < _INF:
                return UNUSUAL, False, sign, field, math.nan, d_all[:n], d_all[n:]
            if math.copysign(1.0, s) > 0.0:
                if i_left < 0 or s < best_left:
                    i_left, best_left = i, s
            elif i_right < 0 or s > best_right:
                i_right, best_right = i, s
        dense, sign = _switch(
            pts, n, x0, y0, tx, ty, mx, my, i_left, i_right, distance / 2.0, sparse,
            pass_width, exit_width, sign, h0, s0, tie, k_fall,
        )  # fmt: skip
        # H + S = sum_i k_i D_i (y_i - y0, -(x_i - x0)) exp(-|r_i - r_0|^2 / sigma^2), with k
        # taken out of the sum unless hard and soft hits of different weights are mixed.
        mixed = 0 < n < count and h0 != s0
        sx = 0.0
        sy = 0.0
        for i in range(count):
            ex, ey, along, s = _seen(pts, i, x0, y0, tx, ty)
            ahead = ex * mx + ey * my > 0.0
            a = 1.0 if ahead else 0.0
            # +1 left of the line, -1 right (the sign of the side, zeros included), 0 behind
            di = a * sign if dense else math.copysign(a, s)
            d_all[i] = di
            if ahead:
                w = di * _fade(ex, ey, k_fall)
                if mixed:
                    w *= h0 if i < n else s0
                sx += w * ey
                sy += w * ex
        k = 1.0 if mixed else (h0 if n == count else s0)
        gx += k * sx
        gy -= k * sy
    field[0] = gx
    field[1] = gy
    if not (math.isfinite(gx) and math.isfinite(gy)):
        return OVERFLOW, dense, sign, field, math.nan, d_all[:n], d_all[n:]
    theta = math.nan if gx == 0.0 and gy == 0.0 else math.atan2(gy, gx)
    return OK, dense, sign, field, theta, d_all[:n], d_all[n:]


@_jit
def _seen(pts, i, x0, y0, tx, ty):
    """Hit i of `pts` seen from the robot at (x0, y0): its offset (ex, ey) and its coordinates
    along and across (left positive) the unit robot-to-target direction (tx, ty)."""
    ex = pts[i, 0] - x0
    ey = pts[i, 1] - y0
    return ex, ey, ex * tx + ey * ty, ey * tx - ex * ty


@_jit
def _fade(ex, ey, k_fall):
    """exp(-|d|^2 / sigma^2) of the offset d = (ex, ey) (k_fall = -1 / sigma^2): math.exp."""
    e = (ex * ex + ey * ey) * k_fall
    return math.exp(e) if e > _EXP_ZERO else 0.0


@_jit
def _switch(pts, n_hard, x0, y0, tx, ty, mx, my, i_left, i_right, half, sparse, pass_width, exit_width,
            sign, h0, s0, tie, k_fall):  # fmt: skip
    """The mode switch (CurlGuidance.step): the width of the passage the robot-to-target line
    crosses (`gap`) against `pass_width` in sparse mode and `exit_width` in dense mode; entering
    dense mode chooses the first rotation (_first_sign), leaving it forgets the rotation.
    `i_left`, `i_right`: the hits nearest the line on each side (-1: none); `half`: half the
    distance to the target. Returns (dense, sign).

    Usually the nearest hits on each side lie between robot and target, and then they are the
    passage's references: the gap is their distance when that is at least the width, else their
    lateral spacing, and only when neither settles it is the band of candidates searched."""
    width = pass_width if sparse else exit_width
    gap = _INF
    if i_left >= 0 and i_right >= 0:
        lx, ly, l_along, l_side = _seen(pts, i_left, x0, y0, tx, ty)
        rx, ry, r_along, r_side = _seen(pts, i_right, x0, y0, tx, ty)
        if l_side <= width and r_side >= -width:
            if abs(l_along - half) <= half and abs(r_along - half) <= half:
                gap = math.hypot(lx - rx, ly - ry)  # above the gap
                if gap >= width:
                    gap = l_side - r_side  # below it
                    if gap <= width:
                        gap = _gap(pts, x0, y0, tx, ty, half, width)
            else:
                gap = _gap(pts, x0, y0, tx, ty, half, width)  # a nearest hit is beyond an end
    dense = not sparse
    if sparse:
        if gap < pass_width:
            dense = True
            sign = _first_sign(pts, n_hard, x0, y0, tx, ty, mx, my, h0, s0, tie, k_fall)
    elif gap > exit_width:
        dense = False
        sign = 0.0
    return dense, sign


@_jit
def _gap(pts, x0, y0, tx, ty, half, width):
    """CurlGuidance's passage width when the nearest hits do not settle it: of the hits between
    robot and target (|along - half| <= half), the nearest the line on each side are the
    references; the gap is the smallest distance from a reference to a candidate (a hit in that
    band within `width` of the line) on the other side. It lies between the references' lateral
    spacing and their distance, so when those bounds already settle the comparison with the
    width, the bound is returned. inf when no hit on one side is within the width."""
    count = pts.shape[0]
    il = -1
    ir = -1
    best_left = _INF
    best_right = -_INF
    for i in range(count):
        _, _, along, s = _seen(pts, i, x0, y0, tx, ty)
        if abs(along - half) <= half:
            if math.copysign(1.0, s) > 0.0:
                if il < 0 or s < best_left:
                    il, best_left = i, s
            elif ir < 0 or s > best_right:
                ir, best_right = i, s
    if il < 0 or ir < 0 or not (best_left <= width and best_right >= -width):
        return _INF  # no candidate on one side: the line is open
    lx, ly, _, _ = _seen(pts, il, x0, y0, tx, ty)
    rx, ry, _, _ = _seen(pts, ir, x0, y0, tx, ty)
    upper = math.hypot(lx - rx, ly - ry)
    if upper < width:
        return upper
    lower = best_left - best_right
    if lower > width:
        return lower
    best = _INF
    for i in range(count):
        ex, ey, along, s = _seen(pts, i, x0, y0, tx, ty)
        if abs(along - half) <= half and abs(s) <= width:
            if math.copysign(1.0, s) < 0.0:  # the other side's reference
                g = math.hypot(ex - lx, ey - ly)
            else:
                g = math.hypot(ex - rx, ey - ry)
            if g < best:
                best = g
    return best


@_jit
def _first_sign(pts, n, x0, y0, tx, ty, mx, my, h0, s0, tie, k_fall):
    """The rotation a dense spell starts with: the one most of the field already has. Each hit
    in front votes with its sparse sign, weighted by its field's strength
    k_i |d_i| exp(-|d_i|^2 / sigma^2); below `tie` of the total it is a tie, and a tie follows
    the motion: moving to the left of the target line keeps obstacles on the right (-1),
    otherwise +1. (The first `n` hits are hard ones, the rest soft.)"""
    count = pts.shape[0]
    total = 0.0
    vote = 0.0  # left minus right
    for i in range(count):
        ex, ey, _, s = _seen(pts, i, x0, y0, tx, ty)
        if ex * mx + ey * my > 0.0:
            strength = math.hypot(ex, ey) * _fade(ex, ey, k_fall)
            if n < count:
                strength *= h0 if i < n else s0
            total += strength
            vote += math.copysign(strength, s)
    if abs(vote) > tie * total:
        return 1.0 if vote > 0.0 else -1.0
    return -1.0 if tx * my - ty * mx > 0.0 else 1.0


_ready_s: float | None = None


def ensure_ready() -> float:
    """Compile (or load from __pycache__) `step` and `step_at` once per process, on tiny inputs of the types a
    planner passes, so that no control cycle waits for it, and lock it to those types (a call
    with others raises TypeError; CurlGuidance.step converts them); returns the seconds the
    first call took."""
    global _ready_s
    if _ready_s is None:
        t0 = time.perf_counter()
        hits = np.zeros((1, 2))
        xy = np.zeros(2)
        params = np.array([0.01, 1.0, 1.0, 1e-3, 0.5, 1.0, -1.0, 1e-9])
        step(hits, hits, xy, xy, xy, 0.0, True, 0.0, params)
        step_at(hits, hits, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, 0.0, params)
        for kernel in (step, step_at):
            kernel.disable_compile()
        _ready_s = time.perf_counter() - t0
    return _ready_s


def dispatchers() -> list:
    """The compiled functions a step calls (for counting their compiled versions)."""
    return [step, step_at]
