"""`curlnav monitor` as a user runs it: a separate process on the virtual UNO's real pty, the
firmware paced to real time.

Checked: the handshake is printed; ticks grow and PWM shows while a DRIVE (written by the test
while the monitor watches) is in force, and the TTL expiry shows as the failsafe flag and in the STATUS
counters; corrupted telemetry is counted by kind; a firmware reset is seen and handshaken again;
a harness killed mid-run is shown as a lost link and the monitor reconnects to a new one; Ctrl-C
ends it cleanly. On a terminal the view is redrawn in place with a fixed layout. A missing port
is refused with a message naming it.
"""

from __future__ import annotations

import os
import pty
import re
import signal
import subprocess
import threading
import time

import pytest
from _proc import start

from curlnav.cli import main
from curlnav.protocol import Config, Drive, HelloReply, Status, Telemetry, encode
from curlnav.runtime.monitor import View, plain_line, screen_lines
from curlnav.sim.vuno import VirtualUno, q15

DRIVE_SEQ = 4242


def start_uno(firmware, link):
    uno = VirtualUno(firmware, seed=5)
    uno.command("run-realtime 1")
    if os.path.lexists(link):
        os.unlink(link)
    os.symlink(uno.pty, link)  # a stable name, as a udev rule gives the real board
    return uno


def monitor(link, *args, **popen):
    # the monitor gets Ctrl-C as in a terminal (its normal end: exit status 0)
    return start(["monitor", "--port", link, *args], **popen)


