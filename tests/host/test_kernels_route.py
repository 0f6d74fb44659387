"""The local map's compiled route search (kernels.route_start / route_advance / route_waypoint
behind RouteSearch) against the plain Python A* it replaced, kept here as the reference: the
same cells opened per call, the same end and the same waypoint bit for bit, on random maps
(no route, the robot's cell closed, the goal inside the window and beyond it, budgets from 1
to unlimited); and kernels.py_hypot against Python's math.hypot, bit for bit."""

import heapq
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curlnav.planners import kernels as K
from curlnav.planners.localmap import LocalMap, RouteSearch

SQRT2 = math.sqrt(2.0)


class PythonSearch:
    """RouteSearch as it was in plain Python (lists and heapq), the reference."""

    EXIT = -2

    def __init__(self, lmap, closed, pose, goal, ahead):
        n, c = lmap.size, lmap.cell
        self.n, self.c, self.ahead = n, c, ahead
        self.origin = lmap.origin.copy()
        self.gx, self.gy = float(goal[0]), float(goal[1])
        si, sj = (int(v) for v in np.floor(np.asarray(pose[:2], dtype=float) / c) - self.origin)
        self.result = None
        self.opened = 0
        if not (0 <= si < n and 0 <= sj < n):
            self.result = (True, None)
            return
        w = self.w = n + 2
        padded = np.ones((w, w), dtype=bool)
        padded[1:-1, 1:-1] = closed
        self.closed = padded.ravel().tolist()
        self.ox, self.oy = (self.origin[0] + 0.5) * c, (self.origin[1] + 0.5) * c
        self.hx = [self.ox + i * c - self.gx for i in range(n)]
        self.hy = [self.oy + j * c - self.gy for j in range(n)]
        gi, gj = math.floor(self.gx / c) - self.origin[0], math.floor(self.gy / c) - self.origin[1]
        self.goal_inside = 0 <= gi < n and 0 <= gj < n
        self.goal_cell = (gi + 1) * w + gj + 1 if self.goal_inside else -1
        edge = np.zeros((w, w), dtype=bool)
        edge[1:-1, 1:-1] = True
        edge[2:-2, 2:-2] = False
        self.edge = edge.ravel().tolist()
        start = (si + 1) * w + sj + 1
        self.closed[start] = False
        self.best = [math.inf] * (w * w)
        self.came = [-1] * (w * w)
        self.best[start] = 0.0
        self.exit_best, self.exit_came = math.inf, -1
        self.frontier = [(math.hypot(self.hx[si], self.hy[sj]), 0.0, start)]
        d = c * SQRT2
        self.steps = [(w, c, 0, 0), (-w, c, 0, 0), (1, c, 0, 0), (-1, c, 0, 0),
                      (w + 1, d, w, 1), (w - 1, d, w, -1), (-w + 1, d, -w, 1), (-w - 1, d, -w, -1)]  # fmt: skip

    def advance(self, budget):
        if self.result is not None:
            return self.result
        w, closed, best, came, frontier = self.w, self.closed, self.best, self.came, self.frontier
        hx, hy, edge, steps = self.hx, self.hy, self.edge, self.steps
        opened = 0
        while frontier:
            if opened >= budget:
                self.opened += opened
                return False, None
            f, g, k = heapq.heappop(frontier)
            if k == self.EXIT or k == self.goal_cell:
                self.opened += opened
                self.result = (True, self._waypoint(k))
                return self.result
            if g > best[k]:
                continue
            opened += 1
            if not self.goal_inside and edge[k]:
                i, j = divmod(k, w)
                ge = g + math.hypot(hx[i - 1], hy[j - 1])
                if ge < self.exit_best:
                    self.exit_best, self.exit_came = ge, k
                    heapq.heappush(frontier, (ge, ge, self.EXIT))
            for dk, step, side_a, side_b in steps:
                m = k + dk
                if closed[m] or (side_a and (closed[k + side_a] or closed[k + side_b])):
                    continue
                ng = g + step
                if ng < best[m]:
                    best[m], came[m] = ng, k
                    a, b = divmod(m, w)
                    heapq.heappush(frontier, (ng + math.hypot(hx[a - 1], hy[b - 1]), ng, m))
        self.opened += opened
        self.result = (True, None)
        return self.result

    def _waypoint(self, end):
        w, c, came = self.w, self.c, self.came
        path = []
        k = self.exit_came if end == self.EXIT else end
        while k != -1:
            path.append(k)
            k = came[k]
        path.reverse()
        length, k = 0.0, path[0]
        for m in path[1:]:
            (i0, j0), (i1, j1) = divmod(k, w), divmod(m, w)
            length += c * math.hypot(i1 - i0, j1 - j0)
            k = m
            if length >= self.ahead:
                break
        i, j = divmod(k, w)
        return (np.stack([i - 1, j - 1], axis=-1) + self.origin + 0.5) * c


