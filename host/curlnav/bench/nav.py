"""The navigation benchmark: every world, one planner, the same robot and the same LIDAR.

One run: the robot starts at BARN's start pose; every 0.1 s the LIDAR scans the world (ray
casting, with noise), the planner turns the scan into wheel multipliers, and the world step
(`curlnav.sim.step`: DC motors with a first-order response, the kinematics) moves the robot in
four sub-steps, each swept against the hard geometry with the real footprint. The run ends on
success (within the goal radius), collision (any contact), "no way through" (the planner gave
up) or timeout. A collision is attributed (`curlnav.sim.step`): against the robot when it drove
into the obstacle, apart when a mover ran into a robot that stood still or moved away.

Scores follow BARN: success x t_opt / clip(t, 2 t_opt, 8 t_opt) with t_opt = reference / 2.
Worlds run in parallel processes; every random draw is seeded from the seed and the world's
name, so the same seed gives the same outcomes, times and paths whatever the process count.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import statistics
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

import numpy as np

from curlnav.bench.worlds import NavWorld
from curlnav.planners import make_planner
from curlnav.planners.base import Observation, RobotSpec
from curlnav.sim.kinematics import DiffDriveState
from curlnav.sim.plant import MotorPlant
from curlnav.sim.sensors import Lidar
from curlnav.sim.step import WorldStep
from curlnav.sim.world import Footprint

OUTCOMES = ("success", "collision", "timeout", "no-way-through")


@dataclass(frozen=True)
class BenchSetup:
    """Everything about a run that is not the world or the planner. The LIDAR is a 270-degree
    scanner like the Hokuyo UST-10LX on BARN's Jackal: 720 beams, 0.05 to 10 m, 10 Hz, with
    Gaussian range noise and random dropouts."""

    robot: RobotSpec = field(default_factory=RobotSpec)
    control_dt: float = 0.1  # s, one scan and one command per cycle
    substeps: int = 4  # kinematics and collision sub-steps per cycle
    lidar_fov_deg: float = 270.0
    lidar_beams: int = 720
    lidar_min_m: float = 0.05
    lidar_max_m: float = 10.0
    lidar_noise_m: float = 0.01
    lidar_dropout: float = 0.01
    motor_gamma: float = 10.0  # 1/s: the wheels reach 63 % of a speed change in 0.1 s
    # On: the scan a cycle gets was swept over the period before it, each part from where the
    # robot was then (as a URG on a driving robot takes it, movers seen up to 100 ms late), its
    # hits placed from those poses and the observation carrying them (`beam_poses`). Off (the
    # benchmark's tables): the whole scan from the cycle's pose, movers from the cycle's time on.
    lidar_sweep: bool = False
    # The planner's clock at the first cycle: a robot's host clock counts from its boot, not
    # from the run's start (here an uptime of four days), so a planner that takes the first
    # observation's time for 0 fails here as it would on the robot. The world's own time (the
    # movers' motion) starts at 0; the report's times are the run's, from its start.
    clock_start_s: float = 4 * 86400.0 + 1234.5
    seed: int = 0
    planner_settings: tuple[tuple[str, float], ...] = ()  # overrides of the planner's defaults


def barn_score(success: bool, time_s: float, reference_path_m: float) -> float:
    """BARN's score: success x t_opt / clip(t, 2 t_opt, 8 t_opt), t_opt = reference / 2 m/s."""
    if not success:
        return 0.0
    if not (reference_path_m > 0 and math.isfinite(time_s) and time_s >= 0):
        raise ValueError(
            f"score needs a positive reference path and a finite time, got {reference_path_m!r} m and {time_s!r} s"
        )
    t_opt = reference_path_m / 2.0
    return t_opt / min(max(time_s, 2.0 * t_opt), 8.0 * t_opt)


def world_seed(seed: int, name: str) -> int:
    """A per-world seed that does not depend on the process or the order of the runs."""
    return zlib.crc32(f"{seed}:{name}".encode())


