"""The start-up check of the LIDAR's axes: is the sensor mounted as the configuration says?

Two scans taken a short drive apart must overlap once each is placed at its odometry pose. Each
candidate convention (as mounted, mirrored, turned by 90/180/270 degrees) is scored by the
median distance from each hit of one scan to the nearest hit of the other; the configured
convention must score best, or the mount is wrong. (The paper's robot had its LIDAR data built
with the wrong heading axes.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from curlnav.geometry import wrap_angle
from curlnav.perception.lidar import LidarFilter, LidarMount, scan_to_hits


class LidarAxesError(ValueError):
    """The scans cannot settle the check (too little motion, too few hits)."""


def candidate_mounts(mount: LidarMount) -> dict[str, LidarMount]:
    out = {"as mounted": mount, "mirrored": replace(mount, upside_down=not mount.upside_down)}
    for deg in (90, 180, 270):
        out[f"turned {deg} deg"] = replace(mount, yaw=wrap_angle(mount.yaw + math.radians(deg)))
    return out


def _median_nearest(a: np.ndarray, b: np.ndarray) -> float:
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1)
    return float(np.median(np.sqrt(d2.min(axis=1))))


@dataclass(frozen=True)
class AxesCheck:
    residual_m: dict[str, float]  # candidate -> median nearest-hit distance between paired scans
    best: str
    pairs: int

    @property
    def ok(self) -> bool:
        return self.best == "as mounted"

    @property
    def margin(self) -> float:
        """Second best / best residual: how clearly the winner wins."""
        ranked = sorted(self.residual_m.values())
        return ranked[1] / ranked[0] if ranked[0] > 0 else math.inf


def check_lidar_axes(
    scans_mm,
    angles,
    poses,
    mount: LidarMount,
    filt: LidarFilter | None = None,
    gap: int = 5,
    min_motion_m: float = 0.05,
    min_turn_rad: float = math.radians(3),
    max_pairs: int = 30,
    min_hits: int = 30,
) -> AxesCheck:
    """Score each axis convention over pairs of scans `gap` apart at their odometry poses."""
    filt = LidarFilter() if filt is None else filt
    scans_mm = np.asarray(scans_mm)
    poses = np.asarray(poses, dtype=float)
    if len(scans_mm) != len(poses):
        raise ValueError(f"{len(scans_mm)} scans but {len(poses)} poses")
    pairs = []
    for i in range(0, len(poses) - gap):
        j = i + gap
        moved = math.hypot(*(poses[j, :2] - poses[i, :2]))
        turned = abs(wrap_angle(float(poses[j, 2] - poses[i, 2])))
        if moved >= min_motion_m or turned >= min_turn_rad:
            pairs.append((i, j))
    if not pairs:
        raise LidarAxesError("no pair of scans with enough motion between them to check the LIDAR axes")
    pairs = pairs[:: max(1, len(pairs) // max_pairs)][:max_pairs]
    residual = {}
    for name, m in candidate_mounts(mount).items():
        scores = []
        for i, j in pairs:
            a = scan_to_hits(scans_mm[i], angles, poses[i], m, filt).points
            b = scan_to_hits(scans_mm[j], angles, poses[j], m, filt).points
            if len(a) >= min_hits and len(b) >= min_hits:
                scores.append(_median_nearest(a, b))
        if not scores:
            raise LidarAxesError(f"fewer than {min_hits} hits in every scan pair: cannot check the LIDAR axes")
        residual[name] = float(np.median(scores))
    best = min(residual, key=lambda k: residual[k])
    return AxesCheck(residual, best, len(pairs))