def same_bits(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def run_both(lmap, closed, pose, goal, ahead, budgets):
    """Both searches call by call with the same budgets (the last repeated until they end):
    the same done flags, cells opened and waypoints. Returns the number of calls."""
    fast = RouteSearch(lmap, closed, pose, goal, ahead)
    slow = PythonSearch(lmap, closed, pose, goal, ahead)
    calls = 0
    while True:
        budget = budgets[min(calls, len(budgets) - 1)]
        (d1, w1), (d2, w2) = fast.advance(budget), slow.advance(budget)
        calls += 1
        assert d1 == d2 and fast.opened == slow.opened, (calls, budget)
        assert same_bits(w1, w2), (w1, w2)
        if slow.result is None or not d1:  # the same queue (its f's bit for bit), ways and cells
            size = int(fast.ints[0])
            assert sorted(map(tuple, fast.heap[:size].tolist())) == sorted(slow.frontier)
            assert fast.best.tolist() == slow.best and fast.came.tolist() == slow.came
        if d1:
            # once ended, the answer stays
            d3, w3 = fast.advance(budget)
            assert d3 and same_bits(w3, w1)
            return calls, w1
        assert calls < 100_000


def random_map(rng, n, density, c=0.05):
    lmap = SimpleNamespace(size=n, cell=c, origin=rng.integers(-200, 200, 2))
    closed = rng.random((n, n)) < density
    return lmap, closed


def cell_point(rng, lmap, i, j):
    c = lmap.cell
    return np.array([(lmap.origin[0] + i + rng.random()) * c, (lmap.origin[1] + j + rng.random()) * c, 0.0])


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(8, 40),
    density=st.sampled_from([0.0, 0.1, 0.3, 0.45, 0.6]),
    goal_inside=st.booleans(),
    budgets=st.lists(st.sampled_from([1, 2, 7, 25, 400, math.inf, 3.5]), min_size=1, max_size=4),
    ahead=st.sampled_from([0.0, 0.05, 0.3, 1.2, 100.0]),
)
def test_the_compiled_search_opens_the_cells_of_the_python_search_and_ends_on_its_waypoint(
    seed, n, density, goal_inside, budgets, ahead
):
    rng = np.random.default_rng(seed)
    lmap, closed = random_map(rng, n, density)
    pose = cell_point(rng, lmap, *rng.integers(0, n, 2))
    if goal_inside:
        goal = cell_point(rng, lmap, *rng.integers(0, n, 2))
    else:  # beyond the window: reached through its edge
        side = rng.integers(0, 4)
        far = rng.uniform(0.5, 5.0) + n * lmap.cell
        centre = (lmap.origin + n / 2) * lmap.cell
        along = rng.uniform(-1, 1) * n * lmap.cell
        goal = centre + (np.array([far, along]) if side < 2 else np.array([along, far])) * (1 if side % 2 else -1)
    run_both(lmap, closed, pose, goal, ahead, budgets)


