"""The runtime loop over real ptys: the real drivers against the fake URG, BNO055 and DWM1001,
and the real firmware in the virtual UNO (paced to real time, as a stand-in board).

Checked: scans drive cycles and DRIVE frames turn the emulated wheels; pulling the LIDAR's cable
stops the robot and it drives again when the cable is back; killing the UNO and starting
another: the runtime reconnects and handshakes again; a heading that stops coming stops the
robot; Ctrl-C sends STOP and closes every port, and `curlnav run` ends with exit status 130, its
log closed and its result "interrupted".

How soon each STOP comes is asserted on the wall clock only in the `twin`-marked versions (`make
test-twin`): a loaded machine would fail them, a slow one hide a late STOP. In `make test` the
same bounds are asserted on the lockstep twin's clock (tests/hil/test_twin_robot.py).
"""

from __future__ import annotations

import json
import os
import threading
import time

import pytest
from _proc import ctrl_c, running

from curlnav.drivers.fakes.bno import FakeBno055
from curlnav.drivers.fakes.dwm import FakeDwm1001
from curlnav.drivers.fakes.simlidar import sensor_pose, urg_raycaster
from curlnav.drivers.fakes.urg import FakeUrg04lx, RaycastSource
from curlnav.estimation.alignment import HeadingAlignment
from curlnav.estimation.ekf import EkfConfig
from curlnav.estimation.estimator import Estimator
from curlnav.runtime.config import config_from_dict
from curlnav.runtime.loop import Runtime
from curlnav.sim.vuno import VirtualUno
from curlnav.sim.world import World


