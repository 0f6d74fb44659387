"""Navigation benchmark worlds: BARN-format directories and generated layouts in the same frame.

Every world is posed as BARN poses it (see ../shared/worlds/barn/README.md): start (-2, 3)
heading +y, goal (-2, 13), success within 1 m of the goal, 100 s. Generated worlds reuse BARN's
walled box (cylinders of 0.075 m radius every 0.15 m) and put their layout in its upper part,
so that a run on them means the same thing as a run on BARN.
"""

from __future__ import annotations

import csv
import heapq
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from curlnav.sim.world import BARN_CYLINDER_RADIUS_M, World, read_world_csv

BARN_START = (-2.0, 3.0, math.pi / 2)
BARN_GOAL = (-2.0, 13.0)
BARN_GOAL_RADIUS_M = 1.0
BARN_TIME_LIMIT_S = 100.0

# BARN's box: cylinder centres on these lines, 0.15 m apart (touching), open at the top.
BOX_X = (-4.425, -0.075)
BOX_Y = (0.075, 9.525)
CYLINDER_PITCH_M = 0.15

GENERATED_KINDS = ("forest", "corridor", "utrap", "gap")
# Worlds with movers; not part of "all", which stays the fixed kinds.
MOVING_KINDS = ("dynamic",)
FOREST_DENSITIES = (0.5, 1.0, 1.5)  # circles per square metre of the clutter area
GAP_WIDTHS_M = (0.30, 0.38, 0.60, 0.80, 1.00, 1.30)  # free width between cylinder surfaces


@dataclass
class NavWorld:
    """One benchmark run's world and task. `reference_path_m` is the length BARN's score divides
    by; `passable` is False when no path wide enough for the robot exists (the run should then
    end as "no way through", and never as a collision)."""

    name: str
    kind: str
    world: World
    reference_path_m: float
    passable: bool = True
    start: tuple[float, float, float] = BARN_START
    goal: tuple[float, float] = BARN_GOAL
    goal_radius_m: float = BARN_GOAL_RADIUS_M
    time_limit_s: float = BARN_TIME_LIMIT_S


class WorldsError(ValueError):
    """A worlds directory or a generator request that cannot be used."""


# -- BARN-format directories ------------------------------------------------------------------


def load_barn_dir(directory: str | Path) -> list[NavWorld]:
    """Every world listed in DIR/index.csv (`world,cylinders,reference_path_m`), each read from
    DIR/world_NNN.csv. Refuses a missing directory, a missing or malformed index, a listed world
    that is missing, and a cylinder count that disagrees with the index."""
    directory = Path(directory)
    if not directory.is_dir():
        raise WorldsError(f"{directory}: not a directory")
    index = directory / "index.csv"
    if not index.is_file():
        raise WorldsError(
            f"{directory}: no index.csv (a BARN-format directory lists its worlds in index.csv "
            "with the header 'world,cylinders,reference_path_m')"
        )
    with index.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or [c.strip() for c in rows[0]] != ["world", "cylinders", "reference_path_m"]:
        raise WorldsError(f"{index}: the header must be 'world,cylinders,reference_path_m'")
    worlds = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            number, count, ref = int(row[0]), int(row[1]), float(row[2])
        except (ValueError, IndexError):
            raise WorldsError(f"{index}:{lineno}: expected 'world,cylinders,reference_path_m', got {row!r}") from None
        if not (math.isfinite(ref) and ref > 0):
            raise WorldsError(f"{index}:{lineno}: reference_path_m must be positive, got {ref}")
        path = directory / f"world_{number:03d}.csv"
        if not path.is_file():
            raise WorldsError(f"{index}:{lineno}: lists world {number} but {path} is missing")
        try:
            content = read_world_csv(path)  # BARN's fixed cylinders, and movers if it has any
        except ValueError as exc:
            raise WorldsError(str(exc)) from None
        if len(content) != count:
            raise WorldsError(f"{path}: has {len(content)} cylinders, {index} says {count}")
        worlds.append(NavWorld(name=f"barn-{number:03d}", kind="barn", world=content.world(), reference_path_m=ref))
    if not worlds:
        raise WorldsError(f"{index}: lists no worlds")
    return worlds


