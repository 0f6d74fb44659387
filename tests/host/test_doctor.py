"""The doctor's pieces that need no firmware: the udev rules (checked with `udevadm verify`
where the machine has it, else with the rule parser, which is itself shown to refuse broken
rules), USB ids read from a sysfs tree, the systemd unit (checked with `systemd-analyze
verify`), the port and log-folder checks, the fake DWM1001's node id and burst handling, and
the command line's refusals."""

from __future__ import annotations

import grp
import os
import shutil
import stat
import subprocess
import termios
import time
from pathlib import Path

import pytest

from curlnav.cli import main
from curlnav.doctor.checks import (
    FAILED,
    PASSED,
    WARNING,
    User,
    check_logs,
    check_names,
    check_port,
    may_open,
)
from curlnav.doctor.devices import hupcl_is_on, hupcl_off
from curlnav.doctor.service import device_unit, make_unit
from curlnav.doctor.udev import RuleError, UsbIds, make_rules, parse_rules, usb_ids
from curlnav.drivers.dwm1001 import Dwm1001
from curlnav.drivers.fakes.dwm import NODE_ID, FakeDwm1001

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "robot.example.toml"


def _udevadm_verify() -> str | None:
    udevadm = shutil.which("udevadm")
    if udevadm is None:
        return None
    probe = subprocess.run([udevadm, "verify", "--help"], capture_output=True)
    return udevadm if probe.returncode == 0 else None  # `verify` came with systemd 253


def check_rules(text: str, tmp_path: Path) -> list:
    rules = parse_rules(text)
    udevadm = _udevadm_verify()
    if udevadm:
        f = tmp_path / "99-curlnav.rules"
        f.write_text(text)
        done = subprocess.run([udevadm, "verify", str(f)], capture_output=True, text=True)
        assert done.returncode == 0, done.stdout + done.stderr
    return rules


def test_udev_rules_without_devices_name_each_device_by_its_usual_ids(tmp_path):
    text = make_rules({})
    rules = check_rules(text, tmp_path)
    links = [next(v for k, _, op, v in r if k == "SYMLINK") for r in rules]
    assert sorted(set(links)) == ["curlnav/imu", "curlnav/lidar", "curlnav/uno", "curlnav/uwb"]
    for r in rules:
        keys = {(k, a): (op, v) for k, a, op, v in r}
        assert keys[("SUBSYSTEM", "")] == ("==", "tty")
        assert keys[("GROUP", "")] == ("=", "dialout")
        assert keys[("MODE", "")] == ("=", "0660")
        assert keys[("TAG", "")] == ("+=", "systemd")
        assert (("RUN", "") in keys) == (keys[("SYMLINK", "")][1] == "curlnav/uno")
    uno = [r for r in rules if ("SYMLINK", "", "+=", "curlnav/uno") in r]
    assert ("ATTRS", "idVendor", "==", "2341") in uno[0]
    assert ("RUN", "", "+=", "/bin/stty -F /dev/%k -hupcl") in uno[0]
    grp.getgrnam("dialout")  # the group the rules give exists here (and on JetPack)


def test_udev_rules_use_the_devices_own_serial_numbers(tmp_path):
    found = {
        "firmware": UsbIds("2341", "0043", "75833353035351A0E1E1", "Arduino Uno"),
        "lidar": UsbIds("15d1", "0000", "", "Hokuyo", "1-2.1"),
        "uwb": UsbIds("1366", "0105", "000760012345", "SEGGER J-Link"),
        "imu": UsbIds("15d1", "0000", "", "same ids, no serial", "1-2.4"),
    }
    rules = check_rules(make_rules(found), tmp_path)
    assert len(rules) == 4
    by_link = {next(v for k, _, _, v in r if k == "SYMLINK"): r for r in rules}
    assert ("ATTRS", "serial", "==", "75833353035351A0E1E1") in by_link["curlnav/uno"]
    assert ("ATTRS", "serial", "==", "000760012345") in by_link["curlnav/uwb"]
    # two devices with the same ids and no serial: told apart by their USB socket
    assert ("KERNELS", "", "==", "1-2.1") in by_link["curlnav/lidar"]
    assert ("KERNELS", "", "==", "1-2.4") in by_link["curlnav/imu"]


