"""`curlnav imu-calibration`: waits for full calibration on a (fake) BNO055, saves the offsets in
the file `imu.calibration` reads, and saves nothing when calibration never completes."""

from __future__ import annotations

import struct
import threading

from curlnav.cli import main
from curlnav.drivers.bno055 import Calibration
from curlnav.drivers.fakes.bno import FakeBno055


def test_saves_the_offsets_once_all_four_levels_reach_3(tmp_path, capsys):
    with FakeBno055(calib_stat=0b01_11_01_00) as bno:  # sys 1, gyr 3, acc 1, mag 0
        # 9 offsets, then the accelerometer and magnetometer radii
        offsets = struct.pack("<11h", 12, -7, 25, -140, 88, 301, -2, 1, 0, 1000, 512)
        bno.regs[0x55 : 0x55 + 22] = offsets
        timer = threading.Timer(0.6, lambda: setattr(bno, "calib_stat", 0xFF))
        timer.start()
        try:
            status = main(
                ["imu-calibration", "--port", bno.path, "--save", str(tmp_path / "imu.json"), "--timeout", "10"]
            )
        finally:
            timer.cancel()
    out = capsys.readouterr().out
    assert status == 0, out
    assert "system 1, gyroscope 3, accelerometer 1, magnetometer 0" in out
    assert "system 3, gyroscope 3, accelerometer 3, magnetometer 3" in out
    assert Calibration.load(tmp_path / "imu.json").data == offsets


def test_gives_up_and_saves_nothing_when_never_calibrated(tmp_path, capsys):
    with FakeBno055(calib_stat=0) as bno:
        status = main(["imu-calibration", "--port", bno.path, "--save", str(tmp_path / "imu.json"), "--timeout", "0.5"])
    assert status == 2
    assert "not fully calibrated after 0.5 s" in capsys.readouterr().err
    assert not (tmp_path / "imu.json").exists()
