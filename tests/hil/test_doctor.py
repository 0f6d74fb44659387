"""`curlnav doctor` and the pre-run checks of `curlnav run` against the robot's stand-ins: the
fake URG-04LX, BNO055 and DWM1001 on real ptys and the real firmware in the virtual UNO, paced
to real time, exactly as the twin wires them.

Checked: every check passes on a calibrated board (text and --json, exit status 0); each
failure fails with its own message: a device on another's port (named by what does answer
there), a port this user may not open (the group to join named), a protocol version the
firmware does not speak, a board on the factory default calibration, a configuration that
cannot be read. `--scan` finds every fake behind ttyACM*/ttyUSB*-style names and prints the
lines to paste. `curlnav run` with a failing check refuses to start, says which check and why,
and never drives: the board still waits for its first command with its settings untouched;
`--skip-check` lets it start and is kept in the run's log.
"""

from __future__ import annotations

import grp
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from curlnav.calibration.files import write_messages
from curlnav.calibration.sweep import request, upload
from curlnav.cli import main
from curlnav.doctor.checks import FAILED, PASSED, SKIPPED, WARNING, User, prerun_checks, run_checks
from curlnav.drivers.fakes.bno import FakeBno055
from curlnav.drivers.fakes.dwm import FakeDwm1001
from curlnav.drivers.fakes.urg import FakeUrg04lx
from curlnav.drivers.urglog import N_STEPS
from curlnav.protocol import Ack, SetConfig, StatusFlag
from curlnav.runtime.config import load_config
from curlnav.runtime.monitor import MonitorPort
from curlnav.sim.vuno import FirmwareLink, VirtualUno, plant_calibration

TTL_MS, TELEMETRY_MS = 300, 20


def _start_uno(firmware, calibrate: bool, tmp_path: Path) -> tuple[VirtualUno, Path | None]:
    """The firmware in the virtual UNO; `calibrate`: the motor model's exact calibration and
    the configured settings saved to its EEPROM first (in lockstep), as `curlnav calibrate`
    leaves a board. Then paced to real time for the host's own port."""
    uno = VirtualUno(firmware, seed=3)
    cal_file = None
    try:
        link = FirmwareLink(uno)
        link.step(20)
        link.hello()
        if calibrate:
            _, calibration = plant_calibration(uno.params())
            have = link.config()
            fields = {f.name: getattr(have, f.name) for f in SetConfig.FIELDS}
            fields.update(default_ttl_ms=TTL_MS, telemetry_period_ms=TELEMETRY_MS)
            request(link, SetConfig(**fields), Ack)
            upload(link, calibration, save=True)
            cal_file = write_messages(
                tmp_path / "motor-calibration.toml", calibration, "the virtual UNO's motor model (exact)"
            )
        uno.command("run-realtime 1")
    except BaseException:
        uno.close()
        raise
    return uno, cal_file


class Robot:
    """The four devices and a robot.toml naming their ports."""

    def __init__(self, firmware, tmp_path: Path, calibrate: bool = True):
        self.tmp = tmp_path
        self.urg = FakeUrg04lx(lambda i, t: np.full(N_STEPS, 1500, dtype=np.int32)).start()
        self.bno = FakeBno055(lambda t: 90.0).start()
        self.dwm = FakeDwm1001(lambda t: (1.0, 2.0, 0.1)).start()
        self.uno, self.cal_file = _start_uno(firmware, calibrate, tmp_path)
        self.ports = {"lidar": self.urg.path, "imu": self.bno.path, "uwb": self.dwm.path, "firmware": self.uno.pty}

    def config(self, name: str = "robot.toml", calibration: bool = True, **ports: str) -> Path:
        p = dict(self.ports, **ports)
        cal = f'calibration = "{self.cal_file}"\n' if calibration and self.cal_file else ""
        text = f"""
[robot]
wheel_radius_m = 0.035
track_m = 0.16
ticks_per_rev = 330
[lidar]
port = "{p["lidar"]}"
[imu]
port = "{p["imu"]}"
[uwb]
port = "{p["uwb"]}"
[firmware]
port = "{p["firmware"]}"
ttl_ms = {TTL_MS}
telemetry_period_ms = {TELEMETRY_MS}
{cal}[guidance]
"""
        path = self.tmp / name
        path.write_text(text)
        return path

    def board(self) -> MonitorPort:
        port = MonitorPort(self.uno.pty)
        port.connect()
        return port

    def close(self) -> None:
        for dev in (self.urg, self.bno, self.dwm):
            dev.close()
        self.uno.close()


