"""The C codec's size on the ATmega328P as `make proto-size` measures it: within target, and the
numbers SPEC.md quotes are the ones it prints."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc (Debian gcc-avr) not installed")
def test_proto_size_is_in_target_and_in_the_spec():
    out = subprocess.run(
        ["make", "-s", "--no-print-directory", "proto-size"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    whole = re.search(r"every message both ways: flash (\d+) B .*static RAM (\d+) B", out.stdout)
    used = re.search(r"firmware use, linked: flash (\d+) B, static RAM (\d+) B", out.stdout)
    assert whole and used, out.stdout
    assert int(used[1]) <= 2048 and int(used[2]) <= 160
    spec = (ROOT / "protocol" / "SPEC.md").read_text()
    row_whole = re.search(r"\| the whole codec, every message both ways \| (\d+) B \| (\d+) B \|", spec)
    row_used = re.search(r"\| what the firmware links .*? \| (\d+) B \| (\d+) B ", spec)
    assert row_whole and row_used, "SPEC.md's size table moved"
    assert row_whole.groups() == whole.groups(), "update SPEC.md section 5 from `make proto-size`"
    assert row_used.groups() == used.groups(), "update SPEC.md section 5 from `make proto-size`"
