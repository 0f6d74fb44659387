"""`curlnav calibrate` on the real firmware in the virtual UNO, whose two motors differ in dead
band, gain and between directions: before, equal commands give measurably different wheel
speeds; after, they agree within 2% of full speed over the whole range in both directions."""

from __future__ import annotations

import subprocess
import sys

import pytest

from curlnav.calibration.cli import CalibrationRefused, run_calibration
from curlnav.calibration.files import load_file
from curlnav.calibration.sweep import agreement, hello, read_calibration
from curlnav.protocol.messages import StatusFlag
from curlnav.sim.vuno import REPO_ROOT, FirmwareLink, VirtualUno

DEFAULT = (0, 1000 << 16, 0, 0, 0)  # the firmware's compiled-in calibration
# ratios the calibration's own check does not use
UNSEEN = (0.15, 0.3, 0.45, 0.6, 0.75, 0.9)


def _fields(c):
    return (c.c0, c.c1, c.c2, c.c3, c.deadband_pwm)


def _board(firmware, seed):
    uno = VirtualUno(firmware, seed=seed)
    link = FirmwareLink(uno)
    link.step(20)
    hello(link)
    return uno, link


@pytest.fixture
def calibrated(firmware, tmp_path):
    # one harness per test (no harness may outlive a test), so the proof is one test
    out = tmp_path
    uno, link = _board(firmware, seed=5)
    try:
        outcome = run_calibration(link, out=out, quiet=True, source="test")
        unseen = agreement(link, outcome.result.w_common, UNSEEN)
        readback = read_calibration(link)
        uno.reset("external")
        link.step(50)
        hello(link)
        after_reset = read_calibration(link)
        flags = [t.flags for t in link.telemetry[-3:]]
    finally:
        uno.close()
    return outcome, unseen, readback, after_reset, flags, out


def test_equal_commands_differ_before_and_agree_after_calibration(calibrated, capsys):
    outcome, unseen, *_ = calibrated
    before, after = outcome.before, outcome.after
    assert before.ratios == after.ratios and {u > 0 for u in before.ratios} == {True, False}
    # the uncalibrated motors: left runs faster than right forward, by up to ~14% of full speed
    assert before.worst > 0.10
    assert max(before.spread()[:7]) > 0.10 and max(before.spread()[7:]) > 0.03
    assert after.worst <= 0.02
    assert unseen.worst <= 0.02
    # and both wheels really go at the commanded fraction of the common top speed
    for a in (after, unseen):
        for u, wl, wr in zip(a.ratios, a.left, a.right):
            assert abs(wl / a.full_speed - u) <= 0.02, (u, wl)
            assert abs(wr / a.full_speed - u) <= 0.02, (u, wr)
    with capsys.disabled():
        print(
            f"\ncalibrate: worst |left - right| before {100 * before.worst:.2f}%, after "
            f"{100 * after.worst:.2f}%, at unseen ratios {100 * unseen.worst:.2f}% of full "
            f"speed ({outcome.result.w_common:.0f} ticks/s)"
        )

    _, _, readback, after_reset, flags, out = calibrated
    result = outcome.result
    assert all(f.r2 >= 0.99 for f in result.fits) and all(q.ok for q in result.fixed)
    # dead bands 1.2 / 1.4 / 1.5 / 1.3 V of 12 V: 100 / 117 / 125 / 108 permille, found just above
    for fit, true in zip(result.fits, (100, 117, 125, 108)):
        assert true <= fit.deadband_pwm <= true + 10, (fit.name, fit.deadband_pwm)
    sent = [_fields(m) for m in result.messages()]
    assert [_fields(c) for c in readback] == sent
    # saved: a reset restores it from EEPROM, and the defaults flag is off
    assert [_fields(c) for c in after_reset] == sent
    assert flags and all(not f & StatusFlag.CALIBRATION_DEFAULTS for f in flags)
    # the host file holds what the board holds
    assert [_fields(m) for m in load_file(out / "calibration.toml")] == sent
    for fit in result.fits:
        png = out / f"branch{fit.branch}-{fit.name.replace(' ', '-')}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "agreement.png").is_file()


