"""The firmware's millisecond clock near its 32-bit wrap (49.7 days of uptime), which the
virtual UNO sets at boot (`--time-ms`): time-to-live, the control tick, telemetry and the
host's measurements over firmware time keep working across it, in the harness and in a whole
twin run. A TTL compared as `now >= start + ttl` (not wrap-safe) expires every command given
in the last TTL before the wrap at once, which these tests catch."""

from __future__ import annotations

import subprocess

import pytest

from curlnav.calibration.sweep import Meter
from curlnav.protocol.messages import RawPwm, Stop
from curlnav.runtime.log import read_log
from curlnav.runtime.twin import FIRMWARE_WRAP_MS, run_twin
from curlnav.sim.scenario import load_scenario
from curlnav.sim.vuno import FirmwareLink, VirtualUno

WRAP = 1 << 32
FAILSAFE_STOPPED = 1 << 0


def _fw_elapsed(a: int, b: int) -> int:
    return (b - a) % WRAP


def test_harness_sets_the_clock_at_boot_and_again_after_a_reset(firmware):
    start = WRAP - 5000
    with VirtualUno(firmware, extra_args=["--time-ms", str(start)]) as uno:
        link = FirmwareLink(uno)
        link.step(30)
        first = link.telemetry[0].time_ms
        assert 0 < first - start <= 30  # counted from the set value, from the first tick on
        link.step(100)
        uno.reset("external")
        link.telemetry.clear()
        link.step(30)
        assert 0 < link.telemetry[0].time_ms - start <= 30


def test_harness_refuses_a_bad_time_ms_or_a_firmware_without_the_counter(harness, firmware, testfw):
    for value in ("-1", "4294967296", "soon"):
        p = subprocess.run(
            [str(harness), "--time-ms", value, str(firmware)], capture_output=True, text=True, timeout=20
        )
        assert p.returncode == 2 and "--time-ms" in p.stderr and value in p.stderr, p.stderr
    # the harness's own test program has no `millis`: named, refused, nothing runs
    p = subprocess.run([str(harness), "--time-ms", "5", str(testfw)], capture_output=True, text=True, timeout=20)
    assert p.returncode == 2 and "millis" in p.stderr, p.stderr


def test_ttl_tick_and_telemetry_across_the_wrap(firmware):
    """A RAW_PWM given 70 ms before the wrap with a 150 ms TTL runs until 80 ms after it, not a
    millisecond less or much more; telemetry keeps its period and the speed its value through it."""
    with VirtualUno(firmware, extra_args=["--time-ms", str(WRAP - 1500)]) as uno:
        link = FirmwareLink(uno)
        link.step(20)
        link.hello()
        while True:  # up to 70 ms before the wrap, the wheels turning
            link.send(RawPwm(left=600, right=-600, ttl_ms=200))
            link.step(10)
            if _fw_elapsed(link.telemetry[-1].time_ms, 0) <= 80:
                break
        given = link.telemetry[-1].time_ms
        link.send(RawPwm(left=600, right=-600, ttl_ms=150))
        link.step(1)
        link.telemetry.clear()
        link.step(300)
        tel = link.telemetry
        crossed = [b for a, b in zip(tel, tel[1:]) if b.time_ms < a.time_ms]
        assert len(crossed) == 1 and crossed[0].time_ms < 1000
        on = [t for t in tel if t.left_pwm == 600 and t.right_pwm == -600]
        off = [t for t in tel if t.left_pwm == 0 and t.flags & FAILSAFE_STOPPED]
        assert on and off, [(t.time_ms, t.left_pwm, t.flags) for t in tel]
        last_on, first_off = _fw_elapsed(given, on[-1].time_ms), _fw_elapsed(given, off[0].time_ms)
        assert 130 <= last_on < 151 and 150 <= first_off <= 175, (last_on, first_off)
        assert not [t for t in on if t.flags & FAILSAFE_STOPPED]
        # telemetry every 20 ms of firmware time, the wrap included; the speed held through it
        gaps = {_fw_elapsed(a.time_ms, b.time_ms) for a, b in zip(tel, tel[1:])}
        assert gaps == {20}, gaps
        around = [t.left_speed_tps for t in on if _fw_elapsed(WRAP - 40, t.time_ms) < 120]
        assert around and min(around) > 0.8 * max(around)
        status = link.status()
        assert status.ttl_expiries == 1 and uno.get("status")["wdt_resets"] == "0"


def test_calibration_speeds_are_measured_across_the_wrap(firmware):
    """`curlnav calibrate`'s speed windows over TELEMETRY time: a window that spans the wrap is
    as long as any other (it was measured as -4294967 s: 'time did not advance')."""
    with VirtualUno(firmware, extra_args=["--time-ms", str(WRAP - 400)]) as uno:
        link = FirmwareLink(uno)
        link.step(20)
        link.hello()
        meter = Meter(link)
        left, right = meter.steady(lambda: RawPwm(left=500, right=500, ttl_ms=300))
        assert link.telemetry[-1].time_ms < 10_000  # it did cross
        w = uno.wheels()
        ppr = int(uno.params()["ppr"])
        # single channel: both edges of A per pulse
        assert left == pytest.approx(w["left_rps"] * 2 * ppr, rel=0.05)
        assert right == pytest.approx(w["right_rps"] * 2 * ppr, rel=0.05)
        link.send(Stop())


@pytest.fixture(scope="module")
def wrap_run(tmp_path_factory, firmware):
    out = tmp_path_factory.mktemp("twin-wrap")
    result, rt = run_twin(load_scenario("single-obstacle"), out)
    return result, rt, out


def test_twin_starts_the_firmware_clock_seconds_before_its_wrap(wrap_run):
    result, rt, out = wrap_run
    assert 4000 <= FIRMWARE_WRAP_MS - rt.clocks["fw_boot_ms"] <= 8000


def test_twin_run_across_the_firmware_wrap_keeps_ttls_and_the_loop(wrap_run):
    result, rt, out = wrap_run
    assert result.outcome == "reached" and result.collision_pose is None, result.outcome
    _, topics = read_log(out / "run.mcap")
    tel = [m for _, m in topics["/telemetry"]]
    stamps = [m["time_ms"] for m in tel]
    wraps = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert len(wraps) == 1, "the run must cross the firmware's wrap exactly once"
    w = wraps[0]
    assert 20 < w < len(tel) - 20, "with telemetry on both sides of it"
    # the robot drove through it: the wheels turned, no command ran out (a TTL that was not
    # wrap-safe expires every DRIVE of the last 300 ms before the wrap at once)
    driving = [m for m in tel[w - 20 : w + 20] if m["left_pwm"] or m["right_pwm"]]
    assert len(driving) == 40
    first_drive = next(i for i, m in enumerate(tel) if m["left_pwm"] or m["right_pwm"])
    last_drive = max(i for i, m in enumerate(tel) if m["left_pwm"] or m["right_pwm"])
    assert not [m for m in tel[first_drive:last_drive] if m["flags"] & FAILSAFE_STOPPED]
    # telemetry at its period of firmware time across the wrap; the host took every frame
    gaps = [(b - a) % WRAP for a, b in zip(stamps, stamps[1:])]
    assert max(gaps[w - 5 : w + 5]) <= 2 * min(gaps)
    assert rt.firmware.telemetry_rejected == 0
    assert not [e for e in rt.events if e.kind == "firmware_lost"]
