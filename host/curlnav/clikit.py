"""Shared pieces of the command line: value types, output checks, the conventions in one place.

Every command follows docs/cli.md: numbers are finite, an output is checked before the work
starts and an existing result is written over only with --force, an input that is missing,
empty or a directory is named in one line, and negative numbers work as option values.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
from pathlib import Path
from typing import NoReturn

from curlnav.errors import CliError

# argparse takes "-1,2" or "-1e-3" for an option unless it looks like a number to it; this
# pattern is what a negative number, a negative X,Y pair or a negative exponent looks like.
NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)[\d.,eE+\-]*$")


# One name per idea (docs/cli.md): the old spellings still parse, --help shows the new one.
RENAMED = {
    ("curlnav run", "--duration"): "--max-time",
    ("curlnav monitor", "--duration"): "--max-time",
    ("curlnav vuno", "--duration"): "--max-time",
    ("curlnav fake-device", "--seconds"): "--max-time",
    ("curlnav imu-calibration", "--timeout"): "--max-time",
    ("curlnav run", "--log"): "--out",
    ("curlnav imu-calibration", "--save"): "--out",
}

# The example line at the end of each command's --help (tests/hil/test_docs_commands.py runs
# every one of them).
EXAMPLES = {
    "curlnav sim": "curlnav sim paper-gap --out out/gap --animate",
    "curlnav bench nav": "curlnav bench nav --generate gap --count 12 --seed 3 --planner curlnav",
    "curlnav bench nav-table": "curlnav bench nav-table build/bench/nav-paper.json build/bench/nav-curlnav.json",
    "curlnav proto encode": "curlnav proto encode DRIVE --left 0.5 --right -0.25 --ttl-ms 200 --seq 7",
    "curlnav proto decode": "curlnav proto decode 0401020701024003e0c803a7a100",
    "curlnav lidar-replay": "curlnav lidar-replay --scan 300 --out out/perception/scan300.png",
    "curlnav camera-eval": "curlnav camera-eval --worlds 1 --poses 2",
    "curlnav estimation-eval": "curlnav estimation-eval --runs 1 --duration 20",
    "curlnav fake-device": "curlnav fake-device bno055 --heading 90 --turn-rate 10 --max-time 5",
    "curlnav imu-calibration": "curlnav imu-calibration --port /dev/ttyUSB0 --out imu-cal.json",
    "curlnav vuno": "curlnav vuno --max-time 60 --eeprom uno.eeprom",
    "curlnav calibrate": "curlnav calibrate --vuno --out out/calibration",
    "curlnav twin": "curlnav twin paper-sparse --out out/twin-sparse",
    "curlnav replay": "curlnav replay out/twin/paper-sparse/run.mcap",
    "curlnav run": "curlnav run --config robot.toml --target -1.5,4 --max-time 120",
    "curlnav monitor": "curlnav monitor --port /dev/ttyACM0 --count 20 --plain",
    "curlnav log export": "curlnav log export out/twin/paper-sparse/run.mcap --ros2 out/bag",
    "curlnav bag-replay": "curlnav bag-replay build/ros/urg04lx-mines.bag --scan /scan --odom /odom --target 5,0",
    "curlnav bench steptime": "curlnav bench steptime --worlds ../shared/worlds/barn --every 10 --baseline 595fa04",
    "curlnav doctor": "curlnav doctor --config docs/robot.example.toml",
    "curlnav udev-rules": "curlnav udev-rules --config docs/robot.example.toml",
    "curlnav service": "curlnav service --config robot.toml --target 5,0",
}


def _rename(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:
        for old in list(action.option_strings):
            new = RENAMED.get((parser.prog, old))
            if new and new not in parser._option_string_actions:
                parser._option_string_actions[new] = action  # `old` keeps parsing too
                action.option_strings = [new]


def _show_defaults(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:
        default = action.default
        if (
            not action.option_strings
            or action.help == argparse.SUPPRESS
            or "default" in (action.help or "")
            or default in (None, False, [], argparse.SUPPRESS)
            or isinstance(action, (argparse._HelpAction, argparse._VersionAction))
        ):
            continue
        action.help = f"{action.help} (default {default})" if action.help else f"default {default}"


class ConventionParser(argparse.ArgumentParser):
    """argparse's parser with a one-line usage error naming the command, exit status 2; the
    sub-parsers made under it (`add_subparsers`) are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's own, but the example line is printed as written (a command to copy)."""

    def _fill_text(self, text, width, indent):
        if text.startswith("example: "):
            return indent + text
        return super()._fill_text(text, width, indent)


