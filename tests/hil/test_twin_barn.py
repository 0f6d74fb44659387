"""tools/bench/twin_barn.py: the twin on BARN worlds against the simulator. A smoke run on two
worlds (`make test-twin`); quick, no twin: the world selection's refusals, the robot of the
default run and the matched baseline's LIDAR where the twin's sits, the target's verdict."""

from __future__ import annotations

import importlib
import json
import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from curlnav.bench.nav import BenchSetup, run_world
from curlnav.bench.worlds import load_barn_dir
from curlnav.sim.vuno import REPO_ROOT

WORLDS = REPO_ROOT.parent / "shared" / "worlds" / "barn"
pytestmark = pytest.mark.skipif(not WORLDS.is_dir(), reason=f"{WORLDS} is not there")


def _program():
    # imported by name, so that the worker processes it spawns can import it too
    folder = str(REPO_ROOT / "tools" / "bench")
    if folder not in sys.path:
        sys.path.insert(0, folder)
    return importlib.import_module("twin_barn")


@pytest.mark.parametrize(
    "spec, problem",
    [
        ("11", "BARN world 11 is not in the worlds directory"),
        ("40-30", "ends before it starts"),
        ("1001-1003", "no world of the directory lies in"),
        ("4,x", "'x' is not a world number"),
    ],
)
def test_a_bad_world_list_is_refused_by_name(spec, problem, capsys, tmp_path):
    assert _program().main(["--worlds-dir", str(WORLDS), "--worlds", spec, "--out", str(tmp_path)]) == 2
    assert problem in capsys.readouterr().err
    assert not (tmp_path / "twin-barn.json").exists()


def test_ranges_every_and_limit_pick_the_worlds_in_order():
    prog = _program()
    numbers = list(range(0, 300, 2))
    assert prog.parse_world_numbers("10,0-4", numbers) == [0, 2, 4, 10]
    args = type("Args", (), {"worlds_dir": WORLDS, "worlds": "0-40", "every": 3, "limit": 4})
    assert [w.name for w in prog.select_worlds(args)] == ["barn-000", "barn-006", "barn-012", "barn-018"]


def test_the_default_robot_is_unlike_any_default_and_the_baseline_has_it(tmp_path):
    from curlnav.perception.lidar import LidarMount
    from curlnav.planners import RobotSpec
    from curlnav.runtime.config import SCHEMA
    from curlnav.sim.scenario import load_scenario

    prog = _program()
    template = load_scenario(prog.template_path())
    text = prog.template_path().read_text()
    s = prog.world_scenario(text, WORLDS / "world_010.csv", "barn-010", tmp_path, prog.BARN_ROBOT)
    spec, mount = RobotSpec(), LidarMount()
    body = (s.footprint.length, s.footprint.width)
    assert body == (0.46, 0.38) and s.track == 0.34
    for other in ((spec.length, spec.width), (template.footprint.length, template.footprint.width)):
        assert body[0] != other[0] and body[1] != other[1]
    assert body != (SCHEMA["robot"]["length_m"][1], SCHEMA["robot"]["width_m"][1])
    assert s.track not in (spec.track, template.track)
    x, y, yaw = prog.lidar_mount(s)
    assert x not in (mount.x, 0.4 * s.footprint.length) and y != 0.0 and 2.0 <= abs(math.degrees(yaw)) <= 10.0
    assert s.lidar.fov_deg == 240.0  # the URG-04LX's field: blind behind
    # the world, start and goal are the template's; only the robot changed
    assert (s.start, s.target, s.max_time) == (template.start, template.target, template.max_time)
    # the matched baseline: the same body, track and speed, the same LIDAR, cast from its mount
    setup = prog.matched_setup(s)
    assert (setup.robot.length, setup.robot.width, setup.robot.track) == (*body, s.track)
    assert (setup.lidar_fov_deg, setup.lidar_max_m) == (240.0, s.lidar.max_range_m)
    assert prog.lidar_mount(template) == (0.4 * template.footprint.length, 0.0, 0.0)
    # --template-robot: the template as it is
    plain = prog.world_scenario(text, WORLDS / "world_010.csv", "barn-010", tmp_path)
    assert plain.footprint == template.footprint and plain.twin == {}


