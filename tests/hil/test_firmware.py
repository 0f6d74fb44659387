"""The real firmware (build/firmware/curlnav.elf) in the virtual UNO, over a real pty:
handshake, calibrated drive, latest-wins, time-to-live, line faults, EEPROM persistence,
encoders, and garbage on the line. Every test ends with the watchdog quiet (see conftest)."""

from __future__ import annotations

import dataclasses
import random

import pytest

from curlnav.protocol import (
    Ack,
    Calibration,
    Drive,
    EncoderMode,
    GetCalibration,
    Hello,
    Nack,
    NackError,
    RawPwm,
    ResetCauseFlag,
    SaveCalibration,
    SetCalibration,
    SetConfig,
    StatusFlag,
    Telemetry,
)
from curlnav.sim.vuno import FirmwareLink, plant_calibration, q15

Q16 = 1 << 16
DEFAULT_LINE = (0, 1000 * Q16, 0, 0, 0)  # c0..c3, dead band: the compiled-in calibration


def _add_sat(a: int, b: int) -> int:
    return max(-(1 << 31), min((1 << 31) - 1, a + b))


def expected_pwm(c: tuple[int, int, int, int, int], ratio_q15: int) -> int:
    """PWM permille the contract's calibration gives: Horner in Q16.16 with u in Q15, rounded,
    clamped to 0..1000, raised to the dead-band edge; |u| under the zero threshold gives 0."""
    c0, c1, c2, c3, deadband = c
    u = min(abs(ratio_q15), 32767)
    if u < 164:
        return 0
    acc = c3
    for coef in (c2, c1, c0):
        acc = _add_sat((acc * u) >> 15, coef)
    pwm = 0 if acc <= 0 else 1000 if acc >= 1000 * Q16 else (acc + 0x8000) >> 16
    pwm = max(pwm, min(deadband, 1000))
    return -pwm if ratio_q15 < 0 else pwm


def ocr_counts(permille: int) -> int:
    p = abs(permille)
    return 799 if p >= 1000 else (p * 52363) >> 16


def last_telemetry(link: FirmwareLink, ms: float = 25) -> Telemetry:
    link.step(ms)
    return link.telemetry[-1]


def test_hello_handshake_and_version_check(uno):
    link = FirmwareLink(uno)
    reply = link.hello()
    assert reply.protocol_version == 1
    assert reply.reset_cause & ResetCauseFlag.POWER_ON
    assert not reply.reset_cause & ResetCauseFlag.WATCHDOG
    refused = link.request(Hello(2), Nack)
    assert isinstance(refused, Nack)
    assert refused.error == NackError.UNSUPPORTED_VERSION and refused.msg_id == Hello.MSG_ID
    assert link.status().invalid_commands == 1


def test_drive_gives_the_calibrated_pwm_and_wheel_speed(uno, link):
    w_common, calibration = plant_calibration(uno.params())
    for msg in calibration:
        link.expect_ack(msg)
    branch = {m.branch: (m.c0, m.c1, m.c2, m.c3, m.deadband_pwm) for m in calibration}
    for left, right in ((0.5, -0.3), (-0.8, 0.9), (0.05, 0.05)):
        link.send(Drive(q15(left), q15(right), 2000))  # clamped to max_ttl_ms (500): sent
        link.step(300)  # again before it runs out
        link.send(Drive(q15(left), q15(right), 2000))
        t = last_telemetry(link, 300)
        want = (
            expected_pwm(branch[0 if left >= 0 else 1], q15(left)),
            expected_pwm(branch[2 if right >= 0 else 3], q15(right)),
        )
        assert (t.left_pwm, t.right_pwm) == want
        pwm = uno.get("pwm")
        assert (int(pwm["ocr1a"]), int(pwm["ocr1b"])) == tuple(ocr_counts(p) for p in want)
        assert pwm["left_dir"] == ("fwd" if left > 0 else "rev")
        assert pwm["right_dir"] == ("fwd" if right > 0 else "rev")
        w = uno.wheels()
        p = uno.params()
        for side, u, permille in (("left", left, want[0]), ("right", right, want[1])):
            d = "fwd" if u > 0 else "rev"
            duty = (ocr_counts(permille) + 1) / 800  # fast PWM: OCR + 1 of 800 counts high
            steady = float(p[f"{side}.gain_{d}"]) * (12 * duty - float(p[f"{side}.deadband_{d}"]))
            assert abs(w[f"{side}_rps"]) == pytest.approx(steady, rel=1e-3)
            # and the calibration makes every branch turn u x w_common, to a PWM step or two
            assert w[f"{side}_rps"] == pytest.approx(u * w_common, abs=0.006)


