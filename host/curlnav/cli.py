"""The `curlnav` command line: one subcommand per job, each defined next to the code it runs.

Every subcommand module has a `register(subparsers)` function that adds its parser and sets
`func` (called with the parsed arguments, returning the exit status).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from curlnav import __version__

# Modules that define subcommands, in the order `curlnav --help` lists them.
COMMAND_MODULES: list[str] = [
    "curlnav.sim.cli",
    "curlnav.bench.cli",
    "curlnav.protocol.cli",
    "curlnav.perception.cli",
    "curlnav.estimation.cli",
    "curlnav.drivers.cli",
    "curlnav.drivers.imucal",
    "curlnav.sim.vuno",
    "curlnav.calibration.cli",
    "curlnav.runtime.twin", "curlnav.runtime.replay", "curlnav.runtime.cli",
    "curlnav.runtime.monitor",
    "curlnav.ros.cli",
    "curlnav.doctor.cli",
    "curlnav.doctor.udev",
    "curlnav.doctor.service",
]


class CliError(Exception):
    """A user error on the command line: printed as `curlnav: <message>`, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="curlnav", description="Map-free curl-field navigation for differential-drive robots."
    )
    parser.add_argument("--version", action="version", version=f"curlnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    from curlnav.clikit import apply_conventions

    apply_conventions(parser)  # `--target -1,2` is a value; a usage error is one line
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
