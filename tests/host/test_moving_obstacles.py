"""Moving obstacles: the world CSV's moving rows, the movers' motion, the LIDAR seeing a mover at
each beam's time, the world step's contacts at the step's time and their attribution, the
dynamic worlds and their benchmark target."""

import math
from pathlib import Path

import numpy as np
import pytest

import curlnav
from curlnav.bench.nav import BenchSetup, run_bench, run_world, summarize
from curlnav.bench.navcli import moving_target_line, target_lines
from curlnav.bench.worlds import (
    BARN_START,
    MOVER_RADII_M,
    MOVER_SPEEDS_MPS,
    NavWorld,
    _lane_distance,
    generate,
    load_barn_dir,
)
from curlnav.sim.kinematics import DiffDriveState
from curlnav.sim.plant import IdealPlant
from curlnav.sim.sensors import Lidar
from curlnav.sim.step import FAULT_SPEED_MPS, WorldStep
from curlnav.sim.world import Footprint, World, load_barn_csv, read_world_csv

FOOT = Footprint(0.5, 0.4)

# -- the world format ---------------------------------------------------------------------------


def _csv(tmp_path, text: str):
    path = tmp_path / "w.csv"
    path.write_text(text)
    return path


def test_a_barn_file_reads_unchanged(tmp_path):
    path = _csv(tmp_path, "x_m,y_m\n-1.5,2.25\n0,1\n")
    content = read_world_csv(path)
    assert content.circles.tolist() == [[-1.5, 2.25, 0.075], [0.0, 1.0, 0.075]]
    assert content.movers.shape == (0, 6)
    assert load_barn_csv(path).tolist() == [[-1.5, 2.25], [0.0, 1.0]]


def test_moving_rows_with_and_without_their_own_radius(tmp_path):
    path = _csv(
        tmp_path,
        "x_m,y_m,x2_m,y2_m,speed_mps,radius_m\n"
        "1,2\n"  # fixed
        "3,4,,,,\n"  # fixed, empty trailing cells
        "0,5,4,5,0.5\n"  # moving, BARN's radius
        "0,6,0,8,1.25,0.2\n",  # moving, its own radius
    )
    content = read_world_csv(path)
    assert content.circles.tolist() == [[1.0, 2.0, 0.075], [3.0, 4.0, 0.075]]
    assert content.movers.tolist() == [[0, 5, 4, 5, 0.5, 0.075], [0, 6, 0, 8, 1.25, 0.2]]
    world = content.world()
    assert world.has_movers and len(content) == 4


@pytest.mark.parametrize(
    "row, message",
    [
        ("1,2,3", r"w.csv:3: 3 fields; a row is x,y \(fixed\) or x,y,x2,y2,speed\[,radius\]"),
        ("1,2,3,4", r"w.csv:3: 4 fields"),
        ("1,2,3,4,1,0.2,9", r"w.csv:3: 7 fields but the header has 6 columns"),
        ("1,nan,3,4,1", r"w.csv:3: y_m is nan, not a finite number"),
        ("1,2,inf,4,1", r"w.csv:3: x2_m is inf, not a finite number"),
        ("1,2,3,4,-0.5", r"w.csv:3: speed_mps must be >= 0, got -0.5"),
        ("1,2,3,4,1,0", r"w.csv:3: radius_m must be positive, got 0"),
        ("1,2,3,4,1,-0.1", r"w.csv:3: radius_m must be positive, got -0.1"),
        ("1,2,3,four,1", r"w.csv:3: y2_m 'four' is not a number"),
    ],
)
def test_bad_rows_are_refused_with_the_file_and_line(tmp_path, row, message):
    path = _csv(tmp_path, f"x_m,y_m,x2_m,y2_m,speed_mps,radius_m\n0,0\n{row}\n")
    with pytest.raises(ValueError, match=message):
        read_world_csv(path)


def test_a_moving_row_in_a_barn_header_file_is_refused(tmp_path):
    path = _csv(tmp_path, "x_m,y_m\n0,0\n\n1,2,3,4,1\n")
    with pytest.raises(ValueError, match=r"w.csv:4: 5 fields but the header has 2 columns"):
        read_world_csv(path)


