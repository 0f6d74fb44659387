"""`curlnav run --config robot.toml --target X,Y`: the real robot's runtime.

The configuration is checked whole before any port is opened; then the loop runs until the
target is reached, `--duration` passes or Ctrl-C (which stops the robot, then closes every
port). Every run is recorded as MCAP (Foxglove opens it; `curlnav replay` runs the guidance
again over it): to logs/run-YYYYmmdd-HHMMSS.mcap unless `--log FILE` or `--no-log`. With
`--foxglove [HOST:]PORT` the run is also served live to Foxglove (bound to 127.0.0.1 unless a
host is given). The runtime's own log (events, dropped readings, device trouble) goes to stderr
and to a text file next to the MCAP log (run-...log), at `--log-level`; the run's outcome and
counts to run-...result.json.

Exit status (run and twin): 0 the run did what was asked (target reached, or --duration passed;
for twin: the scenario's expectation met), 1 a failure at run time (a device that does not
open or answer, the firmware refusing its set-up, the run ending elsewhere than asked), 2 bad
usage (options, configuration file, scenario), 130 interrupted (Ctrl-C: STOP sent, log closed,
outcome "interrupted").
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from curlnav.errors import CliError

if TYPE_CHECKING:
    from curlnav.runtime.config import RuntimeConfig

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
LOG_LEVELS = ("debug", "info", "warning", "error")
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
CLI_HANDLER = "curlnav.cli"  # the name of the handlers configure_logging adds (and replaces)


def _target(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--target must be X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"--target must be finite, got {text!r}")
    return x, y


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="drive the real robot to a target (the runtime with its drivers)",
        description="Load and check the robot's TOML configuration, open the LIDAR, IMU, UWB "
        "tag and the firmware, and drive to the target.",
    )
    p.add_argument("--config", type=Path, required=True, help="the robot's TOML configuration")
    p.add_argument("--target", type=_target, required=True, metavar="X,Y", help="target in the UWB frame, metres")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    logs = p.add_mutually_exclusive_group()
    logs.add_argument(
        "--log",
        type=Path,
        metavar="FILE",
        help="record the run as MCAP to FILE (default: logs/run-YYYYmmdd-HHMMSS.mcap)",
    )
    logs.add_argument("--no-log", action="store_true", help="do not record the run")
    p.add_argument("--force", action="store_true", help="write over an existing --out FILE")
    add_foxglove_option(p)
    add_log_level_option(p)
    p.add_argument(
        "--skip-check",
        action="append",
        default=[],
        metavar="NAME",
        help="start even though this pre-run check fails (repeatable; "
        "recorded in the run's log); `curlnav doctor` lists the checks",
    )
    p.set_defaults(func=main)


def add_log_level_option(p) -> None:
    """`--log-level`, for every command that runs the runtime (run, twin)."""
    p.add_argument(
        "--log-level",
        choices=LOG_LEVELS,
        default="info",
        help="what of the runtime's own log is kept, to stderr (warnings and worse) "
        "and the log file (this level and worse; default info)",
    )


class _StderrHandler(logging.StreamHandler):
    """A stream handler on whatever `sys.stderr` is when it writes, not the one it was made
    with (a caller that swaps stderr, as a test's capture does, would leave it writing to a
    closed file)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # the stream is read when written to, never kept
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def configure_logging(level: str, file: Path | None) -> Path | None:
    """The runtime's log ("curlnav.*" loggers): warnings and worse (or `level`, if higher) to
    stderr, `level` and worse to `file` when given. Returns the file."""
    root = logging.getLogger("curlnav")
    for h in list(root.handlers):
        if h.get_name() == CLI_HANDLER:
            root.removeHandler(h)
            h.close()
    lvl = getattr(logging, level.upper())
    root.setLevel(lvl)
    handlers: list[logging.Handler] = [_StderrHandler()]
    handlers[0].setLevel(max(lvl, logging.WARNING))
    handlers[0].addFilter(lambda record: not getattr(record, "file_only", False))  # said on stderr already
    if file is not None:
        Path(file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(file, encoding="utf-8"))
        handlers[-1].setLevel(lvl)
    for h in handlers:
        h.set_name(CLI_HANDLER)
        h.setFormatter(logging.Formatter(LOG_FORMAT))
        root.addHandler(h)
    return file


def runtime_failure(message: str) -> int:
    """A failure at run time (not bad usage): one line on stderr, exit status 1."""
    logging.getLogger("curlnav.runtime").error("%s", message, extra={"file_only": True})
    print(f"curlnav: {message}", file=sys.stderr)
    return EXIT_FAILURE


def add_foxglove_option(p) -> None:
    """`--foxglove [HOST:]PORT`, for every command that runs the runtime (run, twin)."""
    p.add_argument(
        "--foxglove",
        type=_address,
        metavar="[HOST:]PORT",
        help="serve the run live to Foxglove over WebSocket on PORT (0: any free "
        "port), bound to 127.0.0.1 unless HOST is given",
    )


def _address(text: str) -> tuple[str, int]:
    from curlnav.runtime.live import parse_address

    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _which_device(config, message: str) -> str:
    """A driver's message with the device whose port it names in front: 'the firmware on
    /dev/ttyACM0: cannot open: ...', 'the LIDAR on ...', 'the IMU on ...', 'the UWB tag on ...'."""
    for name, section in (
        ("firmware", config.firmware),
        ("LIDAR", config.lidar),
        ("IMU", config.imu),
        ("UWB tag", config.uwb),
    ):
        if section.port and section.port in message:
            return f"the {name} on {section.port}: " + message.removeprefix(section.port + ": ")
    return message


def default_log_path(folder: Path = Path("logs")) -> Path:
    return folder / time.strftime("run-%Y%m%d-%H%M%S.mcap")


