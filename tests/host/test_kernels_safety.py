"""The safety layer's one-call path (planners/kernels.py: speed, move_options, safe_command;
CurlnavPlanner._safe_move) against the planner's own steps it stands for (_open_heading,
_speed, _checked, clip_command) and plain Python versions of their rules, on random scenes,
empty ones and edge cases."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.planners import kernels as K
from curlnav.planners import make_planner
from curlnav.planners.base import clip_command

FAST = settings(max_examples=80, deadline=None)
coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


def points(max_size: int = 80, elements=coord):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=elements))


def speed_ref(planner, local, free, phi, squeezed):
    """CurlnavPlanner._speed as it was, in Python and numpy."""
    s, robot = planner.settings, planner.robot
    omega = min(max(s.turn_gain * phi, -s.max_turn_rate), s.max_turn_rate)
    if abs(phi) > s.turn_in_place:
        return 0.0, omega
    v = min(s.backup_speed if squeezed else s.cruise_speed, float(free[planner._straight]) / s.brake_time)
    bound = math.hypot(robot.length, robot.width) / 2 + s.margin / 2 + max(0.0, (s.cruise_speed - 0.25) / s.side_gain)
    r = np.hypot(local[:, 0], local[:, 1])
    near = local[r < bound + 1e-6]
    if len(near):
        du = np.maximum(np.abs(near[:, 0]) - robot.length / 2, 0.0)
        dv = np.maximum(np.abs(near[:, 1]) - robot.width / 2, 0.0)
        v = min(v, 0.25 + s.side_gain * max(float(np.hypot(du, dv).min()) - s.margin / 2, 0.0))
    v *= max(0.0, math.cos(phi))
    return max(v, 0.0), omega


@FAST
@given(points(60, st.floats(-1.5, 1.5)), st.floats(-math.pi, math.pi), st.floats(0.0, 4.0), st.booleans())
def test_speed_is_the_python_rule(local, phi, ahead, squeezed):
    planner = make_planner("curlnav")
    free = np.full(len(planner.candidates), ahead)
    want = speed_ref(planner, local, free, phi, squeezed)
    assert planner._speed(local, free, phi, squeezed) == want
    r = np.hypot(local[:, 0], local[:, 1])
    assert K.speed(phi, ahead, squeezed, local, r, planner._consts()[0]) == want


def options_ref(v, omega, turn_dir, creep):
    if v == 0.0 and turn_dir and omega * turn_dir < 0:
        omega = -omega
    slowed = (v, v * 0.6, v * 0.3) if v > 0 else ()
    vs = slowed + (0.0, creep, creep, creep, -creep, 0.0)
    ws = (omega,) * len(slowed) + (omega, omega, 0.5 * omega, 0.0, 0.0, -omega)
    return vs, ws


@given(
    st.sampled_from([0.0, 0.3, 1.7, -0.0]) | st.floats(0.0, 2.0),
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, 1.0, -1.0]),
)
def test_move_options_are_first_frees_order(v, omega, turn_dir):
    vs, ws = K.move_options(v, omega, turn_dir, 0.3)
    want_v, want_w = options_ref(v, omega, turn_dir, 0.3)
    assert tuple(vs) == want_v and tuple(ws) == want_w


def a_planner(seed, local, n_fixed, state):
    """A planner in the middle of a run: its cycle's points and ranges, the turn in progress."""
    rng = np.random.default_rng(seed)
    planner = make_planner("curlnav")
    planner.reset(np.zeros(3), np.array([5.0, 0.0]))
    planner.last_phi = float(rng.uniform(-math.pi, math.pi))
    planner.turn_dir = float(rng.choice([0.0, 1.0, -1.0]))
    planner.v_now = float(rng.uniform(-0.3, 2.0))
    planner.escape_sign = 1.0 if state == "escape" else 0.0
    planner.routing = state == "route"
    planner._local = local
    planner.local_r = np.hypot(local[:, 0], local[:, 1])
    planner.mover_pts = local[n_fixed:]
    planner.mover_vel = rng.uniform(-1.0, 1.0, planner.mover_pts.shape)
    planner._tight = planner._narrow_free(local) if planner.routing else None
    # a track to back up along, straight behind
    for d in np.linspace(-1.0, 0.0, 11):
        planner.trail.append((d, 0.0, 0.0))
    return planner


