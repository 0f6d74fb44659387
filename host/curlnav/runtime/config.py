"""The robot's configuration: one TOML file, checked whole before anything opens a port.

    [robot]     wheel_radius_m, track_m, ticks_per_rev, length_m, width_m, max_speed_mps
    [lidar]     port, baudrate, mount_x_m, mount_y_m, mount_yaw_deg, upside_down
    [imu]       port, calibration (optional BNO055 calibration file, written to the IMU at start)
    [uwb]       port
    [firmware]  port, baudrate, ttl_ms, telemetry_period_ms, calibration (optional motor
                calibration file from `curlnav calibrate`: the board is given it at start
                unless it holds it already)
    [guidance]  planner (one of curlnav.planners': "curlnav", "paper", "apf", ...), cruise, goal_tolerance_m, clearance_m,
                stale_after_s, alignment_speed, alignment_distance_m (the start-up straight
                run for the heading), and the field constants t0, h0, s0 (each planner's own
                default when left out) and sigma2 (the paper's planner only)

Every key has a type and a range; `load_config` raises `ConfigError` naming the first key that
is missing, unknown, of the wrong type or out of range, so a typo never starts the motors.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration key is missing, unknown or has a bad value; `key` is its dotted name."""

    def __init__(self, key: str, message: str, source: str = ""):
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key}: {message}")
        self.key = key


# (section, key) -> (type, default or REQUIRED, check(value) -> problem or "")
REQUIRED = object()


def _positive(v):
    return "" if math.isfinite(v) and v > 0 else "must be a positive number"


def _range(lo, hi):
    def check(v):
        return "" if lo <= v <= hi else f"must be in {lo}..{hi}"

    return check


def _finite(v):
    return "" if math.isfinite(v) else "must be a finite number"


def _port(v):
    return "" if v.strip() else "must name a serial port (e.g. /dev/ttyACM0)"


def _choice(*options):
    def check(v):
        return "" if v in options else f"must be one of {', '.join(repr(o) for o in options)}"

    return check


def _planner(v):
    from curlnav.clikit import planner_names

    names = planner_names()  # curlnav.planners' registry: a planner added there is a choice here
    return "" if v in names else f"must be one of {', '.join(repr(o) for o in names)}"


def _baud(v):
    return (
        ""
        if v in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 1000000)
        else "must be a standard baud rate (e.g. 115200)"
    )


SCHEMA: dict[str, dict[str, tuple]] = {
    "robot": {
        "wheel_radius_m": (float, REQUIRED, _positive),
        "track_m": (float, REQUIRED, _positive),
        "ticks_per_rev": (float, REQUIRED, _positive),
        "length_m": (float, 0.2, _positive),
        "width_m": (float, 0.1, _positive),
        "max_speed_mps": (float, 1.0, _range(0.01, 20.0)),  # wheel speed at full command
    },
    "lidar": {
        "port": (str, REQUIRED, _port),
        "baudrate": (int, 115200, _baud),
        "mount_x_m": (float, 0.145, _finite),
        "mount_y_m": (float, 0.0, _finite),
        "mount_yaw_deg": (float, 0.0, _range(-180.0, 180.0)),
        "upside_down": (bool, False, lambda v: ""),
    },
    "imu": {
        "port": (str, REQUIRED, _port),
        "calibration": (str, "", lambda v: ""),
    },
    "uwb": {
        "port": (str, REQUIRED, _port),
    },
    "firmware": {
        "port": (str, REQUIRED, _port),
        # the firmware's builds (FW_UART_BAUD): the one flashed must match
        "baudrate": (int, 115200, _choice(115200, 250000, 500000, 1000000)),
        "ttl_ms": (int, 300, _range(50, 2000)),
        "telemetry_period_ms": (int, 20, _range(10, 1000)),
        "calibration": (str, "", lambda v: ""),
    },
    "guidance": {
        "planner": (str, "curlnav", _planner),
        "cruise": (float, 0.5, _range(0.01, 1.0)),
        "goal_tolerance_m": (float, 0.3, _positive),
        "clearance_m": (float, 0.15, _range(0.0, 5.0)),
        "stale_after_s": (float, 0.3, _range(0.05, 5.0)),
        "alignment_speed": (float, 0.3, _range(0.0, 1.0)),
        "alignment_distance_m": (float, 2.0, _range(0.2, 20.0)),
        "t0": (float, None, _range(0.0, 100.0)),
        "h0": (float, None, _range(0.0, 100.0)),
        "s0": (float, None, _range(0.0, 100.0)),
        "sigma2": (float, None, _range(1e-4, 1e4)),
    },
}


@dataclass(frozen=True)
class RobotConfig:
    wheel_radius_m: float
    track_m: float
    ticks_per_rev: float
    length_m: float
    width_m: float
    max_speed_mps: float


@dataclass(frozen=True)
class LidarConfig:
    port: str
    baudrate: int
    mount_x_m: float
    mount_y_m: float
    mount_yaw_deg: float
    upside_down: bool


@dataclass(frozen=True)
class ImuConfig:
    port: str
    calibration: str


@dataclass(frozen=True)
class UwbConfig:
    port: str


@dataclass(frozen=True)
class FirmwareConfig:
    port: str
    baudrate: int
    ttl_ms: int
    telemetry_period_ms: int
    calibration: str


@dataclass(frozen=True)
class GuidanceSettings:
    planner: str
    cruise: float
    goal_tolerance_m: float
    clearance_m: float
    stale_after_s: float
    alignment_speed: float
    alignment_distance_m: float
    t0: float | None
    h0: float | None
    s0: float | None
    sigma2: float | None

    def constants(self) -> dict[str, float]:
        """The field constants the file sets (the planner's defaults stand for the others)."""
        return {
            k: v
            for k, v in (("t0", self.t0), ("h0", self.h0), ("s0", self.s0), ("sigma2", self.sigma2))
            if v is not None
        }


