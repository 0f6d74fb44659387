"""The package's one angle wrap: its range, its exactness and its agreement for numbers and arrays."""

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
    assert -math.pi <= w <= math.pi
    turns = (a - w) / (2.0 * math.pi)
    assert abs(turns - round(turns)) < 1e-6


@given(st.floats(min_value=-3.14159, max_value=3.14159))
def test_an_angle_in_range_keeps_every_bit(a):
    # the folding of the old modulo form, (a + pi) % 2 pi - pi, lost the last bits of small angles
    assert wrap_angle(a) == a
    assert wrap_angle(np.array([a]))[0] == a


def test_small_differences_are_exact():
    assert wrap_angle(1e-20) == 1e-20
    assert wrap_angle(np.array([1e-20, -3e-17]))[1] == -3e-17


def test_the_seam_is_symmetric():
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == -math.pi
    assert abs(wrap_angle(3.0 * math.pi)) == pytest.approx(math.pi)


@given(st.lists(angles, min_size=1, max_size=20))
def test_arrays_agree_with_numbers(values):
    a = np.array(values)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(np.abs(w) <= math.pi + 1e-9)
    for x, y in zip(values, w):
        assert abs(math.remainder(float(y) - wrap_angle(x), 2.0 * math.pi)) < 1e-9


def test_a_zero_dimensional_array_gives_a_number():
    assert type(wrap_angle(np.float64(7.0))) is float
