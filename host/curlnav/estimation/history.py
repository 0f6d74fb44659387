"""Pose at a past instant (a LIDAR scan's time) and sensor-clock to host-clock mapping.

A scan is stamped by the sensor's own millisecond timer; the host receives it later by the
transfer time. The smallest observed (host - sensor) difference is the closest estimate of the
clock offset (the fastest transfer), so host time of a reading = sensor time + that minimum.
"""

from __future__ import annotations

import bisect
from collections import deque

from curlnav.geometry import wrap_angle


class ClockSync:
    def __init__(self, drift_s_per_s: float = 1e-4):
        self.offset: float | None = None
        self.drift = drift_s_per_s
        self._last_host: float | None = None

    def to_host(self, sensor_time: float, host_time: float) -> float:
        """Host time of a reading stamped `sensor_time` that arrived at `host_time`."""
        observed = host_time - sensor_time
        if self.offset is None or self._last_host is None:  # (both are set together)
            self.offset = observed
        else:
            # Let the minimum creep up slowly so a drifting sensor clock is followed.
            self.offset += self.drift * (host_time - self._last_host)
            self.offset = min(self.offset, observed)
        self._last_host = host_time
        return sensor_time + self.offset


class PoseHistory:
    """Recent poses (t, x, y, theta); `at(t)` interpolates, turning the short way round."""

    def __init__(self, horizon_s: float = 3.0, max_extrapolation_s: float = 0.1):
        self.horizon_s = horizon_s
        self.max_extrapolation_s = max_extrapolation_s
        self._t: deque[float] = deque()
        self._p: deque[tuple[float, float, float]] = deque()

    def add(self, t: float, x: float, y: float, theta: float) -> None:
        if self._t and t <= self._t[-1]:
            if t == self._t[-1]:
                self._p[-1] = (x, y, theta)
                return
            raise ValueError(f"pose at t={t} is older than the newest pose at t={self._t[-1]}")
        self._t.append(t)
        self._p.append((x, y, theta))
        while self._t and self._t[0] < t - self.horizon_s:
            self._t.popleft()
            self._p.popleft()

    def at_or(self, t: float, fallback: tuple[float, float, float]) -> tuple[float, float, float]:
        """`at(t)`, or `fallback` (the cycle's own pose) where the history does not cover t."""
        try:
            return self.at(t)
        except ValueError:
            return fallback

    def at(self, t: float) -> tuple[float, float, float]:
        if not self._t:
            raise ValueError("no pose recorded yet")
        if t < self._t[0] or t > self._t[-1] + self.max_extrapolation_s:
            raise ValueError(f"no pose for t={t:.3f}: history covers {self._t[0]:.3f}..{self._t[-1]:.3f} s")
        if t >= self._t[-1]:
            return self._p[-1]
        k = bisect.bisect_right(self._t, t)
        if k == 0:
            return self._p[0]
        t0, t1 = self._t[k - 1], self._t[k]
        (x0, y0, a0), (x1, y1, a1) = self._p[k - 1], self._p[k]
        f = (t - t0) / (t1 - t0)
        da = wrap_angle(a1 - a0)
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0), wrap_angle(a0 + f * da)
