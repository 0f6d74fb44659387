"""Which serial device is which (`curlnav doctor --scan`): every /dev/ttyACM* and /dev/ttyUSB*
tried with each device's identification (read-only, with a timeout), and the configuration
lines to paste. The stable name of each device (/dev/curlnav/..., /dev/serial/by-id/...) is
preferred where one points at it.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass, field

from curlnav.doctor.devices import PROBE_ORDER, Identity, identify_in_parallel

DEFAULT_PATTERNS = ("/dev/ttyACM*", "/dev/ttyUSB*")
STABLE_PATTERNS = ("/dev/curlnav/*", "/dev/serial/by-id/*")
# the order of a robot.toml's sections
SECTIONS = ("lidar", "imu", "uwb", "firmware")


@dataclass
class ScanResult:
    port: str  # as the pattern found it
    identity: Identity | None
    stable_name: str = ""  # a link that points at the same device, if any
    tried: dict[str, str] = field(default_factory=dict)  # why each probe did not answer

    @property
    def name(self) -> str:
        return self.stable_name or self.port


def _stable_names(patterns: tuple[str, ...]) -> dict[str, str]:
    """realpath -> the first stable link to it (curlnav's own names before by-id)."""
    names: dict[str, str] = {}
    for pattern in patterns:
        for link in sorted(glob.glob(pattern)):
            names.setdefault(os.path.realpath(link), link)
    return names


def find_ports(patterns: tuple[str, ...] = DEFAULT_PATTERNS) -> list[str]:
    seen: set[str] = set()
    ports = []
    for pattern in patterns:
        for path in sorted(glob.glob(pattern)):
            real = os.path.realpath(path)
            if real not in seen:
                seen.add(real)
                ports.append(path)
    return ports


def scan(
    patterns: tuple[str, ...] = DEFAULT_PATTERNS,
    stable_patterns: tuple[str, ...] = STABLE_PATTERNS,
    order: tuple[str, ...] = PROBE_ORDER,
) -> list[ScanResult]:
    from curlnav.doctor.checks import PASSED, User, check_port

    ports = find_ports(patterns)
    stable = _stable_names(stable_patterns)
    user = User.current()
    refused = {p: check_port("scan", p, user) for p in ports}
    found = identify_in_parallel([p for p in ports if refused[p].status == PASSED], order)
    out = []
    for port in ports:
        link = stable.get(os.path.realpath(port), "")
        if port in found:
            ident, tried = found[port]
        else:  # not a device, or not this user's to open: why, with the fix
            ident, tried = None, {"port": f"{refused[port].message}; {refused[port].fix}"}
        out.append(ScanResult(port, ident, link if link != port else "", tried))
    return out


def report(results: list[ScanResult]) -> list[str]:
    """What was found, one line a port, then the robot.toml lines to paste."""
    lines = []
    if not results:
        return ["no serial ports found"]
    for r in results:
        if r.identity is None:
            lines.append(
                f"{r.port}: nothing identified (" + "; ".join(f"{role}: {why}" for role, why in r.tried.items()) + ")"
            )
        else:
            alias = f" ({r.stable_name})" if r.stable_name else ""
            lines.append(f"{r.port}{alias}: {r.identity.summary}")
    by_role: dict[str, ScanResult] = {}
    for r in results:
        if r.identity is not None:
            by_role.setdefault(r.identity.role, r)
    lines += ["", "# robot.toml: the ports found (`curlnav udev-rules` gives them fixed names)"]
    for role in SECTIONS:
        hit = by_role.get(role)
        lines.append(f"[{role}]")
        if hit is None or hit.identity is None:
            lines.append("# port = ...   not found: is it plugged in?")
        else:
            lines.append(
                f'port = "{hit.name}"   # {hit.identity.device}'
                + (f", {hit.identity.serial}" if hit.identity.serial else "")
            )
    return lines


def as_json(results: list[ScanResult]) -> list[dict[str, object]]:
    return [
        {
            "port": r.port,
            "stable_name": r.stable_name,
            "role": r.identity.role if r.identity else None,
            "device": r.identity.device if r.identity else None,
            "summary": r.identity.summary if r.identity else None,
            "details": r.identity.details if r.identity else {},
            "tried": r.tried,
        }
        for r in results
    ]
