"""Decawave DWM1001 (UWB tag) driver over UART: the TLV API's dwm_pos_get and dwm_node_id_get,
and the shell's lep/lec.

TLV API (DWM1001 Firmware API Guide): the host sends type 0x02, length 0x00 (dwm_pos_get); the
module answers a return-value TLV 0x40 0x01 <err> and, when err is 0, a position TLV 0x41 0x0D
with x, y, z as int32 little-endian millimetres and a quality factor byte (0..100).
dwm_node_id_get (type 0x30, length 0) is answered 0x40 0x01 <err> and a node id TLV 0x4E 0x08
with the module's 64-bit UWB address, little-endian; the tag id the shell shows is its low 16 bits.
Shell mode: two Enters within a second switch the UART to a text shell (prompt "dwm> "); `lep`
streams "POS,x,y,z,qf" lines (metres), `lec` "DIST,n,AN0,id,x,y,z,d,...,POS,x,y,z,qf" lines;
an Enter stops the stream, `quit` returns to the TLV API.
"""

from __future__ import annotations

import logging
import math
import struct
import time
from dataclasses import dataclass
from typing import Callable

from curlnav.drivers._link import WALL, Device, SerialLink, reopen
from curlnav.drivers.errors import DeviceDisconnected, DeviceStatusError, DeviceTimeout, DriverError, ProtocolError

TLV_POS_GET = bytes([0x02, 0x00])
TLV_NODE_ID_GET = bytes([0x30, 0x00])
TLV_RET_VAL = 0x40
TLV_POS = 0x41
TLV_NODE_ID = 0x4E
POS_LENGTH = 13
NODE_ID_LENGTH = 8
ERRORS = {
    1: "unknown command or broken TLV frame",
    2: "internal error",
    3: "invalid parameter",
    4: "busy",
    5: "operation not permitted",
}
PROMPT = b"dwm> "
ENTER = b"\r"


@dataclass(frozen=True)
class UwbPosition:
    x_m: float
    y_m: float
    z_m: float
    quality: int  # 0..100
    host_time: float


@dataclass
class DwmStats:
    positions: int = 0
    bad_lines: int = 0
    lines_without_position: int = 0
    stale_skipped: int = 0