def apply_conventions(parser: argparse.ArgumentParser) -> None:
    """The conventions argparse leaves to us, on `parser` and every sub-parser under it:
    `--target -1,2`, `--heading -90` and `--left -0.5` are values (no curlnav option is spelled
    like a number); one name per idea (RENAMED); every --help shows the defaults and ends with
    an example (EXAMPLES). The parser is a `ConventionParser`: a usage error is one line,
    `curlnav run: --target: expected one argument (see curlnav run --help)`, exit status 2."""
    if not isinstance(parser, ConventionParser):
        raise TypeError(f"{parser.prog}: the command line's parser must be a ConventionParser")
    parser._negative_number_matcher = NEGATIVE_VALUE
    if parser.formatter_class is argparse.HelpFormatter:
        parser.formatter_class = _HelpFormatter
    _rename(parser)
    _show_defaults(parser)
    if parser.prog in EXAMPLES and not parser.epilog:
        parser.epilog = "example: " + EXAMPLES[parser.prog]

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                apply_conventions(sub)


# The optional parts of the package (pyproject's extras), by the module a command imports.
EXTRAS = {
    "matplotlib": ("plots", "matplotlib"),
    "cv2": ("camera", "OpenCV"),
    "foxglove": ("live", "foxglove-sdk"),
    "rosbags": ("ros", "rosbags"),
}


