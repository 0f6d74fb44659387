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
from numba import types
from numba.extending import intrinsic

from curlnav.guidance import kernels as guidance_kernels

PI = math.pi
TWO_PI = 2.0 * math.pi
MAX_SIDE = 12  # tracking.MAX_SIDE: beams checked either side of a hit in an older scan

_jit = numba.njit(cache=True, nogil=True)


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
            for k in range(n):
                c = cos_k[k]
                s = sin_k[k]
                along = c * x + s * y
                lateral = c * y - s * x
                if abs(lateral) < hw and along > -half_length:
                    d = along - front
                    if d < free[k]:
                        free[k] = d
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


@_jit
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
def dense_field(pts, x0, y0, mx, my, m_norm, rotation, half_w, k, neg_inv_sigma2, cutoff):
    """CurlnavPlanner._dense_field for one kind of hit (weight `k`): each hit's D factor
    (`rotation` ahead of the motion (mx, my), the opposite beyond `half_w` on the far side, 0
    behind) and the sum of k D_i (y_i - y0, -(x_i - x0)) exp(-r_i^2 / sigma^2) over the hits
    with r_i^2 < cutoff. Returns (D, sum x, sum y)."""
    n = pts.shape[0]
    d = np.empty(n)
    sx = 0.0
    sy = 0.0
    for i in range(n):
        rx = pts[i, 0] - x0
        ry = pts[i, 1] - y0
        ahead = 1.0 if rx * mx + ry * my > 0.0 else 0.0
        lateral = (mx * ry - my * rx) / m_norm
        di = (-rotation if rotation * lateral < -half_w else rotation) * ahead
        d[i] = di
        r2 = rx * rx + ry * ry
        if r2 < cutoff:
            w = k * di * math.exp(r2 * neg_inv_sigma2)
            sx += w * ry
            sy += w * rx
    return d, sx, -sy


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
def mover_clearance(mover_pts, mover_vel, vs, ws, v_now, tau, ts, lag, half_length, half_width):
    """CurlnavPlanner._mover_clearance: for the roll-out (`rollout`) of each command (vs, ws)
    (K,) at the moments `ts` (T,), the least distance from the footprint to a mover's hit
    moved on by its velocity to that moment; (K, T), inf without movers."""
    kk = vs.shape[0]
    tt = ts.shape[0]
    m = mover_pts.shape[0]
    out = np.full((kk, tt), np.inf)
    for q in range(kk):
        px, py, th = rollout(vs[q], ws[q], v_now, tau, ts, lag)
        for j in range(tt):
            t = ts[j]
            c = math.cos(th[j])
            s = math.sin(th[j])
            best = np.inf
            for i in range(m):
                dx = (mover_pts[i, 0] + t * mover_vel[i, 0]) - px[j]
                dy = (mover_pts[i, 1] + t * mover_vel[i, 1]) - py[j]
                u = c * dx + s * dy
                w = -s * dx + c * dy
                du = abs(u) - half_length
                if du < 0.0:
                    du = 0.0
                dw = abs(w) - half_width
                if dw < 0.0:
                    dw = 0.0
                g = math.hypot(du, dw)
                if g < best:
                    best = g
            out[q, j] = best
    return out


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
def _beam_towards(bearing, phi, res):
    """_Scan.beam_towards for one bearing."""
    n = phi.shape[0]
    b = phi[0] + (bearing - phi[0] + 0.5 * res) % TWO_PI - 0.5 * res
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
def beam_offsets(hits, bearing, phi, res, ox, oy):
    """For each hit, its offset from the start of the beam pointing nearest `bearing` (world
    directions `phi` of beams starting at (ox, oy); the last beam's start for a bearing beyond
    the scan's end): where MoverTracker._on_free_space looks from a second time."""
    nh = hits.shape[0]
    n = phi.shape[0]
    dx = np.empty(nh)
    dy = np.empty(nh)
    for i in range(nh):
        j = min(max(_beam_towards(bearing[i], phi, res), 0), n - 1)
        dx[i] = hits[i, 0] - ox[j]
        dy[i] = hits[i, 1] - oy[j]
    return dx, dy