@pytest.mark.parametrize("header", ["x,y", "x_m,y_m,x2_m", "x_m,y_m,x2_m,y2_m", "x_m,y_m,speed_mps,x2_m,y2_m"])
def test_a_bad_header_is_refused(tmp_path, header):
    with pytest.raises(ValueError, match="not a world CSV"):
        read_world_csv(_csv(tmp_path, f"{header}\n1,2\n"))


def test_a_barn_directory_may_hold_moving_worlds(tmp_path):
    (tmp_path / "index.csv").write_text("world,cylinders,reference_path_m\n0,2,10.0\n")
    (tmp_path / "world_000.csv").write_text("x_m,y_m,x2_m,y2_m,speed_mps\n-3,6\n-4,8,0,8,1.0\n")
    [nav] = load_barn_dir(tmp_path)
    assert len(nav.world.circles) == 1 and nav.world.movers.tolist() == [[-4, 8, 0, 8, 1.0, 0.075]]


# -- the movers' motion -------------------------------------------------------------------------


def test_a_mover_goes_back_and_forth_at_its_speed_from_its_first_point():
    world = World(movers=[[0.0, 0.0, 3.0, 4.0, 2.5, 0.1], [1.0, 1.0, 2.0, 1.0, 0.0, 0.1]])
    # 5 m at 2.5 m/s: at the far end at 2 s, back at the start at 4 s.
    at = {t: world.mover_positions(t)[0] for t in (0.0, 1.0, 2.0, 3.0, 4.0, 4.4)}
    assert at[0.0] == pytest.approx([0, 0]) and at[2.0] == pytest.approx([3, 4]) and at[4.0] == pytest.approx([0, 0])
    assert at[1.0] == pytest.approx([1.5, 2.0]) and at[3.0] == pytest.approx([1.5, 2.0])
    assert at[4.4] == pytest.approx([0.6, 0.8])
    assert world.mover_velocities(1.0)[0] == pytest.approx([1.5, 2.0])
    assert world.mover_velocities(3.0)[0] == pytest.approx([-1.5, -2.0])
    # speed 0: stays at its first point
    assert world.mover_positions(7.3)[1] == pytest.approx([1, 1]) and world.mover_velocities(7.3)[1] == pytest.approx(
        [0, 0]
    )
    # vectorized over times: (T, M, 2)
    assert world.mover_positions(np.array([0.0, 2.0])).shape == (2, 2, 2)


def test_collisions_see_the_mover_where_it_is_at_each_time():
    world = World(movers=[[-5.0, 0.0, 5.0, 0.0, 1.0, 0.2]])  # through the origin at t = 5 s
    pose = [(0.0, 0.0, 0.0)]
    assert not world.collides(FOOT, pose, 0.0)[0]
    assert world.collides(FOOT, pose, 5.0)[0]
    assert world.collides(FOOT, pose * 3, [0.0, 5.0, 15.0]).tolist() == [False, True, True]
    assert not world.collides_static(FOOT, pose)[0]


# -- the LIDAR ----------------------------------------------------------------------------------


def test_a_mover_crossing_the_scan_is_seen_where_it_is_at_each_beams_time():
    # A slow mirror (1 scan per second over 270 degrees: 0.75 s from the first beam to the last)
    # and a fast mover crossing the scan in the direction of the mirror's sweep.
    lidar = Lidar(fov_deg=270.0, steps=1081, max_range_m=10.0, rate_hz=1.0)
    world = World(movers=[[3.0, -4.0, 3.0, 4.0, 4.0, 0.25]])
    t0 = 10.0  # the mover passes y = 0 going up at t = 1 s, 3 s, ...: at 10 s it is at (3, -4)
    pose = (0.0, 0.0, 0.0)
    ranges = lidar.scan(world, pose, t0)
    seen = np.isfinite(ranges)
    assert seen.sum() >= 5
    hits = lidar.hits(ranges, pose)
    beam_times = t0 + lidar.beam_offsets_s[seen]
    at_beam = world.mover_positions(beam_times)[:, 0]
    at_start = world.mover_positions(t0)[0]
    # every return lies on the mover's circle where it was at that beam's moment ...
    assert np.abs(np.hypot(*(hits - at_beam).T) - 0.25) == pytest.approx(0.0, abs=1e-6)
    # ... and far from where it was when the scan began
    assert np.all(np.hypot(*(hits - at_start).T) > 1.0)
    assert lidar.beam_offsets_s[0] == 0.0 and lidar.beam_offsets_s[-1] == pytest.approx(0.75)