def composed(planner, local, n_fixed, free, phi_field, phi_goal, rotation, soft_cost):
    """The safety layer step by step, as the planner's methods do it."""
    s = planner.settings
    phi, squeezed = planner._open_heading(free, phi_field, phi_goal, rotation, soft_cost, planner._tight_free)
    v, omega = speed_ref(planner, local, planner._tight_free() if squeezed else free, phi, squeezed)
    planner.squeezed = squeezed
    planner.contact_margin = s.squeeze_margin if squeezed else s.margin / 2
    v, omega = planner._checked(local[:n_fixed], v, omega, phi, planner.local_r[:n_fixed])
    planner.last_phi = phi
    half = planner.robot.track / 2
    return clip_command((v - omega * half) / planner.robot.max_speed, (v + omega * half) / planner.robot.max_speed)


def state_of(planner):
    return planner.last_phi, planner.turn_dir, planner.squeezed, planner.contact_margin


@settings(max_examples=150, deadline=None)
@given(
    points(120, st.floats(-2.5, 2.5)),
    st.integers(0, 4),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.sampled_from([0.0, 1.0, -1.0]),
    st.sampled_from(["none", "escape", "route"]),
    st.booleans(),
    st.integers(0, 2**31),
)
def test_safe_move_is_the_heading_the_speed_and_the_checked_move(local, movers, phi_field, phi_goal, rotation, state,
                                                                 soft, seed):  # fmt: skip
    n_fixed = max(len(local) - movers, 0)
    rng = np.random.default_rng(seed)
    free_grid = None
    got_planner, want_planner = a_planner(seed, local, n_fixed, state), a_planner(seed, local, n_fixed, state)
    free_grid = got_planner._free_distance(local)
    soft_cost = got_planner.settings.soft_cost * (rng.uniform(size=len(free_grid)) < 0.3) if soft else None
    want = composed(want_planner, local, n_fixed, free_grid, phi_field, phi_goal, rotation, soft_cost)
    got = got_planner._safe_move(local, n_fixed, free_grid, phi_field, phi_goal, rotation, soft_cost)
    assert got == want
    assert state_of(got_planner) == state_of(want_planner)


def test_safe_move_in_a_box_stops_and_with_nothing_about_drives_on():
    planner = a_planner(1, np.empty((0, 2)), 0, "none")
    planner.last_phi = planner.turn_dir = 0.0
    planner.v_now = 2.0
    free = np.full(len(planner.candidates), 4.0)
    left, right = planner._safe_move(np.empty((0, 2)), 0, free, 0.0, 0.0, 0.0, None)
    assert left == right == 1.0  # straight on at the cruise speed (2 m/s: the wheels' top)
    box = np.array([[x, y] for x in (-0.29, 0.29) for y in np.linspace(-0.25, 0.25, 11)]
                   + [[x, y] for y in (-0.25, 0.25) for x in np.linspace(-0.29, 0.29, 11)])  # fmt: skip
    planner = a_planner(2, box, len(box), "none")
    planner.v_now = 0.0
    free = planner._free_distance(box)
    assert planner._safe_move(box, len(box), free, 0.0, 0.0, 0.0, None) == (0.0, 0.0)
    # nothing open in the usual corridor: the narrow one was looked at
    assert planner._tight is not None


def test_safe_move_backs_up_only_along_its_own_track():
    # a wall ahead and on both sides, open behind: the robot backs out along the track it came by
    wall = np.array([[0.38, y] for y in np.linspace(-0.5, 0.5, 21)]
                    + [[x, s * 0.3] for x in np.linspace(-0.1, 0.38, 12) for s in (-1.0, 1.0)])  # fmt: skip
    for track in (True, False):
        planner = a_planner(3, wall, len(wall), "none")
        planner.last_phi = planner.turn_dir = planner.v_now = 0.0
        if not track:
            planner.trail.clear()
        free = planner._free_distance(wall)
        want_planner = a_planner(3, wall, len(wall), "none")
        want_planner.last_phi = want_planner.turn_dir = want_planner.v_now = 0.0
        if not track:
            want_planner.trail.clear()
        want = composed(want_planner, wall, len(wall), free, 0.0, 0.0, 0.0, None)
        got = planner._safe_move(wall, len(wall), free, 0.0, 0.0, 0.0, None)
        assert got == want
        if track:
            assert got[0] < 0 and got[1] < 0  # backing up
        else:
            assert not (got[0] < 0 and got[1] < 0)
