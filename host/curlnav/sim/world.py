"""Simulated worlds: hard geometry (points, circles, segments, polygons), moving circles, soft
regions, and the robot's rectangular footprint, with vectorized collision checks.

A mover is a circle that goes back and forth between two points at a constant speed: a pure
function of time (at its first point at t = 0), so a run with movers is as repeatable as one
without, and every part of the simulator (LIDAR beams, swept footprint) asks where it is at its
own moment.

Everything is stored as flat numpy arrays so that the sensors and the collision check work on
all obstacles at once. Polygons are kept both as vertex lists (for drawing and containment) and
as their edges appended to the segment table (for ray casting and edge contact).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: BARN cylinders all have this radius (see the BARN README).
BARN_CYLINDER_RADIUS_M = 0.075


@dataclass(frozen=True)
class Footprint:
    """The robot seen from above: a rectangle `length` along the heading by `width` across it,
    centred on the robot's reference point."""

    length: float
    width: float

    def __post_init__(self) -> None:
        if not (self.length > 0 and self.width > 0):
            raise ValueError(f"footprint must be positive, got {self.length} x {self.width}")

    def corners(self, x: float, y: float, heading: float) -> np.ndarray:
        """The four corners (4, 2) in world coordinates, counter-clockwise."""
        a, b = self.length / 2, self.width / 2
        local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
        c, s = np.cos(heading), np.sin(heading)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + (x, y)


def _as_array(values, cols: int, what: str) -> np.ndarray:
    arr = np.asarray(values if values is not None else np.empty((0, cols)), dtype=float)
    if arr.size == 0:
        return np.empty((0, cols))
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise ValueError(f"{what} must be rows of {cols} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} contains a NaN or infinite value")
    return arr


