"""Every check a run depends on, each one result (passed, warning, failed) with the fix.

In order: the configuration (as `curlnav run` validates it); each configured port (it exists,
is a character device, and this user may open it); each device answers as what it must be;
the firmware's state (protocol version, calibration saved and not the factory default, EEPROM
records, time-to-live and telemetry settings, reset cause, the brown-out level if the firmware
reports it); the IMU calibration file; the log folder (writable, free space). A check whose
precondition failed (a device on a port that is missing) is skipped, naming why.
"""

from __future__ import annotations

import grp
import os
import pwd
import shutil
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from curlnav.doctor.devices import (
    DESCRIPTION,
    PROBE_ORDER,
    PROBES,
    FirmwareState,
    Identity,
    NotThisDevice,
    Probe,
    WrongProtocol,
    firmware_identity,
    identify_any,
    inspect_firmware,
)
from curlnav.runtime.config import ConfigError, RuntimeConfig, load_config

PASSED, WARNING, FAILED, SKIPPED = "passed", "warning", "failed", "skipped"
MIN_FREE_BYTES = 100 * 1024 * 1024  # below: the log folder check fails
LOW_FREE_BYTES = 1024 * 1024 * 1024  # below: a warning
PORT_ROLES = ("lidar", "imu", "uwb", "firmware")


@dataclass
class CheckResult:
    name: str
    status: str
    message: str
    fix: str = ""
    details: dict[str, object] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            "fix": self.fix,
            "details": self.details,
        }


def check_names() -> list[str]:
    """Every check's name, in the order they run (what --skip-check accepts)."""
    names = ["config"]
    names += [f"{role}.port" for role in PORT_ROLES]
    names += [f"{role}.device" for role in PORT_ROLES]
    names += [
        "firmware.calibration",
        "firmware.eeprom",
        "firmware.settings",
        "firmware.reset",
        "firmware.brownout",
        "imu.calibration",
        "logs",
    ]
    return names


def format_result(r: CheckResult) -> str:
    line = f"{r.status:8s} {r.name:21s} {r.message}"
    if r.fix and r.status in (FAILED, WARNING):
        line += f"\n{'':8s} {'':21s} fix: {r.fix}"
    return line


# ---- who may open a port -----------------------------------------------------------------------


@dataclass(frozen=True)
class User:
    """Whose permissions a port is checked against: the process itself unless a test says."""

    uid: int
    gids: tuple[int, ...]
    name: str
    is_current: bool = False

    @classmethod
    def current(cls) -> "User":
        uid = os.geteuid()
        try:
            name = pwd.getpwuid(uid).pw_name
        except KeyError:
            name = str(uid)
        return cls(uid, tuple(sorted({os.getegid(), *os.getgroups()})), name, True)


def may_open(st: os.stat_result, user: User) -> bool:
    """Read and write permission as the kernel's mode bits decide (root may open anything)."""
    if user.uid == 0:
        return True
    if st.st_uid == user.uid:
        bits = (st.st_mode >> 6) & 0o7
    elif st.st_gid in user.gids:
        bits = (st.st_mode >> 3) & 0o7
    else:
        bits = st.st_mode & 0o7
    return bits & 0o6 == 0o6


def _owner(st: os.stat_result) -> tuple[str, str]:
    try:
        owner = pwd.getpwuid(st.st_uid).pw_name
    except KeyError:
        owner = str(st.st_uid)
    try:
        group = grp.getgrgid(st.st_gid).gr_name
    except KeyError:
        group = str(st.st_gid)
    return owner, group


