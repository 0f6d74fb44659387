"""The firmware over its serial port: the HELLO handshake, commands out, telemetry and replies in.

One reader thread per connection decodes every frame; a serial error or silence marks the link lost.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import TYPE_CHECKING, Protocol

import serial

from curlnav.drivers._link import close_quietly
from curlnav.protocol import PROTOCOL_VERSION, Hello, HelloReply, StreamDecoder, Telemetry, encode, next_seq
from curlnav.runtime.clock import WallClock

if TYPE_CHECKING:  # the cycle brings in the planners and their compiled kernels: not for a port
    from curlnav.runtime.cycle import WheelCommand

log = logging.getLogger("curlnav.runtime")


class ReadablePort(Protocol):
    """What the reader thread uses of a serial port (pyserial's, or one that wraps it)."""

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...


class FirmwareLinkLost(RuntimeError):
    pass


class FirmwarePort:
    """The firmware over its serial port: HELLO handshake, commands out, telemetry in.

    A reader thread decodes everything the firmware sends; telemetry goes to `on_telemetry(t,
    msg)`. Any serial error marks the link lost (`connected` False) until `connect()` works."""

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        on_telemetry=None,
        handshake_timeout_s: float = 1.0,
        silence_s: float = 0.5,
        clock=None,
    ):
        self.port, self.baudrate = port, baudrate
        self.on_telemetry = on_telemetry or (lambda t, m: None)
        self.handshake_timeout_s = handshake_timeout_s
        self.silence_s = silence_s  # the firmware streams telemetry; this long without a byte: lost
        self.clock = clock or WallClock()
        self.last_rx = 0.0
        self.tx_bytes = 0  # written to the port, in all (across reconnects)
        self.rx_bytes = 0  # read from the port and fully processed, in all
        self._rx_done = threading.Condition()
        self._replies: deque = deque(maxlen=256)
        self.seq = 0
        self.hello: HelloReply | None = None
        self.handshakes = 0
        self.telemetry_count = 0
        self.telemetry_rejected = 0
        self.bad_frames = 0
        self.last_error = ""
        self._ser: serial.Serial | None = None
        self._reader: threading.Thread | None = None
        self._stop = threading.Event()
        self._hello_seen = threading.Event()
        self._lock = threading.Lock()

    @property
    def connected(self) -> bool:
        if self._ser is None or self.hello is None:
            return False
        if self.clock.now() - self.last_rx > self.silence_s:
            self._lost(f"no byte from the firmware for {self.silence_s:g} s")
            return False
        return True

    def connect(self) -> HelloReply:
        """Open the port and handshake; FirmwareLinkLost if either fails."""
        self.close()
        try:
            self._ser = serial.Serial(self.port, self.baudrate, timeout=0.02)
        except (serial.SerialException, OSError) as exc:
            self._ser = None
            raise FirmwareLinkLost(f"{self.port}: cannot open: {exc}") from None
        self._stop.clear()
        self._hello_seen.clear()
        self._reader = threading.Thread(target=self._read_loop, args=(self._ser,), daemon=True)
        self._reader.start()
        deadline = self.clock.now() + self.handshake_timeout_s
        while self.clock.now() < deadline:
            self._write(encode(Hello(PROTOCOL_VERSION), self._next()))
            if self.clock.wait(self._hello_seen, 0.1) and (reply := self.hello) is not None:
                self.handshakes += 1
                return reply
        self.close()
        raise FirmwareLinkLost(f"{self.port}: no HELLO_REPLY within {self.handshake_timeout_s:g} s")

    def _next(self) -> int:
        seq = self.seq
        self.seq = next_seq(seq)
        return seq

    def _write(self, data: bytes) -> None:
        ser = self._ser
        if ser is None:
            raise FirmwareLinkLost(f"{self.port}: not connected")
        try:
            with self._lock:
                ser.write(data)
                self.tx_bytes += len(data)
        except (serial.SerialException, OSError) as exc:
            self._lost(f"write failed: {exc}")
            raise FirmwareLinkLost(f"{self.port}: {self.last_error}") from None

    def send_message(self, msg) -> int:
        """Write any host-to-firmware message now; returns its sequence number."""
        seq = self._next()
        self._write(encode(msg, seq))
        return seq

    def replies(self) -> list:
        """The reply frames (not telemetry) received since the last call, oldest first."""
        out = []
        while self._replies:
            out.append(self._replies.popleft())
        return out

    def send(self, command: WheelCommand) -> int:
        """Write one command frame now; returns its sequence number."""
        if not self.connected:
            raise FirmwareLinkLost(f"{self.port}: not connected ({self.last_error or 'no handshake'})")
        seq = self._next()
        self._write(command.frame(seq))
        return seq

    def _lost(self, why: str) -> None:
        self.last_error = why
        self.hello = None

    def _read_loop(self, ser: ReadablePort) -> None:
        decoder = StreamDecoder()
        while not self._stop.is_set():
            try:
                # the first byte (waiting up to the timeout), then whatever else is there:
                # read(n) alone would sit out the timeout until n bytes came
                data = ser.read(1)
                if data and ser.in_waiting:
                    data += ser.read(ser.in_waiting)
            except (serial.SerialException, OSError, TypeError) as exc:
                if not self._stop.is_set():
                    self._lost(f"read failed: {exc}")
                return
            if not data:
                continue
            now = self.clock.now()
            self.last_rx = now
            latest = None
            for frame in decoder.feed(data):
                msg = frame.message
                if isinstance(msg, Telemetry):
                    self.telemetry_count += 1
                    latest = msg
                elif isinstance(msg, HelloReply):
                    self.hello = msg
                    self._hello_seen.set()
                else:  # ACK, NACK, CONFIG, CALIBRATION, STATUS: for whoever made a request
                    self._replies.append(frame)
            # the tick counters are cumulative: of frames that arrived together, the newest
            # says all (and they would share one arrival time)
            if latest is not None:
                try:
                    self.on_telemetry(now, latest)
                except Exception as exc:  # noqa: BLE001 - counted; the reader goes on
                    self.telemetry_rejected += 1
                    log.warning("telemetry rejected: %s", exc)
            self.bad_frames = sum(decoder.errors.values())  # counted and dropped, never silent
            with self._rx_done:
                self.rx_bytes += len(data)
                self._rx_done.notify_all()

    def wait_processed(self, total: int, timeout: float) -> bool:
        """Block until `total` bytes (counted over the port's life) have been read and handled:
        a lockstep simulation's way of knowing the firmware's output of a step has arrived."""
        with self._rx_done:
            return self._rx_done.wait_for(lambda: self.rx_bytes >= total, timeout)

    def close(self) -> None:
        self._stop.set()
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=1.0)
        self._reader = None
        if self._ser is not None:
            close_quietly(self._ser)
        self._ser = None
        self.hello = None
