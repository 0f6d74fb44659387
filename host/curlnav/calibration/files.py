"""The host's calibration file (TOML) and the plots of a calibration (PNG, matplotlib Agg).

The file keeps the Q16.16 coefficients the board was given (what `load_file` gives back, to
load into another board) next to the float fit, R^2 and residuals they came from.
"""

from __future__ import annotations

import datetime as _dt
import math
import sys
from pathlib import Path

from curlnav.calibration.fit import BRANCH_NAMES, I32_MAX, I32_MIN, CalibrationError, set_calibration
from curlnav.calibration.sweep import Agreement, Result
from curlnav.protocol import SetCalibration

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

FILE_FORMAT = 1


def _num(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "nan"


def _header(source: str, common_top_speed_tps: float) -> list[str]:
    return [
        "# curlnav motor calibration: PWM(u) = c0 + c1 u + c2 u^2 + c3 u^3 (PWM permille),",
        "# u = wheel speed / common_top_speed_tps; q16 is what the firmware is given (Q16.16).",
        f"format = {FILE_FORMAT}",
        f'created = "{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}"',
        f'source = "{source}"',
    ] + ([f"common_top_speed_tps = {_num(common_top_speed_tps)}"] if math.isfinite(common_top_speed_tps) else [])


def write_messages(
    path: Path, messages: list[SetCalibration], source: str, common_top_speed_tps: float = math.nan
) -> Path:
    """A calibration file holding only what the board is given (no fit behind it: e.g. the
    exact calibration of a simulated motor); `load_file` reads it like any other."""
    lines = _header(source, common_top_speed_tps)
    for m in messages:
        lines += [
            "",
            "[[branch]]",
            f"index = {m.branch}",
            f'name = "{BRANCH_NAMES[m.branch]}"',
            f"q16 = [{m.c0}, {m.c1}, {m.c2}, {m.c3}]",
            f"deadband_pwm = {m.deadband_pwm}",
        ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def write_file(path: Path, result: Result, source: str) -> Path:
    lines = _header(source, result.w_common) + [f"min_r2 = {_num(result.min_r2)}"]
    for fit, fixed in zip(result.fits, result.fixed):
        lines += [
            "",
            "[[branch]]",
            f"index = {fit.branch}",
            f'name = "{fit.name}"',
            f"q16 = [{', '.join(str(q) for q in fixed.q)}]",
            f"deadband_pwm = {fixed.deadband_pwm}",
            f"coefficients = [{', '.join(_num(c) for c in fit.coeffs)}]",
            f"r2 = {_num(fit.r2)}",
            f"max_residual_pwm = {_num(fit.max_residual)}",
            f"rms_residual_pwm = {_num(fit.rms_residual)}",
            f"rounding_error_pwm = {_num(fixed.max_error_pwm)}",
            f"rounding_error_speed = {_num(fixed.max_error_speed)}",
            f"top_speed_tps = {_num(fit.top_speed)}",
        ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def load_file(path: Path) -> list[SetCalibration]:
    """The four SET_CALIBRATION messages a calibration file holds, checked."""
    try:
        doc = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        raise CalibrationError(f"calibration file {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"calibration file {path}: not TOML: {exc}") from None
    if doc.get("format") != FILE_FORMAT:
        raise CalibrationError(f"calibration file {path}: format {doc.get('format')!r}, expected {FILE_FORMAT}")
    branches = doc.get("branch")
    if not isinstance(branches, list) or sorted(b.get("index", -1) for b in branches if isinstance(b, dict)) != [
        0,
        1,
        2,
        3,
    ]:
        raise CalibrationError(f"calibration file {path}: needs [[branch]] tables with index 0, 1, 2 and 3, once each")
    out = []
    for b in sorted(branches, key=lambda b: b["index"]):
        where = f"calibration file {path}: branch {b['index']} ({BRANCH_NAMES[b['index']]})"
        q = b.get("q16")
        if not (
            isinstance(q, list)
            and len(q) == 4
            and all(isinstance(x, int) and not isinstance(x, bool) and I32_MIN <= x <= I32_MAX for x in q)
        ):
            raise CalibrationError(f"{where}: q16 must be 4 integers in the i32 range, got {q!r}")
        db = b.get("deadband_pwm")
        if not (isinstance(db, int) and not isinstance(db, bool) and 0 <= db <= 1000):
            raise CalibrationError(f"{where}: deadband_pwm must be an integer 0..1000, got {db!r}")
        out.append(set_calibration(b["index"], q, db))
    return out


def plot_branches(out_dir: Path, result: Result) -> list[Path]:
    """One PNG per branch: the measured speed ratio against PWM, the fit, the dead-band edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    paths = []
    for fit in result.fits:
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        u = np.linspace(0.0, max(1.0, max(fit.u)), 200)
        ax.plot(fit.pwm, fit.u, "o", ms=4, label="measured (steady speed)")
        ax.plot(np.clip(fit.pwm_at(u), 0, 1000), u, "-", label=f"cubic fit, R$^2$ = {fit.r2:.5f}")
        ax.axvline(fit.deadband_pwm, color="grey", ls=":", label=f"dead band {fit.deadband_pwm}")
        ax.axhline(1.0, color="grey", ls="--", lw=0.8)
        ax.set_xlabel("PWM (permille)")
        ax.set_ylabel(f"speed / common top speed ({result.w_common:.0f} ticks/s)")
        ax.set_title(f"{fit.name}: max residual {fit.max_residual:.2f} permille")
        ax.set_xlim(0, 1000)
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        path = out_dir / f"branch{fit.branch}-{fit.name.replace(' ', '-')}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_agreement(path: Path, before: Agreement, after: Agreement | None) -> Path:
    """Left minus right wheel speed (% of full speed) against the DRIVE ratio."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for label, a in (("before", before), ("after", after)):
        if a is None:
            continue
        diff = [100 * (left - right) / a.full_speed for left, right in zip(a.left, a.right)]
        order = sorted(range(len(a.ratios)), key=lambda i: a.ratios[i])
        ax.plot([a.ratios[i] for i in order], [diff[i] for i in order], "o-", label=label)
    ax.axhspan(-2, 2, color="green", alpha=0.1, label="+-2%")
    ax.set_xlabel("DRIVE ratio, both wheels")
    ax.set_ylabel("left - right speed (% of full speed)")
    ax.set_title("equal commands, wheel speeds")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
