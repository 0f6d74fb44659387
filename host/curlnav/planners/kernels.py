"""Compiled inner loops of the `curlnav` planner and its helpers (numba, plain loops).

At a LIDAR's few hundred hits a numpy expression costs its call, not its arithmetic: a step
made of a few hundred array calls lasts milliseconds. Each function here is one of those
expressions written as the loop it stands for, compiled once (`cache=True` keeps the machine
code under __pycache__, so a later process loads it instead of compiling). The arithmetic is
the numpy code's, in the same order and without fast-math: sums, products, comparisons and
cos/sin/hypot/sqrt give the same bits; exp, atan2 and asin come from the C library here and
may differ from numpy's vectorised ones in the last bit.

Inputs are float64 arrays (C-contiguous (N, 2) for points) and Python numbers; the callers in
planners/ convert. `warm_up()` compiles or loads every kernel (a few seconds the first time).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir  # type: ignore[import-untyped]  # (no type information published)
from numba import types
from numba.extending import intrinsic

from curlnav.guidance import kernels as guidance_kernels

PI = math.pi
TWO_PI = 2.0 * math.pi
MAX_SIDE = 12  # tracking.MAX_SIDE: beams checked either side of a hit in an older scan

_jit = numba.njit(cache=True, nogil=True)
_inline = numba.njit(cache=True, nogil=True, inline="always")  # helpers of the kernels


@_inline
def _plain_corridors(free, x, y, cos_k, sin_k, hw, front, half_length):
    """Lowers `free` (per heading (cos_k, sin_k)) to along - front on each heading whose
    corridor of half width `hw` the point (x, y) is beside or ahead of (along > -half_length):
    the test for the points so close that they can lie in the corridor of a heading they are
    behind."""
    for k in range(cos_k.shape[0]):
        c = cos_k[k]
        s = sin_k[k]
        along = c * x + s * y
        lateral = c * y - s * x
        if abs(lateral) < hw and along > -half_length:
            d = along - front
            if d < free[k]:
                free[k] = d


@_jit
def free_distance(pts, r, rel, half, r_close, r_far, hw, front, half_length, reach, cos_k, sin_k):
    """CurlnavPlanner._free_distance's grid: for each heading phi0 + k 2 pi / C (cos_k, sin_k
    its cos and sin), how far the front can go before the corridor of half width `hw` meets a
    point of `pts` (ranges `r`); `reach` where nothing does, never below 0. Points within
    `r_close` take the plain test on every heading; those within `r_far` only the run of
    headings whose corridor they can be in: |rel - k 2 pi / C| <= half, where `rel` is each
    point's bearing less phi0 and `half` = asin(hw / r) (numpy's, vectorised: the arcs come
    out as numpy's code found them)."""
    n = cos_k.shape[0]
    step = TWO_PI / n
    free = np.full(n, reach)
    for i in range(pts.shape[0]):
        ri = r[i]
        x = pts[i, 0]
        y = pts[i, 1]
        if ri < r_close:
            _plain_corridors(free, x, y, cos_k, sin_k, hw, front, half_length)
        elif ri < r_far:
            lo = np.int64(np.ceil((rel[i] - half[i]) / step))
            count = np.int64(np.floor((rel[i] + half[i]) / step)) - lo + 1
            if count > n:
                count = n
            k = lo  # lo mod n (|lo| is within a few turns of the grid), then the run, wrapping round
            while k < 0:
                k += n
            while k >= n:
                k -= n
            for _ in range(count):
                d = x * cos_k[k] + y * sin_k[k] - front
                if d < free[k]:
                    free[k] = d
                k += 1
                if k == n:
                    k = 0
    for k in range(n):
        if free[k] < 0.0:
            free[k] = 0.0
    return free


# -- the heading choice and the free distances (CurlnavPlanner's safety layer) -------------------

# The corridors' runs of headings are found from bearings and arcs computed here to within
# 1.2e-5 rad (A&S 4.4.49), not numpy's arctan2 and arcsin (vectorised, they differ from the C
# library's in the last bit, and cost more than the rest). A run's end within EDGE_TOL of a grid
# heading is settled by the corridor test on that heading itself (|lateral| <= half width, what
# numpy's arcs stand for); within LATERAL_TOL m of the corridor's edge only numpy's arcs can
# tell, and the kernel says so (the caller then takes `free_distance` with numpy's arcs).
EDGE_TOL = 1e-4  # rad
LATERAL_TOL = 1e-9  # m


@_jit
def _atan01(z):
    """atan(z) for 0 <= z <= 1, within 1.2e-5 rad."""
    z2 = z * z
    return z * (0.9998660 + z2 * (-0.3302995 + z2 * (0.1801410 + z2 * (-0.0851330 + z2 * 0.0208351))))


@_jit
def _approx_atan2(y, x):
    """atan2(y, x) within 1.2e-5 rad (the seam's side may differ: callers work modulo 2 pi).
    Written without branches on the signs (they are a coin toss from one point to the next)."""
    ax = abs(x)
    ay = abs(y)
    big = max(ax, ay)
    a = _atan01(min(ax, ay) / big) if big > 0.0 else 0.0
    a = 0.5 * PI - a if ay > ax else a
    a = PI - a if x < 0.0 else a
    return -a if y < 0.0 else a


@_jit
def _in_corridor(x, y, c, s, hw):
    """1 if (x, y) lies in the corridor of half width hw of the heading (c, s) (|lateral| <= hw),
    0 if not, -1 if it lies within LATERAL_TOL of its edge."""
    lateral = abs(c * y - s * x)
    if abs(lateral - hw) < LATERAL_TOL:
        return -1
    return 1 if lateral <= hw else 0


PLAIN = -1  # a run's count for a point within r_close: the plain test on every heading


@_jit
def _settled_run(x, y, a, b, hw, cos_k, sin_k):
    """`_runs` for a point whose run's end a (first heading ceil(a)) or b (last floor(b)) is
    within EDGE_TOL of a grid heading: that heading is in the run if the point lies in its
    corridor. Returns (first heading mod C, count), count -2 where only numpy's arcs can tell."""
    n = cos_k.shape[0]
    tol = EDGE_TOL / (TWO_PI / n)
    lo = np.floor(a + 0.5)  # the integer nearest a
    if abs(a - lo) < tol:  # the first heading is lo if the point is in its corridor, else lo + 1
        km = _wrap_index(np.int64(lo), n)
        inside = _in_corridor(x, y, cos_k[km], sin_k[km], hw)
        if inside < 0:
            return 0, -2
        lo += 1 - inside
    else:
        lo = np.ceil(a)
    hi = np.floor(b + 0.5)
    if abs(b - hi) < tol:  # the last is hi if the point is in its corridor, else hi - 1
        km = _wrap_index(np.int64(hi), n)
        inside = _in_corridor(x, y, cos_k[km], sin_k[km], hw)
        if inside < 0:
            return 0, -2
        hi -= 1 - inside
    else:
        hi = np.floor(b)
    count = np.int64(hi - lo) + 1
    return _wrap_index(np.int64(lo), n), min(max(count, 0), n)


@_inline
def _wrap_index(k, n):
    """k mod n for k within a few turns of the grid (no integer division)."""
    while k < 0:
        k += n
    while k >= n:
        k -= n
    return k


@_inline
def _runs(pts, r, phi0, hw, r_close, r_far, cos_k, sin_k, k0, count, group, which):
    """For each point i with group[i] == which, the run of grid headings phi0 + k 2 pi / C
    (k = k0[i], k0[i] + 1, ... mod C; count[i] of them) whose corridor of half width hw it lies
    in, as `free_distance` finds it from numpy's arcs: ceil((rel - half) / step) .. floor((rel
    + half) / step), rel its bearing less phi0, half = asin(hw / r). count PLAIN within r_close,
    0 beyond r_far. Returns False where only numpy's arcs can tell (see EDGE_TOL)."""
    n = cos_k.shape[0]
    per_rad = n / TWO_PI  # grid steps per radian (rounding is within the tolerance)
    tol = EDGE_TOL * per_rad
    for i in range(pts.shape[0]):
        if group[i] != which:
            continue
        ri = r[i]
        k0[i] = 0
        if ri < r_close:
            count[i] = PLAIN
            continue
        if not ri < r_far:
            count[i] = 0
            continue
        x = pts[i, 0]
        y = pts[i, 1]
        rel = _approx_atan2(y, x) - phi0
        q = math.sqrt(ri * ri - hw * hw)  # asin(hw / r) = atan(hw / q), r > hw here
        half = _atan01(hw / q) if hw <= q else 0.5 * PI - _atan01(q / hw)
        k0[i], count[i] = _run_from_ends(x, y, (rel - half) * per_rad, (rel + half) * per_rad, hw, tol, cos_k, sin_k)
        if count[i] < 0:
            return False
    return True


@_inline
def _run_from_ends(x, y, a, b, hw, tol, cos_k, sin_k):
    """The run (first heading, count) of the grid headings from ceil(a) to floor(b) (the ends of
    the point (x, y)'s run in grid steps, `_runs`), wrapped into the grid; where an end lies
    within `tol` of a grid heading (rare), `_settled_run` decides (count < 0: only numpy's arcs
    can tell)."""
    n = cos_k.shape[0]
    lo = np.ceil(a)
    hi = np.floor(b)
    da = lo - a
    db = b - hi
    if da < tol or da > 1.0 - tol or db < tol or db > 1.0 - tol:
        return _settled_run(x, y, a, b, hw, cos_k, sin_k)
    c = np.int64(hi - lo) + 1
    return _wrap_index(np.int64(lo), n), (min(c, n) if c > 0 else np.int64(0))


@_inline
def _lower_point(free, x, y, k, c, hw, front, half_length, cos_k, sin_k):
    """Lowers `free` by the point (x, y) with the run of c headings from k (`_runs`): along -
    front on each heading of the run, or on each heading whose corridor (hw) the point is
    beside or ahead of (c == PLAIN). (min(f, d) as a select: no branch to mispredict.)"""
    if c == PLAIN:
        _plain_corridors(free, x, y, cos_k, sin_k, hw, front, half_length)
        return
    end = min(k + c, cos_k.shape[0])
    for j in range(k, end):
        d = x * cos_k[j] + y * sin_k[j] - front
        f = free[j]
        free[j] = d if d < f else f
    for j in range(k + c - end):  # the run wrapping round the grid's end
        d = x * cos_k[j] + y * sin_k[j] - front
        f = free[j]
        free[j] = d if d < f else f


@_inline
def _lower(free, pts, k0, count, group, which, hw, front, half_length, cos_k, sin_k):
    """Lowers `free` by the runs (`_runs`) of the points with group[i] == which
    (`_lower_point`); then not below 0."""
    for i in range(pts.shape[0]):
        if group[i] == which:
            _lower_point(free, pts[i, 0], pts[i, 1], k0[i], count[i], hw, front, half_length, cos_k, sin_k)
    for k in range(cos_k.shape[0]):
        if free[k] < 0.0:
            free[k] = 0.0


@_jit
def corridor_free(pts, r, phi0, hw, front, r_close, r_far, half_length, reach, cos_k, sin_k):
    """`free_distance` without numpy's arcs: the same grid, from bearings and arcs of its own
    (see EDGE_TOL). Returns the grid and whether it is numpy's (False: a point lies within
    LATERAL_TOL of a corridor's edge; the grid is then not to be used)."""
    m = pts.shape[0]
    k0 = np.empty(m, dtype=np.int64)
    count = np.empty(m, dtype=np.int64)
    group = np.zeros(m, dtype=np.int64)
    free = np.full(cos_k.shape[0], reach)
    # the runs first, then the distances: two short loops keep the processor busier than one
    if not _runs(pts, r, phi0, hw, r_close, r_far, cos_k, sin_k, k0, count, group, 0):
        return free, False
    _lower(free, pts, k0, count, group, 0, hw, front, half_length, cos_k, sin_k)
    return free, True


@_jit
def box_distance(u, w, half_length, half_width):
    """CurlnavPlanner._box_distance of one point: signed distance from the footprint."""
    du = abs(u) - half_length
    dw = abs(w) - half_width
    return math.hypot(max(du, 0.0), max(dw, 0.0)) + min(max(du, dw), 0.0)


@_jit
def corridors_free(pts, r, cos_k, sin_k, squeeze, bare, half_length, half_width, squeeze_margin, reach):
    """CurlnavPlanner._narrow_free in one call, on the default grid (phi0 = -pi; cos_k, sin_k):
    `squeeze`, `bare`: each corridor's (half width, front, r_close, r_far) as `corridor_free`
    takes them; a point within `squeeze_margin` of the footprint (`box_distance`) narrows the
    narrow corridor by the footprint only (`bare`), the others by `squeeze`. Returns (narrow,
    exact) as `corridor_free` does."""
    m = pts.shape[0]
    n = cos_k.shape[0]
    narrow = np.full(n, reach)
    k0 = np.empty(m, dtype=np.int64)
    count = np.empty(m, dtype=np.int64)
    group = np.zeros(m, dtype=np.int64)
    for i in range(m):
        group[i] = 2 if box_distance(pts[i, 0], pts[i, 1], half_length, half_width) < squeeze_margin else 1
    for g, geo in ((1, squeeze), (2, bare)):
        if not _runs(pts, r, -PI, geo[0], geo[2], geo[3], cos_k, sin_k, k0, count, group, g):
            return narrow, False
        _lower(narrow, pts, k0, count, group, g, geo[0], geo[1], half_length, cos_k, sin_k)
    return narrow, True


