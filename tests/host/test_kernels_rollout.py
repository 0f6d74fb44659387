"""The kernels of the curlnav planner's step glue, memory and roll-out checks (the last block of
planners/kernels.py) against straightforward numpy/Python versions of the same rules, on random
inputs, empty arrays and edge cases; and the planner methods that call them."""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.planners import kernels as K
from curlnav.planners import make_planner
from curlnav.planners.base import Observation, OdomScan

coord = st.floats(-6.0, 6.0, allow_nan=False, allow_infinity=False)
speed = st.floats(-2.0, 2.0)
FAST = settings(max_examples=60, deadline=None)
HL, HW = 0.254, 0.215  # half the Jackal's length and width
A, B = HL + 0.03, HW + 0.03  # the roll-out's rectangle (half the margin round the footprint)


def points(max_size: int = 60, elements=coord):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=elements))


def moments(horizon: float, count: int = 6):
    ts = np.linspace(0.0, horizon, count + 1)[1:]
    return ts, 1.0 - np.exp(-ts / 0.1)


def rollout_ref(v, omega, v_now, tau, ts):
    dist = v * ts + (v_now - v) * tau * (1.0 - np.exp(-ts / tau))
    th = omega * ts
    return dist * np.cos(th / 2), dist * np.sin(th / 2), th


def fma(a: float, b: float, c: float) -> float:
    """a * b + c rounded once, exactly (the kernels' fused multiply-add)."""
    return float(Fraction(a) * Fraction(b) + Fraction(c))


# -- the robot frame and the usual corridor (local_view) -------------------------------------------

GEO = np.array([HW + 0.06, HL + 0.06, math.hypot(HW + 0.06, HL), math.hypot(4.0 + HL + 0.06, HW + 0.06)])
GRID = -math.pi + (2 * math.pi / 120) * np.arange(120)
COS, SIN = np.cos(GRID), np.sin(GRID)
NO_VEL = np.empty((0, 2))


def view(hits, now, mem, movers, x, y, heading, vx=0.0, vy=0.0, velocities=NO_VEL):
    c, s = math.cos(heading), math.sin(heading)
    return K.local_view(hits, now, mem, 4.0, 3.0, 0.04, movers, velocities, x, y, c, s, vx, vy, GEO, HL, 4.0, COS, SIN)


def corridor_ref(local):
    """The usual corridor's grid from numpy's arcs (CurlnavPlanner._free_distance as it was)."""
    local = local.reshape(-1, 2)
    r = np.hypot(local[:, 0], local[:, 1])
    rel = np.arctan2(local[:, 1], local[:, 0]) + math.pi
    half = np.arcsin(GEO[0] / np.maximum(r, GEO[0]))
    return K.free_distance(local, r, rel, half, GEO[2], GEO[3], GEO[0], GEO[1], HL, 4.0, COS, SIN)


@FAST
@given(points(30), points(10), st.floats(-7.0, 7.0), coord, coord, speed, speed, points(5))
def test_local_view_is_the_matmul_written_out(mem, movers, heading, x, y, vx, vy, vel):
    c, s = math.cos(heading), math.sin(heading)
    # a memory of points seen now: remember_cells keeps them all, in their order
    mem4 = np.column_stack([mem, np.full(len(mem), 1.0), np.arange(len(mem), dtype=float)])
    kept, local, r, v_now, free, exact, turned = view(np.empty((0, 2)), 1.0, mem4, movers, x, y, heading, vx, vy, vel)
    pts = np.concatenate([kept[:, :2], movers])
    # (pts - (x, y)) @ ((c, -s), (s, c)), each entry one fused multiply-add (as OpenBLAS's here)
    want = np.array([(fma(p[1] - y, s, (p[0] - x) * c), fma(p[1] - y, c, (p[0] - x) * -s)) for p in pts])
    want = want.reshape(-1, 2)
    np.testing.assert_array_equal(local, want)
    # the ranges: within a unit in the last place of np.hypot's (the squares underflow below 1e-154 m)
    np.testing.assert_allclose(r, np.hypot(want[:, 0], want[:, 1]), rtol=2.3e-16, atol=1e-150)
    # numpy's own product on this machine: the same within a unit in the last place
    np.testing.assert_allclose(local, (pts - (x, y)) @ np.array(((c, -s), (s, c))), rtol=1e-15, atol=1e-14)
    assert v_now == fma(vy, s, vx * c)
    assert v_now == pytest.approx(float(np.array([vx, vy]) @ (c, s)), abs=1e-15)
    # the usual corridor's grid: numpy's arcs' (random points are never within 1e-9 m of an edge)
    assert exact
    np.testing.assert_array_equal(free, corridor_ref(local))
    # the movers' velocities turned into the robot frame, as numpy's column_stack of them
    ux, uy = vel[:, 0], vel[:, 1]
    np.testing.assert_array_equal(turned, np.column_stack([c * ux + s * uy, -s * ux + c * uy]).reshape(-1, 2))


