"""Who answers on a serial port: each device's own identification, read-only, with a timeout.

Every probe uses the project's driver for the device and asks only what identifies it: the
URG-04LX its VV/PP replies (SCIP 2.0), the BNO055 its chip id registers, the DWM1001 its node id
and position (TLV API), the UNO its HELLO, configuration, counters and calibration (the curlnav
protocol). Nothing is written that changes a setting or moves a motor. Each probe tolerates
the bytes an earlier probe of another device left on the line, so one port can be tried with
all of them (`identify_any`).

Opening an UNO's port pulses DTR, which resets the board through its auto-reset capacitor.
`hupcl_off` clears the port's HUPCL flag so that DTR stays up when the port is closed: the next
open (the run after the doctor, a reconnect) then finds the board running instead of resetting
it. The first open after the board is plugged in always resets it; the kernel raises DTR there.
"""

from __future__ import annotations

import logging
import os
import termios
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from curlnav.drivers.bno055 import CHIP_ID, CHIP_ID_VALUE, Bno055
from curlnav.drivers.dwm1001 import Dwm1001, UwbPosition
from curlnav.drivers.errors import DeviceStatusError, DriverError
from curlnav.drivers.urg04lx import Urg04lx
from curlnav.protocol import Calibration, Config, HelloReply, Status, Telemetry

# the roles a robot configuration gives its ports, with the device expected on each
ROLES: dict[str, str] = {"lidar": "URG-04LX", "imu": "BNO055", "uwb": "DWM1001", "firmware": "UNO"}
DESCRIPTION: dict[str, str] = {
    "lidar": "the Hokuyo URG-04LX LIDAR",
    "imu": "the BNO055 IMU",
    "uwb": "the DWM1001 UWB tag",
    "firmware": "the Arduino UNO with the curlnav firmware",
}
UNO_HANDSHAKE_S = 2.5  # the UNO's boot loader runs after the reset an open gives it
# a probe's failures are its answer ("not this device"), not warnings to print
_QUIET = logging.getLogger("curlnav.doctor.probes")
_QUIET.addHandler(logging.NullHandler())
_QUIET.propagate = False


class NotThisDevice(Exception):
    """The port did not answer as the device probed for; the message says what happened."""


class WrongProtocol(NotThisDevice):
    """The curlnav firmware answered, in a protocol version this host does not speak."""


@dataclass
class Identity:
    """A device that answered its identification."""

    role: str  # "lidar", "imu", "uwb", "firmware"
    device: str  # "URG-04LX", "BNO055", "DWM1001", "UNO"
    summary: str  # one line: model, serial number or id, versions
    serial: str = ""  # the device's own serial number or id, when it has one
    details: dict[str, object] = field(default_factory=dict)
    warning: str = ""  # answered, but something is off (e.g. a tag with no position)


def hupcl_off(path: str) -> bool | None:
    """Clear HUPCL on the port so closing it leaves DTR up (no UNO reset on the next open).
    True: it was on (the last close dropped DTR, so this open reset an UNO); False: it was
    off already; None: the port cannot be opened or is not a terminal."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        attrs = termios.tcgetattr(fd)
        if not attrs[2] & termios.HUPCL:
            return False
        attrs[2] &= ~termios.HUPCL
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        return True
    except termios.error:
        return None
    finally:
        os.close(fd)


def hupcl_is_on(path: str) -> bool | None:
    """Whether closing the port drops DTR (None: not a terminal or not openable)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        return bool(termios.tcgetattr(fd)[2] & termios.HUPCL)
    except termios.error:
        return None
    finally:
        os.close(fd)


QUIET_S = 0.05  # the pause the URG driver waits for before its start-up