def test_dead_band_lifts_small_commands_and_zero_threshold_stops(uno, link):
    line = (0, 1000 * Q16, 0, 0, 200)
    for b in range(4):
        link.expect_ack(SetCalibration(b, *line))
    link.send(Drive(q15(0.1), q15(-0.1), 2000))  # 100 permille asked, 200 is the edge
    t = last_telemetry(link, 400)
    assert (t.left_pwm, t.right_pwm) == (200, -200)
    w = uno.wheels()
    p = uno.params()
    duty = (ocr_counts(200) + 1) / 800  # fast PWM: OCR + 1 counts of 800 high
    assert w["left_rps"] == pytest.approx(
        float(p["left.gain_fwd"]) * (12 * duty - float(p["left.deadband_fwd"])), rel=1e-3
    )
    link.send(Drive(150, -150, 2000))  # under the zero threshold (164)
    t = last_telemetry(link, 25)
    assert (t.left_pwm, t.right_pwm) == (0, 0)


def test_burst_of_drives_only_the_newest_counts(uno, link):
    link.send(Drive(0, 0, 5000))
    link.step(10)
    uno.command("stats reset")
    start_bytes = uno.host_bytes
    burst = []
    for k in range(100):
        u = (k % 50 + 1) / 60.0
        burst.append((link.send(Drive(q15(u), q15(-u), 5000)), u))
    # back to back, as fast as the line carries them: 14 bytes, 1.3 ms of wire time each
    wire_ms = (uno.host_bytes - start_bytes) * 11 / 117_647 * 1000
    link.step(wire_ms + 3)
    last_seq, last_u = burst[-1]
    assert int(uno.get("pwm")["ocr1a"]) == ocr_counts(expected_pwm(DEFAULT_LINE, q15(last_u)))
    t = last_telemetry(link, 25)
    assert t.command_seq == last_seq
    assert t.left_pwm == expected_pwm(DEFAULT_LINE, q15(last_u))
    seen = [tm.command_seq for tm in link.telemetry if tm.command_seq >= burst[0][0]]
    assert seen == sorted(seen)
    # every frame was applied as it arrived: each changed the PWM registers once, none queued
    assert int(uno.get("latency")["n"]) == 100
    link.step(100)
    assert link.telemetry[-1].command_seq == last_seq
    assert int(uno.get("pwm")["ocr1a"]) == ocr_counts(expected_pwm(DEFAULT_LINE, q15(last_u)))
    assert link.status().stale_drives_dropped == 0


def test_silence_stops_within_ttl_plus_one_control_period(uno, link):
    ttl = 100
    link.send(Drive(q15(0.6), q15(0.6), ttl))
    applied_at = None
    for _ in range(40):  # find when the DRIVE took effect
        uno.step(0.1)
        if uno.get("pwm")["left_dir"] == "fwd":
            applied_at = float(uno.get("status")["t_ms"])
            break
    assert applied_at is not None
    uno.command("fault silence 1000")
    stopped_at = None
    for _ in range(ttl + 10):
        link.send(Drive(q15(0.6), q15(0.6), ttl))  # the host keeps talking; the line is dead
        link.step(1)
        if uno.get("pwm")["left_dir"] != "fwd":
            stopped_at = float(uno.get("status")["t_ms"])
            break
    assert stopped_at is not None, "motors still driven after TTL + 10 ms of silence"
    assert ttl - 1 <= stopped_at - applied_at <= ttl + 1 + 0.1
    t = last_telemetry(link)
    assert t.flags & StatusFlag.FAILSAFE_STOPPED and (t.left_pwm, t.right_pwm) == (0, 0)
    assert int(uno.get("faults")["silenced"]) > 0
    uno.command("fault clear")
    assert link.status().ttl_expiries == 1