def test_local_view_empty_and_on_an_edge():
    e = np.empty((0, 2))
    kept, local, r, v_now, free, exact, turned = view(e, 1.0, NO_MEMORY, e, 1.0, 2.0, 0.0, 0.5)
    assert local.shape == (0, 2) and r.shape == (0,) and v_now == 0.5 and kept.shape == (0, 4)
    assert exact and (free == 4.0).all() and turned.shape == (0, 2)
    # a point on the robot blocks every heading; one 2 m ahead the heading to it
    _, _, _, _, free, exact, _ = view(e, 1.0, NO_MEMORY, np.array([[3.0, 2.0]]), 1.0, 2.0, 0.0)
    assert exact and free[60] == pytest.approx(2.0 - GEO[1]) and free[0] == 4.0
    _, _, _, _, free, exact, _ = view(e, 1.0, NO_MEMORY, np.array([[1.0, 2.0]]), 1.0, 2.0, 0.0)
    assert exact and (free == 0.0).all()
    # a point exactly on a corridor's edge: only numpy's arcs can place it
    phi = GRID[37]
    edge = np.array([[1.5 * math.cos(phi) - GEO[0] * math.sin(phi), 1.5 * math.sin(phi) + GEO[0] * math.cos(phi)]])
    assert not view(e, 1.0, NO_MEMORY, edge, 0.0, 0.0, 0.0)[5]


# -- the memory -----------------------------------------------------------------------------------

NO_MEMORY = np.empty((0, 4))


def remember_ref(hits, now, mem, x0, y0, memory_time=4.0, radius=3.0, cell=0.04):
    """The rule, one point at a time: the new hits in their order (the first in each cell), then
    the memory's points in cells no new hit took. Rows: x, y, time seen, cell key."""
    out = {}
    if now > now - memory_time:
        for p in hits:
            if math.hypot(p[0] - x0, p[1] - y0) < radius:
                key = int(math.floor(p[0] / cell)) * 1_000_003 + int(math.floor(p[1] / cell))
                out.setdefault(key, (p[0], p[1], now, float(key)))
    for row in mem:
        if row[2] > now - memory_time and math.hypot(row[0] - x0, row[1] - y0) < radius:
            out.setdefault(int(row[3]), tuple(row))
    return np.array(list(out.values()), dtype=float).reshape(-1, 4)


def a_memory(pts, rng):
    """A memory as remember_cells leaves it (one point per cell), seen at random times."""
    mem = K.remember_cells(pts, 0.0, NO_MEMORY, 0.0, 0.0, 100.0, 100.0, 0.04)
    mem[:, 2] = rng.uniform(0.0, 6.0, len(mem))
    return mem


