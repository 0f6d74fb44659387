"""The digital twin on BARN's worlds against the plain simulator: how much of the navigation
benchmark's result survives the real stack (drivers, EKF, firmware, the virtual UNO's motors).

Run with `make bench-twin` (or `.venv/bin/python tools/bench/twin_barn.py --help`). For each
BARN world the program
  - builds the world's scenario from the packaged `barn-10` scenario (BARN's start and goal,
    the URG-04LX with its noise): the template's text with its `barn` file and title changed
    and, unless --template-robot, the robot made a robot's rather than any default
    (`BARN_ROBOT`: its own size and track, the LIDAR off-centre and turned, 240 degrees, blind
    behind), loaded by `curlnav.sim.scenario.load_scenario` like any scenario file;
  - runs `run_twin(scenario, out)` in lockstep (deterministic), in a process of its own (each
    run starts a harness and three fake devices), as a robot: its clocks at a seeded uptime
    (the URG's stamp near its wrap) and the --pause faults in every run;
  - runs, as the baseline in the same run, the navigation benchmark's own per-world function
    (`curlnav.bench.nav.run_world`, perfect pose, no firmware, no drivers) twice: with the
    benchmark's setup as `curlnav bench nav` runs it (2 m/s Jackal, 270-degree 10 m LIDAR),
    and with the twin's robot and LIDAR (the same body, track and speed, the URG-04LX's 240
    degrees and 5.6 m cast from where the twin's LIDAR sits and turned as it is), so that what
    differs between the second and the twin is the stack, not the robot or the sensor.
It prints whether the target is met: the twin's success within 0.02 of the matched
simulator's, with no collision.
It prints a line per world and writes OUT/twin-barn.md (the summary and the worlds where the
twin and the simulator disagree), OUT/twin-barn.json (per world) and, per world,
OUT/twin-barn/<world>/ with the twin's result.json and trajectory.png (run.mcap kept for the
runs that did not reach the goal, or for all with --keep-logs).
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import math
import multiprocessing
import os
import platform
import re
import shlex
import signal
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from curlnav.geometry import wrap_angle

REPO = Path(__file__).resolve().parents[2]
DEFAULT_WORLDS = REPO.parent / "shared" / "worlds" / "barn"
TEMPLATE = "barn-10"  # the packaged scenario every world's scenario is made from
PLANNER = "curlnav"
# The twin's runtime configuration leaves guidance.clearance_m at its default and drives at
# cruise 1.0 of the robot's top speed (curlnav.runtime.twin.run_twin); the matched baseline's
# planner gets the same two settings.
RUNTIME_CLEARANCE_M = 0.15
RUNTIME_CRUISE = 1.0
# The robot of the default run: its size, track and LIDAR mount differ from every default (the
# Jackal of `RobotSpec` and of the template, the runtime configuration's, `LidarMount`'s and the
# twin's own 0.4 x length ahead on the centre line): a 0.46 x 0.38 m body on a 0.34 m track,
# the URG-04LX 0.13 m ahead of the centre, 0.025 m to the left, turned 4 degrees to the left.
BARN_ROBOT = {
    "footprint_m": (0.46, 0.38),
    "track_m": 0.34,
    "lidar_mount_x_m": 0.13,
    "lidar_mount_y_m": 0.025,
    "lidar_mount_yaw_deg": 4.0,
}
TARGET_SUCCESS_GAP = 0.02  # the twin's success within this of the matched simulator's


class BenchError(RuntimeError):
    """A request the program cannot run (bad world list, missing directory); no traceback."""


class WallLimit(Exception):
    """A twin run that took longer than --wall-limit wall seconds."""


class Warnings(logging.Handler):
    """The warnings the runtime and its drivers log during one run (a timed-out reply and its
    retry, a reconnect): counted per world, the first few kept word for word."""

    KEEP = 8

    def __init__(self):
        super().__init__(logging.WARNING)
        self.count = 0
        self.first: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1
        if len(self.first) < self.KEEP:
            self.first.append(f"{record.name}: {record.getMessage()}"[:300])


# ---- which worlds ---------------------------------------------------------------------------


def parse_world_numbers(spec: str, available: list[int]) -> list[int]:
    """BARN world numbers from "10", "0-98", "10,12,40-60" (ranges inclusive; a range takes the
    worlds of the directory inside it, a single number must be one of them)."""
    have = set(available)
    chosen: set[int] = set()
    for part in spec.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise BenchError(f"--worlds: {part!r} is not a world number or a range A-B (in {spec!r})")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else None
        if hi is None:
            if lo not in have:
                raise BenchError(
                    f"--worlds: BARN world {lo} is not in the worlds directory "
                    f"(it has {len(have)} worlds, {min(have)} to {max(have)})"
                )
            chosen.add(lo)
        else:
            if hi < lo:
                raise BenchError(f"--worlds: range {part!r} ends before it starts")
            inside = [n for n in available if lo <= n <= hi]
            if not inside:
                raise BenchError(f"--worlds: no world of the directory lies in {part!r}")
            chosen.update(inside)
    return [n for n in available if n in chosen]


def select_worlds(args) -> list:
    from curlnav.bench.worlds import WorldsError, load_barn_dir

    try:
        worlds = load_barn_dir(args.worlds_dir)
    except WorldsError as exc:
        raise BenchError(str(exc)) from None
    numbers = [int(w.name.split("-")[1]) for w in worlds]
    if args.worlds:
        keep = set(parse_world_numbers(args.worlds, numbers))
        worlds = [w for w, n in zip(worlds, numbers) if n in keep]
    if args.every < 1:
        raise BenchError(f"--every must be at least 1, got {args.every}")
    worlds = worlds[:: args.every]
    if args.limit is not None:
        if args.limit < 1:
            raise BenchError(f"--limit must be at least 1, got {args.limit}")
        worlds = worlds[: args.limit]
    return worlds


# ---- one world's scenario -------------------------------------------------------------------


def template_path() -> Path:
    from curlnav.sim.scenario import find_scenario

    return find_scenario(TEMPLATE)


def world_scenario(template_text: str, csv_path: Path, name: str, folder: Path, robot: dict | None = None):
    """The template scenario with BARN world `csv_path` in it, as a file in `folder`, loaded
    (and so checked) by the scenario module itself. `robot` (as `BARN_ROBOT`): the body, track
    and LIDAR mount put in place of the template's."""
    from curlnav.sim.scenario import load_scenario

    number = int(name.split("-")[1])
    edits = [
        (r'^barn\s*=\s*"[^"]*"', f"barn = {json.dumps(str(csv_path))}"),
        (r'^title\s*=\s*"[^"]*"', f'title = "BARN world {number} through the LIDAR"'),
    ]
    if robot is not None:
        length, width = robot["footprint_m"]
        edits += [
            (r"^footprint_m\s*=.*$", f"footprint_m = [{length!r}, {width!r}]"),
            (r"^track_m\s*=.*$", f"track_m = {robot['track_m']!r}"),
        ]
    text = template_text
    for pattern, line in edits:
        text, n = re.subn(pattern, line, text, count=2, flags=re.MULTILINE)
        if n != 1:
            raise BenchError(
                f"{TEMPLATE}.toml: expected one line matching {pattern!r}, found {n}: the template has changed"
            )
    if robot is not None:
        if re.search(r"^\[twin\]", text, flags=re.MULTILINE):
            raise BenchError(f"{TEMPLATE}.toml: has a [twin] table of its own: the template has changed")
        mount = "".join(
            f"{key} = {robot[key]!r}\n" for key in ("lidar_mount_x_m", "lidar_mount_y_m", "lidar_mount_yaw_deg")
        )
        text = text.rstrip("\n") + "\n\n[twin]\n" + mount
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return load_scenario(path)


