"""The quiet serial close every port shares (drivers' SerialLink, the runtime's FirmwarePort), on
a real pty: a port is closed, and one whose descriptor is already gone does not raise."""

from __future__ import annotations

import os

import pytest
import serial

from curlnav.drivers._link import SerialLink, close_quietly

FD_GONE = 1 << 20  # above any descriptor limit: closing it fails with EBADF, and it is never reused


@pytest.fixture
def pty_path():
    master, slave = os.openpty()
    yield os.ttyname(slave)
    os.close(slave)
    os.close(master)


def _abort_pipes(ser: serial.Serial) -> tuple[int, ...]:
    return ser.pipe_abort_read_r, ser.pipe_abort_read_w, ser.pipe_abort_write_r, ser.pipe_abort_write_w


def test_close_quietly_closes_the_port(pty_path):
    ser = serial.Serial(pty_path, 115200, timeout=0.1)
    pipes = _abort_pipes(ser)
    close_quietly(ser)
    assert not ser.is_open and ser.fd is None
    for fd in pipes:
        with pytest.raises(OSError):
            os.fstat(fd)


def test_a_link_whose_descriptor_is_gone_still_closes_without_raising(pty_path):
    link = SerialLink(pty_path, 115200, timeout=0.1)
    link.open()
    ser = link._ser
    assert ser is not None
    os.close(ser.fd)  # the descriptor is gone under pyserial: its own close raises OSError
    ser.fd = FD_GONE
    with pytest.raises(OSError):
        serial.Serial.close(ser)  # what close_quietly has to swallow
    link.close()
    assert not link.is_open
    ser.fd = None  # pyserial's close gave up before its abort pipes
    for fd in _abort_pipes(ser):
        os.close(fd)
