"""The navigation benchmark harness: BARN scoring, world loading and generation, outcomes on
small generated worlds, repeatability and the `curlnav bench nav` command line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curlnav.bench.nav import BenchSetup, barn_score, run_bench, run_world, summarize
from curlnav.bench.worlds import (
    BARN_GOAL,
    BARN_START,
    NavWorld,
    WorldsError,
    generate,
    load_barn_dir,
    reference_path_length,
)
from curlnav.cli import main
from curlnav.planners import PLANNERS, Command
from curlnav.sim.world import World

SETUP = BenchSetup()


# -- scoring -----------------------------------------------------------------------------------


def test_score_matches_hand_computed_values():
    # reference 12 m: t_opt = 6 s; the score is t_opt / clip(t, 12 s, 48 s).
    assert barn_score(True, 5.0, 12.0) == pytest.approx(0.5)  # faster than 2 t_opt: capped
    assert barn_score(True, 12.0, 12.0) == pytest.approx(0.5)
    assert barn_score(True, 20.0, 12.0) == pytest.approx(6.0 / 20.0)
    assert barn_score(True, 48.0, 12.0) == pytest.approx(0.125)
    assert barn_score(True, 90.0, 12.0) == pytest.approx(0.125)  # slower than 8 t_opt: floor
    assert barn_score(False, 20.0, 12.0) == 0.0


def test_score_refuses_a_bad_reference():
    with pytest.raises(ValueError, match="reference"):
        barn_score(True, 10.0, 0.0)


# -- worlds ------------------------------------------------------------------------------------


def test_generated_worlds_repeat_for_a_seed_and_change_with_it():
    a = generate("all", 4, seed=5)
    b = generate("all", 4, seed=5)
    c = generate("all", 4, seed=6)
    assert [w.name for w in a] == [w.name for w in b]
    assert all(np.array_equal(x.world.circles, y.world.circles) for x, y in zip(a, b))
    assert not all(np.array_equal(x.world.circles, y.world.circles) for x, y in zip(a, c))
    assert {w.kind for w in a} == {"forest", "corridor", "utrap", "gap"}


def test_gap_worlds_narrower_than_the_robot_have_no_way_through():
    worlds = generate("gap", 6, seed=1)
    widths = [float(w.name.rsplit("-g", 1)[1]) for w in worlds]
    for width, w in zip(widths, worlds):
        assert w.passable == (width > 0.430), (w.name, w.passable)


def test_reference_path_goes_round_a_wall():
    # A wall right across the straight line: the path must go round its end.
    wall = np.array([[x, 8.0, 0.075] for x in np.arange(-3.0, -0.9, 0.15)])
    ref = reference_path_length(World(circles=wall), BARN_START[:2], BARN_GOAL)
    assert ref > 10.0 + 0.2
    assert ref < 10.0 + 2.0
    assert reference_path_length(
        World(circles=np.array([[-2.0, 20.0, 0.1]])), BARN_START[:2], BARN_GOAL
    ) == pytest.approx(10.0, abs=0.01)


def test_bad_worlds_directory_is_refused_clearly(tmp_path):
    with pytest.raises(WorldsError, match="not a directory"):
        load_barn_dir(tmp_path / "missing")
    with pytest.raises(WorldsError, match="no index.csv"):
        load_barn_dir(tmp_path)
    (tmp_path / "index.csv").write_text("world,cylinders,reference_path_m\n0,2,10.5\n")
    with pytest.raises(WorldsError, match="world_000.csv is missing"):
        load_barn_dir(tmp_path)
    (tmp_path / "world_000.csv").write_text("x_m,y_m\n-2.0,8.0\n")
    with pytest.raises(WorldsError, match="has 1 cylinders"):
        load_barn_dir(tmp_path)
    (tmp_path / "world_000.csv").write_text("x_m,y_m\n-2.0,8.0\n-2.0,nope\n")
    with pytest.raises(WorldsError, match=r"world_000.csv:3: y_m 'nope' is not a number"):
        load_barn_dir(tmp_path)
    (tmp_path / "index.csv").write_text("world,cyl\n")
    with pytest.raises(WorldsError, match="header"):
        load_barn_dir(tmp_path)


def test_a_barn_format_directory_loads(tmp_path):
    (tmp_path / "index.csv").write_text("world,cylinders,reference_path_m\n4,2,10.5\n")
    (tmp_path / "world_004.csv").write_text("x_m,y_m\n-2.0,8.0\n-1.0,8.0\n")
    [w] = load_barn_dir(tmp_path)
    assert w.name == "barn-004" and w.reference_path_m == 10.5
    assert w.world.circles.tolist() == [[-2.0, 8.0, 0.075], [-1.0, 8.0, 0.075]]


# -- runs --------------------------------------------------------------------------------------


def test_narrow_gap_ends_as_no_way_through_never_a_collision():
    # The 0.38 m gap: narrower than the robot (0.43 m) by less than its margins.
    w = generate("gap", 2, seed=1)[1]
    assert w.name.endswith("g0.38") and not w.passable
    res = run_world(w, "curlnav", SETUP)
    assert res["outcome"] == "no-way-through", res
    assert res["final_distance_m"] > 3.0


def test_a_wide_gap_is_found_and_scored():
    [w] = [w for w in generate("gap", 6, seed=1) if w.name.endswith("g1.30")]
    res = run_world(w, "curlnav", SETUP)
    assert res["outcome"] == "success", res
    assert res["final_distance_m"] <= 1.0
    t_opt = w.reference_path_m / 2
    assert res["score"] == pytest.approx(t_opt / min(max(res["time_s"], 2 * t_opt), 8 * t_opt), rel=1e-4)
    assert res["path_ratio"] >= 0.9  # cannot beat the shortest path by much (goal radius 1 m)


class _Straight:
    """A planner that ignores the scan and drives straight ahead at full speed."""

    name = "straight"

    @dataclasses.dataclass(frozen=True)
    class Settings:
        speed: float = 1.0

    def __init__(self, robot, settings):
        self.settings = settings

    def reset(self, pose, goal):
        pass

    def step(self, obs):
        return Command(self.settings.speed, self.settings.speed, mode="straight")


class _Clocked(_Straight):
    """_Straight, keeping the times it is given and noting its first cycle as an event."""

    name = "clocked"
    made: list[_Clocked] = []  # every one made, newest last

    def reset(self, pose, goal):
        self.times, self.events = [], []
        _Clocked.made.append(self)

    def step(self, obs):
        if not self.times:
            self.events.append((obs.time, "first cycle"))
        self.times.append(obs.time)
        return Command(0.0, 0.0, mode="straight")


def test_the_planner_clock_starts_at_an_uptime_and_the_report_at_the_run_start(monkeypatch):
    # A robot's host clock counts from its boot: the planner is handed those times, one cycle
    # apart; the report's times (events, the outcome's) are the run's own, from 0.
    monkeypatch.setitem(PLANNERS, "clocked", _Clocked)
    open_world = NavWorld("open", "test", World(circles=np.empty((0, 3))), reference_path_m=10.0, time_limit_s=1.0)
    res = run_world(open_world, "clocked", SETUP)
    times = np.array(_Clocked.made[-1].times)
    assert SETUP.clock_start_s > 3600.0 and times[0] == SETUP.clock_start_s
    assert np.allclose(np.diff(times), SETUP.control_dt, atol=1e-9) and len(times) == 10
    assert res["events"] == [[0.0, "first cycle"]]
    assert res["outcome"] == "timeout" and res["time_s"] == 1.0


def test_contact_is_a_collision_at_the_right_place(monkeypatch):
    monkeypatch.setitem(PLANNERS, "straight", _Straight)
    wall = World(circles=np.array([[x, 5.0, 0.075] for x in np.arange(-3.0, -1.0, 0.15)]))
    res = run_world(NavWorld("wall", "test", wall, reference_path_m=10.0), "straight", SETUP)
    assert res["outcome"] == "collision"
    # The front of the footprint (0.254 m ahead of the centre) meets the cylinders' faces.
    assert res["contact_pose"][1] == pytest.approx(5.0 - 0.075 - 0.254, abs=0.03)
    assert res["score"] == 0.0 and res["path_ratio"] is None
    assert res["contact_speed_mps"] > 1.5  # driving forwards into it at nearly 2 m/s
    # 1.67 m at 2 m/s is 0.84 s, plus the motors' 0.1 s time constant from rest.
    assert 0.9 < res["time_s"] < 1.0


def test_same_seed_same_results_whatever_the_process_count():
    worlds = generate("corridor", 2, seed=2)
    a = run_bench(worlds, "curlnav", SETUP, jobs=2, progress=False)
    b = run_bench(worlds, "curlnav", SETUP, jobs=1, progress=False)

    def strip(rep):
        return [{k: v for k, v in r.items() if not k.startswith("compute")} for r in rep["worlds"]]

    assert strip(a) == strip(b)
    assert [r["world"] for r in a["worlds"]] == [w.name for w in worlds]


def test_summary_rates():
    rows = [
        dict(passable=True, outcome=o, score=s, path_ratio=p, time_s=t, compute_us_median=9)
        for o, s, p, t in (
            ("success", 0.4, 1.1, 10.0),
            ("success", 0.2, 1.3, 20.0),
            ("collision", 0.0, None, 3.0),
            ("timeout", 0.0, None, 100.0),
        )
    ]
    rows.append(
        dict(passable=False, outcome="no-way-through", score=0.0, path_ratio=None, time_s=30.0, compute_us_median=9)
    )
    rows[-1]["kind"] = "gap"
    s = summarize(rows)
    assert s["by_kind"]["gap"] == {
        "worlds": 1,
        "passable": 0,
        "success": 0,
        "collision": 0,
        "timeout": 0,
        "no-way-through": 1,
    }
    assert s["by_kind"][""]["success"] == 2
    assert s["success_rate"] == 0.5 and s["collision_rate"] == 0.25
    assert s["collisions"] == 1 and s["collisions_backing_up"] == 0
    assert s["timeout_rate"] == 0.25 and s["mean_score"] == pytest.approx(0.15)
    assert s["mean_path_ratio"] == pytest.approx(1.2)
    assert s["blocked_worlds"] == 1 and s["blocked_no_way_through_rate"] == 1.0


def test_summary_pools_every_step_for_the_compute_percentiles():
    rows = [
        dict(
            passable=True, outcome="success", score=0.5, path_ratio=1.0, time_s=5.0, compute_us=list(range(1, 100))
        ),  # 1 .. 99 us
        dict(passable=True, outcome="success", score=0.5, path_ratio=1.0, time_s=5.0, compute_us=[5000]),
    ]  # one slow step in another world
    s = summarize(rows)
    assert s["compute_us_median"] == 50.5
    assert s["compute_us_max"] == 5000
    assert s["compute_us_p99"] == pytest.approx(np.percentile(list(range(1, 100)) + [5000], 99), abs=0.05)


def test_target_lines_judge_each_target_with_its_number():
    from curlnav.bench.navcli import target_lines

    def report(label, **summary):
        base = dict(
            success_rate=0.993,
            collisions=0,
            mean_score=0.46,
            compute_us_median=400.0,
            compute_us_p99=1900.0,
            by_kind={"barn": {"passable": 150, "success": 149}},
        )
        return {"planner": label, "label": label, "summary": {**base, **summary}}

    good, bad = target_lines(
        [report("a"), report("b", success_rate=0.98, collisions=2, mean_score=0.3, compute_us_p99=2500.0)]
    )
    assert good == (
        "targets a: success >= 0.99 0.993 met; collisions == 0 0 met; mean score "
        ">= 0.45 0.460 met; us/step median <= 500 400 met; p99 <= 2000 1900 met"
    )
    assert "success >= 0.99 0.980 NOT met" in bad and "collisions == 0 2 NOT met" in bad
    assert "mean score >= 0.45 0.300 NOT met" in bad and "p99 <= 2000 2500 NOT met" in bad
    gen = {
        "by_kind": {"forest": {"passable": 12, "success": 11}, "gap": {"passable": 8, "success": 8}},
        "blocked_worlds": 4,
        "blocked_no_way_through_rate": 0.75,
    }
    (line,) = target_lines([report("c", **gen)])
    assert "forest success >= 0.98 0.917 NOT met" in line and "gap success >= 0.98 1.000 met" in line
    assert "blocked: no way through == 1 0.750 NOT met" in line and "mean score" not in line


# -- command line ------------------------------------------------------------------------------


def test_cli_writes_reports_and_a_markdown_table(tmp_path, capsys):
    out = tmp_path / "nav-{planner}.json"
    md = tmp_path / "summary.md"
    rc = main(
        [
            "bench",
            "nav",
            "--generate",
            "utrap",
            "--count",
            "1",
            "--seed",
            "3",
            "--planner",
            "curlnav,paper",
            "--out",
            str(out),
            "--markdown",
            str(md),
            "--jobs",
            "1",
            "--quiet",
            "--plot",
            str(tmp_path / "plots"),
            "--plot-all",
        ]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "curlnav" in printed and "paper" in printed
    for name in ("curlnav", "paper"):
        rep = json.loads((tmp_path / f"nav-{name}.json").read_text())
        assert rep["planner"] == name and len(rep["worlds"]) == 1
        assert rep["worlds"][0]["outcome"] in ("success", "collision", "timeout", "no-way-through")
        png = tmp_path / "plots" / name / f"{rep['worlds'][0]['world']}-{name}.png"
        assert rep["worlds"][0]["plot"] == str(png)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "path" not in rep["worlds"][0]  # the picture has it; the JSON stays small
    table = md.read_text()
    assert table.startswith("| planner |") and "| curlnav |" in table
    # The same table and target lines again from the saved reports, nothing run.
    again = tmp_path / "again.md"
    reports = [str(tmp_path / f"nav-{name}.json") for name in ("curlnav", "paper")]
    assert main(["bench", "nav-table", *reports, "--markdown", str(again)]) == 0
    assert again.read_text() == table
    assert capsys.readouterr().out == printed


def _report(tmp_path, name: str, drop: tuple[str, ...] = (), **changes) -> str:
    doc = {
        "planner": name,
        "label": name,
        "setup": {"seed": 1, "lidar_beams": 720, "planner_settings": []},
        "summary": {"success_rate": 1.0},
        "worlds": [{"world": "gap-000"}],
        "worlds_source": {"dirs": [], "generate": "gap", "count": 1, "every": 1},
        "jobs": 1,
        "wall_time_s": 1.0,
        **changes,
    }
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps({k: v for k, v in doc.items() if k not in drop}))
    return str(path)


@pytest.mark.parametrize(
    "second, message",
    [
        ({"worlds": [{"world": "gap-001"}]}, "b.json: not the same benchmark as {a}: another list of worlds"),
        ({"worlds_source": {"dirs": ["x"]}}, "b.json: not the same benchmark as {a}: other worlds"),
        ({"setup": {"seed": 2, "lidar_beams": 720}}, "not the same benchmark as {a}: another benchmark set-up (seed)"),
        ({"planner": "a", "label": "a"}, "planner a given twice"),
        ({"worlds": "none"}, "b.json: its 'worlds' is not a list of world results"),
        ({"drop": ("summary", "jobs")}, "b.json: not a bench nav report (no summary, jobs)"),
    ],
)
def test_nav_table_refuses_reports_of_another_benchmark(tmp_path, capsys, second, message):
    a = _report(tmp_path, "a")
    b = _report(tmp_path, "b", **second)
    assert main(["bench", "nav-table", a, b]) == 2
    assert message.format(a=a) in capsys.readouterr().err


@pytest.mark.parametrize(
    "content, message",
    [(None, "no such file"), ("{", "not JSON (line 1"), ("[1]", "not a bench nav report"), (b"\xff", "not a text")],
)
def test_nav_table_refuses_a_file_that_is_no_report(tmp_path, capsys, content, message):
    path = tmp_path / "r.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    assert main(["bench", "nav-table", str(path)]) == 2
    assert f"bench nav-table: {path}: {message}" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--worlds", "/no/such/dir"], "not a directory"),
        ([], "no worlds"),
        (["--generate", "gap", "--planner", "nope"], "unknown planner 'nope'"),
        (["--generate", "gap", "--count", "0"], "--count must be at least 1"),
        (["--generate", "gap", "--planner", "paper,apf", "--out", "x.json"], "must contain {planner}"),
        (["--generate", "gap", "--sweep", "t0=0.1,0.2", "--out", "x.json"], "must contain {planner}"),
        (["--generate", "gap", "--sweep", "t0="], "NAME=VALUE"),
        (["--generate", "gap", "--set", "t0"], "NAME=VALUE"),
        (["--generate", "gap", "--set", "sigma=2"], "--set sigma=2: is not a setting of the curlnav planner"),
        (["--generate", "gap", "--set", "t0=fast"], "curlnav: --set t0=fast: must be a number, got 'fast'\n"),
        (["--generate", "gap", "--set", "cruise_speed=-2"], "curlnav: --set cruise_speed=-2: must be positive"),
        (["--generate", "gap", "--sweep", "t0=0.1,nan"], "curlnav: --sweep t0=nan: must be finite, got 'nan'\n"),
        (["--generate", "gap", "--planner", "apf", "--set", "t0=1"], "--set t0=1: is not a setting of the apf planner"),
    ],
)
def test_cli_refuses_bad_input(argv, message, capsys):
    try:
        status = main(["bench", "nav", *argv])
    except SystemExit as exc:  # refused by the parser (an unknown --planner), as a usage error
        status = exc.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_cli_error_exit_status_from_the_installed_command():
    proc = subprocess.run(
        [sys.executable, "-m", "curlnav", "bench", "nav", "--worlds", "/no/dir"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "curlnav: /no/dir: not a directory" in proc.stderr


def test_the_shared_barn_worlds_load():
    barn = Path(__file__).resolve().parents[2].parent / "shared" / "worlds" / "barn"
    if not barn.is_dir():
        pytest.skip(f"{barn} is not there")
    worlds = load_barn_dir(barn)
    assert len(worlds) == 150
    assert all(181 <= len(w.world.circles) <= 365 for w in worlds)
    assert all(w.passable and w.reference_path_m > 10.0 for w in worlds)


def test_steptime_times_the_planner_against_a_git_revision(tmp_path, capsys):
    barn = Path(__file__).resolve().parents[3] / "shared" / "worlds" / "barn"
    if not barn.is_dir():
        pytest.skip("no ../shared/worlds/barn")
    out = tmp_path / "steptime.json"
    assert (
        main(["bench", "steptime", "--worlds", str(barn), "--every", "150", "--baseline", "HEAD", "--out", str(out)])
        == 0
    )
    printed = capsys.readouterr().out
    assert "curlnav step, current: median" in printed and "baseline HEAD" in printed
    rep = json.loads(out.read_text())
    assert rep["worlds"] == 1 and rep["current"]["steps"] == rep["baseline_step"]["steps"] > 10
    assert 0 < rep["current"]["median_us"] <= rep["current"]["p99_us"] <= rep["current"]["max_us"]
    assert rep["current_cpu"]["steps"] == rep["baseline_cpu"]["steps"] == rep["current"]["steps"]
    assert "current, CPU: median" in printed


def test_steptime_baseline_runs_on_the_package_as_it_was_at_the_revision():
    """The baseline planner imports its guidance, local map and tracker from the revision's
    copy, not from today's package (else a faster helper would speed the baseline up too)."""
    import curlnav.planners.localmap as today
    from curlnav.bench.steptime import load_baseline

    Baseline = load_baseline("HEAD")
    module = sys.modules[Baseline.__module__]
    assert Baseline.__module__ == "curlnav_at_HEAD.planners.curlnav"
    assert module.LocalMap is not today.LocalMap
    assert module.LocalMap.__module__ == "curlnav_at_HEAD.planners.localmap"
    assert Path(module.__file__).read_text().count("curlnav_at_HEAD.") >= 3  # its own imports renamed