def test_no_route_a_closed_start_budget_one_and_a_robot_outside_the_window():
    rng = np.random.default_rng(3)
    lmap = SimpleNamespace(size=30, cell=0.05, origin=np.array([-15, -15]))
    closed = np.zeros((30, 30), dtype=bool)
    closed[10:20, 10] = closed[10:20, 19] = closed[10, 10:20] = closed[19, 10:20] = True  # a closed box
    inside, outside = cell_point(rng, lmap, 15, 15), cell_point(rng, lmap, 2, 2)
    for goal in (outside[:2], np.array([5.0, 5.0])):  # in the window and beyond it
        calls, wp = run_both(lmap, closed, inside, goal, 1.2, [1])
        assert wp is None and calls > 60  # every cell of the box opened, one per call
        calls, wp = run_both(lmap, closed, outside, goal, 1.2, [1])
        assert wp is not None
    # the robot's own cell closed: the search starts from it all the same
    closed[15, 15] = True
    calls, wp = run_both(lmap, closed, inside, inside[:2] + 0.1, 1.2, [math.inf])
    assert wp is not None and calls == 1
    # the robot outside the window: no route at once, nothing opened
    far = np.array([10.0, 10.0, 0.0])
    search = RouteSearch(lmap, closed, far, (0.0, 0.0), 1.2)
    assert search.advance(400) == (True, None) and search.opened == 0


def test_the_local_maps_route_is_the_python_searchs_on_a_scanned_world():
    """The whole route (LocalMap.route, budget unlimited and 400 a call) on a map built from
    hits, against the Python search on the same closed cells."""
    rng = np.random.default_rng(11)
    m = LocalMap(radius=0.245)
    hits = rng.uniform(-4, 4, (3000, 2))
    hits = hits[np.hypot(hits[:, 0], hits[:, 1]) > 0.6]
    pose = np.array([0.02, -0.01, 0.0])
    m.update(0.0, pose, hits)
    for goal in ((3.0, 2.5), (9.0, -7.0), (0.3, 0.2)):
        closed = m.closed(0.1, pose)
        for budgets in ([math.inf], [400]):
            run_both(m, closed, pose, goal, 1.2, budgets)


def test_the_heap_pops_in_heapqs_order_with_ties():
    """Equal f's pop by g, then by cell, as heapq's tuples: A* is run on an open map where
    many cells tie, and the searches agree (above); here the heap helpers directly."""
    rng = np.random.default_rng(5)
    entries = [(float(rng.integers(0, 4)), float(rng.integers(0, 4)), float(k)) for k in rng.permutation(500)]
    heap = np.empty((1, 3))
    size = 0
    for e in entries:
        heap = K._heap_push(heap, size, *e)
        size += 1
    out = []
    while size:
        K._heap_pop(heap, size)
        size -= 1
        out.append(tuple(heap[size]))
    assert out == sorted(entries)


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False),
    y=st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False),
)
def test_py_hypot_is_pythons_hypot(x, y):
    assert K.py_hypot(x, y) == math.hypot(x, y)


def test_py_hypot_is_pythons_hypot_where_the_c_librarys_is_not():
    rng = np.random.default_rng(2)
    legs = rng.uniform(-13.0, 13.0, (20000, 2))
    ours = np.array([K.py_hypot(a, b) for a, b in legs.tolist()])
    python = np.array([math.hypot(a, b) for a, b in legs.tolist()])
    assert np.array_equal(ours, python)
    assert (np.hypot(legs[:, 0], legs[:, 1]) != python).sum() > 20  # np.hypot (the C library's) differs
    for a, b in ((0.0, 0.0), (0.0, -3.0), (math.inf, 1.0), (1.0, -math.inf), (1.0, 1.0)):
        assert K.py_hypot(a, b) == math.hypot(a, b)
    assert math.isnan(K.py_hypot(math.nan, 1.0))


@pytest.mark.parametrize("n", [8, 64])
def test_waypoint_of_a_one_cell_way_is_the_robots_cell(n):
    rng = np.random.default_rng(n)
    lmap = SimpleNamespace(size=n, cell=0.05, origin=np.array([3, -7]))
    closed = np.zeros((n, n), dtype=bool)
    pose = cell_point(rng, lmap, 4, 5)
    calls, wp = run_both(lmap, closed, pose, pose[:2], 1.2, [1])
    assert same_bits(wp, (np.array([4, 5]) + lmap.origin + 0.5) * 0.05)
