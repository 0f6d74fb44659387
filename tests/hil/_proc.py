"""`curlnav` commands as child processes that get Ctrl-C as in a terminal, for the tests that
press it: start one, wait for it to get somewhere, press Ctrl-C, check how it ended."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def ctrl_c_enabled() -> None:
    """In the child, before exec: SIGINT back at its default. A test run started in the
    background (`make test &`, a CI runner) hands its children SIGINT ignored, and Python then
    never raises KeyboardInterrupt: the child gets Ctrl-C as a terminal gives it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(argv: list[str], *, new_session: bool = False, **popen) -> subprocess.Popen:
    """`python -m curlnav ARGV` from the repository, unbuffered, stdout and stderr piped as
    text (unless `popen` says otherwise), Ctrl-C enabled; `new_session`: in a process group of
    its own, as a terminal's foreground job is."""
    options = {
        "stdout": subprocess.PIPE,
        "stderr": subprocess.PIPE,
        "text": True,
        "cwd": REPO,
        "env": dict(os.environ, PYTHONUNBUFFERED="1"),
        **popen,
    }
    return subprocess.Popen(
        [sys.executable, "-m", "curlnav", *argv], start_new_session=new_session, preexec_fn=ctrl_c_enabled, **options
    )


@contextlib.contextmanager
def running(argv: list[str], **kwargs):
    """`start(argv, ...)` for a `with` block: a child still running at its end is killed."""
    proc = start(argv, **kwargs)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def wait_for_line(proc: subprocess.Popen, text: str) -> str:
    """Read the child's stdout up to the first line holding `text` (AssertionError if it ends first)."""
    for line in proc.stdout:
        if text in line:
            return line
    raise AssertionError(f"the process ended (status {proc.wait()}) before printing {text!r}: {proc.stderr.read()}")


def ctrl_c(proc: subprocess.Popen, *, group: bool = False, timeout: float = 60.0) -> tuple[str, str]:
    """Press Ctrl-C (SIGINT to the child or, `group`, to its whole process group as a terminal
    does), wait for the end; the child must end with exit status 130 and no traceback.
    Returns the rest of its stdout and its stderr."""
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=timeout)
    assert proc.returncode == 130, (proc.returncode, stdout, stderr)
    assert "Traceback" not in stderr, stderr
    return stdout, stderr
