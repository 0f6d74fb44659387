"""BNO055 driver against the fake BNO055 over a real pty: register protocol, retries, calibration."""

from __future__ import annotations

import json

import pytest

from curlnav.drivers import DeviceDisconnected, DeviceStatusError, DeviceTimeout, ProtocolError
from curlnav.drivers import bno055 as b
from curlnav.drivers.bno055 import Bno055, Calibration, CalibrationStatus
from curlnav.drivers.fakes.bno import FakeBno055
from curlnav.drivers.fakes.clock import WaitClock, time_to_give_up

pytestmark = pytest.mark.timeout(20)
UPTIME_S = 86400.0 * 5 + 17.25  # the driver's clock at a robot's uptime, not at 0


@pytest.fixture
def fake():
    with FakeBno055(heading_fn=lambda t: 123.4375, calib_stat=0b11_11_10_01) as dev:
        yield dev


@pytest.fixture
def imu(fake):
    with Bno055(fake.path, timeout=0.1) as drv:
        yield drv


def test_open_checks_the_chip_and_enters_ndof(imu, fake):
    assert fake.requests[0] == bytes([0xAA, 0x01, 0x00, 0x01])  # read CHIP_ID
    assert bytes([0xAA, 0x00, 0x07, 0x01, 0x00]) in fake.requests  # page 0
    assert fake.requests[-1] == bytes([0xAA, 0x00, 0x3D, 0x01, 0x0C])  # OPR_MODE = NDOF
    assert fake.mode == b.MODE_NDOF and imu.mode == b.MODE_NDOF


def test_heading_from_euler_and_quaternion_agree(imu):
    o = imu.orientation()
    assert o.heading_deg == pytest.approx(123.4375)  # 1975 / 16, exact in 1/16 degree
    assert o.roll_deg == 0 and o.pitch_deg == 0
    assert b.quaternion_heading_deg(*imu.quaternion()) == pytest.approx(123.4375, abs=0.01)


def test_calibration_status_bits(imu):
    status = imu.calibration_status()
    assert status == CalibrationStatus(sys=3, gyr=3, acc=2, mag=1)
    assert not status.fully_calibrated
    assert CalibrationStatus.from_byte(0xFF).fully_calibrated


def test_calibration_is_saved_and_restored(imu, fake, tmp_path):
    offsets = bytes(range(1, 19)) + (1000).to_bytes(2, "little") + (700).to_bytes(2, "little")
    imu.write_calibration(Calibration(offsets))
    assert bytes(fake.regs[0x55:0x6B]) == offsets
    assert fake.mode == b.MODE_NDOF  # fusion resumes after the CONFIG-mode write
    path = tmp_path / "bno055.json"
    imu.read_calibration().save(path)
    doc = json.loads(path.read_text())
    assert doc["acc_radius"] == 1000 and doc["mag_radius"] == 700
    fake.replug()  # power cycle: the chip forgets its offsets
    assert bytes(fake.regs[0x55:0x61]) == bytes(12)
    imu.reconnect()
    imu.write_calibration(Calibration.load(path))
    assert bytes(fake.regs[0x55:0x6B]) == offsets


def test_offsets_cannot_be_written_outside_config_mode(imu):
    with pytest.raises(DeviceStatusError, match="REGMAP_WRITE_DISABLED") as err:
        imu.write(b.OFFSETS, bytes(22))
    assert err.value.code == b.REGMAP_WRITE_DISABLED


@pytest.mark.parametrize(
    "content,problem",
    [
        ("not json", "cannot read"),
        ('{"device": "MPU6050", "offsets_hex": ""}', "not a BNO055 calibration"),
        ('{"device": "BNO055", "offsets_hex": "00ff"}', "holds 2 bytes"),
        ('{"device": "BNO055", "offsets_hex": "' + "00" * 22 + '"}', "never completed"),
    ],
)
def test_bad_calibration_files_are_refused_with_the_reason(tmp_path, content, problem):
    path = tmp_path / "cal.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=problem) as err:
        Calibration.load(path)
    assert str(path) in str(err.value)


def test_motion_reads_rates_acceleration_and_orientation_in_one_transfer(imu, fake):
    fake.motion_fn = lambda t: ((0.01, -0.02, 0.5), (0.37, -1.25, 9.80665))
    before = len(fake.requests)
    m = imu.motion()
    assert fake.requests[before:] == [bytes([0xAA, 0x01, b.ACC_DATA, 32])]  # 0x08 .. 0x27 at once
    assert m.heading_deg == pytest.approx(123.4375)
    assert m.accel_mps2 == pytest.approx((0.37, -1.25, 9.81))  # 1/100 m/s^2
    assert m.gyro_dps == pytest.approx((0.5625, -1.125, 28.625))  # 1/16 degree/s of 0.01, -0.02, 0.5 rad/s
    w, x, y, z = m.quaternion
    assert b.quaternion_heading_deg(w, x, y, z) == pytest.approx(123.4375, abs=0.01)
    fake.inject("truncated")  # a short reply is retried like any other read
    assert imu.motion().accel_mps2 == m.accel_mps2 and imu.retried == 1


