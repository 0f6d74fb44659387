"""Simulated worlds: hard geometry (points, circles, segments, polygons), soft regions, and the
robot's rectangular footprint, with vectorized collision checks.

Everything is stored as flat numpy arrays so that the sensors and the collision check work on
all obstacles at once. Polygons are kept both as vertex lists (for drawing and containment) and
as their edges appended to the segment table (for ray casting and edge contact).
"""

from __future__ import annotations

import csv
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
        # Every straight edge the LIDAR can hit or the robot can touch, in one table.
        edges = [self.segments] + [polygon_edges(p) for p in self.polygons]
        self.all_segments = np.vstack(edges)

    # -- geometry the sensors see -------------------------------------------------------------

    def hard_circles(self) -> np.ndarray:
        """Circles (K, 3) the LIDAR can hit: real circles plus points with a radius."""
        if self.point_radius > 0 and len(self.points):
            pts = np.column_stack([self.points, np.full(len(self.points), self.point_radius)])
            return np.vstack([self.circles, pts])
        return self.circles

    @property
    def is_point_world(self) -> bool:
        """Only point obstacles (hard and soft): the paper's setting, fed to the guidance
        directly without sensors."""
        return not (len(self.circles) or len(self.all_segments) or len(self.soft_circles) or self.soft_polygons)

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
        for c in (self.circles, self.soft_circles):
            pts += [c[:, :2] - c[:, 2:3], c[:, :2] + c[:, 2:3]]
        allp = np.vstack([p for p in pts if len(p)] or [np.zeros((1, 2))])
        return allp.min(axis=0), allp.max(axis=0)

    # -- collision ----------------------------------------------------------------------------

    def collides(self, footprint: Footprint, poses: np.ndarray) -> np.ndarray:
        """For each pose (K, 3) = (x, y, heading), does the footprint touch hard geometry?"""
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


def load_barn_csv(path: str | Path) -> np.ndarray:
    """Cylinder centres (K, 2) from a BARN world CSV (header `x_m,y_m`)."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read BARN world: {exc.strerror}") from exc
    if not rows or [c.strip() for c in rows[0]] != ["x_m", "y_m"]:
        raise ValueError(f"{path}: not a BARN world CSV (the header must be 'x_m,y_m')")
    centres = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            x, y = (float(v) for v in row)
        except ValueError:
            raise ValueError(f"{path}:{lineno}: expected two numbers, got {row!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise ValueError(f"{path}:{lineno}: non-finite coordinate in {row!r}")
        centres.append((x, y))
    if not centres:
        raise ValueError(f"{path}: BARN world has no cylinders")
    return np.array(centres)
