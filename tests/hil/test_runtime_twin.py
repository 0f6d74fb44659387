"""The digital twin: the runtime, its drivers and the firmware in the virtual UNO drive the
paper's sparse scenario and a BARN world to the target with no collision, in lockstep on
simulated time (so the same run gives the same path); its log opens and replays; and the
paced real-time twin (`make test-twin`) reaches a target too."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from curlnav.cli import main
from curlnav.runtime.log import read_log
from curlnav.runtime.twin import run_twin
from curlnav.sim.scenario import load_scenario


def _result(out):
    return json.loads((out / "result.json").read_text())


def test_twin_of_paper_sparse_reaches_the_target_and_its_log_replays(tmp_path, firmware, capsys):
    status = main(["twin", "paper-sparse", "--out", str(tmp_path)])
    printed = capsys.readouterr().out
    assert status == 0, printed
    result = _result(tmp_path)
    assert result["outcome"] == "reached" and not result["collided"], result
    assert result["final_distance_m"] <= load_scenario("paper-sparse").goal_tolerance
    assert "lockstep" in result["plant"]
    rt = result["runtime"]
    # a cycle per scan, every 100 ms of simulated time, each with its command
    assert rt["cycles"] == pytest.approx(result["simulated_time_s"] / 0.1, abs=15)
    assert rt["drives"] >= rt["cycles"] - 5 and rt["timing_ms"]["total"]["n"] == rt["cycles"]
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000
    assert "reached" in printed and "scan->DRIVE written median" in printed

    # the run's MCAP log holds every topic, and the guidance replayed over it agrees
    meta, topics = read_log(tmp_path / "run.mcap")
    assert meta["target"] == [40.0, 17.5]
    assert len(topics["/scan"]) == rt["cycles"] and len(topics["/telemetry"]) > 100
    assert topics["/hits"] and topics["/field"] and topics["/command"] and topics["/estimate"]
    # the field's split is the planner's own: |T| = its T0, and T + H + S = G
    t0 = meta["guidance"]["t0"]
    assert t0 == 0.3  # the curlnav planner's, not the paper's 0.01 of the scenario file
    for _, f in topics["/field"]:
        assert math.hypot(f["T"]["x"], f["T"]["y"]) == pytest.approx(t0)
        for axis in "xy":
            assert f["T"][axis] + f["H"][axis] + f["S"][axis] == pytest.approx(f["G"][axis], abs=1e-9)
    assert any(f["soft_hits"] for _, f in topics["/field"])  # the camera saw the soft obstacles
    assert main(["replay", str(tmp_path / "run.mcap")]) == 0
    replayed = capsys.readouterr().out
    cycles, agree = (int(w) for w in replayed.split()[1:5:3])
    assert cycles > 100 and agree == cycles, replayed


def test_twin_of_a_barn_world_reaches_the_target_without_collision(tmp_path, firmware):
    result, rt = run_twin(load_scenario("barn-10"), tmp_path)
    assert result.outcome == "reached" and result.collision_pose is None, result.outcome
    assert result.expectation_met, result.expectation_problems
    # it drove between the cylinders, seeing them through the fake URG: hits in every cycle
    assert rt.lidar.stats.scans >= rt.stats.cycles > 50
    assert rt.lidar.stats.dropped_scans == 0 and rt.firmware.bad_frames == 0
    assert rt.estimator.ekf.rejected_uwb == 0


def test_lockstep_twin_repeats_itself_exactly(tmp_path, firmware):
    scenario = load_scenario("single-obstacle")
    a, rt_a = run_twin(scenario, tmp_path / "a", max_time=3.0)
    b, rt_b = run_twin(scenario, tmp_path / "b", max_time=3.0)
    assert a.outcome == b.outcome == "timeout"  # 3 s is not enough for 20 m
    assert len(a.poses) == len(b.poses) > 250
    np.testing.assert_array_equal(a.poses, b.poses)
    assert rt_a.last_command.frame(0) == rt_b.last_command.frame(0)
    assert math.dist(a.poses[-1][:2], a.poses[0][:2]) > 3.0  # it did drive


@pytest.mark.twin
def test_realtime_twin_reaches_the_target(tmp_path, firmware, capsys):
    # paced to the wall clock: `make test-twin`, not `make test` (a loaded machine slows it)
    status = main(["twin", "single-obstacle", "--realtime", "--out", str(tmp_path), "--max-time", "90"])
    printed = capsys.readouterr().out
    assert status == 0, printed
    result = _result(tmp_path)
    assert result["outcome"] == "reached" and not result["collided"]
    assert "real time" in result["plant"]
