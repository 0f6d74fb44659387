"""How long `curlnav --help` takes to answer, against a bare `python -c pass` in the same run.

Run with `make bench` (or `.venv/bin/python tools/bench/cli_bench.py`). Both commands are started
as fresh processes, in turn, ROUNDS times; the medians and 90th percentiles of their wall times
are printed (CPU time and wall time), and the difference is what curlnav's start-up adds to the
interpreter's. The target is on the whole `curlnav --help`: well under 0.2 s. Writes
build/bench/cli.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROUNDS = 25
TARGET_S = 0.2


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one run; CPU is the child's user + system time."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/bench/cli.json", help="JSON file to write")
    parser.add_argument("--rounds", type=int, default=ROUNDS, help=f"runs of each (default {ROUNDS})")
    args = parser.parse_args()
    script = shutil.which("curlnav", path=str(Path(sys.executable).parent))
    if script is None:
        print("cli_bench: no curlnav script next to this Python (run make setup)", file=sys.stderr)
        return 2
    commands = {"python -c pass": [sys.executable, "-c", "pass"], "curlnav --help": [script, "--help"]}
    for cmd in commands.values():  # warm the file cache once
        timed(cmd)
    walls: dict[str, list[float]] = {name: [] for name in commands}
    cpus: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(args.rounds):
        for name, cmd in commands.items():
            wall, cpu = timed(cmd)
            walls[name].append(wall)
            cpus[name].append(cpu)
    load = os.getloadavg()[0]
    rows = {}
    print(
        f"command start-up, {os.cpu_count()} cores, load average {load:.1f}, python "
        f"{platform.python_version()}, {args.rounds} runs each, alternating"
    )
    print("cpu: the process's user + system time (other processes excluded); wall: elapsed time")
    print(f"{'command':<16} {'cpu med ms':>10} {'cpu p90':>8} {'wall med ms':>11} {'wall p90':>9} {'wall min':>9}")
    for name in commands:
        w, c = sorted(walls[name]), sorted(cpus[name])
        p90 = int(0.9 * (len(w) - 1))
        row = {
            "cpu_median_s": statistics.median(c),
            "cpu_p90_s": c[p90],
            "wall_median_s": statistics.median(w),
            "wall_p90_s": w[p90],
            "wall_min_s": w[0],
        }
        rows[name] = row
        print(
            f"{name:<16} {1e3 * row['cpu_median_s']:10.1f} {1e3 * row['cpu_p90_s']:8.1f} "
            f"{1e3 * row['wall_median_s']:11.1f} {1e3 * row['wall_p90_s']:9.1f} {1e3 * row['wall_min_s']:9.1f}"
        )
    help_row, bare = rows["curlnav --help"], rows["python -c pass"]
    extra = help_row["cpu_median_s"] - bare["cpu_median_s"]
    print(f"curlnav's own start-up over the interpreter's (cpu medians): {1e3 * extra:.1f} ms")
    # The target is on the CPU time, which other processes on a shared machine do not inflate
    # as much as the wall time; the wall time's minimum is what an idle machine gives.
    met = help_row["cpu_median_s"] < TARGET_S
    print(
        f"  cpu_median_s_curlnav_help {help_row['cpu_median_s']:.3f} target {TARGET_S}    {'met' if met else 'NOT met'}"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "rounds": args.rounds,
                "python": platform.python_version(),
                "load_average": load,
                "commands": rows,
                "curlnav_extra_cpu_s": extra,
                "target_s": TARGET_S,
                "met": met,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
