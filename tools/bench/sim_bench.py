"""Simulator benchmark: the cost of one simulated LIDAR scan, one swept collision check and one
whole simulated step, printed as a table and saved as JSON.

The scan is timed against a baseline in the same run: the plain approach that intersects every
beam with every circle (a beams x circles matrix), checked to give the same ranges. The
layouts are BARN-like: cylinders of 0.075 m radius scattered around the sensor, plus a box of
walls, so most of them are within the URG-04LX's 5.6 m.

    .venv/bin/python tools/bench/sim_bench.py [--out build/bench/sim.json] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from curlnav.sim import Footprint, Lidar, World, load_scenario, run
from curlnav.sim.runner import swept_poses

CIRCLE_COUNTS = (30, 300, 3000)
TARGET_MS_300 = 10.0  # the budget for one 682-beam scan against 300 circles


def matrix_circle_ranges(lidar: Lidar, world: World, pose) -> np.ndarray:
    """Baseline: every beam against every circle, as a (beams, circles) matrix."""
    x, y, heading = pose
    a = lidar.angles + heading
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    c = world.hard_circles()
    oc = c[:, :2] - (x, y)
    b = dirs @ oc.T
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - c[:, 2] ** 2)[None, :]
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    t = np.where((disc >= 0) & (b > 0), t, np.inf).min(axis=1)
    t[(t < lidar.min_range_m) | (t > lidar.max_range_m)] = np.nan
    return t


def layout(n: int, seed: int = 0) -> World:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-5.0, 5.0, (4 * n, 2))
    centres = centres[np.hypot(centres[:, 0], centres[:, 1]) > 0.6][:n]
    circles = np.column_stack([centres, np.full(len(centres), 0.075)])
    return World(circles=circles)


def timed(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/sim.json"))
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()

    lidar = Lidar()
    pose = (0.0, 0.0, 0.3)
    rows = []
    print(
        f"LIDAR scan, {lidar.steps} beams over {lidar.fov_deg:g} deg, cylinders r = 0.075 m "
        f"(median of {args.repeat}, microseconds)"
    )
    print(f"{'circles':>8} {'returns':>8} {'per-beam pairs':>15} {'beams x circles':>16} {'speed-up':>9}")
    for n in CIRCLE_COUNTS:
        world = layout(n)
        fast = lidar.scan(world, pose)
        slow = matrix_circle_ranges(lidar, world, pose)
        if not (np.array_equal(np.isnan(fast), np.isnan(slow)) and np.nanmax(np.abs(fast - slow)) < 1e-9):
            raise SystemExit(f"the two scans disagree for {n} circles")
        t_fast = statistics.median(timed(lambda: lidar.scan(world, pose), args.repeat))
        t_slow = statistics.median(timed(lambda: matrix_circle_ranges(lidar, world, pose), args.repeat))
        rows.append(
            {
                "circles": n,
                "returns": int(np.isfinite(fast).sum()),
                "scan_us_median": round(t_fast, 1),
                "matrix_us_median": round(t_slow, 1),
                "speedup": round(t_slow / t_fast, 1),
            }
        )
        print(f"{n:>8} {rows[-1]['returns']:>8} {t_fast:>15.1f} {t_slow:>16.1f} {t_slow / t_fast:>8.1f}x")

    # Swept collision check of one 0.3 m step of the BARN-sized footprint against 300 circles.
    world = layout(300)
    fp = Footprint(0.508, 0.430)
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.0, 0.2])
    sweep = swept_poses(p0, p1, fp)
    t_coll = statistics.median(timed(lambda: world.collides(fp, sweep), args.repeat))
    print(f"\nswept collision check, {len(sweep)} poses x 300 circles: {t_coll:.1f} us median")

    # Movers: the same 300 circles plus 4 movers, each seen at its beam's time, against the
    # fixed world alone (the static path's cost) in the same run.
    movers = np.array([[-3.0, y, 3.0, y, 1.0, 0.2] for y in (-2.0, -0.8, 0.8, 2.0)])
    moving = World(circles=world.circles, movers=movers)
    times = np.linspace(0.0, 0.1, len(sweep) + 1)[1:]
    t_static = statistics.median(timed(lambda: lidar.scan(world, pose, 1.0), args.repeat))
    t_moving = statistics.median(timed(lambda: lidar.scan(moving, pose, 1.0), args.repeat))
    t_coll_moving = statistics.median(timed(lambda: moving.collides(fp, sweep, times), args.repeat))
    movers_row = {
        "movers": len(movers),
        "scan_us_median_fixed_only": round(t_static, 1),
        "scan_us_median_with_movers": round(t_moving, 1),
        "collision_check_us_median_with_movers": round(t_coll_moving, 1),
    }
    print(
        f"300 circles + {len(movers)} movers at their beam times: scan {t_moving:.1f} us median "
        f"(fixed only {t_static:.1f} us); swept collision check {t_coll_moving:.1f} us"
    )

    # Whole simulated steps (sensing, guidance, steering, plant, kinematics, checks).
    steps = {}
    for name in ("paper-sparse", "barn-10"):
        scenario = load_scenario(name)
        t0 = time.perf_counter()
        result = run(scenario)
        wall = time.perf_counter() - t0
        steps[name] = {
            "steps": result.steps,
            "outcome": result.outcome,
            "step_us_mean": round(wall / result.steps * 1e6, 1),
            "guidance_us_median": result.summary()["compute_us_median"],
        }
        print(
            f"{name}: {result.steps} steps ({result.outcome}), {wall / result.steps * 1e6:.0f} "
            f"us per simulated step, of which guidance + steering "
            f"{steps[name]['guidance_us_median']} us median"
        )

    at_300 = next(r for r in rows if r["circles"] == 300)
    verdict = "meets" if at_300["scan_us_median"] < TARGET_MS_300 * 1e3 / 10 else "MISSES"
    print(
        f"\n682 beams x 300 circles: {at_300['scan_us_median'] / 1e3:.2f} ms median "
        f"({verdict} 'well under {TARGET_MS_300:g} ms', read as < {TARGET_MS_300 / 10:g} ms)"
    )

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "machine": {
                    "python": platform.python_version(),
                    "numpy": np.__version__,
                    "processor": platform.processor() or platform.machine(),
                },
                "repeat": args.repeat,
                "lidar_scan": rows,
                "collision_check_us_median": round(t_coll, 1),
                "collision_poses": len(sweep),
                "movers": movers_row,
                "runs": steps,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"saved {args.out}")
    return 0 if verdict == "meets" else 1


if __name__ == "__main__":
    raise SystemExit(main())
