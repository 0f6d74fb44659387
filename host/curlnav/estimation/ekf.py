"""Pose and velocity by an extended Kalman filter fusing UWB position, IMU heading and wheel odometry.

State  X = [x, y, theta, v, omega, b]: world position (m), heading (rad, counter-clockwise from
the world x axis), forward speed (m/s), turn rate (rad/s) and b, the offset between the IMU's
heading frame and the world's (the misalignment the paper met on the robot).

Prediction over dt (constant velocity, unicycle):
    x += v cos(theta) dt,  y += v sin(theta) dt,  theta += omega dt
with white acceleration noise on v and omega and a slow random walk on b.

Measurements:
    UWB (DWM1001)       z = [x, y] + R(theta) t_tag            R_uwb = sigma_uwb^2 I
    IMU (BNO055)        z = theta - b                          R_imu = sigma_imu^2
    odometry (encoders) z = [v, omega]                         R_odo = diag(sigma_v^2, sigma_w^2)
A reading a little older than the filter (ports deliver out of order, threads are late) is
compared with the state as it was at the reading's time (the model run back) and corrects the
state now. UWB fixes whose Mahalanobis distance exceeds the 99.9 % chi-square gate are rejected and counted.
When `reseed_after` fixes in a row are rejected, the filter is what is wrong (odometry that
drifted, a wheel that slipped): the position is re-seeded from the fix, and that is counted too.

Each sensor's last accepted measurement time is kept; `estimate(now)` (a prediction that leaves
the filter unchanged) flags the ones older than their limit, and `Estimate.usable` is False once position or heading is too old to steer on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from curlnav.geometry import wrap_angle

CHI2_2DOF_999 = 13.82  # 99.9 % gate for a 2-D innovation
_EYE6 = np.eye(6)
_EYE6.setflags(write=False)
SENSORS = ("uwb", "imu", "odometry")


@dataclass(frozen=True)
class EkfConfig:
    sigma_uwb_m: float = 0.10  # DWM1001: about 10 cm
    sigma_imu_rad: float = math.radians(1.5)
    sigma_odo_v: float = 0.03  # m/s, wheel slip and tick quantisation
    sigma_odo_w: float = 0.05  # rad/s
    accel_noise: float = 1.0  # m/s^2, process noise on v
    alpha_noise: float = 3.0  # rad/s^2, process noise on omega
    offset_walk: float = math.radians(0.05)  # rad/sqrt(s), IMU frame drift
    tag_offset: tuple[float, float] = (0.0, 0.0)  # UWB antenna in the robot frame, m
    gate: float = CHI2_2DOF_999
    reseed_after: int = 5  # consecutive rejected UWB fixes that re-seed the position from the fix
    # A sensor is stale beyond these ages (s); the estimate is unusable once position or heading is.
    max_age: dict = field(default_factory=lambda: {"uwb": 0.5, "imu": 0.2, "odometry": 0.2})
    max_position_age_s: float = 1.5  # dead reckoning on odometry + IMU is trusted this long
    max_heading_age_s: float = 0.5
    max_lag_s: float = 0.1  # readings up to this much older than the filter are still applied

    def __post_init__(self) -> None:
        for name in ("sigma_uwb_m", "sigma_imu_rad", "sigma_odo_v", "sigma_odo_w", "accel_noise", "alpha_noise"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EKF {name} must be positive, got {getattr(self, name)!r}")
        if not (isinstance(self.reseed_after, int) and self.reseed_after >= 1):
            raise ValueError(f"EKF reseed_after must be a whole number >= 1, got {self.reseed_after!r}")
        unknown = set(self.max_age) - set(SENSORS)
        if unknown:
            raise ValueError(f"EKF max_age names unknown sensors {sorted(unknown)}; known: {SENSORS}")


@dataclass(frozen=True)
class Estimate:
    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    imu_offset: float
    covariance: np.ndarray
    ages: dict  # seconds since each sensor's last accepted measurement (inf: never)
    stale: frozenset  # sensors older than their limit
    usable: bool  # fresh enough to steer on
    reason: str  # why not usable, or "" when it is

    @property
    def degraded(self) -> bool:
        return bool(self.stale)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.x, self.y, self.theta


class StaleEstimate(RuntimeError):
    """The estimate is too old to steer on: the robot must stop."""


def require_usable(est: Estimate) -> Estimate:
    if not est.usable:
        raise StaleEstimate(f"estimate at t={est.t:.3f} s is not usable: {est.reason}")
    return est


def _motion(X: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The state dt seconds on (dt < 0: back) by the constant-velocity unicycle model, and the
    model's Jacobian."""
    x, y, th, v, w, b = X
    c, s = math.cos(th), math.sin(th)
    moved = np.array([x + v * c * dt, y + v * s * dt, wrap_angle(th + w * dt), v, w, b])
    F = np.eye(6)
    F[0, 2], F[0, 3] = -v * s * dt, c * dt
    F[1, 2], F[1, 3] = v * c * dt, s * dt
    F[2, 4] = dt
    return moved, F