@FAST
@given(points(80, st.floats(-4.0, 4.0)), points(80, st.floats(-4.0, 4.0)), st.integers(0, 2**31))
def test_remember_cells_keeps_the_first_new_point_per_cell(new, old, seed):
    rng = np.random.default_rng(seed)
    mem = a_memory(old, rng)
    # some new hits in cells the memory has (the new point wins), some twice in one cell
    if len(mem) and len(new):
        new[: len(new) // 2] = mem[rng.integers(0, len(mem), len(new) // 2), :2] + 0.001
    x0, y0 = rng.uniform(-1, 1, 2)
    got = K.remember_cells(new, 7.0, mem, x0, y0, 4.0, 3.0, 0.04)
    np.testing.assert_array_equal(got, remember_ref(new, 7.0, mem, x0, y0))
    assert len(np.unique(got[:, 3])) == len(got)  # one point per cell


def test_remember_cells_empty_forgotten_and_far():
    e2 = np.empty((0, 2))
    assert K.remember_cells(e2, 1.0, NO_MEMORY, 0.0, 0.0, 4.0, 3.0, 0.04).shape == (0, 4)
    old = np.array([[1.0, 1.0, 1.0, 1.0], [2.5, 0.0, 9.0, 2.0]])
    kept = K.remember_cells(e2, 10.0, old, 0.0, 0.0, 4.0, 3.0, 0.04)
    np.testing.assert_array_equal(kept, old[1:])  # the first too old
    assert len(K.remember_cells(np.array([[3.5, 0.0]]), 10.0, NO_MEMORY, 0.0, 0.0, 4.0, 3.0, 0.04)) == 0  # too far
    # no memory time: nothing is kept, not even what is seen now
    assert len(K.remember_cells(np.array([[1.0, 0.0]]), 10.0, old, 0.0, 0.0, 0.0, 3.0, 0.04)) == 0
    # a scan of one cell, many times over (a full hash table's probing): its first point
    same = np.full((500, 2), 0.01)
    same[0] = 0.015
    kept = K.remember_cells(same, 1.0, NO_MEMORY, 0.0, 0.0, 4.0, 3.0, 0.04)
    np.testing.assert_array_equal(kept[:, :2], [[0.015, 0.015]])
    # a key far from the origin stays exact in its float
    far = K.remember_cells(np.array([[9000.01, -7000.02]]), 1.0, NO_MEMORY, 9000.0, -7000.0, 4.0, 3.0, 0.04)
    assert far[0, 3] == math.floor(9000.01 / 0.04) * 1_000_003 + math.floor(-7000.02 / 0.04)


@FAST
@given(points(40, st.floats(-3.0, 3.0)), points(40, st.floats(-3.0, 3.0)), points(6), st.integers(0, 2**31))
def test_local_view_keeps_the_memory_remember_cells_keeps(new, old, movers, seed):
    rng = np.random.default_rng(seed)
    mem = a_memory(old, rng)
    x, y, h = rng.uniform(-1, 1, 3)
    kept, local, *_ = view(new, 5.0, mem, movers, x, y, h, 0.3, -0.2)
    np.testing.assert_array_equal(kept, K.remember_cells(new, 5.0, mem, x, y, 4.0, 3.0, 0.04))
    assert len(local) == len(kept) + len(movers)


def test_the_planner_remembers_and_turns_the_movers_velocities():
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([5.0, 0.0]))
    pose = np.array([1.0, 2.0, 0.7])
    hits, movers = np.array([[2.0, 2.0], [1.0, 3.5]]), np.array([[1.5, 1.0]])
    local = planner._remember(1.0, pose, hits, movers, np.array([[1.0, 0.0]]), np.empty((0, 2)), np.array([0.5, 0.5]))
    np.testing.assert_allclose(local, planner._to_robot(np.vstack([hits, movers]), pose), atol=1e-15)
    np.testing.assert_allclose(planner.local_r, np.hypot(local[:, 0], local[:, 1]), rtol=2.3e-16, atol=0)
    np.testing.assert_array_equal(planner._usual_free, planner._free_distance(local))  # the usual corridor's grid
    np.testing.assert_allclose(planner.mover_vel, [[math.cos(0.7), -math.sin(0.7)]], atol=1e-15)
    assert planner.v_now == pytest.approx(0.5 * math.cos(0.7) + 0.5 * math.sin(0.7))
    assert len(planner.mem) == 2  # the movers are not remembered


