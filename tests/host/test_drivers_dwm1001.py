"""DWM1001 driver against the fake DWM1001 over a real pty: TLV dwm_pos_get, shell lep/lec, faults."""

from __future__ import annotations

import time

import pytest

from curlnav.drivers import DeviceDisconnected, DeviceStatusError, DeviceTimeout, DriverError
from curlnav.drivers.dwm1001 import Dwm1001, parse_position_line
from curlnav.drivers.fakes.clock import WaitClock, time_to_give_up
from curlnav.drivers.fakes.dwm import FakeDwm1001

pytestmark = pytest.mark.timeout(20)
UPTIME_S = 86400.0 * 5 + 17.25  # the driver's clock at a robot's uptime, not at 0


@pytest.fixture
def fake():
    with FakeDwm1001(position_fn=lambda t: (1.234, -2.5, 0.3), quality=77, rate_hz=50) as dev:
        yield dev


@pytest.fixture
def uwb(fake):
    with Dwm1001(fake.path, timeout=0.3) as drv:
        yield drv


def test_pos_get_speaks_tlv(uwb, fake):
    pos = uwb.pos_get()
    assert fake.tlv_requests == [b"\x02\x00"]
    assert (pos.x_m, pos.y_m, pos.z_m, pos.quality) == (1.234, -2.5, 0.3, 77)


@pytest.mark.parametrize("fault,code,text", [("error_status", 2, "internal error"), ("busy", 4, "busy")])
def test_error_status_is_reported_with_its_meaning(uwb, fake, fault, code, text):
    fake.inject(fault)
    with pytest.raises(DeviceStatusError, match=f"error {code} .{text}") as err:
        uwb.pos_get()
    assert err.value.code == code
    assert uwb.pos_get().quality == 77  # the next call is clean


def test_truncated_reply_is_a_timeout_and_does_not_poison_the_next_call(uwb, fake):
    fake.inject("truncated")
    with pytest.raises(DeviceTimeout, match="got 6 of 13 bytes"):
        uwb.pos_get()
    assert uwb.pos_get().x_m == 1.234


def test_shell_lep_stream(uwb, fake):
    uwb.start_stream("lep")
    positions = [uwb.read_position() for _ in range(3)]
    assert fake.shell and fake.stream == "lep"
    assert all((p.x_m, p.y_m, p.z_m, p.quality) == (1.23, -2.5, 0.3, 77) for p in positions)
    uwb.stop_stream()
    assert fake.stream is None
    uwb.exit_shell()
    assert not fake.shell
    assert uwb.pos_get().x_m == 1.234  # back in the TLV API


def test_shell_lec_stream_and_lines_without_position(uwb, fake):
    uwb.start_stream("lec")
    uwb.read_position()
    fake.inject("no_position")
    for _ in range(100):  # lines sent before the fault may still be buffered
        assert uwb.read_position().quality == 77
        if uwb.stats.lines_without_position:
            break
    assert uwb.read_position().quality == 77
    assert uwb.stats.lines_without_position == 1


def test_corrupt_shell_lines_are_counted_and_dropped(uwb, fake):
    uwb.start_stream("lep")
    uwb.read_position()
    fake.inject("corrupt_line", count=3)
    for _ in range(100):  # lines sent before the fault may still be buffered
        assert uwb.read_position().x_m == 1.23
        if uwb.stats.bad_lines == 3:
            break
    assert uwb.read_position().x_m == 1.23
    assert uwb.stats.bad_lines == 3


def test_pos_get_in_shell_mode_is_refused(uwb):
    uwb.enter_shell()
    with pytest.raises(DriverError, match="leave the shell"):
        uwb.pos_get()


@pytest.mark.parametrize(
    "line,expected",
    [
        ("POS,1.00,2.00,0.50,50", (1.0, 2.0, 0.5, 50)),
        ("DIST,1,AN0,1151,0.00,0.00,1.50,2.10,POS,1.00,2.00,0.50,50", (1.0, 2.0, 0.5, 50)),
        ("DIST,1,AN0,1151,0.00,0.00,1.50,2.10", None),
    ],
)
def test_parse_position_lines(line, expected):
    assert parse_position_line(line) == expected