def test_at_barn_rate_the_beam_time_still_moves_a_fast_mover_by_centimetres():
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0, rate_hz=10.0)
    world = World(movers=[[2.0, -3.0, 2.0, 3.0, 1.5, 0.1]])
    t0 = 3.0 - 0.0375  # half-way through the scan the mover crosses y = 1.5
    ranges = lidar.scan(world, (0.0, 0.0, 0.0), t0)
    hits = lidar.hits(ranges, (0.0, 0.0, 0.0))
    seen = np.isfinite(ranges)
    at_beam = world.mover_positions(t0 + lidar.beam_offsets_s[seen])[:, 0]
    assert len(hits) and np.abs(np.hypot(*(hits - at_beam).T) - 0.1).max() < 1e-6
    assert np.hypot(*(hits - world.mover_positions(t0)[0]).T).max() > 0.11


def test_fixed_geometry_and_movers_occlude_each_other():
    lidar = Lidar(fov_deg=360.0, steps=360, max_range_m=10.0)
    wall = np.array([[2.0, -5.0, 2.0, 5.0]])
    behind = World(segments=wall, movers=[[4.0, 0.0, 4.0, 0.0, 0.0, 0.3]])
    before = World(segments=wall, movers=[[1.0, 0.0, 1.0, 0.0, 0.0, 0.3]])
    r_wall = lidar.scan(World(segments=wall), (0, 0, 0))
    assert np.array_equal(lidar.scan(behind, (0, 0, 0)), r_wall, equal_nan=True)
    front = lidar.scan(before, (0, 0, 0))
    i0 = int(np.argmin(np.abs(lidar.angles)))
    assert front[i0] == pytest.approx(0.7) and r_wall[i0] == pytest.approx(2.0)


def test_a_mover_out_of_sight_changes_nothing_noise_included():
    """The moving code draws nothing from the LIDAR's generator: a world with a mover that no
    beam meets scans exactly as the same world without it."""
    posts = np.array([[3.0, 1.0, 0.2], [-2.0, 2.0, 0.3]])
    a, b = (Lidar(range_noise_m=0.01, dropout=0.05, seed=4) for _ in range(2))
    still = World(circles=posts)
    moving = World(circles=posts, movers=[[50.0, 50.0, 60.0, 50.0, 1.0, 0.2]])
    for k in range(3):
        assert np.array_equal(a.scan(still, (0, 0, 0.3), 0.1 * k), b.scan(moving, (0, 0, 0.3), 0.1 * k), equal_nan=True)


# -- the world step and the attribution ---------------------------------------------------------


def _step(world, speed=1.0):
    return WorldStep(world, FOOT, 0.4, (100.0, 0.0), 0.5, IdealPlant(speed), substeps=4)


def _run(step, state, left, right, t=0.0, dt=0.1, steps=200):
    for k in range(steps):
        move = step(state, left, right, dt, t + k * dt)
        state = move.state
        if move.collided:
            return move
    raise AssertionError("no contact")


def test_the_step_checks_movers_at_its_own_time():
    # A mover crossing x = 1 m at t = 2 s; the robot parks with its front at x = 0.95.
    world = World(movers=[[1.1, -3.0, 1.1, 3.0, 1.5, 0.2]])
    step = _step(world)
    parked = DiffDriveState(0.7, 0.0, 0.0)
    assert not step(parked, 0.0, 0.0, 0.1, 0.0).collided
    move = step(parked, 0.0, 0.0, 0.1, 1.8)
    assert move.collided and 1.8 < move.contact_time <= 1.9 and move.contact_with == "mover 0"


