"""Where the built virtual UNO harness and firmware are, for a source tree and an installed
package alike.

A wheel holds neither (they are built by `make vuno firmware` in a curlnav checkout), so a
command that needs one looks, in order: its own option (--firmware), the environment
(CURLNAV_VUNO, CURLNAV_FIRMWARE, or CURLNAV_BUILD for a checkout's whole build folder), the
source tree this package runs from, ./build under the current folder, and (the harness only)
`vuno` on PATH. When nothing is found, the error says how to build it and how to point at it.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

# The checkout this package runs from, if it runs from one (an editable install or PYTHONPATH).
_SOURCE = Path(__file__).resolve().parents[3]
SOURCE_TREE = _SOURCE if (_SOURCE / "host" / "curlnav").is_dir() else None

HARNESS = Path("vuno") / "vuno"
FIRMWARE = Path("firmware") / "curlnav.elf"

HOW_TO_BUILD = (
    "build it in a curlnav checkout with `make vuno firmware`, then run there or "
    "set CURLNAV_BUILD=/path/to/curlnav/build"
)


def build_folders() -> list[Path]:
    folders = []
    if os.environ.get("CURLNAV_BUILD"):
        folders.append(Path(os.environ["CURLNAV_BUILD"]))
    if SOURCE_TREE is not None:
        folders.append(SOURCE_TREE / "build")
    folders.append(Path("build"))
    return folders


def find_built(relative: Path, env: str, on_path: str | None = None) -> Path:
    """The first of $env, each build folder's `relative`, `on_path` on PATH that exists; the
    first candidate when none does (so that the error can name where it looked)."""
    if os.environ.get(env):
        return Path(os.environ[env])
    candidates = [folder / relative for folder in build_folders()]
    for path in candidates:
        if path.exists():
            return path
    found = shutil.which(on_path) if on_path else None
    return Path(found) if found else candidates[0]


def harness() -> Path:
    return find_built(HARNESS, "CURLNAV_VUNO", on_path="vuno")


def firmware() -> Path:
    return find_built(FIRMWARE, "CURLNAV_FIRMWARE")


__all__ = ["HOW_TO_BUILD", "SOURCE_TREE", "build_folders", "find_built", "firmware", "harness"]
