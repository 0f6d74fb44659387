"""Planner memory benchmark: the cost of one `kernels.local_view` call (the `curlnav` planner's
memory of recent hits, the robot frame and the usual corridor's free distances) at BARN's 720
beams, against the kernel of an earlier git revision in the same run, on the same inputs.

The inputs are recorded by driving the `curlnav` planner through BARN worlds with the navigation
benchmark's own world step, LIDAR and seed: every call the planner makes, with the memory it
passed. Both kernels are then called on each recorded input, alternately (who goes first swaps
every call), twice over: warm (each timed call right after an untimed one on the same input)
and cold (1 MiB of other data touched before each call, as the simulator or the rest of a
robot's cycle does between steps). Every output of the two is compared bit for bit. Prints
median, p90 and p99 of the thread's CPU time per call and writes them as JSON.

    .venv/bin/python tools/bench/local_view_bench.py [--baseline REV] [--barn DIR] [--every K] [--out FILE]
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
from curlnav.bench.worlds import load_barn_dir  # noqa: E402
from curlnav.planners import kernels  # noqa: E402

KERNELS_FILE = "host/curlnav/planners/kernels.py"
EVICT_BYTES = 1 << 20


def load_baseline(rev: str):
    """That revision's local_view (its kernels module imported beside the current one)."""
    return import_source("kernels_baseline", git_show(rev, KERNELS_FILE), rev).local_view


def record(worlds, setup: nav.BenchSetup) -> list[tuple]:
    """Every local_view call of the planner on the worlds: its arguments, copied."""
    calls: list[tuple] = []
    kernels.ensure_ready()  # (its own calls on tiny inputs are not the planner's)
    real = kernels.local_view

    def keep(*args):
        calls.append(tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args))
        return real(*args)

    kernels.local_view = keep
    try:
        for w in worlds:
            nav.run_world(w, "curlnav", setup)
    finally:
        kernels.local_view = real
    return calls


def stats(us) -> dict:
    return {"calls": len(us), **percentiles(us)}


def same(a: tuple, b: tuple) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="8170f16", help="git revision of the baseline kernel (8170f16)")
    ap.add_argument("--barn", default=str(ROOT.parent / "shared" / "worlds" / "barn"), help="BARN worlds directory")
    ap.add_argument("--every", type=int, default=10, help="every K-th BARN world (10)")
    ap.add_argument("--out", default=str(ROOT / "build" / "bench" / "local_view.json"))
    args = ap.parse_args()
    baseline = load_baseline(args.baseline)
    worlds = load_barn_dir(args.barn)[:: args.every]
    setup = nav.BenchSetup()
    calls = record(worlds, setup)
    kernels_ = {"baseline": baseline, "current": kernels.local_view}
    differ = sum(not same(baseline(*a), kernels.local_view(*a)) for a in calls)  # (and both compiled)
    junk = np.zeros(EVICT_BYTES // 8)
    times: dict[str, dict[str, list[float]]] = {m: {"baseline": [], "current": []} for m in ("warm", "cold")}
    for mode in ("warm", "cold"):
        for k, a in enumerate(calls):
            names = ["baseline", "current"] if k % 2 else ["current", "baseline"]
            for name in names:
                f = kernels_[name]
                if mode == "cold":
                    junk += 1.0
                else:
                    f(*a)
                c0 = time.thread_time_ns()
                f(*a)
                times[mode][name].append((time.thread_time_ns() - c0) / 1e3)
    sizes = {
        "hits_median": float(np.median([len(a[0]) for a in calls])),
        "memory_median": float(np.median([len(a[2]) for a in calls])),
        "headings": len(calls[0][17]) if calls else 0,
    }
    result = {
        "baseline": args.baseline,
        "worlds": len(worlds),
        "beams": setup.lidar_beams,
        "inputs": sizes,
        "cpu": {m: {name: stats(v) for name, v in t.items()} for m, t in times.items()},
        "calls_differing_from_baseline": differ,
    }
    print(
        f"local_view, {len(worlds)} BARN worlds, {setup.lidar_beams} beams, {len(calls)} calls "
        f"(median {sizes['hits_median']:.0f} hits, {sizes['memory_median']:.0f} remembered points, "
        f"{sizes['headings']} headings); thread CPU time per call"
    )
    print(f"{'':34s} {'median us':>10s} {'p90 us':>8s} {'p99 us':>8s}")
    for mode, label in (("warm", "warm"), ("cold", f"cold ({EVICT_BYTES >> 20} MiB touched before)")):
        for name in ("baseline", "current"):
            r = result["cpu"][mode][name]
            who = f"baseline {args.baseline}" if name == "baseline" else "current"
            print(f"{who + ', ' + label:34s} {r['median_us']:10.1f} {r['p90_us']:8.1f} {r['p99_us']:8.1f}")
        speedup = result["cpu"][mode]["baseline"]["median_us"] / result["cpu"][mode]["current"]["median_us"]
        print(f"median speed-up, {mode}: {speedup:.2f}x")
    print(f"calls where the current kernel's outputs differ from the baseline's: {differ}")
    write_report(result, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
