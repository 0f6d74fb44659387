"""The curlnav planner's dense field in one kernel call (planners/kernels.py's dense_field,
CurlnavPlanner._dense_field) against a straightforward numpy version, on random inputs, empty
arrays and edge cases, and the planner's conversion of inputs of other types."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.planners import Observation, make_planner
from curlnav.planners import kernels as K

HALF_W, T0, H0, S0, SIGMA2 = 0.275, 0.01, 1.0, 0.5, 0.2


def points(max_size: int, elements=st.floats(-20.0, 20.0)):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=elements))


def dense_field_ref(hard, soft, pose, velocity, goal, rotation, half_w=HALF_W, t0=T0, h0=H0, s0=S0, sigma2=SIGMA2):
    """T + the hard and the soft hits' sums (numpy's exp and sums), and the D factors."""
    r0 = np.asarray(pose[:2], dtype=float)
    m = np.asarray(velocity, dtype=float)
    if math.hypot(*m) < 1e-3:
        m = np.array([math.cos(pose[2]), math.sin(pose[2])])
    u = np.asarray(goal, dtype=float) - r0
    norm = math.hypot(*u)
    field = t0 * u / norm if norm > 0 else np.zeros(2)
    factors = []
    for pts, k in ((hard, h0), (soft, s0)):
        rel = pts - r0
        ahead = rel @ m > 0
        lateral = (m[0] * rel[:, 1] - m[1] * rel[:, 0]) / math.hypot(*m)
        d = np.where(rotation * lateral < -half_w, -rotation, rotation) * ahead
        r2 = (rel**2).sum(axis=1)
        near = r2 < 36.0 * sigma2
        w = k * d[near] * np.exp(-r2[near] / sigma2)
        field = field + np.array([np.sum(w * rel[near, 1]), -np.sum(w * rel[near, 0])])
        factors.append(d)
    return field, factors[0], factors[1]


def kernel(hard, soft, pose, velocity, goal, rotation):
    return K.dense_field(
        hard, soft, np.asarray(pose, dtype=float), np.asarray(velocity, dtype=float), np.asarray(goal, dtype=float),
        rotation, HALF_W, T0, H0, S0, SIGMA2,
    )  # fmt: skip


@settings(max_examples=80, deadline=None)
@given(
    points(80),
    points(6),
    st.sampled_from([1.0, -1.0]),
    st.floats(-7.0, 7.0),
    st.floats(0.0, 3.0),
    st.tuples(st.floats(-10, 10), st.floats(-10, 10)),
)
def test_dense_field_matches(hard, soft, rotation, heading, speed, goal):
    pose = (0.3, -0.2, heading)
    velocity = (speed * math.cos(heading + 0.1), speed * math.sin(heading + 0.1))
    field, d_hard, d_soft = kernel(hard, soft, pose, velocity, goal, rotation)
    ref, r_hard, r_soft = dense_field_ref(hard, soft, pose, velocity, goal, rotation)
    np.testing.assert_array_equal(d_hard, r_hard)
    np.testing.assert_array_equal(d_soft, r_soft)
    assert field == pytest.approx(ref, rel=1e-12, abs=1e-13)


def test_empty_hits_give_the_target_field_and_no_factors():
    empty = np.empty((0, 2))
    field, d_hard, d_soft = kernel(empty, empty, (1.0, 1.0, 0.0), (0.5, 0.0), (4.0, 5.0), 1.0)
    assert field.tolist() == [T0 * 3 / 5, T0 * 4 / 5] and d_hard.shape == d_soft.shape == (0,)
    field, _, _ = kernel(empty, empty, (4.0, 5.0, 0.0), (0.5, 0.0), (4.0, 5.0), 1.0)  # on the goal
    assert field.tolist() == [0.0, 0.0]


def test_standing_still_uses_the_heading_and_far_or_behind_hits_add_nothing():
    empty = np.empty((0, 2))
    # facing -x, standing still: (-1, 0.2) is in front, (1, 0) behind
    hard = np.array([(-1.0, 0.2), (1.0, 0.0), (-30.0, 0.0)])
    field, d_hard, _ = kernel(hard, empty, (0.0, 0.0, math.pi), (0.0, 0.0), (0.0, 0.0), 1.0)
    assert d_hard.tolist() == [1.0, 0.0, 1.0]
    e = math.exp(-1.04 / SIGMA2)
    assert field == pytest.approx([H0 * 0.2 * e, H0 * 1.0 * e], rel=1e-12)  # the far one is cut


def test_bad_shapes_are_refused_by_the_kernel():
    hits = np.ones((2, 2))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        kernel(np.ones((2, 1)), hits, (0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0), 1.0)
    with pytest.raises(ValueError, match="too short"):
        kernel(hits, hits, (0.0, 0.0), (1.0, 0.0), (1.0, 0.0), 1.0)


def observation(hard, soft, how: str) -> Observation:
    def given(a):
        if how == "list":
            return np.asarray(a).tolist()
        b = np.array(a, dtype=float)
        if how == "read-only":
            b.setflags(write=False)
        return b

    return Observation(
        time=12.5, pose=given([0.5, -0.25, 0.3]), velocity=given([0.4, 0.1]), goal=given([6.0, 1.0]),
        angles=np.zeros(0), ranges=np.zeros(0), hits=given(hard), soft=given(soft),
    )  # fmt: skip


@pytest.mark.parametrize("how", ["list", "read-only"])
def test_the_planner_converts_other_input_types_to_the_same_field(how):
    planner = make_planner("curlnav")
    rng = np.random.default_rng(3)
    hard, soft = rng.uniform(-3, 3, (50, 2)), rng.uniform(-3, 3, (4, 2))
    usual = planner._dense_field(observation(hard, soft, "array"), -1.0)
    other = planner._dense_field(observation(hard, soft, how), -1.0)
    for a, b in zip(usual, other, strict=True):
        assert a.tolist() == b.tolist()
    ref = dense_field_ref(
        hard, soft, (0.5, -0.25, 0.3), (0.4, 0.1), (6.0, 1.0), -1.0, planner.half_w, planner.config.t0,
        planner.config.h0, planner.config.s0, planner.config.sigma2_effective,
    )  # fmt: skip
    assert usual[0] == pytest.approx(ref[0], rel=1e-12)
    assert usual[1].tolist() == ref[1].tolist() and usual[2].tolist() == ref[2].tolist()
    # an empty soft array of another shape, as an observation may carry one
    hits_only = planner._dense_field(observation(hard, np.empty(0), "array"), -1.0)
    assert hits_only[2].shape == (0,) and hits_only[1].tolist() == usual[1].tolist()


def test_the_kernel_is_locked_to_the_planners_types():
    make_planner("curlnav")  # warm_up: compiled, then locked
    hits = np.ones((2, 2))
    with pytest.raises(TypeError):
        K.dense_field(hits.astype(np.float32), hits, np.zeros(3), np.zeros(2), np.zeros(2), 1.0, 0.3, T0, H0, S0, 1.0)
    assert len(K.dense_field.signatures) == 1