def _prerun_checks(args: argparse.Namespace, config: RuntimeConfig, log_path: Path | None) -> dict[str, str]:
    """`curlnav doctor`'s checks; a failure that is not skipped refuses the start before the
    motors' port is opened for driving. Returns what the run's log keeps of them."""
    import json
    import sys

    from curlnav.doctor.checks import FAILED, SKIPPED, format_result, prerun_checks
    from curlnav.doctor.cli import validate_skips

    skip = validate_skips(args.skip_check, "run")
    results = prerun_checks(
        config, source=str(args.config), skip=skip, log_dir=None if log_path is None else log_path.parent
    )
    failed = [r for r in results if r.status == FAILED]
    if failed:
        for r in failed:
            print(format_result(r), file=sys.stderr)
        raise CliError(
            f"run: refused to start, pre-run checks failed: "
            f"{', '.join(r.name for r in failed)}; the motors' port was not opened "
            "for driving (`curlnav doctor --config ...` shows every check; "
            "--skip-check NAME overrides one)"
        )
    skipped = list(skip)
    counts = {s: sum(r.status == s for r in results) for s in ("passed", "warning", SKIPPED)}
    for r in results:
        if r.status == "warning":
            print(format_result(r), flush=True)
    print(
        f"pre-run checks: {counts['passed']} passed, {counts['warning']} warnings"
        + (f"; skipped on request (--skip-check): {', '.join(skipped)}" if skipped else ""),
        flush=True,
    )
    return {"skipped": json.dumps(skipped), "results": json.dumps([r.as_dict() for r in results], default=str)}


def main(args: argparse.Namespace) -> int:
    from curlnav.drivers.errors import DriverError
    from curlnav.runtime.config import ConfigError, load_config
    from curlnav.runtime.firmware_port import FirmwareLinkLost
    from curlnav.runtime.firmware_setup import FirmwareSetupError
    from curlnav.runtime.loop import Runtime

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        raise CliError(f"run: {exc}") from None
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"run: --max-time must be a positive number of seconds, got {args.duration}")
    from curlnav.runtime.live import LiveViewError, describe, make_sinks

    log_path = None if args.no_log else (args.log or default_log_path())
    if log_path is not None:
        from curlnav.clikit import output_file

        if log_path.exists() or log_path.is_symlink():  # refused before the checks probe anything
            output_file(log_path, "run: --out", force=args.force, replace=args.log is None)
    # A run the checks refuse leaves nothing behind, not even a log folder: the folder is made
    # (and proved writable) only after them.
    checks = _prerun_checks(args, config, log_path)
    if log_path is not None:
        output_file(log_path, "run: --out", force=args.force, replace=args.log is None)
    try:
        rt = Runtime(config, args.target)  # opens nothing yet: its drivers open in run()
    except (ValueError, OSError) as exc:  # a calibration file that does not load
        raise CliError(f"run: {exc}") from None
    text_log = result_path = None
    if log_path is not None:
        text_log = log_path.with_suffix(".log")
        result_path = log_path.with_suffix(".result.json")
    try:
        configure_logging(args.log_level, text_log)
        sinks = make_sinks(
            log_path, args.target, rt.cycle.guidance_config, args.foxglove, mount=rt.mount, config=config
        )
    except (LiveViewError, OSError) as exc:
        return runtime_failure(f"run: {exc}")
    rt.recorder = sinks
    if sinks is not None and sinks.recorder is not None:
        sinks.recorder.add_metadata("curlnav.checks", checks)
    failure = None
    try:
        outcome = rt.run(duration_s=args.duration)  # Ctrl-C inside: STOP, "interrupted"
    except (DriverError, FirmwareLinkLost, FirmwareSetupError) as exc:
        outcome, failure = "error", f"run: {_which_device(config, str(exc))}"
    except KeyboardInterrupt:  # between the loop's end and here: the loop has finished
        outcome = rt.outcome = "interrupted"
    finally:
        if sinks is not None:
            sinks.close()
    if failure is not None and log_path is not None and rt.stats.cycles == 0:
        log_path.unlink(missing_ok=True)  # a run that never started leaves no empty log
    if result_path is not None:
        write_run_result(result_path, rt, outcome, failure)
    print(describe(sinks))
    for e in rt.events:
        print(f"{e.kind}: {e.detail}")
    t = rt.stats.summary().get("total", {})
    print(
        f"{outcome}: {rt.stats.cycles} cycles, {rt.stats.drives} DRIVE, {rt.stats.stops} STOP, "
        f"scan->DRIVE written median {t.get('median_ms', float('nan')):.2f} ms "
        f"p99 {t.get('p99_ms', float('nan')):.2f} ms"
    )
    if failure is not None:
        return runtime_failure(failure)
    if outcome == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_OK if outcome in ("target reached", "duration") else EXIT_FAILURE


def write_run_result(path: Path, rt, outcome: str, failure: str | None) -> None:
    """The run's result.json: its outcome (as the loop ended it), counts, dropped readings,
    timings and events."""
    ekf = rt.estimator.ekf
    result = {
        "outcome": outcome,
        "error": failure,
        "cycles": rt.stats.cycles,
        "drives": rt.stats.drives,
        "stops": rt.stats.stops,
        "firmware_bad_frames": rt.firmware.bad_frames,
        "telemetry_rejected": rt.firmware.telemetry_rejected,
        "uwb_rejected": ekf.rejected_uwb,
        "readings_dropped": dict(rt.rejected_readings),
        "timing_ms": rt.stats.summary(),
        "events": [[round(e.t, 3), e.kind, e.detail] for e in rt.events],
    }
    path.write_text(json.dumps(result, indent=2) + "\n")
