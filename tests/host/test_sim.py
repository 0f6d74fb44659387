"""The simulator: kinematics, plants, world geometry, sensors, scenario files, the run loop,
every packaged scenario, and `curlnav sim` end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curlnav.cli import main
from curlnav.sim import (
    Camera,
    DiffDriveState,
    Footprint,
    IdealPlant,
    Lidar,
    MotorPlant,
    Plant,
    ScenarioError,
    World,
    euler_step,
    list_scenarios,
    load_barn_csv,
    load_scenario,
    run,
)
from curlnav.sim.runner import swept_poses
from curlnav.sim.world import points_in_polygon

SCENARIOS = [p.stem for p in list_scenarios()]
PAPER_SPARSE = Path(list_scenarios()[0]).parent / "paper-sparse.toml"


# -- kinematics -------------------------------------------------------------------------------


def test_straight_line_and_turn_in_place():
    s = euler_step(DiffDriveState(1.0, 2.0, math.pi / 2), 3.0, 3.0, 0.2, 0.1)
    assert (s.x, s.y, s.v, s.omega) == pytest.approx((1.0, 2.3, 3.0, 0.0))
    # omega = (V_R - V_L) / L, V = (V_L + V_R) / 2: spinning in place does not move the centre.
    s = euler_step(DiffDriveState(0.0, 0.0, 0.0), -0.5, 0.5, 0.2, 0.1)
    assert (s.x, s.y, s.v, s.omega, s.heading) == pytest.approx((0.0, 0.0, 0.0, 5.0, 0.5))
    # The heading stays wrapped to [-pi, pi).
    s = euler_step(DiffDriveState(0.0, 0.0, 3.0), -1.0, 1.0, 0.2, 0.1)
    assert s.heading == pytest.approx(4.0 - 2 * math.pi)


# -- plants -----------------------------------------------------------------------------------


def test_ideal_plant_is_ratio_times_cruise_and_refuses_bad_commands():
    p = IdealPlant(3.0)
    assert isinstance(p, Plant) and p.name == "ideal"
    assert p.apply(1.0, -0.5, 0.1) == (3.0, -1.5)
    for bad in ((1.5, 0.0), (0.0, float("nan")), (0.0, -1.01)):
        with pytest.raises(ValueError, match="multiplier"):
            p.apply(*bad, 0.1)
    with pytest.raises(ValueError, match="dt"):
        p.apply(0.0, 0.0, 0.0)


def test_motor_plant_first_order_response():
    p = MotorPlant(2.0, gamma=10.0)
    assert isinstance(p, Plant) and p.name == "motor"
    v_left, _ = p.apply(1.0, 1.0, 0.1)
    # Mean over the first step of 2 (1 - e^-10t): 2 (1 - (1 - e^-1) / 1).
    assert v_left == pytest.approx(2.0 * (1 - (1 - math.exp(-1.0))))
    assert p.v_left == pytest.approx(2.0 * (1 - math.exp(-1.0)))
    for _ in range(50):
        v_left, v_right = p.apply(1.0, 1.0, 0.1)
    assert (v_left, v_right) == pytest.approx((2.0, 2.0), abs=1e-6)
    p.reset()
    assert p.apply(0.0, 0.0, 0.1) == (0.0, 0.0)


def test_motor_plant_dead_band_and_asymmetry():
    p = MotorPlant(
        1.0,
        gamma=1e9,
        dead_band=0.1,
        gain_left_forward=1.0,
        gain_left_reverse=0.8,
        gain_right_forward=0.9,
        gain_right_reverse=0.7,
    )
    assert p.apply(0.09, -0.09, 1.0) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert p.apply(0.55, 0.55, 1.0) == pytest.approx((0.5, 0.45), abs=1e-6)
    assert p.apply(-1.0, -1.0, 1.0) == pytest.approx((-0.8, -0.7), abs=1e-6)
    with pytest.raises(ValueError, match="dead_band"):
        MotorPlant(1.0, dead_band=1.0)
    with pytest.raises(ValueError, match="gamma"):
        MotorPlant(1.0, gamma=0.0)


# -- world geometry ---------------------------------------------------------------------------

FP = Footprint(0.4, 0.2)  # 0.4 m along the heading, 0.2 m across


def test_footprint_against_circles_and_points():
    w = World(circles=[[1.0, 0.0, 0.3]])
    # Front edge 0.2 m ahead of the centre, circle's near side at x = 0.7: touching from 0.5 on.
    assert w.collides(FP, [(0.49, 0.0, 0.0), (0.51, 0.0, 0.0)]).tolist() == [False, True]
    # Turned 90 degrees the robot is only 0.1 m deep towards the circle.
    assert not w.collides(FP, [(0.55, 0.0, math.pi / 2)])[0]
    # Corner contact: the corner (0.2, 0.1) is 0.3 from the centre (0.2 + 0.3 cos 45, ...).
    c = 0.3 / math.sqrt(2)
    near = World(circles=[[0.2 + c - 0.01, 0.1 + c - 0.01, 0.3]])
    far = World(circles=[[0.2 + c + 0.01, 0.1 + c + 0.01, 0.3]])
    assert near.collides(FP, [(0, 0, 0)])[0] and not far.collides(FP, [(0, 0, 0)])[0]
    points = World(points=[[0.15, 0.05]], point_radius=0.0)
    assert points.collides(FP, [(0, 0, 0)])[0]
    assert not points.collides(FP, [(0, 0.2, 0)])[0]


def test_footprint_against_segments_and_polygons():
    # A segment crossing the rectangle with both ends outside it.
    w = World(segments=[[0.0, -1.0, 0.0, 1.0]])
    assert w.collides(FP, [(0.19, 0.0, 0.0)])[0]
    assert not w.collides(FP, [(0.21, 0.0, 0.0)])[0]
    assert w.collides(FP, [(0.21, 0.0, math.pi / 4)])[0]  # a rotated corner reaches it
    # A robot wholly inside a polygon touches none of its edges but still collides.
    square = [[-2, -2], [2, -2], [2, 2], [-2, 2]]
    assert World(polygons=[square]).collides(FP, [(0, 0, 0), (3, 0, 0)]).tolist() == [True, False]
    assert points_in_polygon(np.array([[0, 0], [3, 0]]), np.array(square, float)).tolist() == [True, False]


def test_swept_check_catches_a_thin_wall_jumped_over_in_one_step():
    w = World(segments=[[1.0, -1.0, 1.0, 1.0]])
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    assert not w.collides(FP, [p0, p1]).any()
    assert w.collides(FP, swept_poses(p0, p1, FP)).any()


def test_world_refuses_bad_geometry():
    with pytest.raises(ValueError, match="NaN"):
        World(circles=[[0.0, float("nan"), 1.0]])
    with pytest.raises(ValueError, match="radii"):
        World(circles=[[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="3 vertices"):
        World(polygons=[[[0, 0], [1, 1]]])


def test_barn_csv_loader(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text("x_m,y_m\n-1.5,2.25\n0,1\n")
    assert load_barn_csv(path).tolist() == [[-1.5, 2.25], [0.0, 1.0]]
    path.write_text("x_m,y_m\n-1.5,oops\n")
    with pytest.raises(ValueError, match=r"w.csv:2"):
        load_barn_csv(path)
    path.write_text("x,y\n1,2\n")
    with pytest.raises(ValueError, match="header"):
        load_barn_csv(path)


# -- sensors ----------------------------------------------------------------------------------


def _brute_force_scan(world: World, pose, lidar: Lidar) -> np.ndarray:
    x, y, h = pose
    out = np.full(lidar.steps, np.inf)
    for i, a in enumerate(lidar.angles + h):
        u = np.array([math.cos(a), math.sin(a)])
        for cx, cy, r in world.hard_circles():
            oc = np.array([cx - x, cy - y])
            b = u @ oc
            disc = b * b - oc @ oc + r * r
            if disc >= 0 and b > 0:
                out[i] = min(out[i], b - math.sqrt(disc))
        for x1, y1, x2, y2 in world.all_segments:
            e = np.array([x2 - x1, y2 - y1])
            p = np.array([x1 - x, y1 - y])
            den = u[0] * e[1] - u[1] * e[0]
            if den != 0:
                t = (p[0] * e[1] - p[1] * e[0]) / den
                s = (p[0] * u[1] - p[1] * u[0]) / den
                if t >= 0 and 0 <= s <= 1:
                    out[i] = min(out[i], t)
    out[(out < lidar.min_range_m) | (out > lidar.max_range_m)] = np.nan
    return out


def test_lidar_defaults_are_the_urg04lx():
    lidar = Lidar()
    assert lidar.steps == 682 and lidar.angles.shape == (682,)
    assert math.degrees(lidar.angles[-1] - lidar.angles[0]) == pytest.approx(240.0)
    assert (lidar.min_range_m, lidar.max_range_m, lidar.rate_hz) == (0.02, 5.6, 10.0)


def test_lidar_ranges_match_a_per_beam_computation():
    rng = np.random.default_rng(3)
    circles = np.column_stack([rng.uniform(-4, 4, (40, 2)), rng.uniform(0.05, 0.3, 40)])
    circles = circles[np.hypot(circles[:, 0], circles[:, 1]) > circles[:, 2] + 0.1]
    world = World(circles=circles, segments=[[-5, 3, 5, 3.5]], polygons=[[[2, -3], [3, -3], [3, -2]]])
    for lidar, pose in ((Lidar(steps=181), (0.0, 0.0, 0.3)), (Lidar(fov_deg=360, steps=240), (0.0, 0.0, 3.1))):
        got = lidar.scan(world, pose)
        want = _brute_force_scan(world, pose, lidar)
        assert np.array_equal(np.isnan(got), np.isnan(want))
        assert np.nanmax(np.abs(got - want)) < 1e-9
        assert np.isfinite(got).sum() > 20


def test_lidar_wall_range_and_world_frame_hits():
    world = World(segments=[[2.0, -10.0, 2.0, 10.0]])
    lidar = Lidar()
    pose = (1.0, 0.0, 0.0)
    ranges = lidar.scan(world, pose)
    middle = lidar.steps // 2
    assert ranges[middle] == pytest.approx(1.0 / math.cos(lidar.angles[middle]))
    # Beams more than 90 degrees off the heading see nothing; far ones are out of range.
    assert np.isnan(ranges[0]) and np.isnan(ranges[-1])
    hits = lidar.hits(ranges, pose)
    assert len(hits) == np.isfinite(ranges).sum()
    assert np.allclose(hits[:, 0], 2.0)
    # Turned to face +y, the wall is on the right: hits keep x = 2 in the world frame.
    hits = lidar.hits(lidar.scan(world, (1.0, 0.0, math.pi / 2)), (1.0, 0.0, math.pi / 2))
    assert len(hits) and np.allclose(hits[:, 0], 2.0)


def test_lidar_noise_and_dropouts_are_seeded():
    world = World(segments=[[2.0, -10.0, 2.0, 10.0]])
    clean = Lidar().scan(world, (0, 0, 0))
    a = Lidar(range_noise_m=0.02, dropout=0.2, seed=5)
    b = Lidar(range_noise_m=0.02, dropout=0.2, seed=5)
    sa, sb = a.scan(world, (0, 0, 0)), b.scan(world, (0, 0, 0))
    assert np.array_equal(sa, sb, equal_nan=True)
    lost = np.isnan(sa) & np.isfinite(clean)
    assert 0.1 < lost.sum() / np.isfinite(clean).sum() < 0.3
    both = np.isfinite(sa) & np.isfinite(clean)
    assert 0.01 < np.std(sa[both] - clean[both]) < 0.03
    a.reset()
    assert np.array_equal(a.scan(world, (0, 0, 0)), sa, equal_nan=True)


def test_lidar_sees_no_zero_radius_points_and_refuses_bad_settings():
    assert np.isnan(Lidar().scan(World(points=[[1.0, 0.0]]), (0, 0, 0))).all()
    assert np.isfinite(Lidar().scan(World(points=[[1.0, 0.0]], point_radius=0.1), (0, 0, 0))).any()
    with pytest.raises(ValueError, match="dropout"):
        Lidar(dropout=1.5)
    with pytest.raises(ValueError, match="max_range_m must be more than min_range_m"):
        Lidar(min_range_m=6.0)


def test_camera_reports_soft_points_in_view_only():
    world = World(soft_polygons=[[[2, -0.5], [3, -0.5], [3, 0.5], [2, 0.5]]], soft_circles=[[-3.0, 0.0, 0.5]])
    cam = Camera(fov_deg=60, range_m=4.0, grid_m=0.25)
    seen = cam.observe(world, (0.0, 0.0, 0.0))
    assert len(seen) > 10
    assert np.all((seen[:, 0] >= 2) & (seen[:, 0] <= 3) & (np.abs(seen[:, 1]) <= 0.5))
    behind = cam.observe(world, (0.0, 0.0, math.pi))
    assert len(behind) > 0 and np.all(behind[:, 0] < -2)
    assert len(cam.observe(world, (-10.0, 0.0, 0.0))) == 0  # out of range
    assert len(cam.observe(world, (0.0, 0.0, math.pi / 2))) == 0  # out of the field of view


# -- scenario files ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "old,new,message",
    [
        ("cruise_speed_mps = 3.0", "cruise_speed_mps = -3.0", r"robot.cruise_speed_mps: must be positive"),
        ("cruise_speed_mps = 3.0", "cruise_speed_mps = 'fast'", r"robot.cruise_speed_mps: must be a number"),
        ("dt_s = 0.1", "dt_s = 0.1\nwarp = 9", r"run.warp: unknown key"),
        ('pairing = "in-order-drop-unpaired"\n', "", r"world.hard_x: has 12 values but hard_y has 11"),
        ("target = [40.0, 17.5]", "target = [40.0]", r"run.target: must have 2 numbers"),
        ("target = [40.0, 17.5]", "", r"run.target: missing"),
        ('sensing = "direct"', 'sensing = "psychic"', r"run.sensing: must be one of direct, sensors"),
        ("t0 = 0.01", "t0 = -1.0", r"guidance.t0: must be at least 0, got -1.0$"),
        ("t0 = 0.01", "t0 = 0.01\nhysteresis = 0.5", r"guidance.hysteresis: must be at least 1, got 0.5$"),
        ("t0 = 0.01", "t0 = 0.01\npass_width = 'wide'", r"guidance.pass_width: must be a number, got 'wide'$"),
        ("t0 = 0.01", "tee0 = 0.01", r"guidance.tee0: unknown key"),
        ('outcome = "reached"', 'outcome = "glory"', r"expect.outcome: must be one"),
        ("point_radius_m = 0.0", "point_radius_m = 0.0\ncircles = [[1, 2]]", r"world.circles: row 1 must be 3 numbers"),
        (
            "point_radius_m = 0.0",
            "point_radius_m = 0.0\ncircles = [[10, 2, 1]]",
            r"run.sensing: 'direct' feeds point obstacles",
        ),
        ("start = [0.0, 0.0]", "start = [20.0, 10.0]", r"robot.start: .* already touches"),
        ('sensing = "direct"', 'sensing = "sensors"', r"world.point_radius_m: is 0, so the LIDAR"),
        ("[run]", "[run\n", r"invalid TOML"),
    ],
)
def test_bad_scenario_files_are_refused_naming_file_and_key(tmp_path, old, new, message):
    path = tmp_path / "bad.toml"
    text = PAPER_SPARSE.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    "old,new,message",
    [
        ("grid_m = 0.2", "grid_m = 0.0", r"camera.grid_m: must be positive, got 0.0$"),
        ("fov_deg = 70.0", "fov_deg = 400.0", r"camera.fov_deg: must be in \(0, 360\], got 400.0$"),
        ("[camera]", "[lidar]\nsteps = 1\n\n[camera]", r"lidar.steps: must be >= 2, got 1$"),
        ("[camera]", "[lidar]\ndropout = 1.5\n\n[camera]", r"lidar.dropout: must be in \[0, 1\], got 1.5$"),
        ("[camera]", "[lidar]\nmax_range_m = 0.01\n\n[camera]", r"lidar.max_range_m: must be more than min_range_m"),
        (
            "[camera]",
            "[plant.motor]\ndead_band = 1.0\n\n[camera]",
            r"plant.motor.dead_band: must be in \[0, 1\), got 1.0$",
        ),
        ("[camera]", "[plant.motor]\ngamma = 0\n\n[camera]", r"plant.motor.gamma: must be a positive number"),
        ("track_m = 0.2", "track_m = 0.2\nfootprint_m = [0.1, 0.2]", None),  # a good one: loads
    ],
)
def test_sensor_and_plant_values_are_refused_by_the_key_the_file_sets(tmp_path, old, new, message):
    """Refused by the sensor's or motor's own checks, named as the scenario file names them
    (lidar.steps, plant.motor.dead_band), never by the class field behind them."""
    path = tmp_path / "bad.toml"
    text = (PAPER_SPARSE.parent / "soft-patch.toml").read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    if message is None:
        assert load_scenario(path).camera is not None
        return
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ") and len(str(err.value).splitlines()) == 1


def test_unknown_scenario_name_lists_the_packaged_ones():
    with pytest.raises(ScenarioError, match="paper-sparse"):
        load_scenario("no-such-scenario")


def test_paper_sparse_lists_are_as_printed():
    s = load_scenario("paper-sparse")
    hard = s.world.points.tolist()
    assert len(hard) == 11 and hard[:3] == [[30, 25], [30, 20], [20, 30]] and [20, 13] in hard
    assert len(s.world.soft_points) == 9 and [20, 12.5] in s.world.soft_points.tolist()
    assert (s.dt, s.cruise_speed, s.track, s.wheelbase) == (0.1, 3.0, 0.2, 0.1)
    assert s.guidance == {"sigma2": 6.0, "t0": 0.01, "h0": 1.0, "s0": 1.0}


# -- runs -------------------------------------------------------------------------------------


def test_single_obstacle_on_the_line_is_circled_and_the_target_reached():
    s = load_scenario("single-obstacle")
    ((ox, oy),) = s.world.points
    assert oy == s.start[1] == s.target[1]  # on the line
    r = run(s)
    assert r.outcome == "reached" and not r.collided
    # Circled: the path leaves the line by more than the post's radius plus the robot,
    # on one side only, while passing the obstacle.
    beside = r.poses[np.abs(r.poses[:, 0] - ox) < 0.5]
    assert len(beside) and np.all(np.abs(beside[:, 1] - oy) > 1.0)
    assert len(set(np.sign(beside[:, 1] - oy))) == 1
    assert math.dist(r.poses[-1][:2], s.target) <= s.goal_tolerance


def test_gap_too_narrow_is_neither_crossed_nor_collided_with():
    s = load_scenario("paper-gap")
    r = run(s)
    assert r.outcome in ("no-way-through", "timeout")
    assert not r.collided
    room = s.expect.never_enter[0]
    assert not points_in_polygon(r.poses[:, :2], room).any()
    # It did not just stand still: it came closer to the target than it started.
    start_distance = math.dist(s.start, s.target)
    assert np.min(np.hypot(*(r.poses[:, :2] - s.target).T)) < start_distance - 3.0
    # The gap really is open for the bare robot: only the guidance's clearance forbids it.
    assert not s.world.collides(s.footprint, [(10.0, 0.0, 0.0)])[0]


@pytest.mark.parametrize("plant", ["ideal", "motor"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_runs_as_its_file_expects(name, plant):
    s = load_scenario(name)
    r = run(s, s.make_plant(plant))
    assert r.plant == plant
    assert r.expectation_met, r.expectation_problems
    summary = r.summary()
    assert summary["steps"] == r.steps > 0 and summary["compute_us_median"] > 0


def test_a_slower_sensor_keeps_its_latest_reading(monkeypatch):
    s = load_scenario("corridor")
    s.lidar = Lidar(rate_hz=4.0)  # every 0.25 s, while the loop runs every 0.1 s
    scans = []
    real_scan = Lidar.scan
    monkeypatch.setattr(
        Lidar, "scan", lambda self, world, pose, t=0.0: scans.append(pose[0]) or real_scan(self, world, pose, t)
    )
    r = run(s, max_time=2.0)
    assert r.steps == 20
    # Readings at 0, 0.25, 0.5, ... fall in the loop steps at 0, 0.3, 0.5, 0.8, 1.0, ...
    assert len(scans) == 8
    assert np.allclose(scans, r.poses[[0, 3, 5, 8, 10, 13, 15, 18], 0])


def test_motor_plant_run_is_recorded_and_differs_from_ideal():
    s = load_scenario("single-obstacle")
    ideal, motor = run(s), run(s, s.make_plant("motor"))
    assert ideal.plant == "ideal" and motor.plant == "motor"
    assert motor.summary()["plant"] == "motor"
    assert not np.allclose(ideal.poses[:20], motor.poses[:20])
    assert motor.reached


def test_a_collision_ends_the_run(tmp_path):
    # The paper's field cannot turn a 3 m/s robot away from a wall 0.3 m ahead.
    path = tmp_path / "wall.toml"
    text = PAPER_SPARSE.read_text()
    text = text.replace('sensing = "direct"', 'sensing = "sensors"')
    text = (
        text[: text.index("[world]")]
        + "[world]\nsegments = [[0.35, -5, 0.35, 5]]\n"
        + text[text.index("[expect]") :].replace('"reached"', '"collision"')
    )
    path.write_text(text)
    r = run(load_scenario(path))
    assert r.outcome == "collision" and r.collided and r.steps <= 3
    assert r.collision_pose is not None and r.expectation_met


# -- the command line -------------------------------------------------------------------------


def _curlnav(*args):
    """The installed entry point, as a user runs it (a real process)."""
    return subprocess.run([sys.executable, "-m", "curlnav", *args], capture_output=True, text=True)


def _main(capsys, *args) -> tuple[int, str, str]:
    """The same command line in this process (no interpreter start-up per call)."""
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_list_names_every_scenario(capsys):
    code, out, _ = _main(capsys, "sim", "--list")
    assert code == 0
    for name in SCENARIOS:
        assert name in out


def test_cli_run_writes_picture_and_numbers(tmp_path):
    out = tmp_path / "run"
    proc = _curlnav("sim", "single-obstacle", "--out", str(out), "--plant", "motor")
    assert proc.returncode == 0, proc.stderr
    assert "reached" in proc.stdout and str(out / "trajectory.png") in proc.stdout
    result = json.loads((out / "result.json").read_text())
    for key in (
        "reached",
        "collided",
        "outcome",
        "steps",
        "simulated_time_s",
        "path_length_m",
        "straight_line_m",
        "mode_switches",
        "compute_us_median",
        "compute_us_max",
        "plant",
    ):
        assert key in result
    assert result["reached"] and not result["collided"] and result["plant"] == "motor"
    assert result["path_length_m"] > result["straight_line_m"] == 20.0
    assert result["simulated_time_s"] == pytest.approx(result["steps"] * 0.1)
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "trajectory.gif").exists()


def test_cli_animate_writes_a_gif(tmp_path):
    proc = _curlnav("sim", "corridor", "--out", str(tmp_path), "--animate", "--max-time", "2")
    assert proc.returncode == 1  # stopped before the goal: not what the scenario expects
    gif = tmp_path / "trajectory.gif"
    assert str(gif) in proc.stdout and gif.read_bytes()[:6] == b"GIF89a"
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 21  # the start and each of the 20 steps
        first = np.asarray(im.convert("RGB")).astype(int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB")).astype(int)

    def count(frame, rgb):
        return int(np.sum(np.abs(frame - rgb).sum(axis=2) < 40))

    # The corridor's first 2 s are all sparse mode: the path grows in red, never in orange
    # (the legend shows both colours in every frame).
    red, orange = (255, 0, 0), (255, 140, 0)
    assert count(last, red) > count(first, red) + 20
    assert count(last, orange) == count(first, orange)


def test_cli_unmet_expectation_exits_1_and_says_why(tmp_path, capsys):
    code, out, _ = _main(capsys, "sim", "paper-sparse", "--max-time", "1", "--out", str(tmp_path))
    assert code == 1
    assert "NOT AS EXPECTED" in out and "timeout" in out
    assert json.loads((tmp_path / "result.json").read_text())["outcome"] == "timeout"


def test_cli_errors_name_the_problem(tmp_path, capsys):
    code, _, err = _main(capsys, "sim", "nowhere")
    assert code == 2 and "unknown scenario 'nowhere'" in err
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_SPARSE.read_text().replace("dt_s = 0.1", "dt_s = 0"))
    code, _, err = _main(capsys, "sim", str(bad), "--out", str(tmp_path))
    assert code == 2 and "run.dt_s: must be positive" in err and str(bad) in err
    code, _, err = _main(capsys, "sim", "paper-sparse", "--max-time", "-2")
    assert code == 2 and "--max-time" in err
    code, _, err = _main(capsys, "sim")
    assert code == 2 and "--list" in err
    assert not list(tmp_path.glob("*.png"))  # nothing written for a refused run
