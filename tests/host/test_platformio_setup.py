"""tools/platformio-setup.sh refuses, before installing anything, where the vendored PlatformIO
platforms and Unity are missing, and says what a machine with the registry does instead."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_refuses_without_the_vendor_folder(tmp_path):
    missing = tmp_path / "no-vendor"
    env = dict(os.environ, CURLNAV_VENDOR=str(missing))
    done = subprocess.run(
        ["bash", str(ROOT / "tools" / "platformio-setup.sh")], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert str(missing / "platformio" / "platform-atmelavr") in lines[0]
    assert "pip install platformio" in lines[0]
    assert done.stdout == "", "it must refuse before it installs or lays out anything"