def matched_setup(scenario):
    """The navigation benchmark's setup with the twin's robot, LIDAR and planner settings."""
    from curlnav.bench.nav import BenchSetup
    from curlnav.planners import RobotSpec

    lidar = scenario.lidar
    robot = RobotSpec(
        length=scenario.footprint.length,
        width=scenario.footprint.width,
        track=scenario.track,
        max_speed=scenario.cruise_speed,
    )
    return replace(
        BenchSetup(),
        robot=robot,
        lidar_fov_deg=lidar.fov_deg,
        lidar_beams=lidar.steps,
        lidar_min_m=lidar.min_range_m,
        lidar_max_m=lidar.max_range_m,
        lidar_noise_m=lidar.range_noise_m,
        lidar_dropout=lidar.dropout,
        planner_settings=(("clearance", RUNTIME_CLEARANCE_M), ("cruise_speed", RUNTIME_CRUISE * scenario.cruise_speed)),
    )


def lidar_mount(scenario) -> tuple[float, float, float]:
    """Where the twin puts the scenario's LIDAR: (x, y) on the robot, m, and its yaw, rad (as
    `curlnav.runtime.twin.run_twin` reads the [twin] table)."""
    tw = scenario.twin
    return (
        tw.get("lidar_mount_x_m", 0.4 * scenario.footprint.length),
        tw.get("lidar_mount_y_m", 0.0),
        math.radians(tw.get("lidar_mount_yaw_deg", 0.0)),
    )


class MountedLidar:
    """The matched baseline's LIDAR where the twin's is: `run_world`'s step hook, which casts
    each cycle's scan from the sensor's pose (the mount's offset and yaw on the robot's true
    pose) instead of the robot's centre, and gives the planner what the runtime gives it: beam
    angles from the heading (the sensor's angles + the mount's yaw), the ranges from the
    sensor, the hits in the world frame, the sensor's place on the robot."""

    def __init__(self, nav, setup, mount: tuple[float, float, float]):
        from curlnav.bench.nav import world_lidar

        self.world = nav.world
        self.mount = mount
        self.lidar = world_lidar(setup, nav.name)  # the benchmark's own, with its seed
        self.angles = self.lidar.angles + mount[2]

    def __call__(self, obs, planner):
        from curlnav.drivers.fakes.simlidar import sensor_pose  # the twin's own, for its fake URG

        at = sensor_pose(obs.pose, *self.mount)
        ranges = self.lidar.scan(self.world, at)
        hits = self.lidar.hits(ranges, at)
        # where the beams start (the mount's offset), as the runtime tells the planner: its mover
        # tracker casts older scans' beams from there
        return planner.step(replace(obs, angles=self.angles, ranges=ranges, hits=hits, sensor=self.mount[:2]))