@_jit
def wrap(a):
    """geometry.wrap_angle of one angle as its array form computes it: a - 2 pi round(a / 2 pi)
    (half to even), then one turn more where that lands on pi or a hair beyond either end."""
    w = a - np.rint(a / TWO_PI) * TWO_PI
    if w >= PI:
        w -= TWO_PI
    if w < -PI:
        w += TWO_PI
    return w


@_jit
def open_heading(cand, free, narrow, use_narrow, ask_narrow, phi_field, last_phi, phi_goal, goal_weight,
                 rotation, soft, needs, min_lookahead, squeeze_cost):  # fmt: skip
    """CurlnavPlanner._open_heading's arithmetic: each candidate heading's cost (its offset from
    the field's heading, the rotation's bias, the pull towards the last choice, the goal's pull
    (goal_weight < 0: none) and `soft` (empty: none)), then for each need in turn the cheapest
    heading open at it in `free` or (use_narrow) at squeeze_cost more in `narrow`; else the
    freest. With ask_narrow (and not use_narrow), -1 when nothing is open at min_lookahead: the
    narrow corridor is to be looked at. Returns the candidate's index and whether it is open
    only in the narrow corridor."""
    n = cand.shape[0]
    cost = np.empty(n)
    any_open = False
    for k in range(n):
        off = wrap(cand[k] - phi_field)
        err = abs(off)
        if rotation != 0.0:
            sign = 1.0 if off > 0.0 else (-1.0 if off < 0.0 else 0.0)
            err += 0.15 if sign == rotation else 0.0
        c = err + 0.1 * abs(wrap(cand[k] - last_phi)) / PI
        if goal_weight >= 0.0:
            c = c + goal_weight * abs(wrap(cand[k] - phi_goal))
        if soft.shape[0]:
            c = c + soft[k]
        cost[k] = c
        if free[k] >= min_lookahead:
            any_open = True
    if ask_narrow and not use_narrow and not any_open:
        return -1, False
    for need in needs:
        best = np.inf
        kbest = -1
        squeezed = False
        for k in range(n):
            ok = free[k] >= need
            sq = use_narrow and not ok and narrow[k] >= need
            if ok or sq:
                c = cost[k] + squeeze_cost * (1.0 if sq else 0.0)
                if kbest < 0 or c < best:
                    best = c
                    kbest = k
                    squeezed = sq
        if kbest >= 0:
            return kbest, squeezed
    kf = np.argmax(free)
    if use_narrow:
        kn = np.argmax(narrow)
        if narrow[kn] > free[kf]:
            return kn, True
    return kf, False


