"""Wheel odometry: encoder counts of a differential-drive robot integrated into a pose.

Per interval, with wheel radius r, ticks per revolution N and track (wheel separation) L:

    d_l = 2 pi r dn_l / N,  d_r = 2 pi r dn_r / N
    d = (d_r + d_l) / 2,    d_theta = (d_r - d_l) / L
    x += d cos(theta + d_theta / 2),  y += d sin(theta + d_theta / 2),  theta += d_theta

Counters that wrap (a firmware's 16- or 32-bit registers) are unwrapped with `counter_bits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WheelGeometry:
    wheel_radius_m: float
    track_m: float
    ticks_per_rev: float

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "track_m", "ticks_per_rev"):
            if not getattr(self, name) > 0:
                raise ValueError(f"wheel geometry {name} must be positive, got {getattr(self, name)!r}")

    @property
    def metres_per_tick(self) -> float:
        return 2.0 * math.pi * self.wheel_radius_m / self.ticks_per_rev


# The robot of the Mines exp1.dat log, as its README states it: 2000 ticks a wheel revolution,
# wheel radius 77 mm, half axle 165 mm.
MINES_ROBOT = WheelGeometry(wheel_radius_m=0.077, track_m=0.330, ticks_per_rev=2000)


def unwrap_counts(counts, counter_bits: int | None) -> np.ndarray:
    c = np.asarray(counts, dtype=np.int64)
    if counter_bits is None or len(c) < 2:
        return c
    span = 1 << counter_bits
    d = np.diff(c)
    d = (d + span // 2) % span - span // 2  # the shortest way round the counter
    return np.concatenate([[c[0]], c[0] + np.cumsum(d)])


def wheel_increments(left_ticks, right_ticks, geom: WheelGeometry, counter_bits: int | None = None):
    """Per-interval travel d (m) and rotation d_theta (rad) from cumulative counts."""
    dl = np.diff(unwrap_counts(left_ticks, counter_bits)) * geom.metres_per_tick
    dr = np.diff(unwrap_counts(right_ticks, counter_bits)) * geom.metres_per_tick
    return (dr + dl) / 2.0, (dr - dl) / geom.track_m


def integrate(
    left_ticks, right_ticks, geom: WheelGeometry, start=(0.0, 0.0, 0.0), counter_bits: int | None = None
) -> np.ndarray:
    """Poses (K, 3) = (x, y, theta), one per count sample, starting at `start`."""
    d, dtheta = wheel_increments(left_ticks, right_ticks, geom, counter_bits)
    theta = start[2] + np.concatenate([[0.0], np.cumsum(dtheta)])
    mid = theta[:-1] + dtheta / 2.0
    x = start[0] + np.concatenate([[0.0], np.cumsum(d * np.cos(mid))])
    y = start[1] + np.concatenate([[0.0], np.cumsum(d * np.sin(mid))])
    return np.column_stack([x, y, theta])


class Odometry:
    """Incremental form for the runtime: feed cumulative counts, read the pose and wheel speeds."""

    def __init__(self, geom: WheelGeometry, counter_bits: int | None = None, start=(0.0, 0.0, 0.0)):
        self.geom = geom
        self.counter_bits = counter_bits
        self.pose = np.array(start, dtype=float)
        self._last: tuple[float, int, int] | None = None
        self.v = 0.0
        self.omega = 0.0
        self.t: float | None = None

    def restart(self) -> None:
        """Forget the reference counts (the counter restarted); the pose is kept."""
        self._last = None
        self.t = None

    def update(self, t: float, left: int, right: int, dt: float | None = None) -> tuple[float, float]:
        """(d, d_theta) since the previous sample; the first sample only sets the reference.
        `dt`: the time between the two samples on the clock that counted the ticks (the
        firmware's), when known; the host's arrival times jitter and would make the speeds do so."""
        if self._last is None:
            self._last = (t, left, right)
            self.t = t
            return 0.0, 0.0
        t0, l0, r0 = self._last
        if t <= t0:
            raise ValueError(f"odometry sample at t={t} is not after the previous one at t={t0}")
        pair = wheel_increments([l0, left], [r0, right], self.geom, self.counter_bits)
        d, dtheta = float(pair[0][0]), float(pair[1][0])
        mid = self.pose[2] + dtheta / 2.0
        self.pose += (d * math.cos(mid), d * math.sin(mid), dtheta)
        span = dt if dt is not None and dt > 0 else t - t0
        self.v, self.omega = d / span, dtheta / span
        self._last = (t, left, right)
        self.t = t
        return d, dtheta
