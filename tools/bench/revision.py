"""What the benchmarks that time the current code against an earlier git revision share: that
revision's source of a file, imported as a module of its own, the percentiles they print and the
report they write."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def git_show(rev: str, path: str) -> str:
    """The file at `path` (from the repository's root) as git revision `rev` has it."""
    return subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True, check=True
    ).stdout


def import_source(name: str, src: str, rev: str) -> ModuleType:
    """`src` imported as the module `name`, from build/bench/baseline-REV/NAME.py: the file is
    rewritten only when it changed, so numba's cache of its compiled functions (kept beside it)
    serves the next run too."""
    where = ROOT / "build" / "bench" / f"baseline-{rev}"
    where.mkdir(parents=True, exist_ok=True)
    path = where / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def percentiles(us) -> dict:
    """Median, p90 and p99 of the times `us` (microseconds), rounded to 0.1."""
    a = np.asarray(us, dtype=float)
    return {f"{k}_us": round(float(np.percentile(a, q)), 1) for k, q in (("median", 50), ("p90", 90), ("p99", 99))}


def write_report(result: dict, out: str | Path) -> None:
    """`result` as JSON at `out` (its folder made if need be), and a line saying where."""
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")
