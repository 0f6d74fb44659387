"""Tests of curlnav.steering: the wrapped misalignment and the paper's four piecewise motor
multipliers, their hand values, range, direction of turn and continuity at every breakpoint."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from curlnav.steering import misalignment, wheel_multipliers

PI = math.pi


@pytest.mark.parametrize(
    "theta_target, heading, expected",
    [
        (0.5, 0.2, 0.3),
        (PI - 0.1, -PI + 0.1, -0.2),  # the short way across the +-pi seam
        (-PI + 0.1, PI - 0.1, 0.2),
        (0.0, 2 * PI, 0.0),
        (7.0, 0.0, 7.0 - 2 * PI),
        (-3 * PI / 2, 0.0, PI / 2),
    ],
)
def test_misalignment_is_wrapped(theta_target, heading, expected):
    assert misalignment(theta_target, heading) == pytest.approx(expected, abs=1e-12)


@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))
def test_misalignment_is_in_range_and_equivalent(theta_target, heading):
    d = misalignment(theta_target, heading)
    assert -PI <= d <= PI
    assert math.cos(d) == pytest.approx(math.cos(theta_target - heading), abs=1e-8)
    assert math.sin(d) == pytest.approx(math.sin(theta_target - heading), abs=1e-8)


@pytest.mark.parametrize(
    "delta, left, right",
    [
        (0.0, 1.0, 1.0),  # aligned: straight on
        (PI / 4, 0.0, 1.0),  # target to the left: the left wheel slows to a stop
        (-PI / 4, 1.0, 0.0),
        (PI / 8, 0.5, 1.0),
        (-PI / 8, 1.0, 0.5),
        (PI / 2, -1.0, 1.0),  # spin in place
        (-PI / 2, 1.0, -1.0),
        (3 * PI / 4, -1.0, 0.0),  # 2 - (3pi/4 - pi/4)/(pi/4) = 0
        (-3 * PI / 4, 0.0, -1.0),  # 2 + (-3pi/4 + pi/4)/(pi/4) = 0
        (PI, -1.0, -1.0),  # target straight behind: both wheels back
        (-PI, -1.0, -1.0),
    ],
)
def test_hand_values_of_the_four_pieces(delta, left, right):
    assert wheel_multipliers(delta) == pytest.approx((left, right), abs=1e-12)


BREAKPOINTS = (-PI / 2, 0.0, PI / 2)
SLOPE = 1.0 / (PI / 4)  # the steepest piece changes a multiplier by 1 per pi/4


@pytest.mark.parametrize("breakpoint", BREAKPOINTS)
@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-9])
def test_continuous_at_each_breakpoint(breakpoint, eps):
    below = np.array(wheel_multipliers(breakpoint - eps))
    at = np.array(wheel_multipliers(breakpoint))
    above = np.array(wheel_multipliers(breakpoint + eps))
    assert np.abs(below - at).max() <= SLOPE * eps * 1.0001 + 1e-15
    assert np.abs(above - at).max() <= SLOPE * eps * 1.0001 + 1e-15


@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-9])
def test_continuous_across_the_pi_seam(eps):
    # delta = pi and delta = -pi are the same direction: the commands must agree there too
    below = np.array(wheel_multipliers(PI - eps))
    above = np.array(wheel_multipliers(-PI + eps))
    assert np.abs(below - above).max() <= 2 * SLOPE * eps * 1.0001 + 1e-15


def test_no_jump_anywhere_on_a_fine_sweep():
    deltas = np.linspace(-PI, PI, 200_001)
    values = np.array([wheel_multipliers(d) for d in deltas.tolist()])
    step = deltas[1] - deltas[0]
    assert np.abs(np.diff(values, axis=0)).max() <= SLOPE * step * 1.0001
    assert values.min() >= -1.0 and values.max() <= 1.0


@given(st.floats(-PI, PI))
def test_turns_towards_the_target(delta):
    left, right = wheel_multipliers(delta)
    assert -1.0 <= left <= 1.0 and -1.0 <= right <= 1.0
    # omega = (V_R - V_L) / L has the sign of delta (zero only when aligned or at +-pi)
    if 1e-9 < abs(delta) < PI - 1e-9:  # (closer, the change is below rounding)
        assert math.copysign(1.0, right - left) == math.copysign(1.0, delta)
        assert right != left


def test_any_finite_delta_is_wrapped_first():
    assert wheel_multipliers(2 * PI + PI / 4) == pytest.approx(wheel_multipliers(PI / 4))
    assert wheel_multipliers(-2 * PI - PI / 8) == pytest.approx(wheel_multipliers(-PI / 8))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "left", None])
def test_bad_angles_are_refused(bad):
    with pytest.raises(ValueError, match="delta must be"):
        wheel_multipliers(bad)
    with pytest.raises(ValueError, match="theta_target must be"):
        misalignment(bad, 0.0)
    with pytest.raises(ValueError, match="heading must be"):
        misalignment(0.0, bad)