def run_matched(nav, scenario) -> dict:
    """The navigation benchmark's run of `nav` with the twin's robot and its LIDAR where it sits."""
    from curlnav.bench.nav import run_world

    setup = matched_setup(scenario)
    return run_world(nav, PLANNER, setup, step_hook=MountedLidar(nav, setup, lidar_mount(scenario)))


# ---- one world, in a worker process ---------------------------------------------------------


def _sim_record(res: dict) -> dict:
    keep = (
        "outcome",
        "time_s",
        "path_length_m",
        "final_distance_m",
        "steps",
        "contact_pose",
        "contact_speed_mps",
        "score",
    )
    return {k: res[k] for k in keep}


TURN_BANDS = ((0.0, 0.2, "straight"), (1.0, math.inf, "turning"))  # |omega| rad/s


def log_checks(log_path: Path, poses: np.ndarray, step_s: float, circles: np.ndarray, t0: float = 0.0) -> dict:
    """From the run log: the runtime's estimate in each cycle (/estimate) against the true pose
    at the same simulated time (median, max and last position error, heading error), and how
    far the cycle's LIDAR hits (/hits, in the world frame as the runtime placed them) lie from
    the surface of the nearest obstacle, by how fast the robot turned (estimate's omega).
    `t0`: the runtime's clock when the simulation began (the twin's uptime)."""
    from curlnav.runtime.log import read_log
    from curlnav.runtime.topics import unpack_points

    _, topics = read_log(log_path)
    pos, head, at = [], [], []
    omega = {}
    for ts, m in topics.get("/estimate", []):
        if not m["usable"] or m["x"] is None or m["theta"] is None:
            continue
        omega[round(ts, 6)] = abs(m["omega"]) if m["omega"] is not None else None
        k = min(len(poses) - 1, max(0, round((m["t"] - t0) / step_s)))
        x, y, th = poses[k]
        pos.append(math.hypot(m["x"] - x, m["y"] - y))
        head.append(abs(math.degrees(wrap_angle(m["theta"] - th))))
        at.append(m["t"] - t0)
    if not pos:
        return {"estimation": {"cycles_estimated": 0}, "hits_off": {}}
    worst = int(np.argmax(pos))
    estimation = {
        "cycles_estimated": len(pos),
        "position_median_m": round(float(np.median(pos)), 4),
        "position_max_m": round(float(pos[worst]), 4),
        "position_max_at_s": round(at[worst], 2),
        "position_last_m": round(float(pos[-1]), 4),
        "heading_median_deg": round(float(np.median(head)), 3),
        "heading_max_deg": round(float(np.max(head)), 3),
        "heading_last_deg": round(float(head[-1]), 3),
    }
    per_cycle = []  # (|omega|, median and 90th percentile of |hit to surface|)
    for ts, m in topics.get("/hits", []):
        w = omega.get(round(ts, 6))
        hits, _ = unpack_points(m)
        if w is None or not len(hits) or not len(circles):
            continue
        d = np.hypot(hits[:, None, 0] - circles[None, :, 0], hits[:, None, 1] - circles[None, :, 1])
        off = np.abs(np.min(d - circles[None, :, 2], axis=1))
        per_cycle.append((w, float(np.median(off)), float(np.percentile(off, 90))))
    hits_off = {}
    for lo, hi, band in TURN_BANDS:
        rows = [c for c in per_cycle if lo <= c[0] < hi]
        if rows:
            hits_off[band] = {
                "cycles": len(rows),
                "median_m": round(float(np.median([c[1] for c in rows])), 4),
                "p90_m": round(float(np.median([c[2] for c in rows])), 4),
            }
    return {"estimation": estimation, "hits_off": hits_off}


def twin_run_options(args) -> dict:
    """`run_twin`'s keyword arguments for every run, from the command line: how the twin is a
    robot (its clocks, the faults). JSON-ready: they go into the report as they are."""
    return {"robot_clocks": not args.zero_clocks, "pauses": list(args.pause)}


