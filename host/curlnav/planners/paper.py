"""The `paper` planner: the curl guidance and the steering of the paper, as they are.

Each cycle the LIDAR hits go into `CurlGuidance.step`, its target heading into the paper's four
steering formulas, and the multipliers are scaled by the cruise speed (set once per run, as the
paper does). Nothing is added: no memory beyond the guidance's own mode and sign, no speed
control, no stop. This is the reference the other planners are measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curlnav.guidance import CurlGuidance, GuidanceConfig, GuidanceResult
from curlnav.planners.base import Command, Observation, RobotSpec
from curlnav.steering import misalignment, wheel_multipliers


@dataclass(frozen=True)
class PaperSettings:
    """The paper's constants for a robot of BARN's size. sigma follows from the size and the
    clearance by the paper's rule; T0 is set against the LIDAR's many hits per obstacle (the
    paper's 0.01 was for one point per obstacle): see docs/tuning.md."""

    t0: float = 0.3
    h0: float = 1.0
    clearance: float = 0.0  # m between footprint and obstacle where the field is half its peak
    cruise_speed: float = 1.0  # m/s


def guidance_config(robot: RobotSpec, s) -> GuidanceConfig:
    """The guidance configuration for `robot`: the paper's L is the width across the wheels,
    its W the length along the heading."""
    return GuidanceConfig(t0=s.t0, h0=s.h0, s0=s.h0, track=robot.width, wheelbase=robot.length, clearance=s.clearance)


class PaperPlanner:
    name = "paper"
    Settings = PaperSettings

    def __init__(self, robot: RobotSpec, settings: PaperSettings | None = None):
        self.robot = robot
        self.settings = settings or PaperSettings()
        self.guidance = CurlGuidance(guidance_config(robot, self.settings))
        self.ratio = min(1.0, self.settings.cruise_speed / robot.max_speed)
        self.last_result: GuidanceResult | None = None

    @classmethod
    def with_config(cls, config: GuidanceConfig, ratio: float = 1.0, robot: RobotSpec | None = None) -> PaperPlanner:
        """The paper's planner on given guidance constants (a scenario's, a runtime
        configuration's), its multipliers scaled by `ratio` (of full speed, in (0, 1])."""
        if not (0.0 < ratio <= 1.0):
            raise ValueError(f"ratio must be in (0, 1] (a ratio of full speed), got {ratio}")
        planner = cls(robot or RobotSpec())
        planner.guidance = CurlGuidance(config)
        planner.ratio = float(ratio)
        return planner

    def reset(self, pose: np.ndarray, goal: np.ndarray) -> None:
        self.guidance.reset()
        self.last_result = None

    def step(self, obs: Observation) -> Command:
        res = self.guidance.step(obs.pose[:2], obs.pose[2], obs.velocity, obs.goal, obs.hits, obs.soft)
        self.last_result = res
        left, right = wheel_multipliers(misalignment(res.theta_target, obs.pose[2]))
        return Command(left * self.ratio, right * self.ratio, mode=res.mode)
