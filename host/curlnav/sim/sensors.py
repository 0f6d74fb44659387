"""Simulated sensors: a Hokuyo URG-04LX style LIDAR that ray-casts the world's hard geometry,
and a forward camera that reports soft-obstacle points in its field of view.

Both take the robot pose (x, y, heading) in the world frame. The LIDAR returns raw ranges (the
form a real scan has, and what a fake SCIP device serves); `Lidar.hits` turns them into the
world-frame points the guidance consumes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from curlnav.errors import SettingError
from curlnav.geometry import wrap_angle
from curlnav.sim.world import World


def _bad(sensor: str, name: str, problem: str) -> SettingError:
    return SettingError(sensor, name, problem, f"{sensor} {name} {problem}")


@dataclass
class Lidar:
    """A planar scanning range finder. Defaults are the URG-04LX's: 240 degrees in 682 steps,
    0.02 to 5.6 m, 10 scans per second. Steps with no return read NaN.

    Its mirror turns once per scan period, counter-clockwise, so beam i is measured
    `beam_offsets_s[i]` after the scan's first beam: (angle_i - angle_0) / (2 pi rate_hz), the
    URG's (and BARN's UST-10LX's) timing. Fixed geometry looks the same at every beam; a mover
    is seen where it is at its beam's moment. `scan` casts every beam from one pose; `sweep`
    casts each part of the scan from where the sensor was at its moment, as a robot that drives
    and turns during the sweep measures it.

    `range_noise_m` is the standard deviation of Gaussian noise added to each return;
    `dropout` the probability that a step returns nothing. Both draw from a generator seeded
    with `seed`, so a run is repeatable."""

    fov_deg: float = 240.0
    steps: int = 682
    min_range_m: float = 0.02
    max_range_m: float = 5.6
    rate_hz: float = 10.0
    range_noise_m: float = 0.0
    dropout: float = 0.0
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (0 < self.fov_deg <= 360):
            raise _bad("lidar", "fov_deg", f"must be in (0, 360], got {self.fov_deg}")
        if self.steps < 2:
            raise _bad("lidar", "steps", f"must be >= 2, got {self.steps}")
        if self.min_range_m < 0:
            raise _bad("lidar", "min_range_m", f"must be >= 0, got {self.min_range_m}")
        if not self.min_range_m < self.max_range_m:
            raise _bad(
                "lidar", "max_range_m", f"must be more than min_range_m ({self.min_range_m}), got {self.max_range_m}"
            )
        if self.rate_hz <= 0:
            raise _bad("lidar", "rate_hz", f"must be positive, got {self.rate_hz}")
        if self.range_noise_m < 0:
            raise _bad("lidar", "range_noise_m", f"must be >= 0, got {self.range_noise_m}")
        if not (0 <= self.dropout <= 1):
            raise _bad("lidar", "dropout", f"must be in [0, 1], got {self.dropout}")
        self.rng = np.random.default_rng(self.seed)
        half = np.radians(self.fov_deg) / 2
        #: Beam angles relative to the heading, radians, first step on the right. A full
        #: circle does not repeat its first beam at the end.
        self.angles = np.linspace(-half, half, self.steps, endpoint=self.fov_deg < 360)
        self._dirs = np.column_stack([np.cos(self.angles), np.sin(self.angles)])
        #: Time of each beam after the scan's first, s.
        self.beam_offsets_s = (self.angles - self.angles[0]) / (2.0 * np.pi * self.rate_hz)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def scan(self, world: World, pose, t: float = 0.0) -> np.ndarray:
        """Ranges (steps,) in metres from the sensor at `pose` = (x, y, heading), the scan's
        first beam at time `t` (s, the world's clock: where its movers are); NaN where a beam
        returns nothing (out of range, below the minimum range, or dropped)."""
        return self._finish(self._cast(world, pose, t, slice(0, self.steps)))

    def sweep(self, world: World, poses, t: float = 0.0) -> np.ndarray:
        """Ranges (steps,) as `scan` gives them, of a scan whose first beam is measured at time
        `t` and beam i `beam_offsets_s[i]` later, each from its own sensor pose `poses[i]`
        (steps, 3): where a robot that drives and turns during the sweep had its sensor then.
        `hits(ranges, poses)` places the returns from the same poses."""
        poses = np.asarray(poses, dtype=float)
        if poses.shape != (self.steps, 3):
            raise ValueError(f"sweep poses must be one (x, y, heading) per beam ({self.steps}, 3), got {poses.shape}")
        origins = poses[:, :2]
        phi = np.unwrap(poses[:, 2]) + self.angles  # each beam's direction in the world frame
        dirs = np.column_stack([np.cos(phi), np.sin(phi)])
        r = _cast_circles_per_beam(origins, phi, world.hard_circles(), self.max_range_m)
        r = np.minimum(r, _cast_segments(origins[:, None, :], dirs, world.all_segments))
        if world.has_movers:
            r = np.minimum(r, self._cast_movers(world, origins[:, None, :], dirs, t + self.beam_offsets_s))
        return self._finish(r)

    def _cast(self, world: World, pose, t: float, beams: slice) -> np.ndarray:
        """Distance along beams `beams` to the first thing each meets, from one pose, inf if none."""
        x, y, heading = (float(v) for v in pose)
        c, s = np.cos(heading), np.sin(heading)
        dirs = self._dirs[beams] @ np.array([[c, s], [-s, c]])  # beams rotated into the world frame
        origin = np.array([x, y])
        angles = self.angles[beams]
        r = _cast_circles(origin, heading, angles, world.hard_circles(), self.max_range_m)
        r = np.minimum(r, _cast_segments(origin, dirs, world.all_segments))
        if world.has_movers:
            r = np.minimum(r, self._cast_movers(world, origin, dirs, t + self.beam_offsets_s[beams]))
        return r

    def _finish(self, r: np.ndarray) -> np.ndarray:
        """Noise, dropouts and the range limits on cast distances."""
        if self.range_noise_m > 0:
            r = r + self.rng.normal(0.0, self.range_noise_m, self.steps)
        if self.dropout > 0:
            r[self.rng.random(self.steps) < self.dropout] = np.inf
        r[(r < self.min_range_m) | (r > self.max_range_m)] = np.nan
        return r

    def _cast_movers(self, world: World, origin: np.ndarray, dirs: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Distance along each beam to the first mover it meets where the mover is at the beam's
        own time (`times`, one per beam), inf if none; `origin` (2,), or (beams, 1, 2) one per
        beam. Movers are few: every (mover, beam) pair is tested."""
        centres = world.mover_positions(times)  # (beams, M, 2)
        oc = centres - origin
        r = world.movers[:, 5]
        b = dirs[:, 0:1] * oc[..., 0] + dirs[:, 1:2] * oc[..., 1]  # (steps, M)
        cc = oc[..., 0] ** 2 + oc[..., 1] ** 2
        disc = b * b - cc + r * r
        ok = (disc >= 0) & (b > 0)
        with np.errstate(invalid="ignore"):
            dist = np.where(ok, b - np.sqrt(np.where(ok, disc, 0.0)), np.inf)
        dist = np.where(cc <= r * r, 0.0, dist)  # the sensor inside a mover: blind on that beam
        return dist.min(axis=1)

    def hits(self, ranges: np.ndarray, pose) -> np.ndarray:
        """The returns of a scan taken at `pose` as world-frame points (K, 2); NaNs dropped.
        `pose`: (x, y, heading), or one per beam (steps, 3) as `sweep` returns them."""
        ok = np.isfinite(ranges)
        p = np.asarray(pose, dtype=float)
        x, y, heading = (p[ok, 0], p[ok, 1], p[ok, 2]) if p.ndim == 2 else (float(v) for v in p[:3])
        a = self.angles[ok] + heading
        r = ranges[ok]
        return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


def _cast_circles(
    origin: np.ndarray, heading: float, angles: np.ndarray, circles: np.ndarray, reach: float
) -> np.ndarray:
    """Distance along each beam to the first circle it meets, inf if none.

    A circle of radius r at distance d covers the beams within asin(r/d) of its bearing, and
    the beams are evenly spaced, so each circle is tested only against the few beams it can
    hit: the work is the number of (circle, beam) pairs that matter, not circles x beams."""
    steps = len(angles)
    t_min = np.full(steps, np.inf)
    if len(circles) == 0:
        return t_min
    oc = circles[:, :2] - origin  # (C, 2) centre from sensor
    d = np.hypot(oc[:, 0], oc[:, 1])
    r = circles[:, 2]
    keep = d - r < reach  # beyond reach: never seen
    oc, d, r = oc[keep], d[keep], r[keep]
    if np.any(d <= r):  # sensor inside a circle: blind
        return np.zeros(steps)
    rel = np.arctan2(oc[:, 1], oc[:, 0]) - heading
    rel = wrap_angle(rel)
    half = np.arcsin(r / d)
    a0 = angles[0]
    res = (angles[-1] - a0) / (steps - 1)
    # A circle straddling the back of a full-circle scan shows up at rel and rel +- 2 pi.
    shifts = (0.0, -2 * np.pi, 2 * np.pi) if angles[-1] - a0 > np.pi else (0.0,)
    pairs_ray: list[np.ndarray] = []
    pairs_circle: list[np.ndarray] = []
    for shift in shifts:
        lo = np.ceil((rel + shift - half - a0) / res).astype(int).clip(0, steps)
        hi = np.floor((rel + shift + half - a0) / res).astype(int).clip(-1, steps - 1)
        _add_runs(pairs_ray, pairs_circle, lo, np.maximum(hi - lo + 1, 0), np.arange(len(d)))
    if not pairs_ray:
        return t_min
    ray = np.concatenate(pairs_ray)
    idx = np.concatenate(pairs_circle)
    a = angles[ray] + heading
    # |t u - c|^2 = r^2 with u the unit beam: t = u.c - sqrt((u.c)^2 - |c|^2 + r^2).
    b = np.cos(a) * oc[idx, 0] + np.sin(a) * oc[idx, 1]
    disc = b * b - d[idx] ** 2 + r[idx] ** 2
    ok = (disc >= 0) & (b > 0)
    t = b[ok] - np.sqrt(disc[ok])
    np.minimum.at(t_min, ray[ok], t)
    return t_min


def _add_runs(rays: list, owners: list, lo: np.ndarray, count: np.ndarray, circle: np.ndarray) -> None:
    """Append the (beam, circle) pairs of runs of beams: circle[i] against the `count[i]` beams
    from `lo[i]` on (nothing for an empty run)."""
    total = int(count.sum())
    if total == 0:
        return
    first = np.repeat(lo, count)
    offset = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    rays.append(first + offset)
    owners.append(np.repeat(circle, count))


def _cast_circles_per_beam(origins: np.ndarray, phi: np.ndarray, circles: np.ndarray, reach: float) -> np.ndarray:
    """Distance along each beam to the first circle it meets, inf if none, each beam from its
    own origin (R, 2) in its own world direction `phi` (R,, increasing: the mirror turns faster
    than the robot). As `_cast_circles`: a circle is tested only against the beams whose
    direction is within its angular half-width, widened by how far the origins spread, of its
    bearing from the middle origin; a circle that close to the origins against every beam."""
    steps = len(phi)
    t_min = np.full(steps, np.inf)
    if len(circles) == 0:
        return t_min
    ref = origins[steps // 2]
    spread = float(np.hypot(*(origins - ref).T).max())
    oc = circles[:, :2] - ref
    d = np.hypot(oc[:, 0], oc[:, 1])
    r = circles[:, 2]
    keep = np.flatnonzero(d - r - spread < reach)
    near = keep[d[keep] <= r[keep] + 2 * spread + 1e-9]
    far = keep[d[keep] > r[keep] + 2 * spread + 1e-9]
    pairs_ray, pairs_circle = [np.repeat(np.arange(steps), len(near))], [np.tile(near, steps)]
    if not np.all(np.diff(phi) > 0):  # a robot turning faster than the mirror: every pair
        pairs_ray.append(np.repeat(np.arange(steps), len(far)))
        pairs_circle.append(np.tile(far, steps))
    elif len(far):
        bearing = np.arctan2(oc[far, 1], oc[far, 0])
        half = np.arcsin(np.minimum(1.0, (r[far] + spread) / d[far]))
        for turns in range(
            int(np.floor((phi[0] - np.pi) / (2 * np.pi))), int(np.ceil((phi[-1] + np.pi) / (2 * np.pi))) + 1
        ):
            b = bearing + 2 * np.pi * turns
            lo = np.searchsorted(phi, b - half, side="left")
            hi = np.searchsorted(phi, b + half, side="right")
            _add_runs(pairs_ray, pairs_circle, lo, hi - lo, far)
    ray = np.concatenate(pairs_ray)
    idx = np.concatenate(pairs_circle)
    if len(ray) == 0:
        return t_min
    c = circles[idx, :2] - origins[ray]
    b = np.cos(phi[ray]) * c[:, 0] + np.sin(phi[ray]) * c[:, 1]
    cc = c[:, 0] ** 2 + c[:, 1] ** 2
    disc = b * b - cc + r[idx] ** 2
    ok = (disc >= 0) & (b > 0)
    t = np.where(cc <= r[idx] ** 2, 0.0, np.where(ok, b - np.sqrt(np.where(ok, disc, 0.0)), np.inf))
    np.minimum.at(t_min, ray, t)  # the sensor inside a circle: blind on that beam
    return t_min


def _cast_segments(origin: np.ndarray, dirs: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance along each unit ray (R, 2) to the first segment (S, 4) it crosses, inf if none;
    `origin` (2,) for every ray, or (R, 1, 2) one per ray."""
    if len(segs) == 0:
        return np.full(len(dirs), np.inf)
    p = segs[:, :2] - origin  # (S, 2) or (R, S, 2) segment start from sensor
    e = segs[:, 2:] - segs[:, :2]  # (S, 2) segment direction
    dx, dy = dirs[:, 0:1], dirs[:, 1:2]  # (R, 1)
    denom = dx * e[None, :, 1] - dy * e[None, :, 0]  # cross(d, e)
    cross_pe = p[..., 0] * e[:, 1] - p[..., 1] * e[:, 0]  # cross(p, e)
    cross_pd = p[..., 0] * dy - p[..., 1] * dx  # cross(p, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross_pe / denom
        u = cross_pd / denom
    ok = (denom != 0) & (t >= 0) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf).min(axis=1)


@dataclass
class Camera:
    """A forward-looking camera whose perception reports soft obstacles as points. It sees the
    world's soft regions sampled on a grid of `grid_m` metres, within `fov_deg` around the
    heading and `range_m` of the robot. The model has no occlusion: a hard obstacle does not
    hide the ground behind it."""

    fov_deg: float = 70.0
    range_m: float = 4.0
    grid_m: float = 0.2
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        if not (0 < self.fov_deg <= 360):
            raise _bad("camera", "fov_deg", f"must be in (0, 360], got {self.fov_deg}")
        for name in ("range_m", "grid_m", "rate_hz"):
            if getattr(self, name) <= 0:
                raise _bad("camera", name, f"must be positive, got {getattr(self, name)}")
        self._samples: np.ndarray | None = None
        self._world: World | None = None

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def observe(self, world: World, pose) -> np.ndarray:
        """Soft-obstacle points (K, 2), world frame, visible from `pose`."""
        if self._world is not world or self._samples is None:  # sample each world's regions once
            self._samples = world.soft_samples(self.grid_m)
            self._world = world
        pts = self._samples
        x, y, heading = (float(v) for v in pose)
        dx, dy = pts[:, 0] - x, pts[:, 1] - y
        bearing = wrap_angle(np.arctan2(dy, dx) - heading)
        half_fov = np.radians(self.fov_deg) / 2
        seen = (np.hypot(dx, dy) <= self.range_m) & (np.abs(bearing) <= half_fov)
        return pts[seen]
