"""The mover tracker's compiled loops (planners/kernels.py, from the ring of kept scans on)
against the numpy code they stand for, bit for bit (the C library's atan2 where numpy's
arctan2 was: a last-bit difference would only matter for a hit exactly between two beams), on
random inputs and edge cases; and the whole `MoverTracker.update` against its numpy form on
runs with movers (coasting, a step without a scan, a clock that goes back, more scans than
are kept, one pose per scan and one per beam)."""

import math
from collections import deque

import numpy as np
import pytest
from bitwise import same_bits
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from curlnav.bench.worlds import generate
from curlnav.planners import kernels as K
from curlnav.planners.base import Shift
from curlnav.planners.tracking import SCANS, MoverTracker, Tracked, around_robot
from curlnav.sim.sensors import Lidar

TWO_PI = 2 * math.pi
KEY = 1_000_003
M = K.MAX_SIDE
FIELDS = ("fixed", "moving", "predicted", "velocities", "moving_velocity", "coasted", "coasted_velocity")


coords = st.floats(-20.0, 20.0, allow_nan=False, allow_subnormal=False)


def point_arrays(max_size=60):
    return st.integers(0, max_size).flatmap(lambda n: arrays(np.float64, (n, 2), elements=coords))


def walk(rng, n, step=0.12):
    """Hits along a scan: a random walk with jumps (segments of a few hits and gaps)."""
    steps = rng.normal(0.0, step, (n, 2))
    steps[rng.random(n) < 0.15] *= 20.0
    return np.ascontiguousarray(np.cumsum(steps, axis=0))


# --- the pieces ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "v",
    [0.0, -0.0, 1.0, -1.0, TWO_PI, -TWO_PI, np.nextafter(TWO_PI, 0), -np.nextafter(TWO_PI, 0), 7.0, -7.0,
     20.0, -20.0, 1e-300, -1e-300, 5e-324, -5e-324, math.inf, -math.inf, math.nan],
)  # fmt: skip
def test_mod_two_pi_is_pythons(v):
    got, want = K._mod_two_pi(v), v % TWO_PI
    if v == 0.0:  # -0.0 stays -0.0 (Python's gives +0.0): the same beam index either way
        assert got == 0.0
    else:
        assert same_bits(np.float64(got), np.float64(want)), (v, got, want)


@settings(max_examples=200, deadline=None)
@given(st.floats(-40.0, 40.0, allow_nan=False))
def test_mod_two_pi_matches_on_random_values(v):
    got, want = K._mod_two_pi(v), v % TWO_PI
    assert got == want or (v == 0.0 and got == 0.0)
    if v != 0.0:
        assert math.copysign(1.0, got) == math.copysign(1.0, want)


def _unique_cells(hits, cell):
    c = np.floor(hits / cell).astype(np.int64)
    return np.unique(c[:, 0] * KEY + c[:, 1])


