"""Accuracy of the estimator in simulation, against ground truth, with realistic sensor noise.

A robot drives a straight start-up run (for the IMU heading alignment) and then a winding path.
Each sensor is simulated as the device reports it:
  - DWM1001 UWB: 10 Hz, Gaussian noise sigma 0.10 m per axis, occasional multipath outliers,
    millimetre resolution (dwm_pos_get's int32 mm);
  - BNO055 heading: 100 Hz, sigma 1 degree, a fixed frame offset unknown to the filter plus a slow
    drift, 1/16 degree resolution (the Euler registers);
  - wheel encoders: 50 Hz cumulative counts, whole ticks, per-wheel scale errors and slip that
    varies over about a second.
Readings go through `Estimator`, exactly as on the robot; the EKF's estimate is read at the
control rate (50 Hz). The baseline in the same run is the raw sensors (the
last UWB fix and the aligned IMU heading). An optional UWB outage checks the stale flags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curlnav.estimation.alignment import HeadingAlignment
from curlnav.estimation.ekf import EkfConfig
from curlnav.estimation.estimator import Estimator
from curlnav.estimation.odometry import WheelGeometry
from curlnav.geometry import wrap_angle

ROBOT = WheelGeometry(wheel_radius_m=0.035, track_m=0.17, ticks_per_rev=1200)


@dataclass(frozen=True)
class SensorNoise:
    uwb_sigma_m: float = 0.10
    uwb_rate_hz: float = 10.0
    uwb_outlier_prob: float = 0.02
    uwb_outlier_m: float = 0.8
    imu_sigma_deg: float = 1.0
    imu_rate_hz: float = 100.0
    imu_offset_deg: float = 12.0  # the IMU-to-world misalignment the filter must find
    imu_drift_deg_per_min: float = 0.5
    enc_rate_hz: float = 50.0
    enc_scale: tuple[float, float] = (1.015, 0.99)  # left, right: tyre wear, pressure
    enc_slip_sigma: float = 0.05  # relative slip of each wheel ...
    enc_slip_tau_s: float = 1.0  # ... varying over about a second (floor patches, turns)
    control_rate_hz: float = 50.0


@dataclass
class EvalResult:
    t: np.ndarray
    truth: np.ndarray  # (K, 3)
    ekf: np.ndarray  # (K, 3)
    raw: np.ndarray  # (K, 3) last UWB fix + aligned IMU heading
    offset_true: float
    offset_aligned: float
    offset_final: float
    stale: list = field(default_factory=list)  # (t, stale sensors, usable) per control tick
    rejected_uwb: int = 0
    alignment_time: float = 0.0

    def errors(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        est = getattr(self, which)
        pos = np.hypot(*(est[:, :2] - self.truth[:, :2]).T)
        head = np.abs(wrap_angle(est[:, 2] - self.truth[:, 2]))
        return pos, head

    def metrics(self) -> dict:
        out: dict[str, object] = {}
        for which in ("ekf", "raw"):
            pos, head = self.errors(which)
            out[which] = {
                "position_median_m": float(np.median(pos)),
                "position_p95_m": float(np.percentile(pos, 95)),
                "heading_median_deg": float(np.degrees(np.median(head))),
                "heading_p95_deg": float(np.degrees(np.percentile(head, 95))),
            }
        out["imu_offset_error_deg"] = {
            "after_alignment": float(np.degrees(abs(wrap_angle(self.offset_aligned - self.offset_true)))),
            "at_end": float(np.degrees(abs(wrap_angle(self.offset_final - self.offset_true)))),
        }
        out["rejected_uwb_outliers"] = self.rejected_uwb
        return out


def slowly_varying(rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float) -> np.ndarray:
    """First-order low-pass Gaussian noise with standard deviation `sigma` and time constant `tau`."""
    a = math.exp(-dt / tau)
    w = rng.normal(0.0, sigma * math.sqrt(1 - a * a), n)
    out = np.empty(n)
    acc = rng.normal(0.0, sigma)
    for i in range(n):
        acc = a * acc + w[i]
        out[i] = acc
    return out


def ground_truth(duration: float, dt: float, straight_s: float, rng: np.random.Generator):
    """Times and true (x, y, theta, v, omega): a straight run, then a random smooth winding path."""
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    freqs = rng.uniform(0.05, 0.25, 3)
    phases = rng.uniform(0, 2 * np.pi, 3)
    omega = sum(0.35 * np.sin(2 * np.pi * f * t + p) for f, p in zip(freqs, phases))
    v = 0.35 + 0.1 * np.sin(2 * np.pi * 0.03 * t)
    omega[t < straight_s] = 0.0
    v[t < straight_s] = 0.3
    theta0 = rng.uniform(-np.pi, np.pi)
    theta = theta0 + np.concatenate([[0.0], np.cumsum(omega[:-1] * dt)])
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(theta[:-1]) * dt)])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(theta[:-1]) * dt)])
    return t, np.column_stack([x, y, theta, v, omega])


def run(
    seed: int = 0,
    duration: float = 60.0,
    noise: SensorNoise = SensorNoise(),
    uwb_outage: tuple[float, float] | None = None,
    config: EkfConfig = EkfConfig(),
    geometry: WheelGeometry = ROBOT,
) -> EvalResult:
    rng = np.random.default_rng(seed)
    dt = 0.002  # ground truth at 500 Hz
    straight_s = 8.0  # the start-up run: about 2.4 m straight ahead
    t, gt = ground_truth(duration, dt, straight_s, rng)
    offset_true = math.radians(noise.imu_offset_deg) * (1 if seed % 2 == 0 else -1)
    drift = np.cumsum(rng.normal(0, math.radians(noise.imu_drift_deg_per_min) / math.sqrt(60 / dt), len(t)))

    # Cumulative wheel travel, with scale errors and slip, then whole ticks.
    half = geometry.track_m / 2
    wl = (gt[:, 3] - gt[:, 4] * half) * dt
    wr = (gt[:, 3] + gt[:, 4] * half) * dt
    slip_l = 1 + slowly_varying(rng, len(t), dt, noise.enc_slip_sigma, noise.enc_slip_tau_s)
    slip_r = 1 + slowly_varying(rng, len(t), dt, noise.enc_slip_sigma, noise.enc_slip_tau_s)
    ticks_l = np.floor(np.cumsum(wl * noise.enc_scale[0] * slip_l) / geometry.metres_per_tick).astype(np.int64)
    ticks_r = np.floor(np.cumsum(wr * noise.enc_scale[1] * slip_r) / geometry.metres_per_tick).astype(np.int64)

    def every(rate):
        return max(1, int(round(1.0 / (rate * dt))))

    uwb_k, imu_k, enc_k, ctl_k = (
        every(noise.uwb_rate_hz),
        every(noise.imu_rate_hz),
        every(noise.enc_rate_hz),
        every(noise.control_rate_hz),
    )
    est = Estimator(geometry, config, HeadingAlignment(min_distance_m=2.0, sigma_uwb_m=noise.uwb_sigma_m))
    out_t, out_truth, out_ekf, out_raw, stale = [], [], [], [], []
    for k in range(len(t)):
        now = t[k]
        x, y, th = gt[k, :3]
        if k % imu_k == 0:
            heading_cw = math.degrees(-(th - offset_true + drift[k])) + rng.normal(0, noise.imu_sigma_deg)
            est.on_imu_heading_deg(now, round(heading_cw * 16) / 16 % 360.0)  # the BNO055's 1/16 degree
        if k % uwb_k == 0 and not (uwb_outage and uwb_outage[0] <= now < uwb_outage[1]):
            fx, fy = x + rng.normal(0, noise.uwb_sigma_m), y + rng.normal(0, noise.uwb_sigma_m)
            if rng.random() < noise.uwb_outlier_prob:
                a = rng.uniform(0, 2 * np.pi)
                fx, fy = fx + noise.uwb_outlier_m * math.cos(a), fy + noise.uwb_outlier_m * math.sin(a)
            est.on_uwb(now, round(fx * 1000) / 1000, round(fy * 1000) / 1000)  # dwm_pos_get's millimetres
        if k % enc_k == 0:
            est.on_encoders(now, int(ticks_l[k]), int(ticks_r[k]))
        if est.aligned and k % ctl_k == 0:
            # aligned: the estimator has had a fix and a heading (the alignment needs both)
            assert est.last_fix is not None and est.last_yaw is not None
            e = est.estimate(now)
            out_t.append(now)
            out_truth.append((x, y, th))
            out_ekf.append(e.pose)
            out_raw.append((*est.last_fix, wrap_angle(est.last_yaw + est.aligned.offset_rad)))
            stale.append((now, e.stale, e.usable))
    if not est.aligned or est.aligned_at is None or est.ekf.X is None:
        raise RuntimeError("the heading alignment never completed: the straight run was too short")
    return EvalResult(
        np.array(out_t),
        np.array(out_truth),
        np.array(out_ekf),
        np.array(out_raw),
        offset_true,
        est.aligned.offset_rad,
        float(est.ekf.X[5]),
        stale,
        est.ekf.rejected_uwb,
        est.aligned_at,
    )


def evaluate(seeds=range(5), duration: float = 60.0, noise: SensorNoise = SensorNoise()) -> dict:
    """Metrics over several runs, errors pooled over all control ticks of all runs."""
    results = [run(seed, duration, noise) for seed in seeds]
    pooled: dict[str, object] = {}
    for which in ("ekf", "raw"):
        pos = np.concatenate([r.errors(which)[0] for r in results])
        head = np.concatenate([r.errors(which)[1] for r in results])
        pooled[which] = {
            "position_median_m": float(np.median(pos)),
            "position_p95_m": float(np.percentile(pos, 95)),
            "heading_median_deg": float(np.degrees(np.median(head))),
            "heading_p95_deg": float(np.degrees(np.percentile(head, 95))),
        }
    pooled["imu_offset_error_deg"] = {
        "after_alignment_max": max(r.metrics()["imu_offset_error_deg"]["after_alignment"] for r in results),
        "at_end_max": max(r.metrics()["imu_offset_error_deg"]["at_end"] for r in results),
    }
    pooled["runs"] = len(results)
    pooled["samples"] = int(sum(len(r.t) for r in results))
    pooled["seconds_per_run"] = duration
    return {"pooled": pooled, "results": results}


def plot_run(res: EvalResult, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))
    ax1.plot(res.raw[:, 0], res.raw[:, 1], ".", ms=2, color="0.6", label="UWB fixes (raw)")
    ax1.plot(res.truth[:, 0], res.truth[:, 1], "-", color="k", lw=1.5, label="ground truth")
    ax1.plot(res.ekf[:, 0], res.ekf[:, 1], "-", color="tab:orange", lw=1, label="EKF")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title("trajectory")
    for which, color in (("raw", "0.6"), ("ekf", "tab:orange")):
        pos, head = res.errors(which)
        ax2.plot(res.t, pos * 100, color=color, lw=1, label=f"{which} position [cm]")
        ax2.plot(res.t, np.degrees(head), "--", color=color, lw=1, label=f"{which} heading [deg]")
    ax2.set_xlabel("t [s]")
    ax2.set_ylim(0, 40)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_title("errors against ground truth")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
