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

import math

import numpy as np

from curlnav.planners import kernels
from curlnav.planners.base import Shift

_NO_POINTS = np.empty((0, 2))  # shared by every Tracked without movers: never written
_NO_INDEX = np.empty(0, dtype=np.int64)


class Tracked:
    """One cycle's hits, split: `fixed` (remembered as before), `moving` (seen now, never
    remembered), `predicted` (where the movers will be over the horizon).

    `velocities`: (K, 2) of the mover segments, m/s. `moving_velocity`: (len(moving), 2) each
    mover hit's velocity (its segment's; 0 below `min_speed` or before a segment has been
    followed for two cycles), m/s: where a hit will be at a moment tau ahead is moving + tau *
    moving_velocity (the planner's roll-out checks that, moment by moment). `coasted`: movers
    not seen this cycle (gone behind the robot, where the LIDAR is blind, or behind
    something), carried on at their velocity for up to `coast` s unless the scan sees through
    where they would be: their hits moved on; `coasted_velocity` those hits' velocities.
    (A plain class with slots: made every cycle, it costs less than a dataclass with default
    factories.)"""

    __slots__ = ("fixed", "moving", "predicted", "velocities", "moving_velocity", "coasted", "coasted_velocity")

    def __init__(
        self,
        fixed: np.ndarray,
        moving: np.ndarray,
        predicted: np.ndarray,
        velocities: np.ndarray,
        moving_velocity: np.ndarray = _NO_POINTS,
        coasted: np.ndarray = _NO_POINTS,
        coasted_velocity: np.ndarray = _NO_POINTS,
    ):
        self.fixed, self.moving, self.predicted, self.velocities = fixed, moving, predicted, velocities
        self.moving_velocity, self.coasted, self.coasted_velocity = moving_velocity, coasted, coasted_velocity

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
SCANS = 64  # scans kept (the oldest dropped): over a second at the LIDAR's 40 Hz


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
        # floats, as the kernels were compiled for (an int would compile another version)
        self.horizon, self.lookback, self.free_margin = float(horizon), float(lookback), float(free_margin)
        self.min_lookback = float(min_lookback)
        self.coast = float(coast)
        self.near_old = float(near_old)
        self.gap, self.max_size, self.min_speed = float(gap), float(max_size), float(min_speed)
        self._taus = np.linspace(0.0, horizon, 5)[1:].copy()  # the horizon's moments
        kernels.ensure_ready()  # compiled (or loaded) now, not in the first cycle
        # The state, in two flat arrays the kernels read and write (laid out as
        # kernels.tracker_views says): the kept scans, a ring of SCANS + 1 slots (the layout is
        # described in kernels), and the work arrays of a cycle (the candidate segments and
        # their centres, each hit on free space) and last cycle's mover centres; grown (`_room`)
        # to the most beams and hits seen.
        settings = (self.lookback, self.min_lookback, self.free_margin, self.near_old, self.gap, self.max_size)
        self._f, self._i = kernels.tracker_state(SCANS + 1, 2 * MAX_SIDE, 0, settings)
        self._beams_room = self._hits_room = 0
        self._views()
        self._still = Tracked(_NO_POINTS, _NO_POINTS, _NO_POINTS, _NO_POINTS)  # update's answer when nothing moves
        self._usual_types = True  # update's inputs the arrays kernels.track_scan takes as they are
        self.reset()

    def _views(self) -> None:
        """The state's arrays by name (views into it)."""
        views = kernels.tracker_views(self._f, self._i)
        self._meta, self._beams, self._cand_centre, self._centres, self._imeta, self._cells, self._cand = views[:7]
        self._ring = self._i[kernels.I_HEAD_SLOT : kernels.I_COUNT + 1]  # the next slot, how many scans are kept

    def reset(self) -> None:
        self._ring[:] = 0  # no scan kept
        self._i[kernels.I_HAS_T] = self._i[kernels.I_CENTRES] = 0  # no cycle yet, no centres
        self._f[kernels.F_RANGE_MAX] = math.inf
        self._scan_hits: list[np.ndarray] = [_NO_POINTS] * (SCANS + 1)  # each slot's scan's hits
        # last cycle's movers: centre, velocity, cycles tracked, hits, when last seen, when last
        # seen moving (on free space, or at `min_speed` or more): (cx, cy, vx, vy, cycles, hits,
        # seen, moved); their centres are the first rows of the state's `centres` too
        self.prev: list[tuple[float, float, float, float, int, np.ndarray, float, float]] = []
        self.moving_hits = 0  # hits taken for movers since the reset (a fixed world's run: 0)

    @property
    def prev_t(self) -> float | None:
        """The time of the last cycle (None: none since the reset)."""
        return float(self._f[kernels.F_PREV_T]) if self._i[kernels.I_HAS_T] else None

    @prev_t.setter
    def prev_t(self, t: float | None) -> None:
        self._i[kernels.I_HAS_T] = t is not None
        self._f[kernels.F_PREV_T] = 0.0 if t is None else t

    @property
    def range_max(self) -> float:
        """How far a beam of the last scan that returned nothing saw (its `range_max`)."""
        return float(self._f[kernels.F_RANGE_MAX])

    @range_max.setter
    def range_max(self, reach: float) -> None:
        self._f[kernels.F_RANGE_MAX] = reach

    def update(
        self,
        t: float,
        pose,
        angles: np.ndarray,
        ranges: np.ndarray,
        hits: np.ndarray,
        range_max: float = math.inf,
        sensor: tuple[float, float] = (0.0, 0.0),
    ) -> Tracked:
        """`pose`: where the beams start: (3,) (or a tuple) the LIDAR's position and the robot's
        heading for the whole scan, or the robot's pose with the LIDAR mounted at `sensor` on
        it (robot frame: Observation.sensor_pose's arithmetic, in the kernel); or (S, 3) one
        per beam (where the sensor was at each beam's moment; `sensor` is not used then);
        `range_max`: how far a beam that returned nothing saw (the LIDAR's reach).

        A cycle where nothing moves (every cycle in a fixed world) answers with the tracker's
        own Tracked, `fixed` the hits and nothing else, refilled by every such cycle (no
        object made): what is needed of it is to be taken before the next update."""
        # The older scan (about `lookback` ago; just started: the first scan, once it is
        # `min_lookback` old, until one is `lookback` old, so that a mover crossing the way in
        # the first second is seen in time), and this one kept. Which hits are on free space
        # (`_on_free_space`) then, less those near a hit of the old scan (`near_old`: a beam
        # grazing a post's edge from the old pose can pass beside a point of it; the post's
        # old hits are near). Then the segments along the scan (consecutive hits closer than
        # `gap`), all at once: each one's size, how many of its hits are on free space, the
        # nearest of last cycle's movers and whether it is within the gate. A mover: short
        # enough to be one body, and enough of it on free space now, or the continuation of
        # one. All in one kernel call (the usual inputs, float64 arrays, as they come); only
        # the candidate segments are looked at one by one.
        if self._usual_types:
            try:
                old, now, nc = kernels.track_scan(
                    t, pose, sensor[0], sensor[1], angles, ranges, hits, range_max, self._f, self._i
                )  # fmt: skip
            except (TypeError, ValueError):
                # not the arrays the kernel is compiled for (finding that out is slow): this
                # caller's inputs are converted from now on
                self._usual_types = False
                old, now, nc = -1, -1, _BAD_POSES
        else:
            old, now, nc = -1, -1, _BAD_POSES
        if nc != _STILL:
            if nc <= _NO_ROOM:  # more beams or hits than the state holds, or other inputs
                hits, (old, now, nc) = self._track_converted(t, pose, sensor, angles, ranges, hits, range_max)
            if nc == _NEED_CELLS:  # a hit on free space, and the older scan's cells not made yet
                nc = kernels.near_movers(hits, old, self._scan_hits[old], self._f, self._i)
        if now >= 0:
            self._scan_hits[now] = hits
        if nc == _STILL:
            # no older scan yet, or nothing moves (a fixed world's every cycle): the tracker's
            # own answer for that, refilled
            if self.prev:
                self.prev = []
            still = self._still
            still.fixed = hits
            return still
        dt = float(self._f[kernels.F_DT])  # since the last cycle (0 for the first)
        prev = self.prev if dt > 0 else []
        empty = np.empty((0, 2))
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
            if now >= 0:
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
        self.prev = tracks
        if len(tracks) > self._hits_room:
            self._room(0, len(tracks))
        if tracks:
            self._centres[: len(tracks)] = [track[:2] for track in tracks]
        self._i[kernels.I_CENTRES] = len(tracks)
        self.moving_hits += len(moving)
        return Tracked(fixed, moving, predicted, vel, moving_v, coasted, coasted_v)

    def _on_free_space(self, hits: np.ndarray, slot: int) -> np.ndarray:
        """Was each hit's place seen free by the kept scan in `slot`: every beam passing within
        `free_margin` of it, sideways, returned from beyond it (or returned nothing)? A beam
        that only grazes a row of posts along its length passes beside their points; the beams
        just beside it do not. Each beam starts where the sensor was at its moment.

        The beam towards a hit: with one pose per beam, the one whose world direction (its
        pose's heading plus its angle, increasing along the sweep) is the hit's bearing: the
        bearing from the middle beam's start first, then from the start of the beam found (the
        robot moved a few centimetres during the sweep; its turn is in the directions
        already). That beam first: for almost every hit of a fixed world it stops at or before
        the hit, and the rest need not be looked at. Out of the LIDAR's reach then, nothing
        was seen there: a beam with no return says nothing about a place beyond it (a post
        coming into range is not a mover). Then the beams either side within free_margin of
        the point (at least one, at most MAX_SIDE; outside the scan: -inf, not free), each
        one's distance to the point from its own start (kernels._hit_free)."""
        hits = _points(hits)
        out = np.empty(len(hits), dtype=np.bool_)
        kernels.free_in_scan(hits, slot, self._beams, self._meta, self._imeta, self.free_margin, self.range_max, out)
        return out

    def newest_slot(self) -> int:
        """The ring slot of the newest kept scan (-1: none kept)."""
        head, count = self._ring.tolist()
        return (head - 1) % (SCANS + 1) if count else -1

    def _room(self, beams: int, hits: int) -> None:
        """The state grown to hold scans of `beams` beams and `hits` hits (room for as many
        hits as beams at least, a scan's most, and for twice as many as before: they vary
        from scan to scan), the kept scans, the numbers and last cycle's centres copied over."""
        nb = max(beams, self._beams_room)
        nh = max(hits, self._hits_room, nb)
        if hits > self._hits_room:
            nh = max(nh, 2 * self._hits_room)
        f, i, meta, kept, centres, imeta, cells = (
            self._f, self._i, self._meta, self._beams, self._centres, self._imeta, self._cells
        )  # fmt: skip
        self._f, self._i = kernels.tracker_state(
            SCANS + 1, nb + 2 * MAX_SIDE, nh, f[kernels.F_LOOKBACK : kernels.F_MAX_SIZE + 1]
        )
        self._f[: kernels.F_HEAD] = f[: kernels.F_HEAD]
        self._i[: kernels.I_HEAD] = i[: kernels.I_HEAD]
        self._i[kernels.I_WIDTH], self._i[kernels.I_ROOM] = nb + 2 * MAX_SIDE, nh
        self._views()
        self._meta[:] = meta
        self._beams[:, :, : kept.shape[2]] = kept
        self._centres[: len(centres)] = centres
        self._imeta[:] = imeta
        self._cells[:, : cells.shape[1]] = cells
        self._beams_room, self._hits_room = nb, nh

    def _track_converted(self, t, pose, sensor, angles, ranges, hits, range_max):
        """kernels.track_scan on inputs made what it takes (float64 arrays, C-contiguous and
        writable; the poses checked), in a state with room for them; returns the hits as
        converted and its answer."""
        hits, angles, ranges = _usual(hits, 2), _usual(angles, 1), _usual(ranges, 1)
        n = len(angles)
        poses = np.require(pose, dtype=float, requirements=("C", "W"))
        if poses.ndim == 2:
            if n >= 2 and poses.shape != (n, 3):
                raise ValueError(f"beam poses must be one (x, y, heading) per beam ({n}, 3), got {poses.shape}")
        elif poses.shape != (3,):
            raise ValueError(f"a pose must be (x, y, heading), got shape {poses.shape}")
        ox, oy = (float(v) for v in sensor)
        if n > self._beams_room or len(hits) > self._hits_room:
            self._room(n, len(hits))
        return hits, kernels.track_scan(
            float(t), poses, ox, oy, angles, ranges, hits, float(range_max), self._f, self._i
        )


