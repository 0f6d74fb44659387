"""The firmware benchmark runs end to end and its numbers hang together (a short run)."""

from __future__ import annotations

import json
import subprocess
import sys

from curlnav.sim.vuno import REPO_ROOT


def test_bench_firmware_short_run(firmware, tmp_path):
    out = tmp_path / "firmware.json"
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / "tools" / "bench" / "vuno_bench.py"), "--frames", "20", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(out.read_text())
    for run in ("latency_quiet", "latency_loaded"):
        c = result[run]["latency_cycles"]
        assert result[run]["frames"] == 20
        assert 0 < c["min"] <= c["median"] <= c["p99"] <= c["max"]
        assert result[run]["first_register_cycles"]["first_max"] <= c["max"]
    assert result["latency_target_met"] == (
        max(result["latency_quiet"]["latency_cycles"]["max"], result["latency_loaded"]["latency_cycles"]["max"]) <= 1600
    )
    for row in result["telemetry"]:
        assert abs(row["achieved_hz"] - row["configured_hz"]) <= 0.05 * row["configured_hz"]
    idle = result["main_loop"]
    assert 0 < idle["driving"]["idle_fraction"] < idle["idle"]["idle_fraction"] <= 1
    assert result["latency_loaded"]["isr"]["INT0"]["count"] > 0
    assert "frame end -> PWM registers" in proc.stdout
