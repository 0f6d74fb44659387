"""`curlnav doctor [--config robot.toml] [--json] [--scan]`: is the robot ready to run?

Every check a run depends on, one line each (passed, warning, failed, skipped) with the fix
for a failure; exit status 0 only when nothing failed. `--scan` finds which serial device is
which and prints the configuration lines to paste.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from curlnav.errors import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "doctor",
        help="check everything a run depends on (ports, devices, firmware, config)",
        description="Check the robot before a run: the configuration, each port (exists, a "
        "character device, this user may open it), each device's identity, the firmware's "
        "state, the IMU calibration file and the log folder. Read-only: nothing is configured "
        "and nothing moves. Exit status 0 only when no check failed.",
    )
    p.add_argument("--config", type=Path, help="the robot's TOML configuration (as for run)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--scan", action="store_true", help="find which serial device is which and print the config lines")
    p.add_argument(
        "--scan-glob",
        action="append",
        metavar="PATTERN",
        help="ports to scan (repeatable; default /dev/ttyACM* and /dev/ttyUSB*)",
    )
    p.add_argument(
        "--log-dir",
        type=Path,
        default=Path("logs"),
        metavar="DIR",
        help="where the run will write its logs (default: logs)",
    )
    p.add_argument(
        "--skip-check", action="append", default=[], metavar="NAME", help="do not run this check (repeatable)"
    )
    p.set_defaults(func=main)


def validate_skips(names: list[str], command: str) -> tuple[str, ...]:
    from curlnav.doctor.checks import check_names

    known = check_names()
    for n in names:
        if n not in known:
            raise CliError(f"{command}: --skip-check {n!r} is not a check (known: {', '.join(known)})")
    return tuple(names)


def main(args: argparse.Namespace) -> int:
    from curlnav.doctor.checks import FAILED, PASSED, SKIPPED, WARNING, format_result, run_checks

    if args.scan:
        from curlnav.doctor.scan import DEFAULT_PATTERNS, as_json, report, scan

        patterns = tuple(args.scan_glob) if args.scan_glob else DEFAULT_PATTERNS
        found = scan(patterns)
        if args.json:
            print(json.dumps({"ports": as_json(found)}, indent=2))
        else:
            print("\n".join(report(found)))
        if args.config is None:
            return 0
    if args.config is None:
        raise CliError("doctor: give --config robot.toml (or --scan to find the devices)")
    skip = validate_skips(args.skip_check, "doctor")
    results = run_checks(args.config, log_dir=args.log_dir, skip=skip)
    failed = [r for r in results if r.status == FAILED]
    if args.json:
        print(json.dumps({"ok": not failed, "checks": [r.as_dict() for r in results]}, indent=2, default=str))
    else:
        for r in results:
            print(format_result(r))
        counts = {s: sum(r.status == s for r in results) for s in (PASSED, WARNING, FAILED, SKIPPED)}
        print(
            f"{counts[PASSED]} passed, {counts[WARNING]} warnings, {counts[FAILED]} failed, "
            f"{counts[SKIPPED]} skipped"
            + (": ready to run" if not failed else ": not ready (`curlnav run` refuses to start)")
        )
    sys.stdout.flush()
    return 1 if failed else 0