# -- fixed contact ----------------------------------------------------------------------------------


def box_distance_ref(u, w):
    du, dw = np.abs(u) - HL, np.abs(w) - HW
    return np.hypot(np.maximum(du, 0.0), np.maximum(dw, 0.0)) + np.minimum(np.maximum(du, dw), 0.0)


def fixed_contact_ref(pts, v, omega, v_now, horizon):
    """The rule with numpy over every (pose, point) pair: a point within reach inside the
    rectangle at a pose; one already inside it counts only where it comes closer."""
    ts, _ = moments(horizon)
    r = np.hypot(pts[:, 0], pts[:, 1])
    near = pts[r < 1.0 + max(abs(v), abs(v_now)) * horizon]
    px, py, th = rollout_ref(v, omega, v_now, 0.1, ts)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    dx, dy = near[None, :, 0] - px[:, None], near[None, :, 1] - py[:, None]
    u, w = c * dx + s * dy, -s * dx + c * dy
    inside = (np.abs(u) < A) & (np.abs(w) < B)
    already = (np.abs(near[:, 0]) < A) & (np.abs(near[:, 1]) < B)
    closer = box_distance_ref(u, w) < box_distance_ref(near[:, 0], near[:, 1]) - 1e-9
    return bool(np.any(inside & ~already) or np.any(inside & already & closer))


@FAST
@given(points(40, st.floats(-1.5, 1.5)), speed, st.floats(-3.0, 3.0), speed, st.sampled_from([0.3, 0.6]))
def test_fixed_contact_matches_the_rule(pts, v, omega, v_now, horizon):
    ts, lag = moments(horizon)
    r = np.hypot(pts[:, 0], pts[:, 1])
    got = K.fixed_contact(pts, r, v, omega, v_now, 0.1, ts, lag, A, B, HL, HW)
    assert got == fixed_contact_ref(pts, v, omega, v_now, horizon)


def test_fixed_contact_a_point_already_beside_the_robot():
    ts, lag = moments(0.6)
    beside = np.array([[0.0, HW + 0.01]])  # within the margin, on the left flank
    r = np.hypot(beside[:, 0], beside[:, 1])
    assert not K.fixed_contact(beside, r, 0.3, 0.0, 0.0, 0.1, ts, lag, A, B, HL, HW)  # sliding past
    assert K.fixed_contact(beside, r, 0.3, 1.0, 0.0, 0.1, ts, lag, A, B, HL, HW)  # turning into it
    ahead = np.array([[0.4, 0.0]])
    assert K.fixed_contact(ahead, np.array([0.4]), 0.5, 0.0, 0.0, 0.1, ts, lag, A, B, HL, HW)
    assert not K.fixed_contact(np.empty((0, 2)), np.empty(0), 0.5, 0.0, 0.0, 0.1, ts, lag, A, B, HL, HW)


# -- movers' clearance ------------------------------------------------------------------------------


def clearance_ref(movers, vel, vs, ws, v_now, ts):
    """The least distance from the footprint to each mover hit moved on, (K, T), inf without."""
    px, py, th = rollout_ref(vs[:, None], ws[:, None], v_now, 0.1, ts)
    mx = movers[:, 0] + ts[:, None] * vel[:, 0]
    my = movers[:, 1] + ts[:, None] * vel[:, 1]
    dx, dy = mx[None] - px[..., None], my[None] - py[..., None]
    c, s = np.cos(th)[..., None], np.sin(th)[..., None]
    u, w = c * dx + s * dy, -s * dx + c * dy
    du = np.maximum(np.abs(u) - HL, 0.0)
    dw = np.maximum(np.abs(w) - HW, 0.0)
    return np.hypot(du, dw).min(axis=2, initial=np.inf)


