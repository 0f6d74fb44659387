"""The planner's compiled kernels (planners/kernels.py) against straightforward numpy versions of
the same computations, on random inputs, empty arrays and edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.geometry import TWO_PI, wrap_angle
from curlnav.planners import kernels as K

coord = st.floats(-6.0, 6.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-7.0, 7.0)


def points(max_size: int = 60, elements=coord):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=elements))


FAST = settings(max_examples=60, deadline=None)


def test_warm_up_makes_every_kernel_ready():
    assert K.ensure_ready() >= 0.0
    before = K.signature_count()
    K.warm_up()  # the same types again: nothing new to compile
    assert K.signature_count() == before > 0


# -- free distance ------------------------------------------------------------------------------


def free_distance_ref(local, phi0, hw, front, half_length, reach=4.0, n=120):
    """Every (point, heading) pair: the corridor test written out."""
    phis = phi0 + (TWO_PI / n) * np.arange(n)
    free = np.full(n, reach)
    r = np.hypot(local[:, 0], local[:, 1])
    for k, phi in enumerate(phis):
        c, s = math.cos(phi), math.sin(phi)
        along = c * local[:, 0] + s * local[:, 1]
        lateral = c * local[:, 1] - s * local[:, 0]
        close = r < math.hypot(hw, half_length)
        inside = (np.abs(lateral) < hw) & (along > -half_length) & close
        # beyond the close ring a point blocks the headings within asin(hw / r) of its bearing
        far = ~close & (r < math.hypot(reach + front, hw))
        bearing = np.arctan2(local[:, 1], local[:, 0])
        off = np.abs(wrap_angle(bearing - phi))
        inside |= far & (off <= np.arcsin(np.minimum(hw / np.maximum(r, 1e-300), 1.0)))
        if inside.any():
            free[k] = min(reach, float((along[inside] - front).min()))
    return np.maximum(free, 0.0)


def free_distance_kernel(local, phi0, hw, front, half_length, reach=4.0, n=120):
    local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
    phis = phi0 + (TWO_PI / n) * np.arange(n)
    r = np.hypot(local[:, 0], local[:, 1])
    rel = np.arctan2(local[:, 1], local[:, 0]) - phi0
    half = np.arcsin(hw / np.maximum(r, hw))
    return K.free_distance(
        local, r, rel, half, math.hypot(hw, half_length), math.hypot(reach + front, hw),
        hw, front, half_length, reach, np.cos(phis), np.sin(phis),
    )  # fmt: skip


@FAST
@given(points(80), st.floats(-math.pi, math.pi))
def test_free_distance_matches_the_pairwise_test(local, phi0):
    got = free_distance_kernel(local, phi0, 0.275, 0.314, 0.254)
    want = free_distance_ref(local, phi0, 0.275, 0.314, 0.254)
    # the two differ only for a point within rounding of a corridor's edge; none of these is
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_free_distance_edges():
    empty = free_distance_kernel(np.empty((0, 2)), -math.pi, 0.275, 0.314, 0.254)
    np.testing.assert_array_equal(empty, np.full(120, 4.0))
    # a point on the robot: every heading it is beside or ahead of is blocked at 0
    on = free_distance_kernel(np.zeros((1, 2)), -math.pi, 0.275, 0.314, 0.254)
    assert on.min() == 0.0 and (on == 0.0).all()
    # one post 2 m straight ahead: the heading to it is free up to the post less the front
    ahead = free_distance_kernel(np.array([[2.0, 0.0]]), -math.pi, 0.275, 0.314, 0.254)
    assert ahead[60] == pytest.approx(2.0 - 0.314)
    assert ahead[0] == 4.0  # behind: nothing
    # a point just beyond the reach is ignored, one just inside is not
    far = free_distance_kernel(np.array([[4.4, 0.0], [-4.2, 0.0]]), -math.pi, 0.275, 0.314, 0.254)
    assert far[60] == 4.0 and far[0] == pytest.approx(4.2 - 0.314)


# -- roll-out checks -----------------------------------------------------------------------------


@FAST
@given(points(60, st.floats(-2.0, 2.0)), st.floats(0.0, 3.0))
def test_side_clearance_matches(pts, bound):
    r = np.hypot(pts[:, 0], pts[:, 1])
    near = pts[r < bound]
    du = np.maximum(np.abs(near[:, 0]) - 0.254, 0.0)
    dv = np.maximum(np.abs(near[:, 1]) - 0.215, 0.0)
    want = float(np.min(np.hypot(du, dv))) if len(near) else math.inf
    assert K.side_clearance(pts, r, bound, 0.254, 0.215) == want


# -- the mover tracker ---------------------------------------------------------------------------


def pairwise_cases():
    return st.integers(0, 400).flatmap(lambda n: arrays(np.float64, n + 1, elements=st.floats(-1e3, 1e3)))


@FAST
@given(pairwise_cases())
def test_pairwise_sum_is_numpys(a):
    assert a[0] + K.pairwise_sum(a[1:]) == np.add.reduceat(a, [0])[0]


def scan(n=90, per_beam=True, seed=0, turn=0.3):
    rng = np.random.default_rng(seed)
    angles = np.linspace(-2.0, 2.0, n)
    ranges = rng.uniform(0.3, 5.0, n)
    ranges[rng.random(n) < 0.2] = np.nan
    poses = np.column_stack([np.linspace(0.0, 0.1, n), np.linspace(0.0, 0.02, n), np.linspace(0.0, turn, n)])
    return angles, ranges, poses if per_beam else poses[n // 2]


def on_free_space_ref(hits, angles, ranges, poses, free_margin=0.12, range_max=5.5, side_max=12):
    """Each hit against every beam, by brute force: the beam nearest its bearing from that
    beam's own start must return from beyond it, and so must the beams within free_margin."""
    n = len(angles)
    res = (angles[-1] - angles[0]) / (n - 1)
    poses = np.broadcast_to(poses, (n, 3))
    far = np.where(np.isfinite(ranges), ranges, np.inf)
    out = np.zeros(len(hits), dtype=bool)
    for i, (hx, hy) in enumerate(hits):
        # the beam pointing nearest the hit: found from the middle's start, then its own
        # (outside the scan after the first look: from the last beam's start)
        x, y = poses[n // 2, 0], poses[n // 2, 1]
        for look in range(2):
            bearing = math.atan2(hy - y, hx - x)
            err = np.abs(wrap_angle(poses[:, 2] + angles - bearing))
            j = int(np.argmin(err))
            outside = j in (0, n - 1) and err[j] > 0.5 * res  # beyond either end
            x, y = poses[n - 1 if outside else j, :2]
        if outside:
            continue
        r = math.hypot(hx - x, hy - y)
        if not (r + free_margin < range_max and far[j] > r + free_margin):
            continue
        side = min(max(math.ceil(math.atan2(free_margin, r) / res), 1), side_max)
        ok = True
        for o in range(-side, side + 1):
            b = j + o
            if not 0 <= b < n:
                ok = False
                break
            if not far[b] > math.hypot(hx - poses[b, 0], hy - poses[b, 1]) + free_margin:
                ok = False
                break
        out[i] = ok
    return out


@pytest.mark.parametrize("per_beam", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_on_free_space_matches_the_brute_force(per_beam, seed):
    from curlnav.planners.tracking import MoverTracker

    angles, ranges, poses = scan(per_beam=per_beam, seed=seed)
    tracker = MoverTracker()
    tracker.update(0.0, poses, angles, ranges, np.empty((0, 2)), 5.5)
    old = tracker.newest_slot()
    assert tracker._imeta[old, K.SLOT_PER_BEAM] == per_beam
    rng = np.random.default_rng(100 + seed)
    hits = rng.uniform(-4.0, 4.0, (300, 2))
    got = tracker._on_free_space(hits, old)
    want = on_free_space_ref(hits, angles, ranges, poses)
    assert got.any() and not got.all()
    # a hit within rounding of the middle between two beams may take either: none here is
    np.testing.assert_array_equal(got, want)
    assert len(tracker._on_free_space(np.empty((0, 2)), old)) == 0


# -- the local map -------------------------------------------------------------------------------


@FAST
@given(points(200, st.floats(-1.0, 1.0)), st.integers(-3, 3), st.integers(-3, 3))
def test_window_points_keeps_the_first_per_cell(pts, i0, j0):
    side, scale = 16, 8.0
    scratch = np.full(side * side, -1, dtype=np.int32)
    got, got_ij = K.window_points(pts, scale, i0, j0, side, scratch)
    ij = np.floor(pts * scale).astype(np.int64) - (i0, j0)
    ok = ((ij >= 0) & (ij < side)).all(axis=1)
    key = ij[:, 0] * side + ij[:, 1]
    idx = np.flatnonzero(ok)
    _, first = np.unique(key[idx], return_index=True)  # np.unique: the first of each, keys in order
    np.testing.assert_array_equal(got, pts[idx[first]])
    np.testing.assert_array_equal(got_ij, ij[idx[first]])
    assert got.shape == (len(first), 2) and got_ij.dtype == np.int64
    assert (scratch == -1).all()  # the scratch is left as it was found


@FAST
@given(points(150, st.floats(0.0, 1.6)))
def test_closed_cells_match_the_exact_test(pts):
    """Every cell whose centre is within reach of a point is closed, and no other."""
    from curlnav.planners.localmap import LocalMap

    lmap = LocalMap(cell=0.05, size=32, memory_s=10.0, radius=0.1)
    lmap.update(0.0, None, pts)
    got = lmap.closed(0.0, np.array([0.8, 0.8, 0.0]))
    n, c = lmap.size, lmap.cell
    centres = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), axis=-1) + lmap.origin + 0.5) * c
    # the points the map keeps: one per 2.5 cm cell (the newest), those inside the window
    kept = lmap.points
    want = np.zeros((n, n), dtype=bool)
    for p in kept:
        want |= np.hypot(*(centres - p).transpose(2, 0, 1)) < lmap.reach
    # the inner offsets close by the cell, not the point: the same cells up to rounding at the
    # ring's edge, where the exact test decides; compare away from it
    d = np.full((n, n), np.inf)
    for p in kept:
        d = np.minimum(d, np.hypot(*(centres - p).transpose(2, 0, 1)))
    sure = np.abs(d - lmap.reach) > 1e-9
    np.testing.assert_array_equal(got[sure], want[sure])
    assert got.shape == (n, n)
