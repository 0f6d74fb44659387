"""Tests of the guidance's compiled loops (curlnav.guidance.kernels): they fill only the first N
rows of buffers that may be longer, and the step's reused buffers grow with the hit count
without changing a result. (Agreement of the whole step with the per-hit loop is in
test_guidance.py.)"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from curlnav.guidance import CurlGuidance, GuidanceConfig
from curlnav.guidance import kernels as K


def buffers(n: int):
    return (np.full((n, 2), np.nan), np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, bool))


def look(pts, extra: int, x0=0.2, y0=-0.1, heading=0.3, k_fall=-1 / 0.4):
    tx, ty = math.cos(heading), math.sin(heading)
    bufs = buffers(len(pts) + extra)
    out = K.look(pts, x0, y0, tx, ty, 1.0, 0.2, k_fall, *bufs)
    return out, bufs


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 80), st.integers(0, 40), st.integers(0, 2**31))
def test_look_fills_the_first_rows_and_finds_the_nearest_on_each_side(n, extra, seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-3, 3, (n, 2))
    if n > 3:
        pts[1] = pts[0]  # a tie: the first of the two is the nearest
    (finite, i_left, i_right), (d, exponent, along, side, ahead) = look(pts, extra)
    (_, l2, r2), (d2, e2, a2, s2, h2) = look(pts, 0)
    assert finite and (i_left, i_right) == (l2, r2)
    for long, exact in ((d, d2), (exponent, e2), (along, a2), (side, s2), (ahead, h2)):
        assert np.array_equal(long[:n], exact)
    assert np.isnan(d[n:]).all() and np.isnan(side[n:]).all()  # the rest untouched
    tx, ty = math.cos(0.3), math.sin(0.3)
    rx, ry = pts[:, 0] - 0.2, pts[:, 1] + 0.1
    assert np.allclose(side[:n], ry * tx - rx * ty) and np.allclose(along[:n], rx * tx + ry * ty)
    assert np.array_equal(ahead[:n], rx * 1.0 + ry * 0.2 > 0.0)
    left = np.flatnonzero(~np.signbit(side[:n]))
    right = np.flatnonzero(np.signbit(side[:n]))
    assert i_left == (left[np.argmin(side[left])] if len(left) else -1)
    assert i_right == (right[np.argmax(side[right])] if len(right) else -1)


def test_look_reports_a_coordinate_that_is_not_finite():
    pts = np.array([[1.0, 0.0], [np.nan, 0.0], [2.0, 1.0]])
    assert not look(pts, 0)[0][0]
    assert not look(np.array([[1e200, 0.0]]), 0)[0][0]  # finite, but its square overflows


def test_signed_zero_sides_count_as_their_sign():
    # on the line itself: +0 is a left hit, -0 a right one (as the D factors' copysign has it)
    bufs = buffers(2)
    pts = np.array([[1.0, 0.0], [2.0, -0.0]])
    _, i_left, i_right = K.look(pts, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, *bufs)
    assert (i_left, i_right) == (0, 1) and math.copysign(1.0, bufs[3][1]) < 0


def test_the_step_buffers_grow_without_changing_a_result():
    rng = np.random.default_rng(5)
    reused = CurlGuidance(GuidanceConfig(h0=1.0, s0=0.5))
    for count in (10, 3000, 5, 1500, 0, 9000):
        hard = rng.uniform(-4, 4, (count, 2))
        soft = rng.uniform(-4, 4, (count // 3, 2))
        fresh = CurlGuidance(GuidanceConfig(h0=1.0, s0=0.5))
        fresh.mode, fresh.dense_sign = reused.mode, reused.dense_sign
        a = reused.step((0.0, 0.0), 0.2, (0.5, 0.1), (8.0, 1.0), hard, soft)
        b = fresh.step((0.0, 0.0), 0.2, (0.5, 0.1), (8.0, 1.0), hard, soft)
        assert a.mode == b.mode and a.field.tolist() == b.field.tolist()
        assert a.d_hard.tolist() == b.d_hard.tolist() and a.d_soft.tolist() == b.d_soft.tolist()
    assert reused._work.capacity >= 9000 + 3000


def test_ensure_ready_compiles_once():
    first = K.ensure_ready()
    assert first >= 0.0 and K.ensure_ready() == first
    assert all(len(f.signatures) >= 1 for f in K.dispatchers())
