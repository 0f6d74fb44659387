"""`curlnav lidar-replay`: the real URG log through the fake URG, the driver and perception.

    curlnav lidar-replay [--log exp1.dat] [--scan N] [--out scan.png]

Prints what came through (scans, drops, hits, error codes filtered, the LIDAR axes check,
the odometry path) and draws one scan's hits and every scan at its odometry pose.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from curlnav.errors import CliError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "lidar-replay",
        help="replay a URG-04LX log through the fake URG, driver and perception",
        description="Replay a recorded URG-04LX log (exp1.dat layout) through the fake URG on a pty and the "
        "real driver, turn every scan into world-frame hits at its wheel-odometry pose, check the LIDAR axes "
        "against the odometry, and plot one scan.",
    )
    p.add_argument("--log", type=Path, help="the log (default ../shared/data/urg04lx-mines/exp1.dat)")
    p.add_argument("--scan", type=int, default=300, help="the scan to draw (default 300)")
    p.add_argument(
        "--out",
        type=Path,
        metavar="FILE.png",
        help="the PNG to write (default out/perception/lidar-replay.png, replaced)",
    )
    p.add_argument("--force", action="store_true", help="write over an existing --out FILE")
    p.add_argument(
        "--ticks-per-rev",
        type=float,
        default=2000.0,
        help="encoder ticks per wheel revolution for the odometry (the log's README: 2000)",
    )
    p.set_defaults(func=lidar_replay)


def lidar_replay(args: argparse.Namespace) -> int:
    from curlnav.clikit import input_file, output_file
    from curlnav.perception.replay import DEFAULT_LOG, plot_replay, replay_log

    log = args.log or DEFAULT_LOG
    if not log.exists():
        raise CliError(f"lidar-replay: log {log} not found (give --log PATH)")
    input_file(log, "lidar-replay: --log")
    default = args.out is None
    args.out = Path("out/perception/lidar-replay.png") if default else args.out
    output_file(args.out, "lidar-replay: --out", force=args.force, replace=default)
    from dataclasses import replace

    from curlnav.estimation.odometry import MINES_ROBOT

    if not args.ticks_per_rev > 0:
        raise CliError(f"lidar-replay: --ticks-per-rev must be positive, got {args.ticks_per_rev}")
    try:
        rep = replay_log(log, geometry=replace(MINES_ROBOT, ticks_per_rev=args.ticks_per_rev))
        out = plot_replay(rep, args.scan, args.out)
    except ValueError as exc:
        raise CliError(f"lidar-replay: {exc}") from None
    t, s = rep.totals, rep.driver_stats
    print(f"log:      {log}")
    print(f"driver:   {s.scans} scans over the pty, {s.dropped_scans} dropped, {s.checksum_errors} checksum errors")
    print(
        f"readings: {t['beams']} in all: {t['error_codes']} error codes (<20 mm) and {t['out_of_range']} out of range "
        f"dropped, {t['self_hits']} self hits dropped, {t['hits']} world-frame hits"
    )
    ranked = sorted(rep.axes.residual_m.items(), key=lambda kv: kv[1])
    print(
        f"axes:     best '{rep.axes.best}' ({ranked[0][1] * 100:.1f} cm median scan-to-scan residual, "
        f"next '{ranked[1][0]}' {ranked[1][1] * 100:.1f} cm) over {rep.axes.pairs} scan pairs: "
        f"{'OK' if rep.axes.ok else 'WRONG MOUNT'}"
    )
    x, y, th = rep.poses[-1]
    print(f"odometry: {t['path_length_m']:.1f} m driven, final pose ({x:.2f} m, {y:.2f} m, {th * 57.29578:.1f} deg)")
    print(f"plot:     {out}")
    return 0 if rep.axes.ok else 1
