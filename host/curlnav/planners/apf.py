"""The `apf` planner: a classic artificial potential field, the baseline users know (Khatib 1986).

U = U_att + U_rep; the robot follows F = -grad U:
    F_att = k_att (r_goal - r) / |r_goal - r|                                (constant pull)
    F_rep = sum_i k_rep (1/rho_i - 1/rho_0) (1/rho_i^2) (r - r_i)/|r - r_i|   for rho_i < rho_0
with rho_i the clearance from the robot's body (centre distance minus its half width) to the
LIDAR hit r_i. Each hit is weighted by the arc its beam covers (range x beam spacing) so the
push does not depend on the scanner's resolution. The heading of F is tracked by a unicycle law
(v = v_cruise cos(delta) when facing within 90 degrees of F, turn in place otherwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle
from curlnav.planners.base import Command, Observation, RobotSpec, clip_command


@dataclass(frozen=True)
class ApfSettings:
    k_att: float = 1.0
    k_rep: float = 0.3
    rho_0: float = 1.0  # m: beyond this clearance a hit does not push
    cruise_speed: float = 1.0  # m/s
    k_turn: float = 2.0  # rad/s per rad of heading error


class PotentialFieldPlanner:
    name = "apf"
    Settings = ApfSettings

    def __init__(self, robot: RobotSpec, settings: ApfSettings | None = None):
        self.robot = robot
        self.settings = self.s = settings or ApfSettings()

    def reset(self, pose: np.ndarray, goal: np.ndarray) -> None:
        pass

    def force(self, obs: Observation) -> np.ndarray:
        s = self.s
        r = obs.pose[:2]
        to_goal = obs.goal - r
        dist = float(np.hypot(*to_goal))
        f = s.k_att * to_goal / dist if dist > 0 else np.zeros(2)
        if len(obs.hits):
            away = r - obs.hits
            d = np.hypot(away[:, 0], away[:, 1])
            rho = np.maximum(d - self.robot.width / 2, 0.02)
            near = rho < s.rho_0
            if near.any():
                beam = abs(obs.angles[1] - obs.angles[0]) if len(obs.angles) > 1 else 1.0
                w = s.k_rep * (1 / rho[near] - 1 / s.rho_0) / rho[near] ** 2 * d[near] * beam
                f = f + (w[:, None] * away[near] / d[near, None]).sum(axis=0)
        return f

    def step(self, obs: Observation) -> Command:
        f = self.force(obs)
        heading = obs.pose[2]
        delta = wrap_angle(math.atan2(f[1], f[0]) - heading)
        v = self.s.cruise_speed * max(0.0, math.cos(delta))
        omega = self.s.k_turn * delta
        half = self.robot.track / 2
        left, right = clip_command((v - omega * half) / self.robot.max_speed, (v + omega * half) / self.robot.max_speed)
        return Command(left, right, mode="apf")