def polygon_edges(polygon: np.ndarray) -> np.ndarray:
    """The closed polygon's edges as segments (K, 4)."""
    return np.hstack([polygon, np.roll(polygon, -1, axis=0)])


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule containment of `points` (K, 2) in a simple polygon (V, 2) -> bool (K,)."""
    x, y = points[:, 0:1], points[:, 1:2]
    x1, y1 = polygon[:, 0], polygon[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    straddles = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return np.count_nonzero(straddles & (x < x_cross), axis=1) % 2 == 1


@dataclass
class World:
    """Obstacles of one scenario. Hard obstacles block the robot and the LIDAR; soft regions
    (grass, sand, tape on the floor) are seen only by the camera and never collide.

    `points` are the paper's point obstacles; for collisions and ray casting they count as
    circles of radius `point_radius` (0 means mathematical points: contact only if a point
    lies inside the footprint, and invisible to the LIDAR)."""

    points: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    point_radius: float = 0.0
    circles: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    segments: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    polygons: list[np.ndarray] = field(default_factory=list)
    soft_points: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    soft_circles: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    soft_polygons: list[np.ndarray] = field(default_factory=list)
    #: Moving circles (M, 6): x1, y1, x2, y2, speed (m/s), radius (m); each goes back and forth
    #: between (x1, y1) and (x2, y2), starting at (x1, y1) at t = 0.
    movers: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))

    def __post_init__(self) -> None:
        self.points = _as_array(self.points, 2, "points")
        self.circles = _as_array(self.circles, 3, "circles")
        self.segments = _as_array(self.segments, 4, "segments")
        self.soft_points = _as_array(self.soft_points, 2, "soft points")
        self.soft_circles = _as_array(self.soft_circles, 3, "soft circles")
        self.polygons = [_as_array(p, 2, "polygon") for p in self.polygons]
        self.soft_polygons = [_as_array(p, 2, "soft polygon") for p in self.soft_polygons]
        for what, polys in (("polygon", self.polygons), ("soft polygon", self.soft_polygons)):
            if any(len(p) < 3 for p in polys):
                raise ValueError(f"a {what} needs at least 3 vertices")
        if np.any(self.circles[:, 2] <= 0) or np.any(self.soft_circles[:, 2] <= 0):
            raise ValueError("circle radii must be positive")
        if self.point_radius < 0:
            raise ValueError(f"point radius must be >= 0, got {self.point_radius}")
        self.movers = _as_array(self.movers, 6, "movers")
        if np.any(self.movers[:, 4] < 0):
            raise ValueError("mover speeds must be >= 0")
        if np.any(self.movers[:, 5] <= 0):
            raise ValueError("mover radii must be positive")
        span = self.movers[:, 2:4] - self.movers[:, 0:2]
        self._mover_len = np.hypot(span[:, 0], span[:, 1])
        # Unit direction from the first point to the second (zero for a mover that stays put).
        with np.errstate(divide="ignore", invalid="ignore"):
            self._mover_dir = np.where(self._mover_len[:, None] > 0, span / self._mover_len[:, None], 0.0)
        # Every straight edge the LIDAR can hit or the robot can touch, in one table.
        edges = [self.segments] + [polygon_edges(p) for p in self.polygons]
        self.all_segments = np.vstack(edges)

    # -- movers ---------------------------------------------------------------------------------

    @property
    def has_movers(self) -> bool:
        return len(self.movers) > 0

    def _mover_travel(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Distance from the first point (..., M) and direction sign (+1 towards the second
        point, -1 back) at time(s) t (any shape): a triangle wave of period 2 L / speed."""
        t = np.asarray(t, dtype=float)[..., None]
        length, speed = self._mover_len, self.movers[:, 4]
        two_l = 2.0 * length
        moving = (length > 0) & (speed > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(moving, np.mod(speed * t, np.where(moving, two_l, 1.0)), 0.0)
        outbound = s <= length
        return np.where(outbound, s, two_l - s), np.where(moving, np.where(outbound, 1.0, -1.0), 0.0)

    def mover_positions(self, t) -> np.ndarray:
        """Centres of the movers at time(s) t: (M, 2) for a scalar t, (..., M, 2) for an array."""
        d, _ = self._mover_travel(t)
        return self.movers[:, 0:2] + d[..., None] * self._mover_dir

    def mover_velocities(self, t) -> np.ndarray:
        """World-frame velocities (M, 2) (or (..., M, 2)) of the movers at time(s) t, m/s; at a
        turning point, the velocity of the leg that starts there."""
        _, sign = self._mover_travel(t)
        return (sign * self.movers[:, 4])[..., None] * self._mover_dir

    def movers_at(self, t: float) -> np.ndarray:
        """The movers as circles (M, 3) where they are at time t."""
        return np.column_stack([self.mover_positions(float(t)), self.movers[:, 5]])

    # -- geometry the sensors see -------------------------------------------------------------

    def hard_circles(self) -> np.ndarray:
        """Circles (K, 3) the LIDAR can hit that never move: real circles plus points with a
        radius (the movers are apart: `movers_at(t)`)."""
        if self.point_radius > 0 and len(self.points):
            pts = np.column_stack([self.points, np.full(len(self.points), self.point_radius)])
            return np.vstack([self.circles, pts])
        return self.circles

    @property
    def is_point_world(self) -> bool:
        """Only point obstacles (hard and soft): the paper's setting, fed to the guidance
        directly without sensors."""
        return not (
            len(self.circles)
            or len(self.all_segments)
            or len(self.soft_circles)
            or self.soft_polygons
            or len(self.movers)
        )

    def soft_samples(self, spacing: float) -> np.ndarray:
        """Soft obstacles as points (K, 2): the soft points plus every soft region sampled on a
        square grid of `spacing` metres (each region gets at least its centre or vertices)."""
        out = [self.soft_points]
        for cx, cy, r in self.soft_circles:
            g = np.arange(-r, r + 1e-9, spacing)
            gx, gy = np.meshgrid(g, g)
            pts = np.column_stack([gx.ravel() + cx, gy.ravel() + cy])
            inside = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) <= r
            out.append(pts[inside] if inside.any() else np.array([[cx, cy]]))
        for poly in self.soft_polygons:
            lo, hi = poly.min(axis=0), poly.max(axis=0)
            gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, spacing), np.arange(lo[1], hi[1] + 1e-9, spacing))
            pts = np.column_stack([gx.ravel(), gy.ravel()])
            inside = points_in_polygon(pts, poly)
            out.append(pts[inside] if inside.any() else poly)
        return np.vstack(out)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower-left and upper-right corners of everything in the world (for plotting)."""
        pts = [self.points, self.soft_points, self.segments[:, :2], self.segments[:, 2:]]
        pts += self.polygons + self.soft_polygons
        movers = self.movers
        for c in (self.circles, self.soft_circles, movers[:, [0, 1, 5]], movers[:, [2, 3, 5]]):
            pts += [c[:, :2] - c[:, 2:3], c[:, :2] + c[:, 2:3]]
        allp = np.vstack([p for p in pts if len(p)] or [np.zeros((1, 2))])
        return allp.min(axis=0), allp.max(axis=0)

    # -- collision ----------------------------------------------------------------------------

    def collides(self, footprint: Footprint, poses: np.ndarray, times=0.0) -> np.ndarray:
        """For each pose (K, 3) = (x, y, heading), does the footprint touch hard geometry? The
        movers are where they are at `times` (one time for all poses, or one per pose)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        hit = self.collides_static(footprint, poses)
        if len(self.movers):
            hit |= self.mover_contacts(footprint, poses, times).any(axis=1)
        return hit

    def mover_contacts(self, footprint: Footprint, poses: np.ndarray, times=0.0) -> np.ndarray:
        """(K, M): does the footprint at pose k touch mover m where it is at times[k]?"""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        times = np.broadcast_to(np.asarray(times, dtype=float), (len(poses),))
        centres = self.mover_positions(times)  # (K, M, 2)
        dx, dy = centres[..., 0] - poses[:, 0:1], centres[..., 1] - poses[:, 1:2]
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        u, v = c * dx + s * dy, -s * dx + c * dy
        du = np.maximum(np.abs(u) - footprint.length / 2, 0.0)
        dv = np.maximum(np.abs(v) - footprint.width / 2, 0.0)
        return du * du + dv * dv <= self.movers[None, :, 5] ** 2

    def collides_static(self, footprint: Footprint, poses: np.ndarray) -> np.ndarray:
        """`collides` against the geometry that never moves."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        a, b = footprint.length / 2, footprint.width / 2
        hit = np.zeros(len(poses), dtype=bool)
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])

        def to_robot(px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            dx, dy = px[None, :] - poses[:, 0:1], py[None, :] - poses[:, 1:2]
            return c * dx + s * dy, -s * dx + c * dy

        circles = np.vstack(
            [self.circles, np.column_stack([self.points, np.full(len(self.points), self.point_radius)])]
        )
        if len(circles):
            u, v = to_robot(circles[:, 0], circles[:, 1])
            # Distance from each centre to the nearest point of the rectangle.
            du = np.maximum(np.abs(u) - a, 0.0)
            dv = np.maximum(np.abs(v) - b, 0.0)
            hit |= np.any(du * du + dv * dv <= circles[None, :, 2] ** 2, axis=1)

        segs = self.all_segments
        if len(segs):
            u1, v1 = to_robot(segs[:, 0], segs[:, 1])
            u2, v2 = to_robot(segs[:, 2], segs[:, 3])
            hit |= np.any(_segments_touch_box(u1, v1, u2, v2, a, b), axis=1)

        for poly in self.polygons:
            # A footprint wholly inside a polygon touches no edge: test its centre too.
            hit |= points_in_polygon(poses[:, :2], poly)
        return hit

    def in_soft(self, poses: np.ndarray) -> np.ndarray:
        """Is each pose's reference point inside a soft region (points excluded)?"""
        xy = np.atleast_2d(np.asarray(poses, dtype=float))[:, :2]
        inside = np.zeros(len(xy), dtype=bool)
        if len(self.soft_circles):
            d = np.hypot(xy[:, None, 0] - self.soft_circles[None, :, 0], xy[:, None, 1] - self.soft_circles[None, :, 1])
            inside |= np.any(d <= self.soft_circles[None, :, 2], axis=1)
        for poly in self.soft_polygons:
            inside |= points_in_polygon(xy, poly)
        return inside