def check_port(role: str, path: str, user: User) -> CheckResult:
    """`role` names the check (role.port) and the device to plug in; "scan": any device."""
    name = f"{role}.port"
    device = DESCRIPTION.get(role, "the device")
    setting = f"correct {role}.port" if role in DESCRIPTION else "check the path"
    scan = (
        "`curlnav doctor --scan` shows what answers on each serial port; "
        "`curlnav udev-rules --install` gives each device a fixed name"
    )
    if not os.path.exists(path):
        if os.path.islink(path):
            return CheckResult(
                name,
                FAILED,
                f"{path} links to {os.readlink(path)}, which does not exist (unplugged?)",
                f"plug in {device}; {scan}",
            )
        return CheckResult(name, FAILED, f"{path} does not exist", f"plug in {device} or {setting}; {scan}")
    st = os.stat(path)
    real = os.path.realpath(path)
    shown = path if real == path else f"{path} -> {real}"
    if not stat.S_ISCHR(st.st_mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(st.st_mode)
            else "a regular file"
            if stat.S_ISREG(st.st_mode)
            else "not a device"
        )
        return CheckResult(
            name,
            FAILED,
            f"{shown} is {kind}, not a serial device (character device)",
            f"{setting}: the device's /dev path; {scan}",
        )
    owner, group = _owner(st)
    mode = stat.filemode(st.st_mode)
    details: dict[str, object] = {"path": path, "device": real, "owner": owner, "group": group, "mode": mode}
    ok = may_open(st, user)
    if ok and user.is_current and user.uid != 0:
        ok = os.access(path, os.R_OK | os.W_OK)  # the kernel's word, ACLs included
    if not ok:
        if st.st_gid in user.gids or st.st_uid == user.uid:
            fix = (
                f"the device's mode {mode} lets nobody but its owner open it: install the udev "
                "rules (`curlnav udev-rules --install`), which set MODE=0660"
            )
        else:
            fix = (
                f"add {user.name} to the '{group}' group (sudo usermod -aG {group} "
                f"{user.name}), then log out and in again"
            )
        return CheckResult(name, FAILED, f"{shown}: {user.name} may not open it ({owner}:{group} {mode})", fix, details)
    return CheckResult(
        name, PASSED, f"{shown}: character device, {owner}:{group} {mode}, {user.name} may open it", details=details
    )


# ---- the devices -------------------------------------------------------------------------------


def check_device(role: str, port: str, probes: dict[str, Probe] = PROBES) -> tuple[CheckResult, Identity | None]:
    """The device on the port answers as the one its role needs; if not, who does answer."""
    try:
        try:
            ident = probes[role](port)
        except NotThisDevice:
            ident = probes[role](port)  # asked once more: one late reply is not a wrong device
    except NotThisDevice as exc:
        return diagnose(role, port, exc, probes), None
    status = WARNING if ident.warning else PASSED
    message = ident.summary + (f"; {ident.warning}" if ident.warning else "")
    return CheckResult(
        f"{role}.device",
        status,
        message,
        "see the DWM1001's set-up in docs/sensors.md" if ident.warning else "",
        dict(ident.details),
    ), ident


def diagnose(role: str, port: str, exc: NotThisDevice, probes: dict[str, Probe] = PROBES) -> CheckResult:
    """A failed identification: another device's answer on the port, or what went wrong."""
    name = f"{role}.device"
    if isinstance(exc, WrongProtocol):
        return CheckResult(
            name,
            FAILED,
            f"{port}: {exc}",
            "flash the firmware of this release (README, Flashing); `curlnav proto` shows the frames",
        )
    others = tuple(r for r in PROBE_ORDER if r != role)
    found, _ = identify_any(port, others, probes)
    if found is not None:
        return CheckResult(
            name,
            FAILED,
            f"{port} is {DESCRIPTION[found.role]} ({found.summary}), not {DESCRIPTION[role]}",
            f"swap the ports: this one belongs in {found.role}.port "
            "(`curlnav doctor --scan` prints the lines for every device)",
            {"found": found.role, "expected": role},
        )
    return CheckResult(
        name,
        FAILED,
        f"{port}: {exc}",
        f"is {DESCRIPTION[role]} on this port, powered, at its baud rate? "
        "`curlnav doctor --scan` shows what answers where",
    )


