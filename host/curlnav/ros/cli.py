"""`curlnav log export LOG --ros2 DIR` and `curlnav bag-replay BAG --scan T --odom T --target X,Y`.

    curlnav log export out/twin/barn-10/run.mcap --ros2 out/barn-10-bag    # ros2 bag info ...
    curlnav bag-replay build/ros/urg04lx-mines.bag --scan /scan --odom /odom --target 5,0

A bad bag (no such topic, the wrong type, a file cut short) is one line naming it and what is
missing, exit status 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from curlnav.clikit import add_force_option, coordinates, input_file, number, output_folder
from curlnav.errors import CliError

RESULTS = ("commands.csv", "bag-replay.png", "summary.json")  # what bag-replay writes into --out


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "log",
        help="run logs: export one for other tools (a ROS 2 bag)",
        description="Work with a curlnav run log (the MCAP file `curlnav run` and `curlnav twin` write).",
    )
    sub = p.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    e = sub.add_parser(
        "export",
        help="write a run log as a rosbag2 (MCAP storage, CDR, standard messages)",
        description="Write a curlnav run log as a ROS 2 bag folder (MCAP storage, CDR): "
        "sensor_msgs/LaserScan, PointCloud2, nav_msgs/Odometry, tf2_msgs/TFMessage, "
        "geometry_msgs/TwistStamped, visualization_msgs/MarkerArray and more, frames and stamps "
        "as REP 103/105. No ROS installation needed.",
    )
    e.add_argument("log", type=Path, help="the .mcap file a run wrote")
    e.add_argument(
        "--ros2",
        type=Path,
        required=True,
        metavar="DIR",
        help="the bag folder to write (must not exist, unless --force)",
    )
    add_force_option(e)
    e.set_defaults(func=export_main)

    def log_help(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=log_help)

    b = subparsers.add_parser(
        "bag-replay",
        help="perception and the planner open-loop over a ROS 1 or ROS 2 bag",
        description="Read a ROS 1 .bag or a ROS 2 bag folder (MCAP or SQLite), turn every "
        "LaserScan into world-frame hits at the odometry's pose (scan geometry from the "
        "messages), run the planner on each, and write the commands it would have sent "
        "(commands.csv), a picture (bag-replay.png) and a summary (summary.json).",
    )
    b.add_argument("bag", type=Path, help="a .bag file (ROS 1) or a bag folder (ROS 2)")
    b.add_argument("--scan", required=True, metavar="TOPIC", help="sensor_msgs/LaserScan topic")
    b.add_argument("--odom", required=True, metavar="TOPIC", help="nav_msgs/Odometry topic")
    b.add_argument("--imu", metavar="TOPIC", help="sensor_msgs/Imu topic: the heading from its orientation")
    b.add_argument(
        "--target",
        type=coordinates("--target"),
        required=True,
        metavar="X,Y",
        help="the target in the odometry's frame",
    )
    b.add_argument(
        "--config",
        type=Path,
        metavar="ROBOT.TOML",
        help="the robot's configuration (planner, size, speed; its LIDAR mount where "
        "the bag has no transform); default: the Mines robot of the URG-04LX log",
    )
    b.add_argument(
        "--mount",
        type=coordinates("--mount", "X,Y,YAW_DEG", "metres, degrees"),
        metavar="X,Y,YAW_DEG",
        help="the LIDAR's mount on the robot, instead of the bag's transforms",
    )
    b.add_argument(
        "--no-deskew", action="store_true", help="place every beam from the scan's stamp, even with a time_increment"
    )
    b.add_argument(
        "--limit", type=number("--limit", kind=int, minimum=1), metavar="N", help="replay only the first N scans"
    )
    b.add_argument(
        "--out", type=Path, metavar="DIR", help="output folder (default out/bag-replay/BAG-NAME, replaced by each run)"
    )
    add_force_option(b)
    b.set_defaults(func=bag_replay_main)


def export_main(args: argparse.Namespace) -> int:
    from curlnav.ros.export import describe, export_ros2

    input_file(args.log, "log export: LOG")
    try:
        report = export_ros2(args.log, args.ros2, overwrite=args.force)
    except (ValueError, KeyError) as exc:
        raise CliError(f"log export: {args.log}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - mcap's own errors for a file that is not MCAP
        raise CliError(f"log export: {args.log} is not a readable MCAP log ({exc})") from None
    print(describe(report))
    return 0


def bag_replay_main(args: argparse.Namespace) -> int:
    from curlnav.perception.lidar import LidarMount
    from curlnav.ros.bagreplay import describe, replay_bag, write_outputs
    from curlnav.ros.bags import BagError

    tx, ty = args.target
    # the results are checked before the bag is read: a named folder's are kept unless --force
    out = output_folder(
        args.out or Path("out") / "bag-replay" / args.bag.name,
        "bag-replay: --out",
        RESULTS,
        force=args.force,
        replace=args.out is None,
    )
    mount = fallback = None
    if args.mount:
        mx, my, myaw = args.mount
        mount = LidarMount(mx, my, math.radians(myaw))
    config = None
    if args.config:
        from curlnav.runtime.config import ConfigError, load_config

        try:
            config = load_config(args.config)
        except ConfigError as exc:
            raise CliError(f"bag-replay: {exc}") from None
        lidar = config.lidar
        fallback = LidarMount(lidar.mount_x_m, lidar.mount_y_m, math.radians(lidar.mount_yaw_deg), lidar.upside_down)
    try:
        rep = replay_bag(
            args.bag,
            args.scan,
            args.odom,
            (tx, ty),
            imu_topic=args.imu,
            config=config,
            mount=mount,
            fallback_mount=fallback,
            deskew=not args.no_deskew,
            limit=args.limit,
        )
    except BagError as exc:
        raise CliError(f"bag-replay: {exc}") from None
    files = write_outputs(rep, out)
    print(describe(rep))
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0
