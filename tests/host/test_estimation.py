"""State estimation: EKF, stale sensors, heading alignment, LIDAR axes check, odometry, pose history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curlnav.estimation import EkfConfig, PoseEkf, StaleEstimate, require_usable
from curlnav.estimation.alignment import AlignmentError, HeadingAlignment
from curlnav.estimation.history import ClockSync, PoseHistory
from curlnav.estimation.odometry import Odometry, WheelGeometry, integrate, unwrap_counts
from curlnav.estimation.simeval import run
from curlnav.geometry import wrap_angle
from curlnav.perception.axes import check_lidar_axes
from curlnav.perception.lidar import LidarMount

pytestmark = pytest.mark.timeout(60)

GEOM = WheelGeometry(wheel_radius_m=0.05, track_m=0.2, ticks_per_rev=1000)


# -- EKF --------------------------------------------------------------------------------------------
def driving_filter(t_end=5.0, speed=0.5, offset=0.2, uwb=True, imu_until=None):
    """A robot driving along +x at `speed`; perfect sensors; IMU frame rotated by `offset`."""
    ekf = PoseEkf()
    ekf.initialise(0.0, 0.0, 0.0, 0.0, offset)
    t = 0.0
    while t < t_end - 1e-9:
        t = round(t + 0.02, 6)
        ekf.update_odometry(t, speed, 0.0)
        if imu_until is None or t < imu_until:
            ekf.update_imu(t, 0.0 - offset)
        if uwb and round(t * 50) % 5 == 0:
            ekf.update_uwb(t, speed * t, 0.0)
    return ekf


def test_ekf_tracks_a_straight_drive():
    ekf = driving_filter()
    est = ekf.estimate(5.0)
    assert est.x == pytest.approx(2.5, abs=0.01) and abs(est.y) < 0.01
    assert abs(est.theta) < 1e-3 and est.v == pytest.approx(0.5, abs=0.01)
    assert est.imu_offset == pytest.approx(0.2, abs=0.01)
    assert est.usable and not est.degraded and est.reason == ""


def test_ekf_averages_uwb_noise_below_the_sensor_noise():
    rng = np.random.default_rng(1)
    ekf = PoseEkf()
    ekf.initialise(0.0, 1.0, 1.0, 0.0, 0.0)
    for k in range(1, 201):
        t = k * 0.1
        ekf.update_odometry(t, 0.0, 0.0)
        ekf.update_imu(t, 0.0)
        ekf.update_uwb(t, 1.0 + rng.normal(0, 0.1), 1.0 + rng.normal(0, 0.1))
    est = ekf.estimate(20.0)
    assert math.hypot(est.x - 1.0, est.y - 1.0) < 0.03


def test_uwb_outliers_are_rejected_and_counted():
    ekf = driving_filter()
    assert ekf.update_uwb(5.0, 4.5, 2.0) is False
    assert ekf.rejected_uwb == 1
    assert ekf.estimate(5.0).x == pytest.approx(2.5, abs=0.01)


def test_heading_wraps_through_pi():
    ekf = PoseEkf()
    ekf.initialise(0.0, 0.0, 0.0, math.pi - 0.01, 0.0)
    ekf.update_imu(0.02, -math.pi + 0.01)  # 0.02 rad away across the wrap, not 2 pi - 0.02
    assert abs(abs(ekf.estimate(0.02).theta) - math.pi) < 0.02


def test_stale_uwb_degrades_then_makes_the_estimate_unusable():
    ekf = driving_filter(t_end=5.0)
    for t in np.arange(5.02, 6.0, 0.02):
        ekf.update_odometry(t, 0.5, 0.0)
        ekf.update_imu(t, -0.2)
    est = ekf.estimate(6.0)
    assert "uwb" in est.stale and est.degraded and est.usable  # dead reckoning for a while
    for t in np.arange(6.02, 7.0, 0.02):
        ekf.update_odometry(t, 0.5, 0.0)
        ekf.update_imu(t, -0.2)
    est = ekf.estimate(7.0)
    assert not est.usable and "no UWB position for 2.00 s" in est.reason
    with pytest.raises(StaleEstimate, match="no UWB position"):
        require_usable(est)
    ekf.update_uwb(7.0, 3.5, 0.0)
    assert require_usable(ekf.estimate(7.0)).usable


def late_readings_run(lag: float, speed=0.5, rate=3.0, t_end=3.0):
    """A robot driving a circle (speed m/s, turning `rate` rad/s): odometry of each moment as it
    happens, IMU headings and UWB fixes of exact values but delivered `lag` s late (a busy
    thread), each stamped with its own moment. Returns the worst heading (rad) and position
    (m) errors of the filter over the last second."""
    ekf = PoseEkf()
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)
    pending = []  # (delivery time, kind, stamp)
    worst_th = worst_xy = 0.0
    t = 0.0
    while t < t_end - 1e-9:
        t = round(t + 0.01, 6)
        ekf.update_odometry(t, speed, rate)
        if round(t * 100) % 2 == 0:
            pending.append((t + lag, "imu", t))
        if round(t * 100) % 10 == 0:
            pending.append((t + lag, "uwb", t))
        for item in [p for p in pending if p[0] <= t + 1e-9]:
            pending.remove(item)
            _, kind, ts = item
            if kind == "imu":
                ekf.update_imu(ts, wrap_angle(rate * ts))
            else:
                r = speed / rate
                ekf.update_uwb(ts, r * math.sin(rate * ts), r * (1 - math.cos(rate * ts)))
        if t > t_end - 1.0:
            est = ekf.estimate(t)
            r = speed / rate
            worst_th = max(worst_th, abs(wrap_angle(est.theta - rate * t)))
            worst_xy = max(worst_xy, math.hypot(est.x - r * math.sin(rate * t), est.y - r * (1 - math.cos(rate * t))))
    return worst_th, worst_xy


def test_late_readings_are_applied_as_of_their_own_time():
    # Turning at 3 rad/s, a heading 20 ms old is 3.4 degrees behind and a fix 50 ms old 2.5 cm:
    # compared with the state now, they would pull the estimate back by about that much.
    # On time the filter is within 0.35 degrees and 4 mm (its constant-speed model on a circle);
    # late, it must be as good (applied at the filter's time: 2.2 degrees and 9 mm at 20 ms).
    on_time_th, on_time_xy = late_readings_run(0.0)
    assert on_time_th < math.radians(0.5) and on_time_xy < 0.005
    for lag in (0.02, 0.05):
        th, xy = late_readings_run(lag)
        assert th < on_time_th + math.radians(0.05) and xy < on_time_xy + 0.001, (lag, math.degrees(th), xy)


def test_stale_imu_is_flagged():
    ekf = driving_filter(imu_until=4.0)
    est = ekf.estimate(5.0)
    assert est.stale == frozenset({"imu"}) and not est.usable and "no IMU heading" in est.reason


def test_ekf_needs_initialising_and_time_order():
    with pytest.raises(RuntimeError, match="initialise"):
        PoseEkf().update_uwb(0.0, 1.0, 1.0)
    ekf = driving_filter(t_end=1.0)
    ekf.update_imu(0.95, -0.2)  # 50 ms out of order: applied as of its own time
    assert ekf.t == pytest.approx(1.0)
    with pytest.raises(ValueError, match="backwards"):
        ekf.predict(0.5)
    with pytest.raises(ValueError, match="unknown sensors"):
        EkfConfig(max_age={"gps": 1.0})


# -- heading alignment ----------------------------------------------------------------------------
def straight_run(heading, offset, n=40, speed=0.3, rate=10.0, sigma=0.1, seed=0, turn=0.0):
    rng = np.random.default_rng(seed)
    align = HeadingAlignment(min_distance_m=1.0, sigma_uwb_m=sigma)
    for k in range(n):
        t = k / rate
        align.add_uwb(
            t,
            speed * t * math.cos(heading) + rng.normal(0, sigma),
            speed * t * math.sin(heading) + rng.normal(0, sigma),
        )
        align.add_imu(heading - offset + turn * k / n + rng.normal(0, 0.01))
    return align


def test_alignment_recovers_the_imu_offset():
    res = straight_run(heading=2.0, offset=math.radians(12), n=80).result()
    assert res is not None and res.distance_m == pytest.approx(2.4, abs=0.3)
    assert abs(res.offset_rad - math.radians(12)) < 3 * res.sigma_rad + 0.01
    assert res.heading_rad == pytest.approx(2.0, abs=0.1)


def test_alignment_is_robust_to_a_multipath_outlier():
    align = straight_run(heading=-1.0, offset=-0.3, n=80)
    align.fixes[40] = (align.fixes[40][0], align.fixes[40][1] + 0.8, align.fixes[40][2] - 0.6)
    res = align.result()
    assert abs(res.offset_rad + 0.3) < math.radians(3) and 76 <= res.fixes <= 79  # the outlier is out


def test_alignment_waits_for_enough_distance_and_refuses_a_turn():
    assert straight_run(0.0, 0.0, n=20).result() is None  # 0.6 m: not yet
    with pytest.raises(AlignmentError, match="turned by"):
        straight_run(0.0, 0.0, n=80, turn=0.5).result()


# -- LIDAR axes in a simulated world -------------------------------------------------------------------
def test_lidar_axes_check_catches_a_mirrored_mount():
    from curlnav.sim.sensors import Lidar
    from curlnav.sim.world import World

    rng = np.random.default_rng(3)
    world = World(circles=np.column_stack([rng.uniform(-4, 6, 40), rng.uniform(-4, 4, 40), np.full(40, 0.1)]))
    lidar = Lidar()
    poses = np.array([(0.05 * k, 0.02 * k, 0.03 * k) for k in range(30)])
    # The sensor is mounted upside down; the scans are real, the configuration says "normal".
    scans = []
    for p in poses:
        r = lidar.scan(world, p)[::-1]  # an upside-down sensor sweeps the other way
        scans.append(np.where(np.isfinite(r), np.rint(r * 1000), 0))
    check = check_lidar_axes(scans, lidar.angles, poses, LidarMount(x=0.0), max_pairs=10)
    assert check.best == "mirrored" and not check.ok
    fixed = check_lidar_axes(scans, lidar.angles, poses, LidarMount(x=0.0, upside_down=True), max_pairs=10)
    assert fixed.ok and fixed.margin > 2


# -- odometry ---------------------------------------------------------------------------------------
def test_odometry_straight_and_turn_in_place():
    ticks_per_m = 1000 / (2 * math.pi * 0.05)
    n = round(ticks_per_m)
    poses = integrate([0, n], [0, n], GEOM)
    np.testing.assert_allclose(poses[-1], [1.0, 0.0, 0.0], atol=2e-3)
    quarter = round(math.pi / 2 * 0.1 * ticks_per_m)  # each wheel travels (pi/2) * track/2
    poses = integrate([0, -quarter], [0, quarter], GEOM)
    np.testing.assert_allclose(poses[-1], [0.0, 0.0, math.pi / 2], atol=5e-3)


def test_odometry_unwraps_16_bit_counters():
    np.testing.assert_array_equal(unwrap_counts([65530, 2, 10], 16), [65530, 65538, 65546])
    odo = Odometry(GEOM, counter_bits=16)
    odo.update(0.0, 65500, 65500)
    d, dth = odo.update(0.1, 100, 100)
    assert d == pytest.approx(136 * GEOM.metres_per_tick) and dth == 0.0
    assert odo.v == pytest.approx(d / 0.1)
    with pytest.raises(ValueError, match="not after"):
        odo.update(0.1, 100, 100)
    with pytest.raises(ValueError, match="track_m must be positive"):
        WheelGeometry(0.05, 0.0, 1000)


# -- pose history and clocks ----------------------------------------------------------------------
def test_pose_history_interpolates_the_short_way_round():
    h = PoseHistory()
    h.add(0.0, 0.0, 0.0, math.pi - 0.1)
    h.add(1.0, 1.0, 2.0, -math.pi + 0.1)
    x, y, th = h.at(0.5)
    assert (x, y) == (0.5, 1.0) and abs(abs(th) - math.pi) < 1e-9
    with pytest.raises(ValueError, match="no pose for t=2.000"):
        h.at(2.0)
    with pytest.raises(ValueError, match="older"):
        h.add(0.5, 0, 0, 0)


def test_clock_sync_takes_the_fastest_transfer():
    sync = ClockSync()
    assert sync.to_host(10.0, 110.05) == pytest.approx(110.05)
    assert sync.to_host(10.1, 110.12) == pytest.approx(110.12)  # faster transfer: offset 100.02
    assert sync.to_host(10.2, 110.30) == pytest.approx(110.22, abs=1e-3)  # a slow one is not trusted


# -- accuracy in simulation ---------------------------------------------------------------------------
def test_simulated_accuracy_beats_the_raw_sensors():
    res = run(seed=0, duration=30.0)
    m = res.metrics()
    assert m["ekf"]["position_median_m"] < 0.05 < m["raw"]["position_median_m"]
    assert m["ekf"]["heading_median_deg"] < 2.0
    assert m["imu_offset_error_deg"]["at_end"] < 2.0  # the 12 degree misalignment is found
    assert m["rejected_uwb_outliers"] > 0


def test_simulated_uwb_outage_is_flagged_and_recovers():
    res = run(seed=2, duration=25.0, uwb_outage=(15.0, 18.0))
    by_time = {round(t, 2): (stale, usable) for t, stale, usable in res.stale}
    assert by_time[14.0] == (frozenset(), True)
    assert "uwb" in by_time[15.8][0] and by_time[15.8][1]  # degraded, dead reckoning
    assert not by_time[17.5][1]  # too old: the guidance must stop
    assert by_time[19.0] == (frozenset(), True)


def test_estimator_refuses_to_steer_until_aligned_then_tracks():
    from curlnav.estimation.estimator import Estimator, imu_yaw_from_heading_deg

    assert imu_yaw_from_heading_deg(90.0) == pytest.approx(-math.pi / 2)  # compass east of north: clockwise
    est = Estimator(GEOM)
    e = est.estimate(0.0)
    assert not e.usable and "aligning" in e.reason
    with pytest.raises(StaleEstimate, match="aligning"):
        require_usable(e)
    ticks_per_m = 1000 / (2 * math.pi * 0.05)
    heading_world = math.radians(30)
    imu_offset = math.radians(10)
    for k in range(101):  # 10 s at 0.3 m/s along 30 degrees
        t = k * 0.1
        d = 0.3 * t
        est.on_imu_heading_deg(t, -math.degrees(heading_world - imu_offset))
        est.on_encoders(t, round(d * ticks_per_m), round(d * ticks_per_m))
        est.on_uwb(t, d * math.cos(heading_world), d * math.sin(heading_world))
    assert est.aligned is not None and est.aligned.offset_rad == pytest.approx(imu_offset, abs=1e-3)
    e = require_usable(est.estimate(10.0))
    assert (e.x, e.y) == pytest.approx((3.0 * math.cos(heading_world), 3.0 * math.sin(heading_world)), abs=0.02)
    assert e.theta == pytest.approx(heading_world, abs=0.01) and e.v == pytest.approx(0.3, abs=0.02)


def test_estimation_eval_command(tmp_path, capsys):
    import json

    from curlnav.cli import main

    assert main(["estimation-eval", "--runs", "1", "--duration", "20", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "EKF (UWB+IMU+odometry)" in out and "raw UWB + aligned IMU" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["runs"] == 1 and metrics["ekf"]["position_median_m"] < metrics["raw"]["position_median_m"]
    assert (tmp_path / "run0.png").stat().st_size > 10_000
    assert main(["estimation-eval", "--runs", "0"]) == 2
    assert "--runs must be at least 1" in capsys.readouterr().err


def test_estimate_is_usable_right_after_the_alignment():
    from curlnav.estimation.estimator import Estimator

    est = Estimator(GEOM, alignment=HeadingAlignment(min_distance_m=1.0))
    t = 0.0
    while est.aligned is None and t < 10:
        t = round(t + 0.1, 3)
        est.on_imu_heading_deg(t, 0.0)
        est.on_uwb(t, 0.3 * t, 0.0)
    e = est.estimate(t)
    assert est.aligned is not None and e.usable and e.ages["uwb"] == 0.0 and e.ages["imu"] == 0.0


def test_estimator_takes_the_firmware_telemetry_across_the_int32_wrap():
    from curlnav.estimation.estimator import Estimator
    from curlnav.protocol.messages import Telemetry

    est = Estimator(GEOM)
    top = 2**31 - 1
    est.on_telemetry(0.0, Telemetry(0, top - 50, top - 50, 0, 0, 0, 0, 0, 0))
    est.on_telemetry(0.1, Telemetry(100, -(2**31) + 49, -(2**31) + 49, 0, 0, 0, 0, 0, 0))  # 100 ticks on, wrapped
    assert est.odometry.v == pytest.approx(100 * GEOM.metres_per_tick / 0.1)


def test_wheel_speeds_come_from_the_firmware_clock_not_the_arrival_times():
    from curlnav.estimation.estimator import Estimator
    from curlnav.protocol.messages import Telemetry

    est = Estimator(GEOM)
    rng = np.random.default_rng(4)
    speeds = []
    # 50 Hz telemetry, 20 ticks a frame, arriving with up to 15 ms of jitter (a loaded host)
    for k in range(50):
        arrival = 0.02 * k + rng.uniform(0.0, 0.015)
        est.on_telemetry(arrival, Telemetry(20 * k, 20 * k, 20 * k, 0, 0, 0, 0, 0, 0))
        if k:
            speeds.append(est.odometry.v)
    assert np.allclose(speeds, 1000 * GEOM.metres_per_tick)  # 20 ticks / 20 ms, every time


def test_a_firmware_restart_is_a_fresh_reference_not_a_jump():
    from curlnav.estimation.estimator import Estimator
    from curlnav.protocol.messages import Telemetry

    est = Estimator(GEOM)
    est.on_telemetry(0.00, Telemetry(5000, 4000, 4000, 0, 0, 0, 0, 0, 0))
    est.on_telemetry(0.02, Telemetry(5020, 4010, 4010, 0, 0, 0, 0, 0, 0))
    moved = est.odometry.pose.copy()
    # the board reset: its clock and counters start again
    est.on_telemetry(0.04, Telemetry(3, 0, 0, 0, 0, 0, 0, 0, 0))
    np.testing.assert_array_equal(est.odometry.pose, moved)
    est.on_telemetry(0.06, Telemetry(23, 10, 10, 0, 0, 0, 0, 0, 0))
    assert est.odometry.v == pytest.approx(10 * GEOM.metres_per_tick / 0.02)
    assert est.odometry.pose[0] == pytest.approx(moved[0] + 10 * GEOM.metres_per_tick)


# -- the odometry frame ----------------------------------------------------------------------


def _drive(frame, t0: float, t1: float, v: float, omega: float, slip: float = 1.0, imu: bool = True, yaw0=0.0):
    """Wheel updates at 50 Hz and IMU headings at 100 Hz of a robot driving at v, turning at
    omega; the wheels report `slip` times the true turn (tracks skid)."""
    for k in range(round((t1 - t0) * 100) + 1):
        t = t0 + k * 0.01
        if imu:
            frame.on_imu(t, yaw0 + omega * (t - t0))
        if k % 2 == 0 and k > 0:
            frame.on_wheels(t, v * 0.02, slip * omega * 0.02, v, slip * omega)


def test_the_odometry_frame_turns_with_the_imu_not_with_skidding_tracks():
    from curlnav.estimation.estimator import OdometryFrame

    frame = OdometryFrame()
    _drive(frame, 100.0, 102.0, 0.5, 1.0, slip=1.6, yaw0=2.5)  # the IMU's own heading starts anywhere
    x, y, th = frame.pose(102.0)
    # a 1 m arc of radius 0.5 m turned by 2 rad, from (0, 0, 0)
    assert th == pytest.approx(2.0, abs=1e-6)
    assert (x, y) == pytest.approx((0.5 * math.sin(2.0), 0.5 * (1 - math.cos(2.0))), abs=0.01)


def test_the_odometry_frame_turns_with_the_wheels_across_a_gap_of_the_imu_and_never_jumps():
    from curlnav.estimation.estimator import OdometryFrame

    frame = OdometryFrame()
    _drive(frame, 0.0, 1.0, 0.4, 0.5)
    _drive(frame, 1.0, 2.0, 0.4, 0.5, slip=1.2, imu=False)  # the IMU silent for a second
    assert frame.pose(2.0)[2] == pytest.approx(0.5 + 0.6, abs=1e-6)  # the wheels' turn meanwhile
    frame.on_imu(2.01, 3.0)  # back, at a heading of its own: no jump
    frame.on_imu(2.02, 3.005)
    assert frame.pose(2.02)[2] == pytest.approx(1.1 + 0.005, abs=1e-6)


def test_the_odometry_frame_carries_the_pose_on_to_the_cycles_time():
    from curlnav.estimation.estimator import OdometryFrame

    frame = OdometryFrame()
    _drive(frame, 0.0, 1.0, 0.5, 2.0)
    x, y, th = frame.pose(1.0)
    later = frame.pose(1.03)  # 30 ms after the last readings: at their rates
    assert later[2] == pytest.approx(th + 2.0 * 0.03, abs=1e-6)
    assert math.hypot(later[0] - x, later[1] - y) == pytest.approx(0.5 * 0.03, abs=1e-4)
    assert frame.pose(5.0)[2] == pytest.approx(th + 2.0 * 0.1, abs=1e-6)  # never more than 0.1 s on


def test_a_uwb_fix_corrects_the_estimate_and_leaves_the_odometry_frame_alone():
    from curlnav.estimation.estimator import Estimator

    est = Estimator(WheelGeometry(0.035, 0.16, 1320.0))
    est.ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(1, 51):  # straight on at 0.33 m/s
        t = 0.02 * k
        est.on_imu_heading_deg(t, 0.0)
        est.on_encoders(t, 40 * k, 40 * k)
    before = est.odom.pose(1.0)
    guess = est.estimate(1.0)
    est.on_uwb(1.0, guess.x + 0.3, guess.y - 0.2)
    moved = est.estimate(1.0)
    assert math.hypot(moved.x - guess.x, moved.y - guess.y) > 0.05
    assert est.odom.pose(1.0) == before
