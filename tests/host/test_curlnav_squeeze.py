"""The curlnav planner squeezing through passages narrower than its usual corridor (width + 2
margins) but wider than what its roll-out checks: the generated worlds' narrowest passable ways
leave 0.04 m a side, the corridor wants 0.06."""

from __future__ import annotations

import math

import numpy as np

from curlnav.bench.nav import BenchSetup, run_world
from curlnav.bench.worlds import NavWorld, generate
from curlnav.planners import make_planner
from curlnav.planners.base import Observation, RobotSpec
from curlnav.sim.world import World

ROBOT = RobotSpec()
ANGLES = np.radians(np.linspace(-135, 135, 721))


def _passage(side: float, y0: float = 0.6, y1: float = 1.6, step: float = 0.02) -> np.ndarray:
    """Two walls along +y, `side` m beside the robot's flanks, from y0 to y1."""
    x = ROBOT.width / 2 + side
    ys = np.arange(y0, y1 + 1e-9, step)
    return np.array([(sx * x, y) for sx in (-1, 1) for y in ys])


def _observe(pose, goal, hits, time=0.0):
    return Observation(
        time=time,
        pose=np.asarray(pose, dtype=float),
        velocity=np.zeros(2),
        goal=np.asarray(goal, dtype=float),
        angles=ANGLES,
        ranges=np.full(len(ANGLES), np.nan),
        hits=hits,
    )


def _forward(cmd) -> float:
    return ROBOT.max_speed * (cmd.left + cmd.right) / 2


def test_a_route_through_a_passage_the_corridor_calls_shut_is_crept_along():
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 3.0])
    planner = make_planner("curlnav")
    planner.reset(pose, goal)
    # Following a route whose next point lies beyond the passage (as after a route search).
    planner.routing, planner.waypoint = True, np.array([0.0, 1.2])
    cmd = planner.step(_observe(pose, goal, _passage(0.04)))
    assert abs(cmd.left - cmd.right) < 1e-9  # straight in, no turn round to the blind rear
    assert 0.0 < _forward(cmd) <= planner.settings.backup_speed + 1e-9
    assert planner.squeezed
    # With room for the usual corridor it drives as before, faster than a creep.
    planner.reset(pose, goal)
    planner.routing, planner.waypoint = True, np.array([0.0, 1.2])
    cmd = planner.step(_observe(pose, goal, _passage(0.12)))
    assert not planner.squeezed and _forward(cmd) > planner.settings.backup_speed


def test_no_squeeze_narrower_than_what_the_roll_out_checks():
    # 0.02 m a side: less than the roll-out's margin (0.03), so nothing there is taken.
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 3.0])
    planner = make_planner("curlnav")
    planner.reset(pose, goal)
    planner.routing, planner.waypoint = True, np.array([0.0, 1.2])
    cmd = planner.step(_observe(pose, goal, _passage(0.02, y0=0.3)))
    assert _forward(cmd) <= 0.0


def test_forest_008_is_reached_in_the_simulator():
    # Generated forest 008 of seed 1 (its narrowest way about 0.55 m for the 0.43 m robot): the
    # route leads into a passage only the narrow corridor calls open; the planner used to drop
    # the route once it had made progress in it, the field turned the robot round and it timed
    # out. Now it is reached (in about 70 s), with no contact.
    nav = generate("forest", 9, 1)[8]
    assert nav.name.startswith("forest-008")
    res = run_world(nav, "curlnav", BenchSetup(seed=1))
    assert res["outcome"] == "success", (res["outcome"], res["events"])


def _beside_circle_world(right: float, left: float) -> NavWorld:
    """The robot (at the origin, facing +y) in a passage like generated forest 002's second
    one: a 0.195 m circle beside its right flank, `right` m from it, and a wall of BARN's
    cylinders `left` m off its left flank; the goal 3 m ahead, open beyond."""
    r = 0.195
    circles = [(ROBOT.width / 2 + right + r, 0.0, r)]
    x_wall = -(ROBOT.width / 2 + left + 0.075)
    circles += [(x_wall, 0.1477 * k, 0.075) for k in range(-8, 9)]
    return NavWorld(
        name="beside-circle",
        kind="test",
        world=World(circles=np.array(circles)),
        reference_path_m=3.0,
        start=(0.0, 0.0, math.pi / 2),
        goal=(0.0, 3.0),
        goal_radius_m=0.5,
        time_limit_s=15.0,
    )


def _following_a_route(obs, planner):
    if obs.time == 0.0:  # as after a route search that leads on through the passage
        planner.routing, planner.waypoint = True, np.array([0.0, 1.2])
    return planner.step(obs)


def test_a_route_slides_past_a_circle_closer_than_the_margin_with_lidar_noise():
    # 0.034 m from the circle, less than a LIDAR sigma (0.01 m) more than the roll-out's 0.03:
    # the noisy returns read 0.01 to 0.02 m from the flank on nearly every cycle. The planner
    # used to refuse every move (straight on too, which keeps that distance) and stood there
    # until the time ran out, as in forest 002; now it creeps on through and reaches the goal,
    # with no contact (the run ends at the first contact).
    nav = _beside_circle_world(0.034, 0.069)
    for seed in (0, 1):
        res = run_world(nav, "curlnav", BenchSetup(seed=seed), step_hook=_following_a_route)
        assert res["outcome"] == "success", (seed, res["outcome"], res["final_distance_m"], res["events"])


def test_a_hit_inside_the_margin_refuses_only_moves_that_come_closer():
    planner = make_planner("curlnav")
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 3.0])
    planner.reset(pose, goal)
    planner.step(_observe(pose, goal, np.empty((0, 2))))  # v_now, the trail: a robot at rest
    half_w = ROBOT.width / 2
    beside = np.array([[0.0, -(half_w + 0.01)]])  # robot frame: 0.01 m off the right flank
    creep = planner.settings.backup_speed
    horizon = planner.settings.rollout_time
    assert not planner._collides_fixed(beside, creep, 0.0, horizon)  # straight on: the same 0.01
    assert planner._collides_fixed(beside, creep, -0.5, horizon)  # turning right: the rear swings in
    assert planner._collides_fixed(beside, 0.0, -1.0, horizon / 2)  # a turn on the spot too
    # a hit inside the margin ahead of the front still stops a move towards it
    ahead = np.array([[ROBOT.length / 2 + 0.01, 0.0]])
    assert planner._collides_fixed(ahead, creep, 0.0, horizon)
    # and one that is not yet inside the margin keeps all of it
    nearing = np.array([[ROBOT.length / 2 + 0.1, 0.0]])
    assert planner._collides_fixed(nearing, creep, 0.0, horizon)
