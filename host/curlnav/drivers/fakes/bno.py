"""A fake Bosch BNO055 on a pty: its UART register protocol over a register map with fusion output.

Heading comes from `heading_fn(t) -> degrees` (compass convention, clockwise), filled into the
Euler and quaternion registers whenever the chip is in a fusion mode; `motion_fn(t) -> (turn
rates rad/s, acceleration m/s^2)`, each (x, y, z) in the chip's frame, fills the gyroscope and
accelerometer registers (default: at rest, level: no rates, gravity on z). The calibration offsets
(0x55..0x6A) are writable only in CONFIG mode, as on the chip.
Faults: bus_over_run, read_fail, write_fail, truncated, bad_header, wrong_chip_id; `silent`,
`unplug()`, `replug()` from the pty base.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from curlnav.drivers import bno055 as b
from curlnav.drivers.fakes.pty import PtyDevice

FUSION_MODES = range(0x08, 0x0D)  # IMU, COMPASS, M4G, NDOF_FMC_OFF, NDOF
READ_ONLY = set(range(0x00, 0x07)) | set(range(0x08, 0x38)) | {0x39, 0x3A}
GRAVITY = 9.80665  # m/s^2
CHAR_TIMEOUT_S = 0.05  # a command left incomplete this long is answered RECEIVE_CHARACTER_TIMEOUT


class FakeBno055(PtyDevice):
    FAULTS = frozenset({"bus_over_run", "read_fail", "write_fail", "truncated", "bad_header", "wrong_chip_id"})

    def __init__(
        self,
        heading_fn: Callable[[float], float] = lambda t: 0.0,
        calib_stat: int = 0xFF,
        name: str = "bno",
        motion_fn: Callable[[float], tuple] | None = None,
    ):
        super().__init__(name)
        self.heading_fn = heading_fn
        self.motion_fn = motion_fn or (lambda t: ((0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
        self.calib_stat = calib_stat
        self.requests: list[bytes] = []
        self.reset()

    def reset(self) -> None:
        self.regs = bytearray(0x80)
        self.regs[0x00:0x07] = bytes([0xA0, 0xFB, 0x32, 0x0F, 0x11, 0x03, 0x15])
        self.regs[b.OPR_MODE] = 0x1C  # power-on: CONFIG mode (low nibble 0)
        self.regs[b.UNIT_SEL] = 0x80
        self.regs[0x67] = 0xE8  # ACC_RADIUS default 1000 (0x03E8)
        self.regs[0x68] = 0x03
        self.regs[0x69] = 0xE0  # MAG_RADIUS 480
        self.regs[0x6A] = 0x01
        self._rx = bytearray()
        self._rx_since = 0.0
        self._t0 = time.monotonic()

    @property
    def mode(self) -> int:
        return self.regs[b.OPR_MODE] & 0x0F

    def _refresh(self) -> None:
        """Fill the output registers as the fusion core would, at the moment of a read."""
        fusing = self.mode in FUSION_MODES
        self.regs[b.CALIB_STAT] = self.calib_stat if fusing else 0
        self.regs[b.SYS_STATUS] = 5 if fusing else 0  # 5: sensor fusion algorithm running
        if not fusing:
            self.regs[b.ACC_DATA : b.QUA_DATA + 8] = bytes(b.MOTION_LENGTH)
            return
        t = time.monotonic() - self._t0
        rates, acc = self.motion_fn(t)
        self.regs[b.ACC_DATA : b.ACC_DATA + 6] = _words(v * b.ACC_LSB_PER_MPS2 for v in acc)
        self.regs[b.GYR_DATA : b.GYR_DATA + 6] = _words(math.degrees(v) * b.GYR_LSB_PER_DPS for v in rates)
        heading = self.heading_fn(t) % 360.0
        eul = [round(heading * 16) % 5760, 0, 0]
        self.regs[b.EUL_DATA : b.EUL_DATA + 6] = b"".join(v.to_bytes(2, "little", signed=True) for v in eul)
        yaw = -math.radians(heading)  # counter-clockwise rotation about z
        q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        self.regs[b.QUA_DATA : b.QUA_DATA + 8] = b"".join(
            round(v * (1 << 14)).to_bytes(2, "little", signed=True) for v in q
        )

    def on_receive(self, data: bytes) -> None:
        if not self._rx:
            self._rx_since = time.monotonic()
        self._rx += data
        while self._rx:
            if self._rx[0] != b.START:
                self._rx.pop(0)
                self.send(bytes([b.STATUS, b.WRONG_START_BYTE]))
                continue
            if len(self._rx) < 4:
                return
            op, reg, n = self._rx[1], self._rx[2], self._rx[3]
            need = 4 + (n if op == b.WRITE else 0)
            if len(self._rx) < need:
                return
            frame = bytes(self._rx[:need])
            del self._rx[:need]
            self._rx_since = time.monotonic()
            self.requests.append(frame)
            self._handle(op, reg, n, frame[4:])

    def on_tick(self, now: float) -> None:
        if self._rx and now - self._rx_since > CHAR_TIMEOUT_S:
            self._rx.clear()
            self.send(bytes([b.STATUS, b.RECEIVE_CHARACTER_TIMEOUT]))

    def _status(self, code: int) -> None:
        self.send(bytes([b.STATUS, code]))

    def _handle(self, op: int, reg: int, n: int, data: bytes) -> None:
        if op not in (b.READ, b.WRITE):
            return self._status(b.WRONG_START_BYTE)
        if n == 0:
            return self._status(b.MIN_LENGTH_ERROR)
        if n > b.MAX_LENGTH:
            return self._status(b.MAX_LENGTH_ERROR)
        if reg + n > len(self.regs):
            return self._status(b.REGMAP_INVALID_ADDRESS)
        if self.take_fault("bus_over_run"):
            return self._status(b.BUS_OVER_RUN_ERROR)
        if op == b.READ:
            if self.take_fault("read_fail"):
                return self._status(b.READ_FAIL)
            self._refresh()
            out = bytearray(self.regs[reg : reg + n])
            if reg == b.CHIP_ID and self.take_fault("wrong_chip_id"):
                out[0] = 0x55
            reply = bytes([b.READ_OK, n]) + bytes(out)
            if self.take_fault("bad_header"):
                reply = bytes([0x5A]) + reply[1:]
            if self.take_fault("truncated"):
                reply = reply[: 2 + n // 2]
            return self.send(reply)
        if self.take_fault("write_fail"):
            return self._status(b.WRITE_FAIL)
        span = set(range(reg, reg + n))
        if span & READ_ONLY:
            return self._status(b.REGMAP_WRITE_DISABLED)
        if span & set(range(b.OFFSETS, b.OFFSETS + b.OFFSETS_LENGTH)) and self.mode != b.MODE_CONFIG:
            return self._status(b.REGMAP_WRITE_DISABLED)
        self.regs[reg : reg + n] = data
        if reg <= b.OPR_MODE < reg + n:
            self.regs[b.OPR_MODE] = 0x10 | (self.regs[b.OPR_MODE] & 0x0F)
        self._status(b.WRITE_SUCCESS)


def _words(values) -> bytes:
    """int16 little-endian registers, saturated as the chip's are."""
    return b"".join(max(-32768, min(32767, round(v))).to_bytes(2, "little", signed=True) for v in values)