# -- generated worlds --------------------------------------------------------------------------


def _row(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Cylinder centres (K, 2) from (x0, y0) to (x1, y1), at most one pitch apart (touching)."""
    n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / CYLINDER_PITCH_M))
    t = np.linspace(0.0, 1.0, n + 1)
    return np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)])


def barn_box() -> np.ndarray:
    """The walled box every BARN world has: two side walls and the bottom, open at the top."""
    (xl, xr), (yb, yt) = BOX_X, BOX_Y
    return np.vstack([_row(xl, yb, xl, yt), _row(xr, yb, xr, yt), _row(xl, yb, xr, yb)[1:-1]])


def _cylinders(centres: np.ndarray) -> np.ndarray:
    return np.column_stack([centres, np.full(len(centres), BARN_CYLINDER_RADIUS_M)])


def _forest(rng: np.random.Generator, i: int) -> tuple[str, np.ndarray]:
    density = FOREST_DENSITIES[i % len(FOREST_DENSITIES)]
    lo, hi = np.array([-4.15, 4.8]), np.array([-0.35, 9.3])
    count = int(round(density * np.prod(hi - lo)))
    xy = lo + rng.random((count, 2)) * (hi - lo)
    r = rng.uniform(0.075, 0.25, count)
    circles = np.column_stack([xy, r])
    return f"d{density:.2f}", np.vstack([_cylinders(barn_box()), circles])


def _corridor(rng: np.random.Generator, i: int) -> tuple[str, np.ndarray]:
    """A winding corridor carved through a solid band of cylinders that spans the box (BARN's
    own construction: occupied cells of a 0.15 m grid). Only the band's outline is kept: the
    cylinders lining the corridor and the band's lower and upper rows; the inside is hidden."""
    width = float(rng.uniform(0.8, 1.3))
    ys = np.linspace(5.0, 9.3, 4)
    xs = np.concatenate([[-2.0], rng.uniform(-3.6, -0.9, 3)])
    line = np.column_stack([xs, ys])
    line = np.vstack([[xs[0], 4.0], line, [xs[-1], 10.5]])
    gx = np.arange(BOX_X[0] + CYLINDER_PITCH_M, BOX_X[1] - 1e-9, CYLINDER_PITCH_M)
    gy = np.arange(5.0, 9.3 + 1e-9, CYLINDER_PITCH_M)
    cells = np.array(np.meshgrid(gx, gy)).reshape(2, -1).T
    d = _distance_to_polyline(cells, line)
    solid = d > width / 2 + BARN_CYLINDER_RADIUS_M
    outline = (d < width / 2 + 0.4) | (cells[:, 1] < gy[0] + 0.2) | (cells[:, 1] > gy[-1] - 0.2)
    wall = solid & outline
    return f"w{width:.2f}", _cylinders(np.vstack([barn_box(), cells[wall]]))


def _utrap(rng: np.random.Generator, i: int) -> tuple[str, np.ndarray]:
    """A cup open towards the robot, right on its straight line to the goal."""
    cx = float(rng.uniform(-2.5, -1.5))
    width = float(rng.uniform(1.4, 2.2))
    depth = float(rng.uniform(1.0, 1.6))
    y_back = float(rng.uniform(6.8, 7.8))
    xl, xr = cx - width / 2, cx + width / 2
    cup = np.vstack(
        [
            _row(xl, y_back, xr, y_back),
            _row(xl, y_back - depth, xl, y_back)[:-1],
            _row(xr, y_back - depth, xr, y_back)[:-1],
        ]
    )
    return f"w{width:.2f}-d{depth:.2f}", _cylinders(np.vstack([barn_box(), cup]))


def _gap(rng: np.random.Generator, i: int) -> tuple[str, np.ndarray]:
    """A wall across the whole box with one gap: the only way out."""
    gap = GAP_WIDTHS_M[i % len(GAP_WIDTHS_M)]
    y = float(rng.uniform(5.5, 8.0))
    cx = float(rng.uniform(-3.4, -0.9))
    r = BARN_CYLINDER_RADIUS_M
    left = _row(BOX_X[0], y, cx - gap / 2 - r, y)[1:]
    right = _row(cx + gap / 2 + r, y, BOX_X[1], y)[:-1]
    return f"g{gap:.2f}", _cylinders(np.vstack([barn_box(), left, right]))


# Movers of the dynamic worlds: DynaBARN's range of speeds, radii from a post to a person.
MOVER_SPEEDS_MPS = (0.2, 1.5)
MOVER_RADII_M = (0.1, 0.25)
MOVER_LANES_Y = (4.8, 11.5)  # their paths cross the robot's way between start and goal
MOVER_LANE_SPACING_M = 1.2
INNER_X = (BOX_X[0] + BARN_CYLINDER_RADIUS_M, BOX_X[1] - BARN_CYLINDER_RADIUS_M)  # the box's free width
CLUTTER_DENSITY = 0.4  # fixed circles per square metre in a cluttered dynamic world


def _mover_lanes(rng: np.random.Generator, count: int) -> np.ndarray:
    """`count` movers (M, 6) crossing the start-goal line: lanes at least MOVER_LANE_SPACING_M
    apart in y, tilted up to 30 degrees, each through a point near the straight way; inside the
    box a lane stays clear of its walls, above it a lane may run wider."""
    ys: list[float] = []
    while len(ys) < count:
        y = float(rng.uniform(*MOVER_LANES_Y))
        if all(abs(y - other) >= MOVER_LANE_SPACING_M for other in ys):
            ys.append(y)
    movers = []
    for y in ys:
        r = float(rng.uniform(*MOVER_RADII_M))
        speed = float(rng.uniform(*MOVER_SPEEDS_MPS))
        tilt = float(rng.uniform(-math.pi / 6, math.pi / 6))
        cx = float(rng.uniform(-2.8, -1.2))
        half = float(rng.uniform(1.2, 2.2))
        ux, uy = math.cos(tilt), math.sin(tilt)
        a = np.array([cx - half * ux, y - half * uy])
        b = np.array([cx + half * ux, y + half * uy])
        # Inside the box (or near its top), shorten the lane to keep it off the side walls.
        if min(a[1], b[1]) - r < BOX_Y[1] + BARN_CYLINDER_RADIUS_M + 0.05:
            lo, hi = INNER_X[0] + r + 0.02, INNER_X[1] - r - 0.02
            a, b = (
                np.array([min(max(p[0], lo), hi), p[1] + (min(max(p[0], lo), hi) - p[0]) * uy / ux]) for p in (a, b)
            )
        if rng.random() < 0.5:
            a, b = b, a
        movers.append((*a, *b, speed, r))
    return np.array(movers)


def _lane_distance(points: np.ndarray, movers: np.ndarray) -> np.ndarray:
    """Distance (K, M) from each point to each mover's lane (the segment it runs along)."""
    a, b = movers[:, 0:2], movers[:, 2:4]
    ab = b - a
    ap = points[:, None, :] - a[None]
    den = np.maximum(np.einsum("mi,mi->m", ab, ab), 1e-12)
    t = np.clip(np.einsum("kmi,mi->km", ap, ab) / den, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[None], axis=2)


def _dynamic(rng: np.random.Generator, i: int) -> tuple[str, np.ndarray, np.ndarray]:
    """Movers crossing the robot's way at 0.2 to 1.5 m/s: even worlds in the open box, odd ones
    in BARN-like clutter (a forest of 0.4 circles per square metre kept off the movers' lanes,
    so no mover runs through a fixed obstacle)."""
    clutter = i % 2 == 1
    movers = _mover_lanes(rng, int(rng.integers(2, 4) if clutter else rng.integers(2, 5)))
    circles = _cylinders(barn_box())
    if clutter:
        lo, hi = np.array([-4.15, 4.8]), np.array([-0.35, 9.3])
        count = int(round(CLUTTER_DENSITY * np.prod(hi - lo)))
        xy = lo + rng.random((count, 2)) * (hi - lo)
        r = rng.uniform(0.075, 0.2, count)
        clear = np.all(_lane_distance(xy, movers) > r[:, None] + movers[None, :, 5] + 0.1, axis=1)
        circles = np.vstack([circles, np.column_stack([xy, r])[clear]])
    label = f"{'clutter' if clutter else 'open'}-m{len(movers)}-v{movers[:, 4].max():.1f}"
    return label, circles, movers


_Generator = Callable[[np.random.Generator, int], "tuple[str, np.ndarray] | tuple[str, np.ndarray, np.ndarray]"]
_GENERATORS: dict[str, _Generator] = {
    "forest": _forest,
    "corridor": _corridor,
    "utrap": _utrap,
    "gap": _gap,
    "dynamic": _dynamic,
}
ALL_KINDS = GENERATED_KINDS + MOVING_KINDS


def generate(kind: str, count: int, seed: int) -> list[NavWorld]:
    """`count` worlds of `kind` (one of GENERATED_KINDS or MOVING_KINDS, or "all" to cycle
    through the fixed kinds). The same (kind, count, seed) always gives the same worlds; world i
    does not depend on count. A dynamic world's reference path and passability are those of its
    fixed geometry (the movers leave every way open at some moment)."""
    kinds = GENERATED_KINDS if kind == "all" else (kind,)
    if any(k not in _GENERATORS for k in kinds):
        raise WorldsError(f"unknown world kind {kind!r}: choose from {', '.join(ALL_KINDS + ('all',))}")
    if count < 1:
        raise WorldsError(f"--count must be at least 1, got {count}")
    worlds = []
    for i in range(count):
        k = kinds[i % len(kinds)]
        j = i // len(kinds)
        rng = np.random.default_rng([seed, ALL_KINDS.index(k), j])
        label, world, ref = _draw(_GENERATORS[k], rng, j)
        worlds.append(
            NavWorld(
                name=f"{k}-{j:03d}-{label}",
                kind=k,
                world=world,
                reference_path_m=ref
                if ref is not None
                else math.hypot(BARN_GOAL[0] - BARN_START[0], BARN_GOAL[1] - BARN_START[1]),
                passable=ref is not None,
            )
        )
    return worlds


def _draw(generator, rng: np.random.Generator, j: int) -> tuple[str, World, float | None]:
    """One world from `generator` that is clearly passable (a way that keeps the robot's centre
    its half width plus PASS_MARGIN_M from everything: a passage at least 0.51 m wide, about
    0.55 m on the 5 cm grid of the search, for the 0.43 m wide, 0.508 m long robot) or clearly
    blocked (no way even at the bare half width: a gap narrower than the robot). A draw in between, whose narrowest way is only 0.43 to 0.51 m
    wide, is neither a fair "way through" (the body's corners sweep wider than its width when it
    turns in such a passage) nor a fair "no way": it is drawn again, from the same generator.
    Returns the label, the world and its reference path length (None when blocked)."""
    for _ in range(MAX_DRAWS):
        label, circles, *movers = generator(rng, j)
        world = World(circles=circles, movers=movers[0] if movers else np.empty((0, 6)))
        ref = reference_path_length(world, BARN_START[:2], BARN_GOAL)
        if ref is None:
            return label, world, None
        if reference_path_length(world, BARN_START[:2], BARN_GOAL, half_width=REFERENCE_HALF_WIDTH_M + PASS_MARGIN_M):
            return label, world, ref
    raise WorldsError(
        f"world generator {generator.__name__}: no clearly passable or blocked world in {MAX_DRAWS} draws"
    )


# -- reference paths ---------------------------------------------------------------------------

# Clearance the reference path keeps: the robot's half width, as BARN's planned paths assume a
# robot that may turn on the spot to face the way through.
REFERENCE_HALF_WIDTH_M = 0.430 / 2
REFERENCE_GRID_M = 0.05
# A generated world is passable when a way keeps the centre this much more than the half width
# from every obstacle, blocked when there is none at the bare half width; see _draw.
PASS_MARGIN_M = 0.04
MAX_DRAWS = 50


def reference_path_length(
    world: World, start, goal, half_width: float = REFERENCE_HALF_WIDTH_M, cell: float = REFERENCE_GRID_M
) -> float | None:
    """Length of the shortest 8-connected grid path from start to the goal circle's centre that
    keeps the robot's centre `half_width` away from every circle; None if there is none."""
    circles = world.hard_circles()
    lo = np.minimum(circles[:, :2].min(axis=0), np.minimum(start, goal)) - 1.0
    hi = np.maximum(circles[:, :2].max(axis=0), np.maximum(start, goal)) + 1.0
    nx, ny = np.ceil((hi - lo) / cell).astype(int) + 1
    gx = lo[0] + cell * np.arange(nx)
    gy = lo[1] + cell * np.arange(ny)
    blocked = np.zeros((nx, ny), dtype=bool)
    for cx, cy, r in circles:
        reach = r + half_width
        ix = slice(max(0, int((cx - reach - lo[0]) / cell)), int((cx + reach - lo[0]) / cell) + 2)
        iy = slice(max(0, int((cy - reach - lo[1]) / cell)), int((cy + reach - lo[1]) / cell) + 2)
        dx = gx[ix][:, None] - cx
        dy = gy[iy][None, :] - cy
        blocked[ix, iy] |= dx * dx + dy * dy < reach * reach
    s = tuple(np.round((np.asarray(start) - lo) / cell).astype(int))
    g = tuple(np.round((np.asarray(goal) - lo) / cell).astype(int))
    if blocked[s] or blocked[g]:
        return None
    steps = [
        (1, 0, 1.0),
        (-1, 0, 1.0),
        (0, 1, 1.0),
        (0, -1, 1.0),
        (1, 1, math.sqrt(2)),
        (1, -1, math.sqrt(2)),
        (-1, 1, math.sqrt(2)),
        (-1, -1, math.sqrt(2)),
    ]

    def h(c):  # octile distance: exact on an empty grid, so A* stays optimal
        ax, ay = abs(c[0] - g[0]), abs(c[1] - g[1])
        return max(ax, ay) + (math.sqrt(2) - 1) * min(ax, ay)

    best = {s: 0.0}
    frontier = [(h(s), 0.0, s)]
    while frontier:
        _, cost, c = heapq.heappop(frontier)
        if c == g:
            return cost * cell
        if cost > best.get(c, math.inf):
            continue
        for dx, dy, w in steps:
            n = (c[0] + dx, c[1] + dy)
            if not (0 <= n[0] < nx and 0 <= n[1] < ny) or blocked[n]:
                continue
            if dx and dy and (blocked[c[0] + dx, c[1]] or blocked[c[0], c[1] + dy]):
                continue  # no corner cutting between two blocked cells
            nc = cost + w
            if nc < best.get(n, math.inf):
                best[n] = nc
                heapq.heappush(frontier, (nc + h(n), nc, n))
    return None


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance from each point (K, 2) to the polyline through `line` (V, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("kvi,vi->kv", ap, ab) / np.einsum("vi,vi->v", ab, ab), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)
