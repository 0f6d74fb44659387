"""The safety layer's compiled heading choice and free distances (planners/kernels.py:
corridor_free, corridors_free, open_heading, shorter_way, wrap) against the numpy code they
stand for, bit for bit, on random inputs, empty arrays and points on a corridor's very edge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.geometry import TWO_PI, wrap_angle
from curlnav.planners import kernels as K
from curlnav.planners import make_planner

HW, FRONT, HALF_LENGTH, REACH, N = 0.275, 0.314, 0.254, 4.0, 120
FAST = settings(max_examples=80, deadline=None)
coord = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)


def points(max_size: int = 80, elements=coord):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=elements))


def grid(phi0: float):
    phis = phi0 + (TWO_PI / N) * np.arange(N)
    return np.cos(phis), np.sin(phis)


def geometry(hw=HW, front=FRONT):
    return hw, front, math.hypot(hw, HALF_LENGTH), math.hypot(REACH + front, hw)


def numpy_arcs(local, phi0, hw=HW, front=FRONT):
    """CurlnavPlanner._free_distance as it was: numpy's arctan2 and arcsin, then the kernel."""
    local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
    if len(local) == 0:
        return np.full(N, REACH)
    r = np.hypot(local[:, 0], local[:, 1])
    rel = np.arctan2(local[:, 1], local[:, 0])
    rel -= phi0
    half = np.arcsin(hw / np.maximum(r, hw))
    hw, front, r_close, r_far = geometry(hw, front)
    return K.free_distance(local, r, rel, half, r_close, r_far, hw, front, HALF_LENGTH, REACH, *grid(phi0))


def corridor(local, phi0, hw=HW, front=FRONT):
    local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
    r = np.hypot(local[:, 0], local[:, 1])
    hw, front, r_close, r_far = geometry(hw, front)
    return K.corridor_free(local, r, phi0, hw, front, r_close, r_far, HALF_LENGTH, REACH, *grid(phi0))


# -- free distances ------------------------------------------------------------------------------


@FAST
@given(points(), st.floats(-math.pi, math.pi))
def test_corridor_free_is_numpys_grid_bit_for_bit(local, phi0):
    free, exact = corridor(local, phi0)
    assert exact  # random points are never within 1e-9 m of an edge
    np.testing.assert_array_equal(free, numpy_arcs(local, phi0))


def test_corridor_free_empty_and_close():
    free, exact = corridor(np.empty((0, 2)), -math.pi)
    assert exact and np.array_equal(free, np.full(N, REACH))
    free, exact = corridor(np.zeros((1, 2)), -math.pi)  # on the robot: blocked all round
    assert exact and (free == 0.0).all()
    far, _ = corridor(np.array([[4.4, 0.0], [-4.2, 0.0]]), -math.pi)
    assert far[60] == 4.0 and far[0] == pytest.approx(4.2 - FRONT)


def edge_points(phi0, offsets, rng):
    """Points `offsets` m outside (+) or inside (-) the corridor edge of random grid headings."""
    k = rng.integers(0, N, len(offsets))
    phi = phi0 + (TWO_PI / N) * k
    along = rng.uniform(0.6, 3.5, len(offsets))
    side = rng.choice([-1.0, 1.0], len(offsets))
    lateral = side * (HW + np.asarray(offsets))
    return np.column_stack([along * np.cos(phi) - lateral * np.sin(phi), along * np.sin(phi) + lateral * np.cos(phi)])


@pytest.mark.parametrize("seed", range(6))
def test_a_run_ending_near_a_grid_heading_is_settled_by_the_corridor_test(seed):
    # 1e-7 m from the edge: the approximate arcs cannot tell, the corridor test can
    rng = np.random.default_rng(seed)
    phi0 = -math.pi if seed % 2 else float(rng.uniform(-math.pi, math.pi))
    local = edge_points(phi0, rng.choice([-1e-7, 1e-7, -1e-6, 3e-6], 60), rng)
    free, exact = corridor(local, phi0)
    assert exact
    np.testing.assert_array_equal(free, numpy_arcs(local, phi0))
    # each of those points decides its heading's free distance: the edges were really looked at
    assert (free < REACH).sum() >= 10