@_jit
def on_free_space(hits, bearing, x, y, th, a0, res, far, per_beam, phi, ox, oy, pox, poy, free_margin, range_max):
    """MoverTracker._on_free_space against one older scan: its start (x, y, th) and first angle
    and step, its ranges `far` padded MAX_SIDE either side with -inf; per beam (`per_beam`)
    its directions `phi` and starts (ox, oy), padded (pox, poy). `bearing`: each hit's
    direction from (x, y), or per beam from the start of the beam found first (numpy's
    arctan2, vectorised). True where every beam passing within `free_margin` of the hit
    returned from beyond it."""
    nh = hits.shape[0]
    n = far.shape[0] - 2 * MAX_SIDE
    out = np.zeros(nh, dtype=np.bool_)
    for i in range(nh):
        hx = hits[i, 0]
        hy = hits[i, 1]
        if per_beam:
            idx = _beam_towards(bearing[i], phi, res)
            j = min(max(idx, 0), n - 1)
            dx = hx - ox[j]
            dy = hy - oy[j]
        else:
            idx = np.int64(np.rint(((bearing[i] - th - a0) % TWO_PI) / res))
            dx = hx - x
            dy = hy - y
        r = math.sqrt(dx * dx + dy * dy)
        if not (idx >= 0 and idx < n and r + free_margin < range_max):
            continue
        if not far[idx + MAX_SIDE] > r + free_margin:
            continue
        side = np.ceil(math.atan2(free_margin, r) / res)
        side = min(max(side, 1.0), float(MAX_SIDE))
        free = True
        for o in range(-MAX_SIDE, MAX_SIDE + 1):
            if abs(o) > side:
                continue
            jj = idx + o + MAX_SIDE
            if per_beam:
                reach = math.hypot(hx - pox[jj], hy - poy[jj])
            else:
                reach = r
            if not far[jj] > reach + free_margin:
                free = False
                break
        out[i] = free
    return out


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
def segments(hits, on_free, gap):
    """MoverTracker.update's segments along the scan (consecutive hits closer than `gap`):
    their starts (and the end), the diagonal of each one's bounding box, its centre and how
    many of its hits `on_free` marks."""
    n = hits.shape[0]
    starts = np.empty(n + 1, dtype=np.int64)
    ns = 0
    for i in range(n):
        if i == 0:
            starts[ns] = 0
            ns += 1
        else:
            dx = hits[i, 0] - hits[i - 1, 0]
            dy = hits[i, 1] - hits[i - 1, 1]
            if math.sqrt(dx * dx + dy * dy) > gap:
                starts[ns] = i
                ns += 1
    starts[ns] = n
    size = np.empty(ns)
    centre = np.empty((ns, 2))
    n_free = np.zeros(ns, dtype=np.int64)
    for s in range(ns):
        a, b = starts[s], starts[s + 1]
        lo_x = hi_x = hits[a, 0]
        lo_y = hi_y = hits[a, 1]
        nf = 1 if on_free[a] else 0
        for i in range(a + 1, b):
            hx, hy = hits[i, 0], hits[i, 1]
            lo_x = min(lo_x, hx)
            hi_x = max(hi_x, hx)
            lo_y = min(lo_y, hy)
            hi_y = max(hi_y, hy)
            if on_free[i]:
                nf += 1
        size[s] = math.hypot(hi_x - lo_x, hi_y - lo_y)
        # np.add.reduceat's sum: the first, plus the pairwise sum of the rest
        centre[s, 0] = (hits[a, 0] + pairwise_sum(hits[a + 1 : b, 0])) / (b - a)
        centre[s, 1] = (hits[a, 1] + pairwise_sum(hits[a + 1 : b, 1])) / (b - a)
        n_free[s] = nf
    return starts[: ns + 1], size, centre, n_free