assert MAX_SIDE == kernels.MAX_SIDE


def _stacked(parts: list[np.ndarray]) -> np.ndarray:
    """np.vstack of the parts; the one part itself when there is only one (the usual empty)."""
    return parts[0] if len(parts) == 1 else np.vstack(parts)


def around_robot(tracked: Tracked, pose, half_length: float, half_width: float, keep_off: float = 0.3) -> np.ndarray:
    """The movers' hits now and their predictions, less the predictions within `keep_off` of
    the footprint at `pose`: a prediction over the robot would only pin it where the mover is
    going; it is the field round the rest that moves it out of the way."""
    moving, coasted, pred = tracked.moving, tracked.coasted, tracked.predicted
    if not (len(moving) or len(coasted) or len(pred)):
        return _NO_POINTS
    heading = float(pose[2])
    c, s = math.cos(heading), math.sin(heading)
    return kernels.around_robot(
        _points(moving), _points(coasted), _points(pred), float(pose[0]), float(pose[1]), c, s,
        half_length + keep_off, half_width + keep_off,
    )  # fmt: skip


def _points(p) -> np.ndarray:
    """(N, 2) float64, C-contiguous (what the kernels take): `p` itself when it is one."""
    if type(p) is np.ndarray and p.ndim == 2 and p.shape[1] == 2 and p.dtype == _F8 and p.flags.c_contiguous:
        return p
    return np.ascontiguousarray(p, dtype=float).reshape(-1, 2)


def _usual(a, ndim: int) -> np.ndarray:
    """`a` as the kernels take it: float64, C-contiguous, writable; (N, 2) points (ndim 2) or
    (N,) values (ndim 1); `a` itself when it is one."""
    a = np.require(a, dtype=float, requirements=("C", "W"))
    if ndim == 2 and (a.ndim != 2 or a.shape[1] != 2):
        a = a.reshape(-1, 2)
    elif ndim == 1 and a.ndim != 1:
        a = a.reshape(-1)
    return a


_F8 = np.dtype(np.float64)
_STILL, _NEED_CELLS, _NO_ROOM, _BAD_POSES = kernels.STILL, kernels.NEED_CELLS, kernels.NO_ROOM, kernels.BAD_POSES