def test_the_baseline_casts_the_scan_from_where_the_twin_mounts_the_lidar():
    from curlnav.bench.nav import BenchSetup
    from curlnav.drivers.fakes.simlidar import sensor_pose
    from curlnav.planners.base import Observation
    from curlnav.sim.world import World

    prog = _program()
    post = (3.0, 1.0, 0.2)
    nav = type("Nav", (), {"world": World(circles=[list(post)]), "name": "barn-x"})
    mount = (0.13, 0.025, math.radians(4.0))
    clean = replace(BenchSetup(), lidar_fov_deg=240.0, lidar_beams=682, lidar_noise_m=0.0, lidar_dropout=0.0)
    hook = prog.MountedLidar(nav, clean, mount)
    seen = []

    class Planner:
        def step(self, obs):
            seen.append(obs)
            return "command"

    pose = np.array([1.0, 0.5, 0.3])
    centred = Observation(0.0, pose, np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(3), np.zeros((0, 2)))
    assert hook(centred, Planner()) == "command"
    obs = seen[0]
    assert np.allclose(obs.angles, hook.lidar.angles + mount[2])  # from the heading, as the runtime gives them
    sx, sy, _ = sensor_pose(pose, *mount)
    ok = np.isfinite(obs.ranges)
    assert ok.sum() > 10
    # the hits lie on the post, at the ranges measured from the sensor, not from the centre
    assert np.allclose(np.hypot(obs.hits[:, 0] - post[0], obs.hits[:, 1] - post[1]), post[2], atol=1e-6)
    assert np.allclose(np.hypot(obs.hits[:, 0] - sx, obs.hits[:, 1] - sy), obs.ranges[ok])
    assert obs.pose is pose and obs.goal is centred.goal
    # the planner is told where the beams start, as the runtime tells it: its mover tracker
    # casts the older scans' beams from there (from the centre, every post the robot passed
    # read as a mover, and 11 of 150 matched baseline runs timed out dodging them)
    assert obs.sensor == (mount[0], mount[1])
    assert np.allclose(obs.sensor_pose(), (sx, sy, pose[2]))


@pytest.mark.parametrize(
    "twin, sim, collisions, met",
    [(0.98, 1.0, 0, True), (1.0, 0.98, 0, True), (0.9733, 1.0, 0, False), (1.0, 1.0, 1, False)],
)
def test_the_target_is_the_matched_simulators_success_within_002_and_no_collision(twin, sim, collisions, met):
    prog = _program()
    summary = {"twin": {"success_rate": twin, "collisions": collisions}, "sim_matched": {"success_rate": sim}}
    verdict = prog.target(summary)
    assert verdict["met"] is met
    assert ("NOT met" in prog.target_line(verdict)) is not met


@pytest.mark.twin
def test_two_worlds_twin_against_the_simulator(tmp_path, firmware, capsys):
    prog = _program()
    assert prog.main(["--worlds-dir", str(WORLDS), "--worlds", "4,6", "--jobs", "2", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("[  ") == 2 and "| twin (runtime" in printed
    report = json.loads((tmp_path / "twin-barn.json").read_text())
    assert [r["world"] for r in report["worlds"]] == ["barn-004", "barn-006"]
    assert report["summary"]["worlds"] == 2
    navs = {w.name: w for w in load_barn_dir(WORLDS)}
    for r in report["worlds"]:
        # the baseline is the navigation benchmark's own run of the world, unchanged
        own = run_world(navs[r["world"]], "curlnav", BenchSetup())
        assert r["sim"]["outcome"] == own["outcome"] and r["sim"]["time_s"] == own["time_s"]
        twin = r["twin"]
        assert twin["outcome"] == "reached", twin
        # a cycle per scan, a scan every 100 ms of simulated time
        assert twin["cycles"] == pytest.approx(twin["simulated_time_s"] / 0.1, abs=20)
        assert twin["estimation"]["position_median_m"] < 0.1
        folder = tmp_path / "twin-barn" / r["world"]
        assert json.loads((folder / "result.json").read_text())["outcome"] == "reached"
        assert (folder / "trajectory.png").stat().st_size > 10_000
        assert not (folder / "run.mcap").exists()  # kept only for runs that did not reach
    md = (tmp_path / "twin-barn.md").read_text()
    assert "| twin (runtime, drivers, EKF, firmware in the virtual UNO) | 2 | 1.000 |" in md


def test_the_report_names_the_firmware_clock_once_the_twin_sets_it():
    prog = _program()
    runs = [{"twin": {"clocks": {"uptime_s": 5000.0, "urg_ms": 1}}}, {"twin": {"outcome": "error"}}]
    assert prog._firmware_clock(runs) == ""
    runs += [{"twin": {"clocks": {"fw_boot_ms": 2**32 - 4200}}}, {"twin": {"clocks": {"fw_boot_ms": 2**32 - 7900}}}]
    assert prog._firmware_clock(runs) == ", the firmware's time_ms 4.2 to 7.9 s before its 32-bit wrap at boot"
