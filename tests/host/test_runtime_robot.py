"""The runtime as it meets a robot: a clock at uptime, late threads, a robot that is not the
default size, a LIDAR that is turned on its mount. Each test here failed on the runtime before
the fix it names."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from curlnav.drivers.urg04lx import Scan, step_angle
from curlnav.estimation.ekf import EkfConfig, PoseEkf
from curlnav.guidance import GuidanceConfig, field_at
from curlnav.planners import Observation, RobotSpec, make_planner
from curlnav.runtime.config import config_from_dict
from curlnav.runtime.loop import Runtime

UPTIME_S = 5000.0  # a robot that booted an hour and a half ago


def make_config(robot=None, lidar=None, guidance=None):
    return config_from_dict(
        {
            "robot": {"wheel_radius_m": 0.05, "track_m": 0.2, "ticks_per_rev": 1000, **(robot or {})},
            "lidar": {"port": "/dev/null-lidar", **(lidar or {})},
            "imu": {"port": "/dev/null-imu"},
            "uwb": {"port": "/dev/null-uwb"},
            "firmware": {"port": "/dev/null-firmware"},
            "guidance": guidance or {},
        }
    )


def observation(t, pose, goal, hits=np.empty((0, 2)), soft=np.empty((0, 2)), v=(0.0, 0.0)):
    return Observation(
        time=t,
        pose=np.asarray(pose, float),
        velocity=np.asarray(v, float),
        goal=np.asarray(goal, float),
        angles=np.empty(0),
        ranges=np.empty(0),
        hits=np.asarray(hits, float).reshape(-1, 2),
        soft=np.asarray(soft, float).reshape(-1, 2),
    )


# ---- bug 1: the planner's progress clock started at 0 s, not at the first observation -------


def test_planner_started_at_uptime_does_not_stall_on_its_first_cycle():
    planner = make_planner("curlnav", RobotSpec())
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0])
    planner.reset(pose, goal)
    cmd = planner.step(observation(UPTIME_S, pose, goal))  # open space, goal straight ahead
    assert cmd.mode == "sparse" and not cmd.gave_up
    assert planner.events == []  # no "stall with rotation +1", no failure used
    assert planner.failed == [] and planner.escape_sign == 0.0
    assert cmd.left > 0.1 and cmd.right > 0.1  # driving at the goal


def test_planner_still_declares_a_real_stall_at_uptime():
    """The fix keeps the stall detector: standing still for stall_time seconds is a stall."""
    planner = make_planner("curlnav", RobotSpec())
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0])
    planner.reset(pose, goal)
    stall = planner.s.stall_time
    for k in range(int(stall / 0.1) + 5):
        planner.step(observation(UPTIME_S + 0.1 * k, pose, goal))
    assert any("stall" in e for _, e in planner.events)
    assert all(t > UPTIME_S + stall for t, e in planner.events if "stall" in e)


# ---- bug 2: an estimate moved the filter forward; a late reading then killed its thread -----


def test_an_estimate_leaves_the_filter_where_it_was():
    ekf = PoseEkf(EkfConfig())
    ekf.initialise(UPTIME_S, 1.0, 2.0, 0.3, 0.0)
    ekf.update_odometry(UPTIME_S + 0.01, 0.5, 0.1)
    X, P, t = ekf.X.copy(), ekf.P.copy(), ekf.t
    est = ekf.estimate(UPTIME_S + 0.3)
    assert est.x > 1.0  # predicted ahead: the robot moves at 0.5 m/s
    assert ekf.t == t and np.array_equal(ekf.X, X) and np.array_equal(ekf.P, P)
    # a heading read 0.2 s before that estimate (its thread was late) is still applied
    ekf.update_imu(UPTIME_S + 0.1, 0.3)
    assert ekf.last["imu"] == UPTIME_S + 0.1


def test_a_reading_the_filter_refuses_does_not_end_its_reader(caplog):
    rt = Runtime(make_config(), (5.0, 0.0))

    def too_old():
        raise ValueError("EKF time went backwards: 1.0 is 2.000 s before 3.0")

    with caplog.at_level(logging.WARNING, logger="curlnav.runtime"):
        assert rt._poll_once("imu", rt.imu, too_old) is False
        assert rt._poll_once("imu", rt.imu, too_old) is False
    assert rt.rejected_readings == {"imu": 2}  # counted (the run's result reports it)
    assert "reading dropped" in caplog.text  # logged
    assert [e.kind for e in rt.events] == ["reading_dropped"]  # one event, not one per reading


# ---- bug 3: the self-hit box came from the defaults, not the robot's size and mount ---------


def small_robot_scan(range_mm, angle_deg, n=11):
    """A scan with `n` beams around `angle_deg` (sensor frame) at `range_mm`, the rest empty."""
    steps = np.arange(44, 726)
    angles = step_angle(steps.astype(float))
    ranges = np.zeros(len(steps), dtype=np.int64)  # 0: the URG's "no return" code
    k = int(np.argmin(np.abs(angles - math.radians(angle_deg))))
    ranges[k - n // 2 : k + n // 2 + 1] = range_mm
    return Scan(ranges, 44, 1, 0, UPTIME_S, UPTIME_S, 1)


class FixedClock:
    def __init__(self, t):
        self.t = t

    def now(self):
        return self.t


class Recorder:
    def __init__(self):
        self.hits = []

    def cycle(self, t, scan, est, hits, command, result, soft, field_hits=None, odom=None):
        self.hits.append(hits)

    def command(self, t, command):
        pass


def aligned_runtime(config, seconds=6.0):
    """A runtime whose estimator has had its start-up run along +x at 0.5 m/s, on a clock at
    uptime; returns it and the time of its last reading."""
    rt = Runtime(config, (50.0, 0.0), clock=FixedClock(UPTIME_S))
    ticks_per_m = config.robot.ticks_per_rev / (2 * math.pi * config.robot.wheel_radius_m)
    t = UPTIME_S
    for k in range(int(seconds * 10) + 1):
        t = UPTIME_S + 0.1 * k
        d = 0.5 * (t - UPTIME_S)
        rt.estimator.on_imu_heading_deg(t, 0.0)
        rt.estimator.on_encoders(t, round(d * ticks_per_m), round(d * ticks_per_m))
        rt.estimator.on_uwb(t, d, 0.0)
    rt.clock.t = t
    rt.recorder = Recorder()
    return rt, t


def test_an_obstacle_next_to_a_small_robot_is_not_a_self_hit():
    # a 0.2 m x 0.12 m robot, its LIDAR 0.05 m ahead of the centre
    rt, t = aligned_runtime(make_config(robot={"length_m": 0.2, "width_m": 0.12}, lidar={"mount_x_m": 0.05}))
    scan = small_robot_scan(120, 0.0)  # a wall 0.12 m ahead of the sensor: 0.17 m from the centre
    scan = Scan(scan.ranges_mm, 44, 1, 0, t, t, 1)
    rt.step(scan)
    assert rt.last_estimate.usable
    hits = rt.recorder.hits[-1]
    assert len(hits) == 11  # the runtime sees the wall (the default box took it for itself)
    x = rt.last_estimate.x
    assert hits[:, 0] - x == pytest.approx(0.17, abs=0.02)
    # and the robot's own body is still left out: a return 0.03 m from the sensor, inside it
    rt.step(Scan(small_robot_scan(30, 0.0).ranges_mm, 44, 1, 0, t, t, 2))
    assert len(rt.recorder.hits[-1]) == 0


def test_the_self_hit_box_is_the_configured_robot():
    rt = Runtime(make_config(robot={"length_m": 0.6, "width_m": 0.5}, lidar={"mount_x_m": 0.35}), (5.0, 0.0))
    assert rt.lidar_filter.body == pytest.approx((-0.3, 0.35, -0.25, 0.25))


# ---- bug 4: the start-up "way ahead is blocked" check ignored the mount's yaw ----------------


@pytest.mark.parametrize("yaw_deg", [40.0, -40.0])
def test_the_alignment_check_turns_the_beams_by_the_mount(yaw_deg):
    rt = Runtime(
        make_config(robot={"length_m": 0.3, "width_m": 0.2}, lidar={"mount_x_m": 0.0, "mount_yaw_deg": yaw_deg}),
        (5.0, 0.0),
    )
    # an obstacle 0.35 m dead ahead of the robot is at -yaw in the sensor's frame
    ahead = rt._alignment_command(small_robot_scan(350, -yaw_deg))
    assert ahead.stop and "blocked" in ahead.reason
    # one straight ahead of the sensor is off to the side of the robot: the way is free
    aside = rt._alignment_command(small_robot_scan(350, 0.0))
    assert not aside.stop and aside.mode == "align"


# ---- bug 5: soft hits vanished in dense and escape mode; logged D factors did not match G ----


def test_soft_hits_shape_the_escape_field_and_the_log_adds_up():
    planner = make_planner("curlnav", RobotSpec())
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0])
    planner.reset(pose, goal)
    planner.escape_sign = 1.0  # escaping a stall: the dense field with a forced rotation
    hits = np.array([[1.5, 0.6], [1.5, 0.8]])
    soft = np.array([[1.2, -0.4], [1.3, -0.5]])
    with_soft = planner.step(observation(UPTIME_S, pose, goal, hits, soft))
    res = planner.last_result
    assert with_soft.mode == "escape"
    assert len(res.d_soft) == len(soft) and np.any(res.d_soft)
    logged = field_at(pose[None, :2], goal, hits, soft, res.d_hard, res.d_soft, planner.config)[0]
    assert res.field == pytest.approx(logged)  # T + H + S of the logged D factors is the logged G
    planner.reset(pose, goal)
    planner.escape_sign = 1.0
    planner.step(observation(UPTIME_S, pose, goal, hits, np.empty((0, 2))))
    assert not np.allclose(planner.last_result.field, res.field)  # the soft hits count


# ---- bug 6: GuidanceConfig's L is the track, and every caller gives it the same way ----------


def test_guidance_sizes_are_named_for_what_they_are_and_agree():
    assert {"track", "wheelbase"} <= set(GuidanceConfig.__dataclass_fields__)
    assert "robot_length" not in GuidanceConfig.__dataclass_fields__
    cfg = make_config(robot={"length_m": 0.5, "width_m": 0.3}, guidance={"planner": "paper"})
    from curlnav.runtime.cycle import control_cycle

    paper = control_cycle(cfg, (5.0, 0.0)).guidance_config
    curl = control_cycle(make_config(robot={"length_m": 0.5, "width_m": 0.3}), (5.0, 0.0))
    # across the robot (L) is its width, along it (W) its length, in both
    assert (paper.track, paper.wheelbase) == (0.3, 0.5)
    assert (curl.guidance_config.track, curl.guidance_config.wheelbase) == (0.3, 0.5)


# ---- the odometry frame's scan only for a planner that compares scans ---------------------------


@pytest.mark.parametrize("planner, compares", [("curlnav", True), ("paper", False), ("dwa", False)])
def test_the_scan_is_placed_in_the_odometry_frame_only_for_a_planner_that_compares_scans(
    monkeypatch, planner, compares
):
    import curlnav.runtime.loop as loop

    placed = []
    real = loop.odom_scan
    monkeypatch.setattr(loop, "odom_scan", lambda *a: placed.append(1) or real(*a))
    rt, t = aligned_runtime(make_config(guidance={"planner": planner}))
    assert rt.cycle.compares_scans is compares
    given = []
    step = rt.cycle.planner.step
    rt.cycle.planner.step = lambda obs: given.append(obs) or step(obs)
    scan = small_robot_scan(1500, 10.0)
    rt.step(Scan(scan.ranges_mm, 44, 1, 0, t, t, 1))
    assert len(given) == 1 and len(placed) == int(compares)
    assert (given[0].odom is not None) is compares
