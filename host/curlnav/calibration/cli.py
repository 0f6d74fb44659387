"""`curlnav calibrate`: sweep, fit, check, load and save the motor calibration of one board."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from curlnav.calibration.files import load_file, plot_agreement, plot_branches, write_file
from curlnav.calibration.fit import BRANCH_NAMES, CalibrationError
from curlnav.calibration.sweep import (
    Agreement,
    Link,
    Polarity,
    Progress,
    Result,
    SerialBoard,
    agreement,
    agreement_steps,
    find_polarity,
    fit_sweeps,
    hello,
    run_sweeps,
    sweep_steps,
    upload,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate the motors of a board (or the virtual UNO) in one go",
        description="Sweep RAW_PWM per motor and direction (wheels off the ground), find each "
        "dead band, fit PWM(u) as a cubic per branch on speeds normalised to the slowest "
        "branch's top speed, check R^2 and the Q16.16 rounding, then SET_CALIBRATION, read "
        "back, SAVE_CALIBRATION, and check that equal DRIVE ratios give equal wheel speeds. "
        "Writes calibration.toml and one PNG per branch to --out.",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="the board's serial port (115200 baud), e.g. /dev/ttyACM0")
    where.add_argument(
        "--vuno", action="store_true", help="start the virtual UNO with the firmware ELF and calibrate it"
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="sweep, fit and report; write nothing to the board (files still go to --out)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("calibration"),
        metavar="DIR",
        help="folder for calibration.toml and the plots (default ./calibration; "
        "an earlier calibration there is kept unless --force)",
    )
    p.add_argument("--force", action="store_true", help="write over calibration.toml and the plots already in --out")
    p.add_argument(
        "--min-r2", type=float, default=0.99, help="refuse a branch whose fit has a lower R^2 (default 0.99)"
    )
    p.add_argument(
        "--load", type=Path, metavar="FILE", help="load a calibration.toml into the board instead of sweeping"
    )
    p.add_argument("--firmware", type=Path, help="with --vuno: firmware ELF (default build/firmware/curlnav.elf)")
    p.add_argument("--seed", type=int, default=None, help="with --vuno: the harness's seed (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def _report(result: Result) -> None:
    print(f"common top speed {result.w_common:.0f} ticks/s (the slowest branch at PWM 1000)")
    print(
        f"{'branch':<14} {'dead band':>9} {'c0':>8} {'c1':>8} {'c2':>8} {'c3':>8} "
        f"{'R^2':>9} {'max res':>8} {'rms res':>8} {'rounding':>9}"
    )
    for fit, fx in zip(result.fits, result.fixed):
        c = fit.coeffs
        print(
            f"{fit.name:<14} {fit.deadband_pwm:>9d} {c[0]:8.2f} {c[1]:8.2f} {c[2]:8.2f} "
            f"{c[3]:8.2f} {fit.r2:9.6f} {fit.max_residual:8.2f} {fit.rms_residual:8.2f} "
            f"{100 * fx.max_error_speed:8.3f}%"
        )
    print(
        "(dead band, coefficients and residuals in PWM permille; rounding = worst speed "
        "error of the Q16.16 coefficients, % of full speed)"
    )


def _agreement_table(rows: list[tuple[str, Agreement]]) -> None:
    ratios = rows[0][1].ratios
    print("equal DRIVE ratios on both wheels: (left - right) speed, % of full speed")
    print(f"{'ratio':<8}" + "".join(f"{u:+7.2f}" for u in ratios) + "   worst")
    for label, a in rows:
        diff = [100 * (left - right) / a.full_speed for left, right in zip(a.left, a.right)]
        print(f"{label:<8}" + "".join(f"{d:+7.2f}" for d in diff) + f"  {100 * a.worst:6.2f}%")


def main(args: argparse.Namespace) -> int:
    from curlnav.errors import CliError

    if not (math.isfinite(args.min_r2) and 0.0 < args.min_r2 <= 1.0):
        raise CliError(f"calibrate: --min-r2 must be in (0, 1], got {args.min_r2}")
    if not args.vuno and (args.firmware is not None or args.seed is not None):
        raise CliError("calibrate: --firmware and --seed are for --vuno (a board on --port runs its own firmware)")
    args.seed = 1 if args.seed is None else args.seed
    if args.load:
        from curlnav.clikit import input_file

        input_file(args.load, "calibrate: --load")
    else:  # a 12 s sweep must not end in an output that cannot be written
        from curlnav.clikit import output_folder

        output_folder(args.out, "calibrate: --out", ("calibration.toml", "agreement.png"), force=args.force)
    uno = board = None
    link: Link
    try:
        if args.vuno:
            from curlnav.sim.vuno import FirmwareLink, VirtualUno, VunoError, firmware_path

            try:
                uno = VirtualUno(args.firmware or firmware_path(), seed=args.seed)
            except VunoError as exc:
                raise CliError(f"calibrate: {exc}") from None
            link = FirmwareLink(uno)
            link.step(20)  # boot
            source = f"virtual UNO ({uno.firmware}, seed {args.seed})"
        else:
            link = board = SerialBoard(args.port)
            source = f"serial port {args.port}"
        reply = hello(link)
        print(
            f"board: firmware {reply.fw_major}.{reply.fw_minor}.{reply.fw_patch} "
            f"build {reply.build_id:#010x} on {source}"
        )
        if args.load:
            return _load(link, args)
        return _calibrate(link, args, source)
    except CalibrationError as exc:
        raise CliError(f"calibrate: {exc}") from None
    finally:
        if uno is not None:
            uno.close()
        if board is not None:
            board.close()


def _load(link, args) -> int:
    messages = load_file(args.load)
    for m in messages:
        print(f"{BRANCH_NAMES[m.branch]:<14} q16 = {m.c0} {m.c1} {m.c2} {m.c3}, dead band {m.deadband_pwm}")
    if args.dry_run:
        print(f"dry run: {args.load} checked, nothing written to the board")
        return 0
    upload(link, messages)
    print(f"loaded {args.load}: set, read back and saved to EEPROM")
    return 0


def _calibrate(link, args, source: str) -> int:
    from curlnav.errors import CliError

    try:
        outcome = run_calibration(
            link, out=args.out, min_r2=args.min_r2, dry_run=args.dry_run, quiet=args.quiet, source=source
        )
    except CalibrationRefused as exc:
        for reason in exc.result.refusals:
            print(f"refused: {reason}", file=sys.stderr)
        raise CliError(
            f"calibrate: fit refused, nothing saved ({len(exc.result.refusals)} problem(s) above); plots in {args.out}"
        ) from None
    print(f"wrote {', '.join(str(p) for p in outcome.files)}")
    return 0


class CalibrationRefused(CalibrationError):
    """A fit below the R^2 threshold or with too coarse a fixed point: nothing was saved."""

    def __init__(self, result: Result):
        super().__init__("; ".join(result.refusals))
        self.result = result


@dataclass
class Outcome:
    result: Result
    before: Agreement
    after: Agreement | None
    files: list[Path]
    polarity: Polarity | None = None


def run_calibration(
    link, *, out: Path, min_r2: float = 0.99, dry_run: bool = False, quiet: bool = False, source: str = ""
) -> Outcome:
    """The whole of `curlnav calibrate` on an open link (after HELLO): check equal commands,
    sweep, fit, report, write the files, then (unless dry_run) upload, save and check again."""
    steps = sweep_steps() + agreement_steps() * (1 if dry_run else 2)
    progress = Progress(steps, enabled=not quiet)
    polarity = find_polarity(link, apply=not dry_run)
    if polarity is not None and polarity.after != polarity.before:
        print(
            f"encoder polarity: {polarity.before} -> {polarity.after} (forward ticks left "
            f"{polarity.ticks[0]}, right {polarity.ticks[1]})" + (" (dry run: not set)" if dry_run else "")
        )
    before = agreement(link, 1.0, progress=progress)
    result = fit_sweeps(run_sweeps(link, progress), min_r2=min_r2)
    before.full_speed = result.w_common
    _report(result)
    out.mkdir(parents=True, exist_ok=True)
    files = plot_branches(out, result)
    if not result.ok:
        _agreement_table([("before", before)])
        raise CalibrationRefused(result)
    files.insert(0, write_file(out / "calibration.toml", result, source))
    after = None
    if dry_run:
        print("dry run: nothing written to the board")
    else:
        upload(link, result.messages())
        print("calibration set, read back and saved to EEPROM (SAVE_CALIBRATION acknowledged)")
        after = agreement(link, result.w_common, progress=progress)
    _agreement_table([("before", before)] + ([("after", after)] if after else []))
    files.append(plot_agreement(out / "agreement.png", before, after))
    return Outcome(result, before, after, files, polarity)
