"""`curlnav bench steptime`: the `curlnav` planner's compute per step against an earlier version
of itself, in the same process, on the same observations.

    curlnav bench steptime --worlds ../shared/worlds/barn --every 10 --baseline 595fa04

The robot is driven by the current planner through each world (the navigation benchmark's own
world step, LIDAR and seed); at every cycle the baseline planner, the file
host/curlnav/planners/curlnav.py as it was at git revision BASELINE, with the package it
imports as it was there too (loaded from the repository's history under a name of its own), is
given the same observation (it keeps its own state) and both steps are
timed, alternating which goes first. Prints and writes median, p99 and max for both, of the
wall time and of the thread's CPU time (the latter leaves out the time the process waited for
a core: on a loaded machine it is the fairer comparison).

The compiled kernels (planners/kernels.py) are made ready before the first timed step, as the
planner does when it is made, and the time that took is printed (compiling, or loading the
compiled code from __pycache__); a kernel compiled again during the timed steps (a call with
other argument types) is reported too.
"""

from __future__ import annotations

import importlib
import io
import json
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from curlnav.bench import nav
from curlnav.bench.worlds import WorldsError, load_barn_dir
from curlnav.errors import CliError
from curlnav.planners import kernels
from curlnav.planners.base import Observation

PLANNER_FILE = "host/curlnav/planners/curlnav.py"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "steptime",
        help="the curlnav planner's step time against an earlier git revision",
        description="Time the curlnav planner's step against its version at a git revision, "
        "same process, same observations; print median, p99 and max.",
    )
    p.add_argument("--worlds", metavar="DIR", required=True, help="a BARN-format directory")
    p.add_argument("--every", type=int, default=10, metavar="K", help="every K-th world (10)")
    p.add_argument(
        "--baseline", metavar="REV", required=True, help=f"git revision whose {PLANNER_FILE} is the baseline"
    )
    p.add_argument("--out", metavar="FILE.json", help="write the numbers here")
    p.set_defaults(func=run)


def _git(root: Path, rev: str, *args: str, text: bool = True):
    try:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=text, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or str(exc)
        if isinstance(detail, bytes):
            detail = detail.decode(errors="replace")
        raise CliError(
            f"--baseline {rev}: cannot read {PLANNER_FILE} there: "
            f"{detail.strip().splitlines()[-1] if detail.strip() else exc}"
        ) from None


# `from curlnav.x import y`, `import curlnav.x`, `from curlnav import x`: the package's own imports
_OWN_IMPORT = re.compile(r"^(\s*)(from|import)(\s+)curlnav(?=[.\s])", re.MULTILINE)


def load_baseline(rev: str):
    """The planner class of PLANNER_FILE at git revision `rev`, with the whole package as it
    was there (guidance, local map, tracker...): a copy of host/curlnav at `rev` imported under a
    name of its own, so that the baseline's step is the step it had, not the old planner on
    today's helpers."""
    root = Path(__file__).resolve().parents[3]
    _git(root, rev, "cat-file", "-e", f"{rev}:{PLANNER_FILE}")
    archive = _git(root, rev, "archive", "--format=tar", rev, "host/curlnav", text=False)
    name = "curlnav_at_" + re.sub(r"[^0-9A-Za-z_]", "_", rev)
    tmp = Path(tempfile.mkdtemp())
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        if hasattr(tarfile, "data_filter"):  # Python 3.10.12 and newer: refuse odd members
            tar.extractall(tmp, filter="data")
        else:
            tar.extractall(tmp)
    pkg = tmp / name
    (tmp / "host" / "curlnav").rename(pkg)
    for f in pkg.rglob("*.py"):
        f.write_text(_OWN_IMPORT.sub(lambda m: f"{m[1]}{m[2]}{m[3]}{name}", f.read_text()))
    sys.path.insert(0, str(tmp))
    try:
        module = importlib.import_module(f"{name}.planners.curlnav")
    except Exception as exc:  # the revision's code itself fails to import
        raise CliError(f"--baseline {rev}: cannot import {PLANNER_FILE} from there: {exc}") from None
    finally:
        sys.path.remove(str(tmp))
    return module.CurlnavPlanner


def stats(us: list[float]) -> dict:
    a = np.asarray(us, dtype=float)
    return {
        "steps": len(a),
        "median_us": round(float(np.median(a)), 1),
        "p99_us": round(float(np.percentile(a, 99)), 1),
        "max_us": round(float(a.max()), 1),
    }


def run(args) -> int:
    if args.every < 1:
        raise CliError(f"--every must be at least 1, got {args.every}")
    try:
        worlds = load_barn_dir(args.worlds)[:: args.every]
    except WorldsError as exc:
        raise CliError(str(exc)) from None
    Baseline = load_baseline(args.baseline)
    # The kernels first (the current planner's, and the baseline's if it has its own): not
    # in a timed step.
    t0 = time.perf_counter()
    kernels.ensure_ready()
    ready_s = time.perf_counter() - t0
    base_kernels = sys.modules.get(Baseline.__module__.rsplit(".", 1)[0] + ".kernels")
    t0 = time.perf_counter()
    if base_kernels is not None and hasattr(base_kernels, "warm_up"):
        base_kernels.warm_up()
    base_ready_s = time.perf_counter() - t0
    compiled = kernels.signature_count()
    setup = nav.BenchSetup()
    times: dict[str, list[float]] = {"current": [], "baseline": []}
    cpu: dict[str, list[float]] = {"current": [], "baseline": []}
    for w in worlds:
        base = Baseline(setup.robot)
        goal = np.asarray(w.goal, dtype=float)
        base.reset(np.array(w.start, dtype=float), goal)
        clock = [0]

        def timed_step(obs: Observation, planner):
            # Both step on the same observation; who goes first alternates (cache warmth).
            order = [("current", planner), ("baseline", base)]
            if clock[0] % 2:
                order.reverse()
            clock[0] += 1
            cmd = None
            for name, p in order:
                c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
                c = p.step(obs)
                times[name].append((time.perf_counter_ns() - t0) / 1e3)
                cpu[name].append((time.thread_time_ns() - c0) / 1e3)
                if name == "current":
                    cmd = c
            return cmd

        nav.run_world(w, "curlnav", setup, step_hook=timed_step)
    recompiled = kernels.signature_count() - compiled
    result = {
        "kernels_ready_s": round(ready_s, 3),
        "baseline_kernels_ready_s": round(base_ready_s, 3),
        "kernels_compiled_in_timed_steps": recompiled,
        "baseline": args.baseline,
        "worlds": len(worlds),
        "beams": setup.lidar_beams,
        "current": stats(times["current"]),
        "baseline_step": stats(times["baseline"]),
        "current_cpu": stats(cpu["current"]),
        "baseline_cpu": stats(cpu["baseline"]),
    }
    print(
        f"kernels ready before the first timed step: {ready_s:.2f} s (compiled, or loaded from __pycache__)"
        + (f"; the baseline's {base_ready_s:.2f} s" if base_kernels is not None else "")
        + f"; compiled during the timed steps: {recompiled}"
    )
    for name, key in (
        ("current", "current"),
        (f"baseline {args.baseline}", "baseline_step"),
        ("current, CPU", "current_cpu"),
        (f"baseline {args.baseline}, CPU", "baseline_cpu"),
    ):
        r = result[key]
        print(
            f"curlnav step, {name}: median {r['median_us']:.0f} us, p99 {r['p99_us']:.0f} us, "
            f"max {r['max_us']:.0f} us over {r['steps']} steps ({len(worlds)} worlds, "
            f"{setup.lidar_beams} beams)"
        )
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return 0
