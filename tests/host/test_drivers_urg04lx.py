"""URG-04LX driver against the fake URG over a real pty: SCIP 2.0 bytes, every fault, the real log."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from curlnav.drivers import ChecksumError, DeviceDisconnected, DeviceStatusError, DeviceTimeout, DriverError
from curlnav.drivers import urg04lx as scip
from curlnav.drivers.fakes.clock import WaitClock, time_to_give_up
from curlnav.drivers.fakes.urg import N_STEPS, FakeUrg04lx, LogReplay, RaycastSource
from curlnav.drivers.urg04lx import Urg04lx

pytestmark = pytest.mark.timeout(20)
UPTIME_S = 86400.0 * 5 + 17.25  # the driver's clock at a robot's uptime, not at 0

LOG = Path(__file__).resolve().parents[3] / "shared" / "data" / "urg04lx-mines" / "exp1.dat"


@pytest.fixture(scope="module")
def log():
    if not LOG.exists():
        pytest.skip(f"real URG log not found at {LOG}")
    return LogReplay(LOG)


@pytest.fixture
def fake(log):
    with FakeUrg04lx(log, scan_period=0.01) as dev:
        yield dev


@pytest.fixture
def urg(fake):
    with Urg04lx(fake.path, timeout=0.5) as drv:
        yield drv


# -- encoding, against the examples of the SCIP 2.0 specification ------------------------------------
@pytest.mark.parametrize(
    "line,expected",
    [
        (b"00", "P"),
        (b"99", "b"),
        (b"0E", "e"),
        (b"DMIN:20", "4"),
        (b"DMAX:5600", "_"),
        (b"AMIN:44", "7"),
        (b"AMAX:725", "o"),
        (b"SCAN:600", "e"),
    ],
)
def test_checksum_matches_the_specification_examples(line, expected):
    assert chr(scip.checksum(line)) == expected


def test_decoding_matches_the_specification_examples():
    # The specification's examples: "CB" -> 1234, "1Dh" -> 5432, "m2@0" -> 16000000.
    assert scip.decode(b"CB") == 1234
    assert scip.decode(b"1Dh") == 5432
    assert scip.decode(b"m2@0") == 16000000
    assert scip.encode(1234, 2) == b"CB"
    with pytest.raises(ValueError, match="0x2f"):
        scip.decode(b"/")


@given(st.lists(st.integers(0, (1 << 18) - 1), min_size=1, max_size=800), st.sampled_from([2, 3]))
def test_range_encoding_round_trips(values, width):
    values = [v % (1 << (6 * width)) for v in values]
    assert scip.decode_ranges(scip.encode_ranges(values, width), width).tolist() == values


def test_data_lines_are_64_bytes_plus_checksum():
    payload = scip.encode_ranges(np.arange(N_STEPS) + 100, 3)
    lines = scip.data_lines(payload).split(b"\n")[:-1]
    assert len(payload) == 2046 and len(lines) == 32
    assert all(len(line) == 65 for line in lines[:-1]) and len(lines[-1]) == 2046 - 31 * 64 + 1
    assert all(line[-1] == scip.checksum(line[:-1]) for line in lines)


# -- start-up and streaming ------------------------------------------------------------------------
def test_startup_reads_version_specs_and_state(urg, fake):
    assert urg.version["PROT"] == "SCIP 2.0"
    assert urg.params["AMIN"] == "44" and urg.params["AMAX"] == "725"
    assert urg.state["LASR"] == "OFF"
    assert fake.commands[:4] == [b"SCIP2.0", b"VV", b"PP", b"II"]


def test_startup_accepts_a_sensor_already_in_scip2(log):
    with FakeUrg04lx(log, scip2_at_power_on=True) as fake, Urg04lx(fake.path, timeout=0.5) as urg:
        assert urg.params["DMAX"] == "5600"


def test_streamed_scans_are_the_logged_scans_exactly(urg, fake, log):
    urg.start()
    assert fake.commands[-1] == b"MD0044072501000"
    scans = [urg.read_scan() for _ in range(5)]
    for scan in scans:
        assert len(scan.ranges_mm) == N_STEPS
        np.testing.assert_array_equal(scan.ranges_mm, log.ranges_mm[scan.seq - 1])
    assert [s.seq for s in scans] == [1, 2, 3, 4, 5]
    assert all(b.sensor_time >= a.sensor_time for a, b in zip(scans, scans[1:]))
    angles = scans[0].angles
    assert angles[0] == pytest.approx(np.radians(-119.53), abs=1e-3)
    assert angles[-1] == pytest.approx(np.radians(119.88), abs=1e-3)
    urg.stop()
    assert fake._stream is None and not fake.laser


def test_clustered_scan_reports_the_smallest_valid_range(log, fake):
    with Urg04lx(fake.path, timeout=0.5, cluster=3) as urg:
        urg.start()
        scan = urg.read_scan()
    row = log.ranges_mm[scan.seq - 1]
    raw = np.concatenate([row, row[-1:], row[-1:]]).reshape(-1, 3)  # 682 steps: the last cluster is padded
    expected = [min((v for v in row if v >= 20), default=max(row)) for row in raw]
    assert scan.ranges_mm.tolist() == expected and len(expected) == 228


def test_two_character_encoding_caps_at_4095(log, fake):
    with Urg04lx(fake.path, timeout=0.5, encoding=2) as urg:
        urg.start()
        scan = urg.read_scan()
    assert b"MS0044072501000" in fake.commands
    np.testing.assert_array_equal(scan.ranges_mm, np.minimum(log.ranges_mm[scan.seq - 1], 4095))


def test_one_shot_needs_the_laser_on(urg, fake):
    with pytest.raises(DeviceStatusError, match="status 10 .laser is off") as err:
        urg.get_scan()
    assert err.value.code == "10"
    urg.laser_on()
    urg.laser_on()  # status 02 (already on) is not an error
    assert len(urg.get_scan().ranges_mm) == N_STEPS


def test_raycast_source_serves_any_pose_to_ranges_callable(tmp_path):
    poses = []

    def ranges(pose):
        poses.append(pose)
        return np.where(np.arange(N_STEPS) % 2 == 0, 1.234, np.inf)

    source = RaycastSource(ranges, pose_fn=lambda t: (0.0, 0.0, t))
    with FakeUrg04lx(source, scan_period=0.01) as fake, Urg04lx(fake.path, timeout=0.5) as urg:
        urg.start()
        scan = urg.read_scan()
    assert scan.ranges_mm[0] == 1234 and scan.ranges_mm[1] == 0 and poses


def test_timestamp_is_unwrapped_across_the_24_bit_wrap(log):
    with (
        FakeUrg04lx(log, scan_period=0.01, timestamp_start_ms=(1 << 24) - 400) as fake,
        Urg04lx(fake.path, timeout=0.5) as urg,
    ):
        urg.start()
        scans = [urg.read_scan()]
        while urg.stats.timestamp_wraps == 0 and len(scans) < 200:
            scans.append(urg.read_scan())
        scans += [urg.read_scan() for _ in range(3)]
    raw = [s.timestamp_ms for s in scans]
    assert raw[0] > (1 << 24) - 400 and raw[-1] < 400, raw
    times = [s.sensor_time for s in scans]
    assert all(b > a for a, b in zip(times, times[1:])), times
    assert times[-1] > (1 << 24) / 1000.0
    assert urg.stats.timestamp_wraps == 1


def test_bad_arguments_are_refused_before_opening():
    with pytest.raises(ValueError, match="encoding"):
        Urg04lx("/dev/null", encoding=4)
    with pytest.raises(ValueError, match="step range"):
        Urg04lx("/dev/null", first_step=700, last_step=100)


# -- faults -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "fault,counter",
    [
        ("bad_checksum", "checksum_errors"),
        ("truncated", "dropped_scans"),
        ("garbage", "garbage_lines"),
    ],
)
def test_corrupt_scans_are_dropped_counted_and_never_half_returned(urg, fake, log, fault, counter):
    urg.start()
    first = urg.read_scan()
    fake.inject(fault)
    scans = read_until(urg, lambda: getattr(urg.stats, counter) >= 1)
    assert getattr(urg.stats, counter) >= 1
    for scan in scans:
        assert len(scan.ranges_mm) == N_STEPS
        _sent_index(fake, log, scan)
    assert scans[0].timestamp_ms > first.timestamp_ms


def read_until(urg, condition, limit=100):
    """Scans until `condition()` holds (scans sent before a fault may still be buffered), then two more."""
    scans = []
    while not condition() and len(scans) < limit:
        scans.append(urg.read_scan())
    return scans + [urg.read_scan() for _ in range(2)]


def _sent_index(fake, log, scan):
    """Index in the log of the scan the driver returned (the fake counts scans it sent)."""
    matches = [i for i in range(min(fake.scans_sent + 1, len(log))) if np.array_equal(log.ranges_mm[i], scan.ranges_mm)]
    assert matches, "returned scan is not one of the logged scans"
    return matches[0]


def test_bad_checksum_drop_is_reported_in_the_stats(urg, fake):
    urg.start()
    urg.read_scan()
    fake.inject("bad_checksum")
    read_until(urg, lambda: urg.stats.dropped_scans >= 1)
    assert urg.stats.dropped_scans == 1 and "fails its checksum" in urg.stats.last_drop_reason


def test_error_status_raises_with_the_code_and_meaning(urg, fake):
    urg.start()
    urg.read_scan()
    fake.inject("error_status")
    with pytest.raises(DeviceStatusError, match="status 50 .hardware trouble") as err:
        for _ in range(200):  # scans sent before the fault may still be buffered
            urg.read_scan()
    assert err.value.code == "50" and not urg.streaming


def test_laser_malfunction_is_a_clear_error(urg, fake):
    fake.inject("laser_malfunction")
    with pytest.raises(DeviceStatusError, match="BM refused: status 01 .unable to control due to laser malfunction"):
        urg.laser_on()


def test_silence_is_a_timeout_at_its_deadline_not_a_hang(fake):
    """On the driver's own clock (waits counted as asked, not as a loaded machine serves them):
    the scans already in the pty still arrive, then the call that waits for one more gives up
    0.5 s after it began, not sooner, not later. The wall-clock version is in
    tests/hil/test_wall_clock_bounds.py."""
    timer = WaitClock(start=UPTIME_S)
    with Urg04lx(fake.path, timeout=0.5, timer=timer) as urg:
        urg.start()
        urg.read_scan()
        # scans already in the pty buffer still arrive
        elapsed = time_to_give_up(fake, urg.read_scan, timer.now, match="no complete scan within 0.5 s", tries=200)
    assert 0.5 - 1e-6 <= elapsed <= 0.5 + 0.005, elapsed
    assert timer.silent_waits >= 1


def test_silent_device_at_startup_is_a_timeout(log):
    with FakeUrg04lx(log) as fake:
        fake.silent = True
        with pytest.raises(DeviceTimeout, match="SCIP2.0"):
            Urg04lx(fake.path, timeout=0.3).open()


def test_unplug_is_an_error_then_a_reconnect(urg, fake, log):
    urg.start()
    urg.read_scan()
    fake.unplug()
    with pytest.raises(DeviceDisconnected, match="unplugged"):
        for _ in range(200):
            urg.read_scan()
    with pytest.raises(DeviceDisconnected, match="did not come back"):
        urg.reconnect(attempts=2, delay=0.01)
    fake.replug()
    urg.reconnect()
    scan = urg.read_scan()
    assert len(scan.ranges_mm) == N_STEPS and urg.stats.reconnects == 1
    assert fake.commands[-5:] == [b"SCIP2.0", b"VV", b"PP", b"II", b"MD0044072501000"]


def test_unplug_mid_scan_never_returns_the_partial_scan(urg, fake):
    urg.start()
    urg.read_scan()
    fake.inject("unplug_mid_scan")
    returned = 0
    with pytest.raises(DeviceDisconnected):
        for _ in range(200):
            scan = urg.read_scan()
            assert len(scan.ranges_mm) == N_STEPS  # scans buffered before the unplug are whole
            returned += 1
    assert returned < 200


def test_opening_a_missing_port_is_a_clear_error(tmp_path):
    with pytest.raises(DeviceDisconnected, match="cannot open port"):
        Urg04lx(str(tmp_path / "ttyACM9")).open()


def test_read_scan_without_start_is_refused(urg):
    with pytest.raises(DriverError, match="start"):
        urg.read_scan()


def test_status_line_checksum_error_is_detected(urg, fake):
    # A reply whose status checksum is wrong: the driver refuses it rather than trusting "00".
    fake._reply = lambda echo, status, body=b"": fake.send(echo + b"\n" + status + b"X\n" + body + b"\n")
    with pytest.raises(ChecksumError, match="status line"):
        urg.laser_on()


def test_a_data_block_that_starts_like_an_echo_is_still_data():
    # 1876 encodes as "0MD": the second 64-byte block of the scan then begins with "MD".
    with (
        FakeUrg04lx(lambda i, t: np.full(N_STEPS, 1876), scan_period=0.01) as fake,
        Urg04lx(fake.path, timeout=0.5) as urg,
    ):
        urg.start()
        scans = [urg.read_scan() for _ in range(3)]
    assert scip.data_lines(scip.encode_ranges([1876] * N_STEPS, 3)).split(b"\n")[1].startswith(b"MD")
    assert all((s.ranges_mm == 1876).all() for s in scans)
    assert urg.stats.dropped_scans == 0


def test_fake_device_command_serves_a_fake_urg_to_another_process(tmp_path):
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "curlnav", "fake-device", "urg", "--scenario", "corridor", "--seconds", "10"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        with Urg04lx(path, timeout=1.0) as urg:
            urg.start()
            scan = urg.read_scan()
        assert len(scan.ranges_mm) == N_STEPS and (scan.ranges_mm >= 20).sum() > 50  # the corridor's walls
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def test_scans_in_flight_at_stop_are_skipped_not_counted_as_garbage(urg, fake):
    urg.start()
    urg.read_scan()
    # five scans pile up unread in the pty (about as many as it holds; counted, not slept for:
    # a loaded machine sends fewer in a given time)
    sent, deadline = fake.scans_sent, time.monotonic() + 5.0
    while fake.scans_sent < sent + 5 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert fake.scans_sent >= sent + 5
    urg.stop()
    assert urg.stats.garbage_lines == 0 and not urg.streaming
    urg.laser_on()
    assert len(urg.get_scan().ranges_mm) == N_STEPS


def test_reset_stops_the_stream_and_the_laser(urg, fake):
    urg.start()
    urg.read_scan()
    urg.reset()
    assert not urg.streaming and fake._stream is None and not fake.laser
    assert fake.commands[-1] == b"RS"
    with pytest.raises(DeviceStatusError, match="laser is off"):
        urg.get_scan()


def scan_message(ranges, timestamp_ms: int) -> bytes:
    """One MD scan message as the sensor sends it."""
    ts = scip.encode(timestamp_ms, 4)
    return (
        b"MD0044072501000\n"
        + scip.status_line(b"99")
        + ts
        + bytes([scip.checksum(ts)])
        + b"\n"
        + scip.data_lines(scip.encode_ranges(ranges, 3))
        + b"\n"
    )


def test_latest_scan_wins_over_a_backlog():
    # Five scans already waiting (a loop that fell behind): the newest is returned, four skipped.
    urg = Urg04lx("loop://", timeout=0.5)
    urg.link.open()
    urg._stream, urg.streaming = urg._request(continuous=True), True
    messages = [scan_message(np.full(N_STEPS, 1000 + k), 100 * k) for k in range(5)]
    assert all(len(m) == urg._scan_bytes() for m in messages)
    urg.link._buf += b"".join(messages) + messages[0][:500]  # received, and the start of a sixth
    latest = urg.read_latest_scan()
    assert latest.timestamp_ms == 400 and (latest.ranges_mm == 1004).all()
    assert urg.stats.stale_skipped == 4 and urg.stats.dropped_scans == 0
    urg.link.close()
