"""The `curlnav` planner: the paper's curl guidance, made complete and safe.

Three layers wrap the unchanged `CurlGuidance` (it still decides the field and the mode):

1. Rotation choice. When dense mode begins, the rotation is the shorter way round the blocking
   group as the current scan shows it (the paper keeps whatever sign it had: its Figure 7). The
   choice is held until the robot has come clearly closer to the goal, so it does not flip-flop
   left and right. Only the group being gone round turns with that rotation: hits beyond the
   robot's path on the other side take the opposite sign and push it forward, not back.
2. Loop and stall escape. A coarse grid remembers when the robot was where. Coming back to a
   cell left long ago without getting closer to the goal is a loop; no progress for a while is
   a stall. Either flips the rotation and follows the obstacles the other way (dense mode
   forced) until the robot is clearly closer to the goal. When both rotations have failed
   twice each since the last progress, the planner reports "no way through".
3. Safety layer. The field's heading is projected onto the nearest heading (pulled a little
   towards the goal's bearing) whose corridor, the robot's width plus a margin, is free far
   enough in the scan; the speed is scaled by the free distance ahead and by the clearance
   around the body; each command is checked by rolling the footprint forward against the
   recent hits, and slowed, or turned into a turn on the spot, a creep, or a stop, before it
   can touch anything (a hit already within the roll-out's margin, a noisy return beside the
   robot in a tight passage, refuses only the moves that come closer to it). It backs up only
   when nothing else is free, slowly, and only along its own track (poses it occupied a moment
   ago). Where that corridor has nothing open, or while
   a route leads through a passage it calls shut, a heading free in the narrower corridor the
   roll-out checks is taken at a creep (squeezing through); a route that made progress in a
   squeeze is followed on until the robot is out of it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import TWO_PI, wrap_angle
from curlnav.guidance import DENSE, CurlGuidance, GuidanceConfig, GuidanceResult
from curlnav.planners import kernels
from curlnav.planners.base import Command, Observation, RobotSpec, Shift, clip_command
from curlnav.planners.localmap import LocalMap, RouteSearch
from curlnav.planners.tracking import MoverTracker, around_robot

_NO_POINTS = np.empty((0, 2))  # shared, never written (read-only, it would be another type to the kernels)


@dataclass(frozen=True)
class CurlnavSettings:
    # Guidance (see docs/tuning.md for how each relates to robot size and speed).
    t0: float = 0.3
    h0: float = 1.0
    s0: float = 1.0  # soft (camera) obstacles as strong as hard ones unless told otherwise
    clearance: float = 0.15  # m: sigma from (max(L, W)/2 + clearance)^2 / ln 2
    pass_margin: float = 0.06  # m each side: gaps wider than width + 2 margins stay sparse
    # Speed.
    cruise_speed: float = 2.0  # m/s in the open
    max_turn_rate: float = 3.0  # rad/s
    turn_gain: float = 3.0  # rad/s per rad of heading error
    turn_in_place: float = math.radians(60)  # heading error beyond which the robot stops to turn
    # Safety layer.
    margin: float = 0.06  # m added around the footprint for the corridors and the roll-out
    goal_weight: float = 0.5  # pull of the goal's bearing against the field's, per radian
    lookahead: float = 0.8  # m of free corridor a heading needs to count as open
    min_lookahead: float = 0.35  # m: the least free corridor accepted when nothing better is open
    brake_time: float = 0.45  # s: speed <= free distance ahead / brake_time
    side_gain: float = 5.0  # m/s per m of side clearance (slow down when squeezing through)
    # Soft (camera) obstacles can be crossed, but a heading whose corridor meets one within
    # soft_lookahead costs this much more (in radians of heading error): the robot goes round
    # them where a free way round is near, and over them where it is not.
    soft_cost: float = 1.0
    soft_lookahead: float = 2.5  # m
    rollout_time: float = 0.6  # s of motion checked ahead for contact
    backup_speed: float = 0.3  # m/s, creeping, and backing out of a dead end along its track
    # Squeezing through: while following a route, or when nothing is open otherwise, a heading
    # whose corridor is free at `squeeze_margin` a side is open too, at `squeeze_cost` more
    # (radians of heading error); along it the robot creeps (at most `backup_speed`) and the
    # roll-out keeps `squeeze_margin` off the footprint (instead of margin / 2).
    squeeze_margin: float = 0.03  # m (margin / 2: the roll-out's own)
    squeeze_cost: float = 0.5
    motor_lag: float = 0.1  # s: time constant of the wheels' response (the roll-out uses it)
    memory_time: float = 4.0  # s that past hits are kept (the LIDAR is blind behind)
    # Loop and stall escape.
    cell: float = 0.5  # m: grid of the visit memory
    loop_age: float = 8.0  # s: a cell left this long ago and entered again is a loop
    stall_time: float = 12.0  # s without getting `progress` closer to the goal is a stall
    max_failures: int = 4  # loops or stalls (each way in turn) before the route is searched
    progress: float = 1.0  # m closer to the goal that counts as progress (and ends an escape)
    # Route: when both rotations have failed, the way out is searched on a local map of the
    # hits of the last `map_memory` seconds (12.8 m round the robot); "no way through" only
    # when that map has no way left, or after `max_routes` routes have failed too.
    map_memory: float = 30.0  # s
    route_margin: float = 0.03  # m added to the half width: the route's clearance from hits
    route_cell: float = 0.05  # m: the map's cells (a cell is closed when all of it is too close)
    route_every: float = 1.0  # s between searches while following a route
    max_routes: int = 6
    route_budget: int = 400  # cells a route search may open per cycle (a cycle stays bounded)
    # Moving returns (planners/tracking.py): hits on something that moves are not remembered,
    # and where they are going over the next `mover_horizon` s is steered round (0: off).
    mover_horizon: float = 1.5
    # The roll-out checks the movers where they will be at each of its moments (a mover's hits
    # moved along its velocity), `mover_margin` m off the footprint. When the command it settles
    # on, held for `evade_time` s, would still meet a mover (one coming at a robot that has
    # stopped in its way, say), the robot gets out of the way instead: of the moves free of
    # fixed hits, the one that keeps the most clearance from the movers over `evade_time`
    # (clearances beyond `evade_clearance` count alike, and then the one nearest the command).
    mover_margin: float = 0.1  # m
    evade_time: float = 1.5  # s (0: no evasion)
    evade_clearance: float = 0.5  # m


_NONE = np.empty(0)  # an absent array, for the kernels (writable: a read-only one is another type)
_FLOAT = np.dtype(float)  # (native float64: another byte order is converted)


def _points(a) -> np.ndarray:
    """`a` as the kernels take points: a C-contiguous float (N, 2) array (itself if it is one)."""
    if type(a) is np.ndarray and a.ndim == 2 and a.dtype == _FLOAT and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=float).reshape(-1, 2)


class CurlnavPlanner:
    name = "curlnav"
    Settings = CurlnavSettings

    def __init__(self, robot: RobotSpec, settings: CurlnavSettings | None = None):
        self.robot = robot
        self.settings = self.s = s = settings or CurlnavSettings()
        kernels.ensure_ready()  # compiled (or loaded) now, not in the first cycle
        # A gap counts as passable when the robot's width and the safety margins fit: the
        # safety layer, not the field, keeps the distance (see docs/tuning.md).
        # The field's size is the body's: its width across (L), its length along (W).
        self.config = GuidanceConfig(
            t0=s.t0,
            h0=s.h0,
            s0=s.s0,
            track=robot.width,
            wheelbase=robot.length,
            clearance=s.clearance,
            pass_width=robot.width + 2 * s.pass_margin,
        )
        self.guidance = CurlGuidance(self.config)
        self.candidates = np.radians(np.arange(-180.0, 180.0, 3.0))
        grid = -math.pi + (TWO_PI / len(self.candidates)) * np.arange(len(self.candidates))
        self._cand_cos, self._cand_sin = np.cos(grid), np.sin(grid)
        self._straight = int(np.argmin(np.abs(self.candidates)))  # the heading straight ahead
        self.half_w = robot.width / 2 + s.margin
        self.front = robot.length / 2 + s.margin
        self._times: dict[tuple[float, int], np.ndarray] = {}  # roll-out sample times by horizon, count
        self._lags: dict[int, np.ndarray] = {}  # and their 1 - exp(-t / motor_lag), by the times' id
        # The roll-out's moments and those of a turn on the spot (half as long), with their lags
        # (`_try_moves`'s rows 0 and 1), and which of _first_free's options turn on the spot (by
        # the options' count: 6, or 9 when driving).
        move, turn = self._horizon_times(s.rollout_time), self._horizon_times(s.rollout_time / 2)
        self._moments = (np.stack([move, turn]), np.stack([self._lag(move), self._lag(turn)]))
        self._turning = {n: np.array([k in (n - 6, n - 1) for k in range(n)], dtype=np.int8) for n in (6, 9)}
        self._evade_grid: tuple[np.ndarray, np.ndarray] | None = None  # _evade's fixed moves
        self._const_rows: tuple = (None, None, None)  # _consts' settings, robot and arrays
        self._corridor_rows: tuple = (None, None, None, None)  # _corridor_rows_now's settings and arrays
        self.map = LocalMap(
            cell=s.route_cell,
            size=round(12.8 / s.route_cell),
            memory_s=s.map_memory,
            radius=robot.width / 2 + s.route_margin,
        )
        self.local_r = np.empty(0)
        self._local = np.empty((0, 2))  # this cycle's recent hits in the robot frame
        self._tight: np.ndarray | None = None  # their free distances in the narrow corridor, once needed
        self.tracker = MoverTracker(horizon=s.mover_horizon) if s.mover_horizon > 0 else None

    # -- state -------------------------------------------------------------------------------

    @property
    def compares_scans(self) -> bool:
        """Whether it compares one scan with the next (its mover tracker, on unless
        `mover_horizon` is 0): the runtime then hands it each scan in the odometry frame too."""
        return self.tracker is not None

    def reset(self, pose: np.ndarray, goal: np.ndarray) -> None:
        self.guidance.reset()
        self.last_result: GuidanceResult | None = None  # the GuidanceResult of the last step (the field it steered by)
        self.last_hits: np.ndarray | None = None
        self.sign = 0.0  # rotation in use: +1 counter-clockwise (obstacle on the left), -1
        self.escape_sign = 0.0  # forced rotation while escaping a loop or a stall
        self.failed: list[float] = []  # rotations that failed since the last progress
        self.best = math.dist(pose[:2], goal)
        # the clock of the observations is the host's (seconds since it booted, not since the
        # run began): every time kept per run starts at the first observation
        self.best_time: float | None = None
        self.visits: dict[tuple[int, int], float] = {}  # cell -> last time seen inside it
        self.cell: tuple[int, int] | None = None
        self.mem = np.empty((0, 4))  # the remembered hits: x, y, time seen, cell key (kernels.remember_cells)
        # the movers' hits and velocities in the robot frame (set each step)
        self.mover_pts = self.mover_vel = _NO_POINTS
        self.last_phi = 0.0
        self.turn_dir = 0.0  # direction of the turn on the spot in progress, 0 when driving
        self.squeezed = False  # creeping along a heading only the narrow corridor calls open
        self.contact_margin = self.s.margin / 2  # the roll-out's margin round the footprint this cycle
        self.trail: deque = deque(maxlen=int(10 / 0.1))  # own recent poses, newest last
        self.events: list[tuple[float, str]] = []
        self.map.reset()
        if self.tracker is not None:
            self.tracker.reset()
        self.routing = False  # following a route on the local map
        self.routes = 0  # routes that failed since the last progress
        self.route_time = -math.inf
        self.waypoint: np.ndarray | None = None
        self.search: RouteSearch | None = None  # the route search under way, if any

    # -- one cycle ---------------------------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        s = self.s
        t, pose, goal = obs.time, obs.pose, obs.goal
        if self.best_time is None:
            self.best_time = t
        x, y, heading = float(pose[0]), float(pose[1]), float(pose[2])
        hits = obs.hits  # the hits that do not move (all of them without the tracker)
        movers = moving_vel = coasted_vel = _NO_POINTS
        n_tracked = 0  # the movers' hits seen now or coasted (their first rows), with velocities
        if self.tracker is not None:  # remember what does not move; see movers and their way
            odom = obs.odom
            if odom is None:  # the beams from the LIDAR on the robot at `pose`, or from each one's pose
                at = pose if obs.beam_poses is None else obs.sensor_poses()
                tracked = self.tracker.update(t, at, obs.angles, obs.ranges, hits, obs.range_max, obs.sensor)
            else:  # on a robot: the scans compared in its odometry frame; what it finds, back in the world frame
                shift = Shift.between(pose, odom.pose)
                at = odom.pose if odom.beam_poses is None else obs.odom_sensor_poses()
                tracked = self.tracker.update(t, at, obs.angles, obs.ranges, odom.hits, obs.range_max, obs.sensor)
                tracked = tracked.shifted(shift.inverse())
            hits = tracked.fixed
            n_tracked = len(tracked.moving) + len(tracked.coasted)
            if n_tracked:  # (and predictions: there are none without these)
                movers = around_robot(tracked, pose, self.robot.length / 2, self.robot.width / 2)
                moving_vel, coasted_vel = tracked.moving_velocity, tracked.coasted_velocity
        # The memory, then the recent hits in the robot frame and their ranges; the movers' hits
        # and velocities there too, for the roll-out's moments; the speed along the heading.
        local = self._remember(t, (x, y, heading), hits, movers, moving_vel, coasted_vel, obs.velocity)
        self.trail.append((x, y, heading))
        n_fixed = len(self.mem)
        self.mover_pts = local[n_fixed : n_fixed + n_tracked] if n_tracked else _NO_POINTS
        self._local = local
        gx, gy = float(goal[0]), float(goal[1])
        dist_goal = math.hypot(x - gx, y - gy)  # (math.dist's value)
        self.map.update(t, pose, hits)
        if len(movers):
            hits = np.vstack([hits, movers])

        if self._watch_progress(t, (x, y), dist_goal):
            # Both rotations failed: look for the way on the map, give up only without one.
            self.failed.clear()
            if self.routing:
                self.routes += 1
            if self.routes >= s.max_routes:
                return self._give_up(t)
            self._start_search(t, pose, goal)
            self.best_time = t  # the route has its own time to make progress
        elif self.routing and self.search is None and t - self.route_time >= s.route_every:
            self._start_search(t, pose, goal)
        if self.search is not None:
            # The search opens at most route_budget cells a cycle; meanwhile the robot goes on
            # as it was (escaping, or towards the last route's waypoint).
            done, waypoint = self.search.advance(s.route_budget)
            if done:
                self.search = None
                if waypoint is None:
                    return self._give_up(t)
                self.waypoint = waypoint
                if not self.routing:
                    self.routing = True
                    self.escape_sign = 0.0
                    self.events.append((t, "route"))

        # 1. The field: the paper's guidance, with our rotation when it is dense.
        res = self.guidance.step(pose[:2], heading, obs.velocity, goal, hits, obs.soft)
        phi_goal = wrap_angle(math.atan2(gy - y, gx - x) - heading)
        if self.routing:
            rotation, mode = 0.0, "route"
        elif self.escape_sign:
            rotation, mode = self.escape_sign, "escape"
        elif res.mode == DENSE:
            if not self.sign:  # chosen once, held until the robot makes progress
                self.sign = self._shorter_way(local, phi_goal, dist_goal)
            rotation, mode = self.sign, "dense"
        else:
            rotation, mode = 0.0, "sparse"
        if rotation:
            if res.mode == DENSE:
                self.guidance.hold_rotation(rotation)
            field, d_hard, d_soft = self._dense_field(obs, rotation, hits)
            # what the logs show: the field this cycle steered by, and the D factors it was
            # made with (so that the logged T + H + S adds up to the logged G)
            res.field, res.d_hard, res.d_soft = field, d_hard, d_soft
        elif self.routing:
            field = self.waypoint - pose[:2]
        else:
            field = res.field
        fx, fy = float(field[0]), float(field[1])
        phi_field = wrap_angle(math.atan2(fy, fx) - heading) if fx != 0.0 or fy != 0.0 else phi_goal
        if rotation:
            res.theta_target = heading + phi_field
        self.last_result = res
        self.last_hits = hits  # the hard hits the field was made from (movers' way included)

        # 2. Safety: the nearest open heading, a speed the free distance allows, a checked move.
        # Where the usual corridor finds nothing open (or a route leads through a passage it
        # calls shut), the corridor the roll-out checks, at a creep: computed when first needed
        # (_tight_free), and with the usual one in one pass while following a route.
        self._tight = None
        free = self._usual_free
        if free is None:
            free = self._free_distance(local)
        if self.routing:
            self._tight = self._narrow_free(local)
        soft_cost = None
        if len(obs.soft):
            soft_free = self._free_distance(self._to_robot(obs.soft, pose))
            soft_cost = s.soft_cost * (soft_free < s.soft_lookahead)
        left, right = self._safe_move(local, n_fixed, free, phi_field, phi_goal, rotation, soft_cost)
        return Command(left, right, mode)

    def _safe_move(
        self,
        local: np.ndarray,
        n_fixed: int,
        free: np.ndarray,
        phi_field: float,
        phi_goal: float,
        rotation: float,
        soft_cost: np.ndarray | None,
    ) -> tuple[float, float]:
        """This cycle's `_open_heading` (the narrow corridor looked at when it is wanted), `_speed`
        along it and `_checked` move, in one call where it can be (kernels.safe_command: the same
        decisions); `local`: the memory's first `n_fixed` points (the fixed hits the roll-out
        checks), then the movers. Returns the wheels' multipliers."""
        s = self.s
        goal_weight = -1.0 if (self.escape_sign or self.routing) else s.goal_weight
        soft = _NONE if soft_cost is None else np.ascontiguousarray(soft_cost, dtype=float)
        known = self._const_rows  # (`_consts`, inline: the same every cycle)
        consts, turning6, turning9 = known[2] if known[0] is s and known[1] is self.robot else self._consts()
        r = self.local_r
        narrow = self._tight  # (while following a route: known already)
        while True:
            status, phi, squeezed, v, omega, k, turn_dir, left, right = kernels.safe_command(
                self.candidates, free, _NONE if narrow is None else narrow, narrow is not None, phi_field,
                self.last_phi, phi_goal, goal_weight, rotation, soft, local, r, n_fixed, self.mover_pts,
                self.mover_vel, self.v_now, self.turn_dir, consts, *self._moments, turning6, turning9,
            )  # fmt: skip
            if status != kernels.NEED_NARROW:
                break
            narrow = self._tight_free()  # nothing open in the usual corridor: the narrow one is looked at
        self.squeezed = squeezed
        self.contact_margin = s.squeeze_margin if squeezed else s.margin / 2
        self.last_phi = phi
        if status == kernels.BACKING_UP:  # backing up only along its own track (`_first_free` from there on)
            v, omega = self._first_free(local[:n_fixed], v, omega, r[:n_fixed], start=k)
        else:
            self.turn_dir = turn_dir
        if len(self.mover_pts) and s.evade_time > 0:  # (`_checked`'s last step)
            v, omega = self._evade(local[:n_fixed], v, omega, r[:n_fixed])
        elif status != kernels.BACKING_UP:
            return left, right
        half = self.robot.track / 2
        return clip_command((v - omega * half) / self.robot.max_speed, (v + omega * half) / self.robot.max_speed)

    def _consts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The settings and sizes `kernels.safe_command` takes (its `consts`, by the kernels' C_
        indices) and _first_free's turns on the spot among 6 and 9 options; worked out once per
        settings and robot."""
        known = self._const_rows
        if known[0] is self.s and known[1] is self.robot:
            return known[2]
        s, robot, K = self.s, self.robot, kernels
        c = np.zeros(K.C_COUNT)
        c[K.C_LOOKAHEAD], c[K.C_MIN_LOOKAHEAD] = s.lookahead, s.min_lookahead
        c[K.C_MID_LOOKAHEAD] = 0.5 * (s.lookahead + s.min_lookahead)
        c[K.C_SQUEEZE_COST], c[K.C_TURN_GAIN], c[K.C_MAX_TURN_RATE] = s.squeeze_cost, s.turn_gain, s.max_turn_rate
        c[K.C_TURN_IN_PLACE], c[K.C_BACKUP_SPEED], c[K.C_CRUISE_SPEED] = s.turn_in_place, s.backup_speed, s.cruise_speed
        c[K.C_BRAKE_TIME], c[K.C_SIDE_GAIN], c[K.C_MARGIN] = s.brake_time, s.side_gain, s.margin
        # Only points that can bring the side clearance's limit below the cruise speed matter:
        # the clearance is at least the range minus the footprint's half diagonal.
        c[K.C_SIDE_BOUND] = (
            math.hypot(robot.length, robot.width) / 2 + s.margin / 2 + max(0.0, (s.cruise_speed - 0.25) / s.side_gain)
        ) + 1e-6
        c[K.C_SQUEEZE_MARGIN], c[K.C_MOTOR_LAG] = s.squeeze_margin, s.motor_lag
        c[K.C_HALF_LENGTH], c[K.C_HALF_WIDTH] = robot.length / 2, robot.width / 2
        c[K.C_MOVER_NEED] = s.margin / 2 + s.mover_margin
        c[K.C_HALF_TRACK], c[K.C_MAX_SPEED], c[K.C_STRAIGHT] = robot.track / 2, robot.max_speed, self._straight
        rows = (c, self._turning[6], self._turning[9])
        self._const_rows = (s, robot, rows)
        return rows

    def _tight_free(self) -> np.ndarray:
        """This cycle's free distances in the roll-out's narrower corridor (`squeeze_margin`)."""
        if self._tight is None:
            self._tight = self._narrow_free(self._local)
        return self._tight

    def _dense_field(self, obs: Observation, rotation: float, hits: np.ndarray | None = None):
        """Dense mode's field with one change: only the group being gone round turns with the
        common rotation. Hits clearly on the other side of the robot's path (beyond its half
        width) take the opposite sign, so that they too push the robot forward instead of
        back (with one sign for all, an obstacle on the far side pushes the robot round it and
        the robot orbits in the open). Soft hits (the camera's) take the same rule. `hits`: the
        hard hits, if not the observation's. Returns the field and the D factors of the hard
        and the soft hits."""
        # G = T0 (r_T - r_0)/|r_T - r_0| + sum_i k_i D_i (y_i - y0, -(x_i - x0)) exp(-r_i^2/sigma^2)
        # (k = H0 for hard hits, S0 for soft ones), as guidance.field_at computes it, without
        # its input checks (these are a scan's hits), in one kernel call. D: the rotation ahead
        # of the motion (+1 goes round with the group on the left, -1 with it on the right), the
        # opposite beyond the half width on the far side.
        cfg = self.config
        hard = obs.hits if hits is None else hits
        try:
            return kernels.dense_field(
                hard, obs.soft, obs.pose, obs.velocity, obs.goal, rotation, self.half_w, cfg.t0, cfg.h0, cfg.s0,
                cfg.sigma2_effective,
            )  # fmt: skip
        except (TypeError, ValueError):  # not the float64 arrays the kernel is compiled for: converted
            hard, soft, pose, velocity, goal = (
                np.array(a, dtype=float) for a in (hard, obs.soft, obs.pose, obs.velocity, obs.goal)
            )
            return kernels.dense_field(
                hard.reshape(-1, 2), soft.reshape(-1, 2), pose, velocity, goal, rotation, self.half_w, cfg.t0, cfg.h0,
                cfg.s0, cfg.sigma2_effective,
            )  # fmt: skip

    # -- loop and stall escape ---------------------------------------------------------------

    def _watch_progress(self, t: float, xy, dist_goal: float) -> bool:
        """Update the visit memory; start or end an escape; True when both ways have failed."""
        s = self.s
        if dist_goal < self.best - s.progress:
            self.best, self.best_time = dist_goal, t
            self.failed.clear()
            if self.escape_sign:
                self.events.append((t, "escape done"))
            self.escape_sign = 0.0
            self.sign = 0.0
            self.visits.clear()
            # A route ends with progress, unless it is leading the robot through a squeeze: the
            # field would turn it round in the passage (its way on is often only the narrow
            # corridor's, and the blind rear looks open); it ends with the next progress.
            if not (self.routing and self.squeezed):
                if self.routing:
                    self.events.append((t, "route done"))
                self.routing = False
                self.search = None
            self.routes = 0
        cell = (math.floor(xy[0] / s.cell), math.floor(xy[1] / s.cell))
        looped = False
        if cell != self.cell:
            last = self.visits.get(cell)
            looped = last is not None and t - last > s.loop_age
            self.cell = cell
        self.visits[cell] = t
        stalled = self.best_time is not None and t - self.best_time > s.stall_time  # (set by step)
        if looped or stalled:
            current = self.escape_sign or self.sign or 1.0
            self.failed.append(current)
            what = "loop" if looped else "stall"
            self.events.append((t, f"{what} with rotation {current:+.0f}"))
            if len(self.failed) >= s.max_failures:
                return True
            self.escape_sign = -current
            self.sign = -current
            self.best_time = t  # give the new rotation its own time
            self.visits = {cell: t}
        return False

    def _start_search(self, t: float, pose, goal) -> None:
        """Begin a search of the local map for the way to the goal (run by the cycles to come)."""
        self.route_time = t
        self.search = self.map.search(t, pose, goal)

    def _give_up(self, t: float) -> Command:
        self.events.append((t, "no way through"))
        # Nothing to follow: a caller that goes on stepping (an open-loop replay after "no way
        # through") gets the field again, not a route to nowhere.
        self.routing = False
        self.search = None
        return Command(0.0, 0.0, mode="no-way-through", gave_up=True)

    def _shorter_way(self, local: np.ndarray, phi_goal: float, dist_goal: float) -> float:
        """The rotation that goes round the blocking group the shorter way, as the scan shows
        it: from the goal's bearing, sweep left and right to the first open heading, and
        compare robot -> edge of the group -> goal on both sides. +1 passes on the right of
        the group (counter-clockwise round it), -1 on the left."""
        # The headings phi_goal +- k * 3 degrees (k = 0 .. 60), from one grid starting at the
        # goal's bearing: k to the left, -k (mod the grid) to the right. Going round on the left
        # keeps the group on the right: clockwise, D = -1 (kernels.shorter_way: the sweep).
        grid = self._free_distance(local, phi_goal)
        need = min(self.s.lookahead * 2, dist_goal)
        return kernels.shorter_way(grid, float(phi_goal), float(dist_goal), float(need), self.front)

    # -- safety layer ------------------------------------------------------------------------

    def _remember(
        self,
        t: float,
        pose: np.ndarray | tuple[float, float, float],
        hits: np.ndarray,
        movers: np.ndarray = _NO_POINTS,
        moving_vel: np.ndarray = _NO_POINTS,
        coasted_vel: np.ndarray = _NO_POINTS,
        velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """Keep the hits of the last `memory_time` seconds near the robot, thinned to one per
        4 cm cell: the rear the LIDAR cannot see was in view a moment ago. Returns the memory
        and then `movers` in the robot frame (their ranges: `local_r`); the first movers'
        velocities (`moving_vel`, then `coasted_vel`) turned into it (`mover_vel`), and the
        world-frame `velocity` along the heading (`v_now`, signed); and the usual corridor's free
        distances of all those points (`_free_distance`'s default grid), for `step`."""
        # Within 3 m and memory_time s; a cell seen now takes the new point (the first new hit
        # in it); the memory keeps each point's cell key, computed once.
        x, y, heading = float(pose[0]), float(pose[1]), float(pose[2])
        c, s = math.cos(heading), math.sin(heading)
        vx, vy = (0.0, 0.0) if velocity is None else (float(velocity[0]), float(velocity[1]))
        # The usual corridor's free distances come out of the same pass (kernels.local_view).
        velocities = _NO_POINTS
        if len(moving_vel) or len(coasted_vel):
            velocities = np.ascontiguousarray(np.vstack([moving_vel, coasted_vel]), dtype=float)
        rows = self._corridor_rows
        usual = rows[1] if rows[0] is self.s else self._corridor_rows_now()[0]
        self.mem, local, self.local_r, self.v_now, free, exact, self.mover_vel = kernels.local_view(
            _points(hits), float(t), self.mem, self.s.memory_time, 3.0, 0.04, _points(movers), velocities, x, y, c, s,
            vx, vy, usual, self.robot.length / 2, 4.0, self._cand_cos, self._cand_sin,
        )  # fmt: skip
        self._usual_free = free if exact else None  # (None: a point on a corridor's edge, numpy's arcs decide)
        return local

    @staticmethod
    def _to_robot(pts: np.ndarray, pose) -> np.ndarray:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        # (c dx + s dy, -s dx + c dy) for each offset (dx, dy): one product with the rotation
        return (pts - pose[:2]) @ np.array(((c, -s), (s, c)))

    def _free_distance(self, local: np.ndarray, phi0: float = -math.pi, margin: float | None = None) -> np.ndarray:
        """For each heading of the regular grid phi0 + k 2 pi / C (k = 0 .. C-1, robot frame;
        the default phi0 gives `self.candidates`), how far the robot's front can drive along it
        before its corridor (width + margins) meets a hit; 0 if something already sits beside it.
        `margin`: the margin round the footprint, if not the setting's (`self.half_w`, `self.front`).

        A point at range r and bearing theta lies in the corridor of heading phi when
        |r sin(theta - phi)| < half width, that is |theta - phi| < asin(half width / r): a
        contiguous run of grid headings, found by two roundings. So only the (point, heading)
        pairs that matter are computed (a few per point), not points x headings. The points
        so close that they can lie in the corridor of a heading they are behind take the plain
        test on every heading."""
        reach = 4.0
        if len(local) == 0:
            return np.full(len(self.candidates), reach)
        local = np.ascontiguousarray(local, dtype=float)
        r = np.hypot(local[:, 0], local[:, 1])
        hw, front, r_close, r_far = self._corridor(margin)
        # Beyond r_close = hypot(half width, half length) a point is in no corridor it is behind;
        # in a corridor, along > sqrt(r^2 - half width^2): beyond r_far none is in reach.
        # r cos(theta - phi_k) = x cos(phi_k) + y sin(phi_k): a table per heading, no cosine
        # per (point, heading) pair.
        cos_k, sin_k = self._grid_trig(phi0)
        half_length = self.robot.length / 2
        free, exact = kernels.corridor_free(local, r, phi0, hw, front, r_close, r_far, half_length, reach, cos_k, sin_k)
        if exact:
            return free
        # A point within rounding of a corridor's edge: numpy's arcs decide, as they always have.
        rel = np.arctan2(local[:, 1], local[:, 0])
        rel -= phi0
        half = np.arcsin(hw / np.maximum(r, hw))  # (points within hw take the plain test)
        return kernels.free_distance(local, r, rel, half, r_close, r_far, hw, front, half_length, reach, cos_k, sin_k)

    def _corridor(self, margin: float | None = None) -> tuple[float, float, float, float]:
        """Half width, front, r_close and r_far (see `_free_distance`) of the corridor with
        `margin` round the footprint (None: the setting's, `self.half_w` and `self.front`)."""
        cache = self.__dict__.setdefault("_corridors", {})
        geo = cache.get(margin)
        if geo is None:
            hw, front = self.half_w, self.front
            if margin is not None:
                hw, front = self.robot.width / 2 + margin, self.robot.length / 2 + margin
            geo = cache[margin] = (hw, front, math.hypot(hw, self.robot.length / 2), math.hypot(4.0 + front, hw))
        return geo

    def _narrow_free(self, local: np.ndarray) -> np.ndarray:
        """The free distance in the narrower corridor the roll-out checks (`squeeze_margin` a
        side). A hit already that close to the footprint where the robot stands narrows it by
        the footprint only: the roll-out lets the robot slide past such a hit, not come closer
        (`_collides_fixed`), and the heading along the passage must stay open for that."""
        s = self.s
        if len(local):
            narrow, exact = self._corridors_free(local)
            if exact:
                return narrow
        close = self._box_distance(local[:, 0], local[:, 1]) < s.squeeze_margin
        if not close.any():
            return self._free_distance(local, margin=s.squeeze_margin)
        free = self._free_distance(local[~close], margin=s.squeeze_margin)
        return np.minimum(free, self._free_distance(local[close], margin=0.0))

    def _corridor_rows_now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The usual, the squeeze and the bare corridor's (half width, front, r_close, r_far),
        as arrays for the kernels (worked out once per settings)."""
        s = self.s
        known = self._corridor_rows
        if known[0] is not s:
            usual, squeeze, bare = (np.array(self._corridor(m)) for m in (None, s.squeeze_margin, 0.0))
            known = self._corridor_rows = (s, usual, squeeze, bare)
        return known[1], known[2], known[3]

    def _corridors_free(self, local: np.ndarray) -> tuple[np.ndarray, bool]:
        """kernels.corridors_free on this planner's narrow corridors: (narrow, exact)."""
        s = self.s
        _, squeeze, bare = self._corridor_rows_now()
        local = np.ascontiguousarray(local, dtype=float)
        return kernels.corridors_free(
            local, np.hypot(local[:, 0], local[:, 1]), self._cand_cos, self._cand_sin, squeeze, bare,
            self.robot.length / 2, self.robot.width / 2, s.squeeze_margin, 4.0,
        )  # fmt: skip

    def _grid_trig(self, phi0: float) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the headings phi0 + k 2 pi / C (the default grid's kept)."""
        if phi0 == -math.pi:
            return self._cand_cos, self._cand_sin
        phis = phi0 + (TWO_PI / len(self.candidates)) * np.arange(len(self.candidates))
        return np.cos(phis), np.sin(phis)

    def _open_heading(
        self,
        free: np.ndarray,
        phi_field: float,
        phi_goal: float,
        rotation: float,
        soft_cost: np.ndarray | None = None,
        tight=None,
    ) -> tuple[float, bool]:
        """The candidate heading nearest the field's that is open; with a rotation in force,
        ties and near-ties go its way (+1: to the right of the blocked heading). `tight()`, if
        given, is the free distance in the narrower corridor the roll-out checks (half the
        margin): it is looked at while following a route (the route was searched with about
        that clearance) and where the usual corridor has nothing open. A heading open only
        there costs `squeeze_cost` more. Returns the heading and whether it is open only in
        the narrow corridor (the robot then creeps)."""
        s = self.s
        # The cost of each candidate (kernels.open_heading): its offset from the field's heading;
        # with a rotation, a small bias to the side the rotation goes round keeps the choice
        # from flipping; heading changes towards the previous choice are cheaper (no
        # flip-flopping); the goal's bearing pulls too (a way towards the goal that opens is
        # taken), but not while escaping: then the robot follows the obstacles, as a bug does.
        # Then the cheapest heading open at the lookahead, at less, at the least; else the freest.
        goal_weight = -1.0 if (self.escape_sign or self.routing) else s.goal_weight
        soft = _NONE if soft_cost is None else np.ascontiguousarray(soft_cost, dtype=float)
        needs = (s.lookahead, 0.5 * (s.lookahead + s.min_lookahead), s.min_lookahead)
        narrow = None
        if tight is not None and self.routing:
            narrow = tight()
        while True:
            k, squeeze = kernels.open_heading(
                self.candidates, free, _NONE if narrow is None else narrow, narrow is not None, tight is not None,
                float(phi_field), float(self.last_phi), float(phi_goal), goal_weight, float(rotation), soft,
                needs, s.min_lookahead, s.squeeze_cost,
            )  # fmt: skip
            if k >= 0:
                return float(self.candidates[k]), bool(squeeze)
            narrow = tight()  # nothing open in the usual corridor: the narrow one is looked at

    def _speed(self, local: np.ndarray, free: np.ndarray, phi: float, squeezed: bool = False) -> tuple[float, float]:
        """Forward speed and turn rate to follow heading `phi` (robot frame); `squeezed`: through
        a passage only the narrow corridor calls open (`free` is then that corridor's), at most
        at the creep speed. The speed is at most the free distance ahead over `brake_time`;
        squeezing between obstacles, it slows down with the clearance around the body; it
        falls with the heading error, to 0 beyond `turn_in_place` (kernels.speed)."""
        local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
        r = np.hypot(local[:, 0], local[:, 1])
        v, omega = kernels.speed(float(phi), float(free[self._straight]), squeezed, local, r, self._consts()[0])
        return v, omega

    def _horizon_times(self, horizon: float, count: int = 6) -> np.ndarray:
        ts = self._times.get((horizon, count))
        if ts is None:
            ts = self._times[(horizon, count)] = np.linspace(0.0, horizon, count + 1)[1:]
        return ts

    def _lag(self, ts: np.ndarray) -> np.ndarray:
        """1 - exp(-ts / motor_lag) for a horizon's moments (the roll-out's lag of the wheels)."""
        lag = self._lags.get(id(ts))
        if lag is None:
            lag = self._lags[id(ts)] = 1.0 - np.exp(-ts / self.s.motor_lag)
        return lag

    def _collides_fixed(
        self, local: np.ndarray, v: float, omega: float, horizon: float, dist: np.ndarray | None = None
    ) -> bool:
        """Does the footprint plus the roll-out's margin meet one of the fixed hits `local`
        within `horizon` seconds of the command (v, omega)? A hit already within the margin
        where the robot stands (a noisy return beside it in a tight passage, most often)
        refuses only the moves that bring the footprint closer to it: standing still there is
        no safer than sliding past it, and keeps the robot there until the time runs out.
        Every other hit keeps the margin. (The rule `_try_moves` applies, for one move.)"""
        ts = self._horizon_times(horizon)
        local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
        r = np.hypot(local[:, 0], local[:, 1]) if dist is None else np.ascontiguousarray(dist, dtype=float)
        a, b = self.robot.length / 2 + self.contact_margin, self.robot.width / 2 + self.contact_margin
        return kernels.fixed_contact(
            local, r, float(v), float(omega), float(self.v_now), self.s.motor_lag, ts, self._lag(ts), a, b,
            self.robot.length / 2, self.robot.width / 2,
        )  # fmt: skip

    def _try_moves(
        self,
        local: np.ndarray,
        dist: np.ndarray,
        vs: np.ndarray,
        ws: np.ndarray,
        which: np.ndarray,
        start: int = 0,
        movers: bool = True,
        moments: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> int:
        """The first of the moves (vs[k], ws[k]) from `start` on that meets no fixed hit and
        comes no closer than `mover_margin` to a mover where it will be, -1 if none; each checked over the moments moments[0][which[k]] (default: 0 the
        roll-out's, 1 a turn on the spot's, half as long); `movers`: the movers checked too.
        `local` and `dist`: float arrays, C-contiguous."""
        s, robot, margin = self.s, self.robot, self.contact_margin
        ts2, lag2 = self._moments if moments is None else moments
        return kernels.first_free(
            local, dist, self.mover_pts if movers else _NO_POINTS, self.mover_vel, vs, ws, which, ts2, lag2, start,
            self.v_now, s.motor_lag, robot.length / 2 + margin, robot.width / 2 + margin, robot.length / 2,
            robot.width / 2, s.margin / 2 + s.mover_margin,
        )  # fmt: skip

    def _box_distance(self, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Signed distance of the points (u, w) (robot frame) from the footprint: > 0 outside,
        < 0 inside (by how far the nearest side is)."""
        du = np.abs(u) - self.robot.length / 2
        dw = np.abs(w) - self.robot.width / 2
        return np.hypot(np.maximum(du, 0.0), np.maximum(dw, 0.0)) + np.minimum(np.maximum(du, dw), 0.0)

    def _checked(self, local: np.ndarray, v: float, omega: float, phi: float, dist: np.ndarray | None = None):
        """The command, slowed or replaced so that the roll-out touches nothing: slower; turning
        on the spot (checked over a shorter time: a turn stops within a cycle or two); creeping
        forward while turning, when the spot is too tight to turn on; backing out along its own
        track; turning the other way round; a stop. Then, with movers about, out of their way
        if that command would not keep clear of them (`_evade`)."""
        v, omega = self._first_free(local, v, omega, dist)
        if len(self.mover_pts) and self.s.evade_time > 0:
            v, omega = self._evade(local, v, omega, dist)
        return v, omega

    def _first_free(self, local: np.ndarray, v: float, omega: float, dist: np.ndarray | None, start: int = 0):
        """The first of the options (`_checked`) from `start` on that the roll-out finds free."""
        s = self.s
        # The options in order (kernels.move_options): the command, slowed; turning on the spot
        # (checked over half the roll-out's time: a turn stops within a cycle or two); creeping
        # while turning, half turning, straight; backing up along its own track; turning the
        # other way. A turn on the spot that had to go the long way round keeps going that way:
        # switching back each time the short way frees up a little is a flip-flop.
        vs, ws = kernels.move_options(float(v), float(omega), float(self.turn_dir), s.backup_speed)
        local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
        if dist is None:
            dist = np.hypot(local[:, 0], local[:, 1])
        which = self._turning[len(vs)]
        k = start
        while True:
            k = self._try_moves(local, np.ascontiguousarray(dist, dtype=float), vs, ws, which, start=k)
            if k < 0:
                return 0.0, 0.0
            v_try, w_try = float(vs[k]), float(ws[k])
            if v_try >= 0 or self._retraces(v_try * s.rollout_time):
                self._note_turn(v_try, w_try)
                return v_try, w_try
            k += 1  # backing up only along its own track

    def _note_turn(self, v: float, omega: float) -> None:
        if v == 0.0 and omega:
            self.turn_dir = math.copysign(1.0, omega)
        elif v > 0.0:
            self.turn_dir = 0.0

    def _evade(self, local: np.ndarray, v: float, omega: float, dist: np.ndarray | None):
        """Keep the command when, held for `evade_time`, it stays `mover_margin` clear of every
        mover. Otherwise (a mover will reach the robot where it is going, or where it stands),
        take the move that keeps clear of the movers longest over that time and, among those
        that keep clear all of it, the one with the most clearance (beyond `evade_clearance`
        all count alike, and the one nearest the command wins). The moves: the command slowed,
        standing, a grid of forward speeds and turn rates, and straight back along its own
        track; each free of fixed hits over the usual roll-out."""
        s = self.s
        ts = self._horizon_times(s.evade_time, max(6, round(s.evade_time / 0.05)))
        need = s.margin / 2 + s.mover_margin
        cap = max(s.evade_clearance, need)  # clearances beyond count alike
        half_length, half_width = self.robot.length / 2, self.robot.width / 2
        lag = self._lag(ts)
        movers = self.mover_pts, self.mover_vel
        # whether the command comes too close (no clearance beyond `need` asked for)
        command = np.array([v]), np.array([omega])
        lasts, _ = kernels.mover_scores(
            *movers, *command, self.v_now, s.motor_lag, ts, lag, half_length, half_width, need, need
        )
        if lasts[0] == len(ts):
            return v, omega
        vs, ws = self._evade_moves(v, omega)
        # how many of the moments each move stays clear before it first comes too close, and
        # its least clearance (up to evade_clearance)
        lasts, least = kernels.mover_scores(
            *movers, vs, ws, self.v_now, s.motor_lag, ts, lag, half_length, half_width, need, cap
        )
        least = np.minimum(least, s.evade_clearance)
        # nearest the command, as a fraction of the speed and turn ranges (a tie-break only)
        near = np.abs(vs - v) / s.cruise_speed + np.abs(ws - omega) / (2 * s.max_turn_rate)
        order = np.lexsort((near, -np.round(least, 2), -lasts))
        vs, ws = vs[order], ws[order]
        if dist is None:
            local = np.ascontiguousarray(local, dtype=float).reshape(-1, 2)
            dist = np.hypot(local[:, 0], local[:, 1])
        which = (vs == 0.0).view(np.int8)  # standing: checked as a turn on the spot
        k = 0
        while True:  # the first free of fixed hits, in that order
            k = self._try_moves(local, dist, vs, ws, which, start=k, movers=False)
            if k < 0:
                return v, omega
            v_try, w_try = float(vs[k]), float(ws[k])
            if v_try >= 0 or self._retraces(v_try * s.rollout_time):
                self._note_turn(v_try, w_try)
                return v_try, w_try
            k += 1

    def _evade_moves(self, v: float, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """_evade's moves: the command slowed and stopped, then the grid (kept), then back."""
        s = self.s
        grid = self._evade_grid
        if grid is None:
            top, rate = s.cruise_speed, s.max_turn_rate
            speeds = (0.0, s.backup_speed, 0.35 * top, 0.65 * top, top)
            moves = [(sp, w) for sp in speeds for w in (-rate, -rate / 2, 0.0, rate / 2, rate)]
            moves.append((-s.backup_speed, 0.0))
            grid = self._evade_grid = (
                np.array([0.0] * 4 + [m[0] for m in moves]),
                np.array([0.0] * 4 + [m[1] for m in moves]),
            )
        vs, ws = grid[0].copy(), grid[1].copy()
        vs[:4] = (v * 1.0, v * 0.6, v * 0.3, v * 0.0)
        ws[:4] = omega
        return vs, ws

    def _retraces(self, distance: float) -> bool:
        """Would backing up `distance` (< 0) keep the robot on poses it has itself occupied a
        moment ago (so the footprint is known to fit there, blind spot or not)?"""
        if len(self.trail) < 2:
            return False
        trail = np.array(self.trail)
        x, y, th = trail[-1]
        for d in np.linspace(0.0, distance, 4)[1:]:
            px, py = x + d * math.cos(th), y + d * math.sin(th)
            close = np.hypot(trail[:, 0] - px, trail[:, 1] - py) < 0.08
            close &= np.abs(wrap_angle(trail[:, 2] - th)) < 0.2
            if not close.any():
                return False
        return True