@dataclass(frozen=True)
class RuntimeConfig:
    robot: RobotConfig
    lidar: LidarConfig
    imu: ImuConfig
    uwb: UwbConfig
    firmware: FirmwareConfig
    guidance: GuidanceSettings


_CLASSES = {
    "robot": RobotConfig,
    "lidar": LidarConfig,
    "imu": ImuConfig,
    "uwb": UwbConfig,
    "firmware": FirmwareConfig,
    "guidance": GuidanceSettings,
}


def _value(key: str, kind: type, raw, source: str):
    # TOML's bool is an int in Python: keep them apart, and let an integer stand for a float
    if kind is bool:
        ok = isinstance(raw, bool)
    elif kind is int:
        ok = isinstance(raw, int) and not isinstance(raw, bool)
    elif kind is float:
        ok = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    else:
        ok = isinstance(raw, str)
    if not ok:
        raise ConfigError(key, f"must be {kind.__name__}, got {type(raw).__name__} {raw!r}", source)
    return kind(raw)


def config_from_dict(data: dict, source: str = "", base_dir: Path | None = None) -> RuntimeConfig:
    """Validate a parsed TOML document and build the configuration (ConfigError on the first fault)."""
    for section in data:
        if section not in SCHEMA:
            raise ConfigError(section, f"unknown section (known: {', '.join(SCHEMA)})", source)
    sections = {}
    for section, keys in SCHEMA.items():
        table = data.get(section)
        if table is None:
            raise ConfigError(section, "section is missing", source)
        if not isinstance(table, dict):
            raise ConfigError(section, "must be a table ([" + section + "])", source)
        for key in table:
            if key not in keys:
                raise ConfigError(f"{section}.{key}", f"unknown key (known: {', '.join(keys)})", source)
        values = {}
        for key, (kind, default, check) in keys.items():
            name = f"{section}.{key}"
            if key not in table or (table[key] is None and default is None):
                # (None: "not set" in a configuration kept as a dict, e.g. in a run's log)
                if default is REQUIRED:
                    raise ConfigError(name, "is required", source)
                values[key] = default
                continue
            value = _value(name, kind, table[key], source)
            problem = check(value)
            if problem:
                raise ConfigError(name, f"{problem}, got {value!r}", source)
            values[key] = value
        sections[section] = values
    g = sections["guidance"]
    if g["sigma2"] is not None and g["planner"] != "paper":
        raise ConfigError(
            "guidance.sigma2",
            f"only the paper's planner takes it (planner = 'paper'); {g['planner']!r} sizes its field from clearance_m",
            source,
        )
    if g["planner"] != "paper":
        from curlnav.runtime.cycle import planner_settings

        takes = planner_settings(g["planner"])
        for key in ("t0", "h0", "s0"):
            if g[key] is not None and key not in takes:
                raise ConfigError(
                    f"guidance.{key}",
                    f"the {g['planner']!r} planner has no such constant (its settings: {', '.join(takes)})",
                    source,
                )
    for section, read in (("imu", _read_imu_calibration), ("firmware", _read_motor_calibration)):
        cal = sections[section]["calibration"]
        if not cal:
            continue
        path = Path(cal) if base_dir is None or Path(cal).is_absolute() else base_dir / cal
        if not path.is_file():
            raise ConfigError(f"{section}.calibration", f"file {path} does not exist", source)
        problem = read(path)
        if problem:
            raise ConfigError(f"{section}.calibration", problem, source)
        sections[section]["calibration"] = str(path)
    config = RuntimeConfig(**{s: _CLASSES[s](**v) for s, v in sections.items()})
    _check_control_cycle(config, source)
    return config


# What the control cycle's pieces call the keys they are built from (control_cycle): the
# guidance's size is the robot's body, the planners' settings are guidance's keys.
_CYCLE_KEYS = {
    "track": "robot.width_m",
    "wheelbase": "robot.length_m",
    "clearance": "guidance.clearance_m",
    "cruise_speed": "guidance.cruise",  # x robot.max_speed_mps
    **{k: f"guidance.{k}" for k in ("t0", "h0", "s0", "sigma2")},
}


def _check_control_cycle(config: RuntimeConfig, source: str) -> None:
    """Build the control cycle once, so that a value its planner or guidance refuses is
    refused now, by the key the file has it under (`guidance.cruise`, not `cruise_speed`)."""
    from curlnav.errors import SettingError
    from curlnav.runtime.cycle import control_cycle

    try:
        control_cycle(config, (0.0, 0.0))
    except SettingError as exc:
        key = _CYCLE_KEYS.get(exc.field)
        if key is None:
            raise ConfigError(
                "guidance", f"the {config.guidance.planner!r} planner refuses it: {exc}", source
            ) from None
        raise ConfigError(key, exc.problem, source) from None


def _read_imu_calibration(path: Path) -> str:
    from curlnav.drivers.bno055 import Calibration

    try:
        Calibration.load(path)
    except ValueError as exc:
        return str(exc)
    return ""


def _read_motor_calibration(path: Path) -> str:
    from curlnav.calibration.files import load_file
    from curlnav.calibration.fit import CalibrationError

    try:
        load_file(path)
    except CalibrationError as exc:
        return str(exc)
    return ""


def load_config(path: str | Path) -> RuntimeConfig:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError("file", f"cannot read {path}: {exc.strerror}", str(path)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError("file", f"not UTF-8 text (byte {exc.start}): a TOML file is UTF-8", str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", f"not valid TOML: {exc}", str(path)) from None
    return config_from_dict(data, str(path), path.parent)