@pytest.mark.parametrize(
    "line, problem",
    [
        ('SUBSYSTEM=="tty", SYMLINK+="x"', None),
        ('SUBSYSTEM="tty", SYMLINK+="x"', "match key"),
        ('SUBSYSTEM=="tty", GROUP=="dialout"', "is an assignment"),
        ('SUBSYSTEM=="tty" SYMLINK+="x"', "expected a comma"),
        ('SUBSYSTEM=="tty", ATTRS=="2341"', "needs an {attribute}"),
        ('SUBSYSTEM=="tty", MODE="rw"', "not an octal mode"),
        ('SUBSYSTEMZ=="tty", SYMLINK+="x"', "unknown key"),
        ('SUBSYSTEM=="tty", SYMLINK+="x', "cannot read"),
        ('SYMLINK+="x", GROUP="dialout"', "without a match key"),
    ],
)
def test_the_rule_parser_refuses_what_udev_refuses(line, problem):
    if problem is None:
        assert parse_rules(line)
        return
    with pytest.raises(RuleError, match=problem):
        parse_rules("# a comment\n\n" + line)


def test_usb_ids_come_from_sysfs(tmp_path):
    sysfs = tmp_path / "sys"
    usb = sysfs / "devices" / "pci0" / "usb1" / "1-2"
    iface = usb / "1-2:1.0" / "tty" / "ttyACM0"
    iface.mkdir(parents=True)
    for name, value in (
        ("idVendor", "2341\n"),
        ("idProduct", "0043\n"),
        ("serial", "8573\n"),
        ("manufacturer", "Arduino (www.arduino.cc)\n"),
        ("product", "Uno\n"),
    ):
        (usb / name).write_text(value)
    (sysfs / "class" / "tty" / "ttyACM0").mkdir(parents=True)
    os.symlink(usb / "1-2:1.0", sysfs / "class" / "tty" / "ttyACM0" / "device")
    ids = usb_ids("/dev/ttyACM0", sysfs)
    assert ids == UsbIds("2341", "0043", "8573", "Arduino (www.arduino.cc) Uno", "1-2")
    assert usb_ids("/dev/ttyS9", sysfs) is None


def test_udev_rules_command_prints_and_installs(tmp_path, capsys):
    assert main(["udev-rules"]) == 0
    printed = capsys.readouterr().out
    assert parse_rules(printed)
    target = tmp_path / "rules.d" / "99-curlnav.rules"
    assert main(["udev-rules", "--install", "--rules-file", str(target), "--config", str(EXAMPLE)]) == 0
    assert target.read_text() == printed  # the example's /dev/curlnav/* are not plugged in here
    assert main(["udev-rules", "--config", str(tmp_path / "missing.toml")]) == 2


def test_the_service_unit_passes_systemd_analyze_verify(tmp_path, capsys):
    cfg = tmp_path / "robot.toml"
    cfg.write_text(EXAMPLE.read_text())
    unit = tmp_path / "curlnav.service"
    assert (
        main(
            [
                "service",
                "--config",
                str(cfg),
                "--target",
                "4,-1.5",
                "--install",
                "--unit-file",
                str(unit),
                "--workdir",
                str(tmp_path),
            ]
        )
        == 0
    )
    text = unit.read_text()
    assert "--target 4,-1.5" in text and f"--config {cfg}" in text
    assert "KillSignal=SIGINT" in text and "Restart=on-failure" in text
    assert "StandardOutput=journal" in text and f"WorkingDirectory={tmp_path}" in text
    assert "Wants=dev-curlnav-uno.device dev-curlnav-lidar.device" in text
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("no systemd-analyze")
    done = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True)
    ours = [line for line in (done.stdout + done.stderr).splitlines() if unit.name in line]
    assert done.returncode == 0 and not ours, done.stdout + done.stderr
    # the check can fail: a unit systemd refuses
    broken = tmp_path / "broken.service"
    broken.write_text(text.replace("ExecStart=/", "ExecStart=nowhere/"))
    done = subprocess.run([analyze, "verify", str(broken)], capture_output=True, text=True)
    assert done.returncode != 0 or "broken.service" in done.stdout + done.stderr


def test_device_units_are_escaped_as_systemd_does():
    assert device_unit("/dev/curlnav/uno") == "dev-curlnav-uno.device"
    assert (
        device_unit("/dev/serial/by-id/usb-Arduino_Uno-if00")
        == "dev-serial-by\\x2did-usb\\x2dArduino_Uno\\x2dif00.device"
    )
    escape = shutil.which("systemd-escape")
    if escape:
        for path in ("/dev/curlnav/uno", "/dev/serial/by-id/usb-Arduino_Uno-if00"):
            done = subprocess.run([escape, "--path", "--suffix=device", path], capture_output=True, text=True)
            assert done.stdout.strip() == device_unit(path)
    unit = make_unit(EXAMPLE, (1.0, 2.0), user="root", workdir=EXAMPLE.parent, ports=["/tmp/fake/urg"])
    assert "Wants=" not in unit  # no device unit for a path outside /dev


