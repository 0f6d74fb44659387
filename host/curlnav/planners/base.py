"""What every planner sees and says: one observation in, one wheel command out, every cycle.

A planner sees the robot's own state (pose, velocity, from the estimator) and the latest LIDAR
scan, both as raw ranges in the sensor frame and as world-frame hits. It never sees the world's
obstacle list. It answers with the two wheel multipliers (ratios of the robot's top speed, in
[-1, 1], the form the firmware takes) or with "no way through" when it has given up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


@dataclass(frozen=True)
class RobotSpec:
    """The robot the planner drives. Defaults: BARN's Clearpath Jackal (0.508 x 0.430 m,
    2 m/s); `track` is the Jackal's wheel separation."""

    length: float = 0.508  # along the heading, m
    width: float = 0.430  # across, m
    track: float = 0.376  # distance between left and right wheels, m
    max_speed: float = 2.0  # wheel speed at multiplier 1, m/s

    def __post_init__(self) -> None:
        for name in ("length", "width", "track", "max_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"robot {name} must be a positive number, got {v!r}")


@dataclass
class Observation:
    """One control cycle's input."""

    time: float  # s since the start
    pose: np.ndarray  # (3,) x, y, heading (world frame)
    velocity: np.ndarray  # (2,) world-frame velocity, m/s
    goal: np.ndarray  # (2,) world frame
    angles: np.ndarray  # (S,) beam angles relative to the heading, rad, right to left
    ranges: np.ndarray  # (S,) m, NaN where a beam returned nothing
    hits: np.ndarray  # (K, 2) the finite returns in the world frame
    soft: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))  # (M, 2) camera soft obstacles
    # where the beams start: the LIDAR's position in the robot frame (x forward, y left), m
    sensor: tuple[float, float] = (0.0, 0.0)
    range_max: float = math.inf  # m: a beam that returned nothing saw no further than this
    # (S, 3) where each beam started: the LIDAR's world pose (x, y, heading) at that beam's
    # moment, for a robot that moved during the sweep (a URG takes 100 ms per scan; `hits` are
    # then placed from these poses too). None: every beam from `sensor_pose()`.
    beam_poses: np.ndarray | None = None
    # The same cycle in the odometry frame, on a robot (None: a simulator's pose, the truth,
    # does not jump). The mover tracker compares scans there.
    odom: OdomScan | None = None

    def sensor_pose(self) -> np.ndarray:
        """The LIDAR's pose in the world frame (x, y, the robot's heading): where `angles` and
        `ranges` are measured from."""
        return _lidar_pose(self.pose, self.sensor)

    def sensor_poses(self) -> np.ndarray | tuple[float, float, float]:
        """Where the beams start: `beam_poses` (S, 3) when given, else the LIDAR's pose (x, y,
        the robot's heading) as a tuple of floats (what the mover tracker takes for one pose
        per scan: no array made every cycle)."""
        if self.beam_poses is None:
            return _lidar_xyh(self.pose, self.sensor)
        return np.asarray(self.beam_poses, dtype=float)

    def to_odom(self) -> Shift | None:
        """The change from the world frame to the odometry frame at this moment (None without
        `odom`)."""
        odom = self.odom
        return None if odom is None else Shift.between(self.pose, odom.pose)

    def odom_sensor_poses(self) -> np.ndarray | tuple[float, float, float]:
        """Where the beams start in the odometry frame: `odom.beam_poses` (S, 3) when given,
        else the LIDAR's pose from `odom.pose` (x, y, heading) as a tuple of floats."""
        odom = self.odom
        if odom is None:
            raise ValueError("no odometry frame in this observation")
        if odom.beam_poses is not None:
            return np.asarray(odom.beam_poses, dtype=float)
        return _lidar_xyh(odom.pose, self.sensor)


def _lidar_pose(pose, sensor: tuple[float, float]) -> np.ndarray:
    """The pose (x, y, heading) of a LIDAR mounted at `sensor` (robot frame) on a robot at `pose`."""
    return np.array(_lidar_xyh(pose, sensor))


def _lidar_xyh(pose, sensor: tuple[float, float]) -> tuple[float, float, float]:
    """_lidar_pose as a tuple of floats."""
    x, y, heading = float(pose[0]), float(pose[1]), float(pose[2])
    ox, oy = sensor
    if ox == 0.0 and oy == 0.0:  # a LIDAR on the centre: the robot's pose (the same numbers)
        return x, y, heading
    c, s = math.cos(heading), math.sin(heading)
    return x + c * ox - s * oy, y + s * ox + c * oy, heading


@dataclass
class OdomScan:
    """A cycle's scan in the odometry frame (`curlnav.estimation.estimator.OdometryFrame`: the
    wheels' travel along the IMU's heading, never corrected, so it drifts but does not jump):
    two scans a second apart agree there on where a fixed post is, to millimetres, where the
    estimate's corrections in between move them apart by centimetres."""

    pose: np.ndarray  # (3,) the robot's pose there at the cycle's time
    hits: np.ndarray  # (K, 2) the scan's returns placed from the odometry-frame poses
    beam_poses: np.ndarray | None = None  # (S, 3) the LIDAR's pose there at each beam's moment


@dataclass(frozen=True)
class Shift:
    """A rigid change of frame: a point p becomes R (p - origin) + to, R turning by `turn`."""

    origin: tuple[float, float]
    to: tuple[float, float]
    turn: float

    @classmethod
    def between(cls, pose, other) -> Shift:
        """The change that takes `pose` (x, y, heading) in one frame to `other` in another."""
        return cls((float(pose[0]), float(pose[1])), (float(other[0]), float(other[1])), float(other[2] - pose[2]))

    def inverse(self) -> Shift:
        return Shift(self.to, self.origin, -self.turn)

    def vectors(self, v: np.ndarray) -> np.ndarray:
        """(N, 2) directions or velocities, turned (not moved): (c x - s y, s x + c y)."""
        return self._shifted(v, False)

    def points(self, p: np.ndarray) -> np.ndarray:
        """(N, 2) points in the new frame: the offsets from `origin` turned, plus `to`."""
        return self._shifted(p, True)

    def _shifted(self, p: np.ndarray, move: bool) -> np.ndarray:
        from curlnav.planners import kernels  # (numba: only where a planner runs)

        c, s = math.cos(self.turn), math.sin(self.turn)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1, 2)
        (ox, oy), (tx, ty) = self.origin, self.to
        return kernels.shift_points(p, float(ox), float(oy), float(tx), float(ty), c, s, move)


@dataclass
class Command:
    """Wheel multipliers in [-1, 1] (fractions of the robot's top speed), what the planner was
    doing (for the logs), and whether it has given up ("no way through")."""

    left: float
    right: float
    mode: str = ""
    gave_up: bool = False


class Planner(Protocol):
    name: str

    @property
    def settings(self) -> DataclassInstance:
        """Its settings (a frozen dataclass: what `make_planner`'s overrides change)."""

    def reset(self, pose: np.ndarray, goal: np.ndarray) -> None:
        """Forget everything: a new run from `pose` to `goal`."""

    def step(self, obs: Observation) -> Command:
        """The command for this cycle."""


def clip_command(left: float, right: float) -> tuple[float, float]:
    """Scale a wheel pair down together (keeping the turn radius) so both fit in [-1, 1]."""
    peak = max(abs(left), abs(right), 1.0)
    return left / peak, right / peak


class PlannerClass(Protocol):
    """A planner's class: its settings' class, and the constructor from a robot and settings."""

    @property
    def Settings(self) -> type[DataclassInstance]: ...

    def __call__(self, robot: RobotSpec, settings: Any = None) -> Planner: ...
