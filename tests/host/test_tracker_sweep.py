"""The mover tracker on a robot that drives and turns while its LIDAR sweeps: each beam is
measured from where the sensor was at its moment, the hits are placed from those poses (the
runtime deskews them), and the tracker casts an old scan's beams from them too. Cast from one
pose per scan, a turning robot's old beams point beside the posts they hit and fixed posts are
taken for movers (the lockstep twin's static run took 30 hits for movers)."""

import math
from pathlib import Path

import numpy as np
import pytest

import curlnav
from curlnav.bench.worlds import generate
from curlnav.planners import kernels as K
from curlnav.planners.base import Observation
from curlnav.planners.tracking import MoverTracker
from curlnav.sim.sensors import Lidar
from curlnav.sim.world import World, read_world_csv

BARN_DIR = Path(curlnav.__file__).parent / "data" / "worlds" / "barn"

MOUNT = (0.145, 0.0)  # the URG ahead of the axle, as on the robot


def _robot_at(t: float) -> np.ndarray:
    """Up the box, weaving: forward at 0.8 m/s, the heading swinging at up to 1.8 rad/s."""
    return np.array([-2.0 + 0.2 * math.sin(t), 3.0 + 0.8 * t, math.pi / 2 + 0.6 * math.sin(3 * t)])


def _sensor_at(t: float) -> np.ndarray:
    x, y, th = _robot_at(t)
    c, s = math.cos(th), math.sin(th)
    return np.array([x + c * MOUNT[0] - s * MOUNT[1], y + s * MOUNT[0] + c * MOUNT[1], th])


def _sweep_poses(lidar: Lidar, pose_at, t: float) -> np.ndarray:
    """The sensor's pose at each beam's moment of a sweep whose first beam is at `t`."""
    return np.array([pose_at(t + dt) for dt in lidar.beam_offsets_s])


def _urg(seed: int = 1) -> Lidar:
    return Lidar(fov_deg=240.0, steps=682, max_range_m=5.6, range_noise_m=0.01, dropout=0.01, seed=seed)


def _swept_run(world: World, one_pose: bool, steps: int = 30) -> tuple[int, int]:
    """(hits taken for movers, hits seen) over `steps` cycles of the weaving robot: each scan
    swept over the 100 ms before the cycle, its hits placed per beam; the tracker given each
    beam's pose, or (`one_pose`) the cycle's one sensor pose as it used to be."""
    lidar = _urg()
    tracker = MoverTracker()
    moving = seen = 0
    for k in range(1, steps + 1):
        t = 0.1 * k
        poses = _sweep_poses(lidar, _sensor_at, t - lidar.period_s)
        ranges = lidar.sweep(world, poses, t - lidar.period_s)
        obs = Observation(
            t,
            _robot_at(t),
            np.zeros(2),
            np.zeros(2),
            lidar.angles,
            ranges,
            lidar.hits(ranges, poses),
            sensor=MOUNT,
            range_max=lidar.max_range_m,
            beam_poses=poses,
        )
        at = obs.sensor_pose() if one_pose else obs.sensor_poses()
        tracked = tracker.update(t, at, obs.angles, obs.ranges, obs.hits, obs.range_max)
        moving += len(tracked.moving)
        seen += len(obs.hits)
    return moving, seen


def test_a_sweep_from_a_robot_standing_still_is_the_scan():
    world = generate("forest", 2, seed=2)[1].world
    lidar = Lidar(fov_deg=240.0, steps=682, max_range_m=5.6)
    pose = np.array([-2.0, 3.0, 1.2])
    ranges = lidar.sweep(world, np.tile(pose, (682, 1)), 0.0)
    np.testing.assert_allclose(ranges, lidar.scan(world, pose), rtol=1e-12, atol=1e-12)
    assert np.isfinite(ranges).sum() > 50


