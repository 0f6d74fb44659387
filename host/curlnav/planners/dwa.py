"""The `dwa` planner: the dynamic window approach (Fox, Burgard, Thrun 1997), the local planner
of ROS's base_local_planner and Nav2's DWB, as a baseline users know.

Every cycle:
1. The dynamic window: the (v, omega) pairs the robot can reach within one control period from
   the speed and turn rate it has now (its accelerations bound them), within its limits (the
   outer wheel no faster than the top speed), sampled on a v_samples x w_samples grid.
2. Roll-out: each pair held for `horizon` seconds is an arc; the robot's rectangular footprint
   is placed along it every `rollout_step` seconds and checked against the current scan's hits
   (no memory, as the baseline is fed). An arc whose footprint comes within `margin` of a hit is
   rejected.
3. Score, lowest wins (each term in [0, 1] or [-1, 1], weighted):
       goal_weight      x (distance to the goal at the arc's end - now) / (top speed x horizon)
     + heading_weight   x |bearing of the goal from the arc's end - heading there| / pi
     + clearance_weight x max(0, 1 - clearance of the arc's centre line / clearance_scale)
     + speed_weight     x (1 - v / top speed)
     + dist_weight      x max(0, 1 - free length along the arc / dist_scale)
   the last is Fox's "dist": the way along the arc's whole circle (not only the horizon) before
   the body's corridor meets a hit, so an arc that would end at a wall beyond the horizon costs.
4. Recovery, as DWB's are (simply): when no arc is admissible, turn on the spot towards the
   goal if the turn is free (the other way if only that one is), else stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.errors import SettingError
from curlnav.geometry import wrap_angle
from curlnav.planners.base import Command, Observation, RobotSpec, clip_command


@dataclass(frozen=True)
class DwaSettings:
    cruise_speed: float = 1.5  # m/s, the forward limit (the robot's own is 2.0)
    max_turn_rate: float = 2.0  # rad/s
    accel: float = 3.0  # m/s^2: the window is v_now +- accel x period
    turn_accel: float = 8.0  # rad/s^2
    v_samples: int = 6
    w_samples: int = 13
    horizon: float = 1.6  # s each sample is rolled out for
    rollout_step: float = 0.1  # s between footprint checks along a roll-out
    margin: float = 0.03  # m: least distance from the footprint to a hit
    goal_weight: float = 1.0
    heading_weight: float = 0.4
    clearance_weight: float = 0.3
    speed_weight: float = 0.3
    clearance_scale: float = 0.5  # m: clearance beyond this costs nothing
    dist_weight: float = 0.5
    dist_scale: float = 3.0  # m: a free way along the arc beyond this costs nothing
    recovery_rate: float = 1.0  # rad/s: the turn on the spot when nothing is admissible


def _norm(x, y):
    """hypot(x, y) for arrays too small to overflow (several times faster than np.hypot)."""
    return np.sqrt(x * x + y * y)


class DwaPlanner:
    name = "dwa"
    Settings = DwaSettings

    def __init__(self, robot: RobotSpec, settings: DwaSettings | None = None):
        self.robot = robot
        self.settings = self.s = s = settings or DwaSettings()
        for key in ("v_samples", "w_samples"):
            if getattr(s, key) < 2:
                problem = f"must be at least 2, got {getattr(s, key)!r}"
                raise SettingError("planner 'dwa'", key, problem, f"dwa setting {key!r} {problem}")
        for key in ("horizon", "rollout_step", "accel", "turn_accel", "clearance_scale", "dist_scale"):
            if not getattr(s, key) > 0:
                problem = f"must be positive, got {getattr(s, key)!r}"
                raise SettingError("planner 'dwa'", key, problem, f"dwa setting {key!r} {problem}")
        self.ts = np.arange(1, int(round(s.horizon / s.rollout_step)) + 1) * s.rollout_step  # (P,)
        self.half_l, self.half_w = robot.length / 2, robot.width / 2
        # Beyond this range a hit can neither touch a roll-out nor shorten its free way.
        self.reach = max(s.cruise_speed * s.horizon + math.hypot(self.half_l, self.half_w) + s.margin, s.dist_scale)

    def reset(self, pose: np.ndarray, goal: np.ndarray) -> None:
        self.last_time: float | None = None
        self.last_heading = float(pose[2])
        self.omega = 0.0
        self.mode = ""

    # -- one cycle -------------------------------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        s = self.s
        pose, goal = obs.pose, np.asarray(obs.goal, dtype=float)
        heading = float(pose[2])
        # The robot's own state: the forward speed from the estimate, the turn rate from the
        # heading's change since the last cycle (the estimator gives no rate).
        period = 0.1
        if self.last_time is not None and obs.time > self.last_time:
            period = min(max(obs.time - self.last_time, 0.02), 0.5)
            self.omega = wrap_angle(heading - self.last_heading) / period
        self.last_time, self.last_heading = obs.time, heading
        v_now = float(obs.velocity @ (math.cos(heading), math.sin(heading)))

        local = self._local_hits(obs)
        v, w = self._window(v_now, self.omega, period)
        px, py, th = self._rollouts(v, w)
        clear, centre, free = self._clearance(local, v, w, px, py, th)  # (T,) each
        ok = clear >= s.margin
        ok &= (v > 0.05) | (np.abs(w) > 0.1)  # standing still is the recovery's, not a choice
        if ok.any():
            cost = self._cost(pose, goal, v, px[:, -1], py[:, -1], th[:, -1], centre, free)
            k = int(np.argmin(np.where(ok, cost, np.inf)))
            return self._command(float(v[k]), float(w[k]), "dwa")
        return self._recover(pose, goal, local)

    # -- the pieces --------------------------------------------------------------------------------

    def _local_hits(self, obs: Observation) -> np.ndarray:
        """This scan's hits in the robot frame (x ahead, y left) within reach (all of them: a
        thinned scan would let the footprint closer to a hit than the margin)."""
        if len(obs.hits) == 0:
            return np.empty((0, 2))
        c, sn = math.cos(obs.pose[2]), math.sin(obs.pose[2])
        dx, dy = obs.hits[:, 0] - obs.pose[0], obs.hits[:, 1] - obs.pose[1]
        local = np.column_stack([c * dx + sn * dy, -sn * dx + c * dy])
        return local[np.einsum("ij,ij->i", local, local) < self.reach**2]

    def _window(self, v_now: float, w_now: float, period: float) -> tuple[np.ndarray, np.ndarray]:
        """The (v, omega) samples (T,) of the dynamic window, each within the wheel limit."""
        s = self.s
        v_lo, v_hi = max(0.0, v_now - s.accel * period), min(s.cruise_speed, max(v_now, 0.0) + s.accel * period)
        w_lo = max(-s.max_turn_rate, w_now - s.turn_accel * period)
        w_hi = min(s.max_turn_rate, w_now + s.turn_accel * period)
        if v_lo > v_hi:  # faster than the limit (pushed, or a new limit): slow down
            v_lo = v_hi
        if w_lo > w_hi:
            w_lo = w_hi = min(max(w_now, -s.max_turn_rate), s.max_turn_rate)
        vs = np.linspace(v_lo, v_hi, s.v_samples)
        ws = np.unique(np.append(np.linspace(w_lo, w_hi, s.w_samples), 0.0 if w_lo <= 0.0 <= w_hi else w_lo))
        v, w = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        fits = v + np.abs(w) * self.robot.track / 2 <= self.robot.max_speed + 1e-9
        return v[fits], w[fits]

    def _rollouts(self, v: np.ndarray, w: np.ndarray):
        """Poses (T, P) along each arc, robot frame, at the roll-out times."""
        t = self.ts[None, :]
        th = w[:, None] * t
        small = np.abs(w) < 1e-6
        safe_w = np.where(small, 1.0, w)[:, None]
        px = np.where(small[:, None], v[:, None] * t, v[:, None] / safe_w * np.sin(th))
        py = np.where(small[:, None], 0.0, v[:, None] / safe_w * (1.0 - np.cos(th)))
        return px, py, th

    def _clearance(self, local: np.ndarray, v, w, px, py, th) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per arc (T,): the least distance from the footprint at any of its poses to a hit
        (< margin: it would touch; inf with no hit in reach), and the clearance of the arc's
        centre line (its distance to the nearest hit less the half width) and the free length along
        the whole arc before the body's corridor meets a hit, which the score uses.

        The centre line's distance to every hit is closed-form (an arc is a piece of a circle
        round (0, v / omega)), so only the (arc, hit) pairs within the footprint's half diagonal
        plus the margin of it take the footprint test at each pose: T x K cheap work and a few
        T x P x (nearby K) exact tests instead of T x P x K."""
        n = len(v)
        if len(local) == 0:
            return np.full(n, np.inf), np.full(n, np.inf), np.full(n, np.inf)
        hx, hy = local[None, :, 0], local[None, :, 1]
        line, free = self._line_distance(v, w, hx, hy)  # (T, K), (T,)
        centre = line.min(axis=1) - self.half_w
        # The footprint holds the disc of its half width round its centre: a hit that close to
        # the centre line is touched. Beyond the half diagonal it cannot be. Only the pairs in
        # between take the exact footprint test at each pose.
        # The start pose is the robot as it stands. Closer than the margin to a hit already (the
        # wheels lag the arcs), an arc must not come closer still: a robot that may not move
        # once inside the margin would stand there for ever.
        d0 = float(
            np.hypot(
                np.maximum(np.abs(local[:, 0]) - self.half_l, 0.0), np.maximum(np.abs(local[:, 1]) - self.half_w, 0.0)
            ).min()
        )
        margin = min(self.s.margin, 0.9 * d0)
        foot = np.where((line < self.half_w + margin).any(axis=1), 0.0, np.inf)
        band = (line < math.hypot(self.half_l, self.half_w) + margin) & np.isinf(foot)[:, None]
        ti, ki = np.nonzero(band)
        if len(ti):
            c, sn = np.cos(th[ti]), np.sin(th[ti])  # (pairs, P)
            dx = local[ki, 0, None] - px[ti]
            dy = local[ki, 1, None] - py[ti]
            du = np.abs(c * dx + sn * dy) - self.half_l
            dv = np.abs(c * dy - sn * dx) - self.half_w
            # Point to rectangle: outside along both axes, the corner's distance; inside on
            # one, the other's; inside on both, 0 (touching).
            d = _norm(np.maximum(du, 0.0), np.maximum(dv, 0.0)).min(axis=1)
            np.minimum.at(foot, ti, d)
        # Returned against the margin: an arc that keeps the reduced one passes.
        foot = np.where((foot >= margin) & (foot > 0), np.maximum(foot, self.s.margin), np.minimum(foot, margin * 0.5))
        return foot, centre, free

    def _line_distance(self, v, w, hx, hy) -> tuple[np.ndarray, np.ndarray]:
        """(T, K): distance from each hit to each arc's centre line over the horizon (the arc
        from the robot's centre to its end, a segment when omega is 0, the point when v is);
        and (T,) Fox's "dist": how far along the whole arc (beyond the horizon, round the full
        circle) the centre line goes before the body's corridor meets a hit."""
        H, corridor = self.s.horizon, self.half_w + self.s.margin
        line = np.empty((len(v), hx.shape[1]))
        free = np.empty(len(v))
        straight = np.abs(w) * H < 1e-4
        if straight.any():  # a segment from the origin along x, length v H
            vs = v[straight, None]
            along = np.clip(hx, 0.0, vs * H)
            line[straight] = _norm(hx - along, hy)
            blocking = (hx > 0) & (np.abs(hy) < corridor)
            free[straight] = np.where(blocking, hx - self.half_l, np.inf).min(axis=1)
        turning = ~straight
        if turning.any():  # an arc round (0, R), R = v / omega, swept by omega H
            vt, wt = v[turning, None], w[turning, None]
            R = vt / wt
            absR, sign = np.abs(R), np.sign(wt)
            lateral = np.abs(_norm(hx, hy - R) - absR)
            # The hit's angle round the centre from the robot's, in the direction of motion,
            # in [0, 2 pi).
            rel = np.mod(np.arctan2(hx, absR - hy * sign), 2 * math.pi)
            end_x, end_y = R * np.sin(wt * H), R * (1 - np.cos(wt * H))
            ends = np.minimum(_norm(hx, hy), _norm(hx - end_x, hy - end_y))
            line[turning] = np.where(rel <= np.abs(wt * H), lateral, ends)
            length = rel * absR
            blocking = (lateral < corridor) & (length > 0)
            free[turning] = np.where(blocking, length - self.half_l, np.inf).min(axis=1)
        return line, np.maximum(free, 0.0)

    def _cost(self, pose, goal, v, ex, ey, eth, clear, free) -> np.ndarray:
        s = self.s
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        wx, wy = pose[0] + c * ex - sn * ey, pose[1] + sn * ex + c * ey  # arc ends, world frame
        d_now = math.dist(pose[:2], goal)
        d_end = np.hypot(goal[0] - wx, goal[1] - wy)
        goal_cost = (d_end - d_now) / (s.cruise_speed * s.horizon)
        bearing = np.arctan2(goal[1] - wy, goal[0] - wx)
        heading_cost = np.abs(wrap_angle(bearing - (pose[2] + eth))) / math.pi
        clear_cost = np.maximum(0.0, 1.0 - clear / s.clearance_scale)
        speed_cost = 1.0 - v / s.cruise_speed
        dist_cost = np.maximum(0.0, 1.0 - free / s.dist_scale)
        return (
            s.dist_weight * dist_cost
            + s.goal_weight * goal_cost
            + s.heading_weight * heading_cost
            + s.clearance_weight * clear_cost
            + s.speed_weight * speed_cost
        )

    def _recover(self, pose, goal, local) -> Command:
        """Nothing admissible: turn on the spot (towards the goal first) if that is free, else stop."""
        s = self.s
        bearing = wrap_angle(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2])
        first = 1.0 if bearing >= 0 else -1.0
        for sign in (first, -first):
            w = np.array([sign * s.recovery_rate])
            px, py, th = self._rollouts(np.zeros(1), w)
            if self._clearance(local, np.zeros(1), w, px, py, th)[0][0] >= s.margin:
                return self._command(0.0, float(w[0]), "rotate")
        return self._command(0.0, 0.0, "stop")

    def _command(self, v: float, w: float, mode: str) -> Command:
        half = self.robot.track / 2
        left, right = clip_command((v - w * half) / self.robot.max_speed, (v + w * half) / self.robot.max_speed)
        return Command(left, right, mode=mode)
