"""`curlnav service --config robot.toml --target X,Y [--install]`: run the robot at boot.

The systemd unit runs `curlnav run` with the configuration (which refuses to start when a
pre-run check fails). systemd stops it with SIGINT, which the runtime takes as Ctrl-C: STOP to
the board, then every port closed. When the run fails (a device lost for good, a refused
start while a device is still coming up) the robot has been sent STOP, and systemd starts it
again after RestartSec, at most StartLimitBurst times in StartLimitIntervalSec. stdout and
stderr go to the journal (`journalctl -u curlnav`); each run's MCAP log goes to the working
directory's logs/ folder.
"""

from __future__ import annotations

import argparse
import os
import pwd
import shutil
import sys
from pathlib import Path

from curlnav.doctor.install import install_file
from curlnav.errors import CliError

UNIT_FILE = Path("/etc/systemd/system/curlnav.service")
RESTART_SEC = 5
START_LIMIT_INTERVAL_S = 300
START_LIMIT_BURST = 10


def device_unit(path: str) -> str:
    """systemd's device unit for a /dev path (as `systemd-escape --path --suffix=device`)."""
    out = []
    for i, ch in enumerate(path.strip("/")):
        if ch == "/":
            out.append("-")
        elif ch.isalnum() or ch in ":_" or (ch == "." and i > 0):
            out.append(ch)
        else:
            out.append("".join(f"\\x{b:02x}" for b in ch.encode()))
    return "".join(out) + ".device"


def curlnav_command() -> list[str]:
    """The absolute command that runs this curlnav (its console script, else python -m)."""
    script = Path(sys.executable).parent / "curlnav"
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    found = shutil.which("curlnav")
    if found:
        return [os.path.abspath(found)]
    return [sys.executable, "-m", "curlnav"]


def make_unit(
    config: Path,
    target: tuple[float, float],
    *,
    user: str,
    workdir: Path,
    ports: list[str],
    group: str = "dialout",
    extra: list[str] | None = None,
) -> str:
    cmd = (
        curlnav_command()
        + ["run", "--config", str(config.resolve()), "--target", f"{target[0]:g},{target[1]:g}"]
        + (extra or [])
    )
    devices = [device_unit(p) for p in ports if p.startswith("/dev/")]
    lines = [
        "# curlnav: the robot's runtime at boot (written by `curlnav service`)",
        "[Unit]",
        f"Description=curlnav: drive the robot to ({target[0]:g}, {target[1]:g}) with {config.name}",
        "After=network.target" + "".join(f" {d}" for d in devices),
    ]
    if devices:
        lines.append("Wants=" + " ".join(devices))
    lines += [
        f"StartLimitIntervalSec={START_LIMIT_INTERVAL_S}",
        f"StartLimitBurst={START_LIMIT_BURST}",
        "",
        "[Service]",
        "Type=simple",
        f"User={user}",
        f"SupplementaryGroups={group}",
        f"WorkingDirectory={workdir.resolve()}",
        "Environment=PYTHONUNBUFFERED=1",
        "ExecStart=" + " ".join(_quote(a) for a in cmd),
        "# SIGINT is Ctrl-C to the runtime: it sends STOP to the board, then closes every port",
        "KillSignal=SIGINT",
        "TimeoutStopSec=10",
        "Restart=on-failure",
        f"RestartSec={RESTART_SEC}",
        "StandardOutput=journal",
        "StandardError=journal",
        "SyslogIdentifier=curlnav",
        "",
        "[Install]",
        "WantedBy=multi-user.target",
        "",
    ]
    return "\n".join(lines)


def _quote(arg: str) -> str:
    if arg and all(c.isalnum() or c in "/._-,:=+@" for c in arg):
        return arg
    return '"' + arg.replace("\\", "\\\\").replace('"', '\\"') + '"'


def register(subparsers: argparse._SubParsersAction) -> None:
    from curlnav.runtime.cli import _target

    p = subparsers.add_parser(
        "service",
        help="a systemd unit that runs `curlnav run` at boot",
        description="Print (or --install) a systemd unit that runs `curlnav run` with the "
        "configuration at boot, stops the robot on `systemctl stop`, starts it again after a "
        "failure, and logs to the journal and to WORKDIR/logs/ (MCAP).",
    )
    p.add_argument("--config", type=Path, required=True, help="the robot's TOML configuration")
    p.add_argument("--target", type=_target, required=True, metavar="X,Y", help="target in the UWB frame, metres")
    p.add_argument("--user", help="run as this user (default: the one who runs this command, or $SUDO_USER under sudo)")
    p.add_argument(
        "--workdir",
        type=Path,
        help="working directory; the MCAP logs go to its logs/ (default: the configuration's folder)",
    )
    p.add_argument(
        "--install", action="store_true", help=f"write the unit to {UNIT_FILE} (or --unit-file) and reload systemd"
    )
    p.add_argument("--unit-file", type=Path, default=UNIT_FILE, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from curlnav.runtime.config import ConfigError, load_config

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        raise CliError(f"service: {exc}") from None
    user = args.user or os.environ.get("SUDO_USER") or pwd.getpwuid(os.geteuid()).pw_name
    try:
        pwd.getpwnam(user)
    except KeyError:
        raise CliError(f"service: --user {user!r} is not a user on this machine") from None
    workdir = args.workdir or args.config.resolve().parent
    if not workdir.is_dir():
        raise CliError(f"service: --workdir {workdir} is not a folder")
    ports = [getattr(config, role).port for role in ("firmware", "lidar", "uwb", "imu")]
    text = make_unit(args.config, args.target, user=user, workdir=workdir, ports=ports)
    if not args.install:
        print(text, end="")
        return 0
    path: Path = args.unit_file
    install_file(path, text, "service", UNIT_FILE.parent, [["systemctl", "daemon-reload"]])
    print(
        f"start it now and at every boot: sudo systemctl enable --now {path.stem}; "
        f"follow it: journalctl -u {path.stem} -f"
    )
    return 0
