"""The one world step: plant, kinematics, swept footprint, contact pose and speed, goal; and the
simulator, the benchmark and the twin moving their robots with it."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from curlnav.sim.kinematics import DiffDriveState
from curlnav.sim.plant import IdealPlant
from curlnav.sim.step import WorldStep
from curlnav.sim.world import Footprint, World

FOOT = Footprint(0.5, 0.4)
WALL_X = 2.0  # a thin wall across the way at x = 2 m
WALL = World(segments=np.array([[WALL_X, -5.0, WALL_X, 5.0]]))


def test_a_fast_move_stops_at_the_first_touching_pose_not_beyond_the_wall():
    step = WorldStep(WALL, FOOT, 0.4, (10.0, 0.0), 0.5, IdealPlant(30.0))
    move = step(DiffDriveState(0.0, 0.0, 0.0), 1.0, 1.0, 0.1)  # 3 m in one step: through the wall
    assert move.collided and not move.reached
    x = move.contact[0]
    # the front edge (x + 0.25) has just reached the wall: within one sweep interval of it
    assert WALL_X - 0.25 <= x + 1e-9 and x <= WALL_X - 0.25 + 0.5 * FOOT.width
    assert move.state.pose == pytest.approx(tuple(move.contact))
    assert move.contact_speed == pytest.approx(30.0)
    assert move.travelled == pytest.approx(x)
    assert not WALL.collides(FOOT, [(x - 0.5 * FOOT.width, 0.0, 0.0)])[0]


def test_backing_into_the_wall_gives_a_negative_contact_speed():
    step = WorldStep(WALL, FOOT, 0.4, (-10.0, 0.0), 0.5, IdealPlant(1.0))
    state = DiffDriveState(WALL_X - 0.6, 0.0, math.pi)  # facing away, the wall behind
    for _ in range(50):
        move = step(state, -1.0, -1.0, 0.1)
        state = move.state
        if move.collided:
            break
    assert move.collided and move.contact_speed == pytest.approx(-1.0)


def test_the_goal_ends_the_period_at_the_sub_step_that_reaches_it():
    step = WorldStep(World(), FOOT, 0.4, (1.0, 0.0), 0.1, IdealPlant(1.0), substeps=4)
    state, t = DiffDriveState(0.0, 0.0, 0.0), 0.0
    while True:
        move = step(state, 1.0, 1.0, 0.1)
        t += move.elapsed
        state = move.state
        if move.reached:
            break
    assert state.x == pytest.approx(0.9, abs=1e-9) and t == pytest.approx(0.9, abs=1e-9)


def test_a_turn_in_place_is_swept_too():
    # a post just off a corner: the end pose is clear, the sweep of the turn is not
    post = World(circles=np.array([[0.29, 0.0, 0.02]]))
    step = WorldStep(post, FOOT, 0.4, (10.0, 0.0), 0.5, IdealPlant(0.2 * math.pi))
    start = DiffDriveState(0.0, 0.0, math.pi / 2)
    assert not post.collides(FOOT, [start.pose, (0.0, 0.0, -math.pi / 2)]).any()
    move = step(start, -1.0, 1.0, 1.0)  # half a turn, through heading 0
    assert move.collided and move.travelled == 0.0 and move.contact_speed == 0.0


def test_the_twin_records_the_contact_pose_not_the_end_of_the_step():
    from curlnav.runtime.twin import Physics

    revs = {"left_rev": 0.0, "right_rev": 0.0}
    uno = SimpleNamespace(wheels=lambda: dict(revs))
    scenario = SimpleNamespace(
        start=(0.0, 0.0),
        heading=0.0,
        world=WALL,
        footprint=FOOT,
        track=0.4,
        target=(10.0, 0.0),
        goal_tolerance=0.5,
        max_time=60.0,
    )
    radius = 0.05
    physics = Physics(scenario, uno, radius)
    physics.start_wheels()
    outcome = ""
    for _ in range(100):  # 4 m/s in steps of 0.1 s: 0.4 m per step, past the wall in one
        turn = 0.4 / (2.0 * math.pi * radius)
        revs["left_rev"] += turn
        revs["right_rev"] += turn
        outcome = physics.advance(0.1, "sparse")
        if outcome:
            break
    assert outcome == "collision"
    x = physics.collision_pose[0]
    assert x + 0.25 <= WALL_X + 0.5 * FOOT.width and WALL.collides(FOOT, [physics.collision_pose])[0]
    assert tuple(physics.poses[-1]) == pytest.approx(tuple(physics.collision_pose))