def test_a_mover_running_into_a_stopped_robot_is_not_the_robots_fault():
    world = World(movers=[[1.0, -3.0, 1.0, 3.0, 1.0, 0.2]])
    move = _run(_step(world), DiffDriveState(0.9, 0.0, 0.0), 0.0, 0.0)
    assert move.contact_with == "mover 0" and move.against_robot is False
    assert move.approach_speed == pytest.approx(0.0) and move.closing_speed > 0.5


def test_a_robot_backing_away_from_a_faster_mover_is_not_at_fault():
    world = World(movers=[[3.0, 0.0, -10.0, 0.0, 1.5, 0.2]])  # coming at the robot from ahead
    move = _run(_step(world, speed=0.5), DiffDriveState(0.0, 0.0, 0.0), -1.0, -1.0)
    assert move.against_robot is False and move.approach_speed == pytest.approx(-0.5)


def test_a_robot_driving_across_a_movers_path_is_not_at_fault_when_hit_from_the_side():
    world = World(movers=[[0.0, -3.0, 0.0, 3.0, 1.2, 0.2]])  # comes up at the robot's flank
    move = _run(_step(world, speed=0.3), DiffDriveState(-0.5, 0.0, 0.0), 1.0, 1.0)
    assert move.against_robot is False and abs(move.approach_speed) <= FAULT_SPEED_MPS


def test_a_robot_driving_into_a_mover_is_at_fault():
    # The mover walks slowly across; the robot drives straight at it.
    world = World(movers=[[2.0, -0.3, 2.0, 3.0, 0.2, 0.2]])
    move = _run(_step(world), DiffDriveState(0.0, 0.0, 0.0), 1.0, 1.0)
    assert move.contact_with == "mover 0" and move.against_robot is True
    assert move.approach_speed > 0.5


def test_a_robot_driving_into_an_oncoming_mover_is_at_fault():
    world = World(movers=[[3.0, 0.0, -10.0, 0.0, 1.0, 0.2]])
    move = _run(_step(world, speed=0.5), DiffDriveState(0.0, 0.0, 0.0), 1.0, 1.0)
    assert move.against_robot is True
    assert move.approach_speed == pytest.approx(0.5) and move.closing_speed == pytest.approx(1.5)


def test_a_corner_swung_into_a_mover_by_a_turn_is_at_fault():
    world = World(movers=[[0.29, 0.0, 0.29, 0.0, 0.0, 0.02]])  # a standing post just off the robot's side
    move = _run(_step(world, speed=0.3), DiffDriveState(0.0, 0.0, math.pi / 2), -1.0, 1.0)
    assert move.travelled == 0.0 and move.against_robot is True and move.approach_speed > FAULT_SPEED_MPS


def test_fixed_geometry_always_counts_against_the_robot():
    world = World(segments=[[1.0, -5.0, 1.0, 5.0]], movers=[[5.0, -1.0, 5.0, 1.0, 1.0, 0.2]])
    move = _run(_step(world), DiffDriveState(0.0, 0.0, 0.0), 1.0, 1.0)
    assert move.contact_with == "fixed" and move.against_robot is True


# -- dynamic worlds and the benchmark -----------------------------------------------------------


