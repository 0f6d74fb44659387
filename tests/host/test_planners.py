"""The planners behind `curlnav bench nav`: the paper planner is the guidance and steering
unchanged; curlnav's rotation choice, safety layer and loop escape; the potential field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curlnav.guidance import CurlGuidance
from curlnav.planners import PLANNERS, make_planner
from curlnav.planners.base import Observation, RobotSpec
from curlnav.planners.paper import guidance_config
from curlnav.steering import misalignment, wheel_multipliers

ROBOT = RobotSpec()
ANGLES = np.radians(np.linspace(-135, 135, 721))


def observe(pose, goal, obstacles=(), time=0.0, speed=0.0):
    """An observation with exact ranges to point obstacles (each seen by its nearest beam)."""
    pose = np.asarray(pose, dtype=float)
    hits = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    ranges = np.full(len(ANGLES), np.nan)
    for p in hits:
        d = p - pose[:2]
        bearing = math.remainder(math.atan2(d[1], d[0]) - pose[2], 2 * math.pi)
        if abs(bearing) <= math.radians(135):
            i = int(np.argmin(np.abs(ANGLES - bearing)))
            ranges[i] = min(np.nan_to_num(ranges[i], nan=np.inf), math.hypot(*d))
    v = speed * np.array([math.cos(pose[2]), math.sin(pose[2])])
    return Observation(
        time=time, pose=pose, velocity=v, goal=np.asarray(goal, dtype=float), angles=ANGLES, ranges=ranges, hits=hits
    )


def wall(x0, x1, y, step=0.02):
    return [(x, y) for x in np.arange(x0, x1 + 1e-9, step)]


def forward_speed(cmd):
    return ROBOT.max_speed * (cmd.left + cmd.right) / 2


# -- paper -------------------------------------------------------------------------------------


def test_paper_planner_is_the_guidance_and_steering_unchanged():
    planner = make_planner("paper")
    planner.reset(np.zeros(3), np.array([0.0, 10.0]))
    reference = CurlGuidance(guidance_config(ROBOT, planner.settings))
    ratio = planner.settings.cruise_speed / ROBOT.max_speed
    obstacles = wall(-1.0, 0.6, 2.0) + [(0.8, 3.0)]
    for k, pose in enumerate([(0.0, 0.0, 1.5), (0.1, 0.5, 1.4), (0.3, 1.0, 1.2)]):
        obs = observe(pose, (0.0, 10.0), obstacles, time=0.1 * k, speed=0.5)
        cmd = planner.step(obs)
        res = reference.step(obs.pose[:2], obs.pose[2], obs.velocity, obs.goal, obs.hits)
        left, right = wheel_multipliers(misalignment(res.theta_target, obs.pose[2]))
        assert (cmd.left, cmd.right) == pytest.approx((left * ratio, right * ratio))
        assert cmd.mode == res.mode


# -- curlnav -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "x0, x1, expected",
    [
        (-3.0, 0.6, +1.0),  # the wall reaches far to the left: go round its right end
        (-0.6, 3.0, -1.0),  # mirrored: round the left end
    ],
)
def test_dense_rotation_takes_the_shorter_way_round(x0, x1, expected):
    planner = make_planner("curlnav")
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 6.0])
    planner.reset(pose, goal)
    local = planner._to_robot(np.array(wall(x0, x1, 1.5)), pose)
    assert planner._shorter_way(local, 0.0, 6.0) == expected
    # The first dense steps go that way too: the robot turns to the open end.
    cmd = None
    for k in range(3):
        cmd = planner.step(observe(pose, goal, wall(x0, x1, 1.5), time=0.1 * k))
    turn = cmd.right - cmd.left  # > 0: turning left
    assert planner.sign == expected
    assert math.copysign(1.0, -turn) == expected


def test_open_space_means_cruise_speed_straight_at_the_goal():
    planner = make_planner("curlnav")
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 10.0])
    planner.reset(pose, goal)
    cmd = planner.step(observe(pose, goal))
    assert cmd.left == pytest.approx(cmd.right)
    assert forward_speed(cmd) == pytest.approx(planner.settings.cruise_speed)


def _first_command(obstacles, goal=(0.0, 10.0)):
    planner = make_planner("curlnav")
    pose = np.array([0.0, 0.0, math.pi / 2])
    planner.reset(pose, np.asarray(goal))
    return planner, planner.step(observe(pose, goal, obstacles))


def test_speed_falls_with_the_clearance_beside_the_body():
    speeds = []
    for side in (1.0, 0.3, 0.15, 0.08):  # free space between each flank and a long wall
        x = ROBOT.width / 2 + side
        walls = [(sx * x, y) for sx in (-1, 1) for y in np.arange(-1.0, 4.0, 0.02)]
        speeds.append(forward_speed(_first_command(walls)[1]))
    assert speeds == sorted(speeds, reverse=True)
    assert speeds[0] > 1.5 * speeds[-1] > 0


def test_an_obstacle_ahead_slows_then_stops_before_contact():
    planner, cmd = _first_command(wall(-3.0, 3.0, ROBOT.length / 2 + 0.8))
    v = forward_speed(cmd)
    assert v <= 0.8 / planner.settings.brake_time
    assert abs(cmd.left - cmd.right) > 0  # and it turns away
    for gap in (0.15, 0.05):
        _, cmd = _first_command(wall(-1.0, 1.0, ROBOT.length / 2 + gap))
        assert forward_speed(cmd) <= 0.0, gap


def test_a_tight_spot_never_drives_into_what_it_saw():
    # Boxed in on three sides with 4 cm to spare: the only safe commands do not move into
    # the walls (turning would swing the corners into the side walls).
    planner = make_planner("curlnav")
    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 10.0])
    planner.reset(pose, goal)
    a, b = ROBOT.length / 2 + 0.04, ROBOT.width / 2 + 0.04
    box = wall(-b, b, a) + [(-b, y) for y in np.arange(-0.2, a, 0.02)] + [(b, y) for y in np.arange(-0.2, a, 0.02)]
    cmd = planner.step(observe(pose, goal, box))
    assert forward_speed(cmd) <= 0.0
    assert abs(cmd.left - cmd.right) < 1e-9  # no turn on the spot either: it would touch


def _circle_the_goal(planner, fence=()):
    """Drive the robot round its goal 1.5 m out (never closer) for up to 120 s; the rotations
    the planner escaped with, the time it gave up (None) and the last command."""
    goal = np.array([0.0, 0.0])
    r, w = 1.5, 1.0 / 1.5
    planner.reset(np.array([r, 0.0, math.pi / 2]), goal)
    signs, gave_up_at, modes = [], None, []
    for k in range(int(120 / 0.1)):
        t = 0.1 * k
        th = w * t
        pose = (r * math.cos(th), r * math.sin(th), th + math.pi / 2)
        cmd = planner.step(observe(pose, goal, fence, time=t, speed=1.0))
        modes.append(cmd.mode)
        if planner.escape_sign and (not signs or signs[-1] != planner.escape_sign):
            signs.append(planner.escape_sign)
        if cmd.gave_up:
            gave_up_at = t
            break
    return signs, gave_up_at, cmd, modes


def test_circling_round_a_fenced_goal_flips_the_rotation_then_gives_up():
    planner = make_planner("curlnav")
    s = planner.settings
    # The goal stands inside a closed fence 0.6 m round it: the local map has no way in.
    fence = [(0.6 * math.cos(a), 0.6 * math.sin(a)) for a in np.arange(0, 2 * math.pi, 0.02)]
    signs, gave_up_at, cmd, _ = _circle_the_goal(planner, fence)
    assert gave_up_at is not None, "never reported no way through"
    assert cmd.mode == "no-way-through"
    assert len(signs) >= 2 and all(a == -b for a, b in zip(signs, signs[1:]))
    # Each failure waits at least for a lap (loop) or the stall time, whichever comes first.
    lap = 2 * math.pi / (1.0 / 1.5)
    assert gave_up_at >= s.max_failures * min(lap, s.stall_time) - 1.0
    assert gave_up_at <= (s.max_failures + 1) * s.stall_time


def test_circling_in_the_open_follows_a_route_instead_of_giving_up():
    planner = make_planner("curlnav")
    signs, gave_up_at, cmd, modes = _circle_the_goal(planner)
    assert gave_up_at is None, "gave up although nothing stands between robot and goal"
    assert len(signs) >= 2 and "route" in modes
    assert planner.routing and planner.waypoint is not None


def test_progress_resets_the_escape():
    planner = make_planner("curlnav")
    goal = np.array([0.0, 20.0])
    planner.reset(np.array([0.0, 0.0, math.pi / 2]), goal)
    planner.escape_sign, planner.failed = -1.0, [1.0]
    planner.step(observe((0.0, 1.5, math.pi / 2), goal, time=1.0, speed=1.0))
    assert planner.escape_sign == 0.0 and planner.failed == []


# -- potential field ---------------------------------------------------------------------------


def test_potential_field_pulls_to_the_goal_and_pushes_off_obstacles():
    planner = make_planner("apf")
    goal = np.array([0.0, 10.0])
    free = planner.force(observe((0.0, 0.0, math.pi / 2), goal))
    assert free[0] == pytest.approx(0.0) and free[1] > 0
    near = planner.force(observe((0.0, 0.0, math.pi / 2), goal, [(0.45, 0.0)]))
    assert near[0] < 0  # pushed away from the obstacle on the right
    far = planner.force(observe((0.0, 0.0, math.pi / 2), goal, [(3.0, 0.0)]))
    assert far == pytest.approx(free)  # beyond rho_0 nothing pushes


# -- registry ----------------------------------------------------------------------------------


def test_every_planner_gives_bounded_commands():
    for name in PLANNERS:
        p = make_planner(name)
        p.reset(np.zeros(3), np.array([0.0, 5.0]))
        cmd = p.step(observe((0.0, 0.0, 0.3), (0.0, 5.0), wall(-1.0, 1.0, 0.8)))
        assert -1.0 <= cmd.left <= 1.0 and -1.0 <= cmd.right <= 1.0, name


def test_make_planner_refuses_unknown_names_and_settings():
    with pytest.raises(ValueError, match="unknown planner 'rrt'"):
        make_planner("rrt")
    with pytest.raises(ValueError, match="no setting 'sigma'"):
        make_planner("paper", overrides={"sigma": 1.0})
    with pytest.raises(ValueError, match="whole number"):
        make_planner("curlnav", overrides={"max_failures": 2.5})
    with pytest.raises(ValueError, match="finite"):
        make_planner("apf", overrides={"k_rep": float("nan")})
    assert make_planner("curlnav", overrides={"max_failures": 3}).settings.max_failures == 3


def test_a_long_way_turn_on_the_spot_is_not_reversed_halfway():
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([0.0, 5.0]))
    planner.v_now = 0.0
    nothing = np.empty((0, 2))
    assert planner._checked(nothing, 0.0, 2.0, 1.5) == (0.0, 2.0)
    assert planner.turn_dir == 1.0
    # Next cycle the short way is the other way round: the turn in progress goes on.
    assert planner._checked(nothing, 0.0, -2.0, -1.5) == (0.0, 2.0)
    # Driving again ends the turn.
    assert planner._checked(nothing, 1.0, -0.5, -0.2) == (1.0, -0.5)
    assert planner.turn_dir == 0.0


def test_a_soft_obstacle_on_the_way_is_gone_round_but_never_blocks():
    from dataclasses import replace

    pose, goal = np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 10.0])
    patch = np.array([[x, y] for x in np.arange(-0.3, 0.31, 0.1) for y in (1.5, 1.6, 1.7)])

    def turn(soft, **settings):
        planner = make_planner("curlnav")
        planner.settings = planner.s = replace(planner.s, **settings)
        planner.reset(pose, goal)
        obs = observe(pose, goal)
        obs.soft = soft
        cmd = planner.step(obs)
        return cmd.right - cmd.left, forward_speed(cmd)

    straight, v_open = turn(np.empty((0, 2)))
    assert straight == pytest.approx(0.0) and v_open > 0
    swerve, v_soft = turn(patch)
    assert abs(swerve) > 0.05 and v_soft > 0  # turns off the patch, still driving
    # with the preference switched off only the (small) soft field acts: much less of a turn
    weak, _ = turn(patch, soft_cost=0.0)
    assert abs(weak) < abs(swerve)
    # soft everywhere ahead (8 m wide): it never stops or gives up; the field (soft hits count
    # in dense mode too) takes it round, and within 6 s it is past the patch
    everywhere = np.array([[x, y] for x in np.arange(-4, 4.01, 0.2) for y in np.arange(0.5, 4, 0.2)])
    planner = make_planner("curlnav")
    planner.reset(pose, goal)
    p, v, r = pose.copy(), 0.0, planner.robot
    for k in range(60):
        obs = observe(p, goal, time=0.1 * k, speed=v)
        obs.soft = everywhere
        cmd = planner.step(obs)
        assert not cmd.gave_up and (cmd.left, cmd.right) != (0.0, 0.0)
        vl, vr = cmd.left * r.max_speed, cmd.right * r.max_speed
        v, w = (vl + vr) / 2, (vr - vl) / r.track
        p = p + np.array([v * math.cos(p[2]) * 0.1, v * math.sin(p[2]) * 0.1, w * 0.1])
    assert p[1] > 4.0


def _free_distance_plain(planner, local, phis, reach=4.0):
    """The corridor test written out on every (point, heading) pair: what the pair search of
    CurlnavPlanner._free_distance must give."""
    c, s = np.cos(phis)[:, None], np.sin(phis)[:, None]
    along = c * local[:, 0] + s * local[:, 1]
    lateral = c * local[:, 1] - s * local[:, 0]
    in_path = (np.abs(lateral) < planner.half_w) & (along > -planner.robot.length / 2)
    d = np.where(in_path, along - planner.front, reach).min(axis=1)
    return np.clip(d, 0.0, reach)


@pytest.mark.parametrize("seed", range(6))
def test_free_distance_by_pairs_equals_the_plain_test_on_every_heading(seed):
    planner = make_planner("curlnav")
    rng = np.random.default_rng(seed)
    n = len(planner.candidates)
    for trial in range(40):
        # Points right beside and behind the body, in reach and just out of it (r ~ 4.3 m).
        scale = rng.choice([0.4, 1.0, 2.5, 4.6])
        local = rng.uniform(-1, 1, (int(rng.integers(1, 300)), 2)) * scale
        phi0 = -math.pi if trial % 2 else float(rng.uniform(-4, 4))
        got = planner._free_distance(local, phi0)
        want = _free_distance_plain(planner, local, phi0 + np.arange(n) * (2 * math.pi / n))
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.array_equal(planner._free_distance(np.empty((0, 2))), np.full(n, 4.0))


# -- the local map and its route ----------------------------------------------------------------


def _wall_with_gap(gap, y=2.0, x0=-3.0, x1=3.0, step=0.01):
    """Hits along a wall across y, with one opening of `gap` m centred at x = 0.1 (off the
    cells' grid on purpose)."""
    xs = np.arange(x0, x1, step)
    xs = xs[np.abs(xs - 0.1) > gap / 2]
    return np.column_stack([xs, np.full(len(xs), y)])


# 0.51 m: the generated worlds' narrowest passable way (half width + 0.04 m each side), which
# leaves the centre only 1 cm more than the route's clearance: found whatever the cells' alignment.
@pytest.mark.parametrize("gap, passes", [(0.30, False), (0.38, False), (0.51, True), (0.60, True), (0.80, True)])
def test_local_map_routes_through_a_gap_only_when_the_robot_fits(gap, passes):
    from curlnav.planners.localmap import LocalMap

    m = LocalMap(radius=ROBOT.width / 2 + 0.03)
    pose = np.array([0.0, 0.0, math.pi / 2])
    # A closed box round the robot (so the route cannot go round the wall) with the wall.
    box = np.vstack(
        [
            _wall_with_gap(gap),
            [(x, -1.5) for x in np.arange(-3, 3, 0.01)],
            [(-3.0, y) for y in np.arange(-1.5, 2, 0.01)],
            [(3.0, y) for y in np.arange(-1.5, 2, 0.01)],
        ]
    )
    m.update(0.0, pose, box)
    wp = m.route(0.1, pose, (0.1, 4.0))
    assert (wp is not None) == passes
    if passes:  # the way leads to the opening, not elsewhere
        assert wp[1] > 0.5 and abs(wp[0] - 0.1) < 0.6


def test_local_map_forgets_and_explores_beyond_what_it_knows():
    from curlnav.planners.localmap import LocalMap

    m = LocalMap(memory_s=5.0)
    pose = np.array([0.0, 0.0, 0.0])
    m.update(0.0, pose, _wall_with_gap(0.0, y=1.0, x0=-1.0, x1=1.0))
    # A short wall in the open: the way goes round it, through cells never seen.
    wp = m.route(0.1, pose, (0.0, 3.0))
    assert wp is not None and abs(wp[0]) > 0.3
    # Seen 10 s ago with a memory of 5 s: forgotten, the way is straight.
    wp = m.route(10.0, pose, (0.0, 3.0))
    assert abs(wp[0]) < 0.15 and wp[1] > 1.0


def test_local_map_search_in_pieces_finds_the_route_of_the_whole_search():
    from curlnav.planners.localmap import LocalMap

    m = LocalMap(radius=ROBOT.width / 2 + 0.03)
    pose = np.array([0.0, 0.0, math.pi / 2])
    box = np.vstack(
        [
            _wall_with_gap(0.8),
            [(x, -1.5) for x in np.arange(-3, 3, 0.01)],
            [(-3.0, y) for y in np.arange(-1.5, 2, 0.01)],
            [(3.0, y) for y in np.arange(-1.5, 2, 0.01)],
        ]
    )
    m.update(0.0, pose, box)
    whole = m.route(0.1, pose, (0.1, 4.0))
    search = m.search(0.1, pose, (0.1, 4.0))
    calls = 0
    while True:
        before = search.opened
        done, wp = search.advance(25)
        calls += 1
        assert search.opened - before <= 25  # a call never opens more than its budget
        if done:
            break
    assert calls > 2 and np.allclose(wp, whole)
    # A closed wall: the search in pieces ends, with no way.
    m.reset()
    m.update(0.0, pose, np.vstack([box, _wall_with_gap(0.0)]))
    search = m.search(0.1, pose, (0.1, 4.0))
    for _ in range(10_000):
        done, wp = search.advance(50)
        if done:
            break
    assert done and wp is None


@pytest.mark.parametrize("cell", [0.05, 0.1])
def test_local_map_closes_exactly_the_cells_within_reach_of_the_newest_hit_per_fine_cell(cell):
    """closed() against its definition, cell by cell: a cell is closed when its centre is within
    `reach` of a kept hit, the newest of its 2.5 cm cell, in the window round the robot."""
    from curlnav.planners.localmap import FINE_CELL, LocalMap

    rng = np.random.default_rng(7)
    m = LocalMap(cell=cell, size=64, memory_s=2.0, radius=ROBOT.width / 2 + 0.03)
    pose = np.array([0.37, -0.21, 0.0])
    scans = []
    for k in range(30):  # 3 s of scans: the first second is forgotten
        hits = pose[:2] + rng.uniform(-2.0, 2.0, size=(6, 2))
        if k % 3 == 0:  # hits on the fine grid's lines, and hits repeated in later scans
            hits[:2] = np.round(hits[:2] / FINE_CELL) * FINE_CELL
        if k:
            hits[2:4] = scans[-1][1][2:4] + rng.normal(size=(2, 2)) * 0.01
        scans.append((0.1 * k, hits))
        m.update(0.1 * k, pose, hits)
    t = 0.1 * 29
    got = m.closed(t, pose)
    # the brute force: newest first, one hit per fine cell of the window
    f = round(cell / FINE_CELL)
    origin = np.floor(pose[:2] / cell).astype(int) - m.size // 2
    kept: dict[tuple[int, int], np.ndarray] = {}
    for ts, hits in reversed(scans):
        if ts <= t - m.memory_s:
            continue
        for p in hits:
            i, j = (int(v) for v in np.floor(p * (f / cell)).astype(np.int64) - f * origin)
            if 0 <= i < f * m.size and 0 <= j < f * m.size:
                kept.setdefault((i, j), p)
    pts = np.array(list(kept.values()))
    ii, jj = np.meshgrid(np.arange(m.size), np.arange(m.size), indexing="ij")
    cx, cy = (ii + origin[0] + 0.5) * cell, (jj + origin[1] + 0.5) * cell
    d2 = (cx[..., None] - pts[:, 0]) ** 2 + (cy[..., None] - pts[:, 1]) ** 2
    want = (d2 < m.reach**2).any(axis=2)
    assert 0.05 < want.mean() < 0.95  # some cells closed, some open
    assert np.array_equal(got, want)
