"""Speed of one guidance + steering step against N LIDAR-like hits, compiled versus a per-hit loop.

Run with `make bench` (or `.venv/bin/python tools/bench/guidance_bench.py`). For each N the robot
steps through a fixed sequence of poses in a walled room with a pillar between it and the target,
so the mode switch does its full work; each pose gets a fresh scan of N rays over 240 degrees.
The same sequence goes through the per-hit loop of guidance_loop.py, whose field, D factors and
mode must match. Prints a table and writes build/bench/guidance.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from guidance_loop import LoopGuidance  # noqa: E402

from curlnav.guidance import CurlGuidance  # noqa: E402
from curlnav.steering import misalignment, wheel_multipliers  # noqa: E402

SIZES = (10, 100, 682, 1081, 10_000, 30_000, 100_000)
TARGET = (3.8, 0.0)
ROOM = (-2.0, 4.5, -3.0, 3.0)  # x_min, x_max, y_min, y_max: every ray of the scan hits a wall
PILLAR = ((1.8, 0.15), 0.45)  # centre, radius: straddles the line to the target
SCAN_HALF_ANGLE = math.radians(120.0)  # URG-04LX: 240 degrees
POSES = 8
ROUNDS = 6

TARGETS = {"median_us_at_682": 100.0, "median_us_at_30000": 2000.0, "speedup_at_682": 50.0}


def scan(x0: float, y0: float, heading: float, n: int) -> np.ndarray:
    """World-frame hits of n rays from (x0, y0) against the room walls and the pillar."""
    angles = heading + np.linspace(-SCAN_HALF_ANGLE, SCAN_HALF_ANGLE, n)
    ux, uy = np.cos(angles), np.sin(angles)
    x_min, x_max, y_min, y_max = ROOM
    with np.errstate(divide="ignore"):
        tx = np.where(ux > 0, (x_max - x0) / ux, (x_min - x0) / ux)
        ty = np.where(uy > 0, (y_max - y0) / uy, (y_min - y0) / uy)
    t = np.minimum(np.abs(tx), np.abs(ty))
    (cx, cy), radius = PILLAR
    # |p + t u - c| = radius: t^2 - 2 t b + k = 0 with b = u . (c - p)
    b = ux * (cx - x0) + uy * (cy - y0)
    k = (cx - x0) ** 2 + (cy - y0) ** 2 - radius**2
    disc = b * b - k
    hit = (disc >= 0.0) & (b > 0.0)
    t_pillar = np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), np.inf)
    t = np.minimum(t, t_pillar)
    return np.column_stack((x0 + t * ux, y0 + t * uy))


def poses() -> list[tuple[float, float, float, float, float]]:
    """(x, y, heading, vx, vy): the robot approaching the pillar and starting to turn.

    The velocity slips a little off the heading, as a skid-steered robot's does; this also keeps
    every hit off the exact abeam direction, where the two implementations may round the
    "behind" test differently.
    """
    out = []
    for i in range(POSES):
        heading = 0.05 * i
        slip = heading + 0.013
        speed = 0.5
        out.append((-1.0 + 0.2 * i, -0.1 * i, heading, speed * math.cos(slip), speed * math.sin(slip)))
    return out


def one_step(guide, pose, hits):
    x, y, heading, vx, vy = pose
    result = guide.step((x, y), heading, (vx, vy), TARGET, hits)
    theta = result.theta_target if hasattr(result, "theta_target") else result["theta_target"]
    return result, wheel_multipliers(misalignment(theta, heading))


def time_steps(guide, sequence, repeats: int) -> tuple[list[float], list[float]]:
    """Wall and thread-CPU time of each step, microseconds; cycles through the pose sequence.

    The CPU time leaves out the time other processes hold the cores, so it compares the two
    implementations fairly on a shared machine; the wall time is what a control loop waits.
    """
    wall, cpu = [], []
    for r in range(repeats):
        pose, hits = sequence[r % len(sequence)]
        c0 = time.thread_time_ns()
        w0 = time.perf_counter_ns()
        one_step(guide, pose, hits)
        w1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        wall.append((w1 - w0) / 1e3)
        cpu.append((c1 - c0) / 1e3 - CLOCK_COST_US)
    return wall, cpu


def clock_cost_us() -> float:
    """CPU time an empty measurement reports (the clock calls themselves), microseconds."""
    samples = []
    for _ in range(2000):
        c0 = time.thread_time_ns()
        time.perf_counter_ns()
        time.perf_counter_ns()
        samples.append((time.thread_time_ns() - c0) / 1e3)
    return statistics.median(samples)


CLOCK_COST_US = 0.0


def check_same(sequence) -> str | None:
    """Run the sequence through both implementations; describe the first disagreement."""
    fast, slow = CurlGuidance(), LoopGuidance()
    for i, (pose, hits) in enumerate(sequence):
        a, _ = one_step(fast, pose, hits)
        b, _ = one_step(slow, pose, hits)
        if a.mode != b["mode"]:
            return f"pose {i}: mode {a.mode} vs loop {b['mode']}"
        if not np.array_equal(a.d_hard, np.asarray(b["d_hard"])):
            return f"pose {i}: D factors differ"
        if not np.allclose(a.field, b["field"], rtol=1e-9, atol=1e-12):
            return f"pose {i}: field {a.field} vs loop {b['field']}"
    return None


def percentile(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples), q))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/bench/guidance.json", help="JSON file to write")
    parser.add_argument("--budget", type=float, default=0.6, help="seconds of timing per N")
    args = parser.parse_args(argv)

    global CLOCK_COST_US
    CLOCK_COST_US = clock_cost_us()
    rows = []
    load = os.getloadavg()[0]
    if load > (os.cpu_count() or 1) - 0.5:
        print(f"note: load average {load:.1f} on {os.cpu_count()} cores; other processes compete")
    print(
        f"guidance + steering step, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"numpy {np.__version__}; room scan, pillar on the line, {POSES} poses"
    )
    print("times are thread CPU time per step (other processes excluded); wall: elapsed time;")
    print("loop: the per-hit loop on the same arrays; lists: speed-up over the loop fed Python lists")
    print(
        f"{'N':>7} {'median us':>10} {'p90 us':>9} {'loop median us':>15} {'speed-up':>9} "
        f"{'ns/hit':>7} {'wall med':>9} {'wall p90':>9} {'lists':>7}  mode   same"
    )
    for n in SIZES:
        sequence = [(pose, scan(pose[0], pose[1], pose[2], n)) for pose in poses()]
        problem = check_same(sequence)
        guide, loop = CurlGuidance(), LoopGuidance()
        time_steps(guide, sequence, 20)  # warm the work buffers and caches
        estimate = statistics.median(time_steps(guide, sequence, 20)[1])
        loop_estimate = statistics.median(time_steps(loop, sequence, 2)[1])
        n_fast = int(min(5000, max(100, args.budget * 1e6 / estimate)))
        n_slow = int(min(200, max(6, args.budget * 1e6 / loop_estimate)))
        # Interleaved rounds, so a burst of load from other processes falls on both alike.
        # The loop also runs on the hits as Python lists, its fastest input, to show the margin.
        as_lists = [(pose, hits.tolist()) for pose, hits in sequence]
        list_loop = LoopGuidance()
        fast_wall, fast_cpu, slow_cpu, list_cpu = [], [], [], []
        for _ in range(ROUNDS):
            wall, cpu = time_steps(guide, sequence, max(1, n_fast // ROUNDS))
            fast_wall += wall
            fast_cpu += cpu
            slow_cpu += time_steps(loop, sequence, max(1, n_slow // ROUNDS))[1]
            list_cpu += time_steps(list_loop, as_lists, max(1, n_slow // ROUNDS))[1]
        median, loop_median = statistics.median(fast_cpu), statistics.median(slow_cpu)
        list_median = statistics.median(list_cpu)
        mode = one_step(CurlGuidance(), sequence[-1][0], sequence[-1][1])[0].mode
        row = {
            "n": n,
            "median_us": round(median, 2),
            "p90_us": round(percentile(fast_cpu, 90), 2),
            "wall_median_us": round(statistics.median(fast_wall), 2),
            "wall_p90_us": round(percentile(fast_wall, 90), 2),
            "loop_median_us": round(loop_median, 1),
            "speedup": round(loop_median / median, 1),
            "loop_on_lists_median_us": round(list_median, 1),
            "speedup_vs_loop_on_lists": round(list_median / median, 1),
            "ns_per_hit": round(1e3 * median / n, 2),
            "samples": len(fast_cpu),
            "loop_samples": len(slow_cpu),
            "mode_last_pose": mode,
            "same_result": problem is None,
        }
        rows.append(row)
        print(
            f"{n:>7} {row['median_us']:>10.1f} {row['p90_us']:>9.1f} {row['loop_median_us']:>15.1f} "
            f"{row['speedup']:>8.1f}x {row['ns_per_hit']:>7.2f} {row['wall_median_us']:>9.1f} "
            f"{row['wall_p90_us']:>9.1f} {row['speedup_vs_loop_on_lists']:>6.1f}x  {mode:<6} "
            f"{'yes' if problem is None else 'NO: ' + problem}"
        )

    by_n = {r["n"]: r for r in rows}

    # Linearity: the cost added per hit between 10 000 and 100 000 hits against the one between
    # 1081 and 10 000 (a constant per-hit cost gives 1.0).
    def marginal(a: int, b: int) -> float:
        return (by_n[b]["median_us"] - by_n[a]["median_us"]) / (b - a) * 1e3

    linear_ratio = marginal(10_000, 100_000) / marginal(1081, 10_000)
    checks = {
        "median_us_at_682": (by_n[682]["median_us"], by_n[682]["median_us"] <= TARGETS["median_us_at_682"]),
        "median_us_at_30000": (by_n[30_000]["median_us"], by_n[30_000]["median_us"] <= TARGETS["median_us_at_30000"]),
        "speedup_at_682": (by_n[682]["speedup"], by_n[682]["speedup"] >= TARGETS["speedup_at_682"]),
        "linear_ratio": (round(linear_ratio, 2), 0.5 <= linear_ratio <= 2.0),
    }
    print(
        f"marginal cost per hit: {marginal(1081, 10_000):.2f} ns (1081..10000), "
        f"{marginal(10_000, 100_000):.2f} ns (10000..100000), ratio {linear_ratio:.2f}"
    )
    for name, (value, ok) in checks.items():
        limit = TARGETS.get(name, "0.5..2.0")
        print(f"  {name:<20} {value:>10} target {limit!s:<9} {'met' if ok else 'MISSED'}")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "benchmark": "guidance+steering step",
                "machine": {
                    "cores": os.cpu_count(),
                    "load_average_at_start": round(load, 2),
                    "python": platform.python_version(),
                    "numpy": np.__version__,
                    "platform": platform.platform(),
                },
                "timing": "thread CPU time per step (minus the clock's own cost), wall time alongside",
                "clock_cost_us": round(CLOCK_COST_US, 3),
                "scene": {"room": ROOM, "pillar": PILLAR, "target": TARGET, "poses": POSES},
                "rows": rows,
                "targets": TARGETS,
                "checks": {k: {"value": v, "met": ok} for k, (v, ok) in checks.items()},
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0 if all(r["same_result"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