def test_dynamic_worlds_repeat_by_seed_and_hold_open_and_cluttered_ones():
    a, b, c = generate("dynamic", 8, seed=3), generate("dynamic", 8, seed=3), generate("dynamic", 8, seed=4)
    assert [w.name for w in a] == [w.name for w in b]
    assert all(np.array_equal(x.world.movers, y.world.movers) for x, y in zip(a, b))
    assert any(not np.array_equal(x.world.movers, y.world.movers) for x, y in zip(a, c))
    assert {w.name.split("-")[2] for w in a} == {"open", "clutter"}
    box = generate("dynamic", 1, seed=3)[0].world.circles
    for nav in a:
        w = nav.world
        assert nav.kind == "dynamic" and nav.passable and 2 <= len(w.movers) <= 4
        speeds, radii = w.movers[:, 4], w.movers[:, 5]
        assert np.all((speeds >= MOVER_SPEEDS_MPS[0]) & (speeds <= MOVER_SPEEDS_MPS[1]))
        assert np.all((radii >= MOVER_RADII_M[0]) & (radii <= MOVER_RADII_M[1]))
        # every mover crosses the start-goal line x = -2 somewhere along its lane
        assert np.all(np.minimum(w.movers[:, 0], w.movers[:, 2]) < -2) and np.all(
            np.maximum(w.movers[:, 0], w.movers[:, 2]) > -2
        )
        # no mover ever runs through a fixed circle (box walls included)
        gap = _lane_distance(w.circles[:, :2], w.movers) - w.circles[:, 2:3] - radii[None, :]
        assert gap.min() > 0
        # nothing touches the robot at its start
        assert not w.collides(FOOT, [BARN_START] * 301, np.linspace(0, 30, 301)).any()
        if "clutter" in nav.name:
            assert len(w.circles) > len(box)


def test_the_bench_reports_who_drove_into_whom():
    # A robot that never moves (the planner stands still): a mover runs into it.
    mover = World(
        circles=generate("dynamic", 1, seed=0)[0].world.circles,
        movers=[[-3.5, 3.0, -0.6, 3.0, 1.0, 0.2]],
    )
    nav = NavWorld(name="dyn-test", kind="dynamic", world=mover, reference_path_m=10.0)
    still = run_world(nav, "curlnav", BenchSetup(), step_hook=lambda obs, planner: _stand(planner.step(obs)))
    assert still["outcome"] == "collision" and still["contact_with"] == "mover 0"
    assert still["contact_against_robot"] is False
    summary = summarize([still])
    assert summary["collisions"] == 1 and summary["contacts_robot_stopped"] == 1
    assert summary["collisions_against_robot"] == 0
    line = moving_target_line("x", [still])
    assert "NOT met" in line and "0 collisions against the robot, 1 contacts with the robot stopped" in line


def _stand(cmd):
    cmd.left = cmd.right = 0.0
    cmd.gave_up = False
    return cmd


def test_the_moving_target_line_is_met_or_not_on_its_numbers():
    def w(outcome, against=None):
        return {"passable": True, "outcome": outcome, "contact_against_robot": against, "kind": "dynamic"}

    ok = [w("success")] * 9 + [w("collision", False)]
    assert moving_target_line("curlnav", ok).endswith(
        "met (success 0.900 over 10 worlds, 0 collisions against the robot, 1 contacts with the robot stopped)"
    )
    assert ": NOT met" in moving_target_line("curlnav", [w("success")] * 9 + [w("collision", True)])
    assert ": NOT met" in moving_target_line("curlnav", [w("success")] * 8 + [w("timeout")] * 2)


def test_dynamic_worlds_run_in_the_bench_with_their_own_target_line(tmp_path):
    worlds = generate("dynamic", 2, seed=1)
    report = run_bench(worlds, "curlnav", BenchSetup(seed=1), jobs=1, progress=False, plot=(str(tmp_path), True))
    for res in report["worlds"]:
        assert res["kind"] == "dynamic" and res["outcome"] in ("success", "collision", "timeout", "no-way-through")
        assert Path(res["plot"]).stat().st_size > 0  # the picture draws the movers' lanes and discs
    lines = target_lines([report])
    assert len(lines) == 2 and "moving-obstacle worlds: success >= 0.90, no collision against the robot" in lines[1]
    assert "collisions == 0" not in lines[0] and "mean score" not in lines[0]
    assert math.isfinite(report["summary"]["compute_us_median"])


# -- scenarios ----------------------------------------------------------------------------------


