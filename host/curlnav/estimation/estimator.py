"""The estimator the runtime uses: driver readings in, pose estimates out.

Until the start-up alignment has its straight run, readings go to `HeadingAlignment`; then the
EKF starts at the last UWB fix with the aligned heading and IMU offset, and every reading after
that goes to the filter. Before alignment, `estimate()` is flagged unusable ("aligning"), so the
guidance never steers on a pose it does not have. The BNO055 reports a clockwise compass
heading; the filter works in counter-clockwise radians: yaw = -radians(heading). Encoder counts
are the firmware telemetry's int32 counters, unwrapped across their wrap (`counter_bits`).
"""

from __future__ import annotations

import math

import numpy as np

from curlnav.estimation.alignment import HeadingAlignment, HeadingOffset
from curlnav.estimation.ekf import SENSORS, EkfConfig, Estimate, PoseEkf
from curlnav.estimation.odometry import Odometry, WheelGeometry
from curlnav.geometry import wrap_angle

MAX_TELEMETRY_GAP_S = 1.0  # longer between two TELEMETRY frames (firmware clock): start afresh


def imu_yaw_from_heading_deg(heading_deg: float) -> float:
    return wrap_angle(-math.radians(heading_deg))


IMU_GAP_S = 0.1  # IMU headings further apart than this: the turn between them is the wheels'


class OdometryFrame:
    """The robot's pose in the odometry frame: the wheels' travel along the IMU's own heading,
    started at (0, 0, 0) and never corrected by a UWB fix or by the IMU offset the filter
    estimates. It drifts slowly (centimetres per metre of wheel slip) and never jumps, so two
    scans a second apart, each placed from it, agree on where a fixed post is; placed from the
    estimate they disagree by its corrections in between (a fraction of a degree of heading is
    several centimetres at 5 m). The turn comes from the IMU's headings; across a gap in them
    (longer than IMU_GAP_S), from the wheels (skidding tracks over-report it, but only then)."""

    def __init__(self) -> None:
        self.x = self.y = self.theta = 0.0
        self._yaw: float | None = None  # the IMU's last heading, and when it came
        self._yaw_t = -math.inf
        self._rate = 0.0  # the turn rate between the IMU's last two headings, rad/s
        self._wheel_turn = 0.0  # the wheels' turn since the last heading, until it is overdue
        self._t: float | None = None  # the last wheel update: when, and the speeds then
        self._v = self._omega = 0.0

    def on_imu(self, t: float, yaw: float) -> None:
        if self._yaw is not None and 0.0 < t - self._yaw_t <= IMU_GAP_S:
            turn = wrap_angle(yaw - self._yaw)
            self.theta += turn
            self._rate = turn / (t - self._yaw_t)
        else:  # the first heading, or one after a gap the wheels have turned the frame across
            self._rate = 0.0
        self._yaw, self._yaw_t = yaw, t
        self._wheel_turn = 0.0

    def on_wheels(self, t: float, d: float, dtheta: float, v: float, omega: float) -> None:
        """A wheel update: `d` metres travelled and `dtheta` turned (used only while the IMU's
        next heading is overdue)."""
        if self._t is not None and t > self._t:  # only the part after the last heading
            self._wheel_turn += dtheta * min(max((t - self._yaw_t) / (t - self._t), 0.0), 1.0)
        if t - self._yaw_t > IMU_GAP_S:  # overdue: the wheels' turn since the last heading
            self.theta += self._wheel_turn
            self._wheel_turn = 0.0
        self.x += d * math.cos(self.theta)
        self.y += d * math.sin(self.theta)
        self._t, self._v, self._omega = t, v, omega

    def pose(self, t: float) -> tuple[float, float, float]:
        """The pose at `t`, carried on from the last readings (at most 0.1 s: a cycle's time is
        a little after them, as the filter's estimate is): the heading at the IMU's last turn
        rate (the wheels' without the IMU), the position at the wheels' speed."""
        if self._t is None:
            return self.x, self.y, self.theta
        dt = min(max(t - self._t, 0.0), 0.1)
        if t - self._yaw_t <= IMU_GAP_S:
            turn = self._rate * min(max(t - self._yaw_t, 0.0), 0.1)
        else:
            turn = self._wheel_turn + self._omega * dt
        th = self.theta + turn
        return self.x + self._v * dt * math.cos(th), self.y + self._v * dt * math.sin(th), th


