"""tools/bench/twin_barn.py: the twin on BARN worlds against the simulator. A smoke run on two
worlds (`make test-twin`), and the world selection's refusals (quick, no twin)."""

from __future__ import annotations

import importlib
import json
import sys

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