def test_a_scenario_takes_movers_inline_and_from_a_world_csv(tmp_path):
    from curlnav.sim.scenario import ScenarioError, load_scenario

    s = load_scenario("crossing")
    assert s.world.has_movers and len(s.world.movers) == 3 and len(s.world.circles) == 5
    text = (
        'title = "t"\n[robot]\ntrack_m = 0.4\nwheelbase_m = 0.3\nstart = [0.0, 0.0]\ncruise_speed_mps = 1.0\n'
        '[guidance]\n[run]\ntarget = [5.0, 0.0]\nsensing = "sensors"\n[world]\nmovers = MOVERS\n'
        '[expect]\noutcome = "reached"\n'
    )
    path = tmp_path / "m.toml"
    path.write_text(text.replace("MOVERS", "[[2.0, -2.0, 2.0, 2.0, 0.5, 0.2]]"))
    assert load_scenario(path).world.movers.tolist() == [[2.0, -2.0, 2.0, 2.0, 0.5, 0.2]]
    path.write_text(text.replace("MOVERS", "[[2.0, -2.0, 2.0, 2.0, -0.5, 0.2]]"))
    with pytest.raises(ScenarioError, match="mover speeds must be >= 0"):
        load_scenario(path)
    path.write_text(text.replace("MOVERS", "[[2.0, -2.0, 2.0, 2.0, 0.5]]"))
    with pytest.raises(ScenarioError, match="row 1 must be 6 numbers"):
        load_scenario(path)
    # a mover on the robot at t = 0 is refused like any obstacle there
    path.write_text(text.replace("MOVERS", "[[0.1, 0.0, 2.0, 2.0, 0.5, 0.2]]"))
    with pytest.raises(ScenarioError, match="already touches an obstacle"):
        load_scenario(path)


def test_the_packaged_crossing_scenario_meets_its_movers(capsys):
    from curlnav.sim import load_scenario, run

    s = load_scenario("crossing")
    r = run(s)
    assert r.reached and r.expectation_met
    # the movers did cross the way while the robot passed: each within 2.5 m of it at some moment
    t = np.arange(len(r.poses)) * s.dt
    centres = s.world.mover_positions(t)  # (K, M, 2)
    gaps = np.hypot(*(centres - r.poses[:, None, :2]).transpose(2, 0, 1))
    assert np.all(gaps.min(axis=0) < 2.5) and gaps.min() < 1.5


def test_the_twin_refuses_a_world_whose_movers_it_cannot_move(capsys):
    from curlnav.cli import main

    assert main(["twin", "crossing"]) == 2
    err = capsys.readouterr().err
    assert "twin: scenario 'crossing' has moving obstacles" in err and "curlnav sim crossing" in err


# -- the planner's tracking ---------------------------------------------------------------------


def test_the_tracker_tells_a_mover_from_fixed_posts_and_measures_its_velocity():
    from curlnav.planners.tracking import MoverTracker

    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0)
    world = World(circles=[[2.0, 1.0, 0.1], [2.5, 2.0, 0.2]], movers=[[4.0, -3.0, 4.0, 3.0, 1.0, 0.2]])
    tracker = MoverTracker(horizon=1.0)
    pose = np.array([0.0, 0.0, 0.0])
    for k in range(12):
        t = 0.1 * k
        pose = np.array([0.1 * t, 0.0, 0.0])  # the robot creeps forward too
        ranges = lidar.scan(world, pose, t)
        tracked = tracker.update(t, pose, lidar.angles, ranges, lidar.hits(ranges, pose))
    mover_now = world.mover_positions(t)[0]
    # the mover's hits are all within its radius (plus noise) of where it is; no post's is
    assert len(tracked.moving) and np.all(np.hypot(*(tracked.moving - mover_now).T) < 0.25)
    assert np.all(np.hypot(*(tracked.fixed - mover_now).T) > 0.25)
    assert len(tracked.fixed) > 10
    # velocity (0, +1) m/s, predicted ahead of it along +y
    [v] = tracked.velocities
    assert v == pytest.approx([0.0, 1.0], abs=0.25)
    assert tracked.predicted[:, 1].max() > mover_now[1] + 0.7


