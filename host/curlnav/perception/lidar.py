"""LIDAR scan -> world-frame hard hits, through the sensor's mount pose and the robot's pose.

For beam i with range r_i at angle a_i (sensor frame, counter-clockwise from the sensor's x axis):

    p_s = r_i (cos a_i, sin a_i)                      sensor frame
    p_r = R(yaw_m) (s p_s) + t_m                      robot frame (mount yaw and offset t_m;
                                                      s = diag(1, -1) for an upside-down mount)
    p_w = R(theta) p_r + (x, y)                       world frame, robot pose (x, y, theta)

Readings below the sensor's minimum are error codes (URG-04LX: 0..19), readings above its
maximum are out of range, and hits inside the robot's own footprint are the robot itself: all
are dropped and counted, never passed on as obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class LidarMount:
    """The sensor's pose on the robot: offset (m) and yaw (rad) in the robot frame (x forward, y left).

    `upside_down` mirrors the scan (angles run clockwise), as for a sensor hung under a plate.
    Defaults: the Mines log robot, sensor 0.145 m ahead of the axle, facing forward.
    """

    x: float = 0.145
    y: float = 0.0
    yaw: float = 0.0
    upside_down: bool = False


@dataclass(frozen=True)
class LidarFilter:
    min_range_m: float = 0.020
    max_range_m: float = 5.600
    # The robot's own body in the robot frame: x_min, x_max, y_min, y_max (m).
    body: tuple[float, float, float, float] = (-0.25, 0.20, -0.20, 0.20)
    decimate: int = 1  # keep every n-th valid beam (dense sensors)
    min_spacing_m: float = 0.0  # and/or at most one hit per cell of this size

    def __post_init__(self) -> None:
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                f"LIDAR range limits must satisfy 0 <= min < max, got {self.min_range_m}, {self.max_range_m}"
            )
        x0, x1, y0, y1 = self.body
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"robot body box must be (x_min, x_max, y_min, y_max) with min < max, got {self.body}")
        if self.decimate < 1:
            raise ValueError(f"decimate must be >= 1, got {self.decimate}")
        if self.min_spacing_m < 0:
            raise ValueError(f"min_spacing_m must be >= 0, got {self.min_spacing_m}")


@dataclass
class Hits:
    """World-frame hits of one scan, and what was dropped on the way."""

    points: np.ndarray  # (N, 2) world frame, metres
    ranges_m: np.ndarray  # (N,) the beams' ranges, for plotting and checks
    error_codes: int = 0
    out_of_range: int = 0
    self_hits: int = 0
    decimated: int = 0
    counts: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.points)


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def scan_to_robot_frame(ranges_m: np.ndarray, angles: np.ndarray, mount: LidarMount) -> np.ndarray:
    a = -angles if mount.upside_down else angles
    p_s = np.column_stack([ranges_m * np.cos(a), ranges_m * np.sin(a)])
    return p_s @ rotation(mount.yaw).T + (mount.x, mount.y)


def scan_to_hits(
    ranges_mm, angles, robot_pose, mount: LidarMount = LidarMount(), filt: LidarFilter = LidarFilter()
) -> Hits:
    """Raw ranges in millimetres (error codes included) -> world-frame hits at `robot_pose` =
    (x, y, theta), or at one pose per beam ((N, 3): where the robot was as each was measured)."""
    raw = np.asarray(ranges_mm, dtype=float)
    angles = np.asarray(angles, dtype=float)
    if raw.shape != angles.shape or raw.ndim != 1:
        raise ValueError(f"ranges {raw.shape} and angles {angles.shape} must be matching 1-D arrays")
    poses = np.asarray(robot_pose, dtype=float)
    if poses.shape not in ((3,), (len(raw), 3)):
        raise ValueError(f"robot_pose must be (x, y, theta) or one per beam ({len(raw)}, 3), got shape {poses.shape}")
    r = raw / 1000.0
    finite = np.isfinite(r)
    error = finite & (r < filt.min_range_m)
    out = ~finite | (r > filt.max_range_m)
    ok = ~error & ~out
    beam = np.flatnonzero(ok)
    p_r = scan_to_robot_frame(r[ok], angles[ok], mount)
    x0, x1, y0, y1 = filt.body
    on_robot = (p_r[:, 0] >= x0) & (p_r[:, 0] <= x1) & (p_r[:, 1] >= y0) & (p_r[:, 1] <= y1)
    p_r, kept_r, beam = p_r[~on_robot], r[ok][~on_robot], beam[~on_robot]
    n_valid = len(p_r)
    if filt.decimate > 1:
        p_r, kept_r, beam = p_r[:: filt.decimate], kept_r[:: filt.decimate], beam[:: filt.decimate]
    if poses.ndim == 1:
        x, y, theta = (float(v) for v in poses)
        p_w = p_r @ rotation(theta).T + (x, y)
    else:
        P = poses[beam]
        c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
        p_w = np.column_stack([c * p_r[:, 0] - s * p_r[:, 1] + P[:, 0], s * p_r[:, 0] + c * p_r[:, 1] + P[:, 1]])
    if filt.min_spacing_m > 0 and len(p_w):
        cells = np.floor(p_w / filt.min_spacing_m).astype(np.int64)
        _, first = np.unique(cells, axis=0, return_index=True)
        first.sort()
        p_w, kept_r = p_w[first], kept_r[first]
    hits = Hits(p_w, kept_r, int(error.sum()), int(out.sum()), int(on_robot.sum()), n_valid - len(p_w))
    hits.counts = {
        "beams": len(raw),
        "hits": len(p_w),
        "error_codes": hits.error_codes,
        "out_of_range": hits.out_of_range,
        "self_hits": hits.self_hits,
        "decimated": hits.decimated,
    }
    return hits


SCAN_PERIOD_S = 0.1  # URG-04LX: 600 rpm
STEPS_PER_TURN = 1024


def _sweep_offset(scan) -> np.ndarray:
    """Each beam's measuring time relative to the middle beam's, seconds."""
    mid_step = float(scan.first_step + scan.cluster * len(scan.ranges_mm) / 2.0)
    return (np.asarray(scan.steps, dtype=float) - mid_step) / STEPS_PER_TURN * SCAN_PERIOD_S


DESKEW_SAMPLES = 9  # poses asked for across a sweep; the beams between are interpolated


def scan_time(scan, clock=None) -> float:
    """Host time at which the scan's middle beam was measured.

    The sensor stamps step 0 and sweeps 1024 steps per 100 ms, so the middle of steps
    first..last is (first + last) / 2 / 1024 of a turn later. With a `ClockSync` the sensor stamp
    is mapped to host time; without one the host's arrival time is used (later by the transfer).
    """
    mid_step = float(scan.first_step + scan.cluster * len(scan.ranges_mm) / 2.0)
    sweep = mid_step / STEPS_PER_TURN * SCAN_PERIOD_S
    if clock is None:
        return scan.host_time - (SCAN_PERIOD_S - sweep)
    return clock.to_host(scan.sensor_time, scan.host_time) + sweep


def scan_hits(
    scan, pose_at, clock=None, mount: LidarMount = LidarMount(), filt: LidarFilter = LidarFilter(), deskew: bool = True
):
    """(time of the middle beam, Hits) of a driver `Scan`. With `deskew` each beam is placed from
    the robot pose `pose_at(t)` of its own moment in the 100 ms sweep (a robot turning at 2 rad/s
    turns 0.07 rad between the middle and the ends); otherwise all from the middle beam's."""
    t = scan_time(scan, clock)
    if not deskew or len(scan.ranges_mm) < 2:
        return t, scan_to_hits(scan.ranges_mm, scan.angles, pose_at(t), mount, filt)
    return t, scan_to_hits(scan.ranges_mm, scan.angles, sweep_poses(scan, pose_at, t), mount, filt)


def sweep_poses(scan, pose_at, t: float) -> np.ndarray:
    """The robot's pose (N, 3) at each beam's moment of a driver `Scan` whose middle beam was
    measured at `t`: `pose_at` asked at DESKEW_SAMPLES moments of the sweep, the beams between
    interpolated (the heading the short way round)."""
    n = len(scan.ranges_mm)
    if n < 2:
        return np.tile(np.asarray(pose_at(t), dtype=float), (n, 1))
    offsets = _sweep_offset(scan)
    at = np.linspace(offsets[0], offsets[-1], DESKEW_SAMPLES)
    samples = np.array([pose_at(t + dt) for dt in at], dtype=float)
    samples[:, 2] = np.unwrap(samples[:, 2])
    return np.column_stack([np.interp(offsets, at, samples[:, k]) for k in range(3)])


def mount_poses(robot_poses: np.ndarray, mount: LidarMount) -> np.ndarray:
    """Where the sensor was, (N, 3) world x, y and the robot's heading, for robot poses (N, 3):
    the start of each beam of a scan whose angles are taken from the heading."""
    p = np.asarray(robot_poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    return np.column_stack([p[:, 0] + c * mount.x - s * mount.y, p[:, 1] + s * mount.x + c * mount.y, p[:, 2]])
