"""Mover tracker benchmark: the cost of one `MoverTracker.update` per cycle at BARN's 720 beams,
against the tracker of an earlier git revision in the same run, on the same observations.

The observations are recorded by driving the `curlnav` planner through a few BARN worlds and
generated moving-obstacle worlds with the navigation benchmark's own world step, LIDAR and seed
(the LIDAR swept, each beam from the pose of its moment). Both trackers are then fed the same
cycles, each keeping its own state, timed alternately (who goes first swaps every cycle): the
baseline with one sensor pose per scan (all it takes), the current one both ways (one pose, to
check it answers as the baseline does, and per beam, as the planner calls it). Prints median,
p90 and p99 of the thread's CPU time per update and writes them as JSON.

A baseline whose tracker calls compiled kernels runs that revision's kernels (planners/kernels.py
loaded beside the current one, compiled once into build/bench/baseline-REV). `--evict KIB`
touches that much memory before each update, as the simulator's step does between two of the
planner's cycles: each update then pays its cold caches, as in the planner.

    .venv/bin/python tools/bench/tracker_bench.py [--baseline REV] [--barn DIR] [--evict KIB] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from revision import ROOT, git_show, import_source, percentiles, write_report  # noqa: E402

from curlnav.bench import nav  # noqa: E402
from curlnav.bench.worlds import generate, load_barn_dir  # noqa: E402
from curlnav.planners.tracking import MoverTracker  # noqa: E402

TRACKER_FILE = "host/curlnav/planners/tracking.py"
KERNELS_FILE = "host/curlnav/planners/kernels.py"


def load_baseline(rev: str):
    """That revision's MoverTracker; one whose tracker calls compiled kernels runs that revision's
    kernels (imported beside the current ones, compiled once into build/bench/baseline-REV)."""
    src = git_show(rev, TRACKER_FILE)
    if "from curlnav.planners import kernels" in src:
        import_source("kernels_baseline", git_show(rev, KERNELS_FILE), rev)
        src = src.replace("from curlnav.planners import kernels", "import kernels_baseline as kernels")
    return import_source("tracking_baseline", src, rev).MoverTracker


def record(worlds, setup: nav.BenchSetup) -> list[list]:
    """Per world, the tracker's inputs of every cycle the planner ran."""
    runs = []
    for w in worlds:
        cycles: list = []

        def keep(obs, planner, cycles=cycles):
            cycles.append(
                (obs.time, obs.sensor_pose(), obs.sensor_poses(), obs.angles, obs.ranges, obs.hits, obs.range_max)
            )
            return planner.step(obs)

        nav.run_world(w, "curlnav", setup, step_hook=keep)
        runs.append(cycles)
    return runs


def stats(us) -> dict:
    return {"updates": len(us), **percentiles(us)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="5de0c76", help="git revision of the baseline tracker (5de0c76)")
    ap.add_argument("--barn", default=str(ROOT.parent / "shared" / "worlds" / "barn"), help="BARN worlds directory")
    ap.add_argument("--every", type=int, default=30, help="every K-th BARN world (30)")
    ap.add_argument("--dynamic", type=int, default=6, help="generated moving-obstacle worlds (6)")
    ap.add_argument("--evict", type=int, default=0, help="KiB of memory touched before each update (0)")
    ap.add_argument("--out", default=str(ROOT / "build" / "bench" / "tracker.json"))
    args = ap.parse_args()
    junk = np.zeros(args.evict * 128)
    Baseline = load_baseline(args.baseline)
    worlds = load_barn_dir(args.barn)[:: args.every] + generate("dynamic", args.dynamic, seed=1)
    setup = nav.BenchSetup(lidar_sweep=True)
    runs = record(worlds, setup)
    times: dict[str, list[float]] = {"baseline": [], "one pose": [], "per beam": []}
    by_kind: dict[str, dict[str, list[float]]] = {kind: {name: [] for name in times} for kind in ("barn", "dynamic")}
    differ = 0
    movers = {"baseline": 0, "one pose": 0, "per beam": 0}
    for w, cycles in zip(worlds, runs):
        kind = "dynamic" if w.name.startswith("dynamic") else "barn"
        trackers = {"baseline": Baseline(), "one pose": MoverTracker(), "per beam": MoverTracker()}
        names = list(trackers)
        for k, (t, pose, poses, angles, ranges, hits, reach) in enumerate(cycles):
            out = {}
            for name in names[k % 3 :] + names[: k % 3]:  # who goes first rotates
                at = poses if name == "per beam" else pose
                if args.evict:
                    junk += 1.0
                c0 = time.thread_time_ns()
                out[name] = trackers[name].update(t, at, angles, ranges, hits, reach)
                times[name].append((time.thread_time_ns() - c0) / 1e3)
                by_kind[kind][name].append(times[name][-1])
                movers[name] += len(out[name].moving)
            a, b = out["baseline"], out["one pose"]
            if not (np.array_equal(a.moving, b.moving) and np.array_equal(a.predicted, b.predicted)):
                differ += 1
    result = {
        "baseline": args.baseline,
        "worlds": len(worlds),
        "beams": setup.lidar_beams,
        "evict_kib": args.evict,
        "cpu": {name: stats(v) for name, v in times.items()},
        "cpu_by_kind": {kind: {name: stats(v) for name, v in kt.items() if v} for kind, kt in by_kind.items()},
        "mover_hits": movers,
        "cycles_one_pose_differs_from_baseline": differ,
    }
    cold = f", {args.evict} KiB touched before each" if args.evict else ""
    print(f"mover tracker update, {len(worlds)} worlds, {setup.lidar_beams} beams, thread CPU time per update{cold}")
    print(f"{'':28s} {'updates':>8s} {'median us':>10s} {'p90 us':>8s} {'p99 us':>8s} {'mover hits':>10s}")
    for name, label in (
        ("baseline", f"baseline {args.baseline}, one pose"),
        ("one pose", "current, one pose"),
        ("per beam", "current, per-beam poses"),
    ):
        r = result["cpu"][name]
        print(
            f"{label:28s} {r['updates']:8d} {r['median_us']:10.1f} {r['p90_us']:8.1f} {r['p99_us']:8.1f} "
            f"{movers[name]:10d}"
        )
    for kind, label in (("barn", "BARN worlds (fixed)"), ("dynamic", "moving-obstacle worlds")):
        cpu = result["cpu_by_kind"][kind]
        if cpu:
            line = ", ".join(f"{name} {cpu[name]['median_us']:.1f}" for name in times)
            print(f"  {label}: median us {line}")
    speedup = result["cpu"]["baseline"]["median_us"] / result["cpu"]["per beam"]["median_us"]
    print(f"median speed-up, per beam against the baseline: {speedup:.2f}x")
    print(f"cycles where the current tracker given one pose answers otherwise than the baseline: {differ}")
    write_report(result, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