@FAST
@given(points(40, st.floats(-3.0, 3.0)), arrays(np.float64, 5, elements=speed), speed, st.integers(0, 2**31))
def test_mover_scores_match_the_clearance(movers, vs, v_now, seed):
    rng = np.random.default_rng(seed)
    vel = rng.uniform(-1.5, 1.5, movers.shape)
    if len(movers) > 3:
        movers[:2] = rng.uniform(-0.2, 0.2, (2, 2))  # two inside the footprint: touching (0)
    ws = np.array([-3.0, -1.5, 0.0, 1.5, 3.0])
    ts, lag = moments(1.5, 30)
    clear = clearance_ref(movers, vel, vs, ws, v_now, ts)
    for need, cap in ((0.13, 0.5), (0.13, 0.13), (0.3, 2.0)):
        lasts, least = K.mover_scores(movers, vel, vs, ws, v_now, 0.1, ts, lag, HL, HW, need, cap)
        touch = clear < need
        np.testing.assert_array_equal(lasts, np.where(touch.any(axis=1), touch.argmax(axis=1), len(ts)))
        np.testing.assert_array_equal(least, np.minimum(clear.min(axis=1), cap))


def test_mover_scores_without_movers_and_far_away():
    ts, lag = moments(1.5, 30)
    e = np.empty((0, 2))
    lasts, least = K.mover_scores(e, e, np.array([1.0]), np.array([0.0]), 0.0, 0.1, ts, lag, HL, HW, 0.13, 0.5)
    assert lasts[0] == 30 and least[0] == 0.5
    far = np.array([[8.0, 8.0], [8.1, 8.0]])  # beyond every box's reach: skipped, as clear as the cap
    lasts, least = K.mover_scores(far, np.zeros((2, 2)), np.array([1.0]), np.array([0.0]), 0.0, 0.1, ts, lag,
                                  HL, HW, 0.13, 0.5)  # fmt: skip
    assert lasts[0] == 30 and least[0] == 0.5
    # one coming straight at the robot from 3 m at 2 m/s: too close from the moment it arrives
    head_on = np.array([[3.0, 0.0]])
    lasts, least = K.mover_scores(head_on, np.array([[-2.0, 0.0]]), np.array([0.0]), np.array([0.0]), 0.0, 0.1,
                                  ts, lag, HL, HW, 0.13, 0.5)  # fmt: skip
    arrives = int(np.argmax(3.0 - 2.0 * ts - HL < 0.13))
    assert lasts[0] == arrives and least[0] == 0.0


# -- trying moves in order ----------------------------------------------------------------------------


@FAST
@given(points(30, st.floats(-1.5, 1.5)), points(8, st.floats(-2.0, 2.0)), speed, st.integers(0, 2**31))
def test_first_free_is_the_first_move_that_collides_with_nothing(pts, movers, v_now, seed):
    rng = np.random.default_rng(seed)
    vel = rng.uniform(-1.0, 1.0, movers.shape)
    vs = np.array([1.0, 0.6, 0.3, 0.0, 0.3, 0.3, 0.3, -0.3, 0.0])
    ws = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0, -1.0]) * rng.uniform(-3, 3)
    which = (vs == 0.0).astype(np.int8)
    (move, lag_move), (turn, lag_turn) = moments(0.6), moments(0.3)
    ts2, lag2 = np.stack([move, turn]), np.stack([lag_move, lag_turn])
    r = np.hypot(pts[:, 0], pts[:, 1])
    need = 0.13

    def free(k):
        ts = ts2[which[k]]
        if len(movers) and clearance_ref(movers, vel, vs[k : k + 1], ws[k : k + 1], v_now, ts).min() < need:
            return False
        return not fixed_contact_ref(pts, vs[k], ws[k], v_now, float(ts[-1]))

    for start in (0, 4):
        want = next((k for k in range(start, len(vs)) if free(k)), -1)
        got = K.first_free(pts, r, movers, vel, vs, ws, which, ts2, lag2, start, v_now, 0.1, A, B, HL, HW, need)
        assert got == want
    # without movers: only the fixed points count
    e = np.empty((0, 2))
    want = next(
        (k for k in range(len(vs)) if not fixed_contact_ref(pts, vs[k], ws[k], v_now, float(ts2[which[k]][-1]))), -1
    )
    assert K.first_free(pts, r, e, e, vs, ws, which, ts2, lag2, 0, v_now, 0.1, A, B, HL, HW, need) == want