def _unasked(port: str, baudrate: int, within_s: float = 0.4) -> str:
    """Why the port cannot be a sensor that speaks only when spoken to (the URG-04LX, the
    BNO055), or "": curlnav frames arriving unasked (the firmware's telemetry), or a line that
    never pauses for QUIET_S (a URG left streaming scans pauses between them). An unopenable
    port is left to the probe to report."""
    import serial

    from curlnav.protocol.framing import StreamDecoder

    try:
        ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.005)
    except (serial.SerialException, OSError, ValueError):
        return ""
    decoder = StreamDecoder()
    frames = 0
    try:
        start = last = time.monotonic()
        while True:
            got = ser.read(4096)
            now = time.monotonic()
            if got:
                last = now
                frames += len(decoder.feed(got))
            if frames:
                return "curlnav firmware frames arrive unasked (its telemetry)"
            if not got and now - last >= QUIET_S:
                return ""
            if now - start > within_s:
                return f"the port streams data unasked, with no pause of {QUIET_S * 1000:.0f} ms"
    except (serial.SerialException, OSError):
        return ""
    finally:
        ser.close()


# ---- the sensors ----------------------------------------------------------------------------


def identify_lidar(port: str, baudrate: int = 115200, timeout: float = 1.0) -> Identity:
    """The URG-04LX by its SCIP 2.0 start-up (the driver checks PP against the URG-04LX's
    geometry) and its VV reply. A lone LF first ends whatever partial line another probe left."""
    why = _unasked(port, baudrate)
    if why:
        raise NotThisDevice(f"no URG-04LX: {why}")
    urg = Urg04lx(port, baudrate, timeout=timeout, logger=_QUIET)
    try:
        urg.link.open()
        urg.link.write(b"\n")
        urg.link.close()
        urg.open()
    except DriverError as exc:
        raise NotThisDevice(f"no URG-04LX: {_strip(exc, port)}") from None
    finally:
        urg.close()
    v, pp = urg.version, urg.params
    model = pp.get("MODL", v.get("PROD", "?"))
    if "URG-04LX" not in model and "URG-04LX" not in v.get("PROD", ""):
        raise NotThisDevice(f"a SCIP 2.0 sensor that is not a URG-04LX: {v.get('PROD', '?')} ({model})")
    serial = v.get("SERI", "")
    return Identity(
        "lidar",
        "URG-04LX",
        f"URG-04LX ({v.get('PROD', model)}), serial {serial or '?'}, firmware "
        f"{v.get('FIRM', '?')}, {v.get('PROT', 'SCIP 2.0')}",
        serial,
        {
            "vendor": v.get("VEND", ""),
            "product": v.get("PROD", ""),
            "model": model,
            "serial": serial,
            "firmware": v.get("FIRM", ""),
            "protocol": v.get("PROT", ""),
        },
    )


def identify_imu(port: str, baudrate: int = 115200, timeout: float = 0.3) -> Identity:
    """The BNO055 by its chip id registers (0x00..0x06), read without changing its mode."""
    why = _unasked(port, baudrate)
    if why:
        raise NotThisDevice(f"no BNO055: {why}")
    bno = Bno055(port, baudrate, timeout=timeout, retries=1, logger=_QUIET)
    try:
        bno.link.open()
        # a request another probe left half-sent is ended by the chip's own character timeout
        bno.link.drain(quiet=0.06)
        ids = bno.read(CHIP_ID, 7)
    except DriverError as exc:
        raise NotThisDevice(f"no BNO055: {_strip(exc, port)}") from None
    finally:
        bno.close()
    if ids[0] != CHIP_ID_VALUE:
        raise NotThisDevice(f"chip id {ids[0]:#04x}, a BNO055 answers {CHIP_ID_VALUE:#04x}")
    software = f"{ids[5]:x}.{ids[4]:02x}"
    return Identity(
        "imu",
        "BNO055",
        f"BNO055 (chip id {ids[0]:#04x}; accelerometer {ids[1]:#04x}, magnetometer "
        f"{ids[2]:#04x}, gyroscope {ids[3]:#04x}), software {software}, boot loader "
        f"{ids[6]:#04x}",
        "",
        {
            "chip_id": ids[0],
            "acc_id": ids[1],
            "mag_id": ids[2],
            "gyr_id": ids[3],
            "software": software,
            "bootloader": ids[6],
        },
    )