def run_twin_world(scenario, out: Path, keep_log: bool, options: dict) -> dict:
    """One twin run; `options` as `twin_run_options` gives them."""
    from curlnav.runtime.twin import STEP_S, Pause, run_twin
    from curlnav.sim.plot import plot_trajectory

    kwargs = dict(options, pauses=[Pause.parse(p) for p in options.get("pauses", ())])
    t0 = time.monotonic()
    result, rt = run_twin(scenario, out, **kwargs)
    wall = time.monotonic() - t0
    summary = result.summary()
    timing = rt.stats.summary()
    total = timing.get("total", {})
    ekf = rt.estimator.ekf
    stops = collections.Counter(e.detail for e in rt.events if e.kind == "stop")
    summary["runtime"] = {
        "cycles": rt.stats.cycles,
        "drives": rt.stats.drives,
        "stops": rt.stats.stops,
        "stale_scans_skipped": rt.lidar.stats.stale_skipped,
        "timing_ms": timing,
        "events": [[round(e.t, 3), e.kind, e.detail] for e in rt.events],
    }
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_trajectory(result, out / "trajectory.png")
    log = out / "run.mcap"
    record = {
        "outcome": result.outcome,
        "error": None,
        "simulated_time_s": summary["simulated_time_s"],
        "path_length_m": summary["path_length_m"],
        "final_distance_m": summary["final_distance_m"],
        "collision_pose": summary["collision_pose"],
        "wall_s": round(wall, 2),
        "cycles": rt.stats.cycles,
        "drives": rt.stats.drives,
        "stops": rt.stats.stops,
        "stop_reasons": dict(stops),
        "runtime_outcome": rt.outcome,
        "uwb_rejected": ekf.rejected_uwb,
        "uwb_reseeded": ekf.reseeded_uwb,
        "scan_to_drive_median_ms": round(total["median_ms"], 3) if total else None,
        "scan_to_drive_p99_ms": round(total["p99_ms"], 3) if total else None,
        "stale_scans_skipped": rt.lidar.stats.stale_skipped,
        "lidar_dropped_scans": rt.lidar.stats.dropped_scans,
        "firmware_bad_frames": rt.firmware.bad_frames,
        "readings_dropped": dict(rt.rejected_readings),
        "self_hits": rt.self_hits,
        "clocks": rt.clocks,
        "faults": rt.faults,
        **(
            log_checks(log, result.poses, STEP_S, scenario.world.hard_circles(), rt.clocks["uptime_s"])
            if log.is_file()
            else {"estimation": {}, "hits_off": {}}
        ),
        "folder": str(out),
    }
    if log.is_file() and not keep_log and result.outcome == "reached":
        log.unlink()
    return record


def _on_alarm(signum, frame):
    raise WallLimit()


def run_one(job: dict) -> dict:
    """One world: both simulator baselines, then the twin (its failures recorded, not raised)."""
    from curlnav.bench.nav import BenchSetup, run_world

    nav, out = job["nav"], Path(job["out"])
    record = {"world": nav.name, "reference_path_m": nav.reference_path_m}
    with tempfile.TemporaryDirectory(prefix="twin-barn-") as tmp:
        scenario = world_scenario(job["template_text"], Path(job["csv"]), nav.name, Path(tmp), job["robot"])
        t0 = time.monotonic()
        record["sim"] = _sim_record(run_world(nav, PLANNER, BenchSetup()))
        record["sim_matched"] = _sim_record(run_matched(nav, scenario))
        record["sim_wall_s"] = round(time.monotonic() - t0, 2)
        out.mkdir(parents=True, exist_ok=True)
        warnings = Warnings()
        logging.getLogger().addHandler(warnings)
        signal.signal(signal.SIGALRM, _on_alarm)
        signal.alarm(job["wall_limit"])
        t0 = time.monotonic()
        try:
            record["twin"] = run_twin_world(scenario, out, job["keep_logs"], job["twin"])
        except WallLimit:
            record["twin"] = {
                "outcome": "error",
                "wall_s": round(time.monotonic() - t0, 2),
                "error": f"no outcome within the wall-time limit of {job['wall_limit']} s",
                "folder": str(out),
            }
        except Exception as exc:  # a run that broke is a result too: counted and shown
            record["twin"] = {
                "outcome": "error",
                "wall_s": round(time.monotonic() - t0, 2),
                "error": f"{type(exc).__name__}: {exc}",
                "folder": str(out),
            }
        finally:
            signal.alarm(0)
            logging.getLogger().removeHandler(warnings)
        record["twin"]["warnings"] = warnings.count
        record["twin"]["warnings_first"] = warnings.first
    return record


# ---- the report -----------------------------------------------------------------------------


def succeeded(outcome: str) -> bool:
    return outcome in ("success", "reached")


RUNS = (
    ("sim", "sim, bench nav setup (2 m/s, 270 deg 10 m LIDAR)"),
    ("sim_matched", "sim, the twin's robot and LIDAR (1 m/s, URG-04LX)"),
    ("twin", "twin (runtime, drivers, EKF, firmware in the virtual UNO)"),
)


def gave_up(r: dict, key: str) -> bool:
    """The planner said "no way through" and the run did not reach (a twin run of an older
    runtime stopped the robot then and stood until its time was up)."""
    run = r[key]
    if succeeded(run["outcome"]):
        return False
    return run["outcome"] == "no-way-through" or (key == "twin" and "no way through" in run.get("stop_reasons", {}))


def _time(r: dict, key: str) -> float:
    return r[key]["time_s"] if key != "twin" else r["twin"]["simulated_time_s"]


