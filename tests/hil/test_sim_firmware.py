"""The simulator with the firmware in the loop: FirmwarePlant as a sim Plant, and
`curlnav sim paper-sparse --firmware` reaching the paper's target."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from curlnav.sim.plant import Plant
from curlnav.sim.vuno import FirmwarePlant, live_harnesses


def test_firmware_plant_turns_ratios_into_the_cruise_speed(firmware):
    plant = FirmwarePlant(3.0, firmware)
    assert isinstance(plant, Plant)
    try:
        plant.reset()
        for _ in range(10):
            v_left, v_right = plant.apply(1.0, -0.5, 0.05)
        # the motors differ by 10 % per branch; the calibration the plant loads evens them out
        assert v_left == pytest.approx(3.0, rel=0.01)
        assert v_right == pytest.approx(-1.5, rel=0.01)
        with pytest.raises(ValueError, match="left wheel multiplier"):
            plant.apply(1.5, 0.0, 0.05)
        with pytest.raises(ValueError, match="dt"):
            plant.apply(0.0, 0.0, 0.0)
    finally:
        plant.close()
    assert live_harnesses() == 0
    assert plant.final_status["wdt_resets"] == "0" and plant.final_status["state"] == "running"


def test_paper_sparse_reaches_the_target_with_the_firmware(firmware, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "curlnav", "sim", "paper-sparse", "--firmware", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((out / "result.json").read_text())
    assert result["plant"] == "firmware"
    assert result["reached"] and not result["collided"]
    assert "plant firmware" in proc.stdout


def test_firmware_and_plant_options_conflict(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "curlnav",
            "sim",
            "paper-sparse",
            "--firmware",
            "--plant",
            "motor",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "--firmware and --plant" in proc.stderr