def test_on_fixed_worlds_the_tracker_sees_no_mover():
    from curlnav.planners.tracking import MoverTracker

    nav = generate("forest", 2, seed=2)[1]
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0, range_noise_m=0.01, dropout=0.01, seed=1)
    tracker = MoverTracker()
    moving = 0
    for k in range(30):  # the robot drives up the box, turning a little
        t = 0.1 * k
        pose = np.array([-2.0 + 0.2 * math.sin(t), 3.0 + 0.8 * t, math.pi / 2 + 0.3 * math.sin(2 * t)])
        ranges = lidar.scan(nav.world, pose, t)
        moving += len(tracker.update(t, pose, lidar.angles, ranges, lidar.hits(ranges, pose)).moving)
    assert moving == 0


def test_on_a_barn_world_driven_through_the_tracker_sees_no_mover():
    """Beams from an older pose grazing a row of posts along its length pass beside points of
    the posts: those points are not on free space (a first version took thousands of BARN hits
    for movers)."""
    from curlnav.planners.tracking import MoverTracker
    from curlnav.sim.world import read_world_csv

    circles = read_world_csv(Path(curlnav.__file__).parent / "data" / "worlds" / "barn" / "world_010.csv").circles
    nav = NavWorld(name="barn-010", kind="barn", world=World(circles=circles), reference_path_m=10.0)
    res = run_world(nav, "curlnav", BenchSetup(planner_settings=(("mover_horizon", 0.0),)), record_path=True)
    assert res["outcome"] == "success"
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0, range_noise_m=0.01, dropout=0.01, seed=1)
    tracker = MoverTracker()
    moving = 0
    for k, p in enumerate(res["path"]):
        pose = np.array(p)
        ranges = lidar.scan(nav.world, pose, 0.1 * k)
        moving += len(tracker.update(0.1 * k, pose, lidar.angles, ranges, lidar.hits(ranges, pose)).moving)
    assert moving == 0


def test_the_tracker_casts_old_beams_from_the_lidar_within_its_reach():
    """On a robot the LIDAR is off the centre (the runtime's scans start at its mount) and
    reaches 5.6 m: a post coming into reach was behind a beam that returned nothing, which
    says nothing about it; counted as seen free, fixed posts were taken for movers."""
    from curlnav.planners.base import Observation
    from curlnav.planners.tracking import MoverTracker

    nav = generate("forest", 2, seed=2)[1]
    lidar = Lidar(fov_deg=240.0, steps=682, max_range_m=5.6, range_noise_m=0.01, dropout=0.01, seed=1)
    none = np.empty(0)
    moving = {}
    for case in ("lidar", "unlimited reach"):
        tracker = MoverTracker()
        moving[case] = 0
        for k in range(30):  # up the box, turning a little, the LIDAR 0.3 m ahead and 5 cm left
            t = 0.1 * k
            pose = np.array([-2.0 + 0.2 * math.sin(t), 3.0 + 0.8 * t, math.pi / 2 + 0.3 * math.sin(2 * t)])
            obs = Observation(
                t, pose, np.zeros(2), np.array(nav.goal), none, none, np.empty((0, 2)), sensor=(0.3, 0.05)
            )
            at = obs.sensor_pose()
            ranges = lidar.scan(nav.world, at, t)
            hits = lidar.hits(ranges, at)
            reach = math.inf if case == "unlimited reach" else lidar.max_range_m
            moving[case] += len(tracker.update(t, at, lidar.angles, ranges, hits, reach).moving)
    assert moving["lidar"] == 0
    assert moving["unlimited reach"] > 0, moving  # what the runtime's planner did


def test_without_a_scan_the_planner_steers_exactly_as_without_tracking():
    """A step given hits but no raw scan: the tracker then has nothing to compare and every hit
    is remembered as before."""
    from curlnav.planners import make_planner
    from curlnav.planners.base import Observation

    nav = generate("dynamic", 1, seed=2)[0]
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0)
    on, off = (make_planner("curlnav", None, {"mover_horizon": h}) for h in (1.5, 0.0))
    goal = np.array(nav.goal)
    for p in (on, off):
        p.reset(np.array(BARN_START), goal)
    none = np.empty(0)
    for k in range(20):
        pose = np.array([-2.0, 3.0 + 0.1 * k, math.pi / 2])
        hits = lidar.hits(lidar.scan(nav.world, pose, 0.1 * k), pose)
        obs = Observation(0.1 * k, pose, np.array([0.0, 1.0]), goal, none, none, hits)
        a, b = on.step(obs), off.step(obs)
        assert (a.left, a.right, a.mode) == (b.left, b.right, b.mode)


