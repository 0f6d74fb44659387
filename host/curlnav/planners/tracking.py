"""Moving returns between scans: which hits lie on something that moves, how fast it moves, and
where it will be.

A hit is on a mover when an older scan (about `lookback` seconds ago, from wherever the robot
was then) saw through the place where it now is: the beams towards it, from the old pose,
returned from well beyond it, so the place was free then and is not now; and that scan had no
hit near it (a beam from the old pose grazing a post's edge can pass beside a point of it). Fixed obstacles never
do this: a surface newly in view was behind something or outside the field of view before,
and the old beams stop at or before it. Hits are grouped into segments along the scan (gaps
under `gap` m); a segment short enough to be a body, with enough of its hits on free space, is
a mover. Each mover segment is matched to the nearest one of the previous cycle; the velocity
of its centre, smoothed, is the mover's.

What the planner does with it: the movers' hits are kept out of its memory (a mover's trail is
not an obstacle) and their predicted positions over the next `horizon` seconds are added to
what it steers round, so it keeps out of the way a mover is going.

It needs the raw scan (beam angles from the heading and ranges) and the poses the beams start
from: the LIDAR's, which on a robot is off the centre (`Observation.sensor_pose`); cast from the
centre, a fixed post's old beams miss it and it is taken for a mover. A URG takes 100 ms per
sweep, and a robot driving or turning meanwhile measures each beam from another pose: the hits
are placed from those (the runtime deskews them), and the old beams are cast from them too
(`Observation.beam_poses`, one pose per beam). Cast from one pose, the old beams of a turning
robot point beside the posts they hit, and fixed posts are taken for movers. A step without a
scan tracks nothing: every hit is fixed.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from curlnav.planners import kernels
from curlnav.planners.base import Shift


@dataclass
class Tracked:
    """One cycle's hits, split: `fixed` (remembered as before), `moving` (seen now, never
    remembered), `predicted` (where the movers will be over the horizon)."""

    fixed: np.ndarray
    moving: np.ndarray
    predicted: np.ndarray
    velocities: np.ndarray  # (K, 2) of the mover segments, m/s
    # (len(moving), 2): each mover hit's velocity (its segment's; 0 below `min_speed` or before
    # a segment has been followed for two cycles), m/s. Where a hit will be at a moment tau
    # ahead is moving + tau * moving_velocity: the planner's roll-out checks that, moment by
    # moment.
    moving_velocity: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    # Movers not seen this cycle (gone behind the robot, where the LIDAR is blind, or behind
    # something), carried on at their velocity for up to `coast` s unless the scan sees through
    # where they would be: their hits moved on, and those hits' velocities.
    coasted: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    coasted_velocity: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))

    @property
    def seen(self) -> np.ndarray:
        return np.vstack([self.fixed, self.moving, self.predicted])

    def shifted(self, shift: Shift) -> Tracked:
        """The same, in another frame (points moved, velocities turned: Shift.points and
        Shift.vectors, all in one kernel call)."""
        c, s = math.cos(shift.turn), math.sin(shift.turn)
        (ox, oy), (tx, ty) = shift.origin, shift.to
        fixed, moving, predicted, coasted, velocities, moving_v, coasted_v = kernels.shift_tracked(
            _points(self.fixed), _points(self.moving), _points(self.predicted), _points(self.coasted),
            _points(self.velocities), _points(self.moving_velocity), _points(self.coasted_velocity),
            float(ox), float(oy), float(tx), float(ty), c, s,
        )  # fmt: skip
        return Tracked(fixed, moving, predicted, velocities, moving_v, coasted, coasted_v)


MAX_SIDE = 12  # beams checked either side of a hit in the older scan


class MoverTracker:
    def __init__(
        self,
        horizon: float = 1.0,
        lookback: float = 0.8,
        min_lookback: float = 0.3,
        free_margin: float = 0.12,
        near_old: float = 0.12,
        gap: float = 0.25,
        max_size: float = 0.8,
        min_speed: float = 0.15,
        coast: float = 1.0,
    ):
        self.horizon, self.lookback, self.free_margin = horizon, lookback, free_margin
        self.min_lookback = min_lookback
        self.coast = coast
        self.near_old = near_old
        self.gap, self.max_size, self.min_speed = gap, max_size, min_speed
        self._taus = np.linspace(0.0, horizon, 5)[1:].copy()  # the horizon's moments
        kernels.ensure_ready()  # compiled (or loaded) now, not in the first cycle
        # the kernels' work arrays, grown to the most hits seen: the hits' offsets from an old
        # scan's start (arctan2's arguments), the candidate segments and their centres
        self._offsets = np.empty((2, 0))
        self._cand = np.empty((0, 5), dtype=np.int64)
        self._cand_centre = np.empty((0, 2))
        self.reset()

    def reset(self) -> None:
        self.scans: deque[_Scan] = deque(maxlen=64)  # oldest first
        self._times: deque[float] = deque(maxlen=64)  # their times
        # last cycle's movers: centre, velocity, cycles tracked, hits, when last seen, when last
        # seen moving (on free space, or at `min_speed` or more): (cx, cy, vx, vy, cycles, hits,
        # seen, moved)
        self.prev: list[tuple[float, float, float, float, int, np.ndarray, float, float]] = []
        self.prev_t: float | None = None
        self._prev_centres = _NO_POINTS  # their centres, (len(prev), 2)
        self._in_order = True  # the scans' times never went back since the reset
        self.range_max = math.inf
        self.moving_hits = 0  # hits taken for movers since the reset (a fixed world's run: 0)

    def update(
        self, t: float, pose, angles: np.ndarray, ranges: np.ndarray, hits: np.ndarray, range_max: float = math.inf
    ) -> Tracked:
        """`pose`: where the beams start, the LIDAR's position and the robot's heading: (3,)
        for the whole scan, or (S, 3) one per beam (where the sensor was at each beam's moment);
        `range_max`: how far a beam that returned nothing saw (the LIDAR's reach)."""
        hits = np.ascontiguousarray(hits, dtype=float).reshape(-1, 2)
        old = self._scan_before(t - self.lookback)
        if old is None and self.scans and self.scans[0].t <= t - self.min_lookback + 1e-9:
            # Just started: the first scan, once it is `min_lookback` old, until one is
            # `lookback` old (a mover crossing the way in the first second is seen in time).
            old = self.scans[0]
        self.range_max = float(range_max)
        now = _Scan(t, pose, angles, ranges, hits) if len(angles) >= 2 else None
        if now is not None:
            if self.scans and t < self.scans[-1].t:
                self._in_order = False
            self.scans.append(now)
            self._times.append(t)
        empty = np.empty((0, 2))
        if old is None:
            self.prev, self.prev_t = [], t
            self._prev_centres = _NO_POINTS
            return Tracked(hits, empty, empty, empty)
        dt = t - self.prev_t if self.prev_t is not None else 0.0
        gate = 0.4 + 2.5 * dt  # how far a mover's centre may go between two cycles, m
        # Which hits are on free space (`_on_free_space`), less those near a hit of the old scan
        # (`near_old`: a beam grazing a post's edge from the old pose can pass beside a point of
        # it; the post's old hits are near). Then the segments along the scan (consecutive hits
        # closer than `gap`), all at once: each one's size, how many of its hits are on free
        # space, the nearest of last cycle's movers and whether it is within the gate. A mover:
        # short enough to be one body, and enough of it on free space now, or the continuation
        # of one. Only those segments are looked at one by one.
        old_centres = self._prev_centres if self.prev and dt > 0 else _NO_POINTS
        have_cells = old._cells is not None
        if len(self._cand) < len(hits):  # room for a candidate per hit
            self._cand = np.empty((2 * len(hits), 5), dtype=np.int64)
            self._cand_centre = np.empty((2 * len(hits), 2))
        nc, cells, known = kernels.free_movers(
            hits, self._bearings(hits, old), *old.free_args, self.free_margin, self.range_max,
            old.hits, old._cells if have_cells else _NO_INDEX, have_cells, self.near_old,
            self.gap, self.max_size, old_centres, gate, self._cand, self._cand_centre,
        )  # fmt: skip
        if known:
            old._cells = cells
        prev = self.prev if dt > 0 else []
        if nc == 0 and not prev:  # nothing moves (a fixed world's every cycle)
            self.prev, self.prev_t = [], t
            self._prev_centres = _NO_POINTS
            return Tracked(hits.copy(), empty, empty, empty, empty, empty, empty)
        tracks: list[tuple[float, float, float, float, int, np.ndarray, float, float]] = []
        runs: list[tuple[int, int]] = []  # the mover segments' hits
        velocities: list[tuple[float, float]] = []
        fast: list[bool] = []  # at `min_speed` or more: predicted, and its hits given its velocity
        matched = set()
        for (a, b, n_free, near, nearest), (cx, cy) in zip(self._cand[:nc].tolist(), self._cand_centre[:nc].tolist()):
            match = None
            if near:
                match = self.prev[nearest]
                if n_free < 2 and t - match[7] > self.coast:
                    # a continuation with no sign of moving for `coast` s (no hit on free space,
                    # not its own speed): something standing there, a fixed one once taken
                    # for a mover by a scan that was off, or a mover that stopped
                    continue
                matched.add(nearest)
            vx, vy, age, moved = 0.0, 0.0, 0, t
            if match is not None:
                pcx, pcy, pvx, pvy, page = match[:5]
                mx, my = (cx - pcx) / dt, (cy - pcy) / dt
                vx, vy = (mx, my) if page == 0 else (0.5 * pvx + 0.5 * mx, 0.5 * pvy + 0.5 * my)
                speed = math.hypot(vx, vy)
                if speed > 2.5:
                    scale = 2.5 / speed
                    vx, vy = vx * scale, vy * scale
                age = page + 1
                if n_free < 2 and speed < self.min_speed:
                    moved = match[7]
            tracks.append((cx, cy, vx, vy, age, hits[a:b], t, moved))
            runs.append((a, b))
            velocities.append((vx, vy))
            fast.append(math.hypot(vx, vy) >= self.min_speed)
        # Movers not seen this cycle, carried on at their velocity, unless the scan sees through
        # where they would be now.
        coasting = [
            j
            for j, (_, _, pvx, pvy, page, _, seen, _) in enumerate(prev)
            if not (j in matched or page < 1 or math.hypot(pvx, pvy) < self.min_speed or t - seen > self.coast)
        ]
        coasted, c_lo, c_hi, c_vel = empty, _NO_INDEX, _NO_INDEX, _NO_POINTS
        if coasting:
            segs = [prev[j][5] for j in coasting]
            sizes = np.array([len(seg) for seg in segs], dtype=np.int64)
            c_hi = np.cumsum(sizes)
            c_lo = c_hi - sizes
            c_vel = np.array([prev[j][2:4] for j in coasting])
            coasted = kernels.moved_on(_stacked(segs), c_lo, c_hi, c_vel, dt)
            if now is not None:
                seen_through = kernels.any_in(self._on_free_space(coasted, now), c_lo, c_hi)
                if seen_through.any():  # it is not there
                    keep = ~seen_through
                    coasting = [j for j, kept in zip(coasting, keep.tolist()) if kept]
                    rows = np.repeat(keep, sizes)
                    coasted, sizes, c_vel = np.ascontiguousarray(coasted[rows]), sizes[keep], c_vel[keep]
                    c_hi = np.cumsum(sizes)
                    c_lo = c_hi - sizes
            for q, j in enumerate(coasting):
                pcx, pcy, pvx, pvy, page, _, seen, moved = prev[j]
                seg = coasted[c_lo[q] : c_hi[q]]
                tracks.append((pcx + dt * pvx, pcy + dt * pvy, pvx, pvy, page, seg, seen, moved))
        lo_hi = np.array(runs, dtype=np.int64).reshape(-1, 2)
        vel = np.array(velocities).reshape(-1, 2)
        fixed, moving, moving_v, predicted, coasted_v = kernels.tracked_arrays(
            hits,
            np.ascontiguousarray(lo_hi[:, 0]),
            np.ascontiguousarray(lo_hi[:, 1]),
            vel,
            np.array(fast, dtype=np.bool_),
            coasted,
            c_lo,
            c_hi,
            c_vel,
            self._taus,
        )
        self.prev, self.prev_t = tracks, t
        self._prev_centres = np.array([track[:2] for track in tracks]).reshape(-1, 2)
        self.moving_hits += len(moving)
        return Tracked(fixed, moving, predicted, vel, moving_v, coasted, coasted_v)

    def _scan_before(self, when: float) -> _Scan | None:
        """The newest kept scan taken at or before `when` (the scans are kept in time order:
        found by bisection; looked for from the newest if a clock went back)."""
        scans = self.scans
        if self._in_order:
            i = bisect.bisect_right(self._times, when + 1e-9)
            return scans[i - 1] if i else None
        for scan in reversed(scans):
            if scan.t <= when + 1e-9:
                return scan
        return None

    def _on_free_space(self, hits: np.ndarray, scan: _Scan) -> np.ndarray:
        """Was each hit's place seen free by `scan`: every beam passing within `free_margin` of
        it, sideways, returned from beyond it (or returned nothing)? A beam that only grazes a
        row of posts along its length passes beside their points; the beams just beside it do
        not. Each beam starts where the sensor was at its moment (`_Scan`)."""
        # The beam towards a hit: with one pose per beam, the one whose world direction (its
        # pose's heading plus its angle, increasing along the sweep) is the hit's bearing: the
        # bearing from the middle beam's start first, then from the start of the beam found
        # (the robot moved a few centimetres during the sweep; its turn is in the directions
        # already). That beam first: for almost every hit of a fixed world it stops at or
        # before the hit, and the rest need not be looked at. Out of the LIDAR's reach then,
        # nothing was seen there: a beam with no return says nothing about a place beyond it
        # (a post coming into range is not a mover). Then the beams either side within
        # free_margin of the point (at least one, at most MAX_SIDE; outside the scan: -inf,
        # not free), each one's distance to the point from its own start.
        hits = np.ascontiguousarray(hits, dtype=float).reshape(-1, 2)
        bearing = self._bearings(hits, scan)
        return kernels.on_free_space(hits, bearing, *scan.free_args, self.free_margin, self.range_max)

    def _bearings(self, hits: np.ndarray, scan: _Scan) -> np.ndarray:
        """on_free_space's `bearing`: each hit's direction from the scan's start, or with a pose
        per beam from the start of the beam found that way (numpy's arctan2, vectorised, as the
        kernels' callers all take it)."""
        n = len(hits)
        if self._offsets.shape[1] < n:
            self._offsets = np.empty((2, 2 * n))
        d = self._offsets
        kernels.hit_offsets(hits, scan.ref[0], scan.ref[1], d)
        bearing = np.arctan2(d[1, :n], d[0, :n])
        if scan.per_beam:
            dx, dy = kernels.beam_offsets(hits, bearing, scan.phi, scan.res, scan.ox, scan.oy)
            bearing = np.arctan2(dy, dx)
        return bearing


_TAU = 2 * math.pi
_NONE = np.empty(0)
_NO_POSES = np.empty((0, 3))
_NO_POINTS = np.empty((0, 2))
# a scan's arguments of kernels.on_free_space: x, y, th, a0, res, far, per_beam, phi, ox, oy, pox, poy
_FreeArgs = tuple[
    float, float, float, float, float, np.ndarray, bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]
_NO_INDEX = np.empty(0, dtype=np.int64)
assert MAX_SIDE == kernels.MAX_SIDE


class _Scan:
    """One kept scan, made ready once for the later cycles that look through it: its ranges
    with no return as infinitely far, padded MAX_SIDE beams either side with -inf (outside the
    scan nothing was seen free), its beams' starts (one pose, or one per beam), and, once a
    later cycle needs them (kernels.free_movers makes them), the sorted keys of the `near_old`
    cells its hits are in."""

    __slots__ = (
        "t",
        "hits",
        "a0",
        "res",
        "n",
        "far",
        "ref",
        "per_beam",
        "ox",
        "oy",
        "th",
        "phi",
        "pox",
        "poy",
        "free_args",
        "_cells",
    )

    def __init__(self, t: float, pose, angles, ranges, hits: np.ndarray):
        self.t, self.hits = t, hits
        angles = np.asarray(angles, dtype=float)
        self.n = n = len(angles)
        first, last = float(angles[0]), float(angles[-1])
        self.a0, self.res = a0, res = first, (last - first) / (n - 1)
        poses = np.asarray(pose, dtype=float)
        ranges = np.ascontiguousarray(ranges, dtype=float)
        e = _NONE
        # the ranges with no return as infinitely far; with a pose per beam, each beam's world
        # direction (the headings unwrapped round the middle's) and start
        if poses.ndim == 2:
            if poses.shape != (n, 3):
                raise ValueError(f"beam poses must be one (x, y, heading) per beam ({n}, 3), got {poses.shape}")
            self.far, phi, ordered, pox, poy = kernels.scan_arrays(
                ranges, np.ascontiguousarray(angles), np.ascontiguousarray(poses)
            )
            if not ordered:
                # poses turning faster than the mirror (an estimate that jumped mid-sweep): the
                # beams are not in order, and the scan counts as taken from its middle beam's pose
                poses = poses[n // 2]
        else:
            self.far = kernels.padded_ranges(ranges)
        self.per_beam = poses.ndim == 2
        # free_args: what kernels.on_free_space takes of it, in its order
        if self.per_beam:
            self.ox, self.oy, self.th = poses[:, 0].copy(), poses[:, 1].copy(), poses[:, 2].copy()
            self.phi = phi
            self.pox, self.poy = pox, poy
            self.ref = x, y, th = tuple(poses[n // 2].tolist())
            self.free_args: _FreeArgs = (x, y, th, a0, res, self.far, True, phi, self.ox, self.oy, pox, poy)
        else:
            self.ref = x, y, th = tuple(poses[:3].tolist())
            self.free_args = (x, y, th, a0, res, self.far, False, e, e, e, e, e)
        self._cells: np.ndarray | None = None

    def beam_towards(self, bearing: np.ndarray) -> np.ndarray:
        """The index of the beam pointing nearest `bearing` (world frame, rad); n for a
        bearing outside the scan by more than half a beam."""
        phi, n = self.phi, self.n
        b = phi[0] + (bearing - phi[0] + 0.5 * self.res) % _TAU - 0.5 * self.res
        j = np.minimum(np.maximum(np.searchsorted(phi, b), 1), n - 1)
        j -= (b - phi[j - 1]) < (phi[j] - b)
        j[b > phi[-1] + 0.5 * self.res] = n
        return j


def _stacked(parts: list[np.ndarray]) -> np.ndarray:
    """np.vstack of the parts; the one part itself when there is only one (the usual empty)."""
    return parts[0] if len(parts) == 1 else np.vstack(parts)


def around_robot(tracked: Tracked, pose, half_length: float, half_width: float, keep_off: float = 0.3) -> np.ndarray:
    """The movers' hits now and their predictions, less the predictions within `keep_off` of
    the footprint at `pose`: a prediction over the robot would only pin it where the mover is
    going; it is the field round the rest that moves it out of the way."""
    moving, coasted, pred = tracked.moving, tracked.coasted, tracked.predicted
    if not (len(moving) or len(coasted) or len(pred)):
        return np.empty((0, 2))
    heading = float(pose[2])
    c, s = math.cos(heading), math.sin(heading)
    return kernels.around_robot(
        _points(moving), _points(coasted), _points(pred), float(pose[0]), float(pose[1]), c, s,
        half_length + keep_off, half_width + keep_off,
    )  # fmt: skip


def _points(p: np.ndarray) -> np.ndarray:
    """(N, 2) float64, C-contiguous (what the kernels take)."""
    return np.ascontiguousarray(p, dtype=float).reshape(-1, 2)
