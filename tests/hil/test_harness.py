"""The virtual UNO harness itself, on its own small AVR test program (tools/vuno/testfw):
UART bridging and flow control, PWM registers to motor speed, encoder edges, EEPROM, resets and
the watchdog, control-channel errors, and that a dead harness is an error, never a hang."""

from __future__ import annotations

import math
import os
import random
import signal

import pytest

from curlnav.sim.vuno import VirtualUno, VunoError, live_harnesses


def talk(uno: VirtualUno, text: bytes, ms: float = 20) -> bytes:
    uno.write(text)
    uno.step(ms)
    return uno.read()


def test_boot_reports_power_on_and_echoes(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(10)
        assert uno.read() == b"boot 1\n"  # MCUSR = PORF
        assert talk(uno, b"hello\n") == b"hello\n"


def test_long_burst_arrives_intact_at_wire_speed(testfw):
    rng = random.Random(3)
    data = bytes(rng.randrange(32, 127) for _ in range(3000)) + b"\n"
    with VirtualUno(testfw) as uno:
        uno.step(5)
        uno.read()
        # 3001 bytes of 11 bit times at 117647 baud take 281 ms on the wire
        echoed = talk(uno, data, ms=250)
        assert 0 < len(echoed) < len(data), "bytes arrived faster than the wire allows"
        echoed += talk(uno, b"", ms=60)
        assert echoed == data
        assert uno.get("status")["simavr_errors"] == "0"


def test_input_backs_up_without_loss_when_the_mcu_stops_reading(testfw):
    """With interrupts off the UART FIFO fills; the harness must honour XOFF, not overrun."""
    with VirtualUno(testfw) as uno:
        uno.step(5)
        uno.read()
        payload = bytes(range(48, 48 + 60)) * 3 + b"\n"
        out = talk(uno, b"!b 100\n" + payload, ms=400)
        assert out == b"!b 100\nB\n" + payload
        status = uno.get("status")
        assert int(status["xoff_stalls"]) > 0
        assert status["simavr_errors"] == "0", uno.output()


def steady(uno: VirtualUno, motor: str, direction: str, duty: float) -> float:
    p = uno.params()
    gain, v_db = float(p[f"{motor}.gain_{direction}"]), float(p[f"{motor}.deadband_{direction}"])
    return max(0.0, gain * (float(p["supply_v"]) * duty - v_db))


def test_pwm_registers_and_direction_pins_drive_the_motors(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(5)
        talk(uno, b"!p 399 599 5\n", ms=500)  # left and right forward
        pwm = uno.get("pwm")
        assert (pwm["icr1"], pwm["ocr1a"], pwm["ocr1b"]) == ("799", "399", "599")
        assert float(pwm["left_duty_permille"]) == pytest.approx(500.0)
        assert float(pwm["right_duty_permille"]) == pytest.approx(750.0)
        assert (pwm["left_dir"], pwm["right_dir"]) == ("fwd", "fwd")
        w = uno.wheels()
        assert w["left_rps"] == pytest.approx(steady(uno, "left", "fwd", 0.5), rel=1e-3)
        assert w["right_rps"] == pytest.approx(steady(uno, "right", "fwd", 0.75), rel=1e-3)

        talk(uno, b"!p 599 599 10\n", ms=600)  # both reverse: the reverse branches differ
        w = uno.wheels()
        assert w["left_rps"] == pytest.approx(-steady(uno, "left", "rev", 0.75), rel=1e-3)
        assert w["right_rps"] == pytest.approx(-steady(uno, "right", "rev", 0.75), rel=1e-3)
        assert abs(w["left_rps"]) != pytest.approx(abs(w["right_rps"]), rel=1e-2)

        talk(uno, b"!p 60 60 5\n", ms=500)  # 7.6 % duty = 0.9 V: inside the dead band
        w = uno.wheels()
        assert abs(w["left_rps"]) < 1e-3 and abs(w["right_rps"]) < 1e-3

        talk(uno, b"!p 799 799 5\n", ms=300)
        talk(uno, b"!p 799 799 15\n", ms=100)  # brake: both inputs high, enable full
        assert uno.get("wheels")["left_drive"] == "brake"
        assert abs(uno.wheels()["left_rps"]) < 0.05


def test_encoder_edges_match_wheel_rotation(testfw):
    with VirtualUno(testfw, ppr=500) as uno:
        uno.step(5)
        talk(uno, b"!p 799 500 5\n", ms=700)  # full speed left
        talk(uno, b"!p 0 0 0\n", ms=10)
        uno.set("gamma_coast", 80)
        uno.step(300)  # coast to a standstill
        w = uno.wheels()
        assert abs(w["left_rps"]) < 1e-6
        reply = talk(uno, b"!e\n").decode()
        counted = [int(x) for x in reply.split("\n")[1].split()[1:]]
        assert counted == [int(w["left_edges_a"]), int(w["right_edges_a"])]
        # each pulse has two edges: edges / (2 ppr) is the wheel's angle in revolutions
        assert w["left_edges_a"] == math.floor(w["left_rev"] * 500 * 2 + 1e-9)


def test_eeprom_is_readable_corruptible_and_survives_reset(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(5)
        talk(uno, b"!w 10 42\n")
        assert uno.get("eeprom 10 1")["data"] == "2a"
        uno.command("eeprom corrupt 10")
        assert uno.get("eeprom 10 1")["data"] == f"{42 ^ 0xA5:02x}"
        uno.reset()
        assert uno.get("eeprom 8 3")["data"] == f"ffff{42 ^ 0xA5:02x}"
        uno.command("eeprom erase")
        assert uno.get("eeprom 0 1024")["data"] == "ff" * 1024


def test_resets_report_their_cause(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(10)
        uno.read()
        uno.reset("external")
        uno.step(10)
        assert uno.read() == b"boot 2\n"  # EXTRF
        uno.reset("brownout")
        uno.step(10)
        assert uno.read() == b"boot 4\n"  # BORF
        assert uno.get("status")["wdt_resets"] == "0"


def test_watchdog_fires_when_the_firmware_hangs(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(10)
        uno.read()
        out = talk(uno, b"!h\n", ms=400)
        assert out == b"!h\nH\nboot 8\n"  # WDRF after the 250 ms timeout
        assert uno.get("status")["wdt_resets"] == "1"
        assert "watchdog reset" in uno.output()


def test_bad_commands_are_refused_with_the_input_named(testfw):
    with VirtualUno(testfw) as uno:
        for line, words in [
            ("step -3", "-3"),
            ("set left.gain_fwd abc", "abc"),
            ("set nosuch 1", "nosuch"),
            ("fault corrupt 2", "2"),
            ("get eeprom 1000 100", "1000"),
            ("frobnicate", "frobnicate"),
            ("set left.gamma 0", "left.gamma"),
        ]:
            with pytest.raises(VunoError, match=words):
                uno.command(line)
        assert uno.alive and uno.step(1)


def test_missing_or_bad_firmware_is_an_error_with_output(harness, tmp_path):
    with pytest.raises(VunoError, match="not found"):
        VirtualUno(tmp_path / "nope.elf")
    junk = tmp_path / "junk.elf"
    junk.write_bytes(b"not an elf at all")
    with pytest.raises(VunoError, match="exited with status") as err:
        VirtualUno(junk)
    assert "not a loadable AVR ELF" in str(err.value)
    assert live_harnesses() == 0


def test_a_killed_harness_is_an_error_not_a_hang(testfw):
    uno = VirtualUno(testfw)
    try:
        uno.step(5)
        os.kill(uno.proc.pid, signal.SIGKILL)
        uno.proc.wait(timeout=5)
        with pytest.raises(VunoError, match="not running|exited"):
            uno.step(5)
    finally:
        uno.close()
    assert uno.proc.poll() is not None


def test_two_instances_run_side_by_side(testfw):
    with VirtualUno(testfw) as a, VirtualUno(testfw) as b:
        assert a.pty != b.pty
        a.step(5)
        b.step(5)
        assert talk(a, b"one\n") == b"boot 1\none\n"
        assert talk(b, b"two\n") == b"boot 1\ntwo\n"


def real_time_pacing(testfw, wall_clock_bounds: bool):
    import time

    with VirtualUno(testfw) as uno:
        uno.step(5)
        uno.read()
        start = float(uno.get("status")["t_ms"])
        uno.command("run-realtime")
        with pytest.raises(VunoError, match="pause"):
            uno.command("step 1")
        t0 = time.monotonic()
        uno.write(b"live\n")
        got = b""
        while b"live\n" not in got and time.monotonic() - t0 < 5:
            got += uno.read_live(wait=0.05)
        time.sleep(max(0.0, 0.4 - (time.monotonic() - t0)))
        wall_ms = (time.monotonic() - t0) * 1000
        paused = uno.command("pause")
        assert got == b"live\n"
        simulated = float(paused["t_ms"]) - start
        # never ahead of the clock (a loaded machine only holds it back)
        assert 0 < simulated < 1.1 * wall_ms + 50
        if wall_clock_bounds:  # and behind it only as far as a loaded machine can push it
            assert 0.4 * wall_ms < simulated


def test_real_time_mode_paces_simulated_time_no_faster_than_the_clock(testfw):
    real_time_pacing(testfw, wall_clock_bounds=False)


@pytest.mark.twin
def test_real_time_mode_paces_simulated_time_to_the_clock(testfw):
    real_time_pacing(testfw, wall_clock_bounds=True)


def test_eeprom_file_persists_between_harness_runs(testfw, tmp_path):
    image = tmp_path / "eeprom.bin"
    with VirtualUno(testfw, extra_args=["--eeprom", str(image)]) as uno:
        uno.step(5)
        talk(uno, b"!w 3 77\n")
    assert image.read_bytes()[3] == 77 and len(image.read_bytes()) == 1024
    with VirtualUno(testfw, extra_args=["--eeprom", str(image)]) as uno:
        assert uno.get("eeprom 3 1")["data"] == f"{77:02x}"


def test_a_stopped_mcu_is_reported_and_a_reset_revives_it(testfw):
    with VirtualUno(testfw) as uno:
        uno.step(5)
        uno.write(b"!z\n")  # sleep with interrupts off: never wakes
        with pytest.raises(VunoError, match="mcu done at pc="):
            uno.step(20)
        assert uno.get("status")["state"] == "done"
        with pytest.raises(VunoError, match="mcu done"):
            uno.step(1)
        uno.reset("external")
        uno.step(10)
        assert uno.read().endswith(b"boot 2\n")


def test_a_forgotten_instance_is_stopped_when_collected(testfw):
    import gc

    uno = VirtualUno(testfw)
    uno.step(1)
    proc = uno.proc
    del uno
    gc.collect()
    assert proc.wait(timeout=5) is not None


def test_a_hung_harness_times_out_and_is_stopped(testfw):
    uno = VirtualUno(testfw, timeout=1.0)
    try:
        uno.step(1)
        os.kill(uno.proc.pid, signal.SIGSTOP)  # alive but silent
        with pytest.raises(VunoError, match=r"no answer .* within 1\.\d* s"):
            uno.step(1)
        assert uno.proc.poll() is not None  # killed, not left stopped
    finally:
        uno.close()


def delimiter_times(testfw, wall_clock_bounds: bool):
    """`get rx-delims`: one entry per 0x00 that went into the UART, after its write, in order."""
    import time

    frames = [bytes([0x05, 0x11, 0x22, 0x33, 0x44, 0x00]), bytes([0x03, 0x7F, 0x7F, 0x00]), bytes([0x02, 0x41, 0x00])]
    with VirtualUno(testfw) as uno:
        uno.step(5)  # boot: the UART receives from here on
        uno.write(frames[0] + frames[1])  # lockstep: they arrive in the step, cycles count
        uno.step(5)
        lock = uno.rx_delimiter_times()
        assert (lock.total, lock.first, len(lock.wall_s)) == (2, 0, 2)
        # 6 bytes of 1496 cycles, then 4 more: each delimiter at the end of its stop bit
        assert lock.cycles[1] - lock.cycles[0] == 4 * 1496
        uno.command("run-realtime")
        written = []
        for i in range(6):
            written.append(time.monotonic())
            uno.write(frames[i % 3])
            time.sleep(0.03)
        deadline = time.monotonic() + 3.0
        while uno.rx_delimiter_times(2).total < 8 and time.monotonic() < deadline:
            time.sleep(0.01)
        live = uno.rx_delimiter_times(2)
        uno.command("pause")
        assert (live.total, live.first, len(live.wall_s)) == (8, 2, 6)
        assert all(b > a for a, b in zip(live.wall_s, live.wall_s[1:]))
        assert all(b > a for a, b in zip(live.cycles, live.cycles[1:]))
        for wrote, arrived, frame in zip(written, live.wall_s, frames * 2):
            # never sooner than its bytes take on the line (1496 cycles each at 16 MHz) ...
            assert wrote + len(frame) * 1496 / 16e6 - 1e-6 < arrived
            if wall_clock_bounds:  # ... and not much later, unless the machine is loaded
                assert arrived < wrote + 1.0
        assert uno.rx_delimiter_times(8).wall_s == []
        with pytest.raises(VunoError, match="since=9 is past the 8"):
            uno.rx_delimiter_times(9)


def test_delimiter_times_follow_each_frame_onto_the_wire(testfw):
    delimiter_times(testfw, wall_clock_bounds=False)


@pytest.mark.twin
def test_delimiter_times_follow_each_frame_onto_the_wire_in_time(testfw):
    delimiter_times(testfw, wall_clock_bounds=True)