def _no_slew_limit(link: FirmwareLink) -> None:
    """The slew limit off (a PWM step in one millisecond): these tests follow each frame to the
    PWM it asks for; tests/hil/test_safety.py tests the limit."""
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    link.expect_ack(SetConfig(**{**fields, "ramp_pwm_per_ms": 1000}))


def _drive_through_faults(link: FirmwareLink, n: int, rng: random.Random) -> dict[int, Drive]:
    sent: dict[int, Drive] = {}
    for _ in range(n):
        msg = Drive(q15(rng.uniform(-1, 1)), q15(rng.uniform(-1, 1)), 1000)
        sent[link.send(msg)] = msg
        link.step(10)
    return sent


def _assert_only_intact_commands_ran(link: FirmwareLink, sent: dict[int, Drive]) -> set[int]:
    """Every telemetry sample shows the PWM of an intact DRIVE. A wheel reversed by it shows the
    slew limit's braked zero in the millisecond it arrived (even with the limit off): allowed
    only when the command in force before it (the previous sample's, or one sent since) turned
    that wheel the other way."""
    ran = set()
    prev = None
    for t in link.telemetry:
        if t.flags & StatusFlag.WAITING_FIRST_COMMAND or t.command_seq not in sent:
            prev = t
            continue
        msg = sent[t.command_seq]
        want = (expected_pwm(DEFAULT_LINE, msg.left), expected_pwm(DEFAULT_LINE, msg.right))
        got = (t.left_pwm, t.right_pwm)
        for wheel in (0, 1):
            if got[wheel] == 0 and want[wheel] != 0 and prev is not None:
                before = [(prev.left_pwm, prev.right_pwm)[wheel]]
                before += [
                    expected_pwm(DEFAULT_LINE, (m.left, m.right)[wheel])
                    for seq, m in sent.items()
                    if 0 < (t.command_seq - seq) % 65536 <= (t.command_seq - prev.command_seq) % 65536
                ]
                if any(b * want[wheel] < 0 for b in before):
                    want = tuple(0 if i == wheel else w for i, w in enumerate(want))
        assert got == want, t
        ran.add(t.command_seq)
        prev = t
    return ran


def test_one_percent_corruption_never_executes_a_bad_frame(uno, link):
    _no_slew_limit(link)
    rng = random.Random(11)
    uno.command("fault corrupt 0.01")
    sent = _drive_through_faults(link, 1500, rng)  # 15 s, 18 000 bytes, ~150 faults
    uno.command("fault clear")
    faults = uno.get("faults")
    status = link.status()
    ran = _assert_only_intact_commands_ran(link, sent)
    damaged = int(faults["frames_damaged"])
    assert int(faults["corrupted"]) > 100 and damaged > 90
    # every corrupted frame is counted exactly once, by the CRC or the framing check
    assert status.crc_errors + status.framing_errors == damaged
    assert status.invalid_commands == 0 and status.stale_drives_dropped == 0
    assert status.rx_overruns == 0
    assert len(ran) > 0.4 * len(sent)  # telemetry samples every other DRIVE

    # bit errors anywhere, delimiters too: frames merge and split, still nothing bad runs
    link.telemetry.clear()
    before = status.crc_errors + status.framing_errors
    uno.command("stats reset")
    uno.command("fault corrupt 0.01 any")
    sent = _drive_through_faults(link, 400, rng)
    uno.command("fault clear")
    link.uno.write(b"\x00")  # resynchronise the decoder
    status = link.status()
    corrupted = int(uno.get("faults")["corrupted"]) - int(faults["corrupted"])
    _assert_only_intact_commands_ran(link, sent)
    errors = status.crc_errors + status.framing_errors - before
    assert 0 < errors <= 2 * corrupted

    # lost bytes: a frame missing one is refused; a lost delimiter merges two into one refusal
    link.telemetry.clear()
    before = status.crc_errors + status.framing_errors
    dropped_before = int(uno.get("faults")["dropped"])
    uno.command("fault drop 0.01")
    sent = _drive_through_faults(link, 400, rng)
    uno.command("fault clear")
    link.uno.write(b"\x00")
    status = link.status()
    dropped = int(uno.get("faults")["dropped"]) - dropped_before
    _assert_only_intact_commands_ran(link, sent)
    errors = status.crc_errors + status.framing_errors - before
    assert dropped > 20 and 0 < errors <= dropped


