"""The byte link under every driver: pyserial with deadlines, and errors that name the port.

A serial port reports an unplug as `SerialException`/`OSError`; a silent device as a short read.
Both become driver errors here, so no driver loops forever on a dead port. Input is buffered
here and read in whatever chunks have arrived: pyserial's own `read_until` reads one byte per
system call, which costs milliseconds on a 2 KB scan.

Every deadline and every wait (for input, or a pause a device needs) goes through the link's
`timer`: the wall clock on the robot (`WALL`); a test passes a clock of its own
(`curlnav.drivers.fakes.clock.WaitClock`) and checks a timeout to the millisecond, on any
machine load.
"""

from __future__ import annotations

import logging
import time
from typing import TypeVar

import serial

from curlnav.drivers.errors import DeviceDisconnected, DeviceTimeout


class WallTimer:
    """Deadlines and waits on the wall clock: `time.monotonic()`, a wait for input blocks on the
    port for its timeout, a pause sleeps."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def read(ser: serial.Serial, timeout: float) -> bytes:
        """What has arrived, or (none yet) the first bytes within `timeout` s; b"" if none."""
        ser.timeout = max(timeout, 0.0)
        return ser.read(max(1, ser.in_waiting))

    @staticmethod
    def sleep(seconds: float) -> None:
        time.sleep(seconds)


WALL = WallTimer()


def close_quietly(ser) -> None:
    """Close a serial port whose device may already be gone: an unplugged port can raise on
    close, and there is nothing left to do about it but drop the handle."""
    try:
        ser.close()
    except (serial.SerialException, OSError):
        pass


class SerialLink:
    def __init__(self, port: str, baudrate: int, timeout: float, logger: logging.Logger | None = None, timer=WALL):
        if timeout <= 0:
            raise ValueError(f"timeout must be positive, got {timeout!r}")
        self.timer = timer
        self.port = port
        self.baudrate = baudrate
        self.timeout = timeout
        self.log = logger or logging.getLogger("curlnav.drivers")
        self._ser: serial.Serial | None = None
        self._buf = bytearray()

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def open(self) -> None:
        self.close()
        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceDisconnected(self.port, f"cannot open port: {exc}") from exc

    def close(self) -> None:
        self._buf.clear()
        if self._ser is not None:
            close_quietly(self._ser)
            self._ser = None

    def _require(self) -> serial.Serial:
        if self._ser is None:
            raise DeviceDisconnected(self.port, "port is not open")
        return self._ser

    def _unplugged(self, exc: Exception, op: str) -> DeviceDisconnected:
        self.close()
        return DeviceDisconnected(self.port, f"{op} failed, device unplugged? ({exc})")

    def write(self, data: bytes) -> None:
        ser = self._require()
        try:
            ser.write(data)
            ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise self._unplugged(exc, "write") from exc

    def _fill(self, timeout: float) -> int:
        """Wait up to `timeout` for input and append all that has arrived; returns the count."""
        ser = self._require()
        try:
            chunk = self.timer.read(ser, timeout)
        except (serial.SerialException, OSError) as exc:
            raise self._unplugged(exc, "read") from exc
        self._buf += chunk
        return len(chunk)

    def read_exact(self, n: int, what: str, timeout: float | None = None) -> bytes:
        """Exactly `n` bytes, or DeviceTimeout saying how many of what arrived."""
        deadline = self.timer.now() + (self.timeout if timeout is None else timeout)
        while len(self._buf) < n:
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                got = bytes(self._buf)
                self._buf.clear()
                raise DeviceTimeout(self.port, f"timed out waiting for {what}: got {len(got)} of {n} bytes {got!r}")
            self._fill(remaining)
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def read_line(self, what: str, timeout: float | None = None, max_len: int = 4096) -> bytes:
        """One line including its LF (or `max_len` bytes of a runaway line), else DeviceTimeout."""
        deadline = self.timer.now() + (self.timeout if timeout is None else timeout)
        start = 0
        while True:
            end = self._buf.find(b"\n", start)
            if end >= 0 and end < max_len:
                line = bytes(self._buf[: end + 1])
                del self._buf[: end + 1]
                return line
            if len(self._buf) >= max_len:
                line = bytes(self._buf[:max_len])
                del self._buf[:max_len]
                return line
            start = len(self._buf)
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                raise DeviceTimeout(self.port, f"timed out waiting for {what}: got partial line {bytes(self._buf)!r}")
            self._fill(remaining)

    def available(self) -> int:
        """Bytes received and not yet read."""
        ser = self._require()
        try:
            return len(self._buf) + ser.in_waiting
        except (serial.SerialException, OSError) as exc:
            raise self._unplugged(exc, "read") from exc

    def line_waiting(self) -> bool:
        """Is a complete line already received? (Reads what has arrived, never waits.)"""
        if self.available() > len(self._buf):
            self._fill(0.0)
        return b"\n" in self._buf

    def drain(self, quiet: float = 0.0) -> int:
        """Drop buffered input (stale bytes before a new command); with `quiet`, wait for a pause."""
        dropped = len(self._buf)
        self._buf.clear()
        while True:
            ser = self._require()
            try:
                waiting = ser.in_waiting
            except (serial.SerialException, OSError) as exc:
                raise self._unplugged(exc, "read") from exc
            if not waiting and not quiet:
                return dropped
            got = self._fill(quiet)
            dropped += len(self._buf)
            self._buf.clear()
            if not got:
                return dropped


_D = TypeVar("_D", bound="Device")


class Device:
    """What every driver shares: `with Driver(port) as d:` opens it and always closes it."""

    def open(self: _D) -> _D:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self: _D) -> _D:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def reopen(link: SerialLink, attempt, attempts: int, delay: float) -> None:
    """Call `attempt()` (a driver's open, and what it resumes) until it succeeds.

    Used by every driver's reconnect after an unplug: between tries the port is closed and the
    device gets `delay` seconds to come back; DeviceDisconnected if it stays away.
    """
    last: Exception | None = None
    for _ in range(attempts):
        try:
            attempt()
            return
        except (DeviceDisconnected, DeviceTimeout) as exc:
            last = exc
            link.close()
            link.timer.sleep(delay)
    raise DeviceDisconnected(link.port, f"device did not come back after {attempts} attempts: {last}")