def _near_reference(hits, old_hits, cell):
    """MoverTracker._near as it was: the 9 cells round each hit looked up among the old
    scan's."""
    cells = _unique_cells(old_hits, cell)
    if len(cells) == 0:
        return np.zeros(len(hits), dtype=bool)
    around = np.array([dx * KEY + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)
    mine = np.floor(hits / cell).astype(np.int64)
    keys = (mine[:, 0] * KEY)[:, None] + mine[:, 1][:, None] + around[None, :]
    at = np.searchsorted(cells, keys).clip(0, len(cells) - 1)
    return np.asarray((cells[at] == keys).any(axis=1))


@settings(max_examples=100, deadline=None)
@given(point_arrays(80), st.sampled_from([0.12, 0.05, 1.0]))
def test_cell_keys_are_the_sorted_distinct_cells(hits, cell):
    out = np.full(len(hits) + 2, -7, dtype=np.int64)
    m = K._cell_keys(np.ascontiguousarray(hits), cell, out)
    assert same_bits(out[:m], _unique_cells(hits, cell))


@settings(max_examples=100, deadline=None)
@given(point_arrays(50), point_arrays(50), st.integers(0, 2**31))
def test_clear_near_unmarks_the_hits_near_old_ones(hits, old_hits, seed):
    hits = np.ascontiguousarray(hits)
    rng = np.random.default_rng(seed)
    if len(old_hits) and len(hits):  # some hits right beside old ones
        pick = rng.integers(0, len(old_hits), len(hits) // 2)
        hits[: len(pick)] = old_hits[pick] + rng.normal(0.0, 0.1, (len(pick), 2))
    on_free = rng.random(len(hits)) < 0.7
    want = on_free.copy()
    want[want] = ~_near_reference(hits[want], old_hits, 0.12)
    got = on_free.copy()
    K.clear_near(hits, got, _unique_cells(old_hits, 0.12), 0.12)
    np.testing.assert_array_equal(got, want)


def segments_reference(hits, on_free, gap):
    """The tracker's segments along the scan in numpy: the runs of consecutive hits closer
    than `gap` (their starts and the end), each one's bounding-box diagonal, centre (np.add.
    reduceat's sum) and hits marked `on_free`."""
    d = hits[1:] - hits[:-1]
    starts = np.concatenate([[0], np.flatnonzero(np.sqrt((d * d).sum(axis=1)) > gap) + 1, [len(hits)]])
    if len(hits) == 0:
        return starts.astype(np.int64), np.empty(0), np.empty((0, 2)), np.empty(0, dtype=np.int64)
    first = starts[:-1]
    size = np.hypot(*(np.maximum.reduceat(hits, first) - np.minimum.reduceat(hits, first)).T)
    centre = np.add.reduceat(hits, first, axis=0) / np.diff(starts)[:, None]
    n_free = np.add.reduceat(on_free.astype(np.int64), first)
    return starts.astype(np.int64), size, centre, n_free


def _candidates_reference(hits, on_free, gap, max_size, old_centres, gate):
    """MoverTracker.update's numpy selection of the segments that may be movers."""
    starts, size, centre, n_free = segments_reference(hits, on_free, gap)
    near = np.zeros(len(size), dtype=bool)
    nearest = np.zeros(len(size), dtype=np.int64)
    if len(old_centres):
        gaps = np.hypot(*(centre[:, None, :] - old_centres[None]).transpose(2, 0, 1))
        near = gaps.min(axis=1) < gate
        nearest = gaps.argmin(axis=1)
    ks = np.flatnonzero((size <= max_size) & ((n_free >= 2) | near))
    cand = np.array([[starts[k], starts[k + 1], n_free[k], near[k], nearest[k]] for k in ks], dtype=np.int64)
    return cand.reshape(-1, 5), centre[ks].reshape(-1, 2)


def _mover_segments(hits, on_free, gap, max_size, old_centres, gate):
    cand = np.full((len(hits), 5), -1, dtype=np.int64)
    centre = np.full((len(hits), 2), np.nan)
    nc = K.mover_segments(hits, on_free, gap, max_size, old_centres, gate, cand, centre)
    return cand[:nc], centre[:nc]


def test_mover_segments_centres_sum_like_numpy():
    """mover_segments' centres of long segments are np.add.reduceat's (its pairwise sum)."""
    rng = np.random.default_rng(3)
    hits = walk(rng, 400, step=0.05)
    cand, centre = _mover_segments(hits, np.ones(400, dtype=bool), 0.25, 1e9, np.empty((0, 2)), 0.4)
    counts = cand[:, 1] - cand[:, 0]
    assert counts.max() > 20  # long segments: the pairwise sum's blocks are used
    want = [np.add.reduceat(hits[a:b], [0], axis=0)[0] / (b - a) for a, b in cand[:, :2]]
    assert same_bits(centre, np.array(want))


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("tracks", [0, 1, 4])
def test_mover_segments_match_the_numpy_selection(seed, tracks):
    rng = np.random.default_rng(seed)
    n = [0, 1, 2, 7, 50, 300][seed % 6]
    hits = walk(rng, n, step=[0.05, 0.12, 0.3][seed % 3])
    on_free = rng.random(n) < [0.0, 0.3, 0.9][seed % 3]
    old_centres = hits[rng.integers(0, n, tracks)] + rng.normal(0, 0.3, (tracks, 2)) if n else np.empty((0, 2))
    old_centres = np.ascontiguousarray(old_centres.reshape(-1, 2))
    got = _mover_segments(hits, on_free, 0.25, 0.8, old_centres, 0.65)
    want = _candidates_reference(hits, on_free, 0.25, 0.8, old_centres, 0.65)
    assert same_bits(got[0], want[0]) and same_bits(got[1], want[1])
    if n >= 50 and on_free.mean() > 0.5:
        assert len(got[0])  # the test looks at candidates


def test_mover_segments_nearest_is_the_first_of_equal_ones():
    hits = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    centres = np.array([[0.1, 1.0], [0.1, -1.0], [0.1, 0.5]])  # the first two equally far
    cand, _ = _mover_segments(hits, np.zeros(3, dtype=bool), 0.25, 0.8, centres, 1.2)
    assert cand.tolist() == [[0, 3, 0, 1, 2]]
    cand, _ = _mover_segments(hits, np.zeros(3, dtype=bool), 0.25, 0.8, centres[:2].copy(), 1.2)
    assert cand.tolist() == [[0, 3, 0, 1, 0]]
    cand, _ = _mover_segments(hits, np.zeros(3, dtype=bool), 0.25, 0.8, centres[:2].copy(), 0.5)
    assert cand.tolist() == []  # not near, no hit on free space


def test_moved_on_and_any_in():
    rng = np.random.default_rng(0)
    segs = rng.normal(size=(9, 2))
    lo, hi = np.array([0, 4, 5], dtype=np.int64), np.array([4, 5, 9], dtype=np.int64)
    vel = rng.normal(size=(3, 2))
    got = K.moved_on(segs, lo, hi, vel, 0.1)
    want = np.vstack([segs[a:b] + 0.1 * vel[q] for q, (a, b) in enumerate(zip(lo, hi))])
    assert same_bits(got, want)
    flags = np.zeros(9, dtype=bool)
    flags[4] = True
    assert K.any_in(flags, lo, hi).tolist() == [False, True, False]
    assert K.any_in(flags, lo[:0], hi[:0]).tolist() == []


def _split_reference(hits, runs, vel, fast, coasted_parts, coasted_vel, taus):
    moving = np.zeros(len(hits), dtype=bool)
    hit_v = np.zeros((len(hits), 2))
    predicted = [np.empty((0, 2))]
    for (a, b), v, f in zip(runs, vel, fast):
        moving[a:b] = True
        if f:
            hit_v[a:b] = v
            predicted.append((hits[a:b][None] + taus[:, None, None] * v).reshape(-1, 2))
    coasted_v = [np.empty((0, 2))]
    for seg, v in zip(coasted_parts, coasted_vel):
        coasted_v.append(np.tile(v, (len(seg), 1)))
        predicted.append((seg[None] + taus[:, None, None] * v).reshape(-1, 2))
    return hits[~moving], hits[moving], hit_v[moving], np.vstack(predicted), np.vstack(coasted_v)


@pytest.mark.parametrize("seed", range(8))
def test_tracked_arrays_split_like_numpy(seed):
    rng = np.random.default_rng(seed)
    n = [0, 3, 40, 200][seed % 4]
    hits = rng.normal(size=(n, 2))
    cuts = np.sort(rng.choice(n + 1, size=min(n + 1, 2 * (seed % 3)), replace=False)) if n else np.empty(0, int)
    runs = [(int(a), int(b)) for a, b in zip(cuts[::2], cuts[1::2]) if b > a]
    vel = rng.normal(size=(len(runs), 2))
    fast = rng.random(len(runs)) < 0.6
    parts = [rng.normal(size=(int(k), 2)) for k in rng.integers(1, 6, seed % 3)]
    cvel = rng.normal(size=(len(parts), 2))
    taus = np.linspace(0.0, 1.0, 5)[1:].copy()
    sizes = np.array([len(p) for p in parts], dtype=np.int64)
    c_hi = np.cumsum(sizes)
    got = K.tracked_arrays(
        hits, np.array([a for a, _ in runs], dtype=np.int64), np.array([b for _, b in runs], dtype=np.int64),
        vel.reshape(-1, 2), fast, np.vstack([np.empty((0, 2))] + parts), c_hi - sizes, c_hi, cvel.reshape(-1, 2), taus,
    )  # fmt: skip
    want = _split_reference(hits, runs, vel, fast, parts, cvel, taus)
    for g, w in zip(got, want):
        assert same_bits(g, w)


def _around_reference(tracked, pose, half_length, half_width, keep_off=0.3):
    pred = tracked.predicted
    if len(pred):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = pred[:, 0] - pose[0], pred[:, 1] - pose[1]
        u, w = c * dx + s * dy, -s * dx + c * dy
        pred = pred[(np.abs(u) > half_length + keep_off) | (np.abs(w) > half_width + keep_off)]
    return np.vstack([tracked.moving, tracked.coasted, pred])


@settings(max_examples=100, deadline=None)
@given(point_arrays(10), point_arrays(10), point_arrays(40), st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7))
def test_around_robot_is_the_numpy_filter(moving, coasted, predicted, x, y, heading):
    e = np.empty((0, 2))
    tracked = Tracked(e, moving, predicted / 10.0, e, e, coasted)
    pose = np.array([x, y, heading]) / 10.0
    assert same_bits(around_robot(tracked, pose, 0.254, 0.215), _around_reference(tracked, pose, 0.254, 0.215))


def _shift_points_reference(shift, p):
    c, s = math.cos(shift.turn), math.sin(shift.turn)
    v = np.asarray(p, dtype=float).reshape(-1, 2) - shift.origin
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]]) + shift.to


