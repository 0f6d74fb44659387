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
        if self.ekf.initialised:
            self.ekf.update_imu(t, yaw)
        else:
            self.alignment.add_imu(yaw)

    def on_encoders(self, t: float, left: int, right: int, dt: float | None = None) -> None:
        first = self.odometry.t is None
        self.odometry.update(t, left, right, dt)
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
