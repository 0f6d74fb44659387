"""`curlnav replay LOG`: run the control cycle again over a recorded run and plot it.

For every cycle of the log where the estimate was usable, the recorded estimate (/estimate),
hits (/hits and /hits/soft, float64 as the cycle had them) and, for a planner that reads it,
the scan (/scan) go through a fresh control cycle; the wheel ratios it gives are compared with
the command the robot sent, and the path, the hits and both commands are drawn in replay.png.

The cycle is rebuilt from the log's metadata: with the run's whole configuration (what
`curlnav run` records) it is the run's own (`control_cycle`: its planner, cruise, tolerance)
and every usable cycle is repeated, STOPs included; with only the target and guidance
constants, it is the paper's guidance, replayed on the cycles that drove.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from curlnav.errors import CliError

AGREE = 1e-6  # wheel ratio; the log keeps the hits and the estimate exactly, so replay repeats


@dataclass(frozen=True)
class LoggedEstimate:
    t: float
    x: float
    y: float
    theta: float
    v: float
    usable: bool
    reason: str


def logged_config(meta: dict):
    """The RuntimeConfig a log holds, or None. Its calibration files are left out: they set up
    the hardware, not the cycle, and need not exist where the log is replayed."""
    from curlnav.runtime.config import ConfigError, config_from_dict

    if "runtime" not in meta:
        return None
    data = {section: dict(values) for section, values in meta["runtime"].items()}
    for section in ("imu", "firmware"):
        data.get(section, {}).pop("calibration", None)
    try:
        return config_from_dict(data, "the log's runtime configuration")
    except ConfigError as exc:
        raise ValueError(f"the run's configuration no longer loads: {exc}") from None


def _beams(scan: dict, yaw: float):
    """A /scan message as the runtime gives it to a planner: beam angles from the heading and
    ranges in metres, NaN where the sensor gave an error code."""
    ranges = np.asarray(scan["ranges"], dtype=float)
    angles = np.linspace(scan["start_angle"], scan["end_angle"], len(ranges))
    ranges[ranges < 0.020] = np.nan
    return angles + yaw, ranges


def _raw_scan(scan: dict, host_time: float):
    """The driver's scan rebuilt from a logged /scan message (its steps from the angles)."""
    from curlnav.drivers.urg04lx import FRONT_STEP, STEPS_PER_TURN, Scan

    ranges = np.asarray(scan["ranges"], dtype=float)
    n = len(ranges)
    step = 2.0 * math.pi / STEPS_PER_TURN
    cluster = max(1, round((scan["end_angle"] - scan["start_angle"]) / step / (n - 1))) if n > 1 else 1
    first = round(scan["start_angle"] / step + FRONT_STEP - (cluster - 1) / 2.0)
    return Scan(np.round(ranges * 1000.0), first, cluster, 0, host_time, host_time, 0)


def _sweep(raw, history, now) -> np.ndarray:
    """The robot's pose at each beam's moment from the run's poses so far (`history`, as the
    runtime kept it; `now`, the cycle's, where it does not reach)."""
    from curlnav.perception.lidar import scan_time, sweep_poses

    def pose_at(t):
        return history.at_or(t, now)

    return sweep_poses(raw, pose_at, scan_time(raw))


def _beam_poses(scan: dict, host_time: float, history, now, mount):
    """The LIDAR's world pose at each beam's moment of a logged /scan, as a runtime from before
    the odometry frame gave them to its planner."""
    from curlnav.perception.lidar import mount_poses

    return mount_poses(_sweep(_raw_scan(scan, host_time), history, now), mount)