def summarize(records: list[dict]) -> dict:
    n = len(records)
    out = {"worlds": n}
    all_reach = [r for r in records if all(succeeded(r[k]["outcome"]) for k, _ in RUNS)]
    for key, _ in RUNS:
        outcomes = collections.Counter(r[key]["outcome"] for r in records)
        wins = [r for r in records if succeeded(r[key]["outcome"])]
        out[key] = {
            "success_rate": round(len(wins) / n, 4) if n else None,
            "outcomes": dict(sorted(outcomes.items())),
            "collisions": outcomes.get("collision", 0),
            "gave_up": sum(gave_up(r, key) for r in records),
            "timeouts": sum(r[key]["outcome"] == "timeout" and not gave_up(r, key) for r in records),
            "mean_time_s": round(statistics.fmean(_time(r, key) for r in wins), 2) if wins else None,
            "mean_time_all_reach_s": round(statistics.fmean(_time(r, key) for r in all_reach), 2)
            if all_reach
            else None,
        }
    twins = [r["twin"] for r in records if r["twin"]["outcome"] != "error"]
    if twins:

        def med(xs):
            return round(statistics.median(xs), 3) if xs else None

        est = [t["estimation"] for t in twins if t["estimation"].get("cycles_estimated")]
        out["twin_runtime"] = {
            "runs": len(twins),
            "wall_s_median": med([t["wall_s"] for t in twins]),
            "wall_s_total": round(sum(r["twin"]["wall_s"] for r in records), 1),
            "cycles_median": med([t["cycles"] for t in twins]),
            "stops_total": sum(t["stops"] for t in twins),
            "stops_where_it_never_gave_up": sum(t["stops"] for t in twins if "no way through" not in t["stop_reasons"]),
            "worlds_with_stops_beyond_the_last": sum(t["stops"] > 1 for t in twins),
            "uwb_rejected_total": sum(t["uwb_rejected"] for t in twins),
            "uwb_reseeded_total": sum(t["uwb_reseeded"] for t in twins),
            "worlds_with_rejected_uwb": sum(t["uwb_rejected"] > 0 for t in twins),
            "scan_to_drive_median_ms": med(
                [t["scan_to_drive_median_ms"] for t in twins if t["scan_to_drive_median_ms"] is not None]
            ),
            "lidar_dropped_scans_total": sum(t["lidar_dropped_scans"] for t in twins),
            "firmware_bad_frames_total": sum(t["firmware_bad_frames"] for t in twins),
            "warnings_total": sum(t["warnings"] for t in twins),
            "worlds_with_warnings": sum(t["warnings"] > 0 for t in twins),
            "estimate_position_median_m": med([e["position_median_m"] for e in est]),
            "estimate_position_max_m": max((e["position_max_m"] for e in est), default=None),
            "estimate_heading_max_deg": max((e["heading_max_deg"] for e in est), default=None),
            **{
                f"hits_off_{band}_{q}_m": med(
                    [t["hits_off"][band][f"{q}_m"] for t in twins if band in t.get("hits_off", {})]
                )
                for _, _, band in TURN_BANDS
                for q in ("median", "p90")
            },
        }
    out["all_three_reach"] = len(all_reach)
    out["target"] = target(out)
    out["disagree_with_sim"] = [r["world"] for r in records if disagrees(r, "sim")]
    out["disagree_with_sim_matched"] = [r["world"] for r in records if disagrees(r, "sim_matched")]
    return out


def target(summary: dict) -> dict:
    """The twin's target: its success within TARGET_SUCCESS_GAP of the simulator's with the
    same robot and LIDAR, and no collision (a run that broke counts as not reaching)."""
    twin, sim = summary["twin"]["success_rate"], summary["sim_matched"]["success_rate"]
    if twin is None or sim is None:
        return {"met": False, "gap": None}
    gap = round(abs(twin - sim), 4)
    collisions = summary["twin"]["collisions"]
    return {
        "twin_success": twin,
        "sim_matched_success": sim,
        "gap": gap,
        "max_gap": TARGET_SUCCESS_GAP,
        "twin_collisions": collisions,
        "met": gap <= TARGET_SUCCESS_GAP + 1e-9 and collisions == 0,
    }


def target_line(t: dict) -> str:
    if t.get("gap") is None:
        return "Target (twin within 0.02 of the matched simulator's success, no collision): no runs, NOT met."
    return (
        f"Target: twin success {t['twin_success']:.3f} vs the simulator with the twin's robot and LIDAR "
        f"{t['sim_matched_success']:.3f}, gap {t['gap']:.3f} (at most {t['max_gap']}); twin collisions "
        f"{t['twin_collisions']} (none allowed): {'met' if t['met'] else 'NOT met'}."
    )


def robot_sentence(robot: dict | None) -> str:
    if robot is None:
        return f"the {TEMPLATE} template's robot (BARN's Jackal, the LIDAR ahead on the centre line)"
    (length, width), yaw = robot["footprint_m"], robot["lidar_mount_yaw_deg"]
    side = "left" if robot["lidar_mount_y_m"] >= 0 else "right"
    turn = "left" if yaw >= 0 else "right"
    return (
        f"a {length:g} x {width:g} m body on a {robot['track_m']:g} m track, the URG-04LX (240 degrees, "
        f"blind behind) {robot['lidar_mount_x_m']:g} m ahead of the centre and "
        f"{abs(robot['lidar_mount_y_m']):g} m to the {side}, turned {abs(yaw):g} degrees to the {turn}"
    )