@pytest.mark.parametrize("lane_x, start_y, speed", [(1.6, -1.5, 1.0), (1.9, -1.5, 1.3), (1.9, -2.5, 1.3)])
def test_a_mover_heading_for_the_robot_where_it_would_stop_is_got_out_of_the_way_of(lane_x, start_y, speed):
    """A mover crossing the robot's way just ahead of it: the robot must not stop in the lane
    and be run into (nor drive into it); it gets out of the way, and goes on to the goal. The
    roll-out checks the mover where it will be at each moment, and a mover gone behind the
    robot (where the LIDAR is blind) is carried on at its velocity. Before that the first two
    ended with the mover running into the stopped robot; without the carrying on, the third
    (the robot fleeing along the lane) lost the mover behind it and was run into too."""
    world = World(circles=np.empty((0, 3)), movers=[[lane_x, start_y, lane_x, 4.0, speed, 0.2]])
    nav = NavWorld(
        name="crossing", kind="test", world=world, reference_path_m=8.0, start=(0.0, 0.0, 0.0), goal=(8.0, 0.0)
    )
    res = run_world(nav, "curlnav", BenchSetup(seed=1))
    assert res["outcome"] == "success", (res["outcome"], res["time_s"], res["contact_with"])


def test_the_tracker_carries_a_mover_on_behind_the_robot_until_the_scan_sees_through_it():
    """A mover that goes out of the LIDAR's field of view (behind) is carried on at its velocity;
    one that the scan sees through where it would be is dropped at once."""
    from curlnav.planners.tracking import MoverTracker

    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0)
    # the mover goes along y = -1 from x = 2 towards x = -6 at 1 m/s; the robot faces +x
    world = World(movers=[[2.0, -1.0, -6.0, -1.0, 1.0, 0.2]])
    tracker = MoverTracker(horizon=1.0, coast=1.0)
    pose = np.array([0.0, 0.0, 0.0])
    coasted = {}
    for k in range(50):
        t = 0.1 * k
        ranges = lidar.scan(world, pose, t)
        tracked = tracker.update(t, pose, lidar.angles, ranges, lidar.hits(ranges, pose))
        coasted[round(t, 1)] = tracked.coasted.copy(), tracked.coasted_velocity.copy(), len(tracked.moving)
    # behind the robot (x < -1, bearing beyond 135 degrees) the LIDAR cannot see it
    seen_last = max(t for t, (_, _, n) in coasted.items() if n)
    assert 1.5 < seen_last < 3.5
    after = round(seen_last + 0.5, 1)
    pts, vel = coasted[after][:2]
    mover_now = world.mover_positions(after)[0]
    assert len(pts) and np.all(np.hypot(*(pts - mover_now).T) < 0.4)
    # (the visible side's centre drifts as the view of it turns: the velocity is rough)
    assert np.all(vel[:, 0] < -0.7) and np.all(np.abs(vel[:, 1]) < 0.5)
    assert len(coasted[round(seen_last + 1.3, 1)][0]) == 0  # no longer than `coast` s
    # a track where the scan sees free space is not carried on
    tracker = MoverTracker(horizon=1.0, coast=1.0)
    for k in range(15):
        t = 0.1 * k
        ranges = lidar.scan(world, pose, t)
        tracker.update(t, pose, lidar.angles, ranges, lidar.hits(ranges, pose))
    empty_world = World(circles=[[5.0, 5.0, 0.1]])  # the mover vanishes in full view
    ranges = lidar.scan(empty_world, pose, 1.5)
    assert len(tracker.update(1.5, pose, lidar.angles, ranges, lidar.hits(ranges, pose)).coasted) == 0
