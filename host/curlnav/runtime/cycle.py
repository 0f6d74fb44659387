"""One control cycle of the robot: pose estimate and world-frame hits in, one wheel command out.

The cycle is the only place where the stages meet: it refuses to steer on an estimate that is
too old or still aligning (the robot stops and the reason is reported), runs the guidance and
the steering, and turns the result into the frame that goes to the firmware: a DRIVE with a
time-to-live, or a STOP. It keeps no queue: each call decides from the latest inputs only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from curlnav.estimation.ekf import Estimate
from curlnav.guidance import CurlGuidance, GuidanceConfig
from curlnav.protocol import Drive, Stop, encode
from curlnav.steering import misalignment, wheel_multipliers

Q15 = 32767  # DRIVE carries ratios of full speed as Q15 (protocol/SPEC.md)


@dataclass(frozen=True)
class WheelCommand:
    """What one cycle decided: wheel ratios of full speed in [-1, 1], or a stop and why."""

    left: float
    right: float
    ttl_ms: int
    stop: bool
    reason: str  # "" while driving; why the robot stops otherwise
    mode: str  # guidance mode ("sparse"/"dense"), "" when the guidance did not run

    def frame(self, seq: int) -> bytes:
        """The protocol frame for this command (DRIVE, or STOP when stopping)."""
        if self.stop:
            return encode(Stop(), seq)
        return encode(Drive(round(self.left * Q15), round(self.right * Q15), self.ttl_ms), seq)


class ControlCycle:
    """Estimate -> guidance -> steering -> wheel command, for one target.

    cruise: the ratio of full speed the wheels get on a straight line (the paper's cruise speed,
    as a fraction of the robot's top speed); ttl_ms: the DRIVE time-to-live, after which the
    firmware stops the motors unless a newer command came; goal_tolerance_m: the distance at
    which the target counts as reached and the robot stops.
    """

    def __init__(self, target, *, config: GuidanceConfig | None = None, cruise: float = 1.0,
                 ttl_ms: int = 300, goal_tolerance_m: float = 0.3):
        tx, ty = (float(v) for v in target)
        if not (math.isfinite(tx) and math.isfinite(ty)):
            raise ValueError(f"target must be finite, got ({tx}, {ty})")
        if not (0.0 < cruise <= 1.0):
            raise ValueError(f"cruise must be in (0, 1] (a ratio of full speed), got {cruise}")
        if not (1 <= int(ttl_ms) <= 65535):
            raise ValueError(f"ttl_ms must be 1..65535, got {ttl_ms}")
        if not (goal_tolerance_m > 0.0 and math.isfinite(goal_tolerance_m)):
            raise ValueError(f"goal_tolerance_m must be positive, got {goal_tolerance_m}")
        self.target = (tx, ty)
        self.guidance = CurlGuidance(config)
        self.cruise = float(cruise)
        self.ttl_ms = int(ttl_ms)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.last_result = None  # the GuidanceResult of the last step, None when it did not run

    def step(self, estimate: Estimate, hard_hits, soft_hits=None) -> WheelCommand:
        self.last_result = None
        if not estimate.usable:
            return WheelCommand(0.0, 0.0, 0, True, f"estimate not usable: {estimate.reason}", "")
        x, y, theta = estimate.x, estimate.y, estimate.theta
        if math.hypot(self.target[0] - x, self.target[1] - y) <= self.goal_tolerance_m:
            return WheelCommand(0.0, 0.0, 0, True, "target reached", "")
        velocity = (estimate.v * math.cos(theta), estimate.v * math.sin(theta))
        result = self.guidance.step((x, y), theta, velocity, self.target, hard_hits, soft_hits)
        self.last_result = result
        left, right = wheel_multipliers(misalignment(result.theta_target, theta))
        return WheelCommand(left * self.cruise, right * self.cruise, self.ttl_ms, False, "",
                            result.mode)
