"""The start-up check of the IMU's heading offset against the localisation frame.

The paper's robot had this integration bug: the IMU's initial heading did not match the
localisation frame. (The LIDAR's axes are checked by `curlnav.perception.axes`.)

IMU offset. While the robot drives straight at a steady speed, the UWB fixes follow
p(t) = p0 + u t; the direction phi of u is the robot's world heading, while the IMU reads
yaw_imu. The offset is b = phi - mean(yaw_imu) (so theta = yaw_imu + b), with
sigma_phi ~ sigma_uwb sqrt(12 / N) / D for N fixes over D metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle


class AlignmentError(RuntimeError):
    pass


@dataclass(frozen=True)
class HeadingOffset:
    offset_rad: float  # b: world heading = IMU yaw + b
    sigma_rad: float
    heading_rad: float  # the robot's world heading during the straight run
    distance_m: float
    fixes: int
    end_xy: tuple[float, float]


class HeadingAlignment:
    """Collect UWB fixes and IMU yaw during a straight start-up run; `result()` once far enough."""

    def __init__(
        self,
        min_distance_m: float = 1.0,
        max_turn_rad: float = math.radians(6.0),
        sigma_uwb_m: float = 0.10,
        min_fixes: int = 8,
    ):
        if min_distance_m <= 0 or min_fixes < 2:
            raise ValueError("alignment needs a positive distance and at least 2 fixes")
        self.min_distance_m = min_distance_m
        self.max_turn_rad = max_turn_rad
        self.sigma_uwb_m = sigma_uwb_m
        self.min_fixes = min_fixes
        self.fixes: list[tuple[float, float, float]] = []
        self.yaw: list[float] = []

    def add_uwb(self, t: float, x: float, y: float) -> None:
        self.fixes.append((t, x, y))

    def add_imu(self, yaw_rad: float) -> None:
        self.yaw.append(yaw_rad)

    def result(self) -> HeadingOffset | None:
        if len(self.fixes) < self.min_fixes or not self.yaw:
            return None
        f = np.asarray(self.fixes, dtype=float)
        t, p = f[:, 0] - f[0, 0], f[:, 1:]
        # Straight at constant speed: x and y are linear in time; their slopes give the direction
        # of travel. Fixes off the line by more than 3 sigma (UWB multipath) are dropped, twice.
        keep = np.ones(len(t), dtype=bool)
        for _ in range(3):
            if keep.sum() < self.min_fixes:
                return None
            A = np.column_stack([np.ones(keep.sum()), t[keep]])
            coef, *_ = np.linalg.lstsq(A, p[keep], rcond=None)
            resid = np.hypot(*(p - np.column_stack([np.ones(len(t)), t]) @ coef).T)
            keep = resid < 3.0 * self.sigma_uwb_m
        (x0, y0), (vx, vy) = coef
        duration = float(t[keep].max() - t[keep].min())
        distance = math.hypot(vx, vy) * duration
        if distance < self.min_distance_m:
            return None
        yaw = np.asarray(self.yaw)
        yaw_mean = math.atan2(np.sin(yaw).mean(), np.cos(yaw).mean())
        turn = float(np.abs(wrap_angle(yaw - yaw_mean)).max())
        if turn > self.max_turn_rad:
            raise AlignmentError(
                f"the robot turned by {math.degrees(turn):.1f} deg during the straight alignment run "
                f"(limit {math.degrees(self.max_turn_rad):.1f} deg)"
            )
        phi = math.atan2(vy, vx)
        n = int(keep.sum())
        sigma = self.sigma_uwb_m * math.sqrt(12.0 / n) / distance
        end = (x0 + vx * t[-1], y0 + vy * t[-1])
        return HeadingOffset(wrap_angle(phi - yaw_mean), sigma, phi, distance, n, end)