def firmware_checks(config: RuntimeConfig, state: FirmwareState) -> list[CheckResult]:
    """The board's state against what the configuration wants."""
    from curlnav.protocol.messages import ResetCauseFlag, StatusFlag
    from curlnav.runtime.monitor import flag_names

    fw = config.firmware
    port = fw.port
    out: list[CheckResult] = []
    t = state.telemetry
    flags = t.flags if t is not None else None
    # calibration: saved in EEPROM and not the compiled-in default
    held = [(c.branch, c.c0, c.c1, c.c2, c.c3, c.deadband_pwm) for c in state.calibration]
    deadbands = ", ".join(str(c.deadband_pwm) for c in state.calibration)
    file_cal = None
    if fw.calibration:
        from curlnav.calibration.files import load_file

        file_cal = [(m.branch, m.c0, m.c1, m.c2, m.c3, m.deadband_pwm) for m in load_file(Path(fw.calibration))]
    name = "firmware.calibration"
    if flags is None:
        out.append(
            CheckResult(
                name,
                WARNING,
                "no TELEMETRY arrived to say whether the calibration is the factory default",
                "set firmware.telemetry_period_ms (the run needs telemetry)",
            )
        )
    elif flags & StatusFlag.CALIBRATION_DEFAULTS:
        if file_cal is not None:
            out.append(
                CheckResult(
                    name,
                    WARNING,
                    "the board holds no saved calibration (factory "
                    f"defaults); the run gives it {fw.calibration} at start, in "
                    "RAM only",
                    f"save it on the board: curlnav calibrate --port {port} --load {fw.calibration}",
                )
            )
        else:
            out.append(
                CheckResult(
                    name,
                    FAILED,
                    "the board drives on the factory default "
                    "calibration (none saved in EEPROM), and firmware.calibration "
                    "names no file",
                    f"calibrate the motors: curlnav calibrate --port {port} (README, Motor calibration)",
                    {"deadband_pwm": deadbands},
                )
            )
    elif file_cal is not None and file_cal != held:
        out.append(
            CheckResult(
                name,
                WARNING,
                f"the board's saved calibration differs from {fw.calibration}: the run replaces it (in RAM) at start",
                f"if the file is the right one: curlnav calibrate --port {port} --load {fw.calibration}",
            )
        )
    else:
        out.append(
            CheckResult(
                name,
                PASSED,
                "saved in EEPROM, not the factory default "
                f"(dead bands {deadbands} permille)" + (f", the same as {fw.calibration}" if file_cal else ""),
                details={"deadband_pwm": deadbands},
            )
        )
    # EEPROM records
    name = "firmware.eeprom"
    if flags is None:
        out.append(CheckResult(name, SKIPPED, "no TELEMETRY to read the record flags from"))
    elif flags & StatusFlag.CONFIG_DEFAULTS:
        out.append(
            CheckResult(
                name,
                WARNING,
                "the configuration record in EEPROM is missing or "
                "corrupt: the board runs on its defaults (the run sets the "
                "time-to-live and telemetry period at start)",
                "nothing needed for a run; a corrupt record after a power "
                "failure is restored to defaults by the firmware",
            )
        )
    else:
        bad = "calibration record missing or corrupt" if flags & StatusFlag.CALIBRATION_DEFAULTS else ""
        out.append(
            CheckResult(
                name,
                PASSED,
                "configuration record valid"
                + (f"; {bad} (see firmware.calibration)" if bad else ", calibration record valid"),
            )
        )
    # settings as configured
    name = "firmware.settings"
    c = state.config
    if c is None:
        out.append(
            CheckResult(
                name, FAILED, "the board did not answer GET_CONFIG", "check the firmware version (firmware.device)"
            )
        )
    else:
        problems = []
        max_ttl = getattr(c, "max_ttl_ms", None)
        if isinstance(max_ttl, int) and max_ttl and fw.ttl_ms > max_ttl:
            problems.append(f"firmware.ttl_ms {fw.ttl_ms} is above the board's max_ttl_ms {max_ttl}")
        have = f"time-to-live {c.default_ttl_ms} ms, telemetry every {c.telemetry_period_ms} ms"
        if max_ttl is not None:
            have += f", max time-to-live {max_ttl} ms"
        if problems:
            out.append(CheckResult(name, FAILED, "; ".join(problems), "lower firmware.ttl_ms in the configuration"))
        elif (c.default_ttl_ms, c.telemetry_period_ms) != (fw.ttl_ms, fw.telemetry_period_ms):
            out.append(
                CheckResult(
                    name,
                    WARNING,
                    f"the board has {have}; the configuration "
                    f"wants {fw.ttl_ms} ms and {fw.telemetry_period_ms} ms: the "
                    "run sets them at start",
                    "none needed",
                    {"board_ttl_ms": c.default_ttl_ms, "board_telemetry_period_ms": c.telemetry_period_ms},
                )
            )
        else:
            out.append(CheckResult(name, PASSED, f"{have}, as configured"))
    # reset cause (and the counters since)
    name = "firmware.reset"
    h = state.hello
    cause = ", ".join(flag_names(h.reset_cause, ResetCauseFlag)) or "none reported"
    s = state.status
    counters = ""
    if s is not None:
        counters = (
            f"; resets counted in EEPROM: {s.resets}; since reset: {s.crc_errors} CRC "
            f"errors, {s.framing_errors} framing errors, {s.rx_overruns} overruns"
            + (
                f", {getattr(s, 'ttl_clamped')} time-to-lives clamped to max_ttl_ms"
                if hasattr(s, "ttl_clamped")
                else ""
            )
        )
    worrying = h.reset_cause & (ResetCauseFlag.BROWN_OUT | ResetCauseFlag.WATCHDOG)
    if state.hupcl_was_on:
        # this open pulsed DTR: the board restarted through its boot loader just now, and
        # what it reports is that restart, not what happened before
        out.append(
            CheckResult(
                name,
                PASSED,
                f"opening the port reset the board (DTR; HUPCL is "
                f"now off, so later opens will not): it reports {cause}"
                f"{counters}",
                details={"reset_cause": h.reset_cause, "reset_by_open": True},
            )
        )
    elif worrying:
        what = (
            "a brown-out (the supply dipped)"
            if worrying & ResetCauseFlag.BROWN_OUT
            else "the watchdog (the firmware hung)"
        )
        out.append(
            CheckResult(
                name,
                WARNING,
                f"last reset: {cause}: {what}{counters}",
                "check the UNO's supply (a motor start can pull a shared battery down)"
                if worrying & ResetCauseFlag.BROWN_OUT
                else "report it with `curlnav monitor` output",
            )
        )
    else:
        note = "" if state.hupcl_was_on is not None else " (HUPCL could not be cleared: every open resets the board)"
        out.append(
            CheckResult(name, PASSED, f"last reset: {cause}{counters}{note}", details={"reset_cause": h.reset_cause})
        )
    # the brown-out level, where the firmware reports one
    name = "firmware.brownout"
    reported = {
        f"{m.NAME}.{f.name}": getattr(m, f.name)
        for m in (h, c, s)
        if m is not None
        for f in m.FIELDS
        if "brown" in f.name
    }
    if reported:
        out.append(
            CheckResult(name, PASSED, ", ".join(f"{k} {v}" for k, v in reported.items()), details=dict(reported))
        )
    else:
        out.append(CheckResult(name, SKIPPED, "this firmware does not report its brown-out level"))
    return out