def wait_for(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def start_uno(firmware, link_path):
    uno = VirtualUno(firmware, seed=3)
    uno.command("run-realtime 1")
    if os.path.lexists(link_path):
        os.unlink(link_path)
    os.symlink(uno.pty, link_path)  # what a udev rule gives the real board: a stable name
    return uno


@pytest.fixture
def rig(tmp_path, firmware):
    world = World(circles=[[6.0, 3.0, 0.3]])
    pose = (0.0, 0.0, 0.0)
    urg = FakeUrg04lx(RaycastSource(urg_raycaster(world), lambda t: sensor_pose(pose))).start()
    bno = FakeBno055(lambda t: 0.0).start()
    # the tag moves straight along +x at 1 m/s, so a short alignment run completes
    dwm = FakeDwm1001(lambda t: (1.0 * t, 0.0, 0.1)).start()
    link = str(tmp_path / "uno")
    unos = [start_uno(firmware, link)]
    cfg = config_from_dict(
        {
            "robot": {"wheel_radius_m": 0.035, "track_m": 0.16, "ticks_per_rev": 330},
            "lidar": {"port": urg.path},
            "imu": {"port": bno.path},
            "uwb": {"port": dwm.path},
            "firmware": {"port": link, "ttl_ms": 300},
            "guidance": {"cruise": 0.5, "stale_after_s": 0.3},
        }
    )
    yield cfg, urg, bno, dwm, unos, link
    for dev in (urg, bno, dwm):
        dev.close()
    for uno in unos:
        uno.close()


def run_in_thread(rt, **kw):
    th = threading.Thread(target=rt.run, kwargs=kw, daemon=True)
    th.start()
    return th


def events(rt, kind):
    return [e for e in list(rt.events) if e.kind == kind]


def lidar_unplug_and_firmware_restart(rig, firmware, wall_clock_bounds: bool):
    cfg, urg, bno, dwm, unos, link = rig
    rt = Runtime(cfg, target=(50.0, 0.0))  # default alignment: 2 m, so it stays aligning here
    th = run_in_thread(rt, duration_s=20)
    try:
        wait_for(lambda: rt.stats.drives >= 5, 5, "five DRIVE frames")
        assert rt.last_command.mode == "align" and not rt.last_command.stop
        wait_for(lambda: rt.firmware.telemetry_count > 20, 3, "telemetry")
        # the DRIVE frames really turn the emulated wheels
        wait_for(lambda: float(unos[0].wheels()["left_rps"]) > 0.1, 3, "the wheels to turn")

        t_unplug = time.monotonic()
        urg.unplug()
        wait_for(lambda: events(rt, "lidar_lost"), 2, "the LIDAR loss")
        stop = [e for e in events(rt, "stop") if e.detail.startswith("lidar lost")]
        assert stop, rt.events
        if wall_clock_bounds:
            assert stop[0].t - t_unplug < 0.300, f"STOP {1000 * (stop[0].t - t_unplug):.0f} ms after unplug"
        assert rt.last_command.stop
        drives = rt.stats.drives
        urg.replug()
        wait_for(lambda: events(rt, "lidar_back") and rt.stats.drives > drives + 3, 5, "driving again after replug")

        handshakes = rt.firmware.handshakes
        unos[0].close()
        unos.append(start_uno(firmware, link))
        wait_for(lambda: events(rt, "firmware_lost"), 3, "the firmware loss")
        wait_for(lambda: rt.firmware.handshakes > handshakes, 5, "the second handshake")
        drives = rt.stats.drives
        wait_for(lambda: rt.stats.drives > drives + 3, 3, "DRIVE frames to the new UNO")
        wait_for(lambda: float(unos[1].wheels()["left_rps"]) > 0.1, 3, "the new UNO's wheels")
    finally:
        rt.request_stop()
        th.join(5)
    assert not th.is_alive()
    assert rt.last_command.stop and events(rt, "end")
    timing = rt.stats.summary()
    assert timing["total"]["n"] >= 10
    if wall_clock_bounds:
        assert timing["total"]["median_ms"] < 100
    assert rt.lidar.stats.scans > 10


def test_lidar_unplug_stops_and_firmware_restart_reconnects(rig, firmware):
    lidar_unplug_and_firmware_restart(rig, firmware, wall_clock_bounds=False)


@pytest.mark.twin
def test_lidar_unplug_stops_within_300ms_and_firmware_restart_reconnects(rig, firmware):
    lidar_unplug_and_firmware_restart(rig, firmware, wall_clock_bounds=True)


def stale_heading_and_ctrl_c(rig, wall_clock_bounds: bool):
    cfg, urg, bno, dwm, unos, link = rig
    geometry_est = Estimator(
        Runtime(cfg, (0, 0)).geometry, EkfConfig(max_heading_age_s=0.3), alignment=HeadingAlignment(min_distance_m=0.3)
    )
    rt = Runtime(cfg, target=(50.0, 0.0), estimator=geometry_est)
    interrupt = threading.Event()

    def until():
        if interrupt.is_set():
            raise KeyboardInterrupt
        return False

    th = run_in_thread(rt, duration_s=20, until=until)
    try:
        wait_for(lambda: rt.last_estimate is not None and rt.last_estimate.usable, 5, "the estimator to align")
        wait_for(lambda: rt.last_command and rt.last_command.mode in ("sparse", "dense"), 2, "the guidance to steer")
        assert not rt.last_command.stop
        t_silent = time.monotonic()
        bno.silent = True
        wait_for(lambda: any("IMU" in e.detail for e in events(rt, "stop")), 3, "a stale-heading STOP")
        stop = [e for e in events(rt, "stop") if "IMU" in e.detail][0]
        # stale after 0.3 s without a heading; the STOP goes out with the next scan
        if wall_clock_bounds:
            assert stop.t - t_silent < 0.3 + 0.3, f"{stop.t - t_silent:.3f} s"
        bno.silent = False
        wait_for(lambda: not rt.last_command.stop, 3, "driving again with headings back")
        interrupt.set()
        th.join(5)
    finally:
        rt.request_stop()
        th.join(5)
    assert rt.outcome == "interrupted"
    assert rt.last_command.stop and rt.last_command.reason == "interrupted"
    assert not rt.lidar.link.is_open and not rt.imu.link.is_open and not rt.uwb.link.is_open
    assert not rt.firmware.connected


def test_stale_heading_stops_and_ctrl_c_stops_then_closes(rig):
    stale_heading_and_ctrl_c(rig, wall_clock_bounds=False)


@pytest.mark.twin
def test_stale_heading_stops_within_600ms_and_ctrl_c_stops_then_closes(rig):
    stale_heading_and_ctrl_c(rig, wall_clock_bounds=True)


def robot_toml(tmp_path, urg, bno, dwm, link):
    toml = tmp_path / "robot.toml"
    toml.write_text(f"""
[robot]
wheel_radius_m = 0.035
track_m = 0.16
ticks_per_rev = 330
[lidar]
port = "{urg.path}"
[imu]
port = "{bno.path}"
[uwb]
port = "{dwm.path}"
[firmware]
port = "{link}"
[guidance]
cruise = 0.5
""")
    return toml


def test_ctrl_c_in_curlnav_run_ends_like_everywhere_else(rig, tmp_path):
    """Ctrl-C in `curlnav run`: STOP sent, the MCAP log closed and readable, the result says
    "interrupted", the runtime's log file is there, exit status 130."""
    from curlnav.runtime.log import read_log

    cfg, urg, bno, dwm, unos, link = rig
    log = tmp_path / "run.mcap"
    argv = ["run", "--config", str(robot_toml(tmp_path, urg, bno, dwm, link)), "--target", "50,0"]
    with running([*argv, "--log", str(log), "--skip-check", "firmware.calibration"]) as proc:
        wait_for(lambda: urg.scans_sent > 15, 20, "the runtime to read scans")
        # in the loop: driving (every device opened and set up)
        wait_for(lambda: float(unos[0].wheels()["left_rps"]) > 0.1, 20, "the wheels to turn")
        stdout, stderr = ctrl_c(proc, timeout=30)
    assert "interrupted:" in stdout and "end: interrupted" in stdout
    result = json.loads(log.with_suffix(".result.json").read_text())
    assert result["outcome"] == "interrupted" and result["cycles"] > 5
    assert result["events"][-1][1:] == ["end", "interrupted"]
    meta, topics = read_log(log)
    assert not meta.get("truncated")
    last = topics["/command"][-1][1]
    assert last["stop"] and last["reason"] == "interrupted"
    assert "end: interrupted" in log.with_suffix(".log").read_text()


def test_curlnav_run_drives_the_stand_in_robot_and_logs(rig, tmp_path, capsys):
    from curlnav.cli import main
    from curlnav.runtime.log import read_log

    cfg, urg, bno, dwm, unos, link = rig
    toml = robot_toml(tmp_path, urg, bno, dwm, link)
    log = tmp_path / "run.mcap"
    # the stand-in board is uncalibrated: the pre-run check that refuses that is skipped
    assert (
        main(
            [
                "run",
                "--config",
                str(toml),
                "--target",
                "50,0",
                "--duration",
                "1.5",
                "--log",
                str(log),
                "--skip-check",
                "firmware.calibration",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "skipped on request (--skip-check): firmware.calibration" in out
    assert "duration:" in out and "end: duration" in out
    cycles = int(out.split("duration: ")[1].split()[0])
    assert cycles >= 8
    meta, topics = read_log(log)
    assert meta["target"] == [50.0, 0.0] and len(topics["/scan"]) == cycles
    assert topics["/telemetry"] and topics["/command"][-1][1]["stop"]


def test_start_gives_the_board_its_settings_and_calibration_file(rig, tmp_path):
    from dataclasses import replace

    from curlnav.calibration.files import load_file, write_messages
    from curlnav.calibration.sweep import read_calibration
    from curlnav.runtime.request_link import RequestLink
    from curlnav.sim.vuno import plant_calibration

    cfg, urg, bno, dwm, unos, link = rig
    _, messages = plant_calibration(unos[0].params())
    path = write_messages(tmp_path / "motors.toml", messages, "test")
    cfg = replace(cfg, firmware=replace(cfg.firmware, calibration=str(path), telemetry_period_ms=40))
    rt = Runtime(cfg, target=(50.0, 0.0))
    rt.firmware.connect()
    try:
        rt._setup_firmware()
        configured = events(rt, "firmware_configured")
        assert configured and "motor calibration" in configured[0].detail
        assert "telemetry every 40 ms" in configured[0].detail
        held = read_calibration(RequestLink(rt.firmware))
        assert [(c.branch, c.c0, c.c1, c.deadband_pwm) for c in held] == [
            (m.branch, m.c0, m.c1, m.deadband_pwm) for m in load_file(path)
        ]
        # a second start finds the board as configured and changes nothing
        rt._setup_firmware()
        assert len(events(rt, "firmware_configured")) == 1
    finally:
        rt.firmware.close()
