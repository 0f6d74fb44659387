"""One control cycle of the robot: pose estimate and world-frame hits in, one wheel command out.

The cycle is the only place where the stages meet: it refuses to steer on an estimate that is
too old or still aligning (the robot stops and the reason is reported), runs the planner (the
paper's guidance and steering, or a planner built on them), and turns the result into the
frame that goes to the firmware: a DRIVE with a
time-to-live, or a STOP. It keeps no queue: each call decides from the latest inputs only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from curlnav.drivers.urg04lx import RANGE_MAX_MM
from curlnav.guidance import CurlGuidance, GuidanceConfig
from curlnav.planners.base import Observation, Planner
from curlnav.planners.paper import PaperPlanner
from curlnav.protocol import Drive, Stop, encode

Q15 = 32767  # DRIVE carries ratios of full speed as Q15 (protocol/SPEC.md)


class PoseEstimate(Protocol):
    """What a cycle reads of an estimate: the estimator's `Estimate`, or one read back from a log."""

    @property
    def t(self) -> float: ...

    @property
    def x(self) -> float: ...

    @property
    def y(self) -> float: ...

    @property
    def theta(self) -> float: ...

    @property
    def v(self) -> float: ...

    @property
    def usable(self) -> bool: ...

    @property
    def reason(self) -> str: ...


@runtime_checkable
class GuidedPlanner(Protocol):
    """A planner built on the paper's guidance (paper, curlnav): its field is logged."""

    guidance: CurlGuidance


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
    """Estimate -> planner -> wheel command, for one target.

    planner: a `curlnav.planners` planner (the runtime's default is `curlnav`: the paper's
    guidance with its escape and safety layers); None for the `paper` planner (the paper's
    guidance and steering as printed) with the constants `config` and the cruise ratio `cruise`
    (the ratio of full speed the wheels get on a straight line); ttl_ms: the DRIVE time-to-live,
    after which the firmware stops the motors unless a newer command came; goal_tolerance_m: the
    distance at which the target counts as reached and the robot stops.
    """

    def __init__(
        self,
        target,
        *,
        config: GuidanceConfig | None = None,
        cruise: float = 1.0,
        ttl_ms: int = 300,
        goal_tolerance_m: float = 0.3,
        planner: Planner | None = None,
        lidar_xy: tuple[float, float] = (0.0, 0.0),
        lidar_range_m: float = RANGE_MAX_MM / 1000.0,
    ):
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
        self._config = config or GuidanceConfig()  # for a planner with no curl field of its own
        # the cycle's own paper planner, at the cruise ratio, when it was given none
        self._paper: PaperPlanner | None = None
        if planner is None:
            planner = self._paper = PaperPlanner.with_config(config or GuidanceConfig(), ratio=float(cruise))
        self.planner: Planner = planner
        self._planner_started = False
        self.cruise = float(cruise)
        self.ttl_ms = int(ttl_ms)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.last_result = None  # the GuidanceResult of the last step, None when it did not run
        self.last_hits = None  # the hard hits the planner's field was made from, when it says
        ox, oy = (float(v) for v in lidar_xy)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"lidar_xy must be finite, got ({ox}, {oy})")
        self.lidar_xy = (ox, oy)  # where the scan's beams start, in the robot frame
        if not lidar_range_m > 0.0:
            raise ValueError(f"lidar_range_m must be positive, got {lidar_range_m}")
        self.lidar_range_m = float(lidar_range_m)  # the reach of a beam that returned nothing

    @property
    def cruise(self) -> float:
        """The ratio of full speed of the cycle's own paper planner (the others have their own
        cruise speed)."""
        return self._cruise

    @cruise.setter
    def cruise(self, value: float) -> None:
        if not (0.0 < value <= 1.0):
            raise ValueError(f"cruise must be in (0, 1] (a ratio of full speed), got {value}")
        self._cruise = float(value)
        if self._paper is not None:
            self._paper.ratio = self._cruise

    @property
    def compares_scans(self) -> bool:
        """Does the planner compare one scan with the next (the curlnav planner's mover
        tracker)? Only then does it need each scan in the odometry frame (`step`'s `odom`)."""
        return bool(getattr(self.planner, "compares_scans", False))

    @property
    def guidance(self) -> CurlGuidance:
        """The planner's guidance; AttributeError for a planner without a curl field (apf, dwa)."""
        planner = self.planner
        if not isinstance(planner, GuidedPlanner):
            raise AttributeError(f"the {planner.name!r} planner has no guidance")
        return planner.guidance

    @property
    def guidance_config(self) -> GuidanceConfig:
        """The constants the planner's field is computed with; for a planner without a curl
        field (apf, dwa) the robot's own, which the logs' T/H/S split is drawn with."""
        planner = self.planner
        return planner.guidance.config if isinstance(planner, GuidedPlanner) else self._config

    def step(
        self, estimate: PoseEstimate, hard_hits, soft_hits=None, scan=None, beam_poses=None, odom=None
    ) -> WheelCommand:
        """`scan`: (beam angles from the heading, ranges in m with NaN for no return), for a
        planner that reads the raw scan; `beam_poses`: (S, 3) the LIDAR's world pose at each
        beam's moment of the sweep (the hits were placed from them), None: all from the
        estimate's pose and the mount; `odom`: the scan in the odometry frame
        (`curlnav.planners.OdomScan`), where the planner compares one scan with the next."""
        self.last_result = self.last_hits = None
        if not estimate.usable:
            return WheelCommand(0.0, 0.0, 0, True, f"estimate not usable: {estimate.reason}", "")
        x, y, theta = estimate.x, estimate.y, estimate.theta
        if math.hypot(self.target[0] - x, self.target[1] - y) <= self.goal_tolerance_m:
            return WheelCommand(0.0, 0.0, 0, True, "target reached", "")
        pose = np.array([x, y, theta])
        goal = np.array(self.target)
        if not self._planner_started:
            self.planner.reset(pose, goal)
            self._planner_started = True
        angles, ranges = scan if scan is not None else (_NO_SCAN, _NO_SCAN)
        velocity = np.array((estimate.v * math.cos(theta), estimate.v * math.sin(theta)))
        obs = Observation(
            time=estimate.t,
            pose=pose,
            velocity=velocity,
            goal=goal,
            angles=angles,
            ranges=ranges,
            hits=_NO_HITS if hard_hits is None else np.asarray(hard_hits),
            soft=_NO_HITS if soft_hits is None else np.asarray(soft_hits),
            sensor=self.lidar_xy,
            range_max=self.lidar_range_m,
            beam_poses=None if beam_poses is None or scan is None else np.asarray(beam_poses, dtype=float),
            odom=None if scan is None else odom,
        )
        cmd = self.planner.step(obs)
        self.last_result = getattr(self.planner, "last_result", None)
        self.last_hits = getattr(self.planner, "last_hits", None)
        if cmd.gave_up:
            return WheelCommand(0.0, 0.0, 0, True, "no way through", cmd.mode)
        left = min(1.0, max(-1.0, cmd.left))
        right = min(1.0, max(-1.0, cmd.right))
        return WheelCommand(left, right, self.ttl_ms, False, "", cmd.mode)