def _between(before: np.ndarray, now: np.ndarray, when: np.ndarray, t: float, dt: float) -> np.ndarray:
    """Poses (len(when), 3) at the times `when` of the cycle that ended at `t`: from `before`
    (at t - dt) to `now` in a straight line, the heading the short way round."""
    f = np.clip(1.0 + (np.asarray(when) - t) / dt, 0.0, 1.0)[:, None]
    step = now - before
    step[2] = math.remainder(float(step[2]), 2 * math.pi)
    return before + f * step


def world_lidar(setup: BenchSetup, world_name: str) -> Lidar:
    """The setup's LIDAR for one world: a scan a control cycle, its noise and dropouts seeded
    by the world's name (so every planner, and every baseline, sees the same draws there)."""
    return Lidar(
        fov_deg=setup.lidar_fov_deg,
        steps=setup.lidar_beams,
        min_range_m=setup.lidar_min_m,
        max_range_m=setup.lidar_max_m,
        rate_hz=1.0 / setup.control_dt,
        range_noise_m=setup.lidar_noise_m,
        dropout=setup.lidar_dropout,
        seed=world_seed(setup.seed, world_name),
    )


def run_world(nav: NavWorld, planner_name: str, setup: BenchSetup, record_path: bool = False, step_hook=None) -> dict:
    """One run of `planner_name` in `nav`; returns the per-world result (a JSON-ready dict).
    `step_hook(obs, planner)`, if given, is called instead of `planner.step(obs)` (and must
    return its command): `curlnav bench steptime` times a baseline on the same observations."""
    robot = setup.robot
    planner = make_planner(planner_name, robot, dict(setup.planner_settings))
    lidar = world_lidar(setup, nav.name)
    plant = MotorPlant(cruise_speed=robot.max_speed, gamma=setup.motor_gamma)
    plant.reset()
    footprint = Footprint(robot.length, robot.width)
    goal = np.array(nav.goal, dtype=float)
    state = DiffDriveState(*nav.start)
    planner.reset(np.array(state.pose), goal)
    world_step = WorldStep(
        nav.world, footprint, robot.track, nav.goal, nav.goal_radius_m, plant, substeps=setup.substeps
    )

    dt = setup.control_dt
    max_steps = round(nav.time_limit_s / dt)
    outcome, t_end, length = "timeout", nav.time_limit_s, 0.0
    compute = []
    modes: dict[str, int] = {}
    path = [state.pose]
    path_modes: list[str] = []
    contact = None
    contact_speed = None
    contact_move = None
    steps = 0
    before = np.array(state.pose)  # the pose a cycle earlier: the sweep ran from there
    for k in range(max_steps):
        pose = np.array(state.pose)
        beam_poses = None
        if setup.lidar_sweep:
            beam_poses = _between(before, pose, k * dt - dt + lidar.beam_offsets_s, k * dt, dt)
            ranges = lidar.sweep(nav.world, beam_poses, k * dt - dt)
            hits = lidar.hits(ranges, beam_poses)
        else:
            ranges = lidar.scan(nav.world, pose, k * dt)
            hits = lidar.hits(ranges, pose)
        before = pose
        obs = Observation(
            time=setup.clock_start_s + k * dt,
            pose=pose,
            velocity=np.array(state.velocity),
            goal=goal,
            angles=lidar.angles,
            ranges=ranges,
            hits=hits,
            range_max=lidar.max_range_m,
            beam_poses=beam_poses,
        )
        t0 = time.perf_counter_ns()
        cmd = planner.step(obs) if step_hook is None else step_hook(obs, planner)
        compute.append(time.perf_counter_ns() - t0)
        steps = k + 1
        modes[cmd.mode] = modes.get(cmd.mode, 0) + 1
        if cmd.gave_up:
            outcome, t_end = "no-way-through", k * dt
            break
        left, right = min(1.0, max(-1.0, cmd.left)), min(1.0, max(-1.0, cmd.right))
        move = world_step(state, left, right, dt, k * dt)
        state = move.state
        length += move.travelled
        if move.collided:
            contact, contact_speed, contact_move = move.contact, move.contact_speed, move
            outcome, t_end = "collision", k * dt + move.elapsed
        elif move.reached:
            outcome, t_end = "success", k * dt + move.elapsed
        if record_path:
            path.append(state.pose)
            path_modes.append(cmd.mode)
        if move.collided or move.reached:
            break

    success = outcome == "success"
    us = np.array(compute, dtype=float) / 1e3
    result = {
        "world": nav.name,
        "kind": nav.kind,
        "planner": planner_name,
        "passable": nav.passable,
        "outcome": outcome,
        "time_s": round(t_end, 4),
        "path_length_m": round(length, 4),
        "reference_path_m": round(nav.reference_path_m, 4),
        "path_ratio": round(length / nav.reference_path_m, 4) if success else None,
        "score": round(barn_score(success, t_end, nav.reference_path_m), 6),
        "steps": steps,
        "final_distance_m": round(math.dist(state.pose[:2], nav.goal), 4),
        "modes": dict(sorted(modes.items())),
        "compute_us_median": round(float(np.median(us)), 1) if len(us) else None,
        "compute_us_p99": round(float(np.percentile(us, 99)), 1) if len(us) else None,
        "compute_us_max": round(float(np.max(us)), 1) if len(us) else None,
        # Every step's planner compute time, us (the summary's percentiles pool them).
        "compute_us": [round(float(v)) for v in us],
        "contact_pose": None if contact is None else [round(float(v), 4) for v in contact],
        # Signed forward speed at the contact, m/s (< 0: backing into something).
        "contact_speed_mps": None if contact_speed is None else round(contact_speed, 4),
        # What it touched ("fixed" or "mover N") and whether the robot drove into it
        # (`curlnav.sim.step`'s rule: its touching point moving towards the obstacle).
        "contact_with": None if contact_move is None else contact_move.contact_with,
        "contact_against_robot": None if contact_move is None else contact_move.against_robot,
        "contact_approach_mps": None
        if contact_move is None or contact_move.approach_speed is None
        else round(contact_move.approach_speed, 4),
        # What the planner noticed on the way (loops, stalls, escapes), if it keeps a log.
        "events": [[round(t - setup.clock_start_s, 2), e] for t, e in getattr(planner, "events", [])],
    }
    if record_path:
        result["path"] = [[round(float(v), 4) for v in p] for p in path]
        result["path_modes"] = path_modes
    return result


