"""Pre-run checks for the robot (`curlnav doctor`), stable device names and the boot service.

    results = run_checks(Path("robot.toml"))          # every check a run depends on, in order
    print("\n".join(format_result(r) for r in results))

`checks` holds the checks (ports, devices, the firmware's state, the configuration, the log
folder), `devices` the read-only identification of each device by its own protocol, `scan`
the search for which serial device is which, `udev` the udev rules (`curlnav udev-rules`) and
`service` the systemd unit (`curlnav service`).
"""

from __future__ import annotations

from curlnav.doctor.checks import (
    FAILED,
    PASSED,
    SKIPPED,
    WARNING,
    CheckResult,
    User,
    check_names,
    format_result,
    prerun_checks,
    run_checks,
)

__all__ = [
    "FAILED",
    "PASSED",
    "SKIPPED",
    "WARNING",
    "CheckResult",
    "User",
    "check_names",
    "format_result",
    "prerun_checks",
    "run_checks",
]
