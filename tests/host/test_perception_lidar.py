"""LIDAR perception: scan -> world-frame hits, filters, the real log end to end, a simulated world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curlnav.drivers.fakes.urg import FakeUrg04lx, RaycastSource
from curlnav.drivers.urg04lx import Urg04lx, step_angle
from curlnav.perception.lidar import LidarFilter, LidarMount, scan_to_hits
from curlnav.perception.replay import DEFAULT_LOG, plot_replay, replay_log

pytestmark = pytest.mark.timeout(60)

NO_BODY = LidarFilter(body=(-0.01, 0.0, -0.01, 0.0))


def test_one_beam_lands_where_the_geometry_says():
    # Robot at (1, 2) facing +y; sensor 0.145 m ahead; beam straight ahead, 1 m.
    hits = scan_to_hits([1000], [0.0], (1.0, 2.0, math.pi / 2), LidarMount(x=0.145), NO_BODY)
    np.testing.assert_allclose(hits.points, [[1.0, 3.145]], atol=1e-12)
    # A beam 90 degrees to the left of a robot facing +x points to +y.
    hits = scan_to_hits([500], [math.pi / 2], (0.0, 0.0, 0.0), LidarMount(x=0.0), NO_BODY)
    np.testing.assert_allclose(hits.points, [[0.0, 0.5]], atol=1e-12)


def test_mount_yaw_and_upside_down_mount():
    left = scan_to_hits([1000], [math.pi / 2], (0, 0, 0), LidarMount(x=0, upside_down=True), NO_BODY)
    np.testing.assert_allclose(left.points, [[0.0, -1.0]], atol=1e-12)  # mirrored: left becomes right
    back = scan_to_hits([1000], [0.0], (0, 0, 0), LidarMount(x=0, yaw=math.pi), NO_BODY)
    np.testing.assert_allclose(back.points, [[-1.0, 0.0]], atol=1e-12)


def test_error_codes_out_of_range_and_self_hits_are_dropped_and_counted():
    ranges = [0, 1, 7, 19, 100, 1000, 5600, 5601, 60000]
    angles = np.zeros(len(ranges))
    hits = scan_to_hits(ranges, angles, (0, 0, 0), LidarMount(x=0.0), LidarFilter(body=(-0.2, 0.2, -0.2, 0.2)))
    assert hits.error_codes == 4 and hits.out_of_range == 2 and hits.self_hits == 1
    np.testing.assert_allclose(sorted(hits.ranges_m), [1.0, 5.6])
    nan = scan_to_hits([np.nan, 2000], [0.0, 0.0], (0, 0, 0), LidarMount(x=0.0), NO_BODY)
    assert nan.out_of_range == 1 and len(nan) == 1


def test_decimation_and_spacing():
    angles = np.linspace(-0.5, 0.5, 101)
    dense = scan_to_hits(np.full(101, 2000), angles, (0, 0, 0), LidarMount(x=0), NO_BODY)
    every4 = scan_to_hits(
        np.full(101, 2000), angles, (0, 0, 0), LidarMount(x=0), LidarFilter(body=NO_BODY.body, decimate=4)
    )
    spaced = scan_to_hits(
        np.full(101, 2000), angles, (0, 0, 0), LidarMount(x=0), LidarFilter(body=NO_BODY.body, min_spacing_m=0.1)
    )
    assert len(dense) == 101 and len(every4) == 26 and every4.decimated == 75
    cells = np.floor(spaced.points / 0.1).astype(int)
    assert 15 <= len(spaced) <= 30 and len(np.unique(cells, axis=0)) == len(spaced)  # a 2 m arc, one hit per cell


@pytest.mark.parametrize(
    "kwargs,problem",
    [
        ({"min_range_m": 1.0, "max_range_m": 0.5}, "min < max"),
        ({"body": (0.2, -0.2, -0.2, 0.2)}, "body box"),
        ({"decimate": 0}, "decimate"),
    ],
)
def test_bad_filter_settings_are_refused(kwargs, problem):
    with pytest.raises(ValueError, match=problem):
        LidarFilter(**kwargs)


def test_mismatched_ranges_and_angles_are_refused():
    with pytest.raises(ValueError, match="matching"):
        scan_to_hits([1, 2, 3], [0.0, 1.0], (0, 0, 0))


# -- the real log, end to end --------------------------------------------------------------------
@pytest.fixture(scope="module")
def replay():
    if not DEFAULT_LOG.exists():
        pytest.skip(f"real URG log not found at {DEFAULT_LOG}")
    return replay_log(DEFAULT_LOG)


def test_real_log_goes_through_cleanly(replay):
    assert replay.totals["scans"] == len(replay.log) == 756
    stats = replay.driver_stats
    assert stats.dropped_scans == 0 and stats.checksum_errors == 0 and stats.garbage_lines == 0
    np.testing.assert_array_equal(replay.scans_mm, replay.log.ranges_mm)
    filt = LidarFilter()
    for raw, hits in zip(replay.scans_mm, replay.hits):
        valid = int(((raw >= 20) & (raw <= 5600)).sum())
        assert len(hits) + hits.self_hits == valid  # every kept hit is a real distance, no error code
        assert hits.error_codes == int((raw < 20).sum())
        assert (hits.ranges_m >= filt.min_range_m).all() and np.isfinite(hits.points).all()
    # The README: about 55 % of the readings are error codes.
    assert replay.totals["error_codes"] / replay.totals["beams"] == pytest.approx(0.55, abs=0.02)


def test_real_log_lidar_axes_agree_with_the_odometry(replay):
    assert replay.axes.ok and replay.axes.margin > 1.3, replay.axes


def test_real_log_plot_is_written(replay, tmp_path):
    path = plot_replay(replay, 100, tmp_path / "scan.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 30_000
    with pytest.raises(ValueError, match="not in the log"):
        plot_replay(replay, 10_000, tmp_path / "x.png")


def test_odometry_trajectory_of_the_log(replay):
    # The robot drives a loop through the building and ends about 6.5 m from where it started.
    assert 40 < replay.totals["path_length_m"] < 50
    assert np.isfinite(replay.poses).all()
    assert 5 < np.hypot(*replay.poses[-1, :2]) < 8


# -- a simulated world, through the fake URG and the driver -------------------------------------------
def test_hits_of_a_simulated_world_lie_on_its_obstacles():
    from curlnav.drivers.fakes.simlidar import sensor_pose, urg_raycaster
    from curlnav.sim.world import World

    circles = np.array([[2.0, 0.5, 0.3], [-1.0, 2.0, 0.2], [0.5, -2.5, 0.4]])
    world = World(circles=circles)
    robot = (0.3, -0.2, 0.4)
    mount = LidarMount(x=0.145)
    source = RaycastSource(urg_raycaster(world), pose_fn=lambda t: sensor_pose(robot, mount.x))
    with FakeUrg04lx(source, scan_period=0.01) as fake, Urg04lx(fake.path, timeout=0.5) as urg:
        urg.start()
        scan = urg.read_scan()
    np.testing.assert_allclose(scan.angles, step_angle(np.arange(44, 726)))
    hits = scan_to_hits(scan.ranges_mm, scan.angles, robot, mount)
    assert len(hits) > 40
    d = (
        np.hypot(hits.points[:, None, 0] - circles[None, :, 0], hits.points[:, None, 1] - circles[None, :, 1])
        - circles[:, 2]
    )
    assert np.abs(d).min(axis=1).max() < 0.002  # on a surface, to the millimetre of the encoding


def test_hits_use_the_pose_at_the_scan_time_not_the_latest():
    from curlnav.drivers.urg04lx import Scan
    from curlnav.estimation.history import ClockSync, PoseHistory
    from curlnav.perception.lidar import scan_hits, scan_time

    history = PoseHistory()
    for k in range(30):  # driving along +x at 1 m/s
        history.add(100.0 + 0.01 * k, 0.01 * k, 0.0, 0.0)
    clock = ClockSync()
    clock.to_host(5.0, 100.02)  # the sensor clock runs 95.02 s behind the host's
    ranges = np.full(682, 1000)
    scan = Scan(ranges, 44, 1, 5100, 5.1, 100.29, 1)  # stamped 5.100 s, arrived at 100.29 s
    t = scan_time(scan, clock)
    assert t == pytest.approx(100.12 + 385 / 1024 * 0.1)  # step 0 at 100.12 s, the middle beam later
    t2, hits = scan_hits(scan, history.at, clock, LidarMount(x=0.0), NO_BODY)
    front = hits.points[np.argmin(np.abs(scan.angles))]
    assert t2 == t and front[0] == pytest.approx(history.at(t)[0] + 1.0, abs=0.01)
    assert abs(front[0] - (history.at(100.29)[0] + 1.0)) > 0.1  # the newest pose would be 13 cm off


def test_lidar_replay_command_refuses_bad_input(tmp_path, capsys):
    from curlnav.cli import main

    assert main(["lidar-replay", "--log", str(tmp_path / "missing.dat")]) == 2
    assert "missing.dat not found" in capsys.readouterr().err
    bad = tmp_path / "short.dat"
    bad.write_text("1 2 3 4\n")
    assert main(["lidar-replay", "--log", str(bad)]) == 2
    assert "short.dat:1: 4 tokens" in capsys.readouterr().err
    assert main(["lidar-replay", "--ticks-per-rev", "0"]) == 2


def test_a_swept_scan_of_a_turning_robot_lands_on_the_obstacles_where_perception_puts_it():
    """The twin's fake URG casts each part of the sweep from the pose of its moment; perception
    projects the scan from the pose at the middle beam's time. Turning at 2 rad/s, the hits
    land on the surfaces; a scan cast from one pose (at sending) would put them 62 ms of turn
    away."""
    from curlnav.drivers.fakes.simlidar import sensor_pose, swept_urg_raycaster, urg_raycaster
    from curlnav.drivers.urg04lx import Scan
    from curlnav.perception.lidar import SCAN_PERIOD_S, scan_hits, scan_time
    from curlnav.sim.world import World

    world = World(circles=[[3.0, 0.0, 0.3], [0.0, 3.0, 0.3], [-2.5, 1.5, 0.3], [2.0, -2.0, 0.3]])
    omega, sent = 2.0, 1.0

    def pose_at(t):  # turning on the spot
        return (0.0, 0.0, omega * t)

    mount = LidarMount()
    ranges = swept_urg_raycaster(world)(lambda before: sensor_pose(pose_at(sent - before), mount.x))
    one_pose = urg_raycaster(world)(sensor_pose(pose_at(sent), mount.x))

    def surface_error(r, deskew=True):
        mm = np.where(np.isfinite(r), np.rint(r * 1000), 0).astype(np.int64)
        scan = Scan(mm, 44, 1, 0, 0.0, sent, 1)
        t, hits = scan_hits(scan, pose_at, None, mount, deskew=deskew)
        assert t == pytest.approx(scan_time(scan))
        pts = hits.points
        d = np.hypot(pts[:, None, 0] - world.circles[None, :, 0], pts[:, None, 1] - world.circles[None, :, 1])
        return np.abs(d - world.circles[None, :, 2]).min(axis=1), len(pts)

    swept, n = surface_error(ranges)
    assert n > 50
    # each beam placed from its own moment's pose: on the surface to the raycast's sector steps
    assert np.median(swept) < 0.01 and np.percentile(swept, 90) < 0.03
    # the middle beam's pose for all: the ends of the sweep are off by up to 50 ms of turn
    middle_only, _ = surface_error(ranges, deskew=False)
    assert np.percentile(middle_only, 90) > 3 * np.percentile(swept, 90)
    # a scan cast from one pose (at sending) is not what the sensor sees: 62 ms of turn off
    single, _ = surface_error(one_pose)
    assert np.median(single) > 5 * np.median(swept)
    assert SCAN_PERIOD_S == 0.1
