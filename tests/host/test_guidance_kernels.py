"""Tests of the compiled guidance step (curlnav.guidance.kernels.step) against a straightforward
numpy version of the same step, on random scenes, empty arrays and edge cases, and of
CurlGuidance.step's two ways in (the usual arrays in one call, anything else checked and
converted first). (Agreement of the whole step with the per-hit loop is in test_guidance.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.guidance import DENSE, SPARSE, CurlGuidance, GuidanceConfig
from curlnav.guidance import kernels as K

CFG = GuidanceConfig(h0=1.0, s0=0.5)
# The field of the kernel (math.exp, a loop summed in hit order) against numpy's (vectorised
# exp, pairwise sums): the same terms, rounded differently.
REL, ABS = 1e-12, 1e-13


def params(cfg: GuidanceConfig) -> np.ndarray:
    return CurlGuidance(cfg)._params


def reference(hard, soft, position, velocity, target, heading, sparse, sign, cfg):
    """The step in numpy, written from docs/algorithm.md: (dense, sign, field, theta, D)."""
    pts = np.concatenate((hard, soft))
    k = np.concatenate((np.full(len(hard), cfg.h0), np.full(len(soft), cfg.s0)))
    r0 = np.asarray(position, dtype=float)
    u = np.asarray(target, dtype=float) - r0
    distance = float(np.hypot(*u))
    t = u / distance if distance > 0 else np.array([math.cos(heading), math.sin(heading)])
    field = cfg.t0 * t if distance > 0 else np.zeros(2)
    v = np.asarray(velocity, dtype=float)
    m = v if math.hypot(*v) >= cfg.standstill_speed else np.array([math.cos(heading), math.sin(heading)])
    d = pts - r0
    along = d @ t
    side = d[:, 1] * t[0] - d[:, 0] * t[1]
    ahead = d @ m > 0
    fade = np.exp(-(d**2).sum(axis=1) / cfg.sigma2_effective)
    dense = not sparse
    if len(pts):
        width = cfg.pass_width_effective if sparse else cfg.exit_width
        gap = reference_gap(d, along, side, distance / 2, width)
        if sparse and gap < cfg.pass_width_effective:
            dense = True
            strength = k * np.hypot(d[:, 0], d[:, 1]) * fade * ahead
            vote = np.sum(np.where(np.signbit(side), -strength, strength))
            if abs(vote) > 1e-9 * strength.sum():
                sign = 1.0 if vote > 0 else -1.0
            else:
                sign = -1.0 if t[0] * m[1] - t[1] * m[0] > 0 else 1.0
        elif not sparse and gap > cfg.exit_width:
            dense, sign = False, 0.0
    elif dense:
        dense, sign = False, 0.0
    factors = ahead * (sign if dense else np.where(np.signbit(side), -1.0, 1.0))
    w = k * factors * fade
    field = field + np.array([np.sum(w * d[:, 1]), -np.sum(w * d[:, 0])])
    theta = math.atan2(field[1], field[0]) if field.any() else math.nan
    return dense, sign, field, theta, factors


def reference_gap(d, along, side, half, width):
    """The passage width: the least distance from the nearest hit on one side of the line (of
    those between robot and target) to a hit of that band on the other side within `width`."""
    band = np.abs(along - half) <= half
    left, right = band & ~np.signbit(side), band & np.signbit(side)
    if not left.any() or not right.any():
        return math.inf
    il = np.flatnonzero(left)[np.argmin(side[left])]
    ir = np.flatnonzero(right)[np.argmax(side[right])]
    if side[il] > width or side[ir] < -width:
        return math.inf
    near = band & (np.abs(side) <= width)
    gaps = [np.hypot(*(d[near & right] - d[il]).T), np.hypot(*(d[near & left] - d[ir]).T)]
    return float(np.concatenate(gaps).min())


def near_tie(hard, soft, position, velocity, target, heading, cfg) -> bool:
    """A hit within rounding of the line, of abeam or of a band's edge, where the two ways of
    computing may round it to either side."""
    pts = np.concatenate((hard, soft)) - np.asarray(position)
    u = np.asarray(target, dtype=float) - np.asarray(position)
    dist = float(np.hypot(*u))
    t = u / dist if dist > 0 else np.array([math.cos(heading), math.sin(heading)])
    v = np.asarray(velocity, dtype=float)
    m = v if math.hypot(*v) >= cfg.standstill_speed else np.array([math.cos(heading), math.sin(heading)])
    side = pts[:, 1] * t[0] - pts[:, 0] * t[1]
    along = pts @ t
    close = [np.abs(side), np.abs(pts @ m), np.abs(along), np.abs(along - dist)]
    for w in (cfg.pass_width_effective, cfg.exit_width):
        close.append(np.abs(np.abs(side) - w))
        if len(pts):  # a passage within rounding of a switching width
            close.append(np.array([abs(reference_gap(pts, along, side, dist / 2, w) - w)]))
    return bool(len(pts)) and min(float(c.min()) for c in close) < 1e-9


def run(hard, soft, position=(0.2, -0.1), velocity=(0.5, 0.1), target=(6.0, 1.0), heading=0.3, sparse=True,
        sign=0.0, cfg=CFG):  # fmt: skip
    return K.step(
        np.ascontiguousarray(hard, dtype=float).reshape(-1, 2),
        np.ascontiguousarray(soft, dtype=float).reshape(-1, 2),
        np.array(position, dtype=float),
        np.array(velocity, dtype=float),
        np.array(target, dtype=float),
        float(heading),
        sparse,
        float(sign),
        params(cfg),
    )


def assert_matches(out, ref, n):
    status, dense, sign, field, theta, d_hard, d_soft = out
    r_dense, r_sign, r_field, r_theta, r_factors = ref
    assert status == K.OK
    assert (dense, sign) == (r_dense, r_sign)
    assert d_hard.tolist() == r_factors[:n].tolist() and d_soft.tolist() == r_factors[n:].tolist()
    assert field == pytest.approx(r_field, rel=REL, abs=ABS)
    if math.isnan(r_theta):
        assert math.isnan(theta)
    else:
        assert math.remainder(theta - r_theta, math.tau) == pytest.approx(0.0, abs=1e-9)


def hits(max_size: int, lo: float = -8.0, hi: float = 8.0):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=st.floats(lo, hi)))


@settings(max_examples=200, deadline=None)
@given(
    hard=hits(60),
    soft=hits(8),
    velocity=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
    target=st.tuples(st.floats(-15, 15), st.floats(-15, 15)),
    heading=st.floats(-4, 4),
    state=st.sampled_from([(True, 0.0), (False, 1.0), (False, -1.0)]),
    weights=st.sampled_from([(1.0, 1.0), (1.0, 0.5), (2.0, 0.0)]),
)
def test_the_kernel_matches_the_numpy_step(hard, soft, velocity, target, heading, state, weights):
    cfg = GuidanceConfig(h0=weights[0], s0=weights[1])
    position = (0.2, -0.1)
    assume(not near_tie(hard, soft, position, velocity, target, heading, cfg))
    ref = reference(hard, soft, position, velocity, target, heading, *state, cfg)
    out = run(hard, soft, position, velocity, target, heading, *state, cfg=cfg)
    assert_matches(out, ref, len(hard))


@pytest.mark.parametrize("n, m", [(0, 0), (5, 0), (0, 4), (3, 2)])
@pytest.mark.parametrize("sparse, sign", [(True, 0.0), (False, 1.0), (False, -1.0)])
def test_empty_and_one_kind_of_hits(n, m, sparse, sign):
    rng = np.random.default_rng(n * 10 + m)
    hard, soft = rng.uniform(-4, 4, (n, 2)), rng.uniform(-4, 4, (m, 2))
    out = run(hard, soft, sparse=sparse, sign=sign)
    assert out[5].shape == (n,) and out[6].shape == (m,)
    ref = reference(hard, soft, (0.2, -0.1), (0.5, 0.1), (6.0, 1.0), 0.3, sparse, sign, CFG)
    assert_matches(out, ref, n)
    if n + m == 0:  # no hits: the line is open, and the field is T alone
        assert (out[1], out[2]) == (False, 0.0)


def test_a_dense_line_of_hits_across_the_way_and_its_first_sign():
    wall = np.array([(3.0, y) for y in np.arange(-3.0, 3.01, 0.25)])
    out = run(wall, np.empty((0, 2)), position=(0.0, 0.0), velocity=(1.0, -0.2), target=(8.0, 0.0), heading=0.0)
    ref = reference(wall, np.empty((0, 2)), (0.0, 0.0), (1.0, -0.2), (8.0, 0.0), 0.0, True, 0.0, CFG)
    assert out[1] and ref[0]  # dense
    assert_matches(out, ref, len(wall))


def test_zero_field_gives_nan_direction_and_standing_still_looks_along_the_heading():
    # on the target, nothing in front of the heading (standing still): G = 0
    out = run([(-1.0, 0.0)], [], position=(2.0, 3.0), velocity=(0.0, 0.0), target=(2.0, 3.0), heading=0.0)
    assert out[0] == K.OK and out[3].tolist() == [0.0, 0.0] and math.isnan(out[4])
    assert out[5].tolist() == [0.0]
    # the same hit with the robot standing still facing it: in front
    out = run([(1.0, 3.5)], [], position=(2.0, 3.0), velocity=(0.0, 0.0), target=(2.0, 3.0), heading=math.pi)
    assert out[5].tolist() == [-1.0] and math.isfinite(out[4])  # right of the heading: -1


def test_signed_zero_sides_count_as_their_sign():
    # on the line itself: +0 is a left hit (D = +1), -0 a right one (D = -1); the first is beyond
    # the target, so the two are no passage (sparse)
    out = run([(12.0, 0.0), (2.0, -0.0)], [], position=(0.0, 0.0), velocity=(1.0, 0.0), target=(10.0, 0.0), heading=0)
    assert not out[1] and out[5].tolist() == [1.0, -1.0]


@pytest.mark.parametrize(
    "change",
    [
        {"hard": [(1.0, math.nan)]},
        {"soft": [(math.inf, 0.0)]},
        {"hard": [(1e200, 0.0)]},  # finite, but its square overflows
        {"position": (math.nan, 0.0)},
        {"velocity": (0.0, -math.inf)},
        {"target": (math.inf, 0.0)},
        {"heading": math.nan},
    ],
)
def test_inputs_that_are_not_finite_are_unusual(change):
    args = dict(hard=[(1.0, 1.0)], soft=[(2.0, 0.5)]) | change
    assert run(**args)[0] == K.UNUSUAL


def test_other_shapes_are_unusual_and_nothing_is_read_beyond_them():
    p = params(CFG)
    xy, v, hits = np.zeros(2), np.array([1.0, 0.0]), np.ones((2, 2))
    for bad in (
        (np.ones((2, 3)), hits, xy, v, v),
        (hits, np.ones((1, 1)), xy, v, v),
        (hits, hits, np.zeros(3), v, v),
        (hits, hits, xy, np.zeros(1), v),
        (hits, hits, xy, v, np.zeros(0)),
    ):
        assert K.step(*bad, 0.0, True, 0.0, p)[0] == K.UNUSUAL
    assert K.step(hits, hits, xy, v, v, 0.0, True, 0.0, p[:5])[0] == K.UNUSUAL


def test_a_field_that_overflows_is_reported_with_the_mode():
    # finite, but the distance to the target overflows: T is NaN
    out = run([], [], position=(-1e308, 0.0), target=(1e308, 0.0), sparse=False, sign=1.0)
    assert out[0] == K.OVERFLOW and (out[1], out[2]) == (False, 0.0)  # no hits: back to sparse
    # a hit whose square overflows is found before that
    assert run([(1e300, 0.0)], [], position=(-1e308, 0.0), target=(1e308, 0.0))[0] == K.UNUSUAL


def test_exp_is_zero_below_the_cut():
    assert math.exp(K._EXP_ZERO) == 0.0 and math.exp(K._EXP_ZERO + 1.0) > 0.0  # the C library's
    assert K._fade(0.0, math.sqrt(-K._EXP_ZERO), -1.0) == 0.0
    x = math.sqrt(744.0)
    assert K._fade(x, 0.0, -1.0) == math.exp(-744.0) > 0.0  # a subnormal, still computed


def test_the_kernel_takes_only_the_types_it_was_compiled_for():
    K.ensure_ready()
    xy, hits = np.zeros(2), np.ones((2, 2))
    p = params(CFG)
    with pytest.raises(TypeError):
        K.step([(1.0, 1.0)], hits, xy, xy, xy, 0.0, True, 0.0, p)
    with pytest.raises(TypeError):
        K.step(hits.astype(np.float32), hits, xy, xy, xy, 0.0, True, 0.0, p)
    read_only = hits.copy()
    read_only.setflags(write=False)
    with pytest.raises(TypeError):
        K.step(read_only, hits, xy, xy, xy, 0.0, True, 0.0, p)
    assert len(K.step.signatures) == 1


def test_ensure_ready_compiles_once():
    first = K.ensure_ready()
    assert first >= 0.0 and K.ensure_ready() == first
    assert all(len(f.signatures) >= 1 for f in K.dispatchers())


# --- CurlGuidance.step: the usual arrays and everything else give one result ----------------


def as_given(a, how: str):
    if how == "list":
        return [tuple(r) for r in np.asarray(a).tolist()] if np.ndim(a) == 2 else list(np.asarray(a).tolist())
    if how == "read-only":
        b = np.array(a, dtype=float)
        b.setflags(write=False)
        return b
    if how == "fortran":
        return np.asfortranarray(np.asarray(a, dtype=float))
    if how == "float32":
        return np.asarray(a, dtype=np.float32).astype(np.float64).astype(np.float32)
    return np.array(a, dtype=float)


@pytest.mark.parametrize("how", ["list", "read-only", "fortran", "float32"])
def test_other_input_types_give_the_result_of_the_usual_arrays(how):
    rng = np.random.default_rng(11)
    hard = rng.uniform(-4, 4, (40, 2)).astype(np.float32).astype(float)  # exact in float32 too
    soft = rng.uniform(-4, 4, (5, 2)).astype(np.float32).astype(float)
    state = dict(position=(0.25, -0.5), heading=0.25, velocity=(0.5, 0.125), target=(6.0, 1.0))
    usual, other = CurlGuidance(CFG), CurlGuidance(CFG)
    for _ in range(3):
        a = usual.step(
            np.array(state["position"]), state["heading"], np.array(state["velocity"]), np.array(state["target"]),
            hard, soft,
        )  # fmt: skip
        b = other.step(
            as_given(state["position"], how), state["heading"], as_given(state["velocity"], how),
            as_given(state["target"], how), as_given(hard, how), as_given(soft, how),
        )  # fmt: skip
        assert (a.mode, a.mode_switched, a.theta_target) == (b.mode, b.mode_switched, b.theta_target)
        assert a.field.tolist() == b.field.tolist()
        assert a.d_hard.tolist() == b.d_hard.tolist() and a.d_soft.tolist() == b.d_soft.tolist()
        hard = hard[::-1].copy()
    # arrays the kernel refuses send this caller's later steps straight to the checked path
    assert other._usual_types == (how == "list") and usual._usual_types


def test_a_refused_step_keeps_the_usual_path():
    guide = CurlGuidance()
    xy, hits = np.zeros(2), np.ones((3, 2))
    with pytest.raises(ValueError, match="heading must be a number"):
        guide.step(xy, "north", xy, np.array([5.0, 0.0]), hits)
    with pytest.raises(ValueError, match=r"hard_hits\[0\] .* is not finite"):
        guide.step(xy, 0.0, xy, np.array([5.0, 0.0]), np.array([(np.nan, 0.0)]))
    assert guide._usual_types


def test_a_result_depends_only_on_the_inputs_and_the_state():
    rng = np.random.default_rng(5)
    reused = CurlGuidance(CFG)
    for count in (10, 3000, 5, 1500, 0, 9000):
        hard = rng.uniform(-4, 4, (count, 2))
        soft = rng.uniform(-4, 4, (count // 3, 2))
        fresh = CurlGuidance(CFG)
        fresh.mode, fresh.dense_sign = reused.mode, reused.dense_sign
        a = reused.step((0.0, 0.0), 0.2, (0.5, 0.1), (8.0, 1.0), hard, soft)
        b = fresh.step((0.0, 0.0), 0.2, (0.5, 0.1), (8.0, 1.0), hard, soft)
        assert a.mode == b.mode and a.field.tolist() == b.field.tolist()
        assert a.d_hard.tolist() == b.d_hard.tolist() and a.d_soft.tolist() == b.d_soft.tolist()


def test_the_state_is_the_kernels_decision():
    guide = CurlGuidance()
    r = guide.step(np.zeros(2), 0.0, np.array([1.0, 0.0]), np.array([10.0, 0.0]), np.array([(5.0, 1.0), (5.0, -1.0)]))
    assert r.mode == DENSE == guide.mode and r.mode_switched and guide.dense_sign == 1.0
    r = guide.step(np.zeros(2), 0.0, np.array([1.0, 0.0]), np.array([10.0, 0.0]), np.empty((0, 2)))
    assert r.mode == SPARSE == guide.mode and guide.dense_sign == 0.0