def test_the_planner_stops_where_every_move_collides():
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([5.0, 0.0]))
    planner.v_now = 0.0
    box = np.array([[x, y] for x in (-0.29, 0.29) for y in np.linspace(-0.25, 0.25, 11)]
                   + [[x, y] for y in (-0.25, 0.25) for x in np.linspace(-0.29, 0.29, 11)])  # fmt: skip
    # a box just outside the footprint, within the margin all round: nothing moves it out
    # without coming closer to a wall, so the command is a stop
    assert planner._first_free(box, 1.0, 0.5, None) == (0.0, 0.0)
    # the same with the open way ahead: the command goes through
    open_ahead = box[box[:, 0] < 0.2]
    v, omega = planner._first_free(open_ahead, 1.0, 0.0, None)
    assert v > 0.0


# -- the observation's helpers ----------------------------------------------------------------------


def test_sensor_poses_in_both_frames():
    obs = Observation(
        time=1.0, pose=np.array([1.0, 2.0, 0.5]), velocity=np.zeros(2), goal=np.zeros(2),
        angles=np.zeros(3), ranges=np.ones(3), hits=np.zeros((3, 2)), sensor=(0.12, -0.02),
        odom=OdomScan(pose=np.array([-3.0, 0.5, 1.2]), hits=np.zeros((3, 2))),
    )  # fmt: skip
    c, s = math.cos(0.5), math.sin(0.5)
    np.testing.assert_array_equal(obs.sensor_poses(), [1.0 + c * 0.12 + s * 0.02, 2.0 + s * 0.12 - c * 0.02, 0.5])
    # the odometry frame's: the same mount on the odometry pose
    at_odom = replace(obs, pose=obs.odom.pose, odom=None)
    np.testing.assert_array_equal(obs.odom_sensor_poses(), at_odom.sensor_pose())
    shift = obs.to_odom()
    # one pose per scan: a tuple of floats (what the mover tracker takes, no array made)
    assert type(obs.sensor_poses()) is tuple and all(type(v) is float for v in obs.odom_sensor_poses())
    np.testing.assert_allclose(shift.points(obs.sensor_poses()[:2])[0], obs.odom_sensor_poses()[:2], atol=1e-12)
    on_centre = replace(obs, sensor=(0.0, 0.0))
    assert on_centre.sensor_poses() == (1.0, 2.0, 0.5)
    np.testing.assert_array_equal(on_centre.sensor_pose(), obs.pose)
    beams = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(replace(obs, beam_poses=beams).sensor_poses(), beams)
    with pytest.raises(ValueError, match="no odometry frame"):
        replace(obs, odom=None).odom_sensor_poses()
    assert replace(obs, odom=None).to_odom() is None


def test_the_points_go_to_the_kernels_as_they_are_only_when_they_can():
    from curlnav.planners.curlnav import _points

    a = np.zeros((3, 2))
    assert _points(a) is a
    for other in (np.zeros((3, 2), dtype=">f8"), np.zeros((3, 2), dtype=np.float32), np.zeros((3, 3))[:, :2]):
        got = _points(other)
        assert got is not other and got.dtype == np.float64 and got.flags.c_contiguous and got.shape == (3, 2)
    assert _points([1.0, 2.0]).shape == (1, 2) and _points(np.empty(0)).shape == (0, 2)