def disagrees(r: dict, key: str) -> bool:
    return succeeded(r[key]["outcome"]) != succeeded(r["twin"]["outcome"])


def _fmt(v, spec: str = "{}") -> str:
    return "-" if v is None else spec.format(v)


def _twin_detail(t: dict) -> str:
    if t["outcome"] == "error":
        return t["error"]
    bits = []
    if t.get("collision_pose"):
        x, y, th = t["collision_pose"]
        bits.append(f"contact at ({x:.2f}, {y:.2f}) heading {math.degrees(th):.0f} deg")
    # the STOP that ends every run ("simulation: ...", "target reached") says nothing
    reasons = {
        k: v for k, v in t.get("stop_reasons", {}).items() if k != "target reached" and not k.startswith("simulation:")
    }
    if reasons:
        bits.append("stopped: " + "; ".join(f"{k} (x{v})" for k, v in reasons.items()))
    e = t.get("estimation", {})
    if e.get("cycles_estimated"):
        bits.append(
            f"estimate off by {e['position_last_m'] * 100:.0f} cm / "
            f"{e['heading_last_deg']:.1f} deg at the end (max {e['position_max_m'] * 100:.0f} cm)"
        )
    turning = t.get("hits_off", {}).get("turning")
    if turning:
        bits.append(
            f"hits off the obstacles when turning: median {turning['median_m'] * 100:.0f}"
            f" cm, p90 {turning['p90_m'] * 100:.0f} cm"
        )
    if t.get("uwb_rejected"):
        bits.append(f"UWB rejected {t['uwb_rejected']}, reseeded {t['uwb_reseeded']}")
    if t.get("warnings"):
        bits.append(f"{t['warnings']} runtime warnings")
    return "; ".join(bits) or "-"


def _hits_sentence(tr: dict) -> str:
    def cm(v):
        return _fmt(v and v * 100, "{:.1f}")

    if tr.get("hits_off_straight_median_m") is None:
        return ""
    return (
        "LIDAR hits as the runtime placed them, distance to the nearest obstacle's surface "
        "(median over runs of each run's per-cycle median / 90th percentile): driving "
        f"straight (|omega| < 0.2 rad/s) {cm(tr['hits_off_straight_median_m'])} / "
        f"{cm(tr['hits_off_straight_p90_m'])} cm, turning (|omega| >= 1 rad/s) "
        f"{cm(tr['hits_off_turning_median_m'])} / {cm(tr['hits_off_turning_p90_m'])} cm. "
    )


def _firmware_clock(records: list[dict]) -> str:
    """Where the firmware's 32-bit time_ms stood at boot, from the runs' clocks (a twin that
    sets it reports `fw_boot_ms`; one that does not, nothing)."""
    before = [
        (2**32 - r["twin"]["clocks"]["fw_boot_ms"]) / 1000.0
        for r in records
        if r["twin"].get("clocks", {}).get("fw_boot_ms")
    ]
    if not before:
        return ""
    return f", the firmware's time_ms {min(before):.1f} to {max(before):.1f} s before its 32-bit wrap at boot"