def identify_uwb(port: str, baudrate: int = 115200, timeout: float = 0.5, update_wait_s: float = 0.25) -> Identity:
    """The DWM1001 by dwm_node_id_get, then two dwm_pos_get a little apart: the tag id and
    whether it has position updates (quality above 0)."""
    dwm = Dwm1001(port, baudrate, timeout=timeout, logger=_QUIET)
    try:
        dwm.open()
        time.sleep(0.005)  # the module takes a burst as one request: let another probe's end
        dwm.link.drain(quiet=0.01)
        try:
            node: int | None = dwm.node_id()
        except DeviceStatusError:  # a module firmware without dwm_node_id_get
            node = None
        first = dwm.pos_get()
        time.sleep(update_wait_s)
        second = dwm.pos_get()
    except DriverError as exc:
        raise NotThisDevice(f"no DWM1001: {_strip(exc, port)}") from None
    finally:
        dwm.close()
    tag = "" if node is None else f"{node & 0xFFFF:04X}"
    node_text = "?" if node is None else f"{node:016X}"
    warning = ""
    if second.quality == 0:
        warning = (
            "the tag reports no position (quality 0): are the anchors powered and "
            "in range, and the tag in the anchors' network?"
        )
    elif node is None:
        warning = "the module refused dwm_node_id_get (its firmware lacks it): tag id unknown"
    return Identity(
        "uwb",
        "DWM1001",
        f"DWM1001 tag {tag or '?'} (node id {node_text}), position {_pos(second)}, quality {second.quality}",
        tag,
        {"node_id": node_text, "tag_id": tag, "positions": [_pos_dict(first), _pos_dict(second)]},
        warning,
    )


def _pos(p: UwbPosition) -> str:
    return f"({p.x_m:.2f}, {p.y_m:.2f}, {p.z_m:.2f}) m"


def _pos_dict(p: UwbPosition) -> dict[str, float]:
    return {"x_m": p.x_m, "y_m": p.y_m, "z_m": p.z_m, "quality": p.quality}


# ---- the firmware ---------------------------------------------------------------------------


@dataclass
class FirmwareState:
    """What the board said about itself, read-only."""

    hello: HelloReply
    config: Config | None
    status: Status | None
    telemetry: Telemetry | None
    calibration: list[Calibration]
    hupcl_was_on: bool | None  # True: opening the port reset an UNO (see hupcl_off)
    bad_frames: dict[str, int]


def inspect_firmware(port: str, baudrate: int = 115200, handshake_s: float = UNO_HANDSHAKE_S) -> FirmwareState:
    """HELLO, then GET_CONFIG, GET_STATUS, GET_CALIBRATION x 4 and one TELEMETRY, through the
    monitor's read-only port (the runtime's firmware link, which never sends a command)."""
    from curlnav.calibration.fit import CalibrationError
    from curlnav.calibration.sweep import read_calibration
    from curlnav.runtime.firmware_port import FirmwareLinkLost
    from curlnav.runtime.monitor import MonitorPort
    from curlnav.runtime.request_link import RequestLink

    was_on = hupcl_off(port)
    fw = MonitorPort(port, baudrate)
    fw.handshake_timeout_s = handshake_s
    try:
        try:
            hello = fw.connect()
        except FirmwareLinkLost as exc:
            bad = dict(fw.bad)
            if "unsupported_version" in fw.last_nack or bad.get("version"):
                raise WrongProtocol(
                    f"the firmware does not speak protocol {_host_version()}, this host's "
                    f"({'it refused HELLO: ' + fw.last_nack if fw.last_nack else ''}"
                    f"{'; ' if fw.last_nack and bad.get('version') else ''}"
                    f"{str(bad.get('version', '')) + ' frames of another version' if bad.get('version') else ''})"
                ) from None
            why = _strip(exc, port)
            if sum(bad.values()):
                why += f"; {sum(bad.values())} runs of bytes that are no valid frame arrived"
            raise NotThisDevice(f"no curlnav firmware: {why}") from None
        try:
            calibration = read_calibration(RequestLink(fw))
        except CalibrationError as exc:
            raise NotThisDevice(f"the firmware answered HELLO but not GET_CALIBRATION: {exc}") from None
        # the counters were asked for at the handshake; a TELEMETRY carries the record flags
        period_s = (fw.config.telemetry_period_ms if fw.config else 0) / 1000.0
        deadline = time.monotonic() + 0.5 + 3.0 * period_s
        while (fw.status is None or (period_s and fw.telemetry is None)) and time.monotonic() < deadline:
            time.sleep(0.01)
        return FirmwareState(hello, fw.config, fw.status, fw.telemetry, calibration, was_on, dict(fw.bad))
    finally:
        fw.close()