def _run_job(job):
    index, nav, planner_name, setup, plot = job
    if not plot:
        return index, run_world(nav, planner_name, setup)
    directory, everything = plot
    res = run_world(nav, planner_name, setup, record_path=True)
    if everything or res["outcome"] != "success":
        from curlnav.bench.plot import plot_run  # matplotlib only when pictures are wanted

        name = f"{res['world']}-{planner_name}.png"
        res["plot"] = str(
            plot_run(nav, res, Footprint(setup.robot.length, setup.robot.width), os.path.join(directory, name))
        )
    del res["path"], res["path_modes"]
    return index, res


class Progress:
    """A one-line progress bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, label: str, stream=None):
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.done = 0
        self.counts = {o: 0 for o in OUTCOMES}
        self.t0 = time.monotonic()
        self._last_tenth = -1

    def update(self, result: dict) -> None:
        self.done += 1
        self.counts[result["outcome"]] += 1
        width = 30
        fill = round(width * self.done / self.total)
        counts = " ".join(f"{o[0]}{n}" for o, n in self.counts.items())
        line = (
            f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
            f"{counts} {time.monotonic() - self.t0:5.0f} s"
        )
        tenth = 10 * self.done // self.total
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        elif tenth != self._last_tenth:
            self.stream.write(line + "\n")
        self._last_tenth = tenth
        self.stream.flush()


def run_bench(
    worlds: list[NavWorld],
    planner_name: str,
    setup: BenchSetup,
    jobs: int = 0,
    progress: bool = True,
    label: str | None = None,
    plot: tuple[str, bool] | None = None,
) -> dict:
    """Every world with `planner_name`, in `jobs` processes (0: one per core); the report.
    With `plot` = (directory, everything), draw each run that failed (or every run) there."""
    # Refuse an unknown planner or setting before forking; record the settings used.
    planner = make_planner(planner_name, setup.robot, dict(setup.planner_settings))
    jobs = jobs or os.cpu_count() or 1
    label = label or planner_name
    bar = Progress(len(worlds), label) if progress else None
    results: list[dict | None] = [None] * len(worlds)
    t0 = time.monotonic()
    work = [(i, nav, planner_name, setup, plot) for i, nav in enumerate(worlds)]
    if jobs == 1 or len(worlds) == 1:
        for job in work:
            i, res = _run_job(job)
            results[i] = res
            if bar:
                bar.update(res)
    else:
        # Each process runs one world at a time: keep numpy's own threads out of the way.
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = [pool.submit(_run_job, job) for job in work]
            for fut in as_completed(futures):
                i, res = fut.result()
                results[i] = res
                if bar:
                    bar.update(res)
    wall = time.monotonic() - t0
    return {
        "planner": planner_name,
        "label": label,
        "setup": asdict(setup),
        "planner_settings": asdict(planner.settings),
        "jobs": jobs,
        "wall_time_s": round(wall, 2),
        "summary": summarize([r for r in results if r is not None]),
        "worlds": results,
    }


def summarize(results: list[dict]) -> dict:
    """Rates over all worlds, and the means BARN reports (score over all, path ratio over the
    successes). Worlds with no way through are counted apart: there the right outcome is
    "no way through" (or a timeout), and anything but a collision is acceptable."""
    n = len(results)
    passable = [r for r in results if r["passable"]]
    blocked = [r for r in results if not r["passable"]]

    def rate(rs: list[dict], o: str) -> float | None:
        return round(sum(r["outcome"] == o for r in rs) / len(rs), 4) if rs else None

    successes = [r for r in passable if r["outcome"] == "success"]
    steps_us = np.array([v for r in results for v in r.get("compute_us", ())], dtype=float)
    out = {
        "worlds": n,
        "passable_worlds": len(passable),
        "success_rate": rate(passable, "success"),
        "collision_rate": rate(passable, "collision"),
        "timeout_rate": rate(passable, "timeout"),
        "no_way_through_rate": rate(passable, "no-way-through"),
        "mean_score": round(statistics.fmean(r["score"] for r in passable), 4) if passable else None,
        "mean_path_ratio": round(statistics.fmean(r["path_ratio"] for r in successes), 4) if successes else None,
        "mean_time_s": round(statistics.fmean(r["time_s"] for r in successes), 2) if successes else None,
        "collisions": sum(r["outcome"] == "collision" for r in results),
        # A contact counts against the robot when it drove into the obstacle; the others are a
        # mover running into a robot that stood still, backed away or crossed its path.
        "collisions_against_robot": sum(
            r["outcome"] == "collision" and r.get("contact_against_robot", True) is not False for r in results
        ),
        "contacts_robot_stopped": sum(
            r["outcome"] == "collision" and r.get("contact_against_robot") is False for r in results
        ),
        "collisions_backing_up": sum(
            r["outcome"] == "collision" and (r.get("contact_speed_mps") or 0.0) < 0 for r in results
        ),
        # The planner's compute per step, over every step of every world.
        "compute_us_median": round(float(np.median(steps_us)), 1) if len(steps_us) else None,
        "compute_us_p99": round(float(np.percentile(steps_us, 99)), 1) if len(steps_us) else None,
        "compute_us_max": round(float(steps_us.max()), 1) if len(steps_us) else None,
    }
    kinds = sorted({r.get("kind", "") for r in results})
    if len(kinds) > 1:
        out["by_kind"] = {
            k: {
                "worlds": len(rs),
                "passable": sum(r["passable"] for r in rs),
                **{o: sum(r["outcome"] == o for r in rs) for o in OUTCOMES},
            }
            for k in kinds
            for rs in [[r for r in results if r.get("kind", "") == k]]
        }
    if blocked:
        out["blocked_worlds"] = len(blocked)
        out["blocked_no_way_through_rate"] = rate(blocked, "no-way-through")
        out["blocked_timeout_rate"] = rate(blocked, "timeout")
        out["blocked_collision_rate"] = rate(blocked, "collision")
    return out
