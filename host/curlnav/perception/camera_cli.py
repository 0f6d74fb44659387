"""`curlnav camera-eval`: the soft-obstacle detector on synthetic images of simulator worlds.

curlnav camera-eval [--worlds 4] [--poses 10] [--out out/perception/camera.png]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from curlnav.errors import CliError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "camera-eval",
        help="measure the camera soft-obstacle detector on synthetic images",
        description="Render camera images of random simulator worlds with grass, sand and tape regions, detect "
        "them with OpenCV, project the hits through a clicked-marker homography and score them against ground truth.",
    )
    p.add_argument("--worlds", type=int, default=4, help="random worlds (default 4)")
    p.add_argument("--poses", type=int, default=10, help="camera poses per world (default 10)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--out",
        type=Path,
        metavar="FILE.png",
        help="example image with its hits, metrics next to it as .json (default out/perception/camera.png, replaced)",
    )
    p.add_argument("--force", action="store_true", help="write over an existing --out FILE")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from curlnav.clikit import output_file
    from curlnav.perception.cameraeval import KINDS, evaluate, plot_example

    if args.worlds < 1 or args.poses < 1:
        raise CliError("camera-eval: --worlds and --poses must be at least 1")
    default = args.out is None
    args.out = Path("out/perception/camera.png") if default else args.out
    for path in (args.out, args.out.with_suffix(".json")):
        output_file(path, "camera-eval: --out", force=args.force, replace=default)
    ev = evaluate(args.worlds, args.poses, args.seed)
    s = ev.summary()
    print(f"{s['images']} images 640x480, hits every 10 cm up to 4 m, homography from 8 clicked markers (1 px noise)")
    print(
        f"{'class':8}{'in view':>9}{'detected':>10}{'hits':>7}{'error median':>14}{'error p95':>11}{'false hits':>12}"
    )
    for k in (*KINDS, "all"):
        m = s[k]
        print(
            f"{k:8}{m['regions_in_view']:>9}{m['detection_rate'] * 100:>9.0f}%{m['hits']:>7}"
            f"{m['error_median_m'] * 100:>11.1f} cm{m['error_p95_m'] * 100:>8.1f} cm{m['false_hit_rate'] * 100:>11.1f}%"
        )
    out = plot_example(ev, args.out)
    args.out.with_suffix(".json").write_text(json.dumps(s, indent=2) + "\n")
    print(f"example: {out}  metrics: {args.out.with_suffix('.json')}")
    return 0