def markdown(report: dict) -> str:
    s, records = report["summary"], report["worlds"]
    lines = [
        "| run | worlds | success | collisions | gave up (no way through) | "
        "timeouts (still trying) | other failures | mean time s (its successes) | "
        "mean time s (worlds all three reach) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, label in RUNS:
        r = s[key]
        other = s["worlds"] - round(r["success_rate"] * s["worlds"]) - r["collisions"] - r["gave_up"] - r["timeouts"]
        lines.append(
            f"| {label} | {s['worlds']} | {_fmt(r['success_rate'], '{:.3f}')} | "
            f"{r['collisions']} | {r['gave_up']} | {r['timeouts']} | {other} | "
            f"{_fmt(r['mean_time_s'], '{:.1f}')} | "
            f"{_fmt(r['mean_time_all_reach_s'], '{:.1f}')} |"
        )
    lines.append("")
    tr = s.get("twin_runtime")
    if tr:
        lines.append(
            f"Twin runtime over {tr['runs']} runs: {tr['cycles_median']:g} cycles per run "
            f"(median), {tr['stops_total']} STOPs in all ({tr['stops_where_it_never_gave_up']} "
            f"in the runs where the planner never gave up), scan->DRIVE median "
            f"{_fmt(tr['scan_to_drive_median_ms'], '{:.2f}')} ms (median of the runs' medians, "
            f"wall clock), UWB fixes rejected {tr['uwb_rejected_total']} (in "
            f"{tr['worlds_with_rejected_uwb']} worlds), re-seeded {tr['uwb_reseeded_total']}, "
            f"LIDAR scans dropped {tr['lidar_dropped_scans_total']}, bad firmware frames "
            f"{tr['firmware_bad_frames_total']}, runtime warnings {tr['warnings_total']} (in "
            f"{tr['worlds_with_warnings']} worlds); estimate vs truth: position error median "
            f"{_fmt(tr['estimate_position_median_m'] and tr['estimate_position_median_m'] * 100, '{:.1f}')}"
            f" cm, max {_fmt(tr['estimate_position_max_m'] and tr['estimate_position_max_m'] * 100, '{:.0f}')}"
            f" cm, heading max {_fmt(tr['estimate_heading_max_deg'], '{:.1f}')} deg. "
            + _hits_sentence(tr)
            + "Wall time "
            f"per twin run {tr['wall_s_median']:.1f} s (median), {report['jobs']} processes, "
            f"{report['wall_time_s']:.0f} s in all."
        )
        lines.append("")
    outcomes = ", ".join(f"{k}: " + ", ".join(f"{o} {n}" for o, n in s[k]["outcomes"].items()) for k, _ in RUNS)
    lines.append(f"Outcomes: {outcomes}.")
    lines.append("")
    bad = [r for r in records if disagrees(r, "sim") or disagrees(r, "sim_matched")]
    lines.append(f"Worlds where the twin and a simulator run disagree (reached or not): {len(bad)}")
    lines.append("")
    if bad:
        lines += ["| world | sim | sim, twin's robot | twin | what the twin saw |", "|---|---|---|---|---|"]
        for r in bad:
            t = r["twin"]

            def cell(o, tt):
                return f"{o} {tt:.1f} s" if tt is not None else o

            lines.append(
                f"| {r['world']} | {cell(r['sim']['outcome'], r['sim']['time_s'])} | "
                f"{cell(r['sim_matched']['outcome'], r['sim_matched']['time_s'])} | "
                f"{cell(t['outcome'], t.get('simulated_time_s'))} | {_twin_detail(t)} |"
            )
        lines.append("")
    opts = report.get("twin_options")
    if opts:
        dropped = sum(sum(r["twin"].get("readings_dropped", {}).values()) for r in records)
        self_hits = sum(r["twin"].get("self_hits", 0) for r in records)
        clocks = (
            "at a seeded uptime (hours to weeks), the URG stamp near its wrap" + _firmware_clock(records)
            if opts["robot_clocks"]
            else "from 0"
        )
        lines.append(
            f"The twin as a robot: {robot_sentence(report.get('robot'))}, the same in the "
            f"simulator run with the twin's robot; clocks {clocks}; faults "
            f"{', '.join(opts['pauses']) or 'none'} in every run; late readings "
            f"refused and counted {dropped}, LIDAR returns dropped as self-hits "
            f"{self_hits}."
        )
        lines.append("")
    if "target" in s:
        lines.append(target_line(s["target"]))
        lines.append("")
    lines.append(
        f"Command: `{report['command']}`; planner {PLANNER}; scenario template "
        f"{TEMPLATE}; worlds from {report['worlds_dir']}."
    )
    return "\n".join(lines) + "\n"


def progress_line(i: int, n: int, r: dict, elapsed: float) -> str:
    t = r["twin"]
    twin = f"{t['outcome']} {t['simulated_time_s']:.1f} s" if t["outcome"] != "error" else f"error ({t['error'][:60]})"
    if t.get("warnings"):
        twin += f", {t['warnings']} warnings"
    flag = "  DISAGREE" if disagrees(r, "sim") or disagrees(r, "sim_matched") else ""
    return (
        f"[{i:3d}/{n}] {r['world']}  twin {twin}, wall {t['wall_s']:.1f} s  |  "
        f"sim {r['sim']['outcome']} {r['sim']['time_s']:.1f} s  "
        f"sim(twin's robot) {r['sim_matched']['outcome']} {r['sim_matched']['time_s']:.1f} s"
        f"  [{elapsed / 60:.1f} min]{flag}"
    )


# ---- main -----------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="The digital twin (lockstep) on BARN worlds against the plain simulator's "
        "navigation benchmark on the same worlds; writes OUT/twin-barn.md and .json."
    )
    p.add_argument(
        "--worlds-dir", type=Path, default=DEFAULT_WORLDS, help=f"a BARN-format directory (default {DEFAULT_WORLDS})"
    )
    p.add_argument(
        "--worlds",
        metavar="SPEC",
        help="BARN world numbers, as in world_NNN.csv: '10', '0-98', '10,40-60' "
        "(default: every world of the directory)",
    )
    p.add_argument("--every", type=int, default=1, metavar="K", help="every K-th selected world")
    p.add_argument("--limit", type=int, metavar="N", help="at most N worlds")
    p.add_argument(
        "--jobs", type=int, default=2, metavar="N", help="worker processes, a fresh one per world (default 2)"
    )
    p.add_argument("--out", type=Path, default=REPO / "build" / "bench", help="output folder (default build/bench)")
    p.add_argument(
        "--keep-logs", action="store_true", help="keep every world's run.mcap (default: only those that did not reach)"
    )
    p.add_argument(
        "--wall-limit",
        type=int,
        default=600,
        metavar="S",
        help="a twin run without an outcome after S wall seconds is an error (default 600)",
    )
    p.add_argument(
        "--pause",
        action="append",
        default=[],
        metavar="WHAT@AT:FOR",
        help="a fault in every twin run, as `curlnav twin --pause` (repeatable), e.g. imu@4:0.3 host@6:0.3",
    )
    p.add_argument(
        "--zero-clocks",
        action="store_true",
        help="start the twin's clocks at 0 (default: a robot's, at a seeded uptime)",
    )
    p.add_argument(
        "--template-robot",
        action="store_true",
        help=f"the robot of the {TEMPLATE} template (BARN's Jackal, the LIDAR ahead on the centre line) "
        "instead of BARN_ROBOT's (default: a body, track and LIDAR mount unlike any default)",
    )
    p.add_argument(
        "--from-json",
        type=Path,
        metavar="FILE",
        help="run nothing: summarise the per-world results of an earlier run's "
        "twin-barn.json again (rewrites it and the .md next to it)",
    )
    args = p.parse_args(argv)
    if args.from_json:
        return rewrite(args.from_json)
    try:
        if args.jobs < 1:
            raise BenchError(f"--jobs must be at least 1, got {args.jobs}")
        if args.wall_limit < 1:
            raise BenchError(f"--wall-limit must be at least 1 s, got {args.wall_limit}")
        from curlnav.runtime.twin import Pause

        for text in args.pause:
            try:
                Pause.parse(text)
            except ValueError as exc:
                raise BenchError(str(exc)) from None
        robot = None if args.template_robot else BARN_ROBOT
        twin_options = twin_run_options(args)
        args.worlds_dir = args.worlds_dir.resolve()  # the scenario files live elsewhere
        worlds = select_worlds(args)
        from curlnav.bench.nav import BenchSetup
        from curlnav.sim.scenario import ScenarioError
        from curlnav.sim.vuno import firmware_path, harness_path

        for path, how in ((harness_path(), "make vuno"), (firmware_path(), "make firmware")):
            if not Path(path).is_file():
                raise BenchError(f"{path} is missing: build it with `{how}`")
        template = template_path()
        template_text = template.read_text(encoding="utf-8")

        def csv_of(nav):
            return args.worlds_dir / f"world_{int(nav.name.split('-')[1]):03d}.csv"

        with tempfile.TemporaryDirectory() as tmp:  # refuse a broken template before forking
            try:
                first = world_scenario(template_text, csv_of(worlds[0]), worlds[0].name, Path(tmp), robot)
            except ScenarioError as exc:
                raise BenchError(str(exc)) from None
        x, y, yaw = lidar_mount(first)
        setups = {
            "sim": asdict(BenchSetup()),
            "sim_matched": dict(
                asdict(matched_setup(first)),
                lidar_mount={"x_m": x, "y_m": y, "yaw_deg": round(math.degrees(yaw), 6)},
            ),
        }
        args.out.mkdir(parents=True, exist_ok=True)
    except BenchError as exc:
        print(f"twin_barn: {exc}", file=sys.stderr)
        return 2

    folder = args.out / "twin-barn"
    jobs = [
        {
            "nav": nav,
            "csv": str(csv_of(nav)),
            "out": str(folder / nav.name),
            "template_text": template_text,
            "keep_logs": args.keep_logs,
            "wall_limit": args.wall_limit,
            "twin": twin_options,
            "robot": robot,
        }
        for nav in worlds
    ]
    command = " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name] + (argv or sys.argv[1:]))
    print(
        f"twin_barn: {len(jobs)} BARN worlds, twin (lockstep) + 2 simulator baselines each, "
        f"{args.jobs} processes; {time.strftime('%H:%M:%S')}",
        flush=True,
    )
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    records: dict[str, dict] = {}
    t0 = time.monotonic()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.jobs, maxtasksperchild=1) as pool:
        for i, rec in enumerate(pool.imap_unordered(run_one, jobs), start=1):
            records[rec["world"]] = rec
            print(progress_line(i, len(jobs), rec, time.monotonic() - t0), flush=True)
    ordered = [records[nav.name] for nav in worlds]
    report = {
        "command": command,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "worlds_dir": str(args.worlds_dir),
        "template": str(template),
        "planner": PLANNER,
        "setups": setups,
        "twin_options": twin_options,
        "robot": robot,
        "jobs": args.jobs,
        "wall_time_s": round(time.monotonic() - t0, 1),
        "summary": summarize(ordered),
        "worlds": ordered,
    }
    md = markdown(report)
    (args.out / "twin-barn.json").write_text(json.dumps(report, indent=1) + "\n")
    (args.out / "twin-barn.md").write_text(md)
    print()
    print(md, end="")
    print(f"wrote {args.out / 'twin-barn.md'} and {args.out / 'twin-barn.json'}; per world: {folder}/<world>/")
    return 0


def rewrite(path: Path) -> int:
    """The summary and markdown of a saved report, from its per-world records."""
    try:
        report = json.loads(path.read_text())
        report["summary"] = summarize(report["worlds"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"twin_barn: {path}: not a twin-barn report: {exc}", file=sys.stderr)
        return 2
    md = markdown(report)
    path.write_text(json.dumps(report, indent=1) + "\n")
    path.with_suffix(".md").write_text(md)
    print(md, end="")
    print(f"rewrote {path} and {path.with_suffix('.md')} from its {len(report['worlds'])} worlds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