def test_port_checks(tmp_path):
    me = User.current()
    missing = check_port("lidar", str(tmp_path / "ttyACM9"), me)
    assert missing.status == FAILED and "does not exist" in missing.message
    assert "--scan" in missing.fix
    os.symlink(tmp_path / "gone", tmp_path / "uno")
    broken = check_port("firmware", str(tmp_path / "uno"), me)
    assert broken.status == FAILED and "which does not exist (unplugged?)" in broken.message
    (tmp_path / "file").write_text("")
    regular = check_port("imu", str(tmp_path / "file"), me)
    assert regular.status == FAILED and "is a regular file, not a serial device" in regular.message
    null = check_port("uwb", "/dev/null", me)
    assert null.status == PASSED and "character device" in null.message


def _stat(mode: int, uid: int, gid: int) -> os.stat_result:
    return os.stat_result((stat.S_IFCHR | mode, 0, 0, 1, uid, gid, 0, 0, 0, 0))


def test_may_open_follows_the_mode_bits():
    dialout = 20
    dev = _stat(0o660, 0, dialout)
    assert may_open(dev, User(0, (0,), "root"))
    assert not may_open(dev, User(1000, (1000,), "robot"))
    assert may_open(dev, User(1000, (1000, dialout), "robot"))
    assert not may_open(_stat(0o640, 0, dialout), User(1000, (1000, dialout), "robot"))
    assert may_open(_stat(0o600, 1000, dialout), User(1000, (1000,), "robot"))
    assert may_open(_stat(0o666, 0, 0), User(1000, (1000,), "robot"))


def test_log_folder_checks(tmp_path, monkeypatch):
    assert check_logs(tmp_path / "logs").status == PASSED  # created by the run, in tmp_path
    assert check_logs(None).status == PASSED
    (tmp_path / "afile").write_text("")
    assert check_logs(tmp_path / "afile" / "logs").status == FAILED

    class Usage:
        def __init__(self, free: int):
            self.free = free

    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(50 * 2**20))
    low = check_logs(tmp_path)
    assert low.status == FAILED and "only 50 MiB free" in low.message
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(500 * 2**20))
    assert check_logs(tmp_path).status == WARNING


def test_hupcl_is_cleared_on_a_terminal():
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        attrs = termios.tcgetattr(slave)
        attrs[2] |= termios.HUPCL  # as a USB serial port starts: DTR dropped on close
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        assert hupcl_is_on(path) is True
        assert hupcl_off(path) is True  # it was on: this open would have reset an UNO
        assert hupcl_is_on(path) is False
        assert hupcl_off(path) is False  # already off
    finally:
        os.close(master)
        os.close(slave)
    assert hupcl_off("/nonexistent/tty") is None


def test_fake_dwm1001_node_id_and_garbage_bursts():
    with FakeDwm1001() as dwm:
        with Dwm1001(dwm.path, timeout=0.5) as d:
            assert d.node_id() == NODE_ID
            d.link.write(bytes([0xAA, 0x01, 0x00, 0x07]))  # a BNO055 read: no whole TLV request
            time.sleep(0.05)
            assert d.link.read_exact(3, "error") == bytes([0x40, 0x01, 0x01])
            assert d.link.read_exact(3, "error") == bytes([0x40, 0x01, 0x01])
            assert d.pos_get().quality == 87  # the module is not left waiting for more bytes


def test_doctor_command_refusals(capsys):
    assert main(["doctor"]) == 2
    assert "give --config" in capsys.readouterr().err
    assert main(["doctor", "--config", str(EXAMPLE), "--skip-check", "lidar"]) == 2
    err = capsys.readouterr().err
    assert "--skip-check 'lidar' is not a check" in err and "lidar.device" in err
    assert check_names()[0] == "config" and len(check_names()) == len(set(check_names()))


def test_doctor_on_the_example_config_fails_on_the_missing_ports(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["doctor", "--config", str(EXAMPLE)]) == 1
    out = capsys.readouterr().out
    assert "failed   firmware.port" in out and "/dev/curlnav/uno does not exist" in out
    assert "skipped  firmware.device" in out and "firmware.port failed" in out