# ---- files and folders ---------------------------------------------------------------------------


def check_imu_calibration(config: RuntimeConfig) -> CheckResult:
    path = config.imu.calibration
    if not path:
        return CheckResult(
            "imu.calibration",
            PASSED,
            "none configured: the BNO055 starts uncalibrated and calibrates itself as it moves",
        )
    from curlnav.drivers.bno055 import Calibration

    try:
        cal = Calibration.load(path)
    except ValueError as exc:
        return CheckResult(
            "imu.calibration", FAILED, str(exc), "save it again: curlnav imu-calibration --port PORT --save FILE"
        )
    f = cal.fields()
    return CheckResult(
        "imu.calibration",
        PASSED,
        f"{path}: offsets valid (accelerometer radius {f['acc_radius']}, magnetometer radius {f['mag_radius']})",
        details=f,
    )


def check_logs(folder: Path | None) -> CheckResult:
    if folder is None:
        return CheckResult("logs", PASSED, "the run is not recorded (--no-log)")
    folder = Path(folder)
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return CheckResult(
            "logs",
            FAILED,
            f"{existing} is not a folder: cannot hold {folder}",
            "point --log (or the working directory) at a folder",
        )
    try:
        with tempfile.NamedTemporaryFile(dir=existing, prefix=".curlnav-doctor-") as f:
            f.write(b"x")
            f.flush()
    except OSError as exc:
        return CheckResult(
            "logs",
            FAILED,
            f"cannot write in {existing}: {exc.strerror}",
            f"make {existing} writable for this user, or log elsewhere (--log)",
        )
    free = shutil.disk_usage(existing).free
    where = f"{folder}" + ("" if existing == folder else f" (created by the run, in {existing})")
    if free < MIN_FREE_BYTES:
        return CheckResult(
            "logs",
            FAILED,
            f"{where}: only {free / 2**20:.0f} MiB free",
            "free some space (old runs' logs) or log elsewhere (--log)",
            {"free_bytes": free},
        )
    if free < LOW_FREE_BYTES:
        return CheckResult(
            "logs",
            WARNING,
            f"{where}: writable, {free / 2**20:.0f} MiB free",
            "free some space for long runs",
            {"free_bytes": free},
        )
    return CheckResult("logs", PASSED, f"{where}: writable, {free / 2**30:.1f} GiB free", details={"free_bytes": free})


