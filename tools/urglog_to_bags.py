#!/usr/bin/env python3
"""Write a recorded URG-04LX log (the Mines exp1.dat layout) as a ROS 1 bag and a ROS 2 bag.

    tools/urglog_to_bags.py [--log ../shared/data/urg04lx-mines/exp1.dat] --out build/ros

writes OUT/urg04lx-mines.bag (ROS 1) and OUT/urg04lx-mines-ros2/ (ROS 2, MCAP storage, or
SQLite with --storage sqlite3), with rosbags' writers. Per scan line, at the line's time:
/scan (sensor_msgs/LaserScan, frame "laser": steps 44..725 of the URG-04LX, the ranges in
metres with its error codes below 20 mm kept below range_min), /odom (nav_msgs/Odometry,
odom -> base_link, the wheel odometry integrated as `curlnav lidar-replay` does), and once
/tf_static (base_link -> laser, the sensor 0.145 m ahead of the axle).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "host"))

from rosbags.typesys.store import Typestore  # noqa: E402

from curlnav.drivers.urg04lx import FIRST_STEP, step_angle  # noqa: E402
from curlnav.drivers.urglog import UrgLog  # noqa: E402
from curlnav.estimation.odometry import MINES_ROBOT, integrate  # noqa: E402
from curlnav.perception.lidar import SCAN_PERIOD_S, STEPS_PER_TURN, LidarFilter, LidarMount  # noqa: E402
from curlnav.ros import msgs as M  # noqa: E402

DEFAULT_LOG = ROOT.parent / "shared" / "data" / "urg04lx-mines" / "exp1.dat"
NAME = "urg04lx-mines"


def _messages(ts: Typestore, log: UrgLog) -> list[tuple[str, int, object]]:
    poses = integrate(log.left_ticks, log.right_ticks, MINES_ROBOT)
    times = np.round(log.time_s * 1e9).astype(np.int64)
    mount = LidarMount()  # the Mines robot: 0.145 m ahead of the axle, facing forward
    filt = LidarFilter()
    increment = 2.0 * math.pi / STEPS_PER_TURN
    out: list[tuple[str, int, object]] = []
    tf = M.transform(ts, int(times[0]), "base_link", "laser", mount.x, mount.y, M.yaw_quaternion(ts, mount.yaw))
    out.append(("/tf_static", int(times[0]), M.tf_message(ts, [tf])))
    dt = np.diff(log.time_s)
    for i, (t, pose, ranges) in enumerate(zip(times, poses, log.ranges_mm)):
        # speeds from the neighbouring samples, in the robot frame (REP 103)
        j0, j1 = max(0, i - 1), min(len(poses) - 1, i + 1)
        span = float(log.time_s[j1] - log.time_s[j0]) or 1.0
        d = poses[j1] - poses[j0]
        v = (d[0] * math.cos(pose[2]) + d[1] * math.sin(pose[2])) / span
        omega = d[2] / span
        out.append(
            (
                "/scan",
                int(t),
                M.laser_scan(
                    ts,
                    int(t),
                    "laser",
                    angle_min=float(step_angle(FIRST_STEP)),
                    angle_increment=increment,
                    ranges=np.asarray(ranges, dtype=float) / 1000.0,
                    range_min=filt.min_range_m,
                    range_max=filt.max_range_m,
                    time_increment=0.0,
                    scan_time=float(np.median(dt)) if len(dt) else SCAN_PERIOD_S,
                ),
            )
        )
        out.append(("/odom", int(t), M.odometry(ts, int(t), "odom", "base_link", pose[0], pose[1], pose[2], v, omega)))
    return out


def write_ros1(log: UrgLog, path: Path) -> Path:
    from rosbags.rosbag1 import Writer

    ts = M.typestore(1)
    if path.exists():
        path.unlink()
    with Writer(path) as w:
        conns: dict[str, object] = {}
        for topic, t, msg in _messages(ts, log):
            if topic not in conns:
                conns[topic] = w.add_connection(
                    topic,
                    msg.__msgtype__,
                    typestore=ts,  # type: ignore[attr-defined]
                    latching=1 if topic == "/tf_static" else None,
                )
            w.write(conns[topic], t, M.serialize(ts, 1, msg))  # type: ignore[arg-type]
    return path


def write_ros2(log: UrgLog, path: Path, storage: str = "mcap") -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = M.typestore(2)
    if path.exists():
        shutil.rmtree(path)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conns: dict[str, object] = {}
        for topic, t, msg in _messages(ts, log):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=ts)  # type: ignore[attr-defined]
            w.write(conns[topic], t, M.serialize(ts, 2, msg))  # type: ignore[arg-type]
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--log", type=Path, default=DEFAULT_LOG, help="the URG log (exp1.dat layout)")
    p.add_argument("--out", type=Path, default=ROOT / "build" / "ros", help="output folder")
    p.add_argument(
        "--storage", choices=("mcap", "sqlite3"), default="mcap", help="the ROS 2 bag's storage (default mcap)"
    )
    args = p.parse_args(argv)
    try:
        log = UrgLog(args.log)
    except ValueError as exc:
        print(f"urglog_to_bags: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = "" if args.storage == "mcap" else "-sqlite"
    one = write_ros1(log, args.out / f"{NAME}.bag")
    two = write_ros2(log, args.out / f"{NAME}-ros2{suffix}", args.storage)
    print(f"{len(log)} scans of {args.log}: ROS 1 {one}, ROS 2 ({args.storage}) {two}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
