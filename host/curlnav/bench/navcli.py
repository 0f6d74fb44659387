"""`curlnav bench nav`: the navigation benchmark on BARN-format worlds and generated ones.

    curlnav bench nav --worlds ../shared/worlds/barn --planner curlnav --out nav.json
    curlnav bench nav --generate gap --count 12 --seed 3 --planner paper --planner curlnav

Prints a summary table, writes one JSON report per planner (per-world results and summary) and,
with --markdown, the summary as a markdown table.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from curlnav.bench.nav import BenchSetup, run_bench
from curlnav.bench.worlds import ALL_KINDS, MOVING_KINDS, WorldsError, generate, load_barn_dir
from curlnav.clikit import DEFAULT_PLANNER, add_force_option, add_planner_option, output_file, output_folder
from curlnav.errors import CliError, SettingError
from curlnav.planners import make_planner

# BARN's published result for ROS move_base DWA (Gazebo, 50 worlds x 10 runs), from its README.
BARN_DWA = {"success_rate": 0.88, "collision_rate": 0.048, "timeout_rate": 0.072, "mean_score": 0.169}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nav",
        help="navigation benchmark: planners on BARN-format and generated worlds",
        description="Run planners on every world of a BARN-format directory and/or on generated "
        "worlds; print the summary, write per-world JSON.",
    )
    p.add_argument(
        "--worlds",
        metavar="DIR",
        action="append",
        default=[],
        help="a BARN-format directory (index.csv + world_NNN.csv); repeatable",
    )
    p.add_argument(
        "--generate",
        metavar="KIND",
        choices=ALL_KINDS + ("all",),
        help=f"add generated worlds: {', '.join(ALL_KINDS)}, or all (the fixed kinds)",
    )
    p.add_argument("--count", type=int, default=12, metavar="N", help="how many worlds to generate (default 12)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="seed of the generated worlds and of the sensor noise (default 0)",
    )
    add_planner_option(p, "planner to run", repeatable=True)
    p.add_argument(
        "--out",
        metavar="FILE.json",
        help="write the report here; with several planners the name must contain {planner}",
    )
    p.add_argument("--markdown", metavar="FILE.md", help="write the summary table as markdown")
    p.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help="change one of the planner's default settings (repeatable; see docs/tuning.md)",
    )
    p.add_argument(
        "--sweep", metavar="NAME=V1,V2,...", help="run each planner once per value of one setting (a tuning table)"
    )
    p.add_argument(
        "--plot",
        metavar="DIR",
        help="draw every run that did not succeed to DIR/<world>-<planner>.png "
        "(DIR/<planner>/... when several planners or sweep values run)",
    )
    p.add_argument("--plot-all", action="store_true", help="with --plot, draw every run")
    p.add_argument(
        "--every", type=int, default=1, metavar="K", help="run only every K-th world (a quick look; default 1: all)"
    )
    p.add_argument("--jobs", type=int, default=0, metavar="N", help="worker processes (default 0: one per core)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_force_option(p)
    p.set_defaults(func=run)


def load_worlds(args) -> list:
    worlds = []
    try:
        for d in args.worlds:
            worlds += load_barn_dir(d)
        if args.generate:
            worlds += generate(args.generate, args.count, args.seed)
    except WorldsError as exc:
        raise CliError(str(exc)) from None
    if not worlds:
        raise CliError("bench nav: no worlds: give --worlds DIR and/or --generate KIND")
    if args.every < 1:
        raise CliError(f"--every must be at least 1, got {args.every}")
    return worlds[:: args.every]


def _setting(item: str, option: str) -> tuple[str, str]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise CliError(f"{option} takes NAME=VALUE, got {item!r}")
    return key.strip(), value.strip()


def check_outputs(args, labels: list[str]) -> None:
    """Every file the run will write, checked before the first world runs."""
    if args.plot_all and not args.plot:
        raise CliError("bench nav: --plot-all draws into the --plot folder: give --plot DIR too")
    if args.out:
        for label in labels:
            output_file(args.out.replace("{planner}", label.replace(" ", "-")), "bench nav: --out", force=args.force)
    if args.markdown:
        output_file(args.markdown, "bench nav: --markdown", force=args.force)
    if args.plot:
        plot = Path(args.plot)
        if plot.is_dir() and any(plot.iterdir()) and not args.force:
            raise CliError(f"bench nav: --plot {plot} is not empty (--force draws into it anyway, or give a new name)")
        output_folder(plot, "bench nav: --plot", (), force=args.force)


def run(args) -> int:
    planners = args.planner or [DEFAULT_PLANNER]  # the parser has checked each name
    if args.jobs < 0:
        raise CliError(f"--jobs must be 0 (one per core) or more, got {args.jobs}")
    overrides = [_setting(item, "--set") for item in args.set]
    # Each --sweep value is one more run of every planner, labelled by the value.
    variants: list[list[tuple[str, str]]] = [[]]
    if args.sweep:
        key, values = _setting(args.sweep, "--sweep")
        variants = [[(key, v)] for v in values.split(",") if v.strip()]
    runs = []
    for name in planners:
        for extra in variants:
            chosen = overrides + extra
            try:
                make_planner(name, BenchSetup().robot, dict(chosen))
            except SettingError as exc:  # named as the user wrote it: --set cruise_speed=-2
                option = "--sweep" if any(k == exc.field for k, _ in extra) else "--set"
                given = dict(chosen)[exc.field]
                raise CliError(f"{option} {exc.field}={given}: {exc.problem}") from None
            except ValueError as exc:
                raise CliError(f"--set/--sweep: {exc}") from None
            label = " ".join([name] + [f"{k}={v}" for k, v in extra])
            runs.append((name, label, [(k, float(v)) for k, v in chosen]))
    if args.out and len(runs) > 1 and "{planner}" not in args.out:
        raise CliError(f"--out must contain {{planner}} when several planners or sweep values run (got {args.out!r})")
    check_outputs(args, [label for _, label, _ in runs])
    worlds = load_worlds(args)
    reports = []
    for name, label, settings in runs:
        setup = replace(BenchSetup(), seed=args.seed, planner_settings=tuple(settings))
        plot = None
        if args.plot:
            plot = (str(Path(args.plot) / label.replace(" ", "-")) if len(runs) > 1 else args.plot, args.plot_all)
        report = run_bench(worlds, name, setup, jobs=args.jobs, progress=not args.quiet, label=label, plot=plot)
        report["worlds_source"] = {
            "dirs": args.worlds,
            "generate": args.generate,
            "count": args.count if args.generate else 0,
            "every": args.every,
        }
        reports.append(report)
        if args.out:
            out = Path(args.out.replace("{planner}", label.replace(" ", "-")))
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(report, indent=1) + "\n")
    print(text_table(reports))
    for line in target_lines(reports):
        print(line)
    if args.markdown:
        md = Path(args.markdown)
        md.parent.mkdir(parents=True, exist_ok=True)
        md.write_text(markdown_table(reports))
    return 0


COLUMNS = [
    ("planner", "planner", "{}"),
    ("worlds", "passable_worlds", "{}"),
    ("success", "success_rate", "{:.3f}"),
    ("collision", "collision_rate", "{:.3f}"),
    ("timeout", "timeout_rate", "{:.3f}"),
    ("no way through", "no_way_through_rate", "{:.3f}"),
    ("mean score", "mean_score", "{:.3f}"),
    ("path / ref", "mean_path_ratio", "{:.2f}"),
    ("mean time s", "mean_time_s", "{:.1f}"),
    ("us / step", "compute_us_median", "{:.0f}"),
    ("p99 us", "compute_us_p99", "{:.0f}"),
    ("max us", "compute_us_max", "{:.0f}"),
    ("collisions backing up", "collisions_backing_up", "{}"),
]
# Shown when moving-obstacle worlds ran: contacts split by who drove into whom.
MOVING = [
    ("collisions against robot", "collisions_against_robot", "{}"),
    ("contacts, robot stopped", "contacts_robot_stopped", "{}"),
]
BLOCKED = [
    ("blocked worlds", "blocked_worlds", "{}"),
    ("blocked: no way through", "blocked_no_way_through_rate", "{:.3f}"),
    ("blocked: timeout", "blocked_timeout_rate", "{:.3f}"),
    ("blocked: collision", "blocked_collision_rate", "{:.3f}"),
]


def _rows(reports):
    blocked = any("blocked_worlds" in r["summary"] for r in reports)
    moving = any(w and w.get("kind") in MOVING_KINDS for r in reports for w in r.get("worlds", []))
    cols = COLUMNS + (MOVING if moving else []) + (BLOCKED if blocked else [])
    rows = []
    for r in reports:
        values = dict(r["summary"], planner=r.get("label", r["planner"]))
        rows.append([("-" if values.get(key) is None else fmt.format(values[key])) for _, key, fmt in cols])
    return [c[0] for c in cols], rows


def text_table(reports) -> str:
    head, rows = _rows(reports)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]

    def line(cells) -> str:
        return "  ".join(c.rjust(w) for c, w in zip(cells, widths))

    out = [line(head)] + [line(r) for r in rows]
    jobs = {r["jobs"] for r in reports}
    if len(jobs) == 1:  # one run of all the planners, or runs alike
        walls = ", ".join(f"{r.get('label', r['planner'])} {r['wall_time_s']:.0f} s" for r in reports)
        out.append(f"wall time on {jobs.pop()} processes: {walls}")
    else:
        walls = ", ".join(
            f"{r.get('label', r['planner'])} {r['wall_time_s']:.0f} s on {r['jobs']} processes" for r in reports
        )
        out.append(f"wall time: {walls}")
    return "\n".join(out)


# The targets the navigation benchmark is held to (one set of planner defaults for all).
TARGETS = {
    "success_rate": 0.99,
    "kind_success_rate": 0.98,
    "mean_score": 0.45,
    "collisions": 0,
    "compute_us_median": 500.0,
    "compute_us_p99": 2000.0,
    "moving_success_rate": 0.90,
}


def moving_target_line(label: str, worlds: list[dict]) -> str:
    """The moving-obstacle target over the dynamic worlds of one report: success >= 0.90 and no
    collision against the robot (a mover running into a stopped robot is counted, not judged)."""
    passable = [w for w in worlds if w["passable"]]
    rate = sum(w["outcome"] == "success" for w in passable) / len(passable) if passable else 0.0
    collided = [w for w in worlds if w["outcome"] == "collision"]
    against = sum(w.get("contact_against_robot") is not False for w in collided)
    stopped = len(collided) - against
    goal = TARGETS["moving_success_rate"]
    met = rate >= goal and against == 0
    return (
        f"targets {label}: moving-obstacle worlds: success >= {goal:.2f}, no collision against the robot: "
        f"{'met' if met else 'NOT met'} (success {rate:.3f} over {len(passable)} worlds, {against} collisions "
        f"against the robot, {stopped} contacts with the robot stopped)"
    )


def target_lines(reports) -> list[str]:
    """One line per planner: each target as met or not, with the number it is judged on:
    success, collisions and (on BARN) the mean score over the passable worlds; success per
    generated kind; "no way through" where no way exists; the compute per step (median, p99)."""
    t = TARGETS
    out = []
    for r in reports:
        s = r["summary"]
        label = r.get("label", r["planner"])
        items = []

        def judge(name, value, ok, fmt="{:.3f}"):
            items.append(f"{name} {'-' if value is None else fmt.format(value)} {'met' if ok else 'NOT met'}")

        by_kind = s.get("by_kind") or {}
        # Moving-obstacle worlds are judged on their own line below.
        moving = [w for w in r.get("worlds", []) if w and w.get("kind") in MOVING_KINDS]
        fixed = len(moving) < s.get("worlds", len(moving) + 1)
        kinds = [k for k in by_kind if by_kind[k]["passable"] and k not in MOVING_KINDS]
        if fixed and ("barn" in kinds or not kinds):
            sr = s["success_rate"]
            judge(f"success >= {t['success_rate']}", sr, sr is not None and sr >= t["success_rate"])
        for k in kinds:
            if k == "barn":
                continue
            c = by_kind[k]
            rate = c["success"] / c["passable"]
            judge(f"{k} success >= {t['kind_success_rate']}", rate, rate >= t["kind_success_rate"])
        if fixed:
            n = s["collisions"] - sum(w["outcome"] == "collision" for w in moving)
            judge("collisions == 0", n, n == 0, "{}")
        if fixed and ("barn" in kinds or not kinds):
            ms = s["mean_score"]
            judge(f"mean score >= {t['mean_score']}", ms, ms is not None and ms >= t["mean_score"])
        if "blocked_worlds" in s:
            nwt = s["blocked_no_way_through_rate"]
            judge("blocked: no way through == 1", nwt, nwt == 1.0)
        med, p99 = s.get("compute_us_median"), s.get("compute_us_p99")
        judge(
            f"us/step median <= {t['compute_us_median']:.0f}",
            med,
            med is not None and med <= t["compute_us_median"],
            "{:.0f}",
        )
        judge(f"p99 <= {t['compute_us_p99']:.0f}", p99, p99 is not None and p99 <= t["compute_us_p99"], "{:.0f}")
        out.append(f"targets {label}: " + "; ".join(items))
        if moving:
            out.append(moving_target_line(label, moving))
    return out


def markdown_table(reports) -> str:
    head, rows = _rows(reports)
    s = reports[0]["setup"]
    src = reports[0]["worlds_source"]
    what = ", ".join(src["dirs"]) or ""
    if src["generate"]:
        what += (" + " if what else "") + f"{src['count']} generated '{src['generate']}' worlds"
    out = [
        f"| {' | '.join(head)} |",
        f"|{'|'.join('---' for _ in head)}|",
        *[f"| {' | '.join(r)} |" for r in rows],
        "",
        f"Worlds: {what}. Robot {s['robot']['length']} x {s['robot']['width']} m, "
        f"{s['robot']['max_speed']} m/s; LIDAR {s['lidar_fov_deg']:g} degrees, "
        f"{s['lidar_beams']} beams, {s['lidar_max_m']:g} m, noise {s['lidar_noise_m']:g} m, "
        f"dropout {s['lidar_dropout']:g}; seed {s['seed']}. Rates and mean score over the "
        "passable worlds; path / ref and time over the successes; us / step, p99 us and max us "
        "are the median, 99th percentile and largest planner compute time per cycle over every "
        "step of every world.",
        "",
        *[f"- {line}" for line in target_lines(reports)],
        "",
        f"BARN's published ROS DWA baseline (Gazebo, 50 worlds x 10 runs): success "
        f"{BARN_DWA['success_rate']}, collision {BARN_DWA['collision_rate']}, timeout "
        f"{BARN_DWA['timeout_rate']}, mean score {BARN_DWA['mean_score']}.",
        "",
    ]
    return "\n".join(out)