class Estimator:
    def __init__(
        self,
        geometry: WheelGeometry,
        config: EkfConfig = EkfConfig(),
        alignment: HeadingAlignment | None = None,
        counter_bits: int | None = 32,
    ):
        self.ekf = PoseEkf(config)
        self.alignment = alignment or HeadingAlignment(min_distance_m=2.0, sigma_uwb_m=config.sigma_uwb_m)
        self.odometry = Odometry(geometry, counter_bits)
        self._fw_ms: int | None = None  # the last TELEMETRY's firmware time
        self.aligned: HeadingOffset | None = None
        self.aligned_at: float | None = None
        self.last_fix: tuple[float, float] | None = None
        self.last_yaw: float | None = None
        self.last_yaw_t = -math.inf
        self.odom = OdometryFrame()

    def on_uwb(self, t: float, x: float, y: float) -> None:
        self.last_fix = (x, y)
        if self.ekf.initialised:
            self.ekf.update_uwb(t, x, y)
            return
        self.alignment.add_uwb(t, x, y)
        res = self.alignment.result()
        if res is not None and self.last_yaw is not None:
            self.aligned, self.aligned_at = res, t
            self.ekf.initialise(
                t,
                x,
                y,
                wrap_angle(self.last_yaw + res.offset_rad),
                res.offset_rad,
                sigma_xy=self.ekf.cfg.sigma_uwb_m,
                sigma_offset=max(res.sigma_rad, math.radians(1)),
            )
            # The fix and the heading that started the filter count as its latest readings.
            self.ekf.last["uwb"] = t
            self.ekf.last["imu"] = self.last_yaw_t

    def on_imu_heading_deg(self, t: float, heading_deg: float) -> None:
        yaw = imu_yaw_from_heading_deg(heading_deg)
        self.last_yaw, self.last_yaw_t = yaw, t
        self.odom.on_imu(t, yaw)
        if self.ekf.initialised:
            self.ekf.update_imu(t, yaw)
        else:
            self.alignment.add_imu(yaw)

    def on_encoders(self, t: float, left: int, right: int, dt: float | None = None) -> None:
        first = self.odometry.t is None
        d, dtheta = self.odometry.update(t, left, right, dt)
        if not first:
            self.odom.on_wheels(t, d, dtheta, self.odometry.v, self.odometry.omega)
        if self.ekf.initialised and not first:
            self.ekf.update_odometry(t, self.odometry.v, self.odometry.omega)

    def on_telemetry(self, t: float, telemetry) -> None:
        """The firmware's TELEMETRY message (`curlnav.protocol.messages.Telemetry`): its
        cumulative int32 tick counts are the wheel odometry, over the firmware's own time_ms."""
        fw_ms = int(telemetry.time_ms)
        last, self._fw_ms = self._fw_ms, fw_ms
        dt = None if last is None else ((fw_ms - last) % (1 << 32)) / 1000.0
        if dt is not None and not 0.0 < dt <= MAX_TELEMETRY_GAP_S:
            # the firmware restarted (its clock and counters began again) or was silent for
            # long: the next frame is a fresh reference, not a move
            self.odometry.restart()
            self.odometry.update(t, telemetry.left_ticks, telemetry.right_ticks)
            return
        self.on_encoders(t, telemetry.left_ticks, telemetry.right_ticks, dt)

    def estimate(self, t: float) -> Estimate:
        if self.ekf.initialised:
            return self.ekf.estimate(t)
        ages = {name: math.inf for name in SENSORS}
        return Estimate(
            t,
            math.nan,
            math.nan,
            math.nan,
            0.0,
            0.0,
            math.nan,
            np.full((6, 6), np.nan),
            ages,
            frozenset(SENSORS),
            False,
            "aligning: drive straight for the start-up heading alignment",
        )
