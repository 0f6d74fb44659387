"""Bosch BNO055 driver over its UART protocol: chip check, NDOF fusion, heading, calibration offsets.

The protocol (BNO055 data sheet, section 4.7): the host sends 0xAA, 0x00 (write) or 0x01 (read),
a register address, a length (1..128) and, for a write, the data. A write is answered 0xEE
<status>; a read 0xBB <length> <data>, or 0xEE <status> on failure. There is no checksum, so
every reply is length-checked, and reads that fail on the bus are retried.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from curlnav.drivers._link import WALL, Device, SerialLink, reopen
from curlnav.drivers.errors import DeviceStatusError, DeviceTimeout, DriverError, ProtocolError

START = 0xAA
WRITE = 0x00
READ = 0x01
READ_OK = 0xBB
STATUS = 0xEE
MAX_LENGTH = 128

# Status codes of 0xEE replies.
WRITE_SUCCESS = 0x01
READ_FAIL = 0x02
WRITE_FAIL = 0x03
REGMAP_INVALID_ADDRESS = 0x04
REGMAP_WRITE_DISABLED = 0x05
WRONG_START_BYTE = 0x06
BUS_OVER_RUN_ERROR = 0x07
MAX_LENGTH_ERROR = 0x08
MIN_LENGTH_ERROR = 0x09
RECEIVE_CHARACTER_TIMEOUT = 0x0A
STATUS_NAMES = {
    WRITE_SUCCESS: "WRITE_SUCCESS",
    READ_FAIL: "READ_FAIL",
    WRITE_FAIL: "WRITE_FAIL",
    REGMAP_INVALID_ADDRESS: "REGMAP_INVALID_ADDRESS",
    REGMAP_WRITE_DISABLED: "REGMAP_WRITE_DISABLED",
    WRONG_START_BYTE: "WRONG_START_BYTE",
    BUS_OVER_RUN_ERROR: "BUS_OVER_RUN_ERROR",
    MAX_LENGTH_ERROR: "MAX_LENGTH_ERROR",
    MIN_LENGTH_ERROR: "MIN_LENGTH_ERROR",
    RECEIVE_CHARACTER_TIMEOUT: "RECEIVE_CHARACTER_TIMEOUT",
}
# Transient conditions worth another attempt; the others are wrong requests.
RETRYABLE = {READ_FAIL, WRITE_FAIL, WRONG_START_BYTE, BUS_OVER_RUN_ERROR, RECEIVE_CHARACTER_TIMEOUT}

# Registers (page 0).
CHIP_ID = 0x00
CHIP_ID_VALUE = 0xA0
PAGE_ID = 0x07
ACC_DATA = 0x08  # x, y, z: int16 LE, 1/100 m/s^2 (gravity included)
GYR_DATA = 0x14  # x, y, z: int16 LE, 1/16 degree per second
EUL_DATA = 0x1A  # heading, roll, pitch: int16 LE, 1/16 degree
QUA_DATA = 0x20  # w, x, y, z: int16 LE, 1/2^14
CALIB_STAT = 0x35
SYS_STATUS = 0x39
SYS_ERR = 0x3A
UNIT_SEL = 0x3B
OPR_MODE = 0x3D
OFFSETS = 0x55  # ACC_OFFSET_X_LSB .. MAG_RADIUS_MSB, writable only in CONFIG mode
OFFSETS_LENGTH = 22

MODE_CONFIG = 0x00
MODE_IMU = 0x08
MODE_NDOF = 0x0C
EUL_LSB_PER_DEG = 16.0
QUA_LSB = float(1 << 14)
ACC_LSB_PER_MPS2 = 100.0
GYR_LSB_PER_DPS = 16.0
# One read of ACC_DATA up to the end of QUA_DATA: acceleration, magnetic field, rates, Euler
# angles and quaternion: the fusion output of one moment, in one transfer.
MOTION_LENGTH = QUA_DATA + 8 - ACC_DATA
# Mode switching times (data sheet table 3-6): to CONFIG 19 ms, from CONFIG 7 ms.
TO_CONFIG_S = 0.019
FROM_CONFIG_S = 0.007


@dataclass(frozen=True)
class CalibrationStatus:
    """CALIB_STAT: 0 (not) to 3 (fully) calibrated, per sensor and for the fusion system."""

    sys: int
    gyr: int
    acc: int
    mag: int

    @classmethod
    def from_byte(cls, b: int) -> "CalibrationStatus":
        return cls((b >> 6) & 3, (b >> 4) & 3, (b >> 2) & 3, b & 3)

    @property
    def fully_calibrated(self) -> bool:
        return min(self.sys, self.gyr, self.acc, self.mag) == 3


@dataclass(frozen=True)
class Orientation:
    """Euler angles as the BNO055 reports them, degrees; heading 0..360 clockwise like a compass."""

    heading_deg: float
    roll_deg: float
    pitch_deg: float
    host_time: float


@dataclass(frozen=True)
class MotionReading:
    """One fusion output read in one transfer, in the chip's own frame and units (the power-on
    unit selection: m/s^2, degrees per second, degrees): the chip's x, y, z axes as printed on
    it, right-handed (default axis map P1). heading_deg is the compass heading (clockwise);
    quaternion (w, x, y, z) is the same orientation as a rotation about z counter-clockwise,
    as REP 103 turns; acceleration includes gravity (+9.8 on z when level)."""

    heading_deg: float
    roll_deg: float
    pitch_deg: float
    quaternion: tuple[float, float, float, float] | None  # None: no fusion solution (not unit)
    gyro_dps: tuple[float, float, float]
    accel_mps2: tuple[float, float, float]
    host_time: float


@dataclass(frozen=True)
class Calibration:
    """The 22 offset/radius bytes (registers 0x55..0x6A), little-endian int16 each."""

    data: bytes

    def __post_init__(self):
        if len(self.data) != OFFSETS_LENGTH:
            raise ValueError(f"BNO055 calibration must be {OFFSETS_LENGTH} bytes, got {len(self.data)}")

    def _words(self) -> list[int]:
        return [int.from_bytes(self.data[i : i + 2], "little", signed=True) for i in range(0, OFFSETS_LENGTH, 2)]

    def fields(self) -> dict:
        w = self._words()
        return {
            "acc_offset": w[0:3],
            "mag_offset": w[3:6],
            "gyr_offset": w[6:9],
            "acc_radius": w[9],
            "mag_radius": w[10],
        }

    def save(self, path: str | Path) -> None:
        doc = {"device": "BNO055", "offsets_hex": self.data.hex(), **self.fields()}
        Path(path).write_text(json.dumps(doc, indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "Calibration":
        path = Path(path)
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: cannot read a BNO055 calibration: {exc}") from exc
        if not isinstance(doc, dict) or doc.get("device") != "BNO055" or "offsets_hex" not in doc:
            raise ValueError(f"{path}: not a BNO055 calibration file (needs device = BNO055 and offsets_hex)")
        try:
            data = bytes.fromhex(doc["offsets_hex"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: offsets_hex is not hexadecimal: {exc}") from exc
        if len(data) != OFFSETS_LENGTH:
            raise ValueError(f"{path}: offsets_hex holds {len(data)} bytes, a BNO055 calibration has {OFFSETS_LENGTH}")
        cal = cls(data)
        f = cal.fields()
        # The data sheet gives the accelerometer radius as +/-1000 LSB and the magnetometer's +/-960.
        if not (0 < f["acc_radius"] <= 1000 and 0 < f["mag_radius"] <= 960):
            raise ValueError(
                f"{path}: radii out of range (acc_radius {f['acc_radius']}, mag_radius {f['mag_radius']}): "
                "a calibration that was never completed?"
            )
        return cal


def quaternion_heading_deg(w: float, x: float, y: float, z: float) -> float:
    """Compass heading (clockwise, degrees 0..360) of the fused quaternion."""
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))  # counter-clockwise
    return (-math.degrees(yaw)) % 360.0


class Bno055(Device):
    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        timeout: float = 0.1,
        logger: logging.Logger | None = None,
        retries: int = 3,
        mode: int = MODE_NDOF,
        clock: Callable[[], float] = time.monotonic,
        timer=WALL,
    ):
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.log = logger or logging.getLogger("curlnav.drivers.bno055")
        self.clock = clock  # stamps readings; a simulation passes its own time
        self.requested_at = math.nan  # when the latest read was asked for (its reading's stamp)
        self.timer = timer  # deadlines and waits (`curlnav.drivers._link.WallTimer`)
        self.link = SerialLink(port, baudrate, timeout, self.log, timer)
        self.port = port
        self.retries = retries
        self.fusion_mode = mode
        self.mode: int | None = None
        self.retried = 0  # transfers that needed more than one attempt

    # -- life cycle ------------------------------------------------------------------------------
    def open(self) -> "Bno055":
        self.link.open()
        self.link.drain()
        chip = self.read(CHIP_ID, 1)[0]
        if chip != CHIP_ID_VALUE:
            raise ProtocolError(self.port, f"chip id is {chip:#04x}, a BNO055 answers {CHIP_ID_VALUE:#04x}")
        self.write(PAGE_ID, b"\x00")
        self.mode = None  # after a power cycle the chip is back in CONFIG mode whatever we last set
        self.set_mode(self.fusion_mode)
        return self

    def close(self) -> None:
        self.link.close()

    def reconnect(self, attempts: int = 20, delay: float = 0.1) -> None:
        """Reopen after an unplug (chip check and fusion mode again); DeviceDisconnected if it stays away."""
        reopen(self.link, self.open, attempts, delay)

    # -- transfers -------------------------------------------------------------------------------
    def _check_length(self, length: int) -> None:
        if not 1 <= length <= MAX_LENGTH:
            raise ValueError(f"BNO055 transfers carry 1..{MAX_LENGTH} bytes, asked for {length}")

    def _attempts(self, what: str, transfer):
        last: DriverError | None = None
        for attempt in range(self.retries + 1):
            try:
                result = transfer()
                if attempt:
                    self.retried += 1
                return result
            except DeviceStatusError as exc:
                if exc.code not in RETRYABLE:
                    raise
                last = exc
            except (DeviceTimeout, ProtocolError) as exc:
                last = exc
            self.log.warning("%s: %s (attempt %d of %d)", what, last, attempt + 1, self.retries + 1)
            self.link.drain(quiet=0.005)  # a late or partial reply must not answer the next request
        assert last is not None  # the loop runs at least once (retries >= 0), each failure sets it
        raise type(last)(
            self.port,
            f"{what} failed after {self.retries + 1} attempts: {_strip_port(last)}",
            *((last.code,) if isinstance(last, DeviceStatusError) else ()),
        )

    def read(self, register: int, length: int) -> bytes:
        self._check_length(length)
        what = f"read of {length} bytes at {register:#04x}"

        def transfer() -> bytes:
            # the chip answers from its data registers as the request arrives: the reading is
            # of this moment, not of the reply's (the reply takes milliseconds, and a busy host
            # reads it later still)
            self.requested_at = self.clock()
            self.link.write(bytes([START, READ, register, length]))
            head = self.link.read_exact(1, f"reply to the {what}")[0]
            if head == STATUS:
                code = self.link.read_exact(1, f"status of the {what}")[0]
                raise DeviceStatusError(
                    self.port, f"{what}: {STATUS_NAMES.get(code, 'unknown status')} ({code:#04x})", code
                )
            if head != READ_OK:
                raise ProtocolError(self.port, f"{what}: reply starts with {head:#04x}, expected 0xbb or 0xee")
            n = self.link.read_exact(1, f"length of the {what}")[0]
            if n != length:
                raise ProtocolError(self.port, f"{what}: reply announces {n} bytes")
            return self.link.read_exact(n, f"data of the {what}")

        return self._attempts(what, transfer)

    def read_block(self, register: int, length: int) -> bytes:
        """Any length, as several transfers of at most 128 bytes."""
        out = bytearray()
        while length > 0:
            n = min(length, MAX_LENGTH)
            out += self.read(register, n)
            register, length = register + n, length - n
        return bytes(out)

    def write(self, register: int, data: bytes) -> None:
        self._check_length(len(data))
        what = f"write of {len(data)} bytes at {register:#04x}"

        def transfer() -> None:
            self.link.write(bytes([START, WRITE, register, len(data)]) + bytes(data))
            head, code = self.link.read_exact(2, f"acknowledge of the {what}")
            if head != STATUS:
                raise ProtocolError(self.port, f"{what}: acknowledge starts with {head:#04x}, expected 0xee")
            if code != WRITE_SUCCESS:
                raise DeviceStatusError(
                    self.port, f"{what}: {STATUS_NAMES.get(code, 'unknown status')} ({code:#04x})", code
                )

        self._attempts(what, transfer)

    # -- the device --------------------------------------------------------------------------------
    def set_mode(self, mode: int) -> None:
        if self.mode == mode:
            return
        self.write(OPR_MODE, bytes([mode]))
        self.timer.sleep(TO_CONFIG_S if mode == MODE_CONFIG else FROM_CONFIG_S)
        self.mode = mode

    def orientation(self) -> Orientation:
        raw = self.read(EUL_DATA, 6)
        h, r, p = (int.from_bytes(raw[i : i + 2], "little", signed=True) / EUL_LSB_PER_DEG for i in (0, 2, 4))
        return Orientation(h % 360.0, r, p, self.requested_at)

    def heading_deg(self) -> float:
        return self.orientation().heading_deg

    def motion(self) -> MotionReading:
        """Acceleration, turn rates, Euler angles and quaternion, one transfer (32 bytes)."""
        raw = self.read(ACC_DATA, MOTION_LENGTH)
        words = [int.from_bytes(raw[i : i + 2], "little", signed=True) for i in range(0, MOTION_LENGTH, 2)]
        acc = tuple(v / ACC_LSB_PER_MPS2 for v in words[0:3])
        gyr = tuple(v / GYR_LSB_PER_DPS for v in words[6:9])
        h, r, p = (v / EUL_LSB_PER_DEG for v in words[9:12])
        q = tuple(v / QUA_LSB for v in words[12:16])
        norm = math.sqrt(sum(v * v for v in q))
        quaternion = q if 0.9 < norm < 1.1 else None  # all zeros until the fusion has a solution
        return MotionReading(h % 360.0, r, p, quaternion, gyr, acc, self.requested_at)  # type: ignore[arg-type]

    def quaternion(self) -> tuple[float, float, float, float]:
        raw = self.read(QUA_DATA, 8)
        w, x, y, z = (int.from_bytes(raw[i : i + 2], "little", signed=True) / QUA_LSB for i in (0, 2, 4, 6))
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not 0.9 < norm < 1.1:
            raise ProtocolError(self.port, f"quaternion ({w:.3f}, {x:.3f}, {y:.3f}, {z:.3f}) is not a unit quaternion")
        return w, x, y, z

    def calibration_status(self) -> CalibrationStatus:
        return CalibrationStatus.from_byte(self.read(CALIB_STAT, 1)[0])

    def read_calibration(self) -> Calibration:
        """The offsets, read in CONFIG mode (fusion resumes afterwards)."""
        previous = self.mode
        self.set_mode(MODE_CONFIG)
        try:
            return Calibration(self.read(OFFSETS, OFFSETS_LENGTH))
        finally:
            self.set_mode(previous if previous is not None else self.fusion_mode)

    def write_calibration(self, cal: Calibration) -> None:
        """Restore saved offsets: they are writable only in CONFIG mode; read back to confirm."""
        previous = self.mode
        self.set_mode(MODE_CONFIG)
        try:
            self.write(OFFSETS, cal.data)
            back = self.read(OFFSETS, OFFSETS_LENGTH)
            if back != cal.data:
                raise ProtocolError(self.port, f"calibration read back as {back.hex()}, wrote {cal.data.hex()}")
        finally:
            self.set_mode(previous if previous is not None else self.fusion_mode)


def _strip_port(exc: Exception) -> str:
    text = str(exc)
    port = getattr(exc, "port", None)
    return text[len(port) + 2 :] if port and text.startswith(port + ": ") else text
