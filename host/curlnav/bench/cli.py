"""`curlnav bench`: the benchmark programs, one sub-subcommand each.

Every module in BENCH_MODULES has a `register(subparsers)` that adds its parser under
`curlnav bench` and sets `func`, exactly like the top-level commands do.
"""

from __future__ import annotations

import importlib

# Modules that define `curlnav bench <name>` commands, in the order `--help` lists them.
BENCH_MODULES: list[str] = [
    "curlnav.bench.navcli",
    "curlnav.bench.navtable",
    "curlnav.bench.steptime",
]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="run a benchmark (print and save its numbers)",
        description="Benchmarks: each prints its numbers and can write them to a file.",
    )
    sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK")
    for name in BENCH_MODULES:
        importlib.import_module(name).register(sub)
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
