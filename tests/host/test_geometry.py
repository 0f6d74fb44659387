"""The package's one angle wrap: its range [-pi, pi), its exactness, its agreement for numbers and
arrays, and its agreement with the two forms it replaced."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from curlnav.geometry import wrap_angle

angles = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(angles)
def test_a_number_is_folded_into_minus_pi_to_pi_by_a_whole_number_of_turns(a):
    w = wrap_angle(a)
    assert type(w) is float
    assert -math.pi <= w < math.pi
    turns = (a - w) / (2.0 * math.pi)
    assert abs(turns - round(turns)) < 1e-6


@given(st.floats(min_value=-math.pi, max_value=math.pi, exclude_max=True))
def test_an_angle_in_range_keeps_every_bit(a):
    # the folding of the old modulo form, (a + pi) % 2 pi - pi, lost the last bits of small angles
    assert wrap_angle(a) == a
    assert wrap_angle(np.array([a]))[0] == a


def test_small_differences_are_exact():
    assert wrap_angle(1e-20) == 1e-20
    assert wrap_angle(np.array([1e-20, -3e-17]))[1] == -3e-17


@pytest.mark.parametrize("a", [math.pi, -math.pi, 3.0 * math.pi, -3.0 * math.pi, 5.0 * math.pi])
def test_the_seam_is_on_one_side_only(a):
    # [-pi, pi): +pi and -pi are one heading, and it has one representative, -pi
    assert wrap_angle(a) == -math.pi
    assert wrap_angle(np.float64(a)) == -math.pi
    assert wrap_angle(np.array([a, a]))[1] == -math.pi


def test_the_array_path_stays_inside_where_its_rounding_would_step_out():
    # odd multiples of pi where a - 2 pi round(a / 2 pi) lands on or a hair beyond +-pi
    a = np.array([-210.48670779051614, -160.22122533307945, -279.6017461694916, -141.3716694115407])
    w = wrap_angle(a)
    assert np.all((w >= -math.pi) & (w < math.pi))
    for x, y in zip(a, w):  # the same heading as the exact number path
        assert abs(math.remainder(float(y) - wrap_angle(float(x)), 2.0 * math.pi)) < 1e-12


@given(st.lists(angles, min_size=1, max_size=20))
def test_arrays_agree_with_numbers(values):
    a = np.array(values)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all((w >= -math.pi) & (w < math.pi))
    for x, y in zip(values, w):
        assert abs(math.remainder(float(y) - wrap_angle(x), 2.0 * math.pi)) < 1e-9


@given(angles)
def test_the_replaced_forms_give_the_same_heading(a):
    # the modulo form (estimation, planners) and the plain IEEE remainder (twin, steering) it
    # replaced: the same heading to within their rounding, the same value off the seam
    tol = 8.0 * math.ulp(abs(a) + 2.0 * math.pi)
    for old in ((a + math.pi) % (2.0 * math.pi) - math.pi, math.remainder(a, 2.0 * math.pi)):
        assert abs(math.remainder(wrap_angle(a) - old, 2.0 * math.pi)) <= tol
        if abs(old) < math.pi - tol:
            assert abs(wrap_angle(a) - old) <= tol


def test_a_zero_dimensional_array_gives_a_number():
    assert type(wrap_angle(np.float64(7.0))) is float