def _host_version() -> int:
    from curlnav.runtime import firmware_port

    return int(getattr(firmware_port, "PROTOCOL_VERSION"))  # the version the runtime's HELLO asks for


def identify_firmware(port: str, baudrate: int = 115200, handshake_s: float = UNO_HANDSHAKE_S) -> Identity:
    state = inspect_firmware(port, baudrate, handshake_s)
    return firmware_identity(state)


def firmware_identity(state: FirmwareState) -> Identity:
    from curlnav.protocol.messages import CapabilityFlag
    from curlnav.runtime.monitor import flag_names

    h = state.hello
    caps = ",".join(flag_names(h.capabilities, CapabilityFlag)) or "none"
    return Identity(
        "firmware",
        "UNO",
        f"curlnav firmware {h.fw_major}.{h.fw_minor}.{h.fw_patch}, build "
        f"{h.build_id:#010x}, protocol {h.protocol_version}, capabilities {caps}",
        f"{h.build_id:08x}",
        {
            "firmware": f"{h.fw_major}.{h.fw_minor}.{h.fw_patch}",
            "build_id": f"{h.build_id:#010x}",
            "protocol_version": h.protocol_version,
            "capabilities": caps,
        },
    )


# ---- any of them ----------------------------------------------------------------------------

Probe = Callable[[str], Identity]

#: the order a port is tried in: the DWM1001 first (its TLV parser takes any burst as one
#: request and is the one left confused by another probe's bytes), the UNO last (its
#: handshake waits out the boot loader)
PROBE_ORDER = ("uwb", "imu", "lidar", "firmware")
PROBES: dict[str, Probe] = {
    "lidar": identify_lidar,
    "imu": identify_imu,
    "uwb": identify_uwb,
    "firmware": identify_firmware,
}


def identify_any(
    port: str, order: tuple[str, ...] = PROBE_ORDER, probes: dict[str, Probe] | None = None
) -> tuple[Identity | None, dict[str, str]]:
    """Try each device's identification on the port; (the first that answered or None, why
    each one tried before it did not)."""
    probes = probes or PROBES
    why: dict[str, str] = {}
    # each probe opens and closes the port: with HUPCL on, every close would drop DTR and
    # every open reset an UNO again (only the first open after plugging in has to)
    hupcl_off(port)
    for role in order:
        try:
            return probes[role](port), why
        except NotThisDevice as exc:
            why[role] = str(exc)
    return None, why


def identify_in_parallel(
    ports: list[str], order: tuple[str, ...] = PROBE_ORDER
) -> dict[str, tuple[Identity | None, dict[str, str]]]:
    """`identify_any` on every port at once (each port its own thread: the UNO's handshake
    and the sensors' timeouts overlap instead of adding up)."""
    out: dict[str, tuple[Identity | None, dict[str, str]]] = {}
    threads = []
    for port in ports:

        def work(p: str = port) -> None:
            out[p] = identify_any(p, order)

        th = threading.Thread(target=work, name=f"identify:{port}", daemon=True)
        th.start()
        threads.append(th)
    for th in threads:
        th.join()
    return out


def _strip(exc: BaseException, port: str) -> str:
    text = str(exc)
    return text[len(port) + 2 :] if text.startswith(port + ": ") else text
