"""Which frame the mover tracker should compare scans in, measured on twin run logs.

    .venv/bin/python tools/bench/twin_barn.py --worlds 10,14,58,262 --jobs 1 --out build/bench/frames --keep-logs
    .venv/bin/python tools/bench/tracker_frames.py build/bench/frames/twin-barn/barn-*/run.mcap

A twin log holds the truth (`/truth`) beside what the runtime had: its estimates, its
odometry-frame poses (`/estimate` `odom`) and every raw scan. For each log this prints

- how far the robot's motion over the tracker's look-back (0.8 s) is off the truth, as the
  estimate tells it and as the odometry frame does (position and heading: median, 90th
  percentile, max); the tracker compares a scan with one that old, so this is what moves a
  fixed post between the two;
- the hits a fresh `MoverTracker` takes for movers in the run's fixed world when each scan is
  placed (and its beams started) from the truth, from the estimate, and from the odometry frame,
  the runtime's own deskew of 9 poses across each sweep in each case.

In a fixed world every hit it takes for a mover is a false one: the truth's count is the
tracker's own; the estimate's and the odometry frame's add what their poses do.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

LOOKBACK_S = 0.8


class TruthHistory:
    """The twin's true poses, interpolated (the heading unwrapped)."""

    def __init__(self, times: np.ndarray, poses: np.ndarray):
        self.t, self.p = times, poses

    def at_or(self, t: float, fallback) -> tuple[float, float, float]:
        return tuple(float(np.interp(t, self.t, self.p[:, k])) for k in range(3))  # type: ignore[return-value]


def _yaw(pose: dict) -> float:
    q = pose["orientation"]
    return 2.0 * math.atan2(q["z"], q["w"])


def _relative(poses: np.ndarray, i: int, j: int) -> np.ndarray:
    """Pose j seen from pose i: (forward, left, turn)."""
    d = poses[j, :2] - poses[i, :2]
    c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], poses[j, 2] - poses[i, 2]])


def _spread(err: np.ndarray) -> str:
    xy = np.hypot(err[:, 0], err[:, 1]) * 100.0
    th = np.degrees(np.abs(err[:, 2]))
    q = (50, 90, 100)
    return (
        "position {:.1f} / {:.1f} / {:.1f} cm, heading {:.2f} / {:.2f} / {:.2f} deg".format(
            *np.percentile(xy, q), *np.percentile(th, q)
        )
        if len(err)
        else "no cycles"
    )


def check(path: Path) -> dict:
    from curlnav.estimation.history import PoseHistory
    from curlnav.perception.lidar import LidarFilter, LidarMount
    from curlnav.planners.tracking import MoverTracker
    from curlnav.runtime.log import read_log
    from curlnav.runtime.loop import odom_scan, robot_body
    from curlnav.runtime.replay import _beams, _raw_scan, logged_config

    meta, topics = read_log(path)
    runtime = logged_config(meta)
    if runtime is None or not topics.get("/truth"):
        raise ValueError(f"{path}: not a twin run log (no runtime configuration or no /truth)")
    yaw = math.radians(runtime.lidar.mount_yaw_deg)
    mount = LidarMount(runtime.lidar.mount_x_m, runtime.lidar.mount_y_m, yaw)
    filt = LidarFilter(body=robot_body(runtime.robot.length_m, runtime.robot.width_m, mount))
    truth_t = np.array([t for t, _ in topics["/truth"]])
    truth_p = np.array(
        [(m["pose"]["position"]["x"], m["pose"]["position"]["y"], _yaw(m["pose"])) for _, m in topics["/truth"]]
    )
    truth_p[:, 2] = np.unwrap(truth_p[:, 2])
    truth = TruthHistory(truth_t, truth_p)
    scans = {round(t * 1e9): m for t, m in topics["/scan"]}
    frames = ("truth", "estimate", "odometry")
    histories = {"estimate": PoseHistory(), "odometry": PoseHistory()}
    trackers = {name: MoverTracker() for name in frames}
    times, poses = [], {name: [] for name in frames}
    for _, p in topics["/estimate"]:
        if not p["usable"] or p.get("odom") is None:
            continue
        t = p["t"]
        now = {
            "estimate": (p["x"], p["y"], p["theta"]),
            "odometry": tuple(p["odom"]),
            "truth": truth.at_or(t, None),
        }
        for name in ("estimate", "odometry"):
            histories[name].add(t, *now[name])
        times.append(t)
        for name in frames:
            poses[name].append(now[name])
        scan = scans.get(round(p["scan_time"] * 1e9))
        if scan is None:
            continue
        angles, ranges = _beams(scan, yaw)
        for name in frames:
            history = truth if name == "truth" else histories[name]
            placed = odom_scan(_raw_scan(scan, p["scan_time"]), history, now[name], mount, filt)
            trackers[name].update(t, placed.beam_poses, angles, ranges, placed.hits, filt.max_range_m)
    times_a = np.asarray(times)
    arrays = {name: np.asarray(poses[name]).reshape(-1, 3) for name in frames}
    for a in arrays.values():
        a[:, 2] = np.unwrap(a[:, 2])
    errors = {"estimate": [], "odometry": []}
    for i, t in enumerate(times_a):
        j = int(np.searchsorted(times_a, t + LOOKBACK_S))
        if j >= len(times_a):
            break
        true = _relative(arrays["truth"], i, j)
        for name in errors:
            errors[name].append(_relative(arrays[name], i, j) - true)
    return {
        "cycles": len(times_a),
        "errors": {name: np.asarray(e).reshape(-1, 3) for name, e in errors.items()},
        "movers": {name: trackers[name].moving_hits for name in frames},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "logs", nargs="+", type=Path, metavar="run.mcap", help="twin run logs (twin_barn.py --keep-logs)"
    )
    args = parser.parse_args(argv)
    for path in args.logs:
        try:
            res = check(path)
        except (OSError, ValueError) as exc:
            print(f"tracker_frames: {exc}", file=sys.stderr)
            return 2
        print(f"{path}: {res['cycles']} cycles")
        for name, err in res["errors"].items():
            print(f"  motion over {LOOKBACK_S} s off the truth, {name:9s} (median / p90 / max): {_spread(err)}")
        counts = ", ".join(f"{name} {n}" for name, n in res["movers"].items())
        print(f"  hits taken for movers in the fixed world, scans placed from: {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