def missing_extra(exc: ModuleNotFoundError) -> str | None:
    """The one-line message for an extra that is not installed, or None for any other module."""
    top = (exc.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    extra, package = EXTRAS[top]
    hint = " (on a Jetson: JetPack's python3-opencv)" if extra == "camera" else ""
    return f"this command needs {package}, which is not installed: pip install 'curlnav[{extra}]'{hint}"


# ---- numbers ---------------------------------------------------------------------------------


def number(
    option: str,
    *,
    kind=float,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    unit: str = "",
):
    """An argparse type: a finite number (int or float), optionally bounded. The error names
    the option and the value: `--max-time must be a positive number of seconds, got 'nan'`."""
    what = f"{'a positive' if positive else 'a'} {'whole ' if kind is int else ''}number"
    if unit:
        what += f" of {unit}"
    if minimum is not None and maximum is not None:
        what += f" in {minimum:g}..{maximum:g}"
    elif minimum is not None:
        what += f" of at least {minimum:g}"
    elif maximum is not None:
        what += f" of at most {maximum:g}"

    def parse(text: str):
        try:
            value = int(text, 0) if kind is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be {what}, got {text!r}") from None
        bad = (
            not math.isfinite(value)
            or (positive and value <= 0)
            or (minimum is not None and value < minimum)
            or (maximum is not None and value > maximum)
        )
        if bad:
            raise argparse.ArgumentTypeError(f"{option} must be {what}, got {text!r}")
        return value

    parse.__name__ = option.lstrip("-")
    return parse


def coordinates(option: str, form: str = "X,Y", unit: str = "metres"):
    """An argparse type: comma-separated finite numbers, as many as `form` names ("X,Y",
    "X,Y,YAW_DEG"); the error names the option, the form and the value."""
    count = form.count(",") + 1

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{option} must be {form} ({unit}: finite numbers), got {text!r}")
        return values

    parse.__name__ = option.lstrip("-")
    return parse


def finite_float(text: str, option: str) -> float:
    """One finite number from text (a `NAME=VALUE` setting, a field of a list), or a CliError."""
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"{option}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise CliError(f"{option}: expected a finite number, got {text!r}")
    return value


# ---- inputs ----------------------------------------------------------------------------------


def input_file(path: str | os.PathLike, what: str, *, allow_empty: bool = False) -> Path:
    """A file to read: it exists, is a regular file (not a folder), is readable and not empty.
    The CliError names `what` (e.g. "replay: LOG") and the path."""
    p = Path(path)
    if not p.exists():
        raise CliError(f"{what} {p}: no such file")
    if p.is_dir():
        raise CliError(f"{what} {p}: is a folder, not a file")
    if not os.access(p, os.R_OK):
        raise CliError(f"{what} {p}: permission denied")
    if not allow_empty and p.is_file() and p.stat().st_size == 0:
        raise CliError(f"{what} {p}: the file is empty")
    return p


# ---- the planner -------------------------------------------------------------------------------

DEFAULT_PLANNER = "curlnav"


def planner_names() -> tuple[str, ...]:
    """Every planner a command or a configuration may name: curlnav.planners' registry, read
    when asked (a planner added there is a choice everywhere)."""
    from curlnav.planners import PLANNERS

    return tuple(PLANNERS)


def add_planner_option(
    parser: argparse.ArgumentParser, what: str, *, repeatable: bool = False, default: str = DEFAULT_PLANNER
) -> None:
    """`--planner NAME`, its choices the registry's (the help lists them and the default).
    `what` says what it picks ("the runtime's planner"). `repeatable`: each --planner adds one
    or a comma-separated few (the parsed value is a list, None when none was given: the
    default stands)."""
    names = planner_names()
    listed = ", ".join(names)
    if not repeatable:
        parser.add_argument(
            "--planner", choices=names, default=default, help=f"{what}, one of {listed} (default {default})"
        )
        return

    def planners(text: str) -> list[str]:
        chosen = [p.strip() for p in text.split(",") if p.strip()]
        unknown = [p for p in chosen if p not in names]
        if unknown or not chosen:
            raise argparse.ArgumentTypeError(f"unknown planner {text!r}: choose from {listed}")
        return chosen

    planners.__name__ = "planner"
    parser.add_argument(
        "--planner",
        type=planners,
        action="extend",
        default=None,
        metavar="NAME[,NAME...]",
        help=f"{what}, of {listed} (repeatable, or several comma-separated; default {default})",
    )


# ---- outputs ---------------------------------------------------------------------------------

FORCE_HINT = "--force writes over it, or give a new name"


def add_force_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--force", action="store_true", help="write over results that already exist (default: refuse)")


def _writable_folder(folder: Path, what: str) -> None:
    """Make `folder` (and its parents) and prove a file can be created in it."""
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise CliError(f"{what} {folder}: {parent} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        # os.access says yes to root on a read-only file system: create a file to know.
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise CliError(f"{what} {folder}: cannot write there ({exc.strerror or exc})") from None


def output_file(path: str | os.PathLike, what: str, *, force: bool = False, replace: bool = False) -> Path:
    """Check a file the command will write, before the work starts: not a folder, its folder
    writable (made if missing), not an existing file unless `force` (or `replace`: a default
    output that holds the latest run). Returns the path; writes nothing to it."""
    p = Path(path)
    if p.is_dir():
        raise CliError(f"{what} {p}: is a folder; give a file name")
    if p.exists() or p.is_symlink():
        if not (force or replace):
            raise CliError(f"{what} {p} already exists ({FORCE_HINT})")
        if not os.access(p, os.W_OK):
            raise CliError(f"{what} {p}: permission denied")
    _writable_folder(p.parent if str(p.parent) else Path("."), what)
    return p


def output_folder(
    path: str | os.PathLike,
    what: str,
    results: list[str] | tuple[str, ...],
    *,
    force: bool = False,
    replace: bool = False,
) -> Path:
    """Check (and make) a folder the command writes `results` (file names) into: not a file,
    writable, none of the results there already unless `force` or `replace`."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CliError(f"{what} {p}: is a file, not a folder")
    if not (force or replace):
        there = [name for name in results if (p / name).exists()]
        if there:
            raise CliError(f"{what} {p} already holds {', '.join(there)} ({FORCE_HINT})")
    for name in results:
        if (p / name).is_dir():
            raise CliError(f"{what} {p / name}: is a folder, where a file is to be written")
    _writable_folder(p, what)
    return p


__all__ = [
    "DEFAULT_PLANNER",
    "EXAMPLES",
    "EXTRAS",
    "FORCE_HINT",
    "NEGATIVE_VALUE",
    "RENAMED",
    "ConventionParser",
    "add_force_option",
    "add_planner_option",
    "apply_conventions",
    "coordinates",
    "finite_float",
    "input_file",
    "missing_extra",
    "number",
    "output_file",
    "output_folder",
    "planner_names",
]