@_jit
def shorter_way(grid, phi_goal, dist_goal, need, front):
    """CurlnavPlanner._shorter_way's sweep over the grid of free distances from the goal's
    bearing (grid[k]: heading phi_goal + k 2 pi / C): for the left (+) and the right side the
    first heading open at `need`, and the way robot -> edge of the group -> goal past it.
    Returns the rotation: -1 when the left way is the shorter, else +1."""
    n = grid.shape[0]
    step = TWO_PI / n
    cost = np.full(2, np.inf)
    for q in range(2):
        side = 1.0 if q == 0 else -1.0
        k = -1
        for j in range(n // 2 + 1):
            if grid[np.int64(side * j) % n] >= need:
                k = j
                break
        if k < 0:
            continue
        before = grid[np.int64(side * max(k - 1, 0)) % n]
        reach = max(before, front) + front
        ang = wrap(phi_goal + side * k * step)
        ex = reach * math.cos(ang)
        ey = reach * math.sin(ang)
        gx = dist_goal * math.cos(phi_goal) - ex
        gy = dist_goal * math.sin(phi_goal) - ey
        cost[q] = reach + math.hypot(gx, gy)
    return -1.0 if cost[0] < cost[1] else 1.0


@_inline
def _within(dx, dy, radius):
    """hypot(dx, dy) < radius, with the hypot (slow in the C library) only where the squares'
    sum (within a few units in the last place of it) cannot tell."""
    q = dx * dx + dy * dy
    r2 = radius * radius
    if q < r2 * (1.0 - 1e-12):
        return True
    if q > r2 * (1.0 + 1e-12):
        return False
    return math.hypot(dx, dy) < radius


@_jit
def dense_field(hard, soft, pose, velocity, goal, rotation, half_w, t0, h0, s0, sigma2):
    """CurlnavPlanner._dense_field in one call: the field G = T + H + S at the robot (pose: x, y,
    heading) for the hard and the soft hits ((N, 2), (M, 2); weights h0 and s0), with each hit's
    D factor `rotation` ahead of the motion (the velocity, or the heading below 1 mm/s), the
    opposite beyond `half_w` on the far side of the motion's line, 0 behind. T is
    t0 (goal - r_0) / |goal - r_0| (zero on the goal); each kind adds
    sum k D_i (y_i - y0, -(x_i - x0)) exp(-r_i^2 / sigma^2) over its hits with r_i^2 < 36 sigma^2
    (beyond, a hit's share is below 1e-15 of its distance: lost in rounding) and D_i != 0,
    summed in hit order with the C library's exp. Returns (field (2,), D of the hard hits, D of
    the soft). (It replaces the per-kind kernel, the conversions and the sum of T and the two
    kinds' sums in Python: the same arithmetic in the same order.)"""
    if hard.shape[1] != 2 or soft.shape[1] != 2:
        raise ValueError("dense_field: the hits must have shape (N, 2)")
    if pose.shape[0] < 3 or velocity.shape[0] < 2 or goal.shape[0] < 2:
        raise ValueError("dense_field: pose (x, y, heading), velocity and goal (x, y) too short")
    x0 = pose[0]
    y0 = pose[1]
    heading = pose[2]
    mx = velocity[0]
    my = velocity[1]
    if math.hypot(mx, my) < 1e-3:
        mx = math.cos(heading)
        my = math.sin(heading)
    m_norm = math.hypot(mx, my)
    gx = goal[0] - x0
    gy = goal[1] - y0
    norm = math.hypot(gx, gy)
    field = np.zeros(2)
    if norm > 0:
        field[0] = t0 * gx / norm
        field[1] = t0 * gy / norm
    neg_inv_sigma2 = -1.0 / sigma2
    cutoff = 36.0 * sigma2
    n = hard.shape[0]
    d = np.empty(n + soft.shape[0])
    for kind in range(2):
        pts, k, first = (hard, h0, 0) if kind == 0 else (soft, s0, n)
        if pts.shape[0] == 0:
            continue
        sx = 0.0
        sy = 0.0
        for i in range(pts.shape[0]):
            rx = pts[i, 0] - x0
            ry = pts[i, 1] - y0
            ahead = 1.0 if rx * mx + ry * my > 0.0 else 0.0
            lateral = (mx * ry - my * rx) / m_norm
            di = (-rotation if rotation * lateral < -half_w else rotation) * ahead
            d[first + i] = di
            r2 = rx * rx + ry * ry
            if r2 < cutoff and di != 0.0:  # (a hit behind adds nothing)
                w = k * di * math.exp(r2 * neg_inv_sigma2)
                sx += w * ry
                sy += w * rx
        field[0] += sx
        field[1] += -sy
    return field, d[:n], d[n:]


# The kernels handed an observation's arrays as they come: compiled (by warm_up) for the types
# the planner passes and locked to them, so that a call with others raises TypeError at once
# instead of compiling in a control cycle (the caller then converts its inputs).
_LOCKED: tuple = (dense_field,)


@_jit
def rollout(v, omega, v_now, tau, ts, lag):
    """The roll-out of one command (v, omega): the poses (x, y, heading; robot frame) at the
    moments `ts`, the speed going from `v_now` to v with time constant `tau` (`lag` =
    1 - exp(-ts / tau)), along the chord of the arc (the robot has turned th, the chord
    points at th / 2)."""
    t = ts.shape[0]
    px = np.empty(t)
    py = np.empty(t)
    th = np.empty(t)
    for j in range(t):
        dist = v * ts[j] + (v_now - v) * tau * lag[j]
        a = omega * ts[j]
        px[j] = dist * math.cos(a / 2)
        py[j] = dist * math.sin(a / 2)
        th[j] = a
    return px, py, th


@_jit
def side_clearance(pts, r, bound, half_length, half_width):
    """CurlnavPlanner._speed's clearance: the least distance from the footprint (half sides
    half_length, half_width) to a point of `pts` with range `r` below `bound`; inf if none."""
    best = np.inf
    for i in range(pts.shape[0]):
        if not r[i] < bound:
            continue
        du = abs(pts[i, 0]) - half_length
        if du < 0.0:
            du = 0.0
        dv = abs(pts[i, 1]) - half_width
        if dv < 0.0:
            dv = 0.0
        g = math.hypot(du, dv)
        if g < best:
            best = g
    return best


@_jit
def _mod_two_pi(v):
    """v % TWO_PI (Python's: fmod, then + TWO_PI below 0), without the fmod's cost where
    |v| < TWO_PI: there fmod(v, TWO_PI) is v itself. (At v = -0.0 it gives -0.0 for +0.0;
    the callers round it to a beam's index, the same.)"""
    if 0.0 <= v < TWO_PI:
        return v
    if -TWO_PI < v < 0.0:
        return v + TWO_PI
    return v % TWO_PI


# The mover tracker keeps its scans in a ring of arrays (views into its state, `tracker_views`;
# row `slot` for one scan): `beams` (R, 4, W) the scan's ranges with no return as +inf, padded
# MAX_SIDE either side with -inf (FAR), its beams' starts padded with the end ones (POX, POY)
# and their world directions (PHI, the first n); `meta` (R, 6) float and `imeta` (R, 3) int
# its numbers; `cells` (R, H) the sorted keys of the cells its hits are in (made from them,
# kept by MoverTracker, when a later cycle first needs them: `near_movers`); the ring's next
# slot and how many scans are kept (at most R - 1: the slot written next is never one looked
# through) are the state's I_HEAD_SLOT and I_COUNT.
FAR, POX, POY, PHI = 0, 1, 2, 3  # rows of beams[slot]
SLOT_T, SLOT_X, SLOT_Y, SLOT_TH, SLOT_A0, SLOT_RES = 0, 1, 2, 3, 4, 5  # columns of meta
SLOT_N, SLOT_PER_BEAM, SLOT_CELLS = 0, 1, 2  # columns of imeta (cells: -1 not made yet)
ATAN_TOL = 2e-5  # rad: more than _quick_atan2's error (1.2e-5) and the rounding after it


@_jit
def _beam_towards(bearing, phi, res):
    """The index of the beam of world directions `phi` (increasing) pointing nearest
    `bearing`; len(phi) for a bearing outside the scan by more than half a beam (numpy's
    form: b = phi[0] + (bearing - phi[0] + res / 2) % 2 pi - res / 2, np.searchsorted, the
    nearer neighbour)."""
    n = phi.shape[0]
    b = phi[0] + _mod_two_pi(bearing - phi[0] + 0.5 * res) - 0.5 * res
    j = np.searchsorted(phi, b)
    if j < 1:
        j = 1
    if j > n - 1:
        j = n - 1
    if (b - phi[j - 1]) < (phi[j] - b):
        j -= 1
    if b > phi[n - 1] + 0.5 * res:
        j = n
    return j


@_jit
def _hit_free(hx, hy, n, x, y, th, a0, res, far, per_beam, phi, pox, poy, free_margin, range_max):
    """MoverTracker._on_free_space for one hit against a kept scan of n beams from (x, y, th)
    (its first angle a0 and step res, its padded ranges `far`; with a pose per beam its
    directions `phi` and padded starts (pox, poy)): was the hit's place seen free, every beam
    passing within `free_margin` of it, sideways, returning from beyond it? The beam towards
    it: the one along its bearing from the scan's start (math.atan2: np.arctan2(dy, dx) up to
    the last bit), with a pose per beam found from the middle beam's start first, then from
    the start of the beam found. Out of the LIDAR's reach, nothing was seen (False); then the
    beams either side within free_margin of the point (at least one, at most MAX_SIDE;
    outside the scan: -inf, not free), each one's distance to the point from its own start."""
    bearing = math.atan2(hy - y, hx - x)
    if per_beam:
        j = min(max(_beam_towards(bearing, phi, res), 0), n - 1)
        bearing = math.atan2(hy - poy[j + MAX_SIDE], hx - pox[j + MAX_SIDE])
        idx = _beam_towards(bearing, phi, res)
        j = min(max(idx, 0), n - 1)
        dx = hx - pox[j + MAX_SIDE]
        dy = hy - poy[j + MAX_SIDE]
    else:
        idx = np.int64(np.rint(_mod_two_pi(bearing - th - a0) / res))
        dx = hx - x
        dy = hy - y
    r = math.sqrt(dx * dx + dy * dy)
    if not (idx >= 0 and idx < n and r + free_margin < range_max):
        return False
    if not far[idx + MAX_SIDE] > r + free_margin:
        return False
    if not per_beam:
        return _beside_free(far, idx, r, free_margin, res)
    side = _side_beams(r, free_margin, res)
    for o in range(-MAX_SIDE, MAX_SIDE + 1):
        if abs(o) > side:
            continue
        jj = idx + o + MAX_SIDE
        if not far[jj] > math.hypot(hx - pox[jj], hy - poy[jj]) + free_margin:
            return False
    return True


@_inline
def _side_beams(r, free_margin, res):
    """How many beams either side of the one towards a point r away pass within free_margin
    of it: ceil(atan2(free_margin, r) / res), at least 1, at most MAX_SIDE (a float). From
    `_quick_atan2` where its error (under ATAN_TOL) cannot change the ceiling (the same
    number), else from math.atan2."""
    q = _quick_atan2(free_margin, r)
    side = np.ceil((q - ATAN_TOL) / res)
    if side != np.ceil((q + ATAN_TOL) / res):
        side = np.ceil(math.atan2(free_margin, r) / res)
    return min(max(side, 1.0), float(MAX_SIDE))


@_inline
def _may_be_free(far, idx, n, reach, range_max):
    """Whether `_hit_free` may find a point `reach` - free_margin away along beam idx (of a
    scan of n) free: inside the scan and the LIDAR's reach, that beam and the next one either
    side (it looks at one or more each side) returning from beyond `reach`."""
    return (
        idx < n
        and reach < range_max
        and far[idx + MAX_SIDE] > reach
        and far[idx + MAX_SIDE - 1] > reach
        and far[idx + MAX_SIDE + 1] > reach
    )


@_inline
def _beside_free(far, idx, r, free_margin, res):
    """_hit_free's last test with one pose for the scan: every beam either side of beam idx
    within free_margin of the point r away (`_side_beams`) returned from beyond r +
    free_margin (`far` padded: outside the scan -inf, not free)."""
    side = _side_beams(r, free_margin, res)
    reach = r + free_margin
    for o in range(-MAX_SIDE, MAX_SIDE + 1):
        if abs(o) > side:
            continue
        if not far[idx + o + MAX_SIDE] > reach:
            return False
    return True


@_inline
def _quick_atan2(y, x):
    """atan2(y, x) within 1.2e-5 rad: _approx_atan2's polynomial (A&S 4.4.49), inlined and
    without branches so that a loop of it is vectorised."""
    ax = abs(x)
    ay = abs(y)
    big = max(ax, ay)
    z = min(ax, ay) / big if big > 0.0 else 0.0
    z2 = z * z
    a = z * (0.9998660 + z2 * (-0.3302995 + z2 * (0.1801410 + z2 * (-0.0851330 + z2 * 0.0208351))))
    a = 0.5 * PI - a if ay > ax else a
    a = PI - a if x < 0.0 else a
    return -a if y < 0.0 else a


@_jit
def free_in_scan(hits, slot, beams, meta, imeta, free_margin, range_max, out):
    """MoverTracker._on_free_space: `_hit_free` for each hit against the kept scan in `slot`,
    into the bool array `out` (>= len(hits)); returns whether any is free.

    With one pose for the scan, most hits of a fixed world are settled by the beam towards
    them stopping at or before them. That beam is found first, for all hits in one vectorised
    loop, from a bearing within ATAN_TOL of atan2's (`_quick_atan2`); where that cannot round
    to another beam (nor wrap round), such a hit is settled without atan2, with the same
    distance as `_hit_free`'s: not free when that beam stops at or before it, or the next one
    either side does (`_may_be_free`), else by the beams either side (`_beside_free`). Where
    it may round to either of two beams, the hit is not free when neither may find it so;
    the others go through `_hit_free`. (A beam next to the right one would give the same
    answer, as `_hit_free` looks at the beams either side too: the margin keeps the quick look
    to what is certain all the same.) `out` may be bool or int64."""
    nh = hits.shape[0]
    n = imeta[slot, SLOT_N]
    x, y, th = meta[slot, SLOT_X], meta[slot, SLOT_Y], meta[slot, SLOT_TH]
    a0, res = meta[slot, SLOT_A0], meta[slot, SLOT_RES]
    per_beam = imeta[slot, SLOT_PER_BEAM] != 0
    far, pox, poy, phi = beams[slot, FAR], beams[slot, POX], beams[slot, POY], beams[slot, PHI, :n]
    work = np.empty((4, nh))
    dx, dy, v, r = work[0], work[1], work[2], work[3]
    sure = ATAN_TOL / res
    per_res = 1.0 / res
    if not per_beam:
        for i in range(nh):
            dx[i] = hits[i, 0] - x
            dy[i] = hits[i, 1] - y
        for i in range(nh):  # the beam's position along the scan, r the hit's distance
            a = _quick_atan2(dy[i], dx[i]) - th - a0
            v[i] = (a - TWO_PI * np.floor(a * (1.0 / TWO_PI))) * per_res
            r[i] = math.sqrt(dx[i] * dx[i] + dy[i] * dy[i])
    turn = TWO_PI * per_res  # beams in a full turn
    some = False
    for i in range(nh):
        if not per_beam and sure < v[i] < turn - sure:  # (not where the bearing may wrap round)
            k = np.rint(v[i])
            reach = r[i] + free_margin
            if abs(v[i] - k) < 0.5 - sure:  # the beam: k
                idx = np.int64(k)
                if not _may_be_free(far, idx, n, reach, range_max):
                    out[i] = False
                    continue
                free = _beside_free(far, idx, r[i], free_margin, res)
                out[i] = free
                some = some or free
                continue
            # within `sure` of the middle between two beams: the beam is one of them, and
            # where neither may find it free, it is not
            idx = np.int64(np.floor(v[i]))
            if not (_may_be_free(far, idx, n, reach, range_max) or _may_be_free(far, idx + 1, n, reach, range_max)):
                out[i] = False
                continue
        free = _hit_free(
            hits[i, 0], hits[i, 1], n, x, y, th, a0, res, far, per_beam, phi, pox, poy, free_margin, range_max
        )
        out[i] = free
        some = some or free
    return some


@_jit
def _keep_scan(slot, t, x, y, th, poses, angles, ranges, beams, meta, imeta):
    """Writes a scan into the ring's `slot` (what tracking's _Scan made of it): its ranges
    with no return (NaN, inf) as +inf, padded MAX_SIDE either side with -inf; with one pose
    per beam ((S, 3), else any other number of rows and the one pose x, y, th) each beam's
    world direction (the headings unwrapped round the middle beam's, plus its angle) and
    start, padded with the end ones. Beams whose directions do not increase along the sweep (poses turning faster than
    the mirror: an estimate that jumped mid-sweep) are not in order: the scan then counts as
    taken from its middle beam's pose. The first angle and the step; its cells not made."""
    n = ranges.shape[0]
    far = beams[slot, FAR]
    for i in range(MAX_SIDE):
        far[i] = -np.inf
        far[n + MAX_SIDE + i] = -np.inf
    for i in range(n):
        v = ranges[i]
        far[MAX_SIDE + i] = v if math.isfinite(v) else np.inf
    per_beam = poses.shape[0] == n
    if per_beam:
        phi = beams[slot, PHI]
        mid = poses[n // 2, 2]
        for i in range(n):
            phi[i] = (poses[i, 2] - mid + PI) % TWO_PI + (mid - PI) + angles[i]
            if i and not phi[i] > phi[i - 1]:
                per_beam = False
        x, y, th = poses[n // 2, 0], poses[n // 2, 1], mid
    if per_beam:
        pox = beams[slot, POX]
        poy = beams[slot, POY]
        for i in range(MAX_SIDE):
            pox[i], poy[i] = poses[0, 0], poses[0, 1]
            pox[n + MAX_SIDE + i], poy[n + MAX_SIDE + i] = poses[n - 1, 0], poses[n - 1, 1]
        for i in range(n):
            pox[MAX_SIDE + i], poy[MAX_SIDE + i] = poses[i, 0], poses[i, 1]
    meta[slot, SLOT_T] = t
    meta[slot, SLOT_X] = x
    meta[slot, SLOT_Y] = y
    meta[slot, SLOT_TH] = th
    meta[slot, SLOT_A0] = angles[0]
    meta[slot, SLOT_RES] = (angles[n - 1] - angles[0]) / (n - 1)
    imeta[slot, SLOT_N] = n
    imeta[slot, SLOT_PER_BEAM] = 1 if per_beam else 0
    imeta[slot, SLOT_CELLS] = -1


@_jit
def _cell_keys(hits, cell, out):
    """The sorted distinct keys ix * 1_000_003 + iy of the `cell`-sized cells the hits are in
    (np.unique of floor(hits / cell) as int64), into `out`; returns how many."""
    n = hits.shape[0]
    for i in range(n):
        out[i] = np.int64(np.floor(hits[i, 0] / cell)) * 1_000_003 + np.int64(np.floor(hits[i, 1] / cell))
    out[:n].sort()
    m = 0
    for i in range(n):
        if i == 0 or out[i] != out[m - 1]:
            out[m] = out[i]
            m += 1
    return m


# The tracker's whole state is two flat arrays (MoverTracker makes them and grows them with
# the scans, `_room`), so that a cycle's kernel call takes few arguments (each one costs its
# unboxing, several microseconds for twenty-odd). Laid out as `tracker_views` reads them:
# `fstate` (float64) its settings and numbers (the F_ indices), then `meta`, `beams`,
# `cand_centre` and `centres` (last cycle's mover centres, the first I_CENTRES rows);
# `istate` (int64) its numbers (the I_ indices: the ring's next slot and count first, `ring`),
# then `imeta`, `cells`, `cand` and `on_free` (each hit on free space, 0 or 1).
F_LOOKBACK, F_MIN_LOOKBACK, F_FREE_MARGIN, F_NEAR_OLD, F_GAP, F_MAX_SIZE = 0, 1, 2, 3, 4, 5  # the settings
F_RANGE_MAX, F_PREV_T, F_DT = 6, 7, 8  # the last scan's reach, the last cycle's time, the time since the one before
F_HEAD = 9
I_HEAD_SLOT, I_COUNT, I_SLOTS, I_WIDTH, I_ROOM, I_HAS_T, I_CENTRES = 0, 1, 2, 3, 4, 5, 6
I_HEAD = 7  # the ring's next slot and count, its slots R, the beams' rows W and hits' room H,
# whether F_PREV_T is set, how many centres
STILL, NEED_CELLS, NO_ROOM, BAD_POSES = -1, -2, -3, -4  # track_scan's answers other than a count


def tracker_views(fstate: np.ndarray, istate: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays of the tracker's state (views into it): meta (R, 6), beams (R, 4, W),
    cand_centre (H, 2), centres (H, 2), imeta (R, 3), cells (R, H), cand (H, 5) and
    on_free (H,). (Plain slicing: MoverTracker's views, and compiled, `_tracker_views`, the
    kernels'.)"""
    r, w, h = istate[I_SLOTS], istate[I_WIDTH], istate[I_ROOM]
    o = F_HEAD
    meta = fstate[o : o + 6 * r].reshape((r, 6))
    o += 6 * r
    beams = fstate[o : o + 4 * w * r].reshape((r, 4, w))
    o += 4 * w * r
    cand_centre = fstate[o : o + 2 * h].reshape((h, 2))
    o += 2 * h
    centres = fstate[o : o + 2 * h].reshape((h, 2))
    o = I_HEAD
    imeta = istate[o : o + 3 * r].reshape((r, 3))
    o += 3 * r
    cells = istate[o : o + h * r].reshape((r, h))
    o += h * r
    cand = istate[o : o + 5 * h].reshape((h, 5))
    o += 5 * h
    on_free = istate[o : o + h]
    return meta, beams, cand_centre, centres, imeta, cells, cand, on_free


_tracker_views = _inline(tracker_views)


def tracker_state(slots: int, width: int, room: int, settings) -> tuple[np.ndarray, np.ndarray]:
    """A new tracker state (fstate, istate) of R slots, W = beams + 2 MAX_SIDE per beams' row
    and room for H hits: `settings` (lookback, min_lookback, free_margin, near_old, gap,
    max_size) in it, no scan kept, no time, no centres, no reach (+inf); the rest not
    written (a slot's rows are written when a scan is kept in it)."""
    fstate = np.empty(F_HEAD + slots * (6 + 4 * width) + 4 * room)
    istate = np.empty(I_HEAD + slots * (3 + room) + 6 * room, dtype=np.int64)
    fstate[:F_HEAD] = 0.0
    istate[:I_HEAD] = 0
    fstate[F_LOOKBACK : F_MAX_SIZE + 1] = settings
    fstate[F_RANGE_MAX] = np.inf
    istate[I_SLOTS], istate[I_WIDTH], istate[I_ROOM] = slots, width, room
    return fstate, istate


@_inline
def _segments_end(hits, fstate, istate, m):
    """track_scan's and near_movers' end: the segments that may be movers (`mover_segments`
    with last cycle's m mover centres), or none without looking when no hit is on free space
    and there are no centres (no segment then has the 2 hits on free space it needs);
    STILL (the centres forgotten) when there are none and no centres."""
    _, _, cand_centre, centres, _, _, cand, on_free = _tracker_views(fstate, istate)
    nh = hits.shape[0]
    nc = 0
    some = m > 0
    for i in range(nh):
        if on_free[i]:
            some = True
            break
    if some:
        gate = 0.4 + 2.5 * fstate[F_DT]  # how far a mover's centre may go between two cycles, m
        nc = mover_segments(
            hits, on_free, fstate[F_GAP], fstate[F_MAX_SIZE], centres[:m], gate, cand, cand_centre
        )  # fmt: skip
    if nc == 0 and m == 0:
        istate[I_CENTRES] = 0
        return STILL
    return nc


@_jit
def track_scan(t, pose, ox, oy, angles, ranges, hits, range_max, fstate, istate):
    """MoverTracker.update's work on a new scan, in one call. `pose`: where the beams start,
    (3,) the robot's pose with the LIDAR at (ox, oy) on it (Observation.sensor_pose's
    arithmetic), or (S, 3) the LIDAR's pose at each beam's moment. The older scan it is
    compared with: the newest kept one taken at or before t - lookback, else, once the first
    kept one is `min_lookback` old, that one. The new scan (two beams or more) kept in the
    next slot (`_keep_scan`; the oldest of R - 1 dropped). Then, against the older scan: which
    hits are on free space (`free_in_scan`, into `on_free`), less those near a hit of that
    scan (`clear_near`, with its cells), and the segments that may be movers (`_segments_end`).
    Returns the older scan's slot (-1: none), the new one's (-1: no scan) and how many
    candidates it wrote, or: STILL, nothing moves (no older scan, or no candidate and no
    mover last cycle); NEED_CELLS, a hit is on free space and the older scan's cells are not
    made yet (`near_movers` then goes on with its hits); NO_ROOM, the state is too small for
    this scan (nothing done); BAD_POSES, not one pose per beam (nothing done)."""
    n = angles.shape[0]
    if pose.ndim == 2:
        if n >= 2 and (pose.shape[0] != n or pose.shape[1] != 3):
            return -1, -1, BAD_POSES
        poses = pose
        x = y = th = 0.0  # with a pose per beam: the middle one's (_keep_scan)
    else:
        if pose.shape[0] != 3:
            return -1, -1, BAD_POSES
        poses = pose.reshape((1, 3))  # (a view: not one per beam, as a scan kept has two or more)
        x, y, th = pose[0], pose[1], pose[2]
        if not (ox == 0.0 and oy == 0.0):
            c, s = math.cos(th), math.sin(th)
            x, y = x + c * ox - s * oy, y + s * ox + c * oy
    if (n >= 2 and n + 2 * MAX_SIDE > istate[I_WIDTH]) or hits.shape[0] > istate[I_ROOM]:
        return -1, -1, NO_ROOM
    meta, beams, _, _, imeta, cells, _, on_free = _tracker_views(fstate, istate)
    dt = t - fstate[F_PREV_T] if istate[I_HAS_T] else 0.0
    fstate[F_PREV_T], fstate[F_DT], istate[I_HAS_T] = t, dt, 1
    fstate[F_RANGE_MAX] = range_max
    m = istate[I_CENTRES] if dt > 0 else 0
    slots = meta.shape[0]
    head, count = istate[I_HEAD_SLOT], istate[I_COUNT]
    old = -1
    when = (t - fstate[F_LOOKBACK]) + 1e-9
    for k in range(count):
        s = (head - 1 - k) % slots
        if meta[s, SLOT_T] <= when:
            old = s
            break
    first = (head - count) % slots
    if old < 0 and count and meta[first, SLOT_T] <= (t - fstate[F_MIN_LOOKBACK]) + 1e-9:
        old = first
    now = -1
    if n >= 2:
        now = head
        _keep_scan(now, t, x, y, th, poses, angles, ranges, beams, meta, imeta)
        istate[I_HEAD_SLOT] = (head + 1) % slots
        istate[I_COUNT] = min(count + 1, slots - 1)
    if old < 0:
        istate[I_CENTRES] = 0
        return old, now, STILL
    if not free_in_scan(hits, old, beams, meta, imeta, fstate[F_FREE_MARGIN], range_max, on_free):
        if m == 0:  # no hit on free space and no centres: no segment may be a mover
            istate[I_CENTRES] = 0
            return old, now, STILL
    else:  # few (none in a fixed world): the near test only when there are some
        mc = imeta[old, SLOT_CELLS]
        if mc < 0:
            return old, now, NEED_CELLS
        clear_near(hits, on_free, cells[old, :mc], fstate[F_NEAR_OLD])
    return old, now, _segments_end(hits, fstate, istate, m)


@_jit
def near_movers(hits, old, old_hits, fstate, istate):
    """track_scan's end where the older scan's cells were not made yet: made from its hits
    `old_hits` (`_cell_keys`, kept in its row of `cells`), then the near test and the
    segments; returns how many candidates it wrote, or STILL."""
    _, _, _, _, imeta, cells, _, on_free = _tracker_views(fstate, istate)
    near_old = fstate[F_NEAR_OLD]
    mc = _cell_keys(old_hits, near_old, cells[old])
    imeta[old, SLOT_CELLS] = mc
    clear_near(hits, on_free, cells[old, :mc], near_old)
    return _segments_end(hits, fstate, istate, istate[I_CENTRES] if fstate[F_DT] > 0 else 0)


_LOCKED += (track_scan,)  # handed an observation's arrays as they come, too


@_jit
def pairwise_sum(a):
    """numpy's summation of a float64 run (its pairwise_sum, block 128, 8 accumulators): the
    same bits as np.add.reduce on a strided run."""
    n = a.shape[0]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
        r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
        i = 8
        while i < n - (n % 8):
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return pairwise_sum(a[:n2]) + pairwise_sum(a[n2:])


@_jit
def _run_sum(a):
    """pairwise_sum, with the short runs (under 8: a plain sum from -0.0) summed here."""
    n = a.shape[0]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    return pairwise_sum(a)


@_jit
def clear_near(hits, on_free, cells, cell):
    """MoverTracker.update's near test, in place: a hit marked `on_free` is unmarked when one of
    the 9 cells round its own (floor(hit / cell)) is among the old scan's sorted `cells`
    (np.searchsorted, clipped, then equality: MoverTracker._near)."""
    m = cells.shape[0]
    if m == 0:
        return
    for i in range(hits.shape[0]):
        if not on_free[i]:
            continue
        ix = np.int64(np.floor(hits[i, 0] / cell))
        iy = np.int64(np.floor(hits[i, 1] / cell))
        for q in range(9):
            key = ix * 1_000_003 + iy + ((q // 3 - 1) * 1_000_003 + (q % 3 - 1))
            at = np.searchsorted(cells, key)
            if at > m - 1:
                at = m - 1
            if cells[at] == key:
                on_free[i] = False
                break


@_jit
def mover_segments(hits, on_free, gap, max_size, old_centres, gate, cand, cand_centre):
    """MoverTracker.update's segments along the scan (runs of consecutive hits closer than
    `gap`) that may be movers: short enough (the diagonal of the bounding box)
    <= max_size, with 2 or more hits on free space or near one of last cycle's mover
    centres `old_centres` (nearer than `gate`; the nearest by np.hypot of the differences, the
    first of equal ones as np.argmin; none without old centres). A segment's size and centre
    are only worked out when they are needed (there are old centres, or it has 2 hits on free
    space; its centre: or it is a candidate). Writes, for
    the candidates in order, (a, b, hits on free space, near, nearest) into the rows of `cand`
    (int64, (>= len(hits), 5)), with a:b the segment's hits, and their centres into
    `cand_centre`; returns how many there are."""
    n = hits.shape[0]
    m = old_centres.shape[0]
    apart = np.empty(n, dtype=np.bool_)  # hit i further than `gap` from hit i - 1: a vectorised loop
    for i in range(1, n):
        dx = hits[i, 0] - hits[i - 1, 0]
        dy = hits[i, 1] - hits[i - 1, 1]
        apart[i] = math.sqrt(dx * dx + dy * dy) > gap
    nc = 0
    a = 0
    while a < n:
        b = a + 1
        nf = 1 if on_free[a] else 0
        while b < n and not apart[b]:
            if on_free[b]:
                nf += 1
            b += 1
        if not m and nf < 2:  # no old centres: only a segment with 2 hits on free space may be one
            a = b
            continue
        lo_x = hi_x = hits[a, 0]
        lo_y = hi_y = hits[a, 1]
        for i in range(a + 1, b):
            hx, hy = hits[i, 0], hits[i, 1]
            lo_x = min(lo_x, hx)
            hi_x = max(hi_x, hx)
            lo_y = min(lo_y, hy)
            hi_y = max(hi_y, hy)
        small = math.hypot(hi_x - lo_x, hi_y - lo_y) <= max_size
        if m or (small and nf >= 2):
            # np.add.reduceat's sum: the first, plus the pairwise sum of the rest
            cx = (hits[a, 0] + _run_sum(hits[a + 1 : b, 0])) / (b - a)
            cy = (hits[a, 1] + _run_sum(hits[a + 1 : b, 1])) / (b - a)
            near = False
            bj = 0
            if m:
                best = math.hypot(cx - old_centres[0, 0], cy - old_centres[0, 1])
                if not math.isnan(best):
                    for j in range(1, m):
                        g = math.hypot(cx - old_centres[j, 0], cy - old_centres[j, 1])
                        if g < best or math.isnan(g):
                            best = g
                            bj = j
                            if math.isnan(g):
                                break
                near = best < gate
            if small and (nf >= 2 or near):
                cand[nc, 0] = a
                cand[nc, 1] = b
                cand[nc, 2] = nf
                cand[nc, 3] = 1 if near else 0
                cand[nc, 4] = bj
                cand_centre[nc, 0] = cx
                cand_centre[nc, 1] = cy
                nc += 1
        a = b
    return nc


@_jit
def moved_on(segs, lo, hi, vel, dt):
    """Coasting movers' hits moved on by dt: rows lo[q]:hi[q] of `segs` plus dt * vel[q] (the
    product first, as pseg + dt * pv)."""
    out = np.empty_like(segs)
    for q in range(lo.shape[0]):
        mx = dt * vel[q, 0]
        my = dt * vel[q, 1]
        for i in range(lo[q], hi[q]):
            out[i, 0] = segs[i, 0] + mx
            out[i, 1] = segs[i, 1] + my
    return out


@_jit
def any_in(flags, lo, hi):
    """For each run lo[q]:hi[q], whether a flag in it is set (np.any of each slice)."""
    out = np.zeros(lo.shape[0], dtype=np.bool_)
    for q in range(lo.shape[0]):
        for i in range(lo[q], hi[q]):
            if flags[i]:
                out[q] = True
                break
    return out


@_inline
def _predict(predicted, p, pts, lo, hi, vx, vy, taus):
    """Writes the points pts[lo:hi] moved on at (vx, vy) to each moment of `taus` (moment by
    moment) into the rows of `predicted` from `p` on; returns the next free row."""
    for k in range(taus.shape[0]):
        dx = taus[k] * vx
        dy = taus[k] * vy
        for i in range(lo, hi):
            predicted[p, 0] = pts[i, 0] + dx
            predicted[p, 1] = pts[i, 1] + dy
            p += 1
    return p


@_jit
def tracked_arrays(hits, lo, hi, vel, fast, coasted, c_lo, c_hi, c_vel, taus):
    """MoverTracker.update's output arrays: the movers are the runs lo[q]:hi[q] of `hits` (in
    order, apart), at velocity vel[q], `fast` ones (min_speed or more) predicted and given
    their velocity per hit (0 otherwise); the coasted ones the runs c_lo[q]:c_hi[q] of
    `coasted` at c_vel[q]. Returns hits[~moving], hits[moving], the per-hit velocities, the
    predictions (each predicted run's hits plus tau * v for each tau, tau by tau: the fast
    movers in order, then the coasted ones) and the coasted hits' velocities."""
    n = hits.shape[0]
    nm = 0
    for q in range(lo.shape[0]):
        nm += hi[q] - lo[q]
    np_ = 0
    for q in range(lo.shape[0]):
        if fast[q]:
            np_ += hi[q] - lo[q]
    nc = 0
    for q in range(c_lo.shape[0]):
        nc += c_hi[q] - c_lo[q]
    nt = taus.shape[0]
    fixed = np.empty((n - nm, 2))
    moving = np.empty((nm, 2))
    moving_v = np.zeros((nm, 2))
    predicted = np.empty((nt * (np_ + nc), 2))
    coasted_v = np.empty((nc, 2))
    f = 0
    mv = 0
    p = 0
    prev_end = 0
    for q in range(lo.shape[0]):
        for i in range(prev_end, lo[q]):
            fixed[f, 0], fixed[f, 1] = hits[i, 0], hits[i, 1]
            f += 1
        for i in range(lo[q], hi[q]):
            moving[mv, 0], moving[mv, 1] = hits[i, 0], hits[i, 1]
            if fast[q]:
                moving_v[mv, 0], moving_v[mv, 1] = vel[q, 0], vel[q, 1]
            mv += 1
        if fast[q]:
            p = _predict(predicted, p, hits, lo[q], hi[q], vel[q, 0], vel[q, 1], taus)
        prev_end = hi[q]
    for i in range(prev_end, n):
        fixed[f, 0], fixed[f, 1] = hits[i, 0], hits[i, 1]
        f += 1
    for q in range(c_lo.shape[0]):
        for i in range(c_lo[q], c_hi[q]):
            coasted_v[i, 0], coasted_v[i, 1] = c_vel[q, 0], c_vel[q, 1]
        p = _predict(predicted, p, coasted, c_lo[q], c_hi[q], c_vel[q, 0], c_vel[q, 1], taus)
    return fixed, moving, moving_v, predicted, coasted_v


@_jit
def around_robot(moving, coasted, pred, x, y, c, s, lim_u, lim_w):
    """tracking.around_robot: `moving`, `coasted`, then the predictions whose offset from
    (x, y), turned into the robot's frame (u = c dx + s dy, w = -s dx + c dy), is beyond
    lim_u along or lim_w across, stacked."""
    nm = moving.shape[0]
    nc = coasted.shape[0]
    keep = np.zeros(pred.shape[0], dtype=np.bool_)
    nk = 0
    for i in range(pred.shape[0]):
        dx = pred[i, 0] - x
        dy = pred[i, 1] - y
        u = c * dx + s * dy
        w = -s * dx + c * dy
        if abs(u) > lim_u or abs(w) > lim_w:
            keep[i] = True
            nk += 1
    out = np.empty((nm + nc + nk, 2))
    for i in range(nm):
        out[i, 0], out[i, 1] = moving[i, 0], moving[i, 1]
    for i in range(nc):
        out[nm + i, 0], out[nm + i, 1] = coasted[i, 0], coasted[i, 1]
    q = nm + nc
    for i in range(pred.shape[0]):
        if keep[i]:
            out[q, 0], out[q, 1] = pred[i, 0], pred[i, 1]
            q += 1
    return out


@_jit
def shift_points(p, ox, oy, tx, ty, c, s, move):
    """Shift.points (`move`: (c (x - ox) - s (y - oy) + tx, s (x - ox) + c (y - oy) + ty)) or
    Shift.vectors (not `move`: (c x - s y, s x + c y)) of (N, 2) rows."""
    out = np.empty_like(p)
    for i in range(p.shape[0]):
        if move:
            dx = p[i, 0] - ox
            dy = p[i, 1] - oy
            out[i, 0] = (c * dx - s * dy) + tx
            out[i, 1] = (s * dx + c * dy) + ty
        else:
            out[i, 0] = c * p[i, 0] - s * p[i, 1]
            out[i, 1] = s * p[i, 0] + c * p[i, 1]
    return out


@_jit
def shift_tracked(fixed, moving, predicted, coasted, velocities, moving_v, coasted_v, ox, oy, tx, ty, c, s):
    """Tracked.shifted: the four point arrays moved (`shift_points`), the three velocity arrays
    turned, in one call."""
    return (
        shift_points(fixed, ox, oy, tx, ty, c, s, True),
        shift_points(moving, ox, oy, tx, ty, c, s, True),
        shift_points(predicted, ox, oy, tx, ty, c, s, True),
        shift_points(coasted, ox, oy, tx, ty, c, s, True),
        shift_points(velocities, ox, oy, tx, ty, c, s, False),
        shift_points(moving_v, ox, oy, tx, ty, c, s, False),
        shift_points(coasted_v, ox, oy, tx, ty, c, s, False),
    )


@_jit
def window_points(pts, scale, i0, j0, side, first):
    """LocalMap._window: of the points (newest first), the first in each of the side x side
    fine cells (floor(p * scale) - (i0, j0)) of the window, in the cells' order, and their fine
    cells (replaces pts[indices] and np.floor(points * scale).astype(np.int64) - (i0, j0)).
    `first` is the caller's side * side scratch of -1's (int32), left as it was found. Returns
    (points, fine_ij)."""
    for p in range(pts.shape[0] - 1, -1, -1):  # the newest (lowest index) writes last
        i = np.int64(np.floor(pts[p, 0] * scale)) - i0
        j = np.int64(np.floor(pts[p, 1] * scale)) - j0
        if i >= 0 and i < side and j >= 0 and j < side:
            first[i * side + j] = p
    count = 0
    for c in range(side * side):
        if first[c] >= 0:
            count += 1
    points = np.empty((count, 2))
    fine_ij = np.empty((count, 2), dtype=np.int64)
    q = 0
    for c in range(side * side):
        p = first[c]
        if p >= 0:
            first[c] = -1
            points[q, 0] = pts[p, 0]
            points[q, 1] = pts[p, 1]
            fine_ij[q, 0] = c // side
            fine_ij[q, 1] = c % side
            q += 1
    return points, fine_ij


@_jit
def closed_cells(points, fine_ij, fine, n, o0, o1, cell, reach2, inner, ring):
    """LocalMap.closed's grid (n x n bools): each point closes the cells at the `inner` offsets
    of its own cell, and those at the `ring` offsets whose centre lies within sqrt(reach2) of
    it."""
    out = np.zeros((n, n), dtype=np.bool_)
    seen = np.zeros((n, n), dtype=np.bool_)
    for p in range(points.shape[0]):
        ci0 = fine_ij[p, 0] // fine
        cj0 = fine_ij[p, 1] // fine
        if 0 <= ci0 < n and 0 <= cj0 < n:
            fresh = not seen[ci0, cj0]
            seen[ci0, cj0] = True
        else:
            fresh = True
        if fresh:
            for q in range(inner.shape[0]):
                ci = ci0 + inner[q, 0]
                cj = cj0 + inner[q, 1]
                if 0 <= ci < n and 0 <= cj < n:
                    out[ci, cj] = True
        px = points[p, 0]
        py = points[p, 1]
        for q in range(ring.shape[0]):
            ci = ci0 + ring[q, 0]
            cj = cj0 + ring[q, 1]
            if 0 <= ci < n and 0 <= cj < n:
                cx = (ci + o0 + 0.5) * cell
                cy = (cj + o1 + 0.5) * cell
                if (cx - px) * (cx - px) + (cy - py) * (cy - py) < reach2:
                    out[ci, cj] = True
    return out


# -- CurlnavPlanner.step's glue, its memory and its roll-out checks ------------------------------


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c, rounded once (the fused multiply-add numpy's matmul and dot get from OpenBLAS
    on this machine's CPUs: `local_view` gives their bits)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


RUN_BLOCK = 16  # headings `_lower_block` takes at once (4 vectors of 4)
LANES = 4


@intrinsic
def _lower_block(typingctx, f2, c2, s2, base, u, w, front, lo, hi):
    """For t = 0 .. RUN_BLOCK - 1 with lo <= t < hi: f2[base + t] = u c2[base + t] + w s2[base +
    t] - front where that is below it (`_lower_point`'s step, the same arithmetic, no fused
    multiply-add). Written as LANES-wide vector operations (LLVM's own vectorizer unrolls such a
    short loop into scalar code first): a point's whole run in a few instructions and no branch.
    base + RUN_BLOCK must be within the arrays (the caller's tables have the room)."""
    i64 = types.int64
    sig = types.void(f2, c2, s2, i64, types.float64, types.float64, types.float64, i64, i64)

    def codegen(context, builder, signature, args):
        dbl, i32, i64_ = ir.DoubleType(), ir.IntType(32), ir.IntType(64)
        vec, ivec = ir.VectorType(dbl, LANES), ir.VectorType(i64_, LANES)

        def splat(value, ty):
            one = builder.insert_element(ir.Constant(ty, ir.Undefined), value, ir.Constant(i32, 0))
            return builder.shuffle_vector(
                one, ir.Constant(ty, ir.Undefined), ir.Constant(ir.VectorType(i32, LANES), [0] * LANES)
            )

        data = [context.make_array(signature.args[k])(context, builder, args[k]).data for k in range(3)]
        uu, ww, ff = splat(args[4], vec), splat(args[5], vec), splat(args[6], vec)
        lo_v, hi_v = splat(args[7], ivec), splat(args[8], ivec)
        for q in range(RUN_BLOCK // LANES):
            at = builder.add(args[3], ir.Constant(i64_, q * LANES))
            fp, cp, sp = (builder.bitcast(builder.gep(p, [at]), vec.as_pointer()) for p in data)
            f = builder.load(fp, align=8)
            d = builder.fsub(
                builder.fadd(builder.fmul(uu, builder.load(cp, align=8)), builder.fmul(ww, builder.load(sp, align=8))),
                ff,
            )
            t = ir.Constant(ivec, [q * LANES + k for k in range(LANES)])
            take = builder.and_(builder.icmp_signed(">=", t, lo_v), builder.icmp_signed("<", t, hi_v))
            take = builder.and_(take, builder.fcmp_ordered("<", d, f))
            builder.store(builder.select(take, d, f), fp, align=8)
        return context.get_dummy_value()

    return sig, codegen


TABLE_ROOM = 4  # remember_cells' table: slots per look-up, at least
EMPTY_CELL = np.int64(-(2**63))  # an empty slot of remember_cells' table (no cell of |x|, |y| < 3e11 m has this key)


@_jit
def remember_cells(hits, now, mem, x0, y0, memory_time, radius, cell):
    """CurlnavPlanner._remember: the new hits and the memory within `radius` of (x0, y0) and
    younger than `memory_time`, one point per `cell` cell (key ix * 1_000_003 + iy): the first
    new hit seen in a cell, else the memory's point there (the memory holds one per cell).
    The memory is (N, 4): x, y, the time seen, the cell's key (an integer, exact in a float).
    The new points come first, in the scan's order, then the memory's kept, in its order;
    the new points' cells are found in a hash table of keys (open addressing), not by sorting
    (a hit in the cell of the hit before it is not looked up again).
    In passes the processor can run ahead in: the hits' cells and radius tests for all (no
    branches, several at once), the hits that need a look-up gathered, then the look-ups; a
    row is written whether or not it is kept, and the count moves on only if it is.
    Returns the new memory."""
    nh = hits.shape[0]
    nm = mem.shape[0]
    r2 = radius * radius  # (`_within`'s test, its hypot only where the squares' sum cannot tell)
    r2_lo = r2 * (1.0 - 1e-12)
    r2_hi = r2 * (1.0 + 1e-12)
    keys = np.empty(nh, dtype=np.int64)
    inside = np.empty(nh, dtype=np.int64)  # 1 within the radius, 0 not (2: only hypot can tell)
    unsure = 0
    for i in range(nh):
        px = hits[i, 0]
        py = hits[i, 1]
        dx = px - x0
        dy = py - y0
        q = dx * dx + dy * dy
        f = 1 if q < r2_lo else (0 if q > r2_hi else 2)
        inside[i] = f
        unsure += f == 2
        keys[i] = np.int64(np.floor(px / cell)) * 1_000_003 + np.int64(np.floor(py / cell))
    if unsure:
        for i in range(nh):
            if inside[i] == 2:
                inside[i] = 1 if math.hypot(hits[i, 0] - x0, hits[i, 1] - y0) < radius else 0
    out = np.empty((nh + nm, 4))
    n = 0
    limit = now - memory_time
    m = 0  # the hits to look up: within the radius, not in the cell of the one before (reusing `inside`)
    if now > limit:  # (a new hit's own age test)
        last = np.int64(0)
        first = True
        for i in range(nh):
            key = keys[i]
            f = inside[i] == 1
            inside[m] = i
            m += f & (first | (key != last))
            last = key if f else last
            first = first & (not f)
    bits = 4
    while (1 << bits) < TABLE_ROOM * m:
        bits += 1
    mask = (1 << bits) - 1
    table = np.full(1 << bits, EMPTY_CELL, dtype=np.int64)  # the new points' cell keys
    for j in range(m):
        i = inside[j]
        key = keys[i]
        h = _cell_slot(key, bits, mask)
        e = table[h]
        while e != EMPTY_CELL and e != key:
            h = (h + 1) & mask
            e = table[h]
        table[h] = key
        out[n, 0] = hits[i, 0]
        out[n, 1] = hits[i, 1]
        out[n, 2] = now
        out[n, 3] = float(key)
        n += e != key  # a new cell (else it has its new point)
    fresh = n
    for i in range(nm):
        px = mem[i, 0]
        py = mem[i, 1]
        keep = _within(px - x0, py - y0, radius) & (mem[i, 2] > limit)
        if fresh:
            key = np.int64(mem[i, 3])
            h = _cell_slot(key, bits, mask)
            e = table[h]
            while e != EMPTY_CELL and e != key:
                h = (h + 1) & mask
                e = table[h]
            keep = keep & (e != key)  # seen now: the new point replaces it
        out[n, 0] = px
        out[n, 1] = py
        out[n, 2] = mem[i, 2]
        out[n, 3] = mem[i, 3]
        n += keep
    return out[:n]


@_jit
def _cell_slot(key, bits, mask):
    """A cell key's first slot in a table of 2**bits (Fibonacci hashing)."""
    return ((key * np.int64(-7046029254386353131)) >> np.int64(64 - bits)) & mask


@_inline
def _run_ends(u, w, hw, hw2, per_rad):
    """The ends a, b (in grid steps from phi0 = -pi) of the run of headings whose corridor of half
    width hw the point (u, w) lies in: (bearing -/+ asin(hw / r)) per_rad, the bearing as
    `_approx_atan2` and the arc as `_runs` take them (`_atan01` of each ratio, no branches)."""
    q2 = u * u + w * w
    au = abs(u)
    aw = abs(w)
    t = _atan01(min(au, aw) / max(max(au, aw), 1e-300))
    t = 0.5 * PI - t if aw > au else t
    t = PI - t if u < 0.0 else t
    rel = (-t if w < 0.0 else t) + PI  # less phi0 = -pi
    q = math.sqrt(max(q2 - hw2, 0.0))  # asin(hw / r) = atan(hw / q) (r > hw where it is used)
    g = _atan01(min(hw, q) / max(max(hw, q), 1e-300))
    half = g if hw <= q else 0.5 * PI - g
    return (rel - half) * per_rad, (rel + half) * per_rad


@_jit
def _plain_point(free, x, y, cos_k, sin_k, hw, front, half_length):
    """`_plain_corridors` as a call of its own (local_view's rare case: its code stays out of
    the loop's)."""
    _plain_corridors(free, x, y, cos_k, sin_k, hw, front, half_length)


RARE = -3  # local_view's count of a point whose run the plain pass leaves to the careful one


@_jit
def local_view(hits, now, mem, memory_time, radius, cell, movers, velocities, x, y, c, s, vx, vy, geo, half_length,
               reach, cos_k, sin_k):  # fmt: skip
    """CurlnavPlanner._remember and the usual corridor's `_free_distance` in one call:
    `remember_cells` round (x, y); the memory it keeps and then the movers ((M, 2)) in the
    robot frame, as numpy's matmul (p - (x, y)) @ ((c, -s), (s, c)) turns them (c, s: cos and
    sin of the heading; each coordinate fma(dy, r1, dx * r0) there), with their ranges (the
    square root of the squares' sum, within a unit in the last place of np.hypot's: the
    kernels that take them only compare them with bounds that have room to spare); the
    velocity (vx, vy) along the heading (numpy's dot: fma(vy, s, vx c)); the movers'
    `velocities` ((V, 2), world frame) turned into the robot frame (c vx + s vy, -s vx + c vy,
    numpy's column_stack of them); and `corridor_free`'s grid of all those points (phi0 = -pi,
    the corridor `geo` = (half width, front, r_close, r_far); the runs of headings found as
    `_runs` finds them, with the same arithmetic, the ranges compared with r_close and r_far as
    np.hypot's would be). Returns (memory, local, ranges, speed, grid, exact, turned
    velocities).
    The runs come from one pass without branches for every point (ranges, bearings, arcs, the
    usual case's run), which marks the rare points (within r_close, near or beyond r_far, a
    run's end on a grid heading) for a second, careful pass; the distances are then lowered a
    block of RUN_BLOCK headings at a time (`_lower_block`) on tables that run twice round the
    grid (a run that wraps round stays in one piece), folded back at the end."""
    kept = remember_cells(hits, now, mem, x, y, memory_time, radius, cell)
    nm = kept.shape[0]
    n = nm + movers.shape[0]
    nk = cos_k.shape[0]
    local = np.empty((n, 2))
    r = np.empty(n)
    ends = np.empty((n, 2))  # each point's run's ends in grid steps (`_runs`' a and b)
    runs = np.empty((n, 2), dtype=np.int64)  # its first heading and count (RARE: not yet known)
    hw, front, r_close, r_far = geo[0], geo[1], geo[2], geo[3]
    hw2 = hw * hw
    per_rad = nk / TWO_PI  # grid steps per radian (rounding is within the tolerance)
    tol = EDGE_TOL * per_rad
    close_hi = r_close * r_close * (1.0 + 1e-12)  # (`_within`'s bounds: beyond them it is sure)
    far_lo = r_far * r_far * (1.0 - 1e-12)
    # 1. the points in the robot frame
    for i in range(nm):
        dx = kept[i, 0] - x
        dy = kept[i, 1] - y
        local[i, 0] = _fma(dy, s, dx * c)
        local[i, 1] = _fma(dy, c, dx * -s)
    for i in range(nm, n):
        dx = movers[i - nm, 0] - x
        dy = movers[i - nm, 1] - y
        local[i, 0] = _fma(dy, s, dx * c)
        local[i, 1] = _fma(dy, c, dx * -s)
    # 2. their ranges and runs (`_runs`), the usual case for every point alike
    rare = 0
    for i in range(n):
        u = local[i, 0]
        w = local[i, 1]
        q2 = u * u + w * w
        r[i] = math.sqrt(q2)
        a, b = _run_ends(u, w, hw, hw2, per_rad)
        ends[i, 0] = a
        ends[i, 1] = b
        lo = np.ceil(a)
        hi = np.floor(b)
        da = lo - a
        db = b - hi
        cnt = np.int64(hi - lo) + 1
        k = np.int64(lo)
        k = k + nk if k < 0 else k
        k = k - nk if k >= nk else k
        odd = (q2 <= close_hi) | (not q2 < far_lo) | (da < tol) | (da > 1.0 - tol) | (db < tol) | (db > 1.0 - tol)
        odd = odd | (k < 0) | (k >= nk)
        runs[i, 0] = k
        runs[i, 1] = RARE if odd else (min(cnt, nk) if cnt > 0 else 0)
        rare += odd
    exact = True
    if rare:  # 2b. the rare points, as `_runs` takes them
        for i in range(n):
            if runs[i, 1] != RARE:
                continue
            u = local[i, 0]
            w = local[i, 1]
            runs[i, 0] = 0
            if _within(u, w, r_close):
                runs[i, 1] = PLAIN
                continue
            if not _within(u, w, r_far):
                runs[i, 1] = 0
                continue
            runs[i, 0], runs[i, 1] = _run_from_ends(u, w, ends[i, 0], ends[i, 1], hw, tol, cos_k, sin_k)
            if runs[i, 1] < 0:
                exact = False
                break
    # 3. the distances along the runs (`_lower`): a block of headings at a time
    free = np.full(nk, reach)
    if exact:
        size = 2 * nk + RUN_BLOCK
        c2 = np.empty(size)
        s2 = np.empty(size)
        f2 = np.full(size, reach)
        for j in range(size):
            jj = j - nk if j >= nk else j
            jj = jj - nk if jj >= nk else jj
            c2[j] = cos_k[jj]
            s2[j] = sin_k[jj]
        for i in range(n):
            cnt = runs[i, 1]
            u = local[i, 0]
            w = local[i, 1]
            if cnt == PLAIN:
                _plain_point(free, u, w, cos_k, sin_k, hw, front, half_length)
                continue
            k = runs[i, 0]
            base = k & ~(LANES - 1)  # (the blocks' vectors where the points before stored theirs)
            lo = k - base
            hi = lo + cnt
            while True:
                _lower_block(f2, c2, s2, base, u, w, front, lo, hi)
                if hi <= RUN_BLOCK:
                    break
                base += RUN_BLOCK  # (a run longer than a block: a point close by)
                lo -= RUN_BLOCK
                hi -= RUN_BLOCK
        for j in range(nk):
            f = free[j]
            d = f2[j]
            f = d if d < f else f
            d = f2[j + nk]
            f = d if d < f else f
            free[j] = 0.0 if f < 0.0 else f
    turned = np.empty((velocities.shape[0], 2))
    for i in range(velocities.shape[0]):
        ux = velocities[i, 0]
        uy = velocities[i, 1]
        turned[i, 0] = c * ux + s * uy
        turned[i, 1] = -s * ux + c * uy
    return kept, local, r, _fma(vy, s, vx * c), free, exact, turned


@_jit
def fixed_contact(pts, r, v, omega, v_now, tau, ts, lag, a, b, half_length, half_width):
    """CurlnavPlanner._collides_fixed: over the roll-out (`rollout`) of the command (v, omega)
    at the moments `ts` (the last one its horizon), does a point of `pts` (ranges `r`) closer
    than 1 + max(|v|, |v_now|) horizon come inside the rectangle of half sides (a, b)? A point
    already inside it at the start counts only at a pose where it is closer to the footprint
    (half sides half_length, half_width; `box_distance`) than it is now. (A point further from
    the robot than the roll-out's furthest pose plus the rectangle's half diagonal cannot come
    inside it, and is not looked at.)"""
    if pts.shape[0] == 0:
        return False
    bound = 1.0 + max(abs(v), abs(v_now)) * ts[ts.shape[0] - 1]
    px, py, th = rollout(v, omega, v_now, tau, ts, lag)
    cs = np.cos(th)
    sn = np.sin(th)
    furthest = 0.0
    for j in range(ts.shape[0]):
        furthest = max(furthest, px[j] * px[j] + py[j] * py[j])
    reach = math.sqrt(furthest) + math.sqrt(a * a + b * b)
    reach2 = reach * reach * (1.0 + 1e-9) + 1e-12  # (room for the rounding of the rotation)
    for i in range(pts.shape[0]):
        if not r[i] < bound:
            continue
        x = pts[i, 0]
        y = pts[i, 1]
        if x * x + y * y > reach2:
            continue
        already = abs(x) < a and abs(y) < b
        d0 = box_distance(x, y, half_length, half_width) if already else 0.0
        for j in range(ts.shape[0]):
            dx = x - px[j]
            dy = y - py[j]
            u = cs[j] * dx + sn[j] * dy
            w = -sn[j] * dx + cs[j] * dy
            if abs(u) < a and abs(w) < b:
                if not already or box_distance(u, w, half_length, half_width) < d0 - 1e-9:
                    return True
    return False


CHUNK = 8  # mover hits per bounding box in `_moved` (consecutive hits: neighbours in the scan)


@_jit
def _moved(mover_pts, mover_vel, ts):
    """The movers' hits where their velocities take them at each moment of `ts`
    (mover_pts + t mover_vel: (T, M) x and y), and the bounding boxes (lo x, hi x, lo y, hi y)
    of each CHUNK consecutive hits there ((T, ceil(M / CHUNK), 4))."""
    tt = ts.shape[0]
    m = mover_pts.shape[0]
    nb = (m + CHUNK - 1) // CHUNK
    mx = np.empty((tt, m))
    my = np.empty((tt, m))
    boxes = np.empty((tt, nb, 4))
    for j in range(tt):
        t = ts[j]
        for q in range(nb):
            lo_x = lo_y = np.inf
            hi_x = hi_y = -np.inf
            for i in range(q * CHUNK, min(m, (q + 1) * CHUNK)):
                x = mover_pts[i, 0] + t * mover_vel[i, 0]
                y = mover_pts[i, 1] + t * mover_vel[i, 1]
                mx[j, i] = x
                my[j, i] = y
                lo_x, hi_x = min(lo_x, x), max(hi_x, x)
                lo_y, hi_y = min(lo_y, y), max(hi_y, y)
            boxes[j, q, 0], boxes[j, q, 1], boxes[j, q, 2], boxes[j, q, 3] = lo_x, hi_x, lo_y, hi_y
    return mx, my, boxes


@_jit
def _mover_scores(mx, my, boxes, v, omega, v_now, tau, ts, lag, half_length, half_width, need, cap):
    """For the roll-out of one command: the first moment at which the footprint comes closer
    than `need` to a mover's hit where its velocity takes it (`_moved`; len(ts) if never),
    and the least clearance over all moments, capped at `cap` (>= need); the clearance at a
    moment is the least distance between the footprint (half sides half_length, half_width)
    at the roll-out's pose and a mover's hit (0: they touch). At each moment a box of hits further from the footprint's centre than its half
    diagonal plus `cap` is skipped, the least of the others' squared distances found, and
    the distance (hypot) computed only for the hits whose squares' sum is that least (within
    a few units in the last place of it): the least of those is the least of all."""
    px, py, th = rollout(v, omega, v_now, tau, ts, lag)
    m = mx.shape[1]
    reach = math.hypot(half_length, half_width) + cap + 1e-9
    near = np.empty(m, dtype=np.int64)  # the hits looked at, and their offsets from the footprint
    du = np.empty(m)
    dw = np.empty(m)
    first = ts.shape[0]
    low = cap
    for j in range(ts.shape[0]):
        c = math.cos(th[j])
        s = math.sin(th[j])
        n = 0
        least2 = cap * cap * (1.0 + 1e-12)  # beyond: cap
        for q in range(boxes.shape[1]):
            gx = max(boxes[j, q, 0] - px[j], px[j] - boxes[j, q, 1], 0.0)
            gy = max(boxes[j, q, 2] - py[j], py[j] - boxes[j, q, 3], 0.0)
            if gx * gx + gy * gy > reach * reach:
                continue  # every hit in the box further than cap
            for i in range(q * CHUNK, min(m, (q + 1) * CHUNK)):
                dx = mx[j, i] - px[j]
                dy = my[j, i] - py[j]
                u = c * dx + s * dy
                w = -s * dx + c * dy
                a = max(abs(u) - half_length, 0.0)
                b = max(abs(w) - half_width, 0.0)
                d2 = a * a + b * b
                if d2 < least2:
                    near[n], du[n], dw[n] = i, a, b
                    n += 1
                    least2 = min(least2, d2 * (1.0 + 1e-12))
        best = cap
        for k in range(n):
            if du[k] * du[k] + dw[k] * dw[k] <= least2:  # (<=: the least may be 0, touching)
                best = min(best, math.hypot(du[k], dw[k]))
        if best < need and first == ts.shape[0]:
            first = j
        low = min(low, best)
    return first, low


@_jit
def mover_scores(mover_pts, mover_vel, vs, ws, v_now, tau, ts, lag, half_length, half_width, need, cap):
    """CurlnavPlanner._evade's scores of the commands (vs, ws) (K,) over the moments `ts`
    (`_mover_scores`' clearance, clear (K, T)): how many moments each stays clear (clear >= need)
    before it first comes too close (np.where(touch.any(1), touch.argmax(1), T)), and its
    least clearance capped at `cap` (np.minimum(clear.min(1), cap), cap >= need)."""
    k = vs.shape[0]
    lasts = np.empty(k, dtype=np.int64)
    least = np.empty(k)
    mx, my, boxes = _moved(mover_pts, mover_vel, ts)
    for q in range(k):
        lasts[q], least[q] = _mover_scores(
            mx, my, boxes, vs[q], ws[q], v_now, tau, ts, lag, half_length, half_width, need, cap
        )
    return lasts, least


@_jit
def first_free(pts, r, mover_pts, mover_vel, vs, ws, which, ts2, lag2, start, v_now, tau, a, b, hl, hw, need):
    """CurlnavPlanner._first_free's (and _evade's) trial of the moves (vs[k], ws[k]) in order
    from `start`: the first that meets nothing, each over the moments
    ts2[which[k]] (lags lag2[which[k]]): no mover's hit where it will be closer than `need`
    to the footprint (`_mover_scores`; no movers: none checked) and no fixed point met
    (`fixed_contact`, rectangle (a, b), footprint (hl, hw)); -1 when none is."""
    if mover_pts.shape[0] == 0:  # (the usual case: only the fixed points, nothing to move on)
        for k in range(start, vs.shape[0]):
            if not fixed_contact(pts, r, vs[k], ws[k], v_now, tau, ts2[which[k]], lag2[which[k]], a, b, hl, hw):
                return k
        return -1
    moved = [_moved(mover_pts, mover_vel, ts2[h]) for h in range(ts2.shape[0])]
    for k in range(start, vs.shape[0]):
        ts = ts2[which[k]]
        lag = lag2[which[k]]
        mx, my, boxes = moved[which[k]]
        first, _ = _mover_scores(mx, my, boxes, vs[k], ws[k], v_now, tau, ts, lag, hl, hw, need, need)
        if first < ts.shape[0]:
            continue
        if not fixed_contact(pts, r, vs[k], ws[k], v_now, tau, ts, lag, a, b, hl, hw):
            return k
    return -1


# The constants `safe_command` takes, by index into its `consts` array (CurlnavPlanner._consts).
(C_LOOKAHEAD, C_MID_LOOKAHEAD, C_MIN_LOOKAHEAD, C_SQUEEZE_COST, C_TURN_GAIN, C_MAX_TURN_RATE, C_TURN_IN_PLACE,
 C_BACKUP_SPEED, C_CRUISE_SPEED, C_BRAKE_TIME, C_SIDE_BOUND, C_SIDE_GAIN, C_MARGIN, C_SQUEEZE_MARGIN, C_MOTOR_LAG,
 C_HALF_LENGTH, C_HALF_WIDTH, C_MOVER_NEED, C_HALF_TRACK, C_MAX_SPEED, C_STRAIGHT, C_COUNT) = range(22)  # fmt: skip

NEED_NARROW = 1  # safe_command's status: the narrow corridor's free distances are wanted
BACKING_UP = 2  # the first free move backs up: whether it retraces the robot's track is for the caller


@_jit
def speed(phi, ahead, squeezed, pts, r, consts):
    """CurlnavPlanner._speed's arithmetic: forward speed and turn rate to follow heading `phi`
    (robot frame), `ahead` the free distance straight ahead; at most the creep speed when
    `squeezed`; slowed by the clearance round the body (`side_clearance` of the points `pts`,
    ranges `r`) and by the heading error."""
    rate = consts[C_MAX_TURN_RATE]
    omega = min(max(consts[C_TURN_GAIN] * phi, -rate), rate)
    if abs(phi) > consts[C_TURN_IN_PLACE]:
        return 0.0, omega
    v = min(consts[C_BACKUP_SPEED] if squeezed else consts[C_CRUISE_SPEED], ahead / consts[C_BRAKE_TIME])
    clear = side_clearance(pts, r, consts[C_SIDE_BOUND], consts[C_HALF_LENGTH], consts[C_HALF_WIDTH])
    if clear < np.inf:
        v = min(v, 0.25 + consts[C_SIDE_GAIN] * max(clear - consts[C_MARGIN] / 2, 0.0))
    v *= max(0.0, math.cos(phi))
    return max(v, 0.0), omega


@_jit
def move_options(v, omega, turn_dir, creep):
    """CurlnavPlanner._first_free's options in order, (vs, ws): the command slowed (when it
    drives forward), turning on the spot, creeping while turning, half turning, straight,
    backing up, turning the other way; a turn on the spot against the one in progress
    (`turn_dir`) goes the way that one went."""
    if v == 0.0 and turn_dir != 0.0 and omega * turn_dir < 0:
        omega = -omega
    n = 9 if v > 0 else 6
    vs = np.empty(n)
    ws = np.empty(n)
    q = 0
    if v > 0:
        vs[0], vs[1], vs[2] = v, v * 0.6, v * 0.3
        ws[0] = ws[1] = ws[2] = omega
        q = 3
    vs[q], vs[q + 1], vs[q + 2], vs[q + 3], vs[q + 4], vs[q + 5] = 0.0, creep, creep, creep, -creep, 0.0
    ws[q], ws[q + 1], ws[q + 2], ws[q + 3], ws[q + 4], ws[q + 5] = omega, omega, 0.5 * omega, 0.0, 0.0, -omega
    return vs, ws


@_jit
def safe_command(cand, free, narrow, use_narrow, phi_field, last_phi, phi_goal, goal_weight, rotation, soft, pts, r,
                 n_fixed, mover_pts, mover_vel, v_now, turn_dir, consts, ts2, lag2, turning6, turning9):  # fmt: skip
    """CurlnavPlanner.step's safety layer in one call: `open_heading` (with `free`, and `narrow`
    if use_narrow), `speed` along it (the narrow grid's distance ahead when the heading is open
    only there), then `first_free` of `move_options` against the first n_fixed points of `pts`
    (the fixed hits; ranges `r`) and the movers, with the roll-out's margin (squeeze_margin
    when squeezed, margin / 2 otherwise), and the turn on the spot in progress noted
    (CurlnavPlanner._note_turn); the wheels' multipliers of the move (clip_command). Returns
    (status, heading, squeezed, v, omega, k, turn_dir, left, right): status NEED_NARROW (the
    heading's choice wants the narrow grid: nothing else is set), BACKING_UP (move k backs up;
    v, omega are the speed's, before the roll-out) or 0."""
    needs = (consts[C_LOOKAHEAD], consts[C_MID_LOOKAHEAD], consts[C_MIN_LOOKAHEAD])
    k, squeezed = open_heading(cand, free, narrow, use_narrow, True, phi_field, last_phi, phi_goal, goal_weight,
                               rotation, soft, needs, consts[C_MIN_LOOKAHEAD], consts[C_SQUEEZE_COST])  # fmt: skip
    if k < 0:
        return NEED_NARROW, 0.0, False, 0.0, 0.0, -1, turn_dir, 0.0, 0.0
    phi = cand[k]
    ahead = narrow[np.int64(consts[C_STRAIGHT])] if squeezed else free[np.int64(consts[C_STRAIGHT])]
    v, omega = speed(phi, ahead, squeezed, pts, r, consts)
    vs, ws = move_options(v, omega, turn_dir, consts[C_BACKUP_SPEED])
    which = turning9 if vs.shape[0] == 9 else turning6
    half_length = consts[C_HALF_LENGTH]
    half_width = consts[C_HALF_WIDTH]
    contact = consts[C_SQUEEZE_MARGIN] if squeezed else consts[C_MARGIN] / 2
    m = first_free(pts[:n_fixed], r[:n_fixed], mover_pts, mover_vel, vs, ws, which, ts2, lag2, 0, v_now,
                   consts[C_MOTOR_LAG], half_length + contact, half_width + contact, half_length, half_width,
                   consts[C_MOVER_NEED])  # fmt: skip
    if m < 0:
        v_try = w_try = 0.0
    else:
        v_try, w_try = vs[m], ws[m]
        if v_try < 0:
            return BACKING_UP, phi, squeezed, v, omega, m, turn_dir, 0.0, 0.0
        if v_try == 0.0 and w_try:
            turn_dir = 1.0 if w_try > 0 else -1.0
        elif v_try > 0.0:
            turn_dir = 0.0
    half = consts[C_HALF_TRACK]
    top = consts[C_MAX_SPEED]
    left = (v_try - w_try * half) / top
    right = (v_try + w_try * half) / top
    peak = max(abs(left), abs(right), 1.0)
    return 0, phi, squeezed, v_try, w_try, m, turn_dir, left / peak, right / peak


# -- LocalMap's route search (RouteSearch) ------------------------------------------------------


@_inline
def _product_error(x, y):
    """The rounding error of x * y (x * y - fl(x * y), exact: Veltkamp's split, Dekker's
    product)."""
    z = x * y
    split = 134217729.0  # 2**27 + 1
    a = split * x
    xh = a - (a - x)
    xl = x - xh
    b = split * y
    yh = b - (b - y)
    yl = y - yh
    return ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@_jit
def py_hypot(x, y):
    """Python's math.hypot(x, y) bit for bit (CPython's vector_norm: the squares summed
    without loss on the scale of the larger leg, the root corrected once), which is not the C
    library's hypot (numba's math.hypot, numpy's np.hypot): they differ in the last bit for
    some values, and A*'s order of ties follows those bits."""
    x = abs(x)
    y = abs(y)
    top = x if x > y else y
    if math.isinf(top):
        return top
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if top == 0.0:
        return top
    factor = 1.0
    if math.frexp(top)[1] < -1023:  # subnormal legs: on the scale of the smallest normal number
        factor = 2.2250738585072014e-308
        x, y, top = x / factor, y / factor, top / factor
    scale = math.ldexp(1.0, -math.frexp(top)[1])
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
        hi = v * v
        frac1 += _product_error(v, v)
        s = csum + hi
        frac2 += hi - (s - csum)
        csum = s
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi = -h * h
    frac1 += _product_error(-h, h)
    s = csum + hi
    frac2 += hi - (s - csum)
    csum = s
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return factor * (h / scale)


@_inline
def _before(heap, a, b):
    """Heap entry a before b: (f, g, cell) compared as heapq compares the tuples."""
    if heap[a, 0] != heap[b, 0]:
        return heap[a, 0] < heap[b, 0]
    if heap[a, 1] != heap[b, 1]:
        return heap[a, 1] < heap[b, 1]
    return heap[a, 2] < heap[b, 2]


@_inline
def _swap(heap, a, b):
    for q in range(3):
        v = heap[a, q]
        heap[a, q] = heap[b, q]
        heap[b, q] = v


@_jit
def _heap_push(heap, size, f, g, cell):
    """heapq.heappush of (f, g, cell) on the binary heap heap[:size] (rows f, g, cell); grows
    the array when full. Returns the heap (the same array or a larger copy)."""
    if size == heap.shape[0]:
        bigger = np.empty((2 * size, 3))
        bigger[:size] = heap
        heap = bigger
    heap[size, 0] = f
    heap[size, 1] = g
    heap[size, 2] = cell
    q = size
    while q > 0:
        parent = (q - 1) >> 1
        if not _before(heap, q, parent):
            break
        _swap(heap, q, parent)
        q = parent
    return heap


@_jit
def _heap_pop(heap, size):
    """heapq.heappop of the heap heap[:size] (size > 0): the first entry moves to the row
    `size - 1`, the rest is a heap again."""
    last = size - 1
    _swap(heap, 0, last)
    q = 0
    while True:
        child = 2 * q + 1
        if child >= last:
            break
        if child + 1 < last and _before(heap, child + 1, child):
            child += 1
        if not _before(heap, child, q):
            break
        _swap(heap, q, child)
        q = child


ROUTE_EXIT = -2  # RouteSearch.EXIT: the goal beyond the window, one straight step from any edge cell


@_jit
def route_start(closed, si, sj, ox, oy, c, gx, gy):
    """RouteSearch.__init__'s state for the n x n window `closed` and the robot's cell (si, sj)
    (inside it): the cells numbered on the window with a border of closed cells round it,
    k = (i + 1) w + (j + 1), w = n + 2; closed (w * w, uint8; the robot's own cell open),
    best (the shortest way found to each cell, inf), came (the cell it came from, -1), the
    heuristic's legs hx[i] = ox + i c - gx and hy[j] = oy + j c - gy, the heap (rows f, g,
    cell) holding the start (h, 0, start), and ints = (heap size, the exit's cell, cells opened)
    and exit_best = [inf] (the exit's best way). Replaces the padded bool array's tolist, the
    lists [inf] * w * w, [-1] * w * w and the Python heap list."""
    n = closed.shape[0]
    w = n + 2
    padded = np.ones(w * w, dtype=np.uint8)
    for i in range(n):
        for j in range(n):
            padded[(i + 1) * w + j + 1] = 1 if closed[i, j] else 0
    start = (si + 1) * w + sj + 1
    padded[start] = 0
    best = np.full(w * w, np.inf)
    came = np.full(w * w, -1, dtype=np.int64)
    best[start] = 0.0
    hx = np.empty(n)
    hy = np.empty(n)
    for i in range(n):
        hx[i] = ox + i * c - gx
        hy[i] = oy + i * c - gy
    heap = np.empty((1024, 3))
    heap[0, 0] = py_hypot(hx[si], hy[sj])
    heap[0, 1] = 0.0
    heap[0, 2] = start
    ints = np.zeros(3, dtype=np.int64)
    ints[0] = 1
    ints[1] = -1
    exit_best = np.full(1, np.inf)
    return padded, best, came, hx, hy, heap, ints, exit_best


@_jit
def route_advance(budget, closed, best, came, heap, ints, exit_best, hx, hy, goal_cell, exits, c):
    """RouteSearch.advance's loop: A* from the heap (rows f, g, cell; ints[0] of them) over the
    w x w cells, opening at most `budget` cells (ints[2] counts them all), with the 8 steps of
    length c or c sqrt(2) (no diagonal between two closed side cells), and, when `exits`, an
    edge cell's straight way (Python's hypot) to a goal beyond the window as the cell
    ROUTE_EXIT (exit_best[0] and ints[1] its best way and cell). Returns (status, end, heap):
    status 0 when the budget ran out, 1 when the search reached `end` (goal_cell or
    ROUTE_EXIT), 2 when the heap ran empty (no route); heap the heap array (grown or not)."""
    n = hx.shape[0]
    w = n + 2
    d = c * math.sqrt(2.0)  # SQRT2 * c's bits: math.sqrt is correctly rounded
    size = ints[0]
    opened = 0
    status = 2
    end = -1
    while size > 0:
        if opened >= budget:
            status = 0
            break
        _heap_pop(heap, size)
        size -= 1
        g = heap[size, 1]
        k = np.int64(heap[size, 2])
        if k == ROUTE_EXIT or k == goal_cell:
            status = 1
            end = k
            break
        if g > best[k]:
            continue
        opened += 1
        i = k // w
        j = k - i * w
        if exits and (i == 1 or i == n or j == 1 or j == n):
            ge = g + py_hypot(hx[i - 1], hy[j - 1])
            if ge < exit_best[0]:
                exit_best[0] = ge
                ints[1] = k
                heap = _heap_push(heap, size, ge, ge, ROUTE_EXIT)
                size += 1
        for s in range(8):
            if s == 0:
                dk, step, side_a, side_b = w, c, 0, 0
            elif s == 1:
                dk, step, side_a, side_b = -w, c, 0, 0
            elif s == 2:
                dk, step, side_a, side_b = 1, c, 0, 0
            elif s == 3:
                dk, step, side_a, side_b = -1, c, 0, 0
            elif s == 4:
                dk, step, side_a, side_b = w + 1, d, w, 1
            elif s == 5:
                dk, step, side_a, side_b = w - 1, d, w, -1
            elif s == 6:
                dk, step, side_a, side_b = -w + 1, d, -w, 1
            else:
                dk, step, side_a, side_b = -w - 1, d, -w, -1
            m = k + dk
            if closed[m] or (side_a != 0 and (closed[k + side_a] or closed[k + side_b])):
                continue  # no corner cutting between two closed cells
            ng = g + step
            if ng < best[m]:
                best[m] = ng
                came[m] = k
                a = m // w
                b = m - a * w
                heap = _heap_push(heap, size, ng + py_hypot(hx[a - 1], hy[b - 1]), ng, m)
                size += 1
    ints[0] = size
    ints[2] += opened
    return status, end, heap


@_jit
def route_waypoint(came, end, w, c, ahead, o0, o1):
    """RouteSearch._waypoint: the centre (world frame, the window's first cell at (o0, o1)) of
    the cell `ahead` metres along the way that `came` leads back from `end` to the start (the
    way's length summed cell step by cell step, c * Python's hypot of the step)."""
    count = 0
    k = end
    while k != -1:
        count += 1
        k = came[k]
    path = np.empty(count, dtype=np.int64)
    k = end
    for q in range(count - 1, -1, -1):  # from the robot's cell on
        path[q] = k
        k = came[k]
    length = 0.0
    k = path[0]
    for q in range(1, count):
        m = path[q]
        i0 = k // w
        i1 = m // w
        length += c * py_hypot(np.float64(i1 - i0), np.float64((m - i1 * w) - (k - i0 * w)))
        k = m
        if length >= ahead:
            break
    i = k // w
    j = k - i * w
    out = np.empty(2)
    out[0] = (i - 1 + o0 + 0.5) * c
    out[1] = (j - 1 + o1 + 0.5) * c
    return out


_ready_s: float | None = None  # how long this process's warm_up took, once it has run


def ensure_ready() -> float:
    """`warm_up` once per process (the planner calls it when it is made, so that no cycle of
    the robot's loop waits for a compilation); returns the seconds that first call took."""
    global _ready_s
    if _ready_s is None:
        _ready_s = warm_up()
    return _ready_s


def signature_count() -> int:
    """How many compiled versions the kernels have (more after `warm_up`: a call with other
    argument types compiled one more)."""
    own = sum(len(f.signatures) for f in globals().values() if isinstance(f, numba.core.registry.CPUDispatcher))
    return own + sum(len(f.signatures) for f in guidance_kernels.dispatchers())


def warm_up() -> float:
    """Compile (or load from the cache) every kernel on tiny inputs of the types the planner
    passes; returns the seconds taken."""
    import time

    t0 = time.perf_counter()
    guidance_kernels.ensure_ready()  # the guidance's loops (CurlGuidance.step) too
    p = np.zeros((1, 2))
    v1 = np.ones(1)
    grid = np.zeros(4)
    free_distance(p, v1, v1, v1, 0.5, 4.5, 0.3, 0.3, 0.25, 4.0, np.ones(4), grid)
    corridor_free(p, v1, -PI, 0.3, 0.3, 0.5, 4.5, 0.25, 4.0, np.ones(4), grid)
    geo = np.array([0.3, 0.3, 0.5, 4.5])
    corridors_free(p, v1, np.ones(4), grid, geo, geo, 0.25, 0.2, 0.03, 4.0)
    open_heading(grid, grid, grid, True, True, 0.0, 0.0, 0.0, 0.5, 1.0, grid, (0.8, 0.5, 0.35), 0.35, 0.5)
    shorter_way(grid, 0.0, 1.0, 1.0, 0.3)
    xy = np.zeros(2)
    dense_field(p, p, np.zeros(3), xy, xy, 1.0, 0.3, 0.01, 1.0, 1.0, 1.0)
    side_clearance(p, v1, 1.0, 0.25, 0.2)
    ix = np.zeros(1, dtype=np.int64)
    no = np.zeros(1, dtype=np.bool_)
    cand = np.zeros((1, 5), dtype=np.int64)
    clear_near(p, no, ix, 0.12)
    mover_segments(p, no, 0.25, 0.8, p, 0.4, cand, p)
    # the tracker's ring of kept scans (MoverTracker._room), two beams, a scan with one pose
    # and one with a pose per beam (the planner passes poses as given, C-contiguous)
    fstate, istate = tracker_state(3, 2 + 2 * MAX_SIDE, 2, (0.8, 0.3, 0.12, 0.12, 0.25, 0.8))
    meta, beams, _, _, imeta, _, _, _ = tracker_views(fstate, istate)
    two, hits2 = np.array([0.0, 0.1]), np.array([[1.0, 0.0], [1.0, 0.1]])
    for t, pose in ((0.0, np.zeros(3)), (1.0, np.zeros((2, 3))), (2.0, np.zeros(3))):
        track_scan(t, pose, 0.0, 0.0, two, two, hits2, 30.0, fstate, istate)
    near_movers(hits2, 0, hits2, fstate, istate)
    free_in_scan(p, 0, beams, meta, imeta, 0.12, 30.0, no)
    any_in(no, ix, ix)
    moved_on(p, ix, ix, p, 0.1)
    tracked_arrays(p, ix, ix, p, no, p, ix, ix, p, v1)
    around_robot(p, p, p, 0.0, 0.0, 1.0, 0.0, 0.5, 0.5)
    shift_points(p, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, True)
    shift_tracked(p, p, p, p, p, p, p, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    window_points(p, 20.0, 0, 0, 4, np.full(16, -1, dtype=np.int32))
    off = np.zeros((1, 2), dtype=np.int64)
    closed_cells(p, off, 2, 4, 0, 0, 0.05, 0.04, off, off)
    # the route search (RouteSearch) on a 2 x 2 window, the goal beyond it and inside it
    for goal_cell, exits in ((-1, True), (5, False)):
        rs = route_start(np.zeros((2, 2), dtype=np.bool_), 0, 0, 0.025, 0.025, 0.05, 1.0, 1.0)
        status, end, heap = route_advance(1 << 62, rs[0], rs[1], rs[2], rs[5], rs[6], rs[7], rs[3], rs[4], goal_cell,
                                          exits, 0.05)  # fmt: skip
        route_waypoint(rs[2], 5, 4, 0.05, 1.2, 0, 0)
    mem = np.zeros((1, 4))
    remember_cells(p, 0.0, mem, 0.0, 0.0, 4.0, 3.0, 0.04)
    local_view(p, 0.0, mem, 4.0, 3.0, 0.04, p, p, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, geo, 0.25, 4.0, np.ones(4), grid)
    fixed_contact(p, v1, 0.5, 0.5, 0.0, 0.1, v1, v1, 0.3, 0.3, 0.25, 0.2)
    mover_scores(p, p, v1, v1, 0.0, 0.1, v1, v1, 0.25, 0.2, 0.1, 0.5)
    ts2 = np.ones((2, 1))
    first_free(p, v1, p, p, v1, v1, np.zeros(1, dtype=np.int8), ts2, ts2, 0, 0.0, 0.1, 0.3, 0.3, 0.25, 0.2, 0.1)
    consts = np.zeros(C_COUNT)
    consts[C_MAX_SPEED] = consts[C_BRAKE_TIME] = 1.0
    t6, t9 = np.zeros(6, dtype=np.int8), np.zeros(9, dtype=np.int8)
    heads = np.zeros(4)
    speed(0.0, 1.0, False, p, v1, consts)
    move_options(0.5, 0.5, 0.0, 0.3)
    for narrow in (grid, np.ones(4)):
        safe_command(heads, grid, narrow, True, 0.0, 0.0, 0.0, 0.5, 1.0, grid, p, v1, 1, p, p, 0.0, 0.0, consts, ts2, ts2,
                     t6, t9)  # fmt: skip
    for kernel in _LOCKED:
        kernel.disable_compile()
    return time.perf_counter() - t0
