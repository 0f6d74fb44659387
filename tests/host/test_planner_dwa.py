"""The `dwa` baseline planner: the dynamic window, the footprint roll-out against the scan, the
score, and the recoveries when nothing is admissible."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curlnav.planners import make_planner
from curlnav.planners.base import Observation, RobotSpec

ROBOT = RobotSpec()


def observe(pose, goal, hits=(), time=0.0, speed=0.0):
    pose = np.asarray(pose, dtype=float)
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    angles = np.radians(np.linspace(-135, 135, 720))
    v = speed * np.array([math.cos(pose[2]), math.sin(pose[2])])
    return Observation(
        time=time,
        pose=pose,
        velocity=v,
        goal=np.asarray(goal, dtype=float),
        angles=angles,
        ranges=np.full(len(angles), np.nan),
        hits=hits,
    )


def wall(x0, x1, y, step=0.02):
    return [(x, y) for x in np.arange(x0, x1 + 1e-9, step)]


def v_omega(cmd):
    v = ROBOT.max_speed * (cmd.left + cmd.right) / 2
    w = ROBOT.max_speed * (cmd.right - cmd.left) / ROBOT.track
    return v, w


def footprint_distance(pose, hits):
    """Least distance from the robot's rectangle at `pose` to any hit (0 when one is inside)."""
    hits = np.asarray(hits, dtype=float).reshape(-1, 2)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = hits[:, 0] - pose[0], hits[:, 1] - pose[1]
    u, w = c * dx + s * dy, -s * dx + c * dy
    du = np.maximum(np.abs(u) - ROBOT.length / 2, 0)
    dw = np.maximum(np.abs(w) - ROBOT.width / 2, 0)
    return float(np.hypot(du, dw).min())


def drive(planner, pose, goal, hits, steps, dt=0.1):
    """Close the loop with an ideal unicycle (the command is the speed at once); returns the poses."""
    pose = np.asarray(pose, dtype=float)
    planner.reset(pose, np.asarray(goal))
    v = 0.0
    poses = [pose.copy()]
    for k in range(steps):
        cmd = planner.step(observe(pose, goal, hits, time=12.0 + k * dt, speed=v))
        v, w = v_omega(cmd)
        pose = pose + dt * np.array([v * math.cos(pose[2] + w * dt / 2), v * math.sin(pose[2] + w * dt / 2), w])
        poses.append(pose.copy())
    return poses


def test_goes_straight_at_the_goal_in_open_space_and_speeds_up_to_its_cruise_speed():
    planner = make_planner("dwa")
    poses = drive(planner, (0.0, 0.0, math.pi / 2), (0.0, 20.0), (), steps=30)
    xs = [p[0] for p in poses]
    assert max(abs(x) for x in xs) < 1e-6  # never leaves the straight line
    assert all(abs(p[2] - math.pi / 2) < 1e-6 for p in poses)
    speed = (poses[-1][1] - poses[-2][1]) / 0.1
    assert speed == pytest.approx(planner.settings.cruise_speed)


def test_turns_away_from_a_wall_ahead_and_never_touches_it():
    planner = make_planner("dwa")
    # A wall across the way 2 m ahead, open on its right; the goal behind it.
    hits = wall(-3.0, 0.6, 2.0)
    poses = drive(planner, (0.0, 0.0, math.pi / 2), (0.0, 6.0), hits, steps=60)
    assert min(footprint_distance(p, hits) for p in poses) >= planner.settings.margin - 1e-9
    assert poses[20][0] > 0.1  # it turned right, towards the wall's open end
    assert max(p[1] for p in poses) > 2.5  # and went past the wall


def test_stops_when_boxed_in_and_turns_on_the_spot_when_only_the_front_is_shut():
    planner = make_planner("dwa")
    pose, goal = (0.0, 0.0, math.pi / 2), (0.0, 10.0)
    hw, hl = ROBOT.width / 2 + 0.03, ROBOT.length / 2 + 0.03
    box = (
        wall(-hw, hw, hl)
        + wall(-hw, hw, -hl)
        + [(sx * hw, y) for sx in (-1, 1) for y in np.arange(-hl, hl + 1e-9, 0.02)]
    )
    planner.reset(np.asarray(pose), np.asarray(goal))
    cmd = planner.step(observe(pose, goal, box))
    assert (cmd.left, cmd.right, cmd.mode) == (0.0, 0.0, "stop")
    # Driving at 1 m/s, a wall 12 cm ahead: no arc of the window is admissible, a turn on the
    # spot is (the corners swing 8 cm further out).
    planner.reset(np.asarray(pose), np.asarray(goal))
    cmd = planner.step(observe(pose, goal, wall(-2.0, 2.0, ROBOT.length / 2 + 0.12), speed=1.0))
    v, w = v_omega(cmd)
    assert cmd.mode == "rotate" and v == pytest.approx(0.0) and abs(w) > 0


def test_the_command_stays_in_the_dynamic_window():
    planner = make_planner("dwa")
    s = planner.settings
    pose = np.array([0.0, 0.0, 0.0])
    planner.reset(pose, np.array([5.0, 5.0]))
    v, w = v_omega(planner.step(observe(pose, (5.0, 5.0), time=3.0)))
    assert 0 < v <= s.accel * 0.1 + 1e-9  # from standstill, one period's acceleration
    assert abs(w) <= s.turn_accel * 0.1 + 1e-9
    v2, _ = v_omega(planner.step(observe(pose, (5.0, 5.0), time=3.1, speed=v)))
    assert v2 <= v + s.accel * 0.1 + 1e-9


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
        min_size=1,
        max_size=40,
    ),
    st.floats(0.0, 1.5),
)
def test_a_chosen_arc_never_meets_a_hit_checked_the_plain_way(points, speed):
    """The vectorised roll-out against a plain loop: whatever the hits, the arc the planner
    picks keeps its footprint `margin` away from every one, at every roll-out pose."""
    planner = make_planner("dwa")
    s = planner.settings
    hits = [p for p in points if footprint_distance((0.0, 0.0, 0.0), [p]) > s.margin + 0.01]
    if not hits:
        return
    pose = np.array([0.0, 0.0, 0.0])
    planner.reset(pose, np.array([4.0, 0.0]))
    cmd = planner.step(observe(pose, (4.0, 0.0), hits, speed=speed))
    if cmd.mode != "dwa":
        return
    v, w = v_omega(cmd)
    for t in np.arange(1, round(s.horizon / s.rollout_step) + 1) * s.rollout_step:
        th = w * t
        x = v * t if abs(w) < 1e-6 else v / w * math.sin(th)
        y = 0.0 if abs(w) < 1e-6 else v / w * (1 - math.cos(th))
        assert footprint_distance((x, y, th), hits) >= s.margin - 1e-6


def test_bad_settings_are_refused_with_their_name():
    with pytest.raises(ValueError, match="'v_samples' must be at least 2"):
        make_planner("dwa", overrides={"v_samples": 1})
    with pytest.raises(ValueError, match="'cruise_speed' must be positive"):
        make_planner("dwa", overrides={"cruise_speed": 0})
