"""The `curlnav` command line: one subcommand per job, each defined next to the code it runs.

Every subcommand module has a `register(subparsers)` function that adds its parser and sets
`func` (called with the parsed arguments, returning the exit status).

Adding a subcommand is one line in COMMAND_MODULES: its name, the module whose `register` adds
it, and its line in `curlnav --help`:

    ("doctor", "curlnav.doctor", "check this computer's set-up for the robot"),

A module is imported only when its command runs (`curlnav doctor ...`, `curlnav doctor -h`), so
`curlnav --help` stays fast however many commands there are: the help lines are read from this
list. A command with sub-commands (`curlnav bench nav`, `curlnav log export`) is one line too;
its module's `register` adds the sub-commands under it. A bare module name in the list (the
older form, "curlnav.x.cli",) still works: it is imported for every command line and all the
commands its `register` adds are listed.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from curlnav import __version__
from curlnav.errors import CliError

# (command, module, help line), in the order `curlnav --help` lists them.
COMMAND_MODULES: list[tuple[str, str, str] | str] = [
    ("sim", "curlnav.sim.cli", "run a simulated scenario (the paper's figures and more)"),
    ("bench", "curlnav.bench.cli", "run a benchmark (print and save its numbers)"),
    ("proto", "curlnav.protocol.cli", "encode/decode protocol frames (hex) for debugging a serial line"),
    ("lidar-replay", "curlnav.perception.cli", "replay a URG-04LX log through the fake URG, driver and perception"),
    ("camera-eval", "curlnav.perception.camera_cli", "measure the camera soft-obstacle detector on synthetic images"),
    ("estimation-eval", "curlnav.estimation.cli", "measure the pose estimator's accuracy in simulation"),
    ("fake-device", "curlnav.drivers.cli", "serve a fake URG-04LX, BNO055 or DWM1001 on a pty"),
    ("imu-calibration", "curlnav.drivers.imucal", "save the BNO055's calibration once it is fully calibrated"),
    ("vuno", "curlnav.sim.vuno", "run the firmware in the virtual UNO on a pty, paced to real time"),
    ("calibrate", "curlnav.calibration.cli", "calibrate the motors of a board (or the virtual UNO) in one go"),
    ("twin", "curlnav.runtime.twin", "the whole robot's digital twin: runtime, drivers, firmware, simulated world"),
    ("replay", "curlnav.runtime.replay", "run the guidance again over a run log (MCAP) and plot it"),
    ("run", "curlnav.runtime.cli", "drive the real robot to a target (the runtime with its drivers)"),
    ("monitor", "curlnav.runtime.monitor", "live view of the firmware's telemetry and status (read-only)"),
    ("log", "curlnav.ros.cli", "run logs: export one for other tools (a ROS 2 bag)"),
    ("bag-replay", "curlnav.ros.cli", "perception and the planner open-loop over a ROS 1 or ROS 2 bag"),
    ("doctor", "curlnav.doctor.cli", "check everything a run depends on (ports, devices, firmware, config)"),
    ("udev-rules", "curlnav.doctor.udev", "udev rules giving each device a fixed name under /dev/curlnav/"),
    ("service", "curlnav.doctor.service", "a systemd unit that runs `curlnav run` at boot"),
]

__all__ = ["COMMAND_MODULES", "CliError", "build_parser", "main"]


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with the real parser of `command` (every command when None; only the help
    lines of the others)."""
    from curlnav.clikit import ConventionParser, apply_conventions

    parser = ConventionParser(
        prog="curlnav", description="Map-free curl-field navigation for differential-drive robots."
    )
    parser.add_argument("--version", action="version", version=f"curlnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    entries = [e if isinstance(e, tuple) else (None, e, None) for e in COMMAND_MODULES]
    wanted = {module for name, module, _ in entries if name is None or command is None or name == command}
    # The modules asked for register first, so the placeholders never take their names.
    for module in dict.fromkeys(m for _, m, _ in entries if m in wanted):
        importlib.import_module(module).register(sub)
    placeholders = []
    for name, _, help_line in entries:
        if name is not None and name not in sub.choices:
            placeholders.append(name)
            sub.add_parser(name, help=help_line, add_help=False)
    # --help lists the commands in the order of COMMAND_MODULES.
    order = {name: i for i, (name, _, _) in enumerate(entries) if name is not None}
    sub._choices_actions.sort(key=lambda a: order.get(a.dest, len(order)))
    apply_conventions(parser)  # `--target -1,2` is a value; a usage error is one line
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named on the command line, read with the help lines only."""
    probe = build_parser(command="")
    args, _ = probe.parse_known_args(argv)  # exits for --help, --version and unknown commands
    return args.command


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv) or "")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"curlnav: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        from curlnav.clikit import missing_extra

        message = missing_extra(exc)
        if message is None:
            raise
        print(f"curlnav: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