def _shift_vectors_reference(shift, v):
    c, s = math.cos(shift.turn), math.sin(shift.turn)
    v = np.asarray(v, dtype=float).reshape(-1, 2)
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])


@settings(max_examples=100, deadline=None)
@given(point_arrays(30), coords, coords, coords, coords, st.floats(-7, 7))
def test_shift_points_vectors_and_inverse(p, ox, oy, tx, ty, turn):
    shift = Shift((ox, oy), (tx, ty), turn)
    assert same_bits(shift.points(p), _shift_points_reference(shift, p))
    assert same_bits(shift.vectors(p), _shift_vectors_reference(shift, p))
    back = shift.inverse()
    assert back == Shift((tx, ty), (ox, oy), -turn)
    np.testing.assert_allclose(back.points(shift.points(p)), p.reshape(-1, 2), atol=1e-9)


def test_shift_takes_lists_and_single_points():
    shift = Shift((1.0, 2.0), (0.0, 0.0), 0.5)
    assert same_bits(shift.points([3.0, 4.0]), _shift_points_reference(shift, [3.0, 4.0]))
    assert shift.vectors(np.empty((0, 2))).shape == (0, 2)
    signs = Shift((0.0, 0.0), (0.0, 0.0), 0.0).vectors(np.array([[-0.0, -0.0]]))
    assert same_bits(signs, _shift_vectors_reference(Shift((0.0, 0.0), (0.0, 0.0), 0.0), [[-0.0, -0.0]]))


