"""`curlnav fake-device`: serve a fake sensor on a pty, for drivers, the runtime and people to talk to.

    curlnav fake-device urg [--replay LOG | --scenario NAME [--pose X,Y,HEADING]] [--seconds S]
    curlnav fake-device bno055 [--heading DEG] [--turn-rate DEG_PER_S]
    curlnav fake-device dwm1001 [--position X,Y,Z]

Prints the device path (open it as you would /dev/ttyACM0) and serves until Ctrl-C or --seconds.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from curlnav.errors import CliError


def _numbers(text: str, n: int, what: str) -> tuple[float, ...]:
    kind = "a number" if n == 1 else f"{n} comma-separated numbers"
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"fake-device: {what} must be {kind}, got {text!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise CliError(f"fake-device: {what} must be {kind}, finite, got {text!r}")
    return values


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fake-device",
        help="serve a fake URG-04LX, BNO055 or DWM1001 on a pty",
        description="Serve a fake sensor on a pty that speaks the device's real protocol; print its path.",
    )
    p.add_argument("device", choices=("urg", "bno055", "dwm1001"))
    p.add_argument("--replay", type=Path, help="urg: replay this log (exp1.dat layout; default the Mines log)")
    p.add_argument("--scenario", help="urg: ray-cast scans in this simulator scenario's world instead")
    p.add_argument(
        "--pose", default=None, help="urg with --scenario: robot pose X,Y,HEADING_RAD (default: the scenario start)"
    )
    p.add_argument("--heading", help="bno055: compass heading in degrees (default 0)")
    p.add_argument("--turn-rate", help="bno055: heading change in degrees per second (default 0)")
    p.add_argument("--position", help="dwm1001: tag position X,Y,Z in metres (default 1.0,2.0,0.1)")
    p.add_argument("--seconds", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=main)


# The options each device takes; any other one given is refused, not silently ignored.
DEVICE_OPTIONS = {"urg": ("replay", "scenario", "pose"), "bno055": ("heading", "turn_rate"), "dwm1001": ("position",)}


def _check_options(args: argparse.Namespace) -> None:
    for device, options in DEVICE_OPTIONS.items():
        given = [f"--{o.replace('_', '-')}" for o in options if getattr(args, o) is not None]
        if device != args.device and given:
            raise CliError(f"fake-device {args.device}: {', '.join(given)} is for the {device}, not the {args.device}")
    if args.pose is not None and args.scenario is None:
        raise CliError("fake-device urg: --pose places the robot in a --scenario's world; give --scenario too")
    if args.replay is not None and args.scenario is not None:
        raise CliError("fake-device urg: --replay and --scenario both choose the scans; give one")


def make_fake(args: argparse.Namespace):
    if args.device == "urg":
        from curlnav.drivers.fakes.urg import FakeUrg04lx, LogReplay, RaycastSource

        if args.scenario:
            from curlnav.drivers.fakes.simlidar import sensor_pose, urg_raycaster
            from curlnav.sim.scenario import ScenarioError, load_scenario

            try:
                sc = load_scenario(args.scenario)
            except ScenarioError as exc:
                raise CliError(f"fake-device: {exc}") from None
            pose = _numbers(args.pose, 3, "--pose") if args.pose else (*sc.start, sc.heading)
            return FakeUrg04lx(RaycastSource(urg_raycaster(sc.world), lambda t: sensor_pose(pose)))
        from curlnav.perception.replay import DEFAULT_LOG

        log = args.replay or DEFAULT_LOG
        try:
            return FakeUrg04lx(LogReplay(log))
        except ValueError as exc:
            raise CliError(f"fake-device: {exc}") from None
    if args.device == "bno055":
        from curlnav.drivers.fakes.bno import FakeBno055

        heading = _numbers(args.heading or "0", 1, "--heading")[0]
        rate = _numbers(args.turn_rate or "0", 1, "--turn-rate")[0]
        return FakeBno055(heading_fn=lambda t: heading + rate * t)
    from curlnav.drivers.fakes.dwm import FakeDwm1001

    x, y, z = _numbers(args.position or "1.0,2.0,0.1", 3, "--position")
    return FakeDwm1001(position_fn=lambda t: (x, y, z))


def main(args: argparse.Namespace) -> int:
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise CliError(f"fake-device: --max-time must be a positive number, got {args.seconds}")
    _check_options(args)
    fake = make_fake(args)
    with fake:
        print(fake.path, flush=True)
        t_end = None if args.seconds is None else time.monotonic() + args.seconds
        try:
            while t_end is None or time.monotonic() < t_end:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
    return 0