def test_a_point_on_a_corridors_edge_is_left_to_numpys_arcs():
    rng = np.random.default_rng(7)
    local = edge_points(-math.pi, [0.0], rng)
    _, exact = corridor(local, -math.pi)
    assert not exact
    planner = make_planner("curlnav")
    more = np.vstack([local, rng.uniform(-3, 3, (40, 2))])
    # the planner then takes numpy's arcs: the grid as it always was
    np.testing.assert_array_equal(planner._free_distance(more), numpy_arcs(more, -math.pi))


def narrow_reference(planner, local):
    """CurlnavPlanner._narrow_free as it was (numpy's arcs, the two corridors)."""
    s = planner.settings
    if len(local) == 0:
        return np.full(N, REACH)
    close = planner._box_distance(local[:, 0], local[:, 1]) < s.squeeze_margin
    w, length = planner.robot.width / 2, planner.robot.length / 2
    free = numpy_arcs(local[~close], -math.pi, w + s.squeeze_margin, length + s.squeeze_margin)
    return np.minimum(free, numpy_arcs(local[close], -math.pi, w, length))


@FAST
@given(points(60, st.floats(-1.5, 1.5)), points(40))
def test_corridors_free_is_the_usual_and_the_narrow_grid(near, far):
    planner = make_planner("curlnav")
    local = np.vstack([near, far]) if len(near) + len(far) else np.empty((0, 2))
    np.testing.assert_array_equal(planner._free_distance(local), numpy_arcs(local, -math.pi))
    np.testing.assert_array_equal(planner._narrow_free(local), narrow_reference(planner, local))


# -- the heading choice ---------------------------------------------------------------------------


@given(st.floats(-40.0, 40.0) | st.sampled_from([k * math.pi for k in range(-9, 10)] + [TWO_PI, -0.0, 0.0]))
def test_wrap_is_wrap_angles_array_form(a):
    assert K.wrap(a) == wrap_angle(np.array([a, 0.0]))[0]


def open_heading_reference(planner, free, phi_field, phi_goal, rotation, soft_cost, narrow):
    """CurlnavPlanner._open_heading as it was, in numpy (narrow: the narrow grid, or None)."""
    s = planner.settings
    cand = planner.candidates
    off = wrap_angle(cand - phi_field)
    err = np.abs(off)
    if rotation:
        err += 0.15 * (np.sign(off) == rotation)
    cost = err + 0.1 * np.abs(wrap_angle(cand - planner.last_phi)) / math.pi
    if not (planner.escape_sign or planner.routing):
        cost = cost + s.goal_weight * np.abs(wrap_angle(cand - phi_goal))
    if soft_cost is not None:
        cost = cost + soft_cost
    needs = (s.lookahead, 0.5 * (s.lookahead + s.min_lookahead), s.min_lookahead)
    if narrow is not None and not (planner.routing or not np.any(free >= s.min_lookahead)):
        narrow = None
    for need in needs:
        ok = free >= need
        squeeze = np.zeros(len(ok), dtype=bool)
        if narrow is not None:
            squeeze = ~ok & (narrow >= need)
            ok = ok | squeeze
        if ok.any():
            k = int(np.argmin(np.where(ok, cost + s.squeeze_cost * squeeze, np.inf)))
            return float(cand[k]), bool(squeeze[k])
    if narrow is not None and narrow.max() > free.max():
        return float(cand[int(np.argmax(narrow))]), True
    return float(cand[int(np.argmax(free))]), False


distances = arrays(np.float64, N, elements=st.sampled_from([0.0, 0.2, 0.35, 0.5, 0.575, 0.7, 0.8, 1.5, 4.0]))


