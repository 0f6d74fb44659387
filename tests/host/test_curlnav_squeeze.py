"""The curlnav planner squeezing through passages narrower than its usual corridor (width + 2
margins) but wider than what its roll-out checks: the generated worlds' narrowest passable ways
leave 0.04 m a side, the corridor wants 0.06."""

from __future__ import annotations

import math

import numpy as np

from curlnav.bench.nav import BenchSetup, run_world
from curlnav.bench.worlds import generate
from curlnav.planners import make_planner
from curlnav.planners.base import Observation, RobotSpec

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