@pytest.mark.parametrize(
    "line,problem",
    [
        ("POS,1.00,2.00,50", "expected POS"),
        ("POS,1.00,x,0.50,50", "non-numeric"),
        ("POS,1.00,2.00,0.50,150", "out of range"),
        ("DIST,2,AN0,1151,0.00,0.00,1.50,2.10", "announces 2 anchors"),
        ("DIST,1,A#0,1151,0.00,0.00,1.50,2.10", "named"),
    ],
)
def test_malformed_lines_are_refused(line, problem):
    with pytest.raises(ValueError, match=problem):
        parse_position_line(line)


def test_silence_is_a_timeout_at_its_deadline(fake):
    """On the driver's own clock (waits counted as asked, not as a loaded machine serves them):
    the TLV reply is given up on 0.3 s after the request, not sooner, not later. The wall-clock
    version is in tests/hil/test_wall_clock_bounds.py."""
    timer = WaitClock(start=UPTIME_S)
    with Dwm1001(fake.path, timeout=0.3, timer=timer) as uwb:
        assert uwb.pos_get().quality == 77
        elapsed = time_to_give_up(fake, uwb.pos_get, timer.now, match="return value")
    assert 0.3 - 1e-6 <= elapsed <= 0.3 + 0.005, elapsed


def test_silent_stream_is_a_timeout_at_its_deadline(fake):
    """The lep stream stops: the buffered lines still arrive, then no position within 0.3 s of
    the call that waits for one (on the driver's clock, as above)."""
    timer = WaitClock(start=UPTIME_S)
    with Dwm1001(fake.path, timeout=0.3, timer=timer) as uwb:
        uwb.start_stream("lep")
        uwb.read_position()
        # lines already buffered still arrive
        elapsed = time_to_give_up(fake, uwb.read_position, timer.now, match="no position line within 0.3 s", tries=200)
    assert 0.3 - 1e-6 <= elapsed <= 0.3 + 0.005, elapsed


def test_unplug_is_an_error_then_a_reconnect_resumes_the_stream(uwb, fake):
    uwb.start_stream("lep")
    uwb.read_position()
    fake.unplug()
    with pytest.raises(DeviceDisconnected):
        for _ in range(200):
            uwb.read_position()
    fake.replug()
    uwb.reconnect()
    assert uwb.read_position().quality == 77
    assert fake.shell and fake.stream == "lep"


def wait_until(cond, what, limit_s=5.0):
    """For a fake device's thread to get somewhere (a liveness bound, not a timing check)."""
    deadline = time.monotonic() + limit_s
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {limit_s} s"
        time.sleep(0.005)


def test_latest_position_wins_over_a_backlog():
    made = []  # position k is x = k / 100 m, on the k-th line the tag sends

    def position(t):
        made.append(t)
        return len(made) / 100, 0.0, 0.0

    with (
        FakeDwm1001(position_fn=position, rate_hz=200) as fake,
        Dwm1001(fake.path, timeout=0.3) as uwb,
    ):
        uwb.start_stream("lep")
        first = uwb.read_position()
        # 20 lines pile up unread (counted, not slept for: a loaded machine sends fewer in a while)
        wait_until(lambda: len(made) >= round(first.x_m * 100) + 21, "20 more lines")
        sent_before = len(made) - 1  # the line being made may not be out yet
        latest = uwb.read_latest_position()
        # every line already there was read and skipped: the one returned is at least as new
        assert round(latest.x_m * 100) >= sent_before
        assert uwb.stats.stale_skipped >= sent_before - round(first.x_m * 100) - 1
        following = uwb.read_position()
        assert round((following.x_m - latest.x_m) * 100) >= 1  # the next line, not an old one
