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

import heapq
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
        first = kernels.window_points(pts, f / c, i0, j0, f * n)
        self.points = pts[first]
        self.fine_ij = np.floor(self.points * (f / c)).astype(np.int64)
        self.fine_ij -= f * self.origin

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
    queue go the same way)."""

    EXIT = -2  # the goal beyond the window, one straight step from any edge cell

    def __init__(self, lmap: LocalMap, closed: np.ndarray, pose, goal, ahead: float):
        n, c = lmap.size, lmap.cell
        self.map, self.n, self.c, self.ahead = lmap, n, c, ahead
        self.origin = lmap.origin.copy()
        self.gx, self.gy = float(goal[0]), float(goal[1])
        si, sj = (int(v) for v in np.floor(np.asarray(pose[:2], dtype=float) / c) - self.origin)
        self.result: tuple[bool, np.ndarray | None] | None = None
        self.opened = 0  # cells opened so far
        if not (0 <= si < n and 0 <= sj < n):
            self.result = (True, None)
            return
        w = self.w = n + 2
        padded = np.ones((w, w), dtype=bool)
        padded[1:-1, 1:-1] = closed
        self.closed = padded.ravel().tolist()
        self.ox, self.oy = (self.origin[0] + 0.5) * c, (self.origin[1] + 0.5) * c
        # A*'s heuristic, the straight line to the goal, from its two legs per row and column
        self.hx = [self.ox + i * c - self.gx for i in range(n)]
        self.hy = [self.oy + j * c - self.gy for j in range(n)]
        gi, gj = math.floor(self.gx / c) - self.origin[0], math.floor(self.gy / c) - self.origin[1]
        self.goal_inside = 0 <= gi < n and 0 <= gj < n
        self.goal_cell = (gi + 1) * w + gj + 1 if self.goal_inside else -1
        # the cells on the window's edge (an exit towards a goal beyond it)
        edge = np.zeros((w, w), dtype=bool)
        edge[1:-1, 1:-1] = True
        edge[2:-2, 2:-2] = False
        self.edge = edge.ravel().tolist()
        start = (si + 1) * w + sj + 1
        # The robot's own cell may be closed (it stands close to something): start from it
        # all the same, it is where the robot is.
        self.closed[start] = False
        self.best = [math.inf] * (w * w)
        self.came = [-1] * (w * w)
        self.best[start] = 0.0
        self.exit_best, self.exit_came = math.inf, -1
        self.frontier = [(self._h(si, sj), 0.0, start)]
        d = c * SQRT2
        # (step in the numbering, its length, the two side cells a diagonal must not cut between)
        self.steps = [
            (w, c, 0, 0),
            (-w, c, 0, 0),
            (1, c, 0, 0),
            (-1, c, 0, 0),
            (w + 1, d, w, 1),
            (w - 1, d, w, -1),
            (-w + 1, d, -w, 1),
            (-w - 1, d, -w, -1),
        ]

    def _h(self, i: int, j: int) -> float:  # A*'s heuristic: the straight line to the goal
        return math.hypot(self.hx[i], self.hy[j])

    def advance(self, budget: float) -> tuple[bool, np.ndarray | None]:
        if self.result is not None:
            return self.result
        w, closed, best, came, frontier = self.w, self.closed, self.best, self.came, self.frontier
        hx, hy, edge, steps = self.hx, self.hy, self.edge, self.steps
        hypot, push, pop = math.hypot, heapq.heappush, heapq.heappop
        EXIT, goal_cell, exits = self.EXIT, self.goal_cell, not self.goal_inside
        opened = 0
        while frontier:
            if opened >= budget:
                self.opened += opened
                return False, None
            f, g, k = pop(frontier)
            if k == EXIT or k == goal_cell:
                self.opened += opened
                self.result = (True, self._waypoint(k))
                return self.result
            if g > best[k]:
                continue
            opened += 1
            if exits and edge[k]:
                i, j = divmod(k, w)
                ge = g + hypot(hx[i - 1], hy[j - 1])
                if ge < self.exit_best:
                    self.exit_best, self.exit_came = ge, k
                    push(frontier, (ge, ge, EXIT))
            for dk, step, side_a, side_b in steps:
                m = k + dk
                if closed[m] or (side_a and (closed[k + side_a] or closed[k + side_b])):
                    continue  # no corner cutting between two closed cells
                ng = g + step
                if ng < best[m]:
                    best[m], came[m] = ng, k
                    a, b = divmod(m, w)
                    push(frontier, (ng + hypot(hx[a - 1], hy[b - 1]), ng, m))
        self.opened += opened
        self.result = (True, None)
        return self.result

    def _waypoint(self, end: int) -> np.ndarray:
        w, c, came = self.w, self.c, self.came
        path = []
        k = self.exit_came if end == self.EXIT else end
        while k != -1:
            path.append(k)
            k = came[k]
        path.reverse()  # from the robot's cell on
        length, k = 0.0, path[0]
        for m in path[1:]:
            (i0, j0), (i1, j1) = divmod(k, w), divmod(m, w)
            length += c * math.hypot(i1 - i0, j1 - j0)
            k = m
            if length >= self.ahead:
                break
        i, j = divmod(k, w)
        return (np.stack([i - 1, j - 1], axis=-1) + self.origin + 0.5) * c