class PoseEkf:
    def __init__(self, config: EkfConfig = EkfConfig()):
        self.cfg = config
        self.X: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t: float | None = None
        self.last = {name: -math.inf for name in SENSORS}
        self.rejected_uwb = 0
        self.rejected_in_row = 0
        self.reseeded_uwb = 0

    @property
    def initialised(self) -> bool:
        return self.X is not None

    def initialise(
        self,
        t: float,
        x: float,
        y: float,
        theta: float,
        imu_offset: float,
        sigma_xy: float = 0.15,
        sigma_theta: float = math.radians(3),
        sigma_offset: float = math.radians(3),
    ) -> None:
        """Start from a known pose (e.g. the heading alignment at start-up)."""
        self.X = np.array([x, y, theta, 0.0, 0.0, imu_offset], dtype=float)
        self.P = np.diag([sigma_xy**2, sigma_xy**2, sigma_theta**2, 0.05**2, 0.05**2, sigma_offset**2])
        self.t = t

    def _require(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The state, its covariance and its time; RuntimeError before `initialise`."""
        if self.X is None or self.P is None or self.t is None:
            raise RuntimeError("the EKF needs initialise() (a start pose and IMU offset) before use")
        return self.X, self.P, self.t

    # -- prediction ----------------------------------------------------------------------------------
    def predict(self, t: float) -> float:
        """Move the filter to `t`; returns how much older than the filter a reading stamped `t`
        is (0 when it is not). Readings from different ports arrive a few milliseconds out of
        order: one up to `max_lag_s` older than the filter is applied as of its own time (the
        measurement compared with the state run back to it, `_as_of`). Much older is refused
        (the caller counts it and goes on)."""
        _, _, t0 = self._require()
        dt = t - t0
        if dt < 0:
            if dt < -self.cfg.max_lag_s:
                raise ValueError(
                    f"EKF time went backwards: {t} is {-dt:.3f} s before {t0} "
                    f"(more than max_lag_s = {self.cfg.max_lag_s} s)"
                )
            return -dt
        if dt > 0:
            self.X, self.P = self._predicted(dt)
            self.t = t
        return 0.0

    def _as_of(self, lag: float) -> tuple[np.ndarray, np.ndarray]:
        """The state `lag` s before the filter's time, the motion model run back without noise,
        and its Jacobian with respect to the state now: a reading of that moment is compared
        with the first and updates the state now through the second (turning at 3 rad/s, a
        heading 20 ms old is 3.4 degrees behind)."""
        X, _, _ = self._require()
        if lag == 0.0:
            return X, _EYE6
        return _motion(X, -lag)

    def _predicted(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State and covariance dt seconds after the filter's time (the filter unchanged)."""
        X0, P, _ = self._require()
        X, F = _motion(X0, dt)
        qa, qw, qb = self.cfg.accel_noise**2, self.cfg.alpha_noise**2, self.cfg.offset_walk**2
        # Discrete white-noise acceleration model for (position, v) and (theta, omega).
        Q = np.zeros((6, 6))
        Q[3, 3], Q[4, 4], Q[5, 5] = qa * dt, qw * dt, qb * dt
        Q[2, 2], Q[2, 4] = qw * dt**3 / 3, qw * dt**2 / 2
        Q[4, 2] = Q[2, 4]
        for i in (0, 1):
            Q[i, i] = qa * dt**3 / 3
        return X, F @ P @ F.T + Q

    def _update(self, z, h, H, R, angle_rows=()) -> float:
        """Standard EKF update; returns the squared Mahalanobis distance of the innovation."""
        X, P, _ = self._require()
        y = np.asarray(z, dtype=float) - h
        for i in angle_rows:
            y[i] = wrap_angle(float(y[i]))
        S = H @ P @ H.T + R
        Sinv = np.linalg.inv(S)
        d2 = float(y @ Sinv @ y)
        K = P @ H.T @ Sinv
        self.X = X = X + K @ y
        X[2] = wrap_angle(float(X[2]))
        I_KH = np.eye(6) - K @ H
        self.P = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric positive
        return d2

    # -- measurements -----------------------------------------------------------------------------
    def update_uwb(self, t: float, x: float, y: float) -> bool:
        """A DWM1001 fix; False if rejected by the gate (an outlier)."""
        then, F = self._as_of(self.predict(t))
        X, P, _ = self._require()
        th = then[2]
        ox, oy = self.cfg.tag_offset
        c, s = math.cos(th), math.sin(th)
        h = np.array([then[0] + c * ox - s * oy, then[1] + s * ox + c * oy])
        H = np.zeros((2, 6))
        H[0, 0] = H[1, 1] = 1.0
        H[0, 2], H[1, 2] = -s * ox - c * oy, c * ox - s * oy
        H = H @ F
        R = np.eye(2) * self.cfg.sigma_uwb_m**2
        innovation = np.array([x, y]) - h
        S = H @ P @ H.T + R
        if float(innovation @ np.linalg.solve(S, innovation)) > self.cfg.gate:
            self.rejected_uwb += 1
            self.rejected_in_row += 1
            if self.rejected_in_row < self.cfg.reseed_after:
                return False
            # the fixes agree with each other, not with the filter: start position afresh
            X[0] += innovation[0]
            X[1] += innovation[1]
            P[0:2, :] = 0.0
            P[:, 0:2] = 0.0
            P[0, 0] = P[1, 1] = self.cfg.sigma_uwb_m**2
            self.reseeded_uwb += 1
            self.rejected_in_row = 0
            self.last["uwb"] = max(t, self.last["uwb"])
            return True
        self.rejected_in_row = 0
        self._update([x, y], h, H, R)
        self.last["uwb"] = max(t, self.last["uwb"])
        return True

    def update_imu(self, t: float, imu_yaw: float) -> None:
        """IMU heading in the IMU's frame, counter-clockwise, radians."""
        then, F = self._as_of(self.predict(t))
        H = np.zeros((1, 6))
        H[0, 2], H[0, 5] = 1.0, -1.0
        h = np.array([then[2] - then[5]])
        self._update([imu_yaw], h, H @ F, np.array([[self.cfg.sigma_imu_rad**2]]), angle_rows=(0,))
        self.last["imu"] = max(t, self.last["imu"])

    def update_odometry(self, t: float, v: float, omega: float) -> None:
        self.predict(t)  # (speeds a moment old: the model keeps them constant, nothing to run back)
        X, _, _ = self._require()
        H = np.zeros((2, 6))
        H[0, 3] = H[1, 4] = 1.0
        R = np.diag([self.cfg.sigma_odo_v**2, self.cfg.sigma_odo_w**2])
        self._update([v, omega], X[[3, 4]], H, R)
        self.last["odometry"] = max(t, self.last["odometry"])

    # -- output ------------------------------------------------------------------------------------
    def estimate(self, now: float) -> Estimate:
        """The pose at `now`, predicted from the filter's latest reading. The filter itself is
        left where it is: a reading that arrives a moment later, stamped before `now`, is
        still applied (an estimate moving the filter forward would make it look stale)."""
        X0, P0, t0 = self._require()
        X, P = self._predicted(now - t0) if now > t0 else (X0, P0)
        ages = {name: max(0.0, now - self.last[name]) for name in SENSORS}
        stale = frozenset(n for n in SENSORS if ages[n] > self.cfg.max_age.get(n, math.inf))
        # Without UWB, odometry and IMU dead-reckon the position, but only for a while.
        reasons = []
        if ages["uwb"] > self.cfg.max_position_age_s:
            reasons.append(f"no UWB position for {ages['uwb']:.2f} s (limit {self.cfg.max_position_age_s} s)")
        if ages["imu"] > self.cfg.max_heading_age_s:
            reasons.append(f"no IMU heading for {ages['imu']:.2f} s (limit {self.cfg.max_heading_age_s} s)")
        x, y, th, v, w, b = X
        return Estimate(
            now,
            float(x),
            float(y),
            float(th),
            float(v),
            float(w),
            float(b),
            P.copy(),
            ages,
            stale,
            not reasons,
            "; ".join(reasons),
        )