def test_motion_outside_fusion_has_no_orientation(imu, fake):
    imu.set_mode(b.MODE_CONFIG)
    m = imu.motion()
    assert m.quaternion is None and m.gyro_dps == (0.0, 0.0, 0.0)


def test_transfer_lengths_are_limited_to_128(imu, fake):
    with pytest.raises(ValueError, match="1..128"):
        imu.read(0x00, 129)
    assert len(imu.read_block(0x00, 0x80)) == 128


@pytest.mark.parametrize("fault", ["bus_over_run", "read_fail", "truncated", "bad_header"])
def test_transient_read_faults_are_retried(imu, fake, fault):
    fake.inject(fault)
    assert imu.heading_deg() == pytest.approx(123.4375)
    assert imu.retried == 1


@pytest.mark.parametrize(
    "fault,error,text",
    [
        ("bus_over_run", DeviceStatusError, "BUS_OVER_RUN_ERROR"),
        ("read_fail", DeviceStatusError, "READ_FAIL"),
        ("truncated", DeviceTimeout, "got 3 of 6 bytes"),
        ("bad_header", ProtocolError, "starts with 0x5a"),
    ],
)
def test_persistent_faults_give_a_clear_error(imu, fake, fault, error, text):
    fake.inject(fault, count=10)
    with pytest.raises(error, match=text) as err:
        imu.orientation()
    assert "after 4 attempts" in str(err.value)


def test_write_fail_is_retried_then_reported(imu, fake):
    fake.inject("write_fail")
    imu.write(0x3B, b"\x80")
    fake.inject("write_fail", count=10)
    with pytest.raises(DeviceStatusError, match="WRITE_FAIL"):
        imu.write(0x3B, b"\x80")


def test_invalid_address_is_not_retried(imu, fake):
    before = len(fake.requests)
    with pytest.raises(DeviceStatusError, match="REGMAP_INVALID_ADDRESS"):
        imu.read(0x7F, 4)
    assert len(fake.requests) == before + 1


def test_wrong_chip_is_refused(fake):
    fake.inject("wrong_chip_id")
    with pytest.raises(ProtocolError, match="chip id is 0x55"):
        Bno055(fake.path).open()


def test_fake_answers_an_incomplete_command_with_a_character_timeout(imu):
    imu.link.write(bytes([0xAA, 0x01]))
    assert imu.link.read_exact(2, "timeout status", timeout=0.5) == bytes([0xEE, b.RECEIVE_CHARACTER_TIMEOUT])


def test_silence_is_a_timeout_after_every_attempt_and_no_later(fake):
    """On the driver's own clock (waits counted as asked, not as a loaded machine serves them):
    each of the 4 attempts waits its 0.1 s for a reply and 5 ms for a late one to drain, then
    the driver gives up. The wall-clock version is in tests/hil/test_wall_clock_bounds.py."""
    timer = WaitClock(start=UPTIME_S)
    with Bno055(fake.path, timeout=0.1, timer=timer) as imu:
        assert imu.heading_deg() == pytest.approx(123.4375)
        elapsed = time_to_give_up(fake, imu.heading_deg, timer.now, match="after 4 attempts")
    assert 4 * 0.1 - 1e-6 <= elapsed <= 4 * (0.1 + 0.005) + 1e-9, elapsed


def test_unplug_is_an_error_then_a_reconnect(imu, fake):
    fake.unplug()
    with pytest.raises(DeviceDisconnected):
        imu.heading_deg()
    fake.replug()
    imu.reconnect()
    assert fake.mode == b.MODE_NDOF
    assert imu.heading_deg() == pytest.approx(123.4375)


def test_a_reading_is_stamped_when_it_was_asked_for_not_when_the_reply_came(fake):
    """The chip answers from its registers as the request arrives; a reply that takes 40 ms (a
    busy host, a slow port) must not make the reading 40 ms younger than it is (a robot turning
    at 2 rad/s turns 4.6 degrees in that time)."""
    now = [UPTIME_S]

    def clock() -> float:
        return now[0]

    def heading(t: float) -> float:  # sampled as the request arrives; the reply then takes 40 ms
        now[0] += 0.040
        return 90.0

    fake.heading_fn = heading
    with Bno055(fake.path, timeout=0.2, clock=clock) as imu:
        asked = now[0]
        m = imu.motion()
        assert now[0] == pytest.approx(asked + 0.040)  # the reply came 40 ms after the request
        assert m.host_time == asked
        asked = now[0]
        assert imu.orientation().host_time == asked