@settings(max_examples=300, deadline=None)
@given(
    distances,
    distances,
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.sampled_from([0.0, 1.0, -1.0]),
    st.sampled_from(["none", "escape", "route"]),
    st.booleans(),
    st.booleans(),
    st.integers(0, 2**31),
)
def test_open_heading_is_the_numpy_choice(free, narrow, phi_field, phi_goal, last, rotation, state, soft, tight, seed):
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([5.0, 0.0]))
    planner.last_phi = last
    planner.escape_sign = 1.0 if state == "escape" else 0.0
    planner.routing = state == "route"
    # heading choices on the grid itself as well as between
    if seed % 3 == 0:
        phi_field = float(planner.candidates[seed % N])
    rng = np.random.default_rng(seed)
    soft_cost = planner.settings.soft_cost * (rng.uniform(size=N) < 0.3) if soft else None
    asked = []

    def narrow_grid():
        asked.append(True)
        return narrow

    got = planner._open_heading(free, phi_field, phi_goal, rotation, soft_cost, narrow_grid if tight else None)
    want = open_heading_reference(planner, free, phi_field, phi_goal, rotation, soft_cost, narrow if tight else None)
    assert got == want
    # the narrow grid is asked for only when it can matter
    needed = tight and (planner.routing or not (free >= planner.settings.min_lookahead).any())
    assert bool(asked) == needed


def test_open_heading_with_nothing_open_takes_the_freest():
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([5.0, 0.0]))
    free = np.full(N, 0.1)
    free[17] = 0.3
    assert planner._open_heading(free, 0.0, 0.0, 0.0) == (float(planner.candidates[17]), False)
    narrow = np.full(N, 0.2)
    narrow[90] = 0.34  # open in neither, but freer in the narrow corridor: a squeeze
    assert planner._open_heading(free, 0.0, 0.0, 0.0, None, lambda: narrow) == (float(planner.candidates[90]), True)
    narrow[33] = 0.4  # open at the least lookahead in the narrow corridor only
    assert planner._open_heading(free, 0.0, 0.0, 0.0, None, lambda: narrow) == (float(planner.candidates[33]), True)


def shorter_way_reference(planner, grid_, phi_goal, dist_goal):
    """CurlnavPlanner._shorter_way's sweep as it was, in numpy."""
    n = len(planner.candidates)
    steps = np.arange(0, n // 2 + 1)
    cost = []
    for side in (1.0, -1.0):
        ang = wrap_angle(phi_goal + side * steps * (TWO_PI / n))
        free = grid_[(side * steps).astype(np.int64) % n]
        need = min(planner.settings.lookahead * 2, dist_goal)
        open_ = np.flatnonzero(free >= need)
        if len(open_) == 0:
            cost.append(math.inf)
            continue
        k = open_[0]
        reach = max(float(free[max(k - 1, 0)]), planner.front) + planner.front
        edge = reach * np.array([math.cos(ang[k]), math.sin(ang[k])])
        to_goal = dist_goal * np.array([math.cos(phi_goal), math.sin(phi_goal)]) - edge
        cost.append(reach + float(np.hypot(*to_goal)))
    return -1.0 if cost[0] < cost[1] else 1.0


@FAST
@given(points(80, st.floats(-3.0, 3.0)), st.floats(-math.pi, math.pi), st.floats(0.1, 12.0))
def test_shorter_way_is_the_numpy_sweep(local, phi_goal, dist_goal):
    planner = make_planner("curlnav")
    grid_ = planner._free_distance(local, phi_goal)
    want = shorter_way_reference(planner, grid_, phi_goal, dist_goal)
    assert planner._shorter_way(local, phi_goal, dist_goal) == want


def test_shorter_way_with_nothing_open_either_side():
    planner = make_planner("curlnav")
    ring = 0.6 * np.column_stack([np.cos(np.linspace(0, TWO_PI, 200)), np.sin(np.linspace(0, TWO_PI, 200))])
    assert planner._shorter_way(ring, 0.0, 6.0) == 1.0  # inf against inf: the default
    grid_ = planner._free_distance(ring, 0.0)
    assert shorter_way_reference(planner, grid_, 0.0, 6.0) == 1.0


def test_settings_replaced_after_a_cycle_are_the_ones_used():
    from dataclasses import replace

    planner = make_planner("curlnav")
    rng = np.random.default_rng(3)
    r, bearing = rng.uniform(0.45, 2.5, 40), rng.uniform(-math.pi, math.pi, 40)
    local = np.column_stack([r * np.cos(bearing), r * np.sin(bearing)])
    before = planner._narrow_free(local)
    planner.settings = planner.s = replace(planner.s, squeeze_margin=0.05)
    after = planner._narrow_free(local)
    assert not np.array_equal(after, before)  # a wider corridor: shorter free distances somewhere
    np.testing.assert_array_equal(after, narrow_reference(planner, local))
