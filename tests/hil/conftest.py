"""Fixtures for the firmware-in-the-loop tests: the virtual UNO harness with the real firmware
(or the harness's own test program), and the check that no harness process outlives a test."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from curlnav.sim.vuno import (
    REPO_ROOT,
    FirmwareLink,
    VirtualUno,
    firmware_path,
    harness_path,
    live_harnesses,
)

TESTFW = REPO_ROOT / "build" / "vuno" / "testfw.elf"


def _require(path: Path, how: str) -> Path:
    if not path.is_file():
        pytest.fail(f"{path} is missing: build it with `{how}`")
    return path


@pytest.fixture(scope="session")
def harness() -> Path:
    return _require(harness_path(), "make vuno")


@pytest.fixture(scope="session")
def testfw(harness) -> Path:
    return _require(TESTFW, "make vuno")


@pytest.fixture(scope="session")
def firmware(harness) -> Path:
    return _require(firmware_path(), "make firmware")


def _vuno_children() -> list[int]:
    """Harness processes whose parent is this test process, from /proc."""
    me, found = os.getpid(), []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        comm = text[text.index("(") + 1 : text.rindex(")")]
        fields = text[text.rindex(")") + 2 :].split()
        # a reaped child has gone; a zombie ("Z") would mean a missing wait()
        if comm == "vuno" and int(fields[1]) == me:
            found.append(int(stat.parent.name))
    return found


@pytest.fixture(autouse=True)
def no_process_left_behind():
    before = live_harnesses()
    started = []  # the Popen objects, not the VirtualUnos: tracking must not keep them alive
    original_init = VirtualUno.__init__

    def tracking_init(self, *args, **kwargs):
        try:
            original_init(self, *args, **kwargs)
        finally:
            if hasattr(self, "proc"):
                started.append(self.proc)

    VirtualUno.__init__ = tracking_init
    try:
        yield
    finally:
        VirtualUno.__init__ = original_init
    for proc in started:
        assert proc.poll() is not None, f"harness pid {proc.pid} still running"
    assert live_harnesses() == before
    assert _vuno_children() == [], "a harness process outlived its test"


@pytest.fixture
def uno(firmware):
    """The real firmware, booted (20 ms), with the watchdog checked quiet at the end."""
    with VirtualUno(firmware, seed=7) as u:
        u.step(20)
        yield u
        if u.alive:
            status = u.get("status")
            assert status["wdt_resets"] == "0", "the watchdog fired during the test"
            assert status["simavr_errors"] == "0", u.output()


@pytest.fixture
def link(uno) -> FirmwareLink:
    lk = FirmwareLink(uno)
    lk.hello()
    return lk
