"""`curlnav bench nav-table`: the summary of `curlnav bench nav` rebuilt from its saved reports.

    curlnav bench nav-table build/bench/nav-paper.json build/bench/nav-curlnav.json \
        build/bench/nav-apf.json build/bench/nav-dwa.json --markdown build/bench/nav-summary.md

Each planner's report (`bench nav --out`) holds every world's result, so when only one planner
changed, only that planner needs running again: this prints the same table and target lines a
run of all of them prints (and writes the same markdown), from the files. The reports must come
from the same worlds and the same benchmark set-up (robot, LIDAR, seed); anything else is refused,
naming the file that differs.
"""

from __future__ import annotations

import json
from pathlib import Path

from curlnav.bench.navcli import markdown_table, target_lines, text_table
from curlnav.clikit import add_force_option, output_file
from curlnav.errors import CliError

# What every report of `bench nav --out` carries (the summary's own keys are checked by use).
REPORT_KEYS = ("planner", "setup", "summary", "worlds", "worlds_source", "jobs", "wall_time_s")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nav-table",
        help="the navigation benchmark's summary table, rebuilt from saved reports",
        description="Print the summary table and target lines of `curlnav bench nav` from the JSON "
        "reports it wrote (--out), one per planner, without running anything.",
    )
    p.add_argument("reports", nargs="+", metavar="REPORT.json", help="a report written by bench nav --out")
    p.add_argument("--markdown", metavar="FILE.md", help="write the summary table as markdown")
    add_force_option(p)
    p.set_defaults(func=run)


def load_report(path: str) -> dict:
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise CliError(f"bench nav-table: {p}: no such file") from None
    except IsADirectoryError:
        raise CliError(f"bench nav-table: {p}: is a folder, not a report") from None
    except UnicodeDecodeError:
        raise CliError(f"bench nav-table: {p}: not a text file") from None
    except json.JSONDecodeError as exc:
        raise CliError(f"bench nav-table: {p}: not JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(doc, dict):
        raise CliError(f"bench nav-table: {p}: not a bench nav report (a JSON object is expected)")
    missing = [k for k in REPORT_KEYS if k not in doc]
    if missing:
        raise CliError(f"bench nav-table: {p}: not a bench nav report (no {', '.join(missing)})")
    if not isinstance(doc["worlds"], list) or not all(isinstance(w, dict) and "world" in w for w in doc["worlds"]):
        raise CliError(f"bench nav-table: {p}: its 'worlds' is not a list of world results")
    return doc


def _same_run(first: dict, doc: dict) -> str | None:
    """What makes `doc` a different benchmark from `first` (None when they compare)."""
    if doc["worlds_source"] != first["worlds_source"]:
        return f"other worlds ({doc['worlds_source']} against {first['worlds_source']})"
    if [w["world"] for w in doc["worlds"]] != [w["world"] for w in first["worlds"]]:
        return "another list of worlds"
    # The planner's own settings may differ (that is what is compared); the bench's may not.
    ours = {k: v for k, v in doc["setup"].items() if k != "planner_settings"}
    theirs = {k: v for k, v in first["setup"].items() if k != "planner_settings"}
    if ours != theirs:
        changed = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
        return f"another benchmark set-up ({', '.join(changed)})"
    return None


def run(args) -> int:
    md = output_file(args.markdown, "bench nav-table: --markdown", force=args.force) if args.markdown else None
    reports = [load_report(path) for path in args.reports]
    for path, doc in zip(args.reports[1:], reports[1:]):
        why = _same_run(reports[0], doc)
        if why:
            raise CliError(f"bench nav-table: {path}: not the same benchmark as {args.reports[0]}: {why}")
    labels = [r.get("label", r["planner"]) for r in reports]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise CliError(f"bench nav-table: planner {', '.join(twice)} given twice")
    print(text_table(reports))
    for line in target_lines(reports):
        print(line)
    if md:
        md.write_text(markdown_table(reports))
    return 0
