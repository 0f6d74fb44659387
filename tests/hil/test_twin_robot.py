"""The twin as a robot, in lockstep (deterministic, not timing-dependent): its clocks start at a
seeded uptime with the LIDAR's time stamp about to wrap, the robot is not the default size and
its LIDAR is off-centre, turned and blind behind; reader threads and the whole host are late,
the LIDAR's cable is pulled; Ctrl-C ends a run as on the robot. Each of the runtime bugs these
were written against (planner stall at uptime, a reader thread killed by a late reading, real
obstacles taken for self-hits, the start-up check blind to the mount's yaw, soft hits lost in
dense mode) fails one of them."""

from __future__ import annotations

import json
import math
import time

import pytest
from _proc import ctrl_c, running, wait_for_line

from curlnav.runtime.log import read_log
from curlnav.runtime.twin import Pause, run_twin
from curlnav.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, firmware):
    out = tmp_path_factory.mktemp("twin-robot")
    result, rt = run_twin(load_scenario("twin-robot"), out)
    return result, rt, out


def test_the_twin_robot_scenario_differs_from_every_default():
    from curlnav.drivers.fakes.simlidar import STEP_RAD
    from curlnav.drivers.urg04lx import FIRST_STEP, LAST_STEP
    from curlnav.perception.lidar import LidarMount
    from curlnav.planners import RobotSpec
    from curlnav.runtime.config import SCHEMA

    s = load_scenario("twin-robot")
    spec, mount = RobotSpec(), LidarMount()
    assert (s.footprint.length, s.footprint.width, s.track) != (spec.length, spec.width, spec.track)
    assert s.footprint.length != SCHEMA["robot"]["length_m"][1]
    assert s.footprint.width != SCHEMA["robot"]["width_m"][1]
    assert s.twin["lidar_mount_x_m"] not in (mount.x, 0.4 * s.footprint.length)
    assert s.twin["lidar_mount_y_m"] != 0.0 and 2.0 <= abs(s.twin["lidar_mount_yaw_deg"]) <= 10.0
    # the URG-04LX's 240 degrees: blind behind
    assert math.degrees((LAST_STEP - FIRST_STEP + 1) * STEP_RAD) == pytest.approx(240.0, abs=0.5)


def test_twin_robot_reaches_the_target_on_a_robots_clocks(robot_run):
    result, rt, out = robot_run
    assert result.outcome == "reached" and result.collision_pose is None, result.outcome
    # the clocks: a host up for hours to weeks, the URG's 24-bit stamp wrapped during the run
    assert 3600.0 <= rt.clocks["uptime_s"] <= 21 * 86400.0
    assert rt.events[0].t > rt.clocks["uptime_s"]
    assert rt.clocks["lidar_timestamp_wraps"] >= 1 and rt.lidar.stats.timestamp_wraps >= 1
    assert rt.rejected_readings == {} and rt.firmware.telemetry_rejected == 0


def test_twin_robot_planner_does_not_stall_at_uptime(robot_run):
    """Bug 1: the planner's progress clock started at 0 s, so at an uptime of weeks its first
    cycle was a stall (escape mode, a failure used)."""
    result, rt, out = robot_run
    planner = rt.cycle.planner
    assert not [e for _, e in planner.events if "stall" in e], planner.events
    assert "escape" not in result.modes[:300]


def test_twin_robot_sees_the_post_beside_it(robot_run):
    """Bug 3: the self-hit box was the default one (0.45 x 0.4 m), which holds the post 6 cm
    beside this robot. The twin's LIDAR never sees the robot itself: every self-hit would be a
    real obstacle dropped."""
    result, rt, out = robot_run
    assert rt.self_hits == 0
    assert rt.lidar_filter.body == pytest.approx((-0.16, 0.16, -0.11, 0.11))


def test_twin_robot_log_adds_up_with_soft_hits_in_dense_mode(robot_run):
    """Bug 5: in dense mode the field dropped the soft hits, and the logged split (T + H + S
    from the logged D factors) did not add up to the logged G."""
    result, rt, out = robot_run
    meta, topics = read_log(out / "run.mcap")
    fields = [f for _, f in topics["/field"]]
    dense_soft = [f for f in fields if f["mode"] in ("dense", "escape") and f["soft_hits"]]
    assert len(dense_soft) >= 5  # the camera sees the patch while going round the gap
    for f in fields:
        for axis in "xy":
            assert f["T"][axis] + f["H"][axis] + f["S"][axis] == pytest.approx(f["G"][axis], abs=1e-9)
    assert any(math.hypot(f["S"]["x"], f["S"]["y"]) > 1e-6 for f in dense_soft)