def test_a_turning_robots_sweep_puts_the_posts_where_they_are_only_when_placed_per_beam():
    world = World(circles=[[math.cos(a) * 2.0, math.sin(a) * 2.0, 0.1] for a in np.linspace(-2, 2, 9)])
    lidar = Lidar(fov_deg=240.0, steps=682, max_range_m=5.6)

    def turning(t):  # on the spot at 2 rad/s
        return np.array([0.0, 0.0, 2.0 * t])

    poses = _sweep_poses(lidar, turning, -0.05)
    ranges = lidar.sweep(world, poses, -0.05)
    centres = world.circles[:, :2]

    def off_surface(hits):
        return np.abs(np.hypot(*(hits[:, None, :] - centres[None]).transpose(2, 0, 1)).min(axis=1) - 0.1)

    assert off_surface(lidar.hits(ranges, poses)).max() < 1e-9
    assert off_surface(lidar.hits(ranges, poses[len(poses) // 2])).max() > 0.1  # one pose: beside


@pytest.mark.parametrize("kind", ["barn", "forest"])
def test_a_robot_weaving_through_fixed_posts_while_its_lidar_sweeps_sees_no_mover(kind):
    if kind == "barn":  # BARN world 10's posts, the robot weaving up its middle
        world = World(circles=read_world_csv(BARN_DIR / "world_010.csv").circles)
    else:
        world = generate("forest", 2, seed=2)[1].world
    moving, seen = _swept_run(world, one_pose=False)
    assert seen > 10000
    assert moving == 0
    if kind == "barn":
        # the same scans cast from the cycle's one sensor pose, as the tracker did before:
        # over a hundred hits on BARN's posts taken for movers
        moving_one_pose, _ = _swept_run(world, one_pose=True)
        assert moving_one_pose > 50, moving_one_pose


def test_a_mover_is_still_told_from_the_posts_by_a_weaving_robot():
    posts = [[2.0, 1.0, 0.1], [-1.0, 6.0, 0.1], [-3.5, 4.0, 0.15]]
    # crossing the robot's way 4 m up, right to left at 1 m/s
    world = World(circles=posts, movers=[[1.0, 6.5, -5.0, 6.5, 1.0, 0.2]])
    lidar = _urg()
    tracker = MoverTracker(horizon=1.0)
    for k in range(1, 16):
        t = 0.1 * k
        poses = _sweep_poses(lidar, _sensor_at, t - lidar.period_s)
        ranges = lidar.sweep(world, poses, t - lidar.period_s)
        tracked = tracker.update(t, poses, lidar.angles, ranges, lidar.hits(ranges, poses), lidar.max_range_m)
    mover = world.mover_positions(t - 0.05)[0]
    assert len(tracked.moving) > 3
    assert np.all(np.hypot(*(tracked.moving - mover).T) < 0.35)
    assert np.all(np.hypot(*(tracked.fixed - mover).T) > 0.2)
    [v] = tracked.velocities
    assert v == pytest.approx([-1.0, 0.0], abs=0.35)


def test_beam_poses_must_be_one_per_beam():
    lidar = Lidar(fov_deg=240.0, steps=682, max_range_m=5.6)
    ranges = lidar.scan(World(circles=[[2.0, 0.0, 0.1]]), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"one \(x, y, heading\) per beam \(682, 3\), got \(10, 3\)"):
        MoverTracker().update(0.0, np.zeros((10, 3)), lidar.angles, ranges, lidar.hits(ranges, (0, 0, 0)))


def test_the_benchmark_sweeps_its_lidar_and_its_tracker_sees_no_mover_in_a_fixed_world():
    """With `lidar_sweep` the benchmark's observation carries the pose each beam was cast from,
    its hits are placed from them, and the planner's tracker, driven through BARN world 10,
    takes none of them for a mover."""
    from curlnav.bench.nav import BenchSetup, run_world
    from curlnav.bench.worlds import NavWorld

    nav = NavWorld(
        name="barn-010",
        kind="barn",
        world=World(circles=read_world_csv(BARN_DIR / "world_010.csv").circles),
        reference_path_m=10.0,
    )
    seen = []

    def step(obs, planner):
        seen.append((obs.beam_poses, obs.pose.copy(), planner.tracker.moving_hits))
        return planner.step(obs)

    res = run_world(nav, "curlnav", BenchSetup(lidar_sweep=True), step_hook=step)
    assert res["outcome"] == "success"
    assert all(p is not None and p.shape == (720, 3) for p, _, _ in seen)
    # a driving robot's sweep: the first beams were cast from further back than the last
    moved = [np.hypot(*(p[-1, :2] - p[0, :2])) for p, _, _ in seen[5:]]
    assert max(moved) > 0.05
    assert seen[-1][2] == 0  # hits taken for movers in the whole run (before the last step)


def _runtime_cycle():
    from curlnav.runtime.config import config_from_dict
    from curlnav.runtime.cycle import control_cycle

    cfg = config_from_dict(
        {
            "robot": {"wheel_radius_m": 0.035, "track_m": 0.16, "ticks_per_rev": 1320.0},
            "lidar": {"port": "/dev/ttyACM0", "mount_x_m": MOUNT[0]},
            "imu": {"port": "/dev/ttyUSB0"},
            "uwb": {"port": "/dev/ttyACM1"},
            "firmware": {"port": "/dev/ttyACM2"},
            "guidance": {"planner": "curlnav"},
        },
        "robot.toml",
    )
    return control_cycle(cfg, (-2.0, 9.0))


def _jumpy_runtime_run(with_odom: bool, steps: int = 30) -> int:
    """Hits the runtime's planner takes for movers in a fixed world (BARN 10), the robot weaving
    up it, the estimate as a robot's is: a little behind the truth and corrected every cycle
    (a UWB fix, the IMU offset), within a degree or two and a few cm of it. The odometry frame
    (`with_odom`): the truth, shifted and turned (where the robot started counting), as smooth
    as the wheels and the IMU make it."""
    from curlnav.estimation.ekf import Estimate
    from curlnav.planners import OdomScan
    from curlnav.planners.base import Shift

    world = World(circles=read_world_csv(BARN_DIR / "world_010.csv").circles)
    cycle = _runtime_cycle()
    lidar = _urg()
    rng = np.random.default_rng(5)
    odom_frame = Shift((0.0, 0.0), (7.0, -3.0), 1.0)  # world -> odometry, for the truth
    before = np.zeros(3)
    for k in range(1, steps + 1):
        t = 1000.0 + 0.1 * k
        truth = _robot_at(0.1 * k)
        # this cycle's estimate: 20 ms behind (its readings come in late, as the twin's do)
        # and off by its last correction
        error = _robot_at(0.1 * k - 0.02) - truth
        error += np.array([*rng.normal(0.0, 0.02, 2), rng.normal(0.0, math.radians(0.5))])
        est_pose = truth + error

        # each beam's, as the runtime deskews: between the last cycle's estimate and this one's
        def est_at(u, k=k, error=error, before=before):
            w = min(max((u - 0.1 * (k - 1)) / 0.1, 0.0), 1.0)
            return _sensor_at(u) + (1.0 - w) * before + w * error

        before = error
        poses = _sweep_poses(lidar, est_at, 0.1 * k - lidar.period_s)
        true_poses = _sweep_poses(lidar, _sensor_at, 0.1 * k - lidar.period_s)
        ranges = lidar.sweep(world, true_poses, 0.1 * k - lidar.period_s)
        est = Estimate(t, *est_pose, 0.8, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
        odom = None
        if with_odom:
            o_poses = np.column_stack([odom_frame.points(true_poses[:, :2]), true_poses[:, 2] + 1.0])
            o_pose = np.array([*odom_frame.points(truth[:2])[0], truth[2] + 1.0])
            odom = OdomScan(o_pose, lidar.hits(ranges, o_poses), o_poses)
        cycle.step(est, lidar.hits(ranges, poses), None, (lidar.angles, ranges), poses, odom)
    return cycle.planner.tracker.moving_hits


def test_the_runtime_tracks_movers_in_the_odometry_frame_and_takes_no_fixed_post_for_one():
    """A robot's estimate is corrected between scans (half a degree is 4 cm at 5 m): compared in
    the world frame, posts seen through the corrections look like movers; the runtime hands
    the planner each scan in its odometry frame too, and there they do not."""
    assert _jumpy_runtime_run(with_odom=False) > 200  # what the estimate's lag and corrections do
    assert _jumpy_runtime_run(with_odom=True) == 0


def test_the_runtime_runs_the_mover_tracker_and_hands_it_the_odometry_frame():
    from curlnav.estimation.ekf import Estimate
    from curlnav.planners import OdomScan

    cycle = _runtime_cycle()
    assert cycle.planner.tracker is not None
    given = []
    step = cycle.planner.step
    cycle.planner.step = lambda obs: given.append(obs) or step(obs)
    lidar = _urg()
    world = World(circles=[[2.0, 0.3, 0.1]])
    poses = _sweep_poses(lidar, lambda t: (0.1 * t, 0.0, 0.5 * t), 99.9)
    ranges = lidar.sweep(world, poses, 99.9)
    est = Estimate(100.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
    odom = OdomScan(np.array([3.0, 1.0, 0.4]), lidar.hits(ranges, poses), poses)
    cmd = cycle.step(est, lidar.hits(ranges, poses), None, (lidar.angles, ranges), None, odom)
    assert not cmd.stop
    [obs] = given
    assert obs.odom is odom and obs.beam_poses is None
    np.testing.assert_array_equal(obs.odom_sensor_poses(), poses)


def test_the_runtimes_beam_poses_are_the_ones_its_hits_are_placed_from():
    from curlnav.drivers.urg04lx import Scan
    from curlnav.perception.lidar import LidarMount, mount_poses, scan_hits, scan_time, scan_to_hits, sweep_poses

    scan = Scan(np.full(682, 2000, dtype=np.int32), 44, 1, 0, 50.0, 50.0, 0)
    mount = LidarMount(x=0.2, y=0.05, yaw=0.1)

    def pose_at(t):  # turning at 1 rad/s while driving at 0.5 m/s
        return (0.5 * (t - 50.0), 0.0, 1.0 * (t - 50.0))

    t = scan_time(scan)
    robot = sweep_poses(scan, pose_at, t)
    _, hits = scan_hits(scan, pose_at, None, mount)
    np.testing.assert_array_equal(scan_to_hits(scan.ranges_mm, scan.angles, robot, mount).points, hits.points)
    assert robot[-1, 2] - robot[0, 2] == pytest.approx(681 / 1024 * 0.1, rel=1e-6)  # the sweep's turn
    sensor = mount_poses(robot, mount)
    c, s = np.cos(robot[:, 2]), np.sin(robot[:, 2])
    np.testing.assert_allclose(sensor[:, 0], robot[:, 0] + 0.2 * c - 0.05 * s)
    np.testing.assert_allclose(sensor[:, 1], robot[:, 1] + 0.2 * s + 0.05 * c)
    np.testing.assert_array_equal(sensor[:, 2], robot[:, 2])


def test_beam_poses_out_of_order_count_as_the_middle_beams_pose():
    """An estimate that jumps mid-sweep can give beam poses whose directions go backwards: the
    scan is then taken as cast from its middle beam's pose, never an error in the loop."""
    lidar = Lidar(fov_deg=240.0, steps=682, max_range_m=5.6)
    world = World(circles=[[2.0, 0.0, 0.1], [0.0, 2.0, 0.1]])
    ranges = lidar.scan(world, (0.0, 0.0, 0.0))
    poses = np.zeros((682, 3))
    poses[341:, 2] = -0.5  # the heading jumps back half a radian at the middle beam
    tracker = MoverTracker()
    tracker.update(0.0, poses, lidar.angles, ranges, lidar.hits(ranges, (0, 0, 0)))
    slot = tracker.newest_slot()
    assert tracker._ring[1] == 1 and not tracker._imeta[slot, K.SLOT_PER_BEAM]  # the one kept scan
    assert tracker._meta[slot, [K.SLOT_X, K.SLOT_Y, K.SLOT_TH]].tolist() == [0.0, 0.0, -0.5]


def test_a_fixed_post_once_taken_for_a_mover_is_let_go_when_it_shows_no_sign_of_moving():
    """One scan placed wrong (a late stamp, a jump of the pose) makes a standing post look like
    a mover; followed from cycle to cycle by position alone, it stayed one for good, and the
    robot standing beside it, its predictions round it, never moved again (the twin's barn-0
    with the host paused). With no hit on free space and no speed of its own for `coast` s, it
    is a fixed post again."""
    lidar = _urg()
    world = World(circles=[[1.5, 0.0, 0.1], [1.0, 1.2, 0.1]])
    tracker = MoverTracker()
    still = np.array([0.0, 0.0, 0.0])
    flagged = []
    for k in range(40):
        t = 0.1 * k
        ranges = lidar.scan(world, still)
        # the first scans placed 0.4 m to the left of where they were taken: their beams
        # passed where the posts now stand
        placed = still + (0.0, 0.4, 0.0) if k < 3 else still
        hits = lidar.hits(ranges, placed)
        flagged.append(len(tracker.update(t, placed, lidar.angles, ranges, hits, 5.6).moving))
    assert max(flagged[8:12]) > 0  # the posts are taken for movers once the wrong scans are old
    assert flagged[-10:] == [0] * 10  # and let go again