def _segments_touch_box(u1, v1, u2, v2, a: float, b: float) -> np.ndarray:
    """Liang-Barsky clipping, vectorized: does segment (u1,v1)-(u2,v2) meet [-a,a] x [-b,b]?"""
    du, dv = u2 - u1, v2 - v1
    t0 = np.zeros_like(u1)
    t1 = np.ones_like(u1)
    ok = np.ones(u1.shape, dtype=bool)
    for p, q in ((-du, u1 + a), (du, a - u1), (-dv, v1 + b), (dv, b - v1)):
        parallel = p == 0
        ok &= ~(parallel & (q < 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(parallel, 0.0, q / np.where(parallel, 1.0, p))
        entering = (p < 0) & ~parallel
        leaving = (p > 0) & ~parallel
        t0 = np.where(entering, np.maximum(t0, r), t0)
        t1 = np.where(leaving, np.minimum(t1, r), t1)
    return ok & (t0 <= t1)


#: The columns a world CSV may have, in this order; BARN's files have the first two.
WORLD_CSV_COLUMNS = ("x_m", "y_m", "x2_m", "y2_m", "speed_mps", "radius_m")


@dataclass
class WorldCsv:
    """What a world CSV holds: fixed cylinders (K, 3) and movers (M, 6) as `World.movers`."""

    circles: np.ndarray
    movers: np.ndarray

    def world(self) -> World:
        return World(circles=self.circles, movers=self.movers)

    def __len__(self) -> int:
        return len(self.circles) + len(self.movers)


def read_world_csv(path: str | Path, radius_m: float = BARN_CYLINDER_RADIUS_M) -> WorldCsv:
    """A world CSV: BARN's format (header `x_m,y_m`, one cylinder centre a row) and its moving
    extension. The header is a prefix of `x_m,y_m,x2_m,y2_m,speed_mps,radius_m` (two columns,
    or five or more); each row is
      - `x,y`: a fixed cylinder of `radius_m` (BARN's 0.075 m);
      - `x,y,x2,y2,speed`: a mover of `radius_m` going back and forth between (x, y) and
        (x2, y2) at `speed` m/s, at (x, y) at t = 0;
      - `x,y,x2,y2,speed,radius`: the same with its own radius.
    Empty trailing cells count as absent (a fixed row of a moving file may read `x,y,,,,`).
    A row that is none of these, a number that is not finite, a negative speed or a radius that
    is not positive is refused with the file, the line and what is wrong."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the world: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a world CSV (not UTF-8 text)") from None
    header = [c.strip() for c in rows[0]] if rows else []
    if not (len(header) in (2, 5, 6) and tuple(header) == WORLD_CSV_COLUMNS[: len(header)]):
        raise ValueError(
            f"{path}: not a world CSV (the header must be 'x_m,y_m', 'x_m,y_m,x2_m,y2_m,speed_mps' "
            f"or 'x_m,y_m,x2_m,y2_m,speed_mps,radius_m'; got {','.join(header)!r})"
        )
    circles, movers = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        cells = [c.strip() for c in row]
        while cells and cells[-1] == "":
            cells.pop()
        if not cells:
            continue
        where = f"{path}:{lineno}"
        if len(cells) > len(header):
            raise ValueError(f"{where}: {len(cells)} fields but the header has {len(header)} columns: {row!r}")
        if len(cells) not in (2, 5, 6):
            raise ValueError(
                f"{where}: {len(cells)} fields; a row is x,y (fixed) or x,y,x2,y2,speed[,radius] (moving): {row!r}"
            )
        values = []
        for name, cell in zip(WORLD_CSV_COLUMNS, cells):
            try:
                v = float(cell)
            except ValueError:
                raise ValueError(f"{where}: {name} {cell!r} is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"{where}: {name} is {cell}, not a finite number")
            values.append(v)
        if len(values) == 2:
            circles.append((*values, radius_m))
            continue
        speed = values[4]
        radius = values[5] if len(values) == 6 else radius_m
        if speed < 0:
            raise ValueError(f"{where}: speed_mps must be >= 0, got {speed:g}")
        if not radius > 0:
            raise ValueError(f"{where}: radius_m must be positive, got {radius:g}")
        movers.append((*values[:5], radius))
    if not circles and not movers:
        raise ValueError(f"{path}: the world has no obstacles")
    return WorldCsv(np.array(circles).reshape(-1, 3), np.array(movers).reshape(-1, 6))


def load_barn_csv(path: str | Path) -> np.ndarray:
    """Cylinder centres (K, 2) from a BARN world CSV (header `x_m,y_m`); a file with moving rows
    is refused (read those with `read_world_csv`)."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            first = next(csv.reader(fh), [])
    except OSError as exc:
        raise ValueError(f"{path}: cannot read BARN world: {exc.strerror}") from exc
    if [c.strip() for c in first] != ["x_m", "y_m"]:
        raise ValueError(f"{path}: not a BARN world CSV (the header must be 'x_m,y_m')")
    return read_world_csv(path).circles[:, :2]
