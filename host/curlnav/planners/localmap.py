"""A short-lived local map for the `curlnav` planner: where the LIDAR saw something lately, and
the way from the robot towards the goal that it leaves open.

The planner's cycle only appends each scan's hits to the memory, which forgets them after
`memory_s`: what the planner knows is what it saw in the last seconds, not a survey. When a
route is wanted, the map is built: a square window of cells centred on the robot, the hits on a
2.5 cm grid, each of its cells keeping the newest hit that fell into it (where it was).
A route is a grid search from the robot to the goal over the cells the robot's centre may
occupy. A cell is closed only when the whole cell lies within `radius` of one remembered hit
(its centre within `radius` minus the cell's half diagonal of the hit's own position, not its
cell's): a passage that leaves the robot's centre `radius` free somewhere across it keeps a
chain of open cells whatever the cells' alignment, and a gap narrower than twice (`radius` minus
the half diagonal) stays shut. The finer the cells, the closer that is to the exact clearance.
Cells never seen count as open, and the goal, when it lies beyond the window, is reached
through the window's edge at the straight-line distance from there: the route explores what the
map does not know. The search is A*, bounded by the window's size.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from curlnav.planners import kernels

SQRT2 = math.sqrt(2.0)
FINE_CELL = 0.025  # m: hits are kept one per cell of this grid (a whole fraction of the route's)


class LocalMap:
    def __init__(self, cell: float = 0.05, size: int = 256, memory_s: float = 30.0, radius: float = 0.245):
        if not (cell > 0 and size >= 8 and memory_s > 0 and radius > cell * SQRT2 / 2):
            raise ValueError(
                f"local map: cell, size and memory must be positive and radius more than the "
                f"cell's half diagonal, got {cell!r}, {size!r}, {memory_s!r}, {radius!r}"
            )
        self.cell, self.size, self.memory_s, self.radius = float(cell), int(size), memory_s, radius
        # A cell is closed when its centre is within `reach` of a hit: then every point of it
        # is within `radius` of that hit.
        self.reach = radius - cell * SQRT2 / 2
        self.fine = max(1, round(cell / FINE_CELL))  # fine cells per route cell
        # The cells a hit can close, relative to its own: a point in cell (0, 0) is at least
        # (|di| - 1/2) cells from the centre of cell di.
        k = int(math.ceil(self.reach / cell)) + 1
        ox, oy = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        gap = np.hypot(np.maximum(np.abs(ox) - 0.5, 0), np.maximum(np.abs(oy) - 0.5, 0))
        keep = gap * cell < self.reach
        self._offsets = np.column_stack([ox[keep], oy[keep]])
        # Offsets whose whole cell is within `reach` of every point of cell (0, 0) (the far
        # corner at (|di| + 1/2) cells, with a margin for rounding): closed by any hit in it.
        worst = np.hypot(np.abs(ox) + 0.5, np.abs(oy) + 0.5) * cell
        inner = keep & (worst < self.reach - 1e-9)
        self._inner_offsets = np.ascontiguousarray(np.column_stack([ox[inner], oy[inner]]), dtype=np.int64)
        # window_points' scratch: per fine cell of the window, its newest point (-1: none)
        self._first = np.full((self.fine * self.size) ** 2, -1, dtype=np.int32)
        self._ring = np.ascontiguousarray(np.column_stack([ox[keep & ~inner], oy[keep & ~inner]]), dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        # (i, j) of the window's first cell on the world grid of cells (set by each closed())
        self.origin = np.zeros(2, dtype=int)
        self.scans: deque = deque()  # (time, hits) of the last memory_s seconds, oldest first

    # -- memory -------------------------------------------------------------------------------

    def update(self, t: float, pose, hits: np.ndarray) -> None:
        """Remember this scan's hits (world frame) at time `t`. A cycle only appends: the map
        is built when a route is searched."""
        self.scans.append((t, hits))
        while self.scans and self.scans[0][0] <= t - self.memory_s:
            self.scans.popleft()

    def _window(self, t: float, pose) -> None:
        """Centre the window on `pose` and keep, per fine cell, the newest remembered hit."""
        n, c = self.size, self.cell
        self.origin = np.floor(np.asarray(pose[:2], dtype=float) / c).astype(int) - n // 2
        recent = [h for ts, h in reversed(self.scans) if ts > t - self.memory_s and len(h)]
        if not recent:
            self.points = np.empty((0, 2))
            self.fine_ij = np.empty((0, 2), dtype=np.int64)
            return
        pts = np.ascontiguousarray(np.concatenate(recent), dtype=float)  # newest first
        f = self.fine
        # The first (newest) point of each fine cell of the window, the cells in key order.
        i0, j0 = (int(v) for v in f * self.origin)
        self.points, self.fine_ij = kernels.window_points(pts, f / c, i0, j0, f * n, self._first)

    def centre(self, i, j) -> np.ndarray:
        return (np.stack([i, j], axis=-1) + self.origin + 0.5) * self.cell

    def closed(self, t: float, pose) -> np.ndarray:
        """(size, size) bool: the cells of the window round `pose` that the robot's centre
        may not occupy."""
        n = self.size
        self._window(t, pose)
        out = np.zeros((n, n), dtype=bool)
        if len(self.points) == 0:
            return out
        # The inner offsets close their cell whatever the point's place in its own cell (once
        # per occupied cell); the others take the exact test.
        return kernels.closed_cells(
            self.points, self.fine_ij, self.fine, n, int(self.origin[0]), int(self.origin[1]),
            self.cell, self.reach**2, self._inner_offsets, self._ring,
        )  # fmt: skip

    # -- route ----------------------------------------------------------------------------------

    def route(self, t: float, pose, goal, ahead: float = 1.2) -> np.ndarray | None:
        """The point `ahead` metres along the shortest 8-connected way from the robot's cell to
        the goal through open cells (a goal beyond the window is reached from the window's
        edge, straight), or None when there is none. A* with the straight-line distance as
        its estimate: usually it opens a few hundred cells, at worst each reachable one once.
        The whole search at once; `search` is the same search a few cells per call."""
        search = self.search(t, pose, goal, ahead)
        while True:
            done, waypoint = search.advance(math.inf)
            if done:
                return waypoint

    def search(self, t: float, pose, goal, ahead: float = 1.2) -> RouteSearch:
        """The route search of `route` on the map as it is now, to be run by `advance(budget)`
        calls that each open at most `budget` cells (the planner's cycle stays bounded)."""
        return RouteSearch(self, self.closed(t, pose), pose, goal, ahead)


class RouteSearch:
    """One A* search of a LocalMap's window, resumable: `advance(budget)` opens at most `budget`
    cells and returns (True, waypoint or None) once the search has ended, (False, None) before.

    The cells are numbered on the window with a border of closed cells round it, (i + 1) (n + 2)
    + (j + 1): a step never leaves the grid, and the numbers keep the (i, j) order (ties in the
    queue go the same way). The search's state lives in arrays (closed cells, best ways, the
    cells they came from, the queue as a binary heap of (f, g, cell) in heapq's order) that the
    compiled loop of kernels.route_advance works on; the heuristic is Python's math.hypot, bit
    for bit (kernels.py_hypot), so that ties break as they would in plain Python."""

    EXIT = kernels.ROUTE_EXIT  # the goal beyond the window, one straight step from any edge cell
    NO_LIMIT = 1 << 62  # a budget of math.inf: no limit

    def __init__(self, lmap: LocalMap, closed: np.ndarray, pose, goal, ahead: float):
        n, c = lmap.size, lmap.cell
        self.map, self.n, self.c, self.ahead = lmap, n, c, float(ahead)
        self.o0, self.o1 = int(lmap.origin[0]), int(lmap.origin[1])
        self.origin = lmap.origin.copy()
        self.gx, self.gy = float(goal[0]), float(goal[1])
        si, sj = math.floor(float(pose[0]) / c) - self.o0, math.floor(float(pose[1]) / c) - self.o1
        self.result: tuple[bool, np.ndarray | None] | None = None
        if not (0 <= si < n and 0 <= sj < n):
            self.ints = np.zeros(3, dtype=np.int64)  # nothing opened
            self.result = (True, None)
            return
        w = self.w = n + 2
        self.ox, self.oy = (self.o0 + 0.5) * c, (self.o1 + 0.5) * c
        gi, gj = math.floor(self.gx / c) - self.o0, math.floor(self.gy / c) - self.o1
        self.goal_inside = 0 <= gi < n and 0 <= gj < n
        self.goal_cell = (gi + 1) * w + gj + 1 if self.goal_inside else -1
        # The robot's own cell may be closed (it stands close to something): the search starts
        # from it all the same, it is where the robot is. A*'s heuristic, the straight line to
        # the goal, from its two legs per row (hx) and column (hy).
        (self.closed, self.best, self.came, self.hx, self.hy, self.heap, self.ints, self.exit_best) = (
            kernels.route_start(closed, si, sj, self.ox, self.oy, c, self.gx, self.gy)
        )

    @property
    def opened(self) -> int:
        """Cells opened so far."""
        return int(self.ints[2])

    def advance(self, budget: float) -> tuple[bool, np.ndarray | None]:
        if self.result is not None:
            return self.result
        limit = math.ceil(budget) if budget < self.NO_LIMIT else self.NO_LIMIT
        status, end, self.heap = kernels.route_advance(
            limit, self.closed, self.best, self.came, self.heap, self.ints, self.exit_best,
            self.hx, self.hy, self.goal_cell, not self.goal_inside, self.c,
        )  # fmt: skip
        if status == 0:
            return False, None
        self.result = (True, self._waypoint(end) if status == 1 else None)
        return self.result

    def _waypoint(self, end: int) -> np.ndarray:
        """The centre of the cell `ahead` metres along the way found to `end` (the goal's cell,
        or EXIT: the edge cell the exit came from)."""
        k = int(self.ints[1]) if end == self.EXIT else end
        return kernels.route_waypoint(self.came, k, self.w, self.c, self.ahead, self.o0, self.o1)