# ---- all of them -----------------------------------------------------------------------------------


def prerun_checks(
    config: RuntimeConfig,
    *,
    source: str = "",
    user: User | None = None,
    log_dir: Path | None = Path("logs"),
    skip: tuple[str, ...] = (),
    probes: dict[str, Probe] | None = None,
) -> list[CheckResult]:
    """Every check after the configuration's own, for a configuration that loaded. `skip`:
    checks not run (reported as skipped, by request)."""
    user = user or User.current()
    probes = probes or PROBES
    out: list[CheckResult] = [
        CheckResult("config", PASSED, f"{source or 'the configuration'}: valid (planner {config.guidance.planner})")
    ]
    ports = {role: getattr(config, role).port for role in PORT_ROLES}

    def skipped(name: str) -> CheckResult:
        return CheckResult(name, SKIPPED, "skipped on request (--skip-check)")

    port_ok = {}
    for role in PORT_ROLES:
        name = f"{role}.port"
        r = skipped(name) if name in skip else check_port(role, ports[role], user)
        port_ok[role] = r.status in (PASSED, SKIPPED)
        out.append(r)
    state: FirmwareState | None = None
    for role in PORT_ROLES:
        name = f"{role}.device"
        if name in skip:
            out.append(skipped(name))
            continue
        if not port_ok[role]:
            out.append(CheckResult(name, SKIPPED, f"{role}.port failed"))
            continue
        if role == "firmware":
            # the firmware's full state in one visit: the board is opened once
            try:
                state = inspect_firmware(ports[role], config.firmware.baudrate)
            except NotThisDevice as exc:
                out.append(diagnose(role, ports[role], exc, probes))
                continue
            ident = firmware_identity(state)
            out.append(CheckResult(name, PASSED, ident.summary, details=dict(ident.details)))
            continue
        r, _ = check_device(role, ports[role], probes)
        out.append(r)
    fw_names = ("firmware.calibration", "firmware.eeprom", "firmware.settings", "firmware.reset", "firmware.brownout")
    if state is not None:
        for r in firmware_checks(config, state):
            out.append(skipped(r.name) if r.name in skip else r)
    else:
        for name in fw_names:
            out.append(
                skipped(name)
                if name in skip
                else CheckResult(name, SKIPPED, "needs firmware.device, which did not pass")
            )
    out.append(skipped("imu.calibration") if "imu.calibration" in skip else check_imu_calibration(config))
    out.append(skipped("logs") if "logs" in skip else check_logs(log_dir))
    return out


def _config_fix(exc: ConfigError) -> str:
    return (
        "fix the key it names (docs/robot.example.toml explains every key)"
        if exc.key != "file"
        else "check the path and that the file is TOML"
    )


def run_checks(
    config_path: Path,
    *,
    user: User | None = None,
    log_dir: Path | None = Path("logs"),
    skip: tuple[str, ...] = (),
    probes: dict[str, Probe] | None = None,
) -> list[CheckResult]:
    """Load the configuration as `curlnav run` does, then every check it allows."""
    try:
        config = load_config(config_path)
    except ConfigError as exc:
        out = [CheckResult("config", FAILED, str(exc), _config_fix(exc))]
        out += [CheckResult(n, SKIPPED, "the configuration did not load") for n in check_names()[1:]]
        return out
    return prerun_checks(config, source=str(config_path), user=user, log_dir=log_dir, skip=skip, probes=probes)
