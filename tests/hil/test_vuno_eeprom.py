"""`curlnav vuno --eeprom FILE`: the image is loaded at start and written back at exit, so a
file that is not an EEPROM image (a JSON file, a folder, 1024 random bytes) is refused before
the harness starts and left exactly as it was."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from curlnav.sim.eeprom import EEPROM_SIZE, RECORDS, check_image


def _vuno(firmware, *args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "curlnav", "vuno", "--firmware", str(firmware), "--duration", "0.3", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _refused(proc, *words):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("curlnav: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_a_file_that_is_not_an_image_is_refused_and_left_alone(firmware, tmp_path):
    config = tmp_path / "robot.json"
    config.write_text(json.dumps({"wheel_base": 0.3, "note": "not an EEPROM"}) + "\n")
    noise = tmp_path / "noise.bin"
    noise.write_bytes(os.urandom(EEPROM_SIZE))
    short = tmp_path / "short.bin"
    short.write_bytes(b"\xff" * 512)
    for path, words in ((config, ("robot.json", "bytes")), (noise, ("noise.bin", "erased")), (short, ("512 bytes",))):
        before = path.read_bytes(), path.stat().st_mtime_ns
        _refused(_vuno(firmware, "--eeprom", path), "--eeprom", *words)
        assert (path.read_bytes(), path.stat().st_mtime_ns) == before


def test_a_folder_is_refused(firmware, tmp_path):
    _refused(_vuno(firmware, "--eeprom", tmp_path), "folder")
    assert list(tmp_path.iterdir()) == []
    _refused(_vuno(firmware, "--eeprom", tmp_path / "missing" / "ee.bin"), "does not exist")


def test_a_new_name_starts_erased_and_the_saved_image_is_taken_back(firmware, tmp_path):
    image = tmp_path / "uno.eeprom"
    first = _vuno(firmware, "--eeprom", image)
    assert first.returncode == 0, first.stderr
    data = image.read_bytes()
    assert len(data) == EEPROM_SIZE
    assert "resets" in check_image(data)  # the boot counter the firmware wrote
    resets = int.from_bytes(data[2:4], "little")
    second = _vuno(firmware, "--eeprom", image)
    assert second.returncode == 0, second.stderr
    again = image.read_bytes()
    assert int.from_bytes(again[2:4], "little") == resets + 1  # loaded, counted, saved
    assert RECORDS[0][0] == "resets"