def test_late_threads_a_frozen_host_and_a_pulled_lidar_cable(tmp_path, firmware):
    """Bug 2 (a reading older than the filter killed its reader), and the STOP within 300 ms of
    the LIDAR's cable being pulled, on the lockstep clock (no machine load can fail it, no slow
    machine can hide a late STOP)."""
    pauses = [Pause("imu", 5.0, 1.0), Pause("uwb", 7.0, 0.3), Pause("host", 8.0, 1.0), Pause("lidar", 10.0, 1.0)]
    result, rt = run_twin(load_scenario("twin-robot"), tmp_path, max_time=13.0, pauses=pauses)
    assert result.collision_pose is None
    imu, uwb, host, lidar = rt.faults
    # the IMU thread stalls mid-reading: the heading goes stale, the robot stops; its late
    # reading is refused and counted (the thread goes on), fresh headings start it again
    assert "no IMU heading" in imu["stop_reason"]
    assert imu["stopped_after_s"] <= rt.config.guidance.stale_after_s + 0.1 + 0.02
    assert 0.0 <= imu["drove_again_after_s"] <= 0.2
    assert any(d.startswith("imu:") for d in imu["dropped"])
    assert rt.rejected_readings["imu"] >= 1 and rt.rejected_readings["uwb"] >= 1
    assert any(d.startswith("uwb:") for d in uwb["dropped"])
    assert uwb["stop_reason"] is None  # 300 ms without UWB: dead reckoning covers it
    # the whole host frozen for a second: the firmware's time-to-live (300 ms) stops the wheels
    assert host["wheels_still_after_s"] <= rt.config.firmware.ttl_ms / 1000.0 + 0.05
    assert 0.0 <= host["wheels_turning_again_after_s"] <= 0.3
    # the LIDAR's cable pulled: STOP within 300 ms (simulated), driving again once it is back
    assert lidar["stop_reason"].startswith("lidar lost")
    assert lidar["stopped_after_s"] < 0.300
    assert 0.0 <= lidar["drove_again_after_s"] <= 0.5
    kinds = [e.kind for e in rt.events]
    assert "lidar_lost" in kinds and "lidar_back" in kinds
    # the run went on after all of it: the wheels turn in its last second
    assert abs(result.wheel_speeds[-100:]).max() > 0.1


ALIGN_SCENARIO = """
title = "a wall ahead at the start, the LIDAR turned 35 degrees"
[robot]
track_m = 0.18
wheelbase_m = 0.2
footprint_m = [0.3, 0.22]
start = [0.0, 0.0]
heading_deg = 0.0
cruise_speed_mps = 0.6
[guidance]
clearance = 0.15
[run]
target = [6.0, 0.0]
max_time_s = 4.0
sensing = "sensors"
[world]
segments = [[0.5, -1.0, 0.5, 1.0]]
[twin]
lidar_mount_x_m = 0.0
lidar_mount_yaw_deg = 35.0
[expect]
outcome = ["timeout"]
"""


def test_the_start_up_check_looks_where_the_robot_goes(tmp_path, firmware):
    """Bug 4: a wall 0.35 m ahead of the robot (at -35 degrees for a LIDAR turned 35 degrees):
    the start-up check looked 30 degrees either side of the LIDAR's front, missed it, and the
    robot drove into the wall while aligning."""
    path = tmp_path / "align.toml"
    path.write_text(ALIGN_SCENARIO)
    result, rt = run_twin(load_scenario(path), tmp_path / "out")
    assert result.collision_pose is None and result.outcome == "timeout"
    assert math.dist(result.poses[-1][:2], result.poses[0][:2]) < 0.05
    assert any(e.kind == "stop" and "blocked" in e.detail for e in rt.events)


def test_ctrl_c_in_a_lockstep_twin_ends_like_a_robot(tmp_path, firmware):
    """Ctrl-C: STOP sent, the log closed and readable, result.json says "interrupted", exit
    status 130."""
    out = tmp_path / "out"
    with running(["twin", "twin-robot", "--out", str(out)]) as proc:
        wait_for_line(proc, "log: recording")
        # a few seconds into the run (it takes 15 s simulated, about 6 s of wall time here);
        # not the log's size: the MCAP writer holds a 256 KB chunk, about the whole run
        time.sleep(2.0)
        stdout, stderr = ctrl_c(proc)
    result = json.loads((out / "result.json").read_text())
    assert result["outcome"] == "interrupted" and result["runtime"]["outcome"] == "interrupted"
    assert "not running" not in stderr, stderr
    meta, topics = read_log(out / "run.mcap")
    assert not meta.get("truncated")  # closed properly
    last = topics["/command"][-1][1]
    assert last["stop"] and last["reason"] == "interrupted"
    events = result["runtime"]["events"]
    assert events[-1][1:] == ["end", "interrupted"]
    assert (out / "run.log").read_text().strip()  # the runtime's log, next to the MCAP log


@pytest.mark.twin
def test_ctrl_c_in_a_realtime_twin_ends_like_a_robot(tmp_path, firmware):
    """The same ending paced to the wall clock, with the runtime's own threads: once ended with
    exit status 1 and a result that called it a timeout, once with "harness is not running"
    (the terminal's SIGINT killed the virtual UNO), once with a device-unplugged warning."""
    out = tmp_path / "out"
    with running(["twin", "twin-robot", "--realtime", "--out", str(out)], new_session=True) as proc:
        wait_for_line(proc, "log: recording")
        time.sleep(3.0)
        stdout, stderr = ctrl_c(proc, group=True)  # as the terminal does: the whole process group
    assert "not running" not in stderr and "unplugged" not in stderr, stderr
    result = json.loads((out / "result.json").read_text())
    assert result["outcome"] == "interrupted"
    meta, topics = read_log(out / "run.mcap")
    assert not meta.get("truncated")
    last = topics["/command"][-1][1]
    assert last["stop"] and last["reason"] == "interrupted"