def test_run_refuses_missing_ports_before_opening_anything(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = tmp_path / "robot.toml"
    config.write_text(
        "[robot]\nwheel_radius_m = 0.03\ntrack_m = 0.15\nticks_per_rev = 360\n"
        + "".join(f'[{s}]\nport = "{tmp_path}/no-{s}"\n' for s in ("lidar", "imu", "uwb", "firmware"))
        + "[guidance]\n"
    )
    assert main(["run", "--config", str(config), "--target", "2,0", "--duration", "0.3"]) == 2
    err = capsys.readouterr().err
    assert ("run: refused to start, pre-run checks failed: lidar.port, imu.port, uwb.port, firmware.port") in err
    assert f"{tmp_path}/no-firmware does not exist" in err
    assert not (tmp_path / "logs").exists()


def _state(
    reset_cause: int = 1,
    flags: int = 0,
    hupcl_was_on: bool | None = False,
    hello_cls: type = None,
    config_cls: type = None,
    **config_extra: int,
):
    from curlnav.doctor.devices import FirmwareState
    from curlnav.protocol import Calibration, Config, HelloReply, Telemetry

    hello = (hello_cls or HelloReply)(1, 1, 0, 0, 0xEF5D1D47, 15, reset_cause)
    config = (config_cls or Config)(
        20,
        300,
        0,
        0,
        0,
        330,
        1000,
        256,
        0,
        **{"max_ttl_ms": 500, "encoder_polarity": 0, "ramp_pwm_per_ms": 10, "min_edge_us": 250, **config_extra},
    )
    cal = [Calibration(b, 100 << 16, 800 << 16, 0, 0, 100) for b in range(4)]
    return FirmwareState(hello, config, None, Telemetry(0, 0, 0, 0, 0, 0, 0, 0, flags), cal, hupcl_was_on, {})


def _example():
    from curlnav.runtime.config import load_config

    return load_config(EXAMPLE)


def test_firmware_state_checks():
    from dataclasses import dataclass

    from curlnav.doctor.checks import firmware_checks
    from curlnav.protocol import HelloReply, ResetCauseFlag
    from curlnav.protocol.messages import FieldSpec

    cfg = _example()
    r = {x.name: x for x in firmware_checks(cfg, _state())}
    assert r["firmware.reset"].status == PASSED and "power_on" in r["firmware.reset"].message
    assert r["firmware.brownout"].status == "skipped"
    assert r["firmware.settings"].status == PASSED
    brown = {x.name: x for x in firmware_checks(cfg, _state(int(ResetCauseFlag.BROWN_OUT)))}
    assert brown["firmware.reset"].status == WARNING and "brown-out" in brown["firmware.reset"].message
    # the doctor's own open reset the board: the cause it reports is that reset's
    ours = {x.name: x for x in firmware_checks(cfg, _state(int(ResetCauseFlag.WATCHDOG), hupcl_was_on=True))}
    assert ours["firmware.reset"].status == PASSED
    assert "opening the port reset the board" in ours["firmware.reset"].message

    @dataclass(frozen=True)
    class HelloWithBrownOut(HelloReply):
        FIELDS = HelloReply.FIELDS + (FieldSpec("brown_out_mv", "u16", 0, 65535),)
        brown_out_mv: int = 2700

    shown = {x.name: x for x in firmware_checks(cfg, _state(hello_cls=HelloWithBrownOut))}
    assert shown["firmware.brownout"].status == PASSED
    assert "HELLO_REPLY.brown_out_mv 2700" in shown["firmware.brownout"].message
    capped = {x.name: x for x in firmware_checks(cfg, _state(max_ttl_ms=250))}
    assert capped["firmware.settings"].status == FAILED
    assert "firmware.ttl_ms 300 is above the board's max_ttl_ms 250" in capped["firmware.settings"].message


def test_scan_reports_ports_it_may_not_probe(tmp_path, capsys):
    (tmp_path / "ttyACM5").write_text("")
    assert main(["doctor", "--scan", "--scan-glob", str(tmp_path / "ttyACM*")]) == 0
    out = capsys.readouterr().out
    assert f"{tmp_path / 'ttyACM5'}: nothing identified (port: {tmp_path / 'ttyACM5'} is a regular file" in out
    assert "# port = ...   not found: is it plugged in?" in out
    assert main(["doctor", "--scan", "--scan-glob", str(tmp_path / "none*")]) == 0
    assert "no serial ports found" in capsys.readouterr().out


def test_a_tag_without_position_updates_is_a_warning():
    from curlnav.doctor.checks import check_device

    with FakeDwm1001(quality=0) as dwm:
        result, ident = check_device("uwb", dwm.path)
    assert ident is not None and ident.serial == "591A"
    assert result.status == WARNING and "reports no position (quality 0)" in result.message