def test_dry_run_writes_nothing_to_the_board_and_the_file_loads_into_another(firmware, tmp_path):
    uno, link = _board(firmware, seed=9)
    with uno:
        eeprom_before = uno.get("eeprom")["_line"]
        outcome = run_calibration(link, out=tmp_path, dry_run=True, quiet=True)
        assert outcome.after is None
        assert [_fields(c) for c in read_calibration(link)] == [DEFAULT] * 4
        link.step(500)  # a SAVE would be writing by now
        assert uno.get("eeprom")["_line"] == eeprom_before
    messages = outcome.result.messages()
    assert load_file(tmp_path / "calibration.toml") == messages
    # `curlnav calibrate --load` puts the file into another board
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "curlnav",
            "calibrate",
            "--vuno",
            "--seed",
            "3",
            "--load",
            str(tmp_path / "calibration.toml"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
    )
    assert run.returncode == 0, run.stderr
    assert "set, read back and saved to EEPROM" in run.stdout
    assert f"q16 = {messages[2].c0} {messages[2].c1}" in run.stdout


def test_a_fit_below_the_threshold_is_refused_and_nothing_is_saved(firmware, tmp_path):
    uno, link = _board(firmware, seed=11)
    with uno:
        # the harness's motors are linear, so their fits reach R^2 ~ 0.999997 with one-tick
        # measurement noise; a threshold above that must refuse every branch
        with pytest.raises(CalibrationRefused) as refused:
            run_calibration(link, out=tmp_path, min_r2=0.9999999, quiet=True)
        reasons = refused.value.result.refusals
        assert len(reasons) == 4
        assert reasons[0].startswith("left forward: R^2 = 0.99999")
        assert "below the threshold 0.9999999" in reasons[0]
        assert [_fields(c) for c in read_calibration(link)] == [DEFAULT] * 4
    assert not (tmp_path / "calibration.toml").exists()
    assert (tmp_path / "branch0-left-forward.png").is_file()  # the plots say what went wrong


def test_cli_refuses_bad_arguments():
    run = subprocess.run(
        [sys.executable, "-m", "curlnav", "calibrate", "--vuno", "--min-r2", "1.5"],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=REPO_ROOT,
    )
    assert run.returncode == 2
    assert "--min-r2 must be in (0, 1], got 1.5" in run.stderr


def test_serial_board_loads_and_drives_a_board_running_in_real_time(firmware, tmp_path):
    # the --port path: pyserial on the harness's pty while it runs paced to the clock, as a
    # board on /dev/ttyACM0 would be
    from curlnav.calibration.fit import encode_branch
    from curlnav.calibration.sweep import Meter, SerialBoard, drive, upload

    messages = [encode_branch(b, (100.0 + b, 800.0 + 10 * b, 1.5, -0.5), 100 + b) for b in range(4)]
    with VirtualUno(firmware, seed=2) as uno:
        uno.command("run-realtime 1")
        board = SerialBoard(uno.pty, boot_s=0.1)
        try:
            hello(board)
            back = upload(board, messages)
            assert [_fields(c) for c in back] == [_fields(m) for m in messages]
            left, right = Meter(board).steady(drive(0.5), measure_ms=200.0)
            assert left > 500 and right > 500  # ticks/s: both wheels turn forward
        finally:
            board.close()
            uno.command("pause")


def test_calibrate_finds_and_sets_an_inverted_quadrature_encoder(firmware):
    from curlnav.calibration.sweep import find_polarity, request
    from curlnav.protocol import Config, EncoderMode, EncoderPolarityFlag, GetConfig, SetConfig

    uno, link = _board(firmware, seed=6)
    try:
        uno.set("quadrature", 1)
        uno.set("left.invert", 1)  # left A/B swapped against its motor
        cfg = request(link, GetConfig(), Config)
        fields = {f.name: getattr(cfg, f.name) for f in SetConfig.FIELDS}
        link.expect_ack(SetConfig(**{**fields, "encoder_mode": EncoderMode.QUADRATURE}))
        found = find_polarity(link)
        assert found.before == 0 and found.after == EncoderPolarityFlag.LEFT_INVERTED
        assert found.ticks[0] < 0 < found.ticks[1]
        assert request(link, GetConfig(), Config).encoder_polarity == EncoderPolarityFlag.LEFT_INVERTED
        again = find_polarity(link)  # now both count up going forward
        assert again.before == again.after == EncoderPolarityFlag.LEFT_INVERTED
        assert again.ticks[0] > 0 and again.ticks[1] > 0
    finally:
        uno.close()
    # single-channel encoders have no polarity to find
    uno, link = _board(firmware, seed=6)
    try:
        assert find_polarity(link) is None
    finally:
        uno.close()