def test_corrupted_replies_are_counted_by_the_host_decoder(uno, link):
    """Faults on the firmware->host direction reach the host's StreamDecoder, frame by frame."""
    uno.command("fault corrupt-tx 0.01")
    link.step(3000)  # 150 telemetry frames of 32 bytes
    uno.command("fault clear")
    link.step(1)
    faults = uno.get("faults")
    errors = sum(link.decoder.errors.values())
    assert int(faults["tx_corrupted"]) > 20
    assert errors == int(faults["tx_frames_damaged"])
    assert link.decoder.frames + errors == int(faults["tx_frames"])
    assert all(t.flags & StatusFlag.WAITING_FIRST_COMMAND for t in link.telemetry)


def test_out_of_order_sequence_numbers_are_dropped_and_counted(uno, link):
    def applied(seq: int, u: float) -> None:
        t = last_telemetry(link)
        assert t.command_seq == seq and t.left_pwm == expected_pwm(DEFAULT_LINE, q15(u))

    _no_slew_limit(link)
    link.send(Drive(q15(0.5), 0, 2000), seq=100)
    applied(100, 0.5)
    link.send(Drive(q15(0.2), 0, 2000), seq=99)  # older
    link.send(Drive(q15(0.2), 0, 2000), seq=100)  # repeated
    applied(100, 0.5)
    link.send(Drive(q15(0.3), 0, 2000), seq=101)
    applied(101, 0.3)
    link.send(Drive(q15(0.4), 0, 2000), seq=101 + 0x8000)  # half the ring away: not newer
    applied(101, 0.3)
    assert link.status().stale_drives_dropped == 3
    # up to and across the wrap 65535 -> 0, each hop less than half the ring ahead
    for seq, u in ((30000, 0.1), (60000, 0.2), (65535, 0.25), (0, 0.7)):
        link.send(Drive(q15(u), 0, 2000), seq=seq)
        applied(seq, u)
    link.send(Drive(q15(0.9), 0, 2000), seq=65535)  # just before the wrap: older than 0
    applied(0, 0.7)
    link.send(Drive(q15(0.9), 0, 2000), seq=60000)
    applied(0, 0.7)
    assert link.status().stale_drives_dropped == 5


def test_calibration_persists_across_reset_and_corrupt_eeprom_gives_defaults(uno, link):
    mine = SetCalibration(2, c0=12 * Q16, c1=700 * Q16, c2=-40 * Q16, c3=25 * Q16, deadband_pwm=90)
    link.expect_ack(mine)
    assert isinstance(link.request(SaveCalibration(), (Ack,), within_ms=500), Ack)
    uno.reset("external")
    uno.step(20)
    link = FirmwareLink(uno)
    assert link.hello().reset_cause & ResetCauseFlag.EXTERNAL
    got = link.request(GetCalibration(2), Calibration)
    assert (got.c0, got.c1, got.c2, got.c3, got.deadband_pwm) == (mine.c0, mine.c1, mine.c2, mine.c3, mine.deadband_pwm)
    assert not last_telemetry(link).flags & StatusFlag.CALIBRATION_DEFAULTS

    uno.command("eeprom corrupt 0 128")
    uno.reset("external")
    uno.step(20)
    link = FirmwareLink(uno)
    link.hello()
    got = link.request(GetCalibration(2), Calibration)
    assert (got.c0, got.c1, got.c2, got.c3, got.deadband_pwm) == DEFAULT_LINE
    flags = last_telemetry(link).flags
    assert flags & StatusFlag.CALIBRATION_DEFAULTS and flags & StatusFlag.CONFIG_DEFAULTS


def _settle(uno, link):
    link.send(RawPwm(0, 0, 5000))
    uno.set("gamma_coast", 80)
    uno.set("gamma_brake", 80)
    link.step(300)
    w = uno.wheels()
    assert abs(w["left_rps"]) < 1e-6 and abs(w["right_rps"]) < 1e-6
    return w, last_telemetry(link)


