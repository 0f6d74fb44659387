"""The simulation loop: sense, plan, move, check, repeat.

One step of `dt` seconds:
  1. the sensors (or, for the paper's point worlds, the obstacle list itself) give hard and soft
     hits in the world frame; a sensor slower than the loop keeps its latest reading;
  2. the `paper` planner (the paper's guidance and steering) turns them into wheel multipliers
     (the only part timed as "compute");
  3. the world step (`curlnav.sim.step`) drives the plant, moves the robot and sweeps its
     footprint against the hard geometry along the whole move, then checks the goal;
  4. then progress: a robot that has not come closer to the target for a while has found no
     way through.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from curlnav.guidance import GuidanceConfig, GuidanceResult
from curlnav.planners.base import Observation
from curlnav.planners.paper import PaperPlanner
from curlnav.sim.kinematics import DiffDriveState
from curlnav.sim.plant import Plant
from curlnav.sim.scenario import Scenario, make_guidance_config
from curlnav.sim.step import WorldStep, swept_poses
from curlnav.sim.world import points_in_polygon

__all__ = ["RunResult", "Sensing", "check_expectation", "run", "swept_poses"]


@dataclass
class RunResult:
    scenario: Scenario
    plant: str
    outcome: str
    poses: np.ndarray  # (K + 1, 3) x, y, heading after each step, start first
    modes: list[str]  # (K,) guidance mode used for each step
    mode_switches: int
    compute_ns: np.ndarray  # (K,) guidance + steering time per step
    wheel_speeds: np.ndarray  # (K, 2) achieved v_left, v_right
    first: GuidanceResult | None  # the first step's guidance (for the quiver)
    first_hard: np.ndarray  # the first step's hits
    first_soft: np.ndarray
    config: GuidanceConfig
    collision_pose: np.ndarray | None = None
    # What the robot touched ("fixed" or "mover N") and whether it drove into it (the world
    # step's attribution); None without a collision.
    collision_with: str | None = None
    collision_against_robot: bool | None = None
    hits_log: list[np.ndarray] = field(default_factory=list)  # per step, if recorded
    expectation_problems: list[str] = field(default_factory=list)

    @property
    def steps(self) -> int:
        return len(self.modes)

    @property
    def reached(self) -> bool:
        return self.outcome == "reached"

    @property
    def collided(self) -> bool:
        return self.outcome == "collision"

    @property
    def path_length(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))

    @property
    def expectation_met(self) -> bool:
        return not self.expectation_problems

    def summary(self) -> dict:
        s = self.scenario
        us = self.compute_ns / 1e3
        final = self.poses[-1]
        return {
            "scenario": s.name,
            "title": s.title,
            "outcome": self.outcome,
            "reached": self.reached,
            "collided": self.collided,
            "steps": self.steps,
            "simulated_time_s": round(self.steps * s.dt, 6),
            "path_length_m": round(self.path_length, 4),
            "straight_line_m": round(math.dist(s.start, s.target), 4),
            "final_distance_m": round(math.dist(final[:2], s.target), 4),
            "mode_switches": self.mode_switches,
            "dense_steps": sum(m == "dense" for m in self.modes),
            "compute_us_median": round(float(np.median(us)), 2) if len(us) else None,
            "compute_us_max": round(float(np.max(us)), 2) if len(us) else None,
            "plant": self.plant,
            "sensing": s.sensing,
            "dt_s": s.dt,
            "expected_outcome": list(s.expect.outcomes),
            "expectation_met": self.expectation_met,
            "expectation_problems": self.expectation_problems,
            "collision_with": self.collision_with,
            "collision_against_robot": self.collision_against_robot,
            "collision_pose": None
            if self.collision_pose is None
            else [round(float(v), 4) for v in self.collision_pose],
        }


class Sensing:
    """Hard and soft hits for the guidance, from the scenario's sensors or its point lists."""

    def __init__(self, scenario: Scenario):
        self.s = scenario
        self.world = scenario.world
        self.next_lidar = self.next_camera = 0.0
        self.hard = np.empty((0, 2))
        self.soft = np.empty((0, 2))
        if scenario.lidar is not None:
            scenario.lidar.reset()

    def read(self, t: float, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The hits at time t: a sensor due for a reading takes one, the others keep theirs."""
        if self.s.sensing == "direct":
            return self.world.points, self.world.soft_points
        lidar, camera = self.s.lidar, self.s.camera
        if lidar is not None and t >= self.next_lidar - _EPS:
            self.hard = lidar.hits(lidar.scan(self.world, pose, t), pose)
            self.next_lidar = _next_due(t, self.next_lidar, lidar.period_s)
        if camera is not None and t >= self.next_camera - _EPS:
            self.soft = camera.observe(self.world, pose)
            self.next_camera = _next_due(t, self.next_camera, camera.period_s)
        return self.hard, self.soft


_EPS = 1e-9  # s: step times are sums of dt, so compare them with a little slack


def _next_due(t: float, due: float, period: float) -> float:
    """The sensor's next reading time after t, on its own clock (due + k periods)."""
    return due + period * (math.floor((t - due) / period + _EPS) + 1)


def run(
    scenario: Scenario, plant: Plant | None = None, max_time: float | None = None, record_hits: bool = False
) -> RunResult:
    """Run `scenario` to its end (goal, collision, no progress or time out)."""
    plant = plant or scenario.make_plant()
    plant.reset()
    cfg = make_guidance_config(scenario, GuidanceConfig)
    planner = PaperPlanner.with_config(cfg)  # the paper's guidance and steering, full speed
    sensing = Sensing(scenario)
    dt = scenario.dt
    target = np.array(scenario.target, dtype=float)
    world_step = WorldStep(
        scenario.world, scenario.footprint, scenario.track, scenario.target, scenario.goal_tolerance, plant
    )
    max_steps = max(1, round((max_time or scenario.max_time) / dt))
    stall_steps = max(1, round(scenario.stall_time / dt))

    state = DiffDriveState(*scenario.start, scenario.heading)
    planner.reset(np.array(state.pose), target)
    poses = [np.array(state.pose)]
    modes: list[str] = []
    compute_ns: list[int] = []
    wheels: list[tuple[float, float]] = []
    hits_log: list[np.ndarray] = []
    switches = 0
    first = None
    first_hard = first_soft = np.empty((0, 2))
    outcome, collision_pose = "timeout", None
    collision_with = collision_against_robot = None
    best = math.dist(scenario.start, scenario.target)
    best_step = 0
    no_scan = np.empty(0)

    for k in range(max_steps):
        pose = np.array(state.pose)
        hard, soft = sensing.read(k * dt, state.pose)
        obs = Observation(
            time=k * dt,
            pose=pose,
            velocity=np.array(state.velocity),
            goal=target,
            angles=no_scan,
            ranges=no_scan,
            hits=hard,
            soft=soft,
        )

        t0 = time.perf_counter_ns()
        cmd = planner.step(obs)
        compute_ns.append(time.perf_counter_ns() - t0)
        res = planner.last_result

        if first is None:
            first, first_hard, first_soft = res, np.array(hard), np.array(soft)
        if record_hits:
            hits_log.append(np.array(hard))
        modes.append(cmd.mode)
        switches += bool(res is not None and res.mode_switched)

        move = world_step(state, float(cmd.left), float(cmd.right), dt, k * dt)
        wheels.append(move.wheels)
        state = move.state
        poses.append(np.array(state.pose))
        if move.collided:
            collision_pose = move.contact
            collision_with, collision_against_robot = move.contact_with, move.against_robot
            outcome = "collision"
            break
        if move.reached:
            outcome = "reached"
            break
        dist = math.dist(state.pose[:2], scenario.target)
        if dist < best - scenario.stall_progress:
            best, best_step = dist, k + 1
        elif k + 1 - best_step >= stall_steps:
            outcome = "no-way-through"
            break

    result = RunResult(
        scenario=scenario,
        plant=getattr(plant, "name", type(plant).__name__),
        outcome=outcome,
        poses=np.array(poses),
        modes=modes,
        mode_switches=switches,
        compute_ns=np.array(compute_ns, dtype=float),
        wheel_speeds=np.array(wheels),
        first=first,
        first_hard=first_hard,
        first_soft=first_soft,
        config=cfg,
        collision_pose=collision_pose,
        collision_with=collision_with,
        collision_against_robot=collision_against_robot,
        hits_log=hits_log,
    )
    result.expectation_problems = check_expectation(result)
    return result


def check_expectation(result: RunResult) -> list[str]:
    """What, if anything, the run did differently from the scenario's [expect] table."""
    exp = result.scenario.expect
    problems = []
    if result.outcome not in exp.outcomes:
        problems.append(f"outcome {result.outcome!r}, expected {' or '.join(exp.outcomes)}")
    for i, poly in enumerate(exp.never_enter):
        inside = points_in_polygon(result.poses[:, :2], poly)
        if inside.any():
            at = result.poses[int(np.argmax(inside)), :2]
            problems.append(f"entered forbidden region {i + 1} at ({at[0]:.2f}, {at[1]:.2f})")
    for x, y, r in exp.visits:
        if not np.any(np.hypot(result.poses[:, 0] - x, result.poses[:, 1] - y) <= r):
            problems.append(f"never passed within {r:g} m of ({x:g}, {y:g})")
    return problems