class Dwm1001(Device):
    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        timeout: float = 0.5,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
        timer=WALL,
    ):
        self.log = logger or logging.getLogger("curlnav.drivers.dwm1001")
        self.clock = clock  # stamps positions; a simulation passes its own time
        self.timer = timer  # deadlines and waits (`curlnav.drivers._link.WallTimer`)
        self.link = SerialLink(port, baudrate, timeout, self.log, timer)
        self.port = port
        self.timeout = timeout
        self.shell = False
        self.streaming: str | None = None
        self.stats = DwmStats()

    # -- life cycle ------------------------------------------------------------------------------
    def open(self) -> "Dwm1001":
        self.link.open()
        self.link.drain()
        self.shell = False
        self.streaming = None
        return self

    def close(self) -> None:
        self.link.close()

    def reconnect(self, attempts: int = 20, delay: float = 0.1) -> None:
        """Reopen after an unplug; a shell stream that was running is started again."""
        stream = self.streaming

        def attempt() -> None:
            self.open()
            if stream:
                self.start_stream(stream)

        try:
            reopen(self.link, attempt, attempts, delay)
        except DeviceDisconnected:
            self.streaming = stream
            raise

    # -- TLV API -----------------------------------------------------------------------------------
    def pos_get(self) -> UwbPosition:
        if self.shell:
            raise DriverError(self.port, "pos_get() is a TLV call: leave the shell first (exit_shell())")
        self.link.drain()
        self.link.write(TLV_POS_GET)
        t, n, err = self.link.read_exact(3, "dwm_pos_get return value")
        if t != TLV_RET_VAL or n != 1:
            self.link.drain(quiet=0.01)
            raise ProtocolError(self.port, f"dwm_pos_get: expected return value TLV 0x40 0x01, got {t:#04x} {n:#04x}")
        if err:
            raise DeviceStatusError(
                self.port, f"dwm_pos_get failed: error {err} ({ERRORS.get(err, 'unknown error')})", err
            )
        t, n = self.link.read_exact(2, "dwm_pos_get position header")
        if t != TLV_POS or n != POS_LENGTH:
            self.link.drain(quiet=0.01)
            raise ProtocolError(self.port, f"dwm_pos_get: expected position TLV 0x41 0x0d, got {t:#04x} {n:#04x}")
        x, y, z, qf = struct.unpack("<iiiB", self.link.read_exact(POS_LENGTH, "dwm_pos_get position"))
        if qf > 100:
            raise ProtocolError(self.port, f"dwm_pos_get: quality factor {qf} is above 100")
        self.stats.positions += 1
        return UwbPosition(x / 1000.0, y / 1000.0, z / 1000.0, qf, self.clock())

    def node_id(self) -> int:
        """dwm_node_id_get: the module's 64-bit UWB address (its tag id is the low 16 bits)."""
        if self.shell:
            raise DriverError(self.port, "node_id() is a TLV call: leave the shell first (exit_shell())")
        self.link.drain()
        self.link.write(TLV_NODE_ID_GET)
        t, n, err = self.link.read_exact(3, "dwm_node_id_get return value")
        if t != TLV_RET_VAL or n != 1:
            self.link.drain(quiet=0.01)
            raise ProtocolError(
                self.port, f"dwm_node_id_get: expected return value TLV 0x40 0x01, got {t:#04x} {n:#04x}"
            )
        if err:
            raise DeviceStatusError(
                self.port, f"dwm_node_id_get failed: error {err} ({ERRORS.get(err, 'unknown error')})", err
            )
        t, n = self.link.read_exact(2, "dwm_node_id_get node id header")
        if t != TLV_NODE_ID or n != NODE_ID_LENGTH:
            self.link.drain(quiet=0.01)
            raise ProtocolError(self.port, f"dwm_node_id_get: expected node id TLV 0x4e 0x08, got {t:#04x} {n:#04x}")
        return int.from_bytes(self.link.read_exact(NODE_ID_LENGTH, "dwm_node_id_get node id"), "little")

    # -- shell mode ----------------------------------------------------------------------------------
    def enter_shell(self) -> None:
        self.link.drain()
        self.link.write(ENTER)
        self.timer.sleep(0.05)  # two Enters within one second: well inside it
        self.link.write(ENTER)
        self._read_to_prompt("shell prompt after two Enters")
        self.shell = True

    def _read_to_prompt(self, what: str) -> bytes:
        deadline = self.timer.now() + self.timeout
        buf = bytearray()
        while not buf.endswith(PROMPT):
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                raise DeviceTimeout(self.port, f"no {what} within {self.timeout} s, got {bytes(buf[-60:])!r}")
            buf += self.link.read_exact(1, what, timeout=remaining)
        return bytes(buf)

    def start_stream(self, command: str = "lep") -> None:
        if command not in ("lep", "lec"):
            raise ValueError(f"stream command must be 'lep' or 'lec', got {command!r}")
        if not self.shell:
            self.enter_shell()
        self.link.write(command.encode() + ENTER)
        echo = self.link.read_line(f"echo of {command}")
        if command.encode() not in echo:
            raise ProtocolError(self.port, f"shell did not echo {command!r}: {echo!r}")
        self.streaming = command

    def stop_stream(self) -> None:
        self.link.write(ENTER)
        self._read_to_prompt("prompt after stopping the stream")
        self.streaming = None

    def exit_shell(self) -> None:
        if self.streaming:
            self.stop_stream()
        self.link.write(b"quit" + ENTER)
        self.link.read_line("echo of quit")
        self.timer.sleep(0.05)
        self.link.drain()
        self.shell = False

    def read_position(self) -> UwbPosition:
        """The next position of the lep/lec stream; malformed lines are counted and dropped."""
        if not self.streaming:
            raise DriverError(self.port, "read_position() needs start_stream() first")
        deadline = self.timer.now() + self.timeout
        while True:
            remaining = deadline - self.timer.now()
            if remaining <= 0:
                raise DeviceTimeout(
                    self.port,
                    f"no position line within {self.timeout} s "
                    f"({self.stats.bad_lines} bad, {self.stats.lines_without_position} without position)",
                )
            try:
                line = self.link.read_line(f"{self.streaming} line", timeout=remaining, max_len=1024)
            except DeviceTimeout:
                continue
            text = line.decode("ascii", "replace").strip()
            if not text:
                continue
            try:
                pos = parse_position_line(text)
            except ValueError as exc:
                self.stats.bad_lines += 1
                self.log.warning("%s: dropped shell line: %s", self.port, exc)
                continue
            if pos is None:
                self.stats.lines_without_position += 1
                continue
            self.stats.positions += 1
            return UwbPosition(*pos, self.clock())

    def read_latest_position(self) -> UwbPosition:
        """The newest position of the stream: lines already waiting are read and the older skipped."""
        pos = self.read_position()
        while self.link.line_waiting():
            try:
                pos = self.read_position()
            except DeviceTimeout:  # the waiting line was not a position after all
                break
            self.stats.stale_skipped += 1
        return pos


def parse_position_line(text: str) -> tuple[float, float, float, int] | None:
    """(x, y, z, qf) of a lep or lec line; None for a lec line without a position; ValueError if malformed."""
    fields = text.split(",")
    if fields[0] == "DIST":
        try:
            n = int(fields[1])
        except (IndexError, ValueError):
            raise ValueError(f"DIST line without an anchor count: {text!r}") from None
        if len(fields) < 2 + 6 * n:
            raise ValueError(f"DIST line announces {n} anchors but is {len(fields)} fields long: {text!r}")
        for i in range(n):
            name, ident, *numbers = fields[2 + 6 * i : 8 + 6 * i]
            try:
                int(ident, 16)
                [float(v) for v in numbers]
            except ValueError:
                raise ValueError(f"malformed anchor {i} in {text!r}") from None
            if name != f"AN{i}":
                raise ValueError(f"anchor {i} is named {name!r} in {text!r}")
        rest = fields[2 + 6 * n :]
        if not rest:
            return None
        fields = rest
    if fields[0] != "POS" or len(fields) != 5:
        raise ValueError(f"expected POS,x,y,z,qf: {text!r}")
    try:
        x, y, z = (float(v) for v in fields[1:4])
        qf = int(fields[4])
    except ValueError:
        raise ValueError(f"non-numeric field in {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z)) or not 0 <= qf <= 100:
        raise ValueError(f"position or quality out of range in {text!r}")
    return x, y, z, qf
