"""Hokuyo URG-04LX driver over SCIP 2.0 (USB CDC): start-up, laser control, MD/MS and GD/GS scans.

SCIP 2.0 in brief (Hokuyo C-42-03320B): every command is ASCII ending in LF; the reply echoes the
command line, then a status line (2 characters + checksum), then data lines, then an empty line.
Checksum of a line = (sum of its data bytes) & 0x3F + 0x30. Numbers are sent 6 bits per
character (character - 0x30): 2 characters for MS/GS ranges, 3 for MD/GD, 4 for the timestamp.
Scan data is cut into 64-byte blocks, each followed by its checksum and LF. In continuous mode
(MD) the sensor first answers "00", then sends each scan with status "99".
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from curlnav.drivers._link import WALL, Device, SerialLink, reopen
from curlnav.drivers.errors import (
    ChecksumError,
    DeviceStatusError,
    DeviceTimeout,
    DriverError,
    ProtocolError,
)

# URG-04LX geometry, as its PP reply states it.
STEPS_PER_TURN = 1024  # ARES
FIRST_STEP = 44  # AMIN
LAST_STEP = 725  # AMAX
FRONT_STEP = 384  # AFRT
MAX_STEP = 768
RANGE_MIN_MM = 20  # DMIN: values below are error codes, not distances
RANGE_MAX_MM = 5600  # DMAX
SCAN_RPM = 600  # SCAN: 10 scans a second
TIMESTAMP_WRAP_MS = 1 << 24  # the 24-bit millisecond timer wraps after about 4.66 h
DATA_BLOCK = 64  # data bytes per line before its checksum character

STATUS_OK = b"00"
STATUS_SCAN = b"99"

# Status meanings of MD/MS and GD/GS replies (Hokuyo C-42-03320B, sections 8.1 and 8.2).
SCAN_STATUS = {
    "01": "starting step has a non-numeric value",
    "02": "end step has a non-numeric value",
    "03": "cluster count has a non-numeric value",
    "04": "end step is out of range",
    "05": "end step is smaller than starting step",
    "06": "scan interval has a non-numeric value",
    "07": "number of scans has a non-numeric value",
    "10": "laser is off",
    "98": "resumption of process after confirming normal laser operation",
}
COMMAND_STATUS = {
    "0A": "unable to create transmission data or reply command internally",
    "0B": "buffer shortage or command repeated that is already processed",
    "0C": "command with insufficient parameters",
    "0D": "undefined command",
    "0E": "undefined command",
    "0F": "command with insufficient parameters",
    "0G": "string characters in command exceed 16 letters",
    "0H": "string characters have invalid letters",
    "0I": "sensor is in firmware update mode",
}


def status_meaning(code: str) -> str:
    if code in SCAN_STATUS:
        return SCAN_STATUS[code]
    if code in COMMAND_STATUS:
        return COMMAND_STATUS[code]
    if code.isdigit() and 21 <= int(code) <= 49:
        return "processing stopped to verify an error"
    if code.isdigit() and 50 <= int(code) <= 97:
        return "hardware trouble (laser or motor malfunction)"
    return "unknown status"


# -- encoding ------------------------------------------------------------------------------------
def checksum(data: bytes) -> int:
    return (sum(data) & 0x3F) + 0x30


def encode(value: int, width: int) -> bytes:
    if not 0 <= value < (1 << (6 * width)):
        raise ValueError(f"{value} does not fit in {width} SCIP characters")
    return bytes(((value >> (6 * (width - 1 - i))) & 0x3F) + 0x30 for i in range(width))


def decode(chars: bytes) -> int:
    value = 0
    for c in chars:
        if not 0x30 <= c <= 0x6F:
            raise ValueError(f"byte {c:#04x} is not a SCIP-encoded character")
        value = (value << 6) | (c - 0x30)
    return value


def decode_ranges(payload: bytes, width: int) -> np.ndarray:
    """All ranges of a scan payload at once (payload = data blocks joined, checksums removed)."""
    if len(payload) % width:
        raise ValueError(f"payload of {len(payload)} bytes is not a whole number of {width}-character values")
    raw = np.frombuffer(payload, dtype=np.uint8).astype(np.int32) - 0x30
    if raw.size and (raw.min() < 0 or raw.max() > 0x3F):
        raise ValueError("payload holds bytes outside the SCIP character range 0x30..0x6F")
    raw = raw.reshape(-1, width)
    value = np.zeros(raw.shape[0], dtype=np.int32)
    for i in range(width):
        value = (value << 6) | raw[:, i]
    return value


def encode_ranges(values, width: int) -> bytes:
    v = np.asarray(values, dtype=np.int64)
    if v.size and (v.min() < 0 or v.max() >= (1 << (6 * width))):
        raise ValueError(f"range values must fit in {width} SCIP characters")
    chars = np.empty((v.size, width), dtype=np.uint8)
    for i in range(width):
        chars[:, i] = ((v >> (6 * (width - 1 - i))) & 0x3F) + 0x30
    return chars.tobytes()


def data_lines(payload: bytes) -> bytes:
    """A payload cut into 64-byte blocks, each followed by its checksum and LF."""
    out = bytearray()
    for i in range(0, len(payload), DATA_BLOCK):
        block = payload[i : i + DATA_BLOCK]
        out += block + bytes([checksum(block)]) + b"\n"
    return bytes(out)


def status_line(code: bytes) -> bytes:
    return code + bytes([checksum(code)]) + b"\n"


def step_angle(step) -> np.ndarray:
    """Angle of a step in the sensor frame (x forward, y left), radians, counter-clockwise."""
    return (np.asarray(step, dtype=float) - FRONT_STEP) * (2.0 * math.pi / STEPS_PER_TURN)


# -- scans ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scan:
    """One complete scan. `ranges_mm` holds raw values: below 20 they are error codes."""

    ranges_mm: np.ndarray
    first_step: int
    cluster: int
    timestamp_ms: int  # the sensor's raw 24-bit timer at step 0
    sensor_time: float  # seconds, unwrapped across timer wraps
    host_time: float  # the driver's clock (time.monotonic() unless given) when the last byte arrived
    seq: int
    wall_time: float = 0.0  # time.monotonic() at the same moment (latency is measured on it)

    @property
    def steps(self) -> np.ndarray:
        return self.first_step + self.cluster * np.arange(len(self.ranges_mm)) + (self.cluster - 1) / 2.0

    @property
    def angles(self) -> np.ndarray:
        return step_angle(self.steps)


@dataclass
class UrgStats:
    scans: int = 0
    dropped_scans: int = 0
    checksum_errors: int = 0
    garbage_lines: int = 0
    timestamp_wraps: int = 0
    reconnects: int = 0
    last_drop_reason: str = ""
    last_garbage: bytes = b""
    stale_skipped: int = 0


@dataclass
class _Request:
    command: bytes  # b"MD" or b"GD" ...
    first: int
    last: int
    cluster: int
    width: int
    params: bytes = field(default=b"")

    @property
    def count(self) -> int:
        return math.ceil((self.last - self.first + 1) / self.cluster)


class Urg04lx(Device):
    """URG-04LX over SCIP 2.0. `open()` runs the start-up; `start()` + `read_scan()` stream scans."""

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        timeout: float = 1.0,
        logger: logging.Logger | None = None,
        first_step: int = FIRST_STEP,
        last_step: int = LAST_STEP,
        cluster: int = 1,
        encoding: int = 3,
        clock: Callable[[], float] = time.monotonic,
        timer=WALL,
    ):
        if encoding not in (2, 3):
            raise ValueError(f"encoding must be 2 (MS/GS) or 3 (MD/GD) characters, got {encoding!r}")
        if not 0 <= first_step <= last_step <= MAX_STEP:
            raise ValueError(f"step range {first_step}..{last_step} is not within 0..{MAX_STEP}")
        if not 1 <= cluster <= 99:
            raise ValueError(f"cluster count must be 1..99, got {cluster!r}")
        self.log = logger or logging.getLogger("curlnav.drivers.urg04lx")
        self.clock = clock  # stamps scans; a simulation passes its own time
        self.timer = timer  # deadlines and waits (`curlnav.drivers._link.WallTimer`)
        self.link = SerialLink(port, baudrate, timeout, self.log, timer)
        self.port = port
        self.timeout = timeout
        self.first_step, self.last_step, self.cluster, self.encoding = first_step, last_step, cluster, encoding
        self.version: dict[str, str] = {}
        self.params: dict[str, str] = {}
        self.state: dict[str, str] = {}
        self.stats = UrgStats()
        self.streaming = False
        self._want_stream = False  # survives an unplug: reconnect() resumes the stream
        self._seq = 0
        self._last_raw_ts: int | None = None
        self._wraps = 0
        self._pending: bytes | None = None

    # -- life cycle ------------------------------------------------------------------------------
    def open(self) -> "Urg04lx":
        self.link.open()
        self.link.drain(quiet=0.05)
        self._startup()
        return self

    def close(self) -> None:
        self._want_stream = False
        if self.link.is_open and self.streaming:
            try:
                self.stop()
            except DriverError:
                pass
        self.streaming = False
        self.link.close()

    def reconnect(self, attempts: int = 20, delay: float = 0.1) -> None:
        """Reopen the port after an unplug and resume what was running; DeviceDisconnected if it stays away."""
        self.streaming = False
        self.link.close()
        reopen(self.link, self.open, attempts, delay)
        self.stats.reconnects += 1
        self._pending = None
        if self._want_stream:
            self.start()

    def _startup(self) -> None:
        # From SCIP 1.1 the switch answers "0"; a sensor already in SCIP 2.0 answers "0E".
        self.link.write(b"SCIP2.0\n")
        self._read_echo(b"SCIP2.0")
        status = self.link.read_line("SCIP2.0 status").rstrip(b"\n")
        self._read_blank("SCIP2.0 reply")
        if status[:1] != b"0":
            raise DeviceStatusError(
                self.port, f"SCIP2.0 switch refused with status {status!r}", status.decode("ascii", "replace")
            )
        self.version = self._info_command(b"VV")
        self.params = self._info_command(b"PP")
        self._check_params()
        self.state = self._info_command(b"II")
        self.log.info("URG on %s: %s %s", self.port, self.version.get("PROD", "?"), self.version.get("FIRM", "?"))

    def _check_params(self) -> None:
        def number(key: str) -> int:
            try:
                return int(self.params[key].split("[")[0].strip())
            except (KeyError, ValueError) as exc:
                raise ProtocolError(self.port, f"PP reply lacks a numeric {key}: {self.params}") from exc

        expected = {
            "DMIN": RANGE_MIN_MM,
            "DMAX": RANGE_MAX_MM,
            "ARES": STEPS_PER_TURN,
            "AMIN": FIRST_STEP,
            "AMAX": LAST_STEP,
            "AFRT": FRONT_STEP,
        }
        for key, value in expected.items():
            got = number(key)
            if got != value:
                raise ProtocolError(self.port, f"not a URG-04LX: PP {key} is {got}, expected {value}")

    # -- commands ----------------------------------------------------------------------------------
    def _read_echo(self, command: bytes, stale_is_garbage: bool = True) -> bytes:
        """Skip stale lines (the tail of a scan, garbage) until the echo of `command`."""
        deadline = self.timer.now() + self.timeout
        while True:
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                raise DeviceTimeout(self.port, f"no echo of {command.decode()} within {self.timeout} s")
            line = self.link.read_line(f"echo of {command.decode()}", timeout=remaining, max_len=256)
            if line.rstrip(b"\n").startswith(command):
                return line
            if stale_is_garbage:
                self.stats.garbage_lines += 1

    def _read_blank(self, what: str) -> None:
        line = self.link.read_line(what)
        if line != b"\n":
            raise ProtocolError(self.port, f"{what}: expected the closing empty line, got {line!r}")

    def _read_status(self, what: str) -> str:
        line = self.link.read_line(f"{what} status").rstrip(b"\n")
        if len(line) != 3:
            raise ProtocolError(self.port, f"{what}: status line {line!r} is not 2 characters + checksum")
        if line[2] != checksum(line[:2]):
            self.stats.checksum_errors += 1
            raise ChecksumError(self.port, f"{what}: status line {line!r} fails its checksum")
        return line[:2].decode("ascii")

    def _info_command(self, command: bytes) -> dict[str, str]:
        self.link.write(command + b"\n")
        self._read_echo(command)
        status = self._read_status(command.decode())
        if status != "00":
            raise DeviceStatusError(
                self.port, f"{command.decode()} refused: status {status} ({status_meaning(status)})", status
            )
        info: dict[str, str] = {}
        while True:
            line = self.link.read_line(f"{command.decode()} reply").rstrip(b"\n")
            if not line:
                return info
            body, sum_char = line[:-1], line[-1]
            # The checksum covers "KEY:value", not the ';' before it.
            if not body.endswith(b";") or sum_char != checksum(body[:-1]):
                self.stats.checksum_errors += 1
                raise ChecksumError(self.port, f"{command.decode()} line {line!r} fails its checksum")
            key, _, value = body[:-1].decode("ascii", "replace").partition(":")
            info[key] = value

    def _simple_command(self, command: bytes, accept: tuple[str, ...]) -> str:
        in_flight = self.streaming  # scans already sent when QT/RS goes out are skipped, not garbage
        self.link.write(command + b"\n")
        self._read_echo(command, stale_is_garbage=not in_flight)
        status = self._read_status(command.decode())
        self._read_blank(f"{command.decode()} reply")
        if status not in accept:
            meaning = {"01": "unable to control due to laser malfunction"}.get(status, status_meaning(status))
            raise DeviceStatusError(self.port, f"{command.decode()} refused: status {status} ({meaning})", status)
        return status

    def laser_on(self) -> None:
        self._simple_command(b"BM", ("00", "02"))  # 02: laser already on

    def laser_off(self) -> None:
        """QT: laser off, and stops continuous scanning."""
        self._want_stream = False
        try:
            self._simple_command(b"QT", ("00",))
        finally:
            self.streaming = False

    def reset(self) -> None:
        """RS: laser off, settings and the internal timer back to power-on values."""
        self._want_stream = False
        try:
            self._simple_command(b"RS", ("00",))
        finally:
            self.streaming = False
        self._last_raw_ts = None

    def _request(self, continuous: bool) -> _Request:
        kind = {(True, 3): b"MD", (True, 2): b"MS", (False, 3): b"GD", (False, 2): b"GS"}[(continuous, self.encoding)]
        params = b"%04d%04d%02d" % (self.first_step, self.last_step, self.cluster)
        if continuous:
            params += b"0" + b"00"  # scan interval 0, number of scans 00 = until QT
        return _Request(kind, self.first_step, self.last_step, self.cluster, self.encoding, params)

    def start(self) -> None:
        """Continuous scanning (MD/MS). The sensor switches its laser on by itself."""
        req = self._request(continuous=True)
        self.link.drain()
        self.link.write(req.command + req.params + b"\n")
        self._read_echo(req.command + req.params)
        status = self._read_status(req.command.decode())
        self._read_blank(f"{req.command.decode()} reply")
        if status != "00":
            raise DeviceStatusError(
                self.port, f"{req.command.decode()} refused: status {status} ({status_meaning(status)})", status
            )
        self._stream = req
        self.streaming = self._want_stream = True
        self._pending = None

    def stop(self) -> None:
        """QT, skipping the scan data still in flight."""
        self.laser_off()

    def read_scan(self) -> Scan:
        """The next complete, checksum-clean scan of the stream; corrupt or partial scans are dropped and counted."""
        if not self.streaming:
            raise DriverError(self.port, "read_scan() needs start() first")
        req = self._stream
        deadline = self.timer.now() + self.timeout
        while True:
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                raise DeviceTimeout(
                    self.port,
                    f"no complete scan within {self.timeout} s "
                    f"(dropped {self.stats.dropped_scans}, last: {self.stats.last_drop_reason or 'none'})",
                )
            try:
                line = self._pending or self.link.read_line("scan echo", timeout=remaining, max_len=256)
            except DeviceTimeout:
                continue  # the deadline check above reports it
            self._pending = None
            body = line.rstrip(b"\n")
            if not (body.startswith(req.command + req.params[:10]) and len(body) >= 15):
                self.stats.garbage_lines += 1
                self.stats.last_garbage = line[:80]
                continue
            try:
                return self._read_scan_body(req, scan_status=True, deadline=deadline)
            except (ChecksumError, ProtocolError) as exc:
                self.stats.dropped_scans += 1
                self.stats.last_drop_reason = str(exc)
                self.log.warning("dropped a scan: %s", exc)

    def read_latest_scan(self) -> Scan:
        """The newest complete scan: older scans already waiting in the buffer are read and skipped
        (latest wins: a control loop that fell behind must not steer on old scans)."""
        scan = self.read_scan()
        while self.link.available() >= self._scan_bytes():
            scan = self.read_scan()
            self.stats.stale_skipped += 1
        return scan

    def _scan_bytes(self) -> int:
        """Bytes of one complete scan message of the running stream."""
        req = self._stream
        data = req.count * req.width
        lines = math.ceil(data / DATA_BLOCK)
        echo = 2 + len(req.params) + 1
        return echo + 4 + 6 + data + 2 * lines + 1

    def get_scan(self) -> Scan:
        """One-shot GD/GS: the latest scan (the laser must be on: `laser_on()`)."""
        if self.streaming:
            raise DriverError(self.port, "get_scan() while streaming: call stop() first")
        req = self._request(continuous=False)
        self.link.drain()
        self.link.write(req.command + req.params + b"\n")
        self._read_echo(req.command + req.params)
        return self._read_scan_body(req, scan_status=False, deadline=self.timer.now() + self.timeout)

    def _read_scan_body(self, req: _Request, scan_status: bool, deadline: float) -> Scan:
        what = req.command.decode()
        status = self._read_status(what)
        ok = "99" if scan_status else "00"
        if status != ok:
            if status == "98":  # the sensor recovered; its next scan follows
                self.log.info("URG on %s resumed after a laser check", self.port)
                raise ProtocolError(self.port, "status 98: sensor resumed, scan skipped")
            self._read_blank(f"{what} error reply")
            self.streaming = False
            raise DeviceStatusError(
                self.port, f"{what} scan failed: status {status} ({status_meaning(status)})", status
            )
        ts_line = self.link.read_line(f"{what} timestamp").rstrip(b"\n")
        if len(ts_line) != 5:
            raise ProtocolError(self.port, f"{what}: timestamp line {ts_line!r} is not 4 characters + checksum")
        if ts_line[4] != checksum(ts_line[:4]):
            self.stats.checksum_errors += 1
            raise ChecksumError(self.port, f"{what}: timestamp line {ts_line!r} fails its checksum")
        raw_ts = decode(ts_line[:4])
        payload = bytearray()
        expected = req.count * req.width
        while True:
            remaining = max(deadline - self.timer.now(), 0.001)
            line = self.link.read_line(f"{what} data", timeout=remaining, max_len=256)
            if line == b"\n":
                break
            body = line.rstrip(b"\n")
            if body.startswith(req.command + req.params[:10]) or body[:2] in (b"QT", b"BM", b"RS") and len(body) < 8:
                # The echo of a new reply: this scan was cut short. Keep the line for the caller.
                # (A data block can start with "MD" by chance, never with a whole echo.)
                self._pending = line
                raise ProtocolError(self.port, f"{what}: scan cut short after {len(payload)} of {expected} bytes")
            if len(body) > DATA_BLOCK + 1 or len(body) < 2:
                self.stats.checksum_errors += 1
                self._skip_to_blank(deadline)
                raise ProtocolError(self.port, f"{what}: data line of {len(body)} bytes, at most {DATA_BLOCK + 1}")
            block, sum_char = body[:-1], body[-1]
            if sum_char != checksum(block):
                self.stats.checksum_errors += 1
                self._skip_to_blank(deadline)
                raise ChecksumError(self.port, f"{what}: data line {len(payload) // DATA_BLOCK + 1} fails its checksum")
            payload += block
        if len(payload) != expected:
            raise ProtocolError(self.port, f"{what}: scan has {len(payload)} data bytes, expected {expected}")
        try:
            ranges = decode_ranges(bytes(payload), req.width)
        except ValueError as exc:
            raise ProtocolError(self.port, f"{what}: {exc}") from exc
        self.stats.scans += 1
        self._seq += 1
        return Scan(
            ranges, req.first, req.cluster, raw_ts, self._unwrap(raw_ts), self.clock(), self._seq, time.monotonic()
        )

    def _skip_to_blank(self, deadline: float) -> None:
        """After a bad line, drop the rest of that scan (up to its empty line or the next echo)."""
        while self.timer.now() < deadline:
            try:
                line = self.link.read_line(
                    "rest of a corrupt scan", timeout=max(deadline - self.timer.now(), 0.001), max_len=256
                )
            except DeviceTimeout:
                return
            if line == b"\n":
                return
            if self._stream_echo(line):
                self._pending = line
                return

    def _stream_echo(self, line: bytes) -> bool:
        req = getattr(self, "_stream", None)
        return req is not None and line.startswith(req.command + req.params[:10])

    def _unwrap(self, raw_ts: int) -> float:
        if self._last_raw_ts is not None and raw_ts < self._last_raw_ts - TIMESTAMP_WRAP_MS // 2:
            self._wraps += 1
            self.stats.timestamp_wraps += 1
        self._last_raw_ts = raw_ts
        return (self._wraps * TIMESTAMP_WRAP_MS + raw_ts) / 1000.0