def test_tracked_shifted_is_shift_on_each_field():
    rng = np.random.default_rng(5)
    tracked = Tracked(*(rng.normal(size=(k, 2)) for k in (30, 6, 24, 2, 6, 3, 3)))
    shift = Shift((0.3, -1.2), (7.0, 2.0), 0.8)
    moved = tracked.shifted(shift)
    for name in FIELDS:
        ref = _shift_vectors_reference if "veloc" in name else _shift_points_reference
        assert same_bits(getattr(moved, name), ref(shift, getattr(tracked, name))), name


# --- the kept scans and the free-space test ----------------------------------------------


class RefScan:
    """A kept scan as the tracker's numpy code made it (kernels._keep_scan): the ranges with
    no return as +inf padded MAX_SIDE either side with -inf; with one pose per beam the beams'
    world directions (the headings unwrapped round the middle's) and starts padded with the
    end ones, unless the directions do not increase (then one pose: the middle beam's)."""

    def __init__(self, t, pose, angles, ranges, hits):
        n = self.n = len(angles)
        self.t, self.hits = t, hits
        self.a0 = float(angles[0])
        self.res = (float(angles[-1]) - self.a0) / (n - 1)
        pad = np.full(M, -np.inf)
        self.far = np.concatenate([pad, np.where(np.isfinite(ranges), ranges, np.inf), pad])
        poses = np.asarray(pose, dtype=float)
        self.per_beam = poses.ndim == 2
        if self.per_beam:
            mid = poses[n // 2, 2]
            self.phi = (poses[:, 2] - mid + math.pi) % TWO_PI + (mid - math.pi) + angles
            self.per_beam = bool((np.diff(self.phi) > 0).all())
            self.ox, self.oy = poses[:, 0], poses[:, 1]
            self.pox = np.concatenate([np.full(M, poses[0, 0]), poses[:, 0], np.full(M, poses[-1, 0])])
            self.poy = np.concatenate([np.full(M, poses[0, 1]), poses[:, 1], np.full(M, poses[-1, 1])])
            self.ref = poses[n // 2]
        else:
            self.ref = poses[:3]

    def beam_towards(self, bearing):
        """The index of the beam pointing nearest `bearing`; n outside the scan by more than
        half a beam."""
        phi, n, res = self.phi, self.n, self.res
        b = phi[0] + (bearing - phi[0] + 0.5 * res) % TWO_PI - 0.5 * res
        j = np.minimum(np.maximum(np.searchsorted(phi, b), 1), n - 1)
        j -= (b - phi[j - 1]) < (phi[j] - b)
        j[b > phi[-1] + 0.5 * res] = n
        return j

    def on_free(self, hits, free_margin=0.12, range_max=math.inf):
        """MoverTracker._on_free_space in numpy (np.arctan2), one hit at a time after the
        bearings."""
        hits = np.asarray(hits, dtype=float).reshape(-1, 2)
        n, res, far = self.n, self.res, self.far
        x, y, th = self.ref
        bearing = np.arctan2(hits[:, 1] - y, hits[:, 0] - x)
        if self.per_beam:
            j = np.clip(self.beam_towards(bearing), 0, n - 1)
            bearing = np.arctan2(hits[:, 1] - self.oy[j], hits[:, 0] - self.ox[j])
            idx = self.beam_towards(bearing)
            j = np.clip(idx, 0, n - 1)
            dx, dy = hits[:, 0] - self.ox[j], hits[:, 1] - self.oy[j]
        else:
            idx = np.rint(((bearing - th - self.a0) % TWO_PI) / res).astype(np.int64)
            dx, dy = hits[:, 0] - x, hits[:, 1] - y
        r = np.sqrt(dx * dx + dy * dy)
        out = np.zeros(len(hits), dtype=bool)
        for i, (hx, hy) in enumerate(hits):
            if not (0 <= idx[i] < n and r[i] + free_margin < range_max and far[idx[i] + M] > r[i] + free_margin):
                continue
            side = min(max(math.ceil(math.atan2(free_margin, r[i]) / res), 1), M)
            out[i] = all(
                far[jj] > (math.hypot(hx - self.pox[jj], hy - self.poy[jj]) if self.per_beam else r[i]) + free_margin
                for jj in range(idx[i] - side + M, idx[i] + side + M + 1)
            )
        return out


# --- the whole update against its numpy form --------------------------------------------


class NumpyTracker(MoverTracker):
    """MoverTracker.update as it was written in numpy (the same decisions), for reference."""

    def reset(self) -> None:
        super().reset()
        self.ref_prev: list = []
        self.ref_scans: deque[RefScan] = deque(maxlen=SCANS)

    def update(self, t, pose, angles, ranges, hits, range_max=math.inf):
        hits = np.ascontiguousarray(hits, dtype=float).reshape(-1, 2)
        old = None
        for scan in reversed(self.ref_scans):
            if scan.t <= t - self.lookback + 1e-9:
                old = scan
                break
        if old is None and self.ref_scans and self.ref_scans[0].t <= t - self.min_lookback + 1e-9:
            old = self.ref_scans[0]
        self.range_max = float(range_max)
        now = RefScan(t, pose, angles, ranges, hits) if len(angles) >= 2 else None
        if now is not None:
            self.ref_scans.append(now)
        empty = np.empty((0, 2))
        if old is None:
            self.ref_prev, self.prev_t = [], t
            return Tracked(hits, empty, empty, empty)
        on_free = old.on_free(hits, self.free_margin, self.range_max)
        if on_free.any():
            on_free[on_free] = ~_near_reference(hits[on_free], old.hits, self.near_old)
        starts, size, centre, n_free = segments_reference(hits, on_free, self.gap)
        moving = np.zeros(len(hits), dtype=bool)
        hit_v = np.zeros((len(hits), 2))
        dt = t - self.prev_t if self.prev_t is not None else 0.0
        gate = 0.4 + 2.5 * dt
        tracks, predicted, velocities = [], [empty], []
        near_track = np.zeros(len(starts) - 1, dtype=bool)
        taus = np.linspace(0.0, self.horizon, 5)[1:, None, None]
        if self.ref_prev and dt > 0:
            old_centres = np.array([track[0] for track in self.ref_prev])
            gaps = np.hypot(*(centre[:, None, :] - old_centres[None]).transpose(2, 0, 1))
            near_track = gaps.min(axis=1) < gate
        matched = set()
        for k in np.flatnonzero((size <= self.max_size) & ((n_free >= 2) | near_track)):
            a, b = int(starts[k]), int(starts[k + 1])
            seg, c = hits[a:b], centre[k]
            match = None
            if near_track[k]:
                match = self.ref_prev[int(np.argmin(gaps[k]))]
                if n_free[k] < 2 and t - match[5] > self.coast:
                    continue
                matched.add(int(np.argmin(gaps[k])))
            moving[a:b] = True
            v, age, moved = np.zeros(2), 0, t
            if match is not None:
                pc, pv, page = match[:3]
                measured = (c - pc) / dt
                v = measured if page == 0 else 0.5 * pv + 0.5 * measured
                speed = math.hypot(*v)
                if speed > 2.5:
                    v *= 2.5 / speed
                age = page + 1
                if n_free[k] < 2 and speed < self.min_speed:
                    moved = match[5]
            tracks.append((c, v, age, seg, t, moved))
            velocities.append(v)
            if math.hypot(*v) >= self.min_speed:
                hit_v[a:b] = v
                predicted.append((seg[None] + taus * v).reshape(-1, 2))
        coasted, coasted_v = [empty], [empty]
        for j, (pc, pv, page, pseg, seen, moved) in enumerate(self.ref_prev if dt > 0 else []):
            if j in matched or page < 1 or math.hypot(*pv) < self.min_speed or t - seen > self.coast:
                continue
            seg = pseg + dt * pv
            if now is not None and now.on_free(seg, self.free_margin, self.range_max).any():
                continue
            tracks.append((pc + dt * pv, pv, page, seg, seen, moved))
            coasted.append(seg)
            coasted_v.append(np.tile(pv, (len(seg), 1)))
            predicted.append((seg[None] + taus * pv).reshape(-1, 2))
        self.ref_prev, self.prev_t = tracks, t
        self.moving_hits += int(moving.sum())
        return Tracked(
            hits[~moving], hits[moving], np.vstack(predicted), np.array(velocities).reshape(-1, 2),
            hit_v[moving], np.vstack(coasted), np.vstack(coasted_v),
        )  # fmt: skip


def _drive(nav, per_beam: bool, steps: int, dt: float, seed: int):
    """A robot driving up a moving-obstacle world from its start, weaving, one cycle every
    `dt` (one cycle without a scan, and the clock going back once): each cycle's (t, pose,
    angles, ranges, hits, range_max)."""
    lidar = Lidar(fov_deg=240.0, steps=341, max_range_m=5.6, range_noise_m=0.01, dropout=0.02, seed=seed)
    rng = np.random.default_rng(seed)
    t = 3.0  # clocks start at uptime
    pose = np.array(nav.start, dtype=float)
    for k in range(steps):
        t += dt if k != steps // 2 else -0.35
        th = pose[2] + 0.3 * rng.normal()
        pose = pose + np.array([0.5 * dt * math.cos(th), 0.5 * dt * math.sin(th), 0.1 * rng.normal()])
        if per_beam:  # turning during the sweep
            poses = np.array([pose + np.array([0.0, 0.5 * o, 0.8 * o]) for o in lidar.beam_offsets_s])
            ranges = lidar.sweep(nav.world, poses, t - lidar.period_s)
            at = poses
        else:
            ranges = lidar.scan(nav.world, pose, t)
            at = pose
        if k == steps // 3:
            yield t, at, np.empty(0), np.empty(0), np.empty((0, 2)), lidar.max_range_m
        else:
            yield t, at, lidar.angles, ranges, lidar.hits(ranges, at), lidar.max_range_m


@pytest.mark.parametrize("per_beam", [False, True])
@pytest.mark.parametrize("index", [0, 3, 5])
def test_update_is_the_numpy_trackers_bit_for_bit(per_beam, index):
    nav = generate("dynamic", 6, seed=1)[index]
    fast, ref = MoverTracker(), NumpyTracker()
    movers = coasts = 0
    for args in _drive(nav, per_beam, steps=90, dt=0.1, seed=index):
        got, want = fast.update(*args), ref.update(*args)
        for name in FIELDS:
            assert same_bits(getattr(got, name), getattr(want, name)), (name, args[0])
        assert fast.moving_hits == ref.moving_hits
        assert [tr[:2] for tr in fast.prev] == [tuple(tr[0].tolist()) for tr in ref.ref_prev]
        movers += len(got.moving)
        coasts += len(got.coasted)
    assert movers > 0  # the runs have movers in them


def test_update_coasts_a_mover_gone_out_of_sight_like_numpy():
    """A mover followed for a while that goes round behind the robot, where the LIDAR is
    blind: carried on, as the numpy tracker does it, with its predictions."""
    from curlnav.sim.world import World

    lidar = Lidar(fov_deg=240.0, steps=341, max_range_m=5.6)
    fast, ref = MoverTracker(), NumpyTracker()
    pose = np.array([0.0, 0.0, 0.0])
    coasted = 0
    for k in range(32):
        t = 1.0 + 0.1 * k
        world = World(circles=[[1.5 - 1.0 * (t - 1.0), 1.2, 0.15], [3.0, -1.0, 0.2]])
        ranges = lidar.scan(world, pose, t)
        args = (t, pose, lidar.angles, ranges, lidar.hits(ranges, pose), lidar.max_range_m)
        got, want = fast.update(*args), ref.update(*args)
        for name in FIELDS:
            assert same_bits(getattr(got, name), getattr(want, name)), (name, t)
        coasted += len(got.coasted)
    assert coasted > 0


def _sweep(n=90, per_beam=True, seed=0, turn=0.3):
    """A scan: n beams over 4 rad, a fifth returning nothing, from one pose or one per beam."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-2.0, 2.0, n)
    ranges = rng.uniform(0.3, 5.0, n)
    ranges[rng.random(n) < 0.2] = np.nan
    ranges[rng.random(n) < 0.05] = np.inf
    poses = np.column_stack([np.linspace(0.3, 0.4, n), np.linspace(-0.2, -0.18, n), np.linspace(1.0, 1.0 + turn, n)])
    return angles, ranges, poses if per_beam else poses[n // 2]


def _kept(tracker, slot):
    """The ring slot's contents: (t, n, per_beam, hits, far, phi, pox, poy, (x, y, th), a0, res)."""
    n = int(tracker._imeta[slot, K.SLOT_N])
    b = tracker._beams[slot]
    meta = tracker._meta[slot]
    return dict(
        t=meta[K.SLOT_T], n=n, per_beam=bool(tracker._imeta[slot, K.SLOT_PER_BEAM]),
        hits=tracker._scan_hits[slot], far=b[K.FAR, : n + 2 * M], phi=b[K.PHI, :n],
        pox=b[K.POX, : n + 2 * M], poy=b[K.POY, : n + 2 * M],
        ref=meta[[K.SLOT_X, K.SLOT_Y, K.SLOT_TH]], a0=meta[K.SLOT_A0], res=meta[K.SLOT_RES],
    )  # fmt: skip


@pytest.mark.parametrize("case", ["one pose", "per beam", "out of order", "tuple"])
def test_a_kept_scan_is_the_numpy_scan(case):
    angles, ranges, poses = _sweep(n=40, per_beam=case != "one pose" and case != "tuple", turn=1.0)
    if case == "out of order":  # headings turning faster than the mirror
        poses = poses.copy()
        poses[:, 2] = np.linspace(0.0, -8.0, 40)
    hits = np.random.default_rng(1).normal(size=(17, 2))
    tracker = MoverTracker()
    pose = tuple(poses.tolist()) if case == "tuple" else poses
    tracker.update(2.5, pose, angles, ranges, hits, 5.6)
    got, want = _kept(tracker, tracker.newest_slot()), RefScan(2.5, poses, angles, ranges, hits)
    assert got["t"] == 2.5 and got["n"] == 40 and got["per_beam"] == want.per_beam == (case == "per beam")
    assert got["hits"] is hits and same_bits(got["far"], want.far)
    assert same_bits(got["ref"], np.asarray(want.ref, dtype=float))
    assert got["a0"] == want.a0 and got["res"] == want.res
    if case == "per beam":
        assert same_bits(got["phi"], want.phi)
        assert same_bits(got["pox"], want.pox) and same_bits(got["poy"], want.poy)


@pytest.mark.parametrize("per_beam", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_free_in_scan_is_the_numpy_test(per_beam, seed):
    """Random hits, and hits placed a hair either side of the middle between two beams and of
    the scan's ends (where the quick bearing may not settle the beam and atan2 does)."""
    angles, ranges, poses = _sweep(per_beam=per_beam, seed=seed)
    tracker = MoverTracker()
    tracker.update(0.0, poses, angles, ranges, np.empty((0, 2)), 5.5)
    slot = tracker.newest_slot()
    ref = RefScan(0.0, poses, angles, ranges, np.empty((0, 2)))
    rng = np.random.default_rng(seed)
    x, y, th = ref.ref
    res = ref.res
    k = np.arange(len(angles) + 1) - 0.5  # the middles between beams, and half a beam outside
    tiny = np.array([-3e-5, -1e-9, 0.0, 1e-9, 3e-5])
    a = (th + angles[0] + res * k[:, None] + tiny[None, :]).ravel()
    r = rng.uniform(0.2, 6.0, a.size)
    placed = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    hits = np.vstack([rng.uniform(-5.0, 5.0, (400, 2)), placed])
    got = tracker._on_free_space(hits, slot)
    want = ref.on_free(hits, tracker.free_margin, 5.5)
    assert got.any() and not got.all()
    np.testing.assert_array_equal(got, want)
    assert tracker._on_free_space(np.empty((0, 2)), slot).shape == (0,)


def test_free_in_scan_behind_the_robot_and_at_the_wrap():
    """A scan all round (its first beam straight behind): bearings either side of the seam
    of 2 pi, beyond the LIDAR's reach and on beams that returned nothing."""
    n = 360
    angles = np.linspace(-math.pi, math.pi, n, endpoint=False)
    ranges = np.full(n, 3.0)
    ranges[::7] = np.nan
    tracker = MoverTracker()
    pose = (1.0, 2.0, 0.4)
    tracker.update(0.0, pose, angles, ranges, np.empty((0, 2)), 5.0)
    ref = RefScan(0.0, np.array(pose), angles, ranges, np.empty((0, 2)))
    a = 0.4 + np.concatenate(
        [np.linspace(-math.pi - 1e-3, -math.pi + 1e-3, 41), np.linspace(math.pi - 1e-3, math.pi + 1e-3, 41)]
    )
    r = np.concatenate([np.full(41, 1.0), np.full(41, 4.9)])
    hits = np.column_stack([1.0 + r * np.cos(a), 2.0 + r * np.sin(a)])
    hits = np.vstack([hits, [[1.0 + 6.0, 2.0]], [[1.0, 2.0]]])  # beyond the reach; on the sensor
    got = tracker._on_free_space(hits, tracker.newest_slot())
    np.testing.assert_array_equal(got, ref.on_free(hits, tracker.free_margin, 5.0))
    assert got.any()


@pytest.mark.parametrize("start", [100.0, 4 * 86400.0])  # a clock at an uptime of four days
def test_the_older_scan_is_the_newest_at_lookback_and_the_ring_wraps(start):
    """kernels.track_scan's choice of the older scan against a list of every scan kept (the
    newest taken at or before t - lookback; until there is one, the first once it is
    min_lookback old), over more scans than are kept, with steps without a scan and the clock
    going back twice."""
    tracker = MoverTracker()
    angles, ranges, pose = _sweep(n=20, per_beam=False)
    hits = np.array([[1.0, 1.0]])
    kept: deque[float] = deque(maxlen=SCANS)
    rng = np.random.default_rng(4)
    t = start
    chosen = 0
    for k in range(200):
        t += 0.05 if k not in (70, 150) else -0.6
        with_scan = k % 9 != 4
        old = None
        for tk in reversed(kept):
            if tk <= t - tracker.lookback + 1e-9:
                old = tk
                break
        if old is None and kept and kept[0] <= t - tracker.min_lookback + 1e-9:
            old = kept[0]
        seen = []
        real = K.track_scan

        def spy(*args, seen=seen):
            out = real(*args)
            seen.append(out)
            return out

        K.track_scan = spy
        try:
            tracker.update(t, pose, angles if with_scan else angles[:0], ranges, hits + rng.normal(0, 0.01, 2), 5.6)
        finally:
            K.track_scan = real
        slot, now, _ = seen[-1]  # (the first cycle: after one call that finds no room)
        assert (slot < 0) == (old is None), k
        if old is not None:
            assert tracker._meta[slot, K.SLOT_T] == old
            chosen += 1
        assert (now >= 0) == with_scan
        if with_scan:
            kept.append(t)
        assert tracker._ring[1] == len(kept)
    assert chosen > 150


def test_the_ring_grows_with_longer_scans_and_more_hits():
    """A scan with more beams or more hits than any before: the arrays grow, the kept scans
    are copied over and still compared as before."""
    nav = generate("dynamic", 6, seed=1)[3]
    fast, ref = MoverTracker(), NumpyTracker()
    for k, (t, pose, angles, ranges, hits, range_max) in enumerate(_drive(nav, False, steps=40, dt=0.1, seed=2)):
        if k % 10 == 9 and len(angles):  # now and then a finer scan: twice the beams
            angles = np.repeat(angles, 2)[:-1] + np.tile([0.0, 0.5 * (angles[1] - angles[0])], len(angles))[:-1]
            ranges = np.repeat(ranges, 2)[:-1]
            hits = np.vstack([hits, hits + 0.001])
        got, want = (
            fast.update(t, pose, angles, ranges, hits, range_max),
            ref.update(t, pose, angles, ranges, hits, range_max),
        )
        for name in FIELDS:
            assert same_bits(getattr(got, name), getattr(want, name)), (name, t)
    assert fast._beams_room == 681 and fast._hits_room >= 2 * 300


def test_bad_beam_poses_are_refused():
    angles, ranges, poses = _sweep(n=20)
    with pytest.raises(ValueError, match=r"one \(x, y, heading\) per beam \(20, 3\), got \(19, 3\)"):
        MoverTracker().update(0.0, poses[:19], angles, ranges, np.empty((0, 2)))


def test_a_fixed_world_cycle_is_one_kernel_call(monkeypatch):
    """Nothing moves: update calls kernels.track_scan and nothing else compiled, and gives the
    hits themselves as the fixed ones."""
    nav = generate("forest", 2, seed=2)[1]
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0)
    tracker = MoverTracker()
    calls = []
    for name in dir(K):
        f = getattr(K, name)
        if hasattr(f, "signatures") and name != "track_scan":
            monkeypatch.setattr(K, name, lambda *a, _n=name, _f=f: calls.append(_n) or _f(*a))
    pose = np.array(nav.start, dtype=float)
    for k in range(30):
        t = 5.0 + 0.05 * k
        ranges = lidar.scan(nav.world, pose, t)
        hits = lidar.hits(ranges, pose)
        out = tracker.update(t, tuple(pose.tolist()), lidar.angles, ranges, hits, 10.0)
        assert out.fixed is hits and len(out.moving) == len(out.predicted) == len(out.coasted) == 0
        pose = pose + np.array([0.02, 0.01, 0.01])
    assert calls == [] and tracker.moving_hits == 0


def test_settings_given_as_ints_compile_nothing_more():
    """MoverTracker(lookback=1, gap=1, ...) and an int clock and reach: the kernels run the
    versions warm_up compiled."""
    K.ensure_ready()
    before = K.signature_count()
    tracker = MoverTracker(horizon=1, lookback=1, min_lookback=0, free_margin=0, near_old=1, gap=1, max_size=1)
    angles, ranges, pose = _sweep(n=30, per_beam=False)
    hits = np.random.default_rng(0).normal(size=(12, 2))
    for t in range(4):
        tracker.update(t, (0, 0, 0), angles, ranges, hits, 10)
        tracker.update(t + 0.5, pose, angles, ranges, hits, 10)
    assert K.signature_count() == before


def test_an_older_scans_cells_are_made_once(monkeypatch):
    """With hits on free space the near test needs the older scan's cells: made from its hits
    the first time (kernels.near_movers), looked up in the ring by every later cycle that
    compares with the same scan (two cycles a scan here: the LIDAR at half the loop's rate)."""
    nav = generate("dynamic", 6, seed=1)[0]
    fast, ref = MoverTracker(), NumpyTracker()
    made: list[int] = []
    real = K.near_movers
    monkeypatch.setattr(K, "near_movers", lambda *a: made.append(a[1]) or real(*a))  # the older slot
    cycles = list(_drive(nav, False, steps=60, dt=0.1, seed=3))
    for k, (t, pose, angles, ranges, hits, range_max) in enumerate(cycles):
        for dt in (0.0, 0.05):  # the same scan seen by two cycles; only the first keeps it
            a = angles if dt == 0.0 else angles[:0]
            got, want = (
                fast.update(t + dt, pose, a, ranges, hits, range_max),
                ref.update(t + dt, pose, a, ranges, hits, range_max),
            )
            for name in FIELDS:
                assert same_bits(getattr(got, name), getattr(want, name)), (name, t)
    assert made and len(made) == len(set(made)) < len(cycles)
    assert fast.moving_hits == ref.moving_hits > 0