def test_encoder_counts_match_the_wheels_exactly_up_to_top_speed(uno, link):
    link.send(RawPwm(1000, 1000, 5000))  # full supply: the motors' top speed
    link.step(480)  # within max_ttl_ms (500)
    top = uno.wheels()
    assert top["left_rps"] > 3.0 and top["right_rps"] > 2.8
    w, t = _settle(uno, link)
    # single channel: both edges of A count, signed by the commanded direction
    assert (t.left_ticks, t.right_ticks) == (w["left_edges_a"], w["right_edges_a"])

    uno.set("quadrature", 1)
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    link.expect_ack(SetConfig(**{**fields, "encoder_mode": EncoderMode.QUADRATURE}))
    w0, t0 = _settle(uno, link)
    link.send(RawPwm(-1000, 1000, 5000))
    link.step(500)
    link.send(RawPwm(1000, -1000, 5000))  # reverse through zero at speed
    link.step(300)
    w, t = _settle(uno, link)
    assert t.left_ticks - t0.left_ticks == w["left_count_x4"] - w0["left_count_x4"]
    assert t.right_ticks - t0.right_ticks == w["right_count_x4"] - w0["right_count_x4"]
    assert w["left_count_x4"] - w0["left_count_x4"] != 0


def test_tb6612_build_leaves_standby_and_drives(harness):
    from curlnav.sim.vuno import REPO_ROOT, VirtualUno

    elf = REPO_ROOT / "build" / "firmware-tb6612" / "curlnav.elf"
    assert elf.is_file(), f"{elf} is missing: make firmware-tb6612"
    with VirtualUno(elf, bridge="tb6612") as uno:
        uno.step(20)
        link = FirmwareLink(uno)
        assert link.hello().capabilities & 0x10  # CapabilityFlag.TB6612
        link.send(Drive(q15(0.5), q15(-0.5), 2000))
        link.step(300)
        pwm = uno.get("pwm")
        assert pwm["stby"] == "1" and (pwm["left_dir"], pwm["right_dir"]) == ("fwd", "rev")
        w = uno.wheels()
        assert w["left_rps"] > 1.0 and w["right_rps"] < -1.0
        assert uno.get("status")["wdt_resets"] == "0"


def test_l298n_build_on_a_tb6612_board_never_moves(firmware):
    """The L298N build does not drive STBY: on a TB6612 the bridge stays in standby."""
    from curlnav.sim.vuno import VirtualUno

    with VirtualUno(firmware, bridge="tb6612") as uno:
        uno.step(20)
        link = FirmwareLink(uno)
        link.hello()
        link.send(Drive(q15(0.5), q15(0.5), 2000))
        link.step(300)
        assert uno.get("pwm")["stby"] == "0"
        w = uno.wheels()
        assert w["left_rps"] == 0.0 and w["right_rps"] == 0.0


def test_closed_loop_holds_both_wheels_at_the_commanded_speed(uno, link):
    """PI on encoder speed: uncalibrated, unlike motors still turn at ratio x max_speed_tps."""
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    link.expect_ack(SetConfig(**{**fields, "control_mode": 1, "max_speed_tps": 1800}))
    for _ in range(10):  # 3 s, each DRIVE within max_ttl_ms
        link.send(Drive(q15(0.5), q15(-0.5), 5000))
        link.step(300)
    t = link.telemetry[-1]
    assert t.flags & StatusFlag.CLOSED_LOOP
    counts_per_rev = 2 * int(uno.params()["ppr"])  # both edges of channel A
    w = uno.wheels()
    assert w["left_rps"] * counts_per_rev == pytest.approx(900, rel=0.03)
    assert w["right_rps"] * counts_per_rev == pytest.approx(-900, rel=0.03)
    assert abs(t.left_pwm) != abs(t.right_pwm)  # the PI found each motor its own PWM


def test_ten_seconds_of_random_bytes_then_hello_still_answers(uno):
    rng = random.Random(5)
    uno.write(bytes(rng.randrange(256) for _ in range(107_000)))  # 10 s of wire time
    for _ in range(10):
        uno.step(1000)
    assert int(uno.get("faults")["queued"]) < 200
    uno.step(30)
    uno.write(b"\x00")  # end whatever frame is pending
    link = FirmwareLink(uno)
    reply = link.hello()
    assert reply.reset_cause & ResetCauseFlag.POWER_ON  # no reset happened meanwhile
    status = link.status()
    assert status.crc_errors + status.framing_errors > 100
    assert uno.get("status")["wdt_resets"] == "0"
