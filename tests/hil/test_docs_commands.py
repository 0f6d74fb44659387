"""Every command line shown in README.md, docs/ and tools/vuno/README.md runs as written
(with short limits added: --max-time, --every), so that the examples cannot rot.

A command is a line of a code block that starts with `curlnav` (after an optional `$ ` or
`.venv/bin/`); in a block with `$ ` prompts only the prompted lines are commands, and a
`curlnav...:` line right after one is the one-line refusal it must print (exit status 2).
Commands that need the robot's hardware (or a file of your own) are parsed, not run."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), REPO / "tools/vuno/README.md"]
COMMAND = re.compile(r"^\s*(\$ )?(?:\.venv/bin/)?(curlnav( .*)?)$")

# Needs a board or sensors on serial ports, root, or a file the reader makes: parsed only.
HARDWARE = {"run", "monitor", "imu-calibration", "service", "udev-rules", "doctor"}
OWN_FILES = ("my-world.toml", "robot.toml")
# Short limits, appended (argparse takes the last value of an option).
LIMITS = {
    "sim": ["--max-time", "1"],
    "twin": ["--max-time", "4"],
    "bench nav": ["--every", "1000", "--jobs", "1", "--quiet"],
    "bench steptime": ["--every", "1000"],
    "vuno": ["--max-time", "0.3"],
    "fake-device": ["--max-time", "0.3"],
    "bag-replay": ["--limit", "5"],
}
FORCE = {"sim", "twin", "bench nav", "log", "calibrate", "bag-replay"}


def documented_commands() -> list[tuple[str, int, str, str | None]]:
    """(file, line number, command, expected refusal or None), in reading order."""
    found = []
    for doc in DOCS:
        lines = doc.read_text().splitlines()
        block: list[tuple[int, str]] | None = None
        for number, line in enumerate(lines, 1):
            if line.startswith("```"):
                if block is not None:
                    prompted = any(text.startswith("$ ") for _, text in block)
                    for i, (n, text) in enumerate(block):
                        m = COMMAND.match(text)
                        if not m or (prompted and not m.group(1)):
                            continue
                        after = block[i + 1][1] if i + 1 < len(block) else ""
                        refusal = after if prompted and after.startswith("curlnav") else None
                        command = m.group(2).split("  #")[0].split(" # ")[0].strip()
                        found.append((doc.name, n, command, refusal))
                block = [] if block is None else None
            elif block is not None:
                block.append((number, line))
        # the proto examples given inline in prose run too
        for number, line in enumerate(lines, 1):
            for cmd in re.findall(r"`(curlnav proto [^`]+)`", line):
                if not re.search(r"\b(MESSAGE|HEX)\b|\.\.\.", cmd):
                    found.append((doc.name, number, cmd, None))
    return found


COMMANDS = documented_commands()


def test_the_docs_show_commands():
    names = {shlex.split(c)[1] for _, _, c, _ in COMMANDS}
    assert {"sim", "twin", "bench", "replay", "proto"} <= names


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, firmware):
    """A folder of its own (results land there, not in the checkout) that sees the build."""
    work = tmp_path_factory.mktemp("docs")
    (work / "build").symlink_to(REPO / "build")
    return work


@pytest.mark.parametrize("doc, line, command, refusal", COMMANDS, ids=[f"{d}:{n}" for d, n, _, _ in COMMANDS])
def test_documented_command_runs(workdir, doc, line, command, refusal):
    from curlnav.cli import build_parser

    argv = shlex.split(command.replace("../shared", str(SHARED)))[1:]
    name = argv[0] if argv else ""
    if name in ("bench", "log") and len(argv) > 1:
        name = f"{name} {argv[1]}"
    if refusal is None:
        try:
            build_parser().parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{doc}:{line}: `{command}` does not parse (exit {exc.code})")
    if name in HARDWARE or any(own in argv for own in OWN_FILES):
        return  # parsed; running it needs the robot or the reader's own file
    for path in argv:
        if path.startswith(("build/ros", "build/bench", str(SHARED))) and not (workdir / path).exists():
            pytest.skip(f"{path} is not there (built by make test-ros / make bench-nav / the shared data)")
    extra = LIMITS.get(name, []) if refusal is None else []
    if refusal is None and name in FORCE and "--out" in argv or name == "log export":
        extra = extra + ["--force"]
    proc = subprocess.run(
        [sys.executable, "-m", "curlnav", *argv, *extra], cwd=workdir, capture_output=True, text=True, timeout=600
    )
    assert "Traceback" not in proc.stderr, f"{doc}:{line}: {command}\n{proc.stderr}"
    if refusal is not None:
        assert proc.returncode == 2 and proc.stderr.strip() == refusal, (command, proc.stderr)
        return
    # 1 is a run that stopped (at the short limit) before its scenario's expected outcome
    assert proc.returncode in (0, 1), f"{doc}:{line}: {command}\n{proc.stdout}\n{proc.stderr}"
    if proc.returncode == 1:
        assert name in ("sim", "twin"), f"{doc}:{line}: {command}\n{proc.stdout}{proc.stderr}"
