"""The planner's memory (kernels.remember_cells) against a numpy version of its rule, and
local_view's free distances (its branch-free runs and block lowering) against corridor_free's
and numpy's arcs, on random inputs and the edge cases: no hits, no memory, all of it aged, a
scan in one cell, points on the radius, points close by (runs longer than a block, the plain
test), runs that wrap round the grid, grids of other sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curlnav.planners import kernels as K

FAST = settings(max_examples=80, deadline=None)
CELL, RADIUS, MEMORY_TIME = 0.04, 3.0, 4.0
NO_MEMORY = np.empty((0, 4))
HL, HW = 0.254, 0.215
GEO = np.array([HW + 0.06, HL + 0.06, math.hypot(HW + 0.06, HL), math.hypot(4.0 + HL + 0.06, HW + 0.06)])


def remember_np(hits, now, mem, x0, y0, memory_time=MEMORY_TIME, radius=RADIUS, cell=CELL):
    """The rule in numpy: the new hits within the radius, the first in each cell (in the scan's
    order), then the memory's points younger than memory_time, within the radius and in no cell
    a new hit took (in the memory's order)."""
    hits = hits.reshape(-1, 2)
    new = np.empty((0, 4))
    if now > now - memory_time:
        near = hits[np.hypot(hits[:, 0] - x0, hits[:, 1] - y0) < radius]
        keys = np.floor(near[:, 0] / cell).astype(np.int64) * 1_000_003 + np.floor(near[:, 1] / cell).astype(np.int64)
        _, first = np.unique(keys, return_index=True)
        first = np.sort(first)
        new = np.column_stack([near[first], np.full(len(first), now), keys[first].astype(float)])
    old = mem[(mem[:, 2] > now - memory_time) & (np.hypot(mem[:, 0] - x0, mem[:, 1] - y0) < radius)]
    old = old[~np.isin(old[:, 3].astype(np.int64), new[:, 3].astype(np.int64))]
    return np.concatenate([new, old])


def a_memory(rng, n, spread=3.5, times=(0.0, 6.0)):
    """A memory as remember_cells leaves it (one point per cell), seen at random times."""
    pts = rng.uniform(-spread, spread, (n, 2))
    mem = K.remember_cells(pts, 0.0, NO_MEMORY, 0.0, 0.0, 100.0, 100.0, CELL)
    mem[:, 2] = rng.uniform(*times, len(mem))
    return mem


def a_scan(rng, n, x0, y0):
    """Hits as a LIDAR returns them: runs of neighbours along walls (several in one cell), with
    some far beyond the radius."""
    start = rng.uniform(-4.0, 4.0, (n // 8 + 1, 2))
    steps = rng.normal(0.0, 0.02, (n, 2))
    walls = np.repeat(start, 8, axis=0)[:n] + np.cumsum(steps, axis=0) * 0.3
    return walls + (x0, y0)


@FAST
@given(st.integers(0, 2**31), st.integers(0, 700), st.integers(0, 700), st.floats(1.0, 10.0))
def test_remember_cells_is_the_numpy_rule(seed, n_hits, n_mem, now):
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(-1.0, 1.0, 2)
    mem = a_memory(rng, n_mem)
    hits = a_scan(rng, n_hits, x0, y0)
    if len(mem) and n_hits:  # some hits in the memory's cells (the new point wins), out of order
        k = rng.integers(0, len(mem), n_hits // 3)
        hits[rng.integers(0, n_hits, len(k))] = mem[k, :2] + 0.001
    got = K.remember_cells(hits, now, mem, x0, y0, MEMORY_TIME, RADIUS, CELL)
    np.testing.assert_array_equal(got, remember_np(hits, now, mem, x0, y0))
    assert len(np.unique(got[:, 3])) == len(got)


def test_remember_cells_edge_cases():
    rng = np.random.default_rng(3)
    e2 = np.empty((0, 2))
    mem = a_memory(rng, 300, times=(7.0, 9.0))
    hits = a_scan(rng, 200, 0.0, 0.0)
    for h, m, now in ((e2, NO_MEMORY, 9.0), (e2, mem, 9.0), (hits, NO_MEMORY, 9.0), (hits, mem, 9.0)):
        np.testing.assert_array_equal(
            K.remember_cells(h, now, m, 0.0, 0.0, 4.0, 3.0, CELL), remember_np(h, now, m, 0, 0)
        )
    # all of the memory aged: only the new points
    got = K.remember_cells(hits, 20.0, mem, 0.0, 0.0, 4.0, 3.0, CELL)
    assert (got[:, 2] == 20.0).all()
    np.testing.assert_array_equal(got, remember_np(hits, 20.0, mem, 0, 0))
    # a scan in one cell, twice (with the memory's point there): one new point, the first
    one = np.full((720, 2), 0.013)
    one[0] = 0.011
    one[400] = 0.012
    old = np.array([[0.02, 0.02, 8.0, 0.0], [1.0, 1.0, 8.0, 25 * 1_000_003 + 25.0]])
    got = K.remember_cells(one, 9.0, old, 0.0, 0.0, 4.0, 3.0, CELL)
    np.testing.assert_array_equal(got, [[0.011, 0.011, 9.0, 0.0], old[1]])
    # points on the radius itself (the squares' sum cannot tell; hypot decides), new and old
    phi = rng.uniform(0, 2 * math.pi, 64)
    ring = np.column_stack([3.0 * np.cos(phi), 3.0 * np.sin(phi)]) + (0.3, -0.2)
    ring[::2] = np.nextafter(ring[::2], 0.0)
    ring_mem = K.remember_cells(ring, 1.0, NO_MEMORY, 0.0, 0.0, 100.0, 100.0, CELL)
    for h, m in ((ring, NO_MEMORY), (e2, ring_mem), (ring[::3], ring_mem)):
        got = K.remember_cells(h, 2.0, m, 0.3, -0.2, 4.0, 3.0, CELL)
        np.testing.assert_array_equal(got, remember_np(h, 2.0, m, 0.3, -0.2))
    assert 0 < len(K.remember_cells(ring, 2.0, NO_MEMORY, 0.3, -0.2, 4.0, 3.0, CELL)) < len(ring)
    # cells on both sides of zero, far from the origin too
    for x0 in (0.0, -5000.0, 1e6):
        h = a_scan(rng, 300, x0, 0.5 - x0 / 2)
        got = K.remember_cells(h, 1.0, NO_MEMORY, x0, 0.5 - x0 / 2, 4.0, 3.0, CELL)
        np.testing.assert_array_equal(got, remember_np(h, 1.0, NO_MEMORY, x0, 0.5 - x0 / 2))


def view(hits, mem, movers, x, y, heading, cos_k, sin_k, geo=GEO):
    c, s = math.cos(heading), math.sin(heading)
    e = np.empty((0, 2))
    return K.local_view(hits, 5.0, mem, 4.0, 3.0, CELL, movers, e, x, y, c, s, 0.0, 0.0, geo, HL, 4.0, cos_k, sin_k)


def grid(n):
    g = -math.pi + (2 * math.pi / n) * np.arange(n)
    return np.cos(g), np.sin(g)


def corridor_np(local, geo, cos_k, sin_k):
    """The grid from numpy's arcs (CurlnavPlanner._free_distance as it was)."""
    r = np.hypot(local[:, 0], local[:, 1])
    rel = np.arctan2(local[:, 1], local[:, 0]) + math.pi
    half = np.arcsin(geo[0] / np.maximum(r, geo[0]))
    return K.free_distance(local, r, rel, half, geo[2], geo[3], geo[0], geo[1], HL, 4.0, cos_k, sin_k)


@FAST
@given(st.integers(0, 2**31), st.sampled_from([120, 120, 7, 4, 33, 240]), st.integers(0, 400), st.integers(0, 30))
def test_local_view_free_distances_are_corridor_frees(seed, n_grid, n_far, n_near):
    """Points at every range: within r_close (the plain test), close by (runs longer than a
    block of headings), far (short runs), beyond r_far (none), all round the robot (runs that
    wrap round the grid's end behind it)."""
    rng = np.random.default_rng(seed)
    cos_k, sin_k = grid(n_grid)
    x, y, heading = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-4, 4)
    ranges = np.concatenate([rng.uniform(0.0, 3.0, n_far), rng.uniform(0.0, 1.0, n_near)])
    bearing = rng.uniform(-math.pi, math.pi, len(ranges))
    hits = np.column_stack([x + ranges * np.cos(bearing), y + ranges * np.sin(bearing)])
    movers = np.column_stack([x + rng.uniform(-5, 5, 6), y + rng.uniform(-5, 5, 6)])  # beyond r_far too
    kept, local, r, _, free, exact, _ = view(hits, NO_MEMORY, movers, x, y, heading, cos_k, sin_k)
    if not exact:  # a point within 1e-9 m of a corridor's edge (random: never)
        pytest.skip("a point on a corridor's edge")
    want, ok = K.corridor_free(local, r, -math.pi, GEO[0], GEO[1], GEO[2], GEO[3], HL, 4.0, cos_k, sin_k)
    assert ok
    np.testing.assert_array_equal(free, want)
    np.testing.assert_array_equal(free, corridor_np(local, GEO, cos_k, sin_k))


def test_local_view_runs_longer_than_a_block_and_wrapping():
    cos_k, sin_k = grid(120)
    e = np.empty((0, 2))
    # one point 0.45 m behind-left: its run is ~38 headings and wraps round the grid's end
    for bearing in (math.pi - 0.05, -math.pi + 0.05, math.pi, 0.5 * math.pi):
        p = np.array([[0.45 * math.cos(bearing), 0.45 * math.sin(bearing)]])
        *_, free, exact, _ = view(e, NO_MEMORY, p, 0.0, 0.0, 0.0, cos_k, sin_k)
        assert exact
        want, _ = K.corridor_free(p, np.hypot(p[:, 0], p[:, 1]), -math.pi, *GEO[:2], *GEO[2:], HL, 4.0, cos_k, sin_k)
        np.testing.assert_array_equal(free, want)
        assert (free < 4.0).sum() > K.RUN_BLOCK
    # nothing at all, and a point on the robot (every heading blocked)
    assert (view(e, NO_MEMORY, e, 0.0, 0.0, 0.0, cos_k, sin_k)[4] == 4.0).all()
    assert (view(e, NO_MEMORY, np.array([[0.05, 0.0]]), 0.0, 0.0, 0.0, cos_k, sin_k)[4] == 0.0).all()


def test_local_view_keeps_the_memory_of_remember_cells():
    rng = np.random.default_rng(5)
    cos_k, sin_k = grid(120)
    mem = a_memory(rng, 600, times=(1.5, 5.0))
    hits = a_scan(rng, 700, 0.2, -0.1)
    kept, local, *_ = view(hits, mem, np.empty((0, 2)), 0.2, -0.1, 0.3, cos_k, sin_k)
    np.testing.assert_array_equal(kept, remember_np(hits, 5.0, mem, 0.2, -0.1))
    assert len(local) == len(kept)