def replay(path: str | Path):
    """(times, recorded (K, 2), replayed (K, 2), poses (K, 3), all hit points, modes, meta) of
    a log; meta is the run's metadata plus "soft_hits_not_logged": the replayed cycles whose
    guidance had soft hits the log does not hold (those cannot be repeated), and "cycle":
    which control cycle was rebuilt."""
    from curlnav.guidance import GuidanceConfig
    from curlnav.runtime.cycle import ControlCycle, control_cycle
    from curlnav.runtime.log import read_log
    from curlnav.runtime.topics import unpack_points

    meta, topics = read_log(path)
    if "target" not in meta:
        raise ValueError(f"{path}: no curlnav.run metadata (not a curlnav run log?)")
    logged = dict(meta.get("guidance", {}))
    # logs written before the paper's L and W were named track and wheelbase
    for old, new in (("robot_length", "track"), ("robot_width", "wheelbase")):
        if old in logged:
            logged[new] = logged.pop(old)
    cfg = GuidanceConfig(**logged)
    hits = {t: unpack_points(m)[0] for t, m in topics["/hits"]}
    soft = {t: unpack_points(m)[0] for t, m in topics.get("/hits/soft", [])}
    commands = {t: m for t, m in topics["/command"]}
    scans = {round(t * 1e9): m for t, m in topics["/scan"]}
    soft_counts = {t: m["soft_hits"] for t, m in topics.get("/field", [])}
    meta["soft_hits_not_logged"] = 0
    runtime = logged_config(meta)
    if runtime is not None:
        from curlnav.estimation.history import PoseHistory
        from curlnav.perception.lidar import LidarFilter, LidarMount
        from curlnav.runtime.loop import odom_scan, robot_body

        cycle = control_cycle(runtime, meta["target"], cfg)
        yaw = math.radians(runtime.lidar.mount_yaw_deg)
        mount = LidarMount(runtime.lidar.mount_x_m, runtime.lidar.mount_y_m, yaw)
        filt = LidarFilter(body=robot_body(runtime.robot.length_m, runtime.robot.width_m, mount))  # the runtime's
        history = PoseHistory()  # the runtime's, rebuilt from the estimates as it kept them
        odom_history = PoseHistory()  # and its odometry-frame poses (logs from before: none)
        meta["cycle"] = f"the run's own ({runtime.guidance.planner} planner)"
    else:
        cycle = ControlCycle(meta["target"], config=cfg, cruise=1.0, ttl_ms=300)
        meta["cycle"] = "the paper's guidance (the log holds no runtime configuration)"
    times, recorded, replayed, poses, modes = [], [], [], [], []
    for t, p in topics["/estimate"]:
        if not p["usable"] or t not in commands:
            continue
        rec = commands[t]
        est = LoggedEstimate(p["t"], p["x"], p["y"], p["theta"], p["v"], True, "")
        if runtime is not None:  # the run's cycle, called as the runtime called it
            history.add(est.t, est.x, est.y, est.theta)
            odom_pose = tuple(p["odom"]) if p.get("odom") is not None else None
            if odom_pose is not None:
                odom_history.add(est.t, *odom_pose)
            scan = scans.get(round(p["scan_time"] * 1e9)) if "scan_time" in p else None
            beams = beam_poses = odom = None
            if scan is not None:
                beams = _beams(scan, yaw)
                if odom_pose is None:  # a log from before the odometry frame: the world frame
                    beam_poses = _beam_poses(scan, p["scan_time"], history, (est.x, est.y, est.theta), mount)
                else:
                    odom = odom_scan(_raw_scan(scan, p["scan_time"]), odom_history, odom_pose, mount, filt)
            cmd = cycle.step(est, hits.get(t), soft.get(t), beams, beam_poses, odom)
        else:
            if t not in hits or rec["stop"] or rec["mode"] not in ("sparse", "dense"):
                continue
            cycle.goal_tolerance_m = 1e-9  # the run decided when it arrived; replay every cycle
            # the run's cruise ratio: the larger wheel ratio of a DRIVE is the cruise
            cycle.cruise = max(abs(rec["left"]), abs(rec["right"])) or 1.0
            cmd = cycle.step(est, hits[t], soft.get(t))
        if soft_counts.get(t, 0) and t not in soft:
            meta["soft_hits_not_logged"] += 1
        times.append(t)
        recorded.append((rec["left"], rec["right"]))
        replayed.append((cmd.left, cmd.right))
        poses.append((p["x"], p["y"], p["theta"]))
        modes.append(cmd.mode)
    all_hits = np.vstack(list(hits.values())) if hits else np.empty((0, 2))
    return (
        np.asarray(times),
        np.asarray(recorded).reshape(-1, 2),
        np.asarray(replayed).reshape(-1, 2),
        np.asarray(poses).reshape(-1, 3),
        all_hits,
        modes,
        meta,
    )


def plot_replay(times, recorded, replayed, poses, hits, meta, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5))
    if len(hits):
        ax.plot(hits[:, 0], hits[:, 1], ".", ms=1, color="0.5", label="LIDAR hits")
    ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:red", label="estimated path")
    ax.plot(*meta["target"], "*", ms=15, color="green", label="target")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    t = times - times[0] if len(times) else times
    for i, side in enumerate(("left", "right")):
        bx.plot(t, recorded[:, i], "-", label=f"{side} sent")
        bx.plot(t, replayed[:, i], "--", label=f"{side} replayed")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("wheel ratio of full speed")
    bx.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "replay",
        help="run the guidance again over a run log (MCAP) and plot it",
        description="Read a curlnav run log (MCAP), run the guidance again on each recorded "
        "pose and set of hits, compare with the commands the robot sent, draw replay.png.",
    )
    p.add_argument("log", type=Path, help="the .mcap file a run wrote")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="output folder for replay.png (default: next to the log, replaced)"
    )
    p.add_argument("--force", action="store_true", help="write over replay.png in --out")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from curlnav.clikit import input_file, output_folder

    input_file(args.log, "replay:")
    output_folder(
        args.out or args.log.parent, "replay: --out", ("replay.png",), force=args.force, replace=args.out is None
    )
    try:
        times, recorded, replayed, poses, hits, modes, meta = replay(args.log)
    except (ValueError, KeyError) as exc:
        raise CliError(f"replay: {args.log}: {exc}") from None
    except Exception as exc:  # mcap's own errors for a file that is not MCAP
        raise CliError(f"replay: {args.log} is not a readable MCAP log ({exc})") from None
    if not len(times):
        raise CliError(f"replay: {args.log} has no guided cycles to replay")
    out = args.out or args.log.parent
    out.mkdir(parents=True, exist_ok=True)
    diff = np.abs(recorded - replayed).max(axis=1)
    agree = int(np.sum(diff < AGREE))
    png = plot_replay(times, recorded, replayed, poses, hits, meta, out / "replay.png")
    print(
        f"replayed {len(times)} guided cycles: {agree} agree with the commands sent within "
        f"{AGREE:g} of full speed, "
        f"largest wheel ratio difference {float(diff.max()):.3g}, "
        f"{sum(m == 'dense' for m in modes)} dense"
    )
    print(f"control cycle: {meta['cycle']}")
    if meta.get("truncated"):
        print("the log was cut short (never closed): read up to its last whole chunk")
    if meta["soft_hits_not_logged"]:
        print(
            f"{meta['soft_hits_not_logged']} of those cycles were guided with soft hits that "
            f"the log does not hold (no /hits/soft): they cannot agree"
        )
    print(f"picture: {png}")
    return 0