_NO_SCAN = np.empty(0)
_NO_HITS = np.empty((0, 2))


def planner_settings(name: str) -> tuple[str, ...]:
    """The setting names of a `curlnav.planners` planner."""
    import dataclasses

    from curlnav.planners import PLANNERS

    settings = PLANNERS[name].Settings
    return tuple(f.name for f in dataclasses.fields(settings))


def control_cycle(config, target, guidance: GuidanceConfig | None = None) -> ControlCycle:
    """The control cycle a runtime configuration asks for (`curlnav.runtime.config`): its
    planner for its robot, or the paper's guidance with `guidance` (default: the robot's size
    and clearance). `curlnav replay` rebuilds the cycle of a logged run the same way."""
    r, g = config.robot, config.guidance
    planner = None
    if g.planner != "paper":
        from curlnav.planners import RobotSpec, make_planner

        robot = RobotSpec(length=r.length_m, width=r.width_m, track=r.track_m, max_speed=r.max_speed_mps)
        overrides = {"clearance": g.clearance_m, "cruise_speed": g.cruise * r.max_speed_mps, **g.constants()}
        takes = planner_settings(g.planner)  # clearance_m is every planner's; apf sizes by rho_0
        planner = make_planner(g.planner, robot, {k: v for k, v in overrides.items() if k in takes})
    # the field's L is across the robot (its width), W along it (its length), as the planners'
    guidance = guidance or GuidanceConfig(
        track=r.width_m, wheelbase=r.length_m, clearance=g.clearance_m, **g.constants()
    )
    return ControlCycle(
        target,
        config=guidance,
        cruise=g.cruise,
        ttl_ms=config.firmware.ttl_ms,
        goal_tolerance_m=g.goal_tolerance_m,
        planner=planner,
        lidar_xy=(config.lidar.mount_x_m, config.lidar.mount_y_m),
    )