@pytest.fixture
def robot(firmware, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the run's default logs/ folder
    r = Robot(firmware, tmp_path)
    yield r
    r.close()


def by_name(results) -> dict:
    return {r.name: r for r in results}


def test_every_check_passes_on_the_calibrated_robot(robot, capsys):
    cfg = robot.config()
    assert main(["doctor", "--config", str(cfg)]) == 0
    out = capsys.readouterr().out
    lines = {
        line.split()[1]: line
        for line in out.splitlines()
        if line.split()[:1] in ([PASSED], [WARNING], [FAILED], [SKIPPED])
    }
    for name in (
        "config",
        "lidar.port",
        "imu.port",
        "uwb.port",
        "firmware.port",
        "lidar.device",
        "imu.device",
        "uwb.device",
        "firmware.device",
        "firmware.calibration",
        "firmware.eeprom",
        "firmware.settings",
        "firmware.reset",
        "imu.calibration",
        "logs",
    ):
        assert lines[name].startswith("passed"), out
    assert lines["firmware.brownout"].startswith("skipped") or lines["firmware.brownout"].startswith("passed"), out
    assert "URG-04LX" in lines["lidar.device"] and "serial H0000001" in lines["lidar.device"]
    assert "chip id 0xa0" in lines["imu.device"]
    assert "tag 591A" in lines["uwb.device"] and "quality 87" in lines["uwb.device"]
    assert "build 0x" in lines["firmware.device"] and "protocol 1" in lines["firmware.device"]
    assert "ready to run" in out
    # the same as JSON, for tools
    assert main(["doctor", "--config", str(cfg), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is True
    statuses = {c["name"]: c["status"] for c in doc["checks"]}
    assert FAILED not in statuses.values() and WARNING not in statuses.values(), statuses
    assert doc["checks"][0]["name"] == "config"


def test_a_device_on_another_devices_port_is_named(robot, capsys):
    cfg = robot.config(lidar=robot.bno.path, imu=robot.urg.path)
    assert main(["doctor", "--config", str(cfg)]) == 1
    r = by_name(run_checks(cfg))
    assert r["lidar.device"].status == FAILED
    assert "is the BNO055 IMU" in r["lidar.device"].message
    assert "not the Hokuyo URG-04LX LIDAR" in r["lidar.device"].message
    assert "imu.port" in r["lidar.device"].fix
    assert r["imu.device"].status == FAILED and "is the Hokuyo URG-04LX" in r["imu.device"].message
    # the UNO's port given a sensor: the firmware check names the sensor
    cfg2 = robot.config("swapped-uno.toml", firmware=robot.dwm.path, uwb=robot.uno.pty)
    r2 = by_name(run_checks(cfg2))
    assert r2["firmware.device"].status == FAILED
    assert "is the DWM1001 UWB tag" in r2["firmware.device"].message
    assert r2["uwb.device"].status == FAILED and "curlnav firmware" in r2["uwb.device"].message
    assert r2["firmware.calibration"].status == SKIPPED


def test_a_port_this_user_may_not_open(robot):
    """Run as root, the tests check a non-root user's permissions on a device the way a
    Jetson's ttyUSB0 is set up: root:dialout, crw-rw----, the user not in dialout."""
    dev = os.path.realpath(robot.bno.path)
    dialout = grp.getgrnam("dialout").gr_gid
    if os.geteuid() == 0:
        os.chown(dev, 0, dialout)
    os.chmod(dev, 0o660)
    user = User(uid=4321, gids=(4321,), name="robot")
    r = by_name(prerun_checks(load_config(robot.config()), user=user))
    assert r["imu.port"].status == FAILED
    assert "robot may not open it" in r["imu.port"].message
    if os.geteuid() == 0:
        assert "root:dialout crw-rw----" in r["imu.port"].message
        assert "add robot to the 'dialout' group (sudo usermod -aG dialout robot)" in r["imu.port"].fix
    assert r["imu.device"].status == SKIPPED and r["imu.device"].message == "imu.port failed"
    # the same user in dialout may open it; the real check (this process) passes too
    member = User(uid=4321, gids=(4321, dialout), name="robot")
    assert (
        by_name(prerun_checks(load_config(robot.config()), user=member, skip=("firmware.device",)))["imu.port"].status
        == PASSED
    )


def test_a_protocol_version_the_firmware_does_not_speak(robot, monkeypatch):
    """A host one protocol version ahead of the flashed firmware (an upgrade without
    re-flashing): the real firmware refuses its HELLO with NACK(unsupported_version)."""
    import curlnav.runtime.firmware_port as port

    monkeypatch.setattr(port, "PROTOCOL_VERSION", port.PROTOCOL_VERSION + 1)
    r = by_name(run_checks(robot.config()))
    fw = r["firmware.device"]
    assert fw.status == FAILED
    assert f"does not speak protocol {port.PROTOCOL_VERSION}" in fw.message
    assert "unsupported_version" in fw.message
    assert "flash the firmware of this release" in fw.fix
    assert r["firmware.calibration"].status == SKIPPED
    assert r["lidar.device"].status == PASSED


def test_a_board_on_the_factory_default_calibration(firmware, tmp_path):
    fresh = Robot(firmware, tmp_path, calibrate=False)  # a new board: nothing in EEPROM
    try:
        r = by_name(run_checks(fresh.config(calibration=False)))
        cal = r["firmware.calibration"]
        assert cal.status == FAILED
        assert "factory default calibration" in cal.message
        assert f"curlnav calibrate --port {fresh.uno.pty}" in cal.fix
        assert r["firmware.eeprom"].status == WARNING  # no configuration record either
        assert r["firmware.settings"].status == WARNING  # the defaults (200 ms), not 300 ms
        assert "200 ms" in r["firmware.settings"].message
        assert r["firmware.device"].status == PASSED
    finally:
        fresh.close()


def test_a_configuration_that_cannot_be_read(robot, capsys):
    bad = robot.tmp / "bad.toml"
    bad.write_text("[robot\nwheel_radius_m = 0.035\n")
    assert main(["doctor", "--config", str(bad)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("failed   config")
    assert "not valid TOML" in out
    r = run_checks(bad)
    assert r[0].status == FAILED and all(x.status == SKIPPED for x in r[1:])
    binary = robot.tmp / "binary.toml"
    binary.write_bytes(b"[robot]\nwheel_radius_m = \xff\n")
    assert "not UTF-8 text (byte 25)" in by_name(run_checks(binary))["config"].message
    missing = by_name(run_checks(robot.tmp / "nowhere.toml"))["config"]
    assert missing.status == FAILED and "cannot read" in missing.message
    typo = robot.tmp / "typo.toml"
    typo.write_text(robot.config().read_text().replace("ttl_ms = 300", "ttl_ms = 5"))
    assert "firmware.ttl_ms: must be in 50..2000" in by_name(run_checks(typo))["config"].message


def test_scan_finds_every_fake(robot, tmp_path, capsys):
    dev = tmp_path / "dev"
    dev.mkdir()
    links = {"ttyACM0": robot.uno.pty, "ttyACM1": robot.urg.path, "ttyACM2": robot.dwm.path, "ttyUSB0": robot.bno.path}
    for name, target in links.items():
        os.symlink(target, dev / name)
    assert main(["doctor", "--scan", "--scan-glob", str(dev / "ttyACM*"), "--scan-glob", str(dev / "ttyUSB*")]) == 0
    out = capsys.readouterr().out
    paste = out[out.index("[lidar]") :]
    assert f'[lidar]\nport = "{dev / "ttyACM1"}"   # URG-04LX, H0000001' in paste
    assert f'[imu]\nport = "{dev / "ttyUSB0"}"   # BNO055' in paste
    assert f'[uwb]\nport = "{dev / "ttyACM2"}"   # DWM1001, 591A' in paste
    assert f'[firmware]\nport = "{dev / "ttyACM0"}"   # UNO' in paste
    assert main(["doctor", "--scan", "--json", "--scan-glob", str(dev / "tty*")]) == 0
    ports = {p["port"]: p["role"] for p in json.loads(capsys.readouterr().out)["ports"]}
    assert ports == {
        str(dev / "ttyACM0"): "firmware",
        str(dev / "ttyACM1"): "lidar",
        str(dev / "ttyACM2"): "uwb",
        str(dev / "ttyUSB0"): "imu",
    }


def test_run_refuses_to_start_and_never_drives(robot, capsys):
    cfg = robot.config(lidar=robot.bno.path, imu=robot.urg.path)
    text = cfg.read_text().replace(f"ttl_ms = {TTL_MS}", "ttl_ms = 250")
    cfg.write_text(text)
    assert main(["run", "--config", str(cfg), "--target", "3,0", "--duration", "2"]) == 2
    err = capsys.readouterr().err
    assert "run: refused to start, pre-run checks failed: lidar.device, imu.device" in err
    assert "is the BNO055 IMU" in err
    assert "the motors' port was not opened for driving" in err
    assert not (robot.tmp / "logs").exists()  # no run was recorded
    board = robot.board()
    try:
        deadline = time.monotonic() + 2.0
        while board.telemetry is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert board.telemetry is not None
        assert board.telemetry.flags & StatusFlag.WAITING_FIRST_COMMAND  # no DRIVE, no STOP
        assert board.telemetry.command_seq == 0
        assert board.config is not None and board.config.default_ttl_ms == TTL_MS  # no SET_CONFIG
    finally:
        board.close()
    assert robot.uno.wheels()["left_rps"] == 0.0


def test_skip_check_starts_the_run_and_is_logged(robot, capsys):
    from mcap.reader import make_reader

    cfg = robot.config()
    log = robot.tmp / "run.mcap"
    # the IMU port check is skipped on request: the run starts, drives its alignment for
    # 1 s, stops, and its log says what was skipped
    assert (
        main(
            [
                "run",
                "--config",
                str(cfg),
                "--target",
                "3,0",
                "--duration",
                "1",
                "--log",
                str(log),
                "--skip-check",
                "imu.port",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "skipped on request (--skip-check): imu.port" in out
    with open(log, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(meta["curlnav.checks"]["skipped"]) == ["imu.port"]
    results = {c["name"]: c["status"] for c in json.loads(meta["curlnav.checks"]["results"])}
    assert results["imu.port"] == SKIPPED and results["lidar.device"] == PASSED
    assert main(["run", "--config", str(cfg), "--target", "3,0", "--skip-check", "nope"]) == 2
    assert "--skip-check 'nope' is not a check" in capsys.readouterr().err
