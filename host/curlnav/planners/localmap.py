"""A short-lived local map for the `curlnav` planner: where the LIDAR saw something lately, and
the way from the robot towards the goal that it leaves open.

The planner's cycle only appends each scan's hits to the memory, which forgets them after
`memory_s`: what the planner knows is what it saw in the last seconds, not a survey. When a
route is wanted, the map is built: a square window of cells centred on the robot, the hits on a
grid four times as fine, each fine cell keeping the newest hit that fell into it (where it was). A route is a grid search from the robot to the goal over
the cells the robot's centre may occupy: a cell is closed when a remembered hit lies within
`radius` of its centre (the hit's own position, not its cell's, so a gap narrower than the
robot stays shut whatever the cells' alignment). Cells never seen count as open, and the goal,
when it lies beyond the window, is reached through the window's edge at the straight-line
distance from there: the route explores what the map does not know. The search is A*, bounded
by the window's size.
"""

from __future__ import annotations

import heapq
import math
from collections import deque

import numpy as np

SQRT2 = math.sqrt(2.0)
FINE = 4  # hits are kept on a grid this many times finer than the route's


class LocalMap:
    def __init__(self, cell: float = 0.1, size: int = 128, memory_s: float = 30.0, radius: float = 0.245):
        if not (cell > 0 and size >= 8 and memory_s > 0 and radius > 0):
            raise ValueError(
                f"local map: cell, size, memory and radius must be positive, got "
                f"{cell!r}, {size!r}, {memory_s!r}, {radius!r}"
            )
        self.cell, self.size, self.memory_s, self.radius = float(cell), int(size), memory_s, radius
        # The cells a hit can close, relative to its own: a point in cell (0, 0) is at least
        # (|di| - 1/2) cells from the centre of cell di.
        k = int(math.ceil(radius / cell)) + 1
        ox, oy = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        gap = np.hypot(np.maximum(np.abs(ox) - 0.5, 0), np.maximum(np.abs(oy) - 0.5, 0))
        keep = gap * cell < radius
        self._offsets = np.column_stack([ox[keep], oy[keep]])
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
            self.fine = np.empty((0, 2), dtype=np.int64)
            return
        pts = np.concatenate(recent)  # newest first
        ij = np.floor(pts * (FINE / c)).astype(np.int64) - FINE * self.origin
        ok = np.all((ij >= 0) & (ij < FINE * n), axis=1)
        pts, ij = pts[ok], ij[ok]
        _, first = np.unique(ij[:, 0] * (FINE * n) + ij[:, 1], return_index=True)
        self.points, self.fine = pts[first], ij[first]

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
        fi, fj = self.fine[:, 0], self.fine[:, 1]
        px, py = self.points[:, 0], self.points[:, 1]
        ci = fi[:, None] // FINE + self._offsets[None, :, 0]
        cj = fj[:, None] // FINE + self._offsets[None, :, 1]
        cx = (ci + self.origin[0] + 0.5) * self.cell
        cy = (cj + self.origin[1] + 0.5) * self.cell
        near = (cx - px[:, None]) ** 2 + (cy - py[:, None]) ** 2 < self.radius**2
        near &= (ci >= 0) & (ci < n) & (cj >= 0) & (cj < n)
        out[ci[near], cj[near]] = True
        return out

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
    cells and returns (True, waypoint or None) once the search has ended, (False, None) before."""

    def __init__(self, lmap: LocalMap, closed: np.ndarray, pose, goal, ahead: float):
        n, c = lmap.size, lmap.cell
        self.map, self.n, self.c, self.ahead = lmap, n, c, ahead
        self.origin = lmap.origin.copy()
        self.closed = closed.ravel().tolist()
        self.gx, self.gy = float(goal[0]), float(goal[1])
        si, sj = (int(v) for v in np.floor(np.asarray(pose[:2], dtype=float) / c) - self.origin)
        self.result: tuple[bool, np.ndarray | None] | None = None
        if not (0 <= si < n and 0 <= sj < n):
            self.result = (True, None)
            return
        self.ox, self.oy = (self.origin[0] + 0.5) * c, (self.origin[1] + 0.5) * c
        gi, gj = math.floor(self.gx / c) - self.origin[0], math.floor(self.gy / c) - self.origin[1]
        self.goal_inside = 0 <= gi < n and 0 <= gj < n
        self.goal_cell = gi * n + gj if self.goal_inside else -1
        start = si * n + sj
        # The robot's own cell may be closed (it stands close to something): start from it
        # all the same, it is where the robot is.
        self.closed[start] = False
        self.best = {start: 0.0}
        self.came = {start: -1}
        self.frontier = [(self._h(si, sj), 0.0, start)]
        self.steps = [
            (1, 0, c),
            (-1, 0, c),
            (0, 1, c),
            (0, -1, c),
            (1, 1, c * SQRT2),
            (1, -1, c * SQRT2),
            (-1, 1, c * SQRT2),
            (-1, -1, c * SQRT2),
        ]
        self.opened = 0  # cells opened so far

    def _h(self, i: int, j: int) -> float:  # A*'s heuristic: the straight line to the goal
        return math.hypot(self.ox + i * self.c - self.gx, self.oy + j * self.c - self.gy)

    def advance(self, budget: float) -> tuple[bool, np.ndarray | None]:
        if self.result is not None:
            return self.result
        n, closed, best, came, frontier = self.n, self.closed, self.best, self.came, self.frontier
        EXIT = -2  # the goal beyond the window, one straight step from any edge cell
        opened = 0
        while frontier:
            if opened >= budget:
                self.opened += opened
                return False, None
            f, g, k = heapq.heappop(frontier)
            if k == EXIT or k == self.goal_cell:
                self.result = (True, self._waypoint(k))
                return self.result
            if g > best.get(k, math.inf):
                continue
            opened += 1
            i, j = divmod(k, n)
            if not self.goal_inside and (i == 0 or j == 0 or i == n - 1 or j == n - 1):
                ge = g + self._h(i, j)
                if ge < best.get(EXIT, math.inf):
                    best[EXIT], came[EXIT] = ge, k
                    heapq.heappush(frontier, (ge, ge, EXIT))
            for di, dj, w in self.steps:
                a, b = i + di, j + dj
                if not (0 <= a < n and 0 <= b < n):
                    continue
                m = a * n + b
                if closed[m] or (di and dj and (closed[a * n + j] or closed[i * n + b])):
                    continue  # no corner cutting between two closed cells
                ng = g + w
                if ng < best.get(m, math.inf):
                    best[m], came[m] = ng, k
                    heapq.heappush(frontier, (ng + self._h(a, b), ng, m))
        self.opened += opened
        self.result = (True, None)
        return self.result

    def _waypoint(self, end: int) -> np.ndarray:
        n, c, came = self.n, self.c, self.came
        path = []
        k = came[end] if end == -2 else end
        while k != -1:
            path.append(k)
            k = came[k]
        path.reverse()  # from the robot's cell on
        length, k = 0.0, path[0]
        for m in path[1:]:
            (i0, j0), (i1, j1) = divmod(k, n), divmod(m, n)
            length += c * math.hypot(i1 - i0, j1 - j0)
            k = m
            if length >= self.ahead:
                break
        i, j = divmod(k, n)
        return (np.stack([i, j], axis=-1) + self.origin + 0.5) * c
