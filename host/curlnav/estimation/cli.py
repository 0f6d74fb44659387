"""`curlnav estimation-eval`: the estimator's accuracy in simulation against ground truth.

    curlnav estimation-eval [--runs 5] [--duration 60] [--out out/estimation]

Prints position and heading errors (median, 95th percentile) of the EKF and, as the baseline in
the same runs, of the raw sensors; writes metrics.json and a plot of the first run.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from curlnav.errors import CliError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "estimation-eval",
        help="measure the pose estimator's accuracy in simulation",
        description="Simulate DWM1001, BNO055 and wheel encoders with realistic noise along random paths, run the "
        "EKF at the control rate and compare with ground truth and with the raw sensors.",
    )
    p.add_argument("--runs", type=int, default=5, help="number of simulated runs (seeds 0..N-1), default 5")
    p.add_argument("--duration", type=float, default=60.0, help="seconds per run, default 60")
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder for metrics.json and run0.png (default out/estimation, replaced)",
    )
    p.add_argument("--force", action="store_true", help="write over the results in --out")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from curlnav.estimation.simeval import evaluate, plot_run

    if args.runs < 1:
        raise CliError(f"estimation-eval: --runs must be at least 1, got {args.runs}")
    if not (math.isfinite(args.duration) and args.duration >= 15):
        raise CliError(
            f"estimation-eval: --duration must be at least 15 s (8 s go to the alignment run), got {args.duration}"
        )
    from curlnav.clikit import output_folder

    default = args.out is None
    args.out = Path("out/estimation") if default else args.out
    output_folder(args.out, "estimation-eval: --out", ("metrics.json", "run0.png"), force=args.force, replace=default)
    ev = evaluate(range(args.runs), args.duration)
    pooled = ev["pooled"]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(pooled, indent=2) + "\n")
    plot = plot_run(ev["results"][0], args.out / "run0.png")
    print(f"{pooled['runs']} runs x {pooled['seconds_per_run']:.0f} s, {pooled['samples']} estimates at 50 Hz")
    print(f"{'':24}{'position median':>17}{'position p95':>14}{'heading median':>16}{'heading p95':>13}")
    for which, label in (("ekf", "EKF (UWB+IMU+odometry)"), ("raw", "raw UWB + aligned IMU")):
        m = pooled[which]
        print(
            f"{label:24}{m['position_median_m'] * 100:>14.1f} cm{m['position_p95_m'] * 100:>11.1f} cm"
            f"{m['heading_median_deg']:>12.2f} deg{m['heading_p95_deg']:>9.2f} deg"
        )
    o = pooled["imu_offset_error_deg"]
    print(
        f"IMU heading offset (12 deg true): error after the start-up alignment at most {o['after_alignment_max']:.2f} deg, "
        f"at the end of the run at most {o['at_end_max']:.2f} deg"
    )
    print(f"metrics: {args.out / 'metrics.json'}  plot: {plot}")
    return 0
