"""A fake Decawave DWM1001 tag on a pty: the TLV API's dwm_pos_get and dwm_node_id_get, and the
shell's lep/lec streams.

Positions come from `position_fn(t) -> (x, y, z) metres` with a fixed quality factor; four
anchors are reported in lec lines. Faults: error_status (TLV err 2, internal error), busy
(err 4), truncated (TLV reply cut short), corrupt_line (a malformed shell line), no_position
(a lec line with distances but no position); `silent`, `unplug()`, `replug()` from the base.
As on the module, a TLV request is what arrives in one burst: bytes that do not make a whole
request once the line has been idle for 25/32768 s are answered "broken TLV frame" and dropped.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from curlnav.drivers.fakes.pty import PtyDevice

ANCHORS = [(0x1151, (0.0, 0.0, 1.5)), (0x1152, (6.0, 0.0, 1.5)), (0x1153, (6.0, 6.0, 1.5)), (0x1154, (0.0, 6.0, 1.5))]
NODE_ID = 0xDECA0000C0A2591A  # the module's 64-bit UWB address; its tag id is the low 16 bits
UART_GAP_S = 25 / 32768  # the module's UART hands a burst to the API after this much silence
BANNER = b"\r\nDWM1001 TWR Real Time Location System (fake)\r\n\r\nHelp      :  ? or help\r\n\r\ndwm> "


class FakeDwm1001(PtyDevice):
    FAULTS = frozenset({"error_status", "busy", "truncated", "corrupt_line", "no_position"})

    def __init__(
        self,
        position_fn: Callable[[float], tuple[float, float, float]] = lambda t: (1.0, 2.0, 0.1),
        quality: int = 87,
        rate_hz: float = 10.0,
        name: str = "dwm",
        node_id: int = NODE_ID,
    ):
        super().__init__(name)
        self.position_fn = position_fn
        self.node_id = node_id
        self.quality = quality
        self.rate_hz = rate_hz
        self.reset()

    def reset(self) -> None:
        self.shell = False
        self._rx = bytearray()
        self._rx_at = 0.0
        self._line = bytearray()
        self._first_enter: float | None = None
        self.stream: str | None = None
        self._next = 0.0
        self._t0 = time.monotonic()
        self.tlv_requests: list[bytes] = []
        self.shell_commands: list[str] = []

    def _position(self) -> tuple[float, float, float]:
        return self.position_fn(time.monotonic() - self._t0)

    # -- TLV ---------------------------------------------------------------------------------------
    def on_receive(self, data: bytes) -> None:
        if self.shell:
            for byte in data:
                self._shell_byte(byte)
            return
        self._rx += data
        self._rx_at = time.monotonic()
        while self._rx:
            if self._rx[0] == 0x0D:
                # An Enter: a second one within a second switches to the shell.
                now = time.monotonic()
                del self._rx[0]
                if self._first_enter is not None and now - self._first_enter <= 1.0:
                    self._first_enter = None
                    self.shell = True
                    self._rx.clear()
                    self.send(BANNER)
                    return
                self._first_enter = now
                continue
            if len(self._rx) < 2 or len(self._rx) < 2 + self._rx[1]:
                return
            n = self._rx[1]
            frame = bytes(self._rx[: 2 + n])
            del self._rx[: 2 + n]
            self.tlv_requests.append(frame)
            self._tlv(frame)

    def _tlv(self, frame: bytes) -> None:
        if frame == b"\x30\x00":  # dwm_node_id_get
            self.send(bytes([0x40, 0x01, 0x00, 0x4E, 0x08]) + self.node_id.to_bytes(8, "little"))
            return
        if frame != b"\x02\x00":
            self.send(bytes([0x40, 0x01, 0x01]))  # unknown command or broken TLV frame
            return
        if self.take_fault("error_status"):
            self.send(bytes([0x40, 0x01, 0x02]))
            return
        if self.take_fault("busy"):
            self.send(bytes([0x40, 0x01, 0x04]))
            return
        x, y, z = self._position()
        reply = bytes([0x40, 0x01, 0x00, 0x41, 0x0D]) + struct.pack(
            "<iiiB", round(x * 1000), round(y * 1000), round(z * 1000), self.quality
        )
        if self.take_fault("truncated"):
            reply = reply[:11]
        self.send(reply)

    # -- shell -------------------------------------------------------------------------------------
    def _shell_byte(self, byte: int) -> None:
        if byte == 0x0D:
            line = self._line.decode("ascii", "replace").strip()
            self._line.clear()
            # The new state is in place before the end of the echo goes out, so whatever the
            # host sends after seeing it meets the new mode.
            self.send(b"\r\n" + self._shell_command(line))
            return
        self._line.append(byte)
        self.send(bytes([byte]))  # the shell echoes what is typed

    def _shell_command(self, line: str) -> bytes:
        """Apply a shell command; returns what the shell prints after the echo."""
        if self.stream and not line:
            self.stream = None
            return b"dwm> "
        self.shell_commands.append(line)
        if line in ("lep", "lec"):
            self.stream = None if self.stream == line else line
            self._next = time.monotonic()
            return b"dwm> " if self.stream is None else b""
        if line == "quit":
            self.shell = False
            self.stream = None
            return b""
        if line == "":
            return b"dwm> "
        return b"Unknown command: " + line.encode() + b"\r\ndwm> "

    def _lec(self, x: float, y: float, z: float, with_pos: bool) -> str:
        fields = ["DIST", str(len(ANCHORS))]
        for i, (ident, (ax, ay, az)) in enumerate(ANCHORS):
            d = ((x - ax) ** 2 + (y - ay) ** 2 + (z - az) ** 2) ** 0.5
            fields += [f"AN{i}", f"{ident:04X}", f"{ax:.2f}", f"{ay:.2f}", f"{az:.2f}", f"{d:.2f}"]
        if with_pos:
            fields += ["POS", f"{x:.2f}", f"{y:.2f}", f"{z:.2f}", str(self.quality)]
        return ",".join(fields)

    def on_tick(self, now: float) -> None:
        if not self.shell and self._rx and now - self._rx_at > UART_GAP_S:
            self._rx.clear()  # a burst that was no whole request: garbage, or a cut-off one
            self.send(bytes([0x40, 0x01, 0x01]))
        if not (self.shell and self.stream) or now < self._next:
            return
        self._next = max(self._next + 1.0 / self.rate_hz, now)
        x, y, z = self._position()
        if self.stream == "lep":
            line = f"POS,{x:.2f},{y:.2f},{z:.2f},{self.quality}"
        else:
            line = self._lec(x, y, z, with_pos=not self.take_fault("no_position"))
        if self.take_fault("corrupt_line"):
            line = line[: len(line) // 2] + "#" + line[len(line) // 2 + 1 :]
        self.send(line.encode() + b"\r\n")