def test_steptime_refuses_an_unknown_revision(capsys):
    barn = Path(__file__).resolve().parents[3] / "shared" / "worlds" / "barn"
    if not barn.is_dir():
        pytest.skip("no ../shared/worlds/barn")
    assert main(["bench", "steptime", "--worlds", str(barn), "--baseline", "no-such-rev"]) == 2
    assert "--baseline no-such-rev: cannot read" in capsys.readouterr().err


def test_a_generated_world_is_clearly_passable_or_clearly_blocked():
    """A draw whose narrowest way is wider than the robot but within the margin (a wall
    with a 0.50 m gap) is drawn again; 0.30 m is blocked, 0.60 m passable."""
    from curlnav.bench import worlds as W

    gaps = iter([0.50, 0.50, 0.60])

    def wall_gap(rng, j):
        gap, r = next(gaps), W.BARN_CYLINDER_RADIUS_M
        left = W._row(W.BOX_X[0], 7.0, -2.0 - gap / 2 - r, 7.0)[1:]
        right = W._row(-2.0 + gap / 2 + r, 7.0, W.BOX_X[1], 7.0)[:-1]
        return f"g{gap:.2f}", W._cylinders(np.vstack([W.barn_box(), left, right]))

    label, world, ref = W._draw(wall_gap, np.random.default_rng(0), 0)
    assert label == "g0.60" and ref is not None
    gaps = iter([0.30])
    label, world, ref = W._draw(wall_gap, np.random.default_rng(0), 0)
    assert label == "g0.30" and ref is None
