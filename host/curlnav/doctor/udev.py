"""`curlnav udev-rules [--config robot.toml] [--install]`: fixed device names for the robot.

One udev rule per device matches it by its USB vendor and product id and, where the device has
one, its USB serial number, and gives it a link under /dev/curlnav/ (uno, lidar, uwb, imu),
group `dialout`, mode 0660, a systemd device unit (TAG "systemd", so the service can wait for
it) and ModemManager kept off it (it would probe a new ttyACM with AT commands). The UNO's rule
also clears HUPCL (`stty -hupcl`): DTR then stays up when a program closes the port, so the next
open does not reset the board (the auto-reset capacitor on DTR resets it on every DTR pulse).

With --config, each configured port that is plugged in is looked up in sysfs for its real ids
and serial number; otherwise (or for a port that is not a USB device) the usual ids of each
device are used without a serial number, which matches any device of that kind.
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass
from pathlib import Path

from curlnav.doctor.install import install_file
from curlnav.errors import CliError

RULES_FILE = Path("/etc/udev/rules.d/99-curlnav.rules")
LINK_NAMES = {"firmware": "uno", "lidar": "lidar", "uwb": "uwb", "imu": "imu"}
# (vendor, product, what it is): the usual USB ids of each device, the first one preferred
KNOWN_IDS: dict[str, list[tuple[str, str, str]]] = {
    "firmware": [
        ("2341", "0043", "Arduino UNO R3"),
        ("2341", "0001", "Arduino UNO"),
        ("2a03", "0043", "Arduino UNO R3 (arduino.org)"),
    ],
    "lidar": [("15d1", "0000", "Hokuyo URG-04LX")],
    "uwb": [("1366", "0105", "DWM1001-DEV (SEGGER J-Link OB)")],
    "imu": [
        ("0403", "6001", "FTDI FT232R USB-serial adapter"),
        ("10c4", "ea60", "Silicon Labs CP210x USB-serial adapter"),
    ],
}


@dataclass(frozen=True)
class UsbIds:
    vendor: str
    product: str
    serial: str = ""
    what: str = ""
    usb_path: str = ""  # the kernel's name of the USB device (e.g. 1-2.3): its socket


def usb_ids(port: str, sys_root: Path = Path("/sys")) -> UsbIds | None:
    """The USB ids of the device behind a tty, from sysfs (None: not a USB device)."""
    tty = os.path.basename(os.path.realpath(port))
    node = sys_root / "class" / "tty" / tty / "device"
    if not node.exists():
        return None
    d = Path(os.path.realpath(node))
    while d != d.parent and str(d).startswith(str(sys_root)):
        if (d / "idVendor").is_file() and (d / "idProduct").is_file():

            def read(name: str) -> str:
                try:
                    return (d / name).read_text().strip()
                except OSError:
                    return ""

            what = " ".join(v for v in (read("manufacturer"), read("product")) if v)
            return UsbIds(read("idVendor").lower(), read("idProduct").lower(), read("serial"), what, d.name)
        d = d.parent
    return None


def rule_line(role: str, ids: UsbIds, group: str = "dialout", by_socket: bool = False) -> str:
    link = LINK_NAMES[role]
    keys = ['SUBSYSTEM=="tty"', f'ATTRS{{idVendor}}=="{ids.vendor}"', f'ATTRS{{idProduct}}=="{ids.product}"']
    if ids.serial:
        keys.append(f'ATTRS{{serial}}=="{_escape(ids.serial)}"')
    elif by_socket and ids.usb_path:
        keys.append(f'KERNELS=="{ids.usb_path}"')
    keys += [
        f'SYMLINK+="curlnav/{link}"',
        f'GROUP="{group}"',
        'MODE="0660"',
        'TAG+="systemd"',
        'ENV{ID_MM_DEVICE_IGNORE}="1"',
    ]
    if role == "firmware":
        keys.append('RUN+="/bin/stty -F /dev/%k -hupcl"')
    return ", ".join(keys)


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def make_rules(found: dict[str, UsbIds | None], group: str = "dialout") -> str:
    """The rules file: one rule per role, from the ids found (None: the usual ids, each)."""
    lines = [
        "# curlnav: fixed names for the robot's serial devices (written by `curlnav udev-rules`)",
        "# /dev/curlnav/uno, lidar, uwb, imu; group %s, mode 0660. Install to %s, then" % (group, RULES_FILE),
        "# sudo udevadm control --reload-rules && sudo udevadm trigger --subsystem-match=tty",
        "",
    ]
    pairs = [(f.vendor, f.product) for f in found.values() if f is not None and not f.serial]
    for role in ("firmware", "lidar", "uwb", "imu"):
        ids = found.get(role)
        if ids is not None:
            shared = pairs.count((ids.vendor, ids.product)) > 1
            note = (
                f"serial {ids.serial}"
                if ids.serial
                else (
                    f"no USB serial number: matched by its USB socket {ids.usb_path}, keep it there"
                    if shared and ids.usb_path
                    else "no USB serial number: matches any such device"
                )
            )
            lines.append(f"# {role}: {ids.what or ids.vendor + ':' + ids.product}, {note}")
            lines.append(rule_line(role, ids, group, by_socket=shared))
        else:
            lines.append(
                f"# {role}: not plugged in or not configured: the usual ids, any serial "
                "number (run again with the device plugged in for its own)"
            )
            for vendor, product, what in KNOWN_IDS[role]:
                lines.append(f"# {what}")
                lines.append(rule_line(role, UsbIds(vendor, product, "", what), group))
        lines.append("")
    return "\n".join(lines)


# ---- checking a rules file without udevadm verify (systemd < 253) -------------------------------

MATCH_ONLY = {
    "ACTION",
    "DEVPATH",
    "KERNEL",
    "KERNELS",
    "SUBSYSTEM",
    "SUBSYSTEMS",
    "DRIVER",
    "DRIVERS",
    "ATTRS",
    "TAGS",
    "TEST",
    "PROGRAM",
    "RESULT",
    "CONST",
}
ASSIGN_ONLY = {"OWNER", "GROUP", "MODE", "RUN", "LABEL", "GOTO", "IMPORT", "OPTIONS", "SECLABEL"}
EITHER = {"NAME", "SYMLINK", "ENV", "TAG", "ATTR", "SYSCTL"}
NEEDS_ATTR = {"ATTR", "ATTRS", "ENV", "IMPORT", "SYSCTL", "CONST", "SECLABEL"}
_TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]*)\})?\s*(==|!=|\+=|-=|:=|=)\s*"((?:[^"\\]|\\.)*)"\s*')


class RuleError(ValueError):
    pass


def parse_rules(text: str) -> list[list[tuple[str, str, str, str]]]:
    """Every rule as [(key, attribute, operator, value)], with udev(7)'s syntax checked:
    known keys, match keys with ==/!=, assignment keys with =/+=/-=/:=, attributes where a key
    needs one, quoted values, commas between. RuleError names the line and what is wrong."""
    rules = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        pos, tokens = 0, []
        while pos < len(line):
            m = _TOKEN.match(line, pos)
            if not m:
                raise RuleError(
                    f'line {number}: cannot read a KEY=="value" at column {pos + 1}: {line[pos : pos + 30]!r}'
                )
            key, attr, op, value = m.group(1), m.group(2) or "", m.group(3), m.group(4)
            if key not in MATCH_ONLY | ASSIGN_ONLY | EITHER:
                raise RuleError(f"line {number}: unknown key {key}")
            if key in NEEDS_ATTR and not attr:
                raise RuleError(f"line {number}: {key} needs an {{attribute}}")
            is_match = op in ("==", "!=")
            if key in MATCH_ONLY and not is_match:
                raise RuleError(f"line {number}: {key} is a match key, {op} assigns")
            if key in ASSIGN_ONLY and is_match:
                raise RuleError(f"line {number}: {key} is an assignment, {op} matches")
            if key == "MODE" and not re.fullmatch(r"0?[0-7]{3,4}", value):
                raise RuleError(f"line {number}: MODE {value!r} is not an octal mode")
            tokens.append((key, attr, op, value))
            pos = m.end()
            if pos < len(line):
                if line[pos] != ",":
                    raise RuleError(f"line {number}: expected a comma at column {pos + 1}")
                pos += 1
        if not any(op in ("==", "!=") for _, _, op, _ in tokens):
            raise RuleError(f"line {number}: a rule without a match key applies to every device")
        rules.append(tokens)
    return rules


# ---- the command -------------------------------------------------------------------------------


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "udev-rules",
        help="udev rules giving each device a fixed name under /dev/curlnav/",
        description="Print (or --install) udev rules that name the UNO, LIDAR, UWB tag and IMU "
        "adapter /dev/curlnav/uno, lidar, uwb and imu by their USB ids and serial numbers, "
        "group dialout, and keep the UNO from resetting each time its port is opened.",
    )
    p.add_argument("--config", type=Path, help="read each configured port's real USB ids")
    p.add_argument("--group", default="dialout", help="the devices' group (default dialout)")
    p.add_argument(
        "--install", action="store_true", help=f"write the rules to {RULES_FILE} (or --rules-file) and reload udev"
    )
    p.add_argument("--rules-file", type=Path, default=RULES_FILE, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    found: dict[str, UsbIds | None] = {role: None for role in LINK_NAMES}
    if args.config is not None:
        from curlnav.runtime.config import ConfigError, load_config

        try:
            config = load_config(args.config)
        except ConfigError as exc:
            raise CliError(f"udev-rules: {exc}") from None
        for role in LINK_NAMES:
            found[role] = usb_ids(getattr(config, role).port)
    text = make_rules(found, args.group)
    parse_rules(text)  # never write a file udev would refuse
    if not args.install:
        print(text, end="")
        return 0
    path: Path = args.rules_file
    reload = [["udevadm", "control", "--reload-rules"], ["udevadm", "trigger", "--subsystem-match=tty"]]
    if install_file(path, text, "udev-rules", RULES_FILE.parent, reload):
        print("reloaded udev: re-plug the devices if /dev/curlnav/ does not show them")
    return 0