@_jit
def scan_arrays(ranges, angles, poses):
    """tracking._Scan's arrays: the ranges with no return (NaN, inf) as +inf, padded MAX_SIDE
    either side with -inf; with one pose per beam ((S, 3), else (0, 3)) each beam's world
    direction (the headings unwrapped round the middle beam's, plus its angle), whether those
    increase along the sweep, and the beams' starts padded with the end ones."""
    n = ranges.shape[0]
    far = np.empty(n + 2 * MAX_SIDE)
    for i in range(MAX_SIDE):
        far[i] = -np.inf
        far[n + MAX_SIDE + i] = -np.inf
    for i in range(n):
        v = ranges[i]
        far[MAX_SIDE + i] = v if math.isfinite(v) else np.inf
    if poses.shape[0] != n or n == 0:
        return far, angles.copy(), False, np.empty(0), np.empty(0)
    phi = np.empty(n)
    mid = poses[n // 2, 2]
    ordered = True
    for i in range(n):
        phi[i] = (poses[i, 2] - mid + PI) % TWO_PI + (mid - PI) + angles[i]
        if i and not phi[i] > phi[i - 1]:
            ordered = False
    pox = np.empty(n + 2 * MAX_SIDE)
    poy = np.empty(n + 2 * MAX_SIDE)
    for i in range(MAX_SIDE):
        pox[i], poy[i] = poses[0, 0], poses[0, 1]
        pox[n + MAX_SIDE + i], poy[n + MAX_SIDE + i] = poses[n - 1, 0], poses[n - 1, 1]
    for i in range(n):
        pox[MAX_SIDE + i], poy[MAX_SIDE + i] = poses[i, 0], poses[i, 1]
    return far, phi, ordered, pox, poy


@_jit
def window_points(pts, scale, i0, j0, side):
    """LocalMap._window: of the points (newest first), the first in each of the side x side
    fine cells (floor(p * scale) - (i0, j0)) of the window, in the cells' order. Returns the
    points' indices."""
    first = np.full(side * side, -1, dtype=np.int64)
    for p in range(pts.shape[0] - 1, -1, -1):  # the newest (lowest index) writes last
        i = np.int64(np.floor(pts[p, 0] * scale)) - i0
        j = np.int64(np.floor(pts[p, 1] * scale)) - j0
        if i >= 0 and i < side and j >= 0 and j < side:
            first[i * side + j] = p
    count = 0
    for c in range(side * side):
        if first[c] >= 0:
            count += 1
    out = np.empty(count, dtype=np.int64)
    q = 0
    for c in range(side * side):
        if first[c] >= 0:
            out[q] = first[c]
            q += 1
    return out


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
    on this machine's CPUs: `robot_frame` gives their bits)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@_jit
def robot_frame(pts, movers, x, y, c, s, vx, vy):
    """CurlnavPlanner.step's robot frame, for a robot at (x, y) heading h (c, s = cos h, sin h):
    the points (the first two columns of `pts`) and then the movers' ((M, 2)), world frame, as
    `_to_robot` turns them (numpy's matmul (p - (x, y)) @ ((c, -s), (s, c)), each coordinate
    fma(dy, r1, dx * r0) there), their ranges (np.hypot), and the velocity (vx, vy) along the
    heading (numpy's dot: fma(vy, s, vx c)). Returns (local (N + M, 2), ranges, speed)."""
    nm = pts.shape[0]
    n = nm + movers.shape[0]
    local = np.empty((n, 2))
    r = np.empty(n)
    for i in range(n):
        if i < nm:
            dx = pts[i, 0] - x
            dy = pts[i, 1] - y
        else:
            dx = movers[i - nm, 0] - x
            dy = movers[i - nm, 1] - y
        u = _fma(dy, s, dx * c)
        w = _fma(dy, c, dx * -s)
        local[i, 0] = u
        local[i, 1] = w
        r[i] = math.hypot(u, w)
    return local, r, _fma(vy, s, vx * c)


@_jit
def remember_cells(hits, now, mem, x0, y0, memory_time, radius, cell):
    """CurlnavPlanner._remember: the new hits and the memory within `radius` of (x0, y0) and
    younger than `memory_time`, one point per `cell` cell (key ix * 1_000_003 + iy): the first
    new hit seen in a cell, else the memory's point there (the memory holds one per cell).
    The memory is (N, 4): x, y, the time seen, the cell's key (an integer, exact in a float).
    The new points come first, in the scan's order, then the memory's kept, in its order;
    the new points' cells are found in a hash table (open addressing), not by sorting.
    Returns the new memory."""
    nh = hits.shape[0]
    nm = mem.shape[0]
    bits = 6
    while (1 << bits) < 2 * nh:
        bits += 1
    mask = (1 << bits) - 1
    slot = np.full(1 << bits, -1, dtype=np.int32)  # index into the output, -1: empty
    out = np.empty((nh + nm, 4))
    n = 0
    limit = now - memory_time
    if now > limit:  # (a new hit's own age test)
        for i in range(nh):
            px, py = hits[i, 0], hits[i, 1]
            if not _within(px - x0, py - y0, radius):
                continue
            key = np.int64(np.floor(px / cell)) * 1_000_003 + np.int64(np.floor(py / cell))
            h = _cell_slot(key, bits, mask)
            while slot[h] >= 0 and np.int64(out[slot[h], 3]) != key:
                h = (h + 1) & mask
            if slot[h] >= 0:
                continue  # the cell has its new point
            slot[h] = n
            out[n, 0], out[n, 1], out[n, 2], out[n, 3] = px, py, now, float(key)
            n += 1
    fresh = n
    for i in range(nm):
        px, py = mem[i, 0], mem[i, 1]
        if not (mem[i, 2] > limit and _within(px - x0, py - y0, radius)):
            continue
        if fresh:
            key = np.int64(mem[i, 3])
            h = _cell_slot(key, bits, mask)
            while slot[h] >= 0 and np.int64(out[slot[h], 3]) != key:
                h = (h + 1) & mask
            if slot[h] >= 0:
                continue  # seen now: the new point replaces it
        out[n, 0], out[n, 1], out[n, 2], out[n, 3] = px, py, mem[i, 2], mem[i, 3]
        n += 1
    return out[:n]


@_jit
def _cell_slot(key, bits, mask):
    """A cell key's first slot in a table of 2**bits (Fibonacci hashing)."""
    return ((key * np.int64(-7046029254386353131)) >> np.int64(64 - bits)) & mask


@_jit
def memory_frame(hits, now, mem, memory_time, radius, cell, movers, x, y, c, s, vx, vy):
    """CurlnavPlanner._remember in one call: `remember_cells` round (x, y), then `robot_frame`
    of the memory it keeps and the movers. Returns the memory and robot_frame's (local,
    ranges, speed)."""
    kept = remember_cells(hits, now, mem, x, y, memory_time, radius, cell)
    local, r, speed = robot_frame(kept, movers, x, y, c, s, vx, vy)
    return kept, local, r, speed


@_jit
def _box_distance(u, w, half_length, half_width):
    """CurlnavPlanner._box_distance of one point."""
    du = abs(u) - half_length
    dw = abs(w) - half_width
    return math.hypot(max(du, 0.0), max(dw, 0.0)) + min(max(du, dw), 0.0)


@_jit
def fixed_contact(pts, r, v, omega, v_now, tau, ts, lag, a, b, half_length, half_width):
    """CurlnavPlanner._collides_fixed: over the roll-out (`rollout`) of the command (v, omega)
    at the moments `ts` (the last one its horizon), does a point of `pts` (ranges `r`) closer
    than 1 + max(|v|, |v_now|) horizon come inside the rectangle of half sides (a, b)? A point
    already inside it at the start counts only at a pose where it is closer to the footprint
    (half sides half_length, half_width; `_box_distance`) than it is now."""
    if pts.shape[0] == 0:
        return False
    bound = 1.0 + max(abs(v), abs(v_now)) * ts[ts.shape[0] - 1]
    px, py, th = rollout(v, omega, v_now, tau, ts, lag)
    cs = np.cos(th)
    sn = np.sin(th)
    for i in range(pts.shape[0]):
        if not r[i] < bound:
            continue
        x = pts[i, 0]
        y = pts[i, 1]
        already = abs(x) < a and abs(y) < b
        d0 = _box_distance(x, y, half_length, half_width) if already else 0.0
        for j in range(ts.shape[0]):
            dx = x - px[j]
            dy = y - py[j]
            u = cs[j] * dx + sn[j] * dy
            w = -sn[j] * dx + cs[j] * dy
            if abs(u) < a and abs(w) < b:
                if not already or _box_distance(u, w, half_length, half_width) < d0 - 1e-9:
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
    and the least clearance over all moments, capped at `cap` (>= need): `mover_clearance`'s
    row. At each moment a box of hits further from the footprint's centre than its half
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
    (`mover_clearance` (K, T) with `clear`): how many moments each stays clear (clear >= need)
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
    from `start`: the first that `_collides` lets through, each over the moments
    ts2[which[k]] (lags lag2[which[k]]): no mover's hit where it will be closer than `need`
    to the footprint (`_mover_scores`; no movers: none checked) and no fixed point met
    (`fixed_contact`, rectangle (a, b), footprint (hl, hw)); -1 when none is."""
    moved = [_moved(mover_pts, mover_vel, ts2[h]) for h in range(ts2.shape[0])]
    for k in range(start, vs.shape[0]):
        ts = ts2[which[k]]
        lag = lag2[which[k]]
        if mover_pts.shape[0]:
            mx, my, boxes = moved[which[k]]
            first, _ = _mover_scores(mx, my, boxes, vs[k], ws[k], v_now, tau, ts, lag, hl, hw, need, need)
            if first < ts.shape[0]:
                continue
        if not fixed_contact(pts, r, vs[k], ws[k], v_now, tau, ts, lag, a, b, hl, hw):
            return k
    return -1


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
    dense_field(p, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.3, 1.0, -1.0, 36.0)
    mover_clearance(p, p, v1, v1, 0.0, 0.1, v1, v1, 0.25, 0.2)
    side_clearance(p, v1, 1.0, 0.25, 0.2)
    phi = np.array([0.0, 0.1])
    far = np.zeros(2 + 2 * MAX_SIDE)
    pad = np.zeros(2 + 2 * MAX_SIDE)
    beam_offsets(p, v1, phi, 0.1, phi, phi)
    on_free_space(p, v1, 0.0, 0.0, 0.0, 0.0, 0.1, far, True, phi, phi, phi, pad, pad, 0.12, 30.0)
    on_free_space(p, v1, 0.0, 0.0, 0.0, 0.0, 0.1, far, False, phi, phi, phi, pad, pad, 0.12, 30.0)
    segments(p, np.zeros(1, dtype=np.bool_), 0.25)
    scan_arrays(phi, phi, np.zeros((2, 3)))
    scan_arrays(phi, phi, np.zeros((0, 3)))
    window_points(p, 20.0, 0, 0, 4)
    off = np.zeros((1, 2), dtype=np.int64)
    closed_cells(p, off, 2, 4, 0, 0, 0.05, 0.04, off, off)
    mem = np.zeros((1, 4))
    robot_frame(p, p, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    robot_frame(mem, p, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    remember_cells(p, 0.0, mem, 0.0, 0.0, 4.0, 3.0, 0.04)
    memory_frame(p, 0.0, mem, 4.0, 3.0, 0.04, p, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    fixed_contact(p, v1, 0.5, 0.5, 0.0, 0.1, v1, v1, 0.3, 0.3, 0.25, 0.2)
    mover_scores(p, p, v1, v1, 0.0, 0.1, v1, v1, 0.25, 0.2, 0.1, 0.5)
    ts2 = np.ones((2, 1))
    first_free(p, v1, p, p, v1, v1, np.zeros(1, dtype=np.int8), ts2, ts2, 0, 0.0, 0.1, 0.3, 0.3, 0.25, 0.2, 0.1)
    return time.perf_counter() - t0