class Lines:
    """The monitor's stdout, collected by a thread so the test can wait for a line."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._pump, args=(stream,), daemon=True)
        self._thread.start()

    def _pump(self, stream):
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def wait(self, pred, timeout, what, start=0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, line in enumerate(self.lines[start:], start):
                if pred(line):
                    return i, line
            time.sleep(0.02)
        raise AssertionError(f"no line with {what} within {timeout} s; got:\n" + "\n".join(self.lines[-15:]))


def fields(line: str) -> dict[str, str]:
    return dict(w.split("=", 1) for w in line.split() if "=" in w)


def wheel(line: str, side: str) -> tuple[int, int, int, str]:
    ticks, tps, pwm, direction = fields(line)[side].split(",")
    return int(ticks[:-1]), int(tps[:-3]), int(pwm[:-3]), direction


def monitor_session(firmware, tmp_path, wall_clock_bounds: bool):
    link = str(tmp_path / "uno")
    unos = [start_uno(firmware, link)]
    proc = monitor(link, "--rate-hz", "10", "--duration", "20", stdout=subprocess.PIPE)
    out = Lines(proc.stdout)
    try:
        out.wait(
            lambda s: (
                s.startswith("handshake 1 ") and "firmware " in s and "protocol 1" in s and "reset cause power_on" in s
            ),
            5,
            "the first handshake",
        )
        out.wait(lambda s: s.startswith("config: telemetry every "), 2, "the configuration")
        out.wait(lambda s: "link=up" in s and "waiting_first_command" in s, 2, "an idle firmware")
        # the monitor only watches: something else drives (a DRIVE with a 1.5 s time-to-live).
        # The harness's own end of the pty writes it; the monitor is the only reader, and a
        # frame this small goes through the tty layer in one piece, never mixed with another.
        unos[0].write(encode(Drive(q15(0.6), q15(-0.5), 1500), DRIVE_SEQ))
        i, first = out.wait(lambda s: "link=up" in s and "L=" in s and wheel(s, "L")[0] > 0, 2, "left ticks")
        assert fields(first)["seq"] == str(DRIVE_SEQ)
        left, right = wheel(first, "L"), wheel(first, "R")
        assert left[2] > 0 and left[3] == "fwd" and right[2] < 0 and right[3] == "rev"
        assert "failsafe_stopped" not in fields(first)["flags"]
        _, later = out.wait(
            lambda s: "L=" in s and wheel(s, "L")[0] > left[0] + 20 and wheel(s, "R")[0] < right[0] - 20,
            2,
            "ticks growing",
            i + 1,
        )
        assert wheel(later, "L")[1] > 0 and wheel(later, "R")[1] < 0  # speeds, with their signs
        # the DRIVE's time-to-live runs out: the firmware stops and says why
        _, stopped = out.wait(lambda s: "failsafe_stopped" in s and "ttl_expiries=1" in s, 4, "the TTL expiry")
        assert wheel(stopped, "L")[2] == 0 and wheel(stopped, "R")[2] == 0
        hz = float(fields(stopped)["telem"][:-2])
        # 50 Hz by the firmware's clock; a loaded machine makes the paced harness lag, then
        # catch up, so the rate seen on arrival swings around it (how far: on the wall clock)
        assert hz > 0.0, stopped
        if wall_clock_bounds:
            assert 20.0 < hz < 120.0, stopped
        assert fields(stopped)["bad"] == "0"

        unos[0].command("fault corrupt-tx 0.02")
        _, noisy = out.wait(lambda s: "link=up" in s and fields(s)["bad"] != "0", 3, "bad frames")
        kinds = re.fullmatch(r"(\d+)\((.*)\)", fields(noisy)["bad"])
        assert kinds, noisy
        assert sum(int(k.split(":")[1]) for k in kinds[2].split(",")) == int(kinds[1])
        unos[0].command("fault clear")

        unos[0].command("reset brownout")
        out.wait(lambda s: s.startswith("firmware restarted (its clock went from "), 3, "the reset")
        out.wait(
            lambda s: s.startswith("handshake 2 ") and "reset cause brown_out" in s, 4, "the handshake after the reset"
        )
        # on the port as it was open: reopening a real UNO would reset it again (DTR)
        assert not [s for s in out.lines if s.startswith("link lost")]

        unos[0].proc.kill()  # the harness dies mid-run, as a board whose cable is pulled
        i, _ = out.wait(lambda s: s.startswith("link lost: "), 3, "the lost link")
        out.wait(lambda s: "link=lost" in s, 2, "lost-link refreshes", i)
        assert proc.poll() is None, "the monitor ended when the link was lost"
        unos.append(start_uno(firmware, link))
        out.wait(lambda s: s.startswith("handshake 3 "), 5, "the handshake with the new harness")
        out.wait(lambda s: "link=up" in s and "telem=" in s and "seq=0" in s, 2, "telemetry again")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)
        for uno in unos:
            uno.close()
    err = proc.stderr.read()
    assert "Traceback" not in err, err
    out._thread.join(2)
    assert out.lines[-1].startswith("monitor: ") and "handshakes 3," in out.lines[-1]


def test_monitor_sees_the_wheels_turn_a_reset_and_a_killed_harness(firmware, tmp_path):
    monitor_session(firmware, tmp_path, wall_clock_bounds=False)


@pytest.mark.twin
def test_monitor_shows_the_telemetry_rate_on_the_wall_clock(firmware, tmp_path):
    monitor_session(firmware, tmp_path, wall_clock_bounds=True)


def test_monitor_redraws_a_fixed_layout_on_a_terminal(firmware, tmp_path):
    link = str(tmp_path / "uno")
    uno = start_uno(firmware, link)
    master, slave = pty.openpty()
    try:
        proc = monitor(link, "--rate-hz", "8", "--count", "8", stdout=slave)
        os.close(slave)
        data = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the monitor closed its end
                break
            if not chunk:
                break
            data += chunk
        assert proc.wait(5) == 0, proc.stderr.read()
    finally:
        os.close(master)
        uno.close()
    text = data.decode()
    screens = text.split("\x1b[H")[1:]
    assert len(screens) == 8
    # the labels (the first ten columns) of every line, on every refresh
    layouts = [[line.lstrip("\r\n")[:10] for line in s.split("\x1b[K")[:-1]] for s in screens]
    assert all(layout == layouts[0] for layout in layouts), f"the layout moved: {layouts}"
    last = screens[-1].replace("\x1b[K", "")
    assert "link      UP, handshakes 1" in last and "firmware  1." in last
    assert "config    telemetry every 20 ms" in last
    assert re.search(r"left +0 +0 +\+0  stop", last)
    assert "[x] waiting_first_command" in last and "[ ] failsafe_stopped" in last
    assert re.search(r"telemetry \d+\.\d Hz \(configured 50\.0 Hz\)", last)
    assert "\x1b[?25h" in text and "monitor: 8 refreshes" in text  # cursor back, summary


def test_views_keep_their_layout_before_anything_is_known():
    empty = View(
        port="/dev/ttyACM0",
        baudrate=115200,
        elapsed_s=0.0,
        link_up=False,
        link_error="/dev/ttyACM0: no HELLO_REPLY within 2.5 s",
        handshakes=0,
        up_s=None,
        last_rx_age_s=None,
        hello=None,
        config=None,
        telemetry=None,
        telemetry_hz=None,
        status=None,
        status_age_s=None,
    )
    full = View(
        port="/dev/ttyACM0",
        baudrate=115200,
        elapsed_s=3.0,
        link_up=True,
        link_error="",
        handshakes=1,
        up_s=2.9,
        last_rx_age_s=0.01,
        hello=HelloReply(1, 1, 0, 0, 0xEF5D1D47, 0x0F, 0x08),
        config=Config(20, 200, 1, 0, 0, 20, 1200, 256, 64, 500, 0, 10, 250),
        telemetry=Telemetry(2940, 512, -498, 410, -390, 620, -555, 7, 0xA1),
        telemetry_hz=49.8,
        status=Status(3, 1, 0, 2, 0, 1, 0, 0x04, 42, 0, 0, 0, 4300, 0, 0),
        status_age_s=0.4,
        frames={"TELEMETRY": 147, "STATUS": 3},
        bad={"crc": 3, "cobs": 1},
    )
    assert len(screen_lines(empty)) == len(screen_lines(full))
    assert screen_lines(empty)[2].startswith("link      LOST, retrying, handshakes 0")
    assert screen_lines(empty)[3] == "          /dev/ttyACM0: no HELLO_REPLY within 2.5 s"
    assert max(len(line) for line in screen_lines(full)) <= 80
    assert plain_line(empty).startswith("t=0.00 link=lost reason='/dev/ttyACM0: no HELLO_REPLY")
    screen = "\n".join(screen_lines(full))
    assert "reset cause watchdog" in screen and "last reset cause brown_out" in screen
    assert "[x] failsafe_stopped" in screen and "[x] closed_loop" in screen and "+bit7" in screen
    assert "TTL expiries 1" in screen and "bad       4: oversize 0, cobs 1, truncated 0, crc 3" in screen
    words = fields(plain_line(full))
    assert words["L"] == "512t,+410tps,+620pwm,fwd" and words["R"] == "-498t,-390tps,-555pwm,rev"
    assert words["flags"] == "failsafe_stopped,closed_loop,bit7" and words["bad"] == "4(cobs:1,crc:3)"


def test_a_missing_port_is_refused_by_name(tmp_path, capsys):
    missing = str(tmp_path / "ttyACM9")
    assert main(["monitor", "--port", missing, "--count", "1"]) == 2
    err = capsys.readouterr().err
    assert f"monitor: {missing}: no such device" in err
    with pytest.raises(SystemExit):
        main(["monitor", "--port", missing, "--rate-hz", "0"])
    assert "--rate-hz must be positive, got '0'" in capsys.readouterr().err
