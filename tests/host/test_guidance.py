"""Tests of curlnav.guidance: the formulas against hand-computed values, the D factors, the mode
switch and its hysteresis, the refusal of bad input, and agreement with the per-hit loop."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from curlnav.guidance import DENSE, SPARSE, CurlGuidance, GuidanceConfig, field_at

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "bench"))
from guidance_loop import LoopGuidance  # noqa: E402

CFG = GuidanceConfig()
SIGMA2 = 6.0
FORWARD = (1.0, 0.0)


def step(hits, *, position=(0.0, 0.0), heading=0.0, velocity=FORWARD, target=(10.0, 0.0), soft=None, guide=None):
    guide = guide or CurlGuidance()
    return guide.step(position, heading, velocity, target, hits, soft)


# --- configuration -------------------------------------------------------------------------


def test_default_config_is_the_papers():
    assert CFG.sigma2_effective == pytest.approx(6.0, rel=1e-12)
    assert (CFG.t0, CFG.h0, CFG.s0, CFG.track, CFG.wheelbase) == (0.01, 1.0, 1.0, 0.2, 0.1)
    # sigma^2 = (max(L, W)/2 + clearance)^2 / ln 2: half intensity at half size + clearance
    radius = max(CFG.track, CFG.wheelbase) / 2 + CFG.clearance
    assert math.exp(-(radius**2) / CFG.sigma2_effective) == pytest.approx(0.5)
    assert CFG.pass_width_effective == pytest.approx(2 * radius)
    assert CFG.exit_width == pytest.approx(2.0 * CFG.pass_width_effective)


def test_config_overrides():
    cfg = GuidanceConfig(sigma2=2.0, pass_width=1.5, hysteresis=3.0)
    assert (cfg.sigma2_effective, cfg.pass_width_effective, cfg.exit_width) == (2.0, 1.5, 4.5)
    cfg = GuidanceConfig(track=0.4, wheelbase=0.3, clearance=0.3)
    assert cfg.sigma2_effective == pytest.approx(0.5**2 / math.log(2))


@pytest.mark.parametrize(
    "field, value",
    [
        ("t0", math.nan),
        ("h0", -1.0),
        ("s0", math.inf),
        ("track", 0.0),
        ("wheelbase", -0.1),
        ("clearance", -0.5),
        ("sigma2", 0.0),
        ("pass_width", -1.0),
        ("hysteresis", 0.5),
        ("standstill_speed", 0.0),
        ("t0", "0.01"),
        ("h0", True),
    ],
)
def test_bad_config_is_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"GuidanceConfig\.{field}\b"):
        GuidanceConfig(**{field: value})


# --- the formulas --------------------------------------------------------------------------


def test_target_field_has_constant_norm():
    r = step([], position=(1.0, 1.0), target=(4.0, 5.0))
    assert r.field == pytest.approx([0.01 * 3 / 5, 0.01 * 4 / 5])
    far = step([], position=(1.0, 1.0), target=(301.0, 401.0))
    assert far.field == pytest.approx(r.field)
    assert r.theta_target == pytest.approx(math.atan2(4, 3))
    assert r.mode == SPARSE and not r.mode_switched


def test_single_hit_left_of_the_line():
    # hit (2, 1): ahead, left of the line to (10, 0): D = +1
    # H = (y_i - y0, -(x_i - x0)) exp(-r^2 / sigma^2) = (1, -2) e^(-5/6)
    r = step([(2.0, 1.0)])
    e = math.exp(-5 / SIGMA2)
    assert r.d_hard.tolist() == [1.0]
    assert r.field == pytest.approx([0.01 + e, -2 * e], rel=1e-12)
    assert r.theta_target == pytest.approx(math.atan2(-2 * e, 0.01 + e))
    assert r.mode == SPARSE


def test_single_hit_right_of_the_line_turns_the_other_way():
    # hit (2, -1): D = -1, H = -(-1, -2) e^(-5/6) = (1, 2) e^(-5/6): the robot passes left of it
    r = step([(2.0, -1.0)])
    e = math.exp(-5 / SIGMA2)
    assert r.d_hard.tolist() == [-1.0]
    assert r.field == pytest.approx([0.01 + e, 2 * e], rel=1e-12)


def test_soft_hits_use_s0_and_add_to_the_hard_field():
    cfg = GuidanceConfig(h0=2.0, s0=0.5)
    guide = CurlGuidance(cfg)
    r = guide.step((0.0, 0.0), 0.0, FORWARD, (10.0, 0.0), [(3.0, 4.0)], [(2.0, -1.0)])
    hard = 2.0 * np.array([4.0, -3.0]) * math.exp(-25 / SIGMA2)  # D = +1
    soft = -0.5 * np.array([-1.0, -2.0]) * math.exp(-5 / SIGMA2)  # D = -1
    assert r.d_hard.tolist() == [1.0] and r.d_soft.tolist() == [-1.0]
    assert r.field == pytest.approx(np.array([0.01, 0.0]) + hard + soft, rel=1e-12)


def test_symmetric_pair_far_apart_stays_sparse_and_opens_the_gap():
    # (2, 3) and (2, -3) are 6 m apart (> 4.08 m): sparse, D = (+1, -1); the sideways parts cancel
    # and the field points through the middle: (3, -2) e + (3, 2) e = (6 e, 0)
    r = step([(2.0, 3.0), (2.0, -3.0)])
    e = math.exp(-13 / SIGMA2)
    assert r.mode == SPARSE
    assert r.d_hard.tolist() == [1.0, -1.0]
    assert r.field == pytest.approx([0.01 + 6 * e, 0.0], abs=1e-15)


def test_hit_scaled_by_sigma():
    cfg = GuidanceConfig(sigma2=2.0)
    r = CurlGuidance(cfg).step((1.0, 1.0), 0.0, FORWARD, (11.0, 1.0), [(2.0, 2.0)])
    assert r.field == pytest.approx([0.01 + math.exp(-1.0), -math.exp(-1.0)], rel=1e-12)


# --- D factors: behind, standstill ----------------------------------------------------------


def test_obstacle_behind_contributes_nothing():
    hits = [(-2.0, 1.0), (-0.5, -3.0), (0.0, 2.0)]  # behind or exactly abeam of v = (1, 0)
    r = step(hits)
    assert r.d_hard.tolist() == [0.0, 0.0, 0.0]
    assert r.field == pytest.approx([0.01, 0.0], abs=0.0)


def test_behind_follows_the_velocity_not_the_heading():
    # heading east but sliding west: the hit east of the robot is behind the motion
    r = step([(2.0, 1.0)], heading=0.0, velocity=(-1.0, 0.0))
    assert r.d_hard.tolist() == [0.0]
    r = step([(-2.0, 1.0)], heading=0.0, velocity=(-1.0, 0.0))
    assert r.d_hard.tolist() != [0.0]


def test_standing_still_uses_the_heading():
    ahead_of_heading = [(-2.0, 1.0)]
    r = step(ahead_of_heading, heading=math.pi, velocity=(0.0, 0.0))
    assert r.d_hard.tolist() == [1.0]  # behind the robot-to-target line direction but not the heading
    r = step(ahead_of_heading, heading=0.0, velocity=(0.0, 0.0))
    assert r.d_hard.tolist() == [0.0]


# --- the mode switch -------------------------------------------------------------------------


def pair(gap, x=5.0):
    return [(x, gap / 2), (x, -gap / 2)]


def test_narrow_pair_enters_dense_with_one_sign():
    guide = CurlGuidance()
    r = step(pair(2.0), guide=guide)
    assert r.mode == DENSE and r.mode_switched
    assert set(r.d_hard.tolist()) in ({1.0}, {-1.0})
    # a symmetric pair and motion along the line: the vote ties, D = +1 (counter-clockwise)
    assert r.d_hard.tolist() == [1.0, 1.0]
    # (1, -5) e + (-1, -5) e with e = exp(-26 / sigma^2)
    e = math.exp(-26 / SIGMA2)
    assert r.field == pytest.approx([0.01, -10 * e], rel=1e-12)


def test_first_dense_sign_follows_the_stronger_side():
    # the right-hand hit is nearer: its sparse sign (-1) wins the vote
    r = step([(5.0, 0.5), (3.0, -1.0)])
    assert r.mode == DENSE and r.d_hard.tolist() == [-1.0, -1.0]
    r = step([(5.0, -0.5), (3.0, 1.0)])
    assert r.mode == DENSE and r.d_hard.tolist() == [1.0, 1.0]


def test_tie_follows_the_side_the_robot_is_heading_to():
    r = step(pair(2.0), velocity=(1.0, 0.3))  # moving to the left of the line
    assert r.d_hard.tolist() == [-1.0, -1.0]
    r = step(pair(2.0), velocity=(1.0, -0.3))
    assert r.d_hard.tolist() == [1.0, 1.0]


def test_dense_sign_is_held_while_dense():
    guide = CurlGuidance()
    first = step([(5.0, 0.5), (3.0, -1.0)], guide=guide)
    assert first.mode == DENSE and first.d_hard.tolist() == [-1.0, -1.0]
    # now the left hit is the nearer one; a fresh choice would be +1, but the sign is held
    later = step([(3.0, 0.5), (5.0, -1.0)], guide=guide)
    assert later.mode == DENSE and not later.mode_switched
    assert later.d_hard.tolist() == [-1.0, -1.0]


def test_a_planner_holds_its_own_rotation_through_the_interface_only_while_dense():
    guide = CurlGuidance()
    with pytest.raises(ValueError, match="not in dense mode"):
        guide.hold_rotation(1.0)  # sparse: D follows the side
    first = step([(5.0, 0.5), (3.0, -1.0)], guide=guide)
    assert first.mode == DENSE and first.d_hard.tolist() == [-1.0, -1.0]
    guide.hold_rotation(1.0)
    later = step([(5.0, 0.5), (3.0, -1.0)], guide=guide)
    assert later.mode == DENSE and later.d_hard.tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match="must be \\+1 or -1"):
        guide.hold_rotation(0.5)
    step([], guide=guide)  # the line opens: sparse, and the held rotation is forgotten
    assert guide.mode == SPARSE and guide.dense_sign == 0.0


def test_mode_does_not_flip_inside_the_hysteresis_band():
    enter, leave = CFG.pass_width_effective, CFG.exit_width  # 4.08 m, 8.16 m
    guide = CurlGuidance()
    modes = []
    gaps = [
        enter + 0.5,
        enter + 0.01,
        enter - 0.01,  # sparse, sparse, -> dense
        enter + 0.01,
        0.5 * (enter + leave),
        leave - 0.01,
        enter + 1.0,
        leave - 0.5,  # held
        leave + 0.01,  # -> sparse
        leave - 0.01,
        enter + 0.01,
        0.5 * (enter + leave),
    ]  # held sparse
    for gap in gaps:
        r = step(pair(gap), guide=guide)
        modes.append(r.mode)
    assert modes == [SPARSE, SPARSE, DENSE] + [DENSE] * 5 + [SPARSE] * 4
    # the hit pair at (5, +-g/2) stays within both switching widths of the line, so only the
    # hysteresis keeps the mode; a gap that oscillates inside the band never switches it
    guide = CurlGuidance()
    step(pair(1.0), guide=guide)
    switches = [
        step(pair(g), guide=guide).mode_switched for g in np.linspace(enter + 0.1, leave - 0.1, 40).tolist() * 2
    ]
    assert not any(switches)


def test_one_sided_obstacles_are_no_passage():
    # a wall on the left only: nothing straddles the line, sparse, every hit D = +1
    wall = [(x, 1.0) for x in np.arange(1.0, 9.0, 0.25)]
    r = step(wall)
    assert r.mode == SPARSE and set(r.d_hard.tolist()) == {1.0}


def test_wall_across_the_line_is_dense():
    wall = [(6.0, y) for y in np.arange(-3.0, 3.01, 0.2)]
    r = step(wall)
    assert r.mode == DENSE
    assert len(set(r.d_hard.tolist())) == 1


def test_corridor_narrower_than_the_pass_width_is_dense():
    # two parallel walls 3 m apart along the line: the nearest hit on the other side is 3 m off
    walls = [(x, y) for x in np.arange(1.0, 9.0, 0.5) for y in (1.5, -1.5)]
    assert step(walls).mode == DENSE
    walls = [(x, y) for x in np.arange(1.0, 9.0, 0.5) for y in (2.5, -2.5)]
    assert step(walls).mode == SPARSE


def test_staggered_obstacles_far_apart_are_sparse():
    r = step([(2.0, 0.5), (8.0, -0.5)])
    assert r.mode == SPARSE and r.d_hard.tolist() == [1.0, -1.0]


def test_obstacles_beyond_the_target_do_not_count():
    assert step(pair(1.0, x=12.0)).mode == SPARSE
    assert step(pair(1.0, x=9.0)).mode == DENSE


def test_reset_returns_to_sparse():
    guide = CurlGuidance()
    assert step(pair(1.0), guide=guide).mode == DENSE
    guide.reset()
    assert guide.mode == SPARSE and guide.dense_sign == 0.0
    assert step([], guide=guide).mode == SPARSE


def test_no_obstacles_leaves_dense():
    guide = CurlGuidance()
    step(pair(1.0), guide=guide)
    r = step([], guide=guide)
    assert r.mode == SPARSE and r.mode_switched
    assert r.d_hard.shape == (0,) and r.d_soft.shape == (0,)


# --- degenerate inputs ----------------------------------------------------------------------


def test_robot_on_top_of_a_hit_is_finite_and_that_hit_adds_nothing():
    r = step([(0.0, 0.0)])
    assert r.field.tolist() == [0.01, 0.0]
    r = step([(0.0, 0.0), (2.0, 1.0)])
    assert np.isfinite(r.field).all() and r.d_hard[0] == 0.0


def test_target_reached_gives_zero_target_field():
    r = step([], position=(3.0, 4.0), target=(3.0, 4.0), heading=0.5)
    assert r.field.tolist() == [0.0, 0.0]
    assert r.theta_target == 0.5  # zero field: keep the heading
    r = step([(4.0, 4.5)], position=(3.0, 4.0), target=(3.0, 4.0), heading=0.5, velocity=(0, 0))
    assert np.isfinite(r.field).all() and np.linalg.norm(r.field) > 0


def test_zero_field_keeps_the_heading_wrapped():
    r = step([], target=(0.0, 0.0), heading=7.0)
    assert r.theta_target == pytest.approx(7.0 - 2 * math.pi)


coordinate = st.floats(-1e3, 1e3, allow_nan=False)
point = st.tuples(coordinate, coordinate)


@settings(max_examples=150, deadline=None)
@given(
    position=point,
    heading=st.floats(-1e3, 1e3),
    velocity=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    target=point,
    hard=st.lists(point, max_size=12),
    soft=st.lists(point, max_size=5),
    on_robot=st.booleans(),
    at_target=st.booleans(),
)
def test_field_is_finite_for_every_input(position, heading, velocity, target, hard, soft, on_robot, at_target):
    if on_robot:
        hard = hard + [position]
    if at_target:
        target = position
    guide = CurlGuidance()
    for _ in range(2):
        r = guide.step(position, heading, velocity, target, hard, soft)
        assert np.isfinite(r.field).all() and math.isfinite(r.theta_target)
        assert -math.pi <= r.theta_target <= math.pi
        assert set(r.d_hard.tolist()) <= {-1.0, 0.0, 1.0}
        assert r.d_hard.shape == (len(hard),) and r.d_soft.shape == (len(soft),)
        assert r.mode in (SPARSE, DENSE)


def test_huge_but_finite_coordinates_still_give_a_finite_field():
    r = step([(1e150, -1e150), (2.0, 1.0)])
    assert np.isfinite(r.field).all()


# --- bad input -------------------------------------------------------------------------------

GOOD = dict(
    position=(0.0, 0.0),
    heading=0.0,
    velocity=(1.0, 0.0),
    target=(5.0, 0.0),
    hard_hits=[(1.0, 1.0), (2.0, -1.0)],
    soft_hits=[(3.0, 0.5)],
)


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("position", (math.nan, 0.0), r"position must be finite"),
        ("position", (0.0, math.inf), r"position must be finite"),
        ("heading", math.nan, r"heading must be finite"),
        ("heading", -math.inf, r"heading must be finite"),
        ("velocity", (math.inf, 0.0), r"velocity must be finite"),
        ("target", (0.0, math.nan), r"target must be finite"),
        ("hard_hits", [(1.0, 1.0), (math.nan, 2.0)], r"hard_hits\[1\] = \(nan, 2\.0\) is not finite"),
        ("hard_hits", np.array([(1.0, -math.inf)]), r"hard_hits\[0\] .* is not finite"),
        ("soft_hits", [(3.0, 0.5), (0.0, 0.0), (math.inf, math.inf)], r"soft_hits\[2\] .* is not finite"),
        ("position", (1.0, 2.0, 3.0), r"position must be a 2-vector"),
        ("position", "ab", r"position must be a 2-vector"),
        ("heading", "north", r"heading must be a number"),
        ("hard_hits", [(1.0, 2.0, 3.0)], r"hard_hits must have shape \(N, 2\), got shape \(1, 3\)"),
        ("hard_hits", [1.0, 2.0], r"hard_hits must have shape \(N, 2\)"),
        ("soft_hits", [("a", "b")], r"soft_hits must be an \(N, 2\) array of numbers"),
    ],
)
def test_bad_input_is_refused_with_a_clear_error(name, value, message):
    args = dict(GOOD, **{name: value})
    guide = CurlGuidance()
    with pytest.raises(ValueError, match=message):
        guide.step(**args)
    # the refused step changed nothing: the next good one works as from fresh
    assert guide.step(**GOOD).mode == CurlGuidance().step(**GOOD).mode


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_overflowing_coordinates_are_refused():
    guide = CurlGuidance(GuidanceConfig(sigma2=0.01))
    with pytest.raises(ValueError, match="overflow the field"):
        guide.step((0.0, 0.0), 0.0, FORWARD, (1.0, 0.0), [(1e308, 1e308)])
    with pytest.raises(ValueError, match="overflow the field"):
        guide.step((-1e308, 0.0), 0.0, FORWARD, (1e308, 0.0), [])


def test_empty_inputs_are_accepted_in_any_empty_shape():
    for empty in ([], np.empty((0, 2)), np.empty(0), ()):
        r = step(empty, soft=empty)
        assert r.field.tolist() == [0.01, 0.0]


# --- the field at many points -------------------------------------------------------------


def test_field_at_matches_the_step_at_the_robot():
    rng = np.random.default_rng(7)
    hard, soft = rng.uniform(-5, 5, (40, 2)), rng.uniform(-5, 5, (6, 2))
    guide = CurlGuidance()
    r = guide.step((0.3, -0.2), 0.4, (0.5, 0.2), (8.0, 3.0), hard, soft)
    grid = np.array([(0.3, -0.2), (1.0, 1.0), (8.0, 3.0)])
    g = field_at(grid, (8.0, 3.0), hard, soft, r.d_hard, r.d_soft, CFG)
    assert g.shape == (3, 2)
    assert g[0] == pytest.approx(r.field, rel=1e-10, abs=1e-12)
    assert np.isfinite(g).all()


def test_field_at_hand_values_and_bad_factors():
    g = field_at([(0.0, 0.0), (10.0, 0.0)], (10.0, 0.0), [(2.0, 1.0)], None, [1], None, CFG)
    e = math.exp(-5 / SIGMA2)
    assert g[0] == pytest.approx([0.01 + e, -2 * e])
    e2 = math.exp(-65 / SIGMA2)
    assert g[1] == pytest.approx([1 * e2, 8 * e2])  # on the target: no T, only the hit
    with pytest.raises(ValueError, match="d_hard has 2 factors for 1 hits"):
        field_at([(0, 0)], (1, 0), [(2, 1)], None, [1, 1], None, CFG)
    with pytest.raises(ValueError, match="d_hard must hold only -1, 0 or 1"):
        field_at([(0, 0)], (1, 0), [(2, 1)], None, [0.5], None, CFG)


# --- agreement with the per-hit loop ------------------------------------------------------


def assert_same(fast, slow):
    assert fast.mode == slow["mode"]
    assert fast.mode_switched == slow["mode_switched"]
    assert fast.d_hard.tolist() == slow["d_hard"] and fast.d_soft.tolist() == slow["d_soft"]
    assert fast.field == pytest.approx(slow["field"], rel=1e-9, abs=1e-13)
    # Headings are compared on the circle: -pi and +pi are one direction (a field along -x whose
    # y component is -0.0 in one implementation and +0.0 in the other).
    assert math.remainder(fast.theta_target - slow["theta_target"], math.tau) == pytest.approx(0.0, abs=1e-9)


def test_compiled_step_equals_the_per_hit_loop_along_a_run():
    rng = np.random.default_rng(3)
    fast, slow = CurlGuidance(), LoopGuidance()
    position, heading = np.array([0.0, 0.0]), 0.0
    target = (20.0, 4.0)
    switched = 0
    for _ in range(120):
        hard = position + rng.uniform(-6, 6, (rng.integers(0, 60), 2))
        soft = position + rng.uniform(-6, 6, (rng.integers(0, 8), 2))
        velocity = 0.6 * np.array([math.cos(heading + 0.01), math.sin(heading + 0.01)])
        a = fast.step(position, heading, velocity, target, hard, soft)
        b = slow.step(position, heading, velocity, target, hard, soft)
        assert_same(a, b)
        switched += a.mode_switched
        heading = a.theta_target
        position = position + 0.3 * np.array([math.cos(heading), math.sin(heading)])
    assert switched >= 2  # both modes were exercised


def near_tie(position, heading, velocity, target, hits, loop_gap) -> bool:
    """A hit within rounding of the line, of abeam or of the band's ends, or a gap within
    rounding of a switching width: there the two implementations may round either way."""
    x0, y0 = position
    dist = math.hypot(target[0] - x0, target[1] - y0)
    tx, ty = ((target[0] - x0) / dist, (target[1] - y0) / dist) if dist else (math.cos(heading), math.sin(heading))
    mx, my = velocity if math.hypot(*velocity) >= CFG.standstill_speed else (math.cos(heading), math.sin(heading))
    eps = 1e-9
    for x, y in hits:
        dx, dy = x - x0, y - y0
        along, side = tx * dx + ty * dy, tx * dy - ty * dx
        if (
            min(
                abs(side),
                abs(mx * dx + my * dy),
                abs(along),
                abs(along - dist),
                abs(abs(side) - CFG.pass_width_effective),
                abs(abs(side) - CFG.exit_width),
            )
            < eps
        ):
            return True
    return min(abs(loop_gap - CFG.pass_width_effective), abs(loop_gap - CFG.exit_width)) < eps


@settings(max_examples=100, deadline=None)
@given(
    hard=st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), max_size=30),
    soft=st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), max_size=6),
    velocity=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
    target=st.tuples(st.floats(-15, 15), st.floats(-15, 15)),
)
def test_compiled_step_equals_the_loop_on_random_scenes(hard, soft, velocity, target):
    fast, slow = CurlGuidance(), LoopGuidance()
    for k in range(2):  # the second step starts from the mode the first one chose
        position = (0.1 * k, 0.05 * k)
        b = slow.step(position, 0.2, velocity, target, hard, soft)
        assume(not near_tie(position, 0.2, velocity, target, hard + soft, slow.last_gap))
        assert_same(fast.step(position, 0.2, velocity, target, hard, soft), b)
