"""`curlnav imu-calibration --port PORT --save FILE`: keep the BNO055's calibration for next time.

The BNO055 calibrates itself while it is moved (gyroscope: hold it still; accelerometer: a few
still poses; magnetometer: figures of eight) and forgets it at power-off. This command shows the
four calibration levels (0 to 3) as they rise, and once all are 3 reads the 22 offset bytes in
CONFIG mode and saves them; `imu.calibration` in the robot's configuration writes them back at
every start.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from curlnav.clikit import add_force_option, number
from curlnav.errors import CliError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "imu-calibration",
        help="save the BNO055's calibration once it is fully calibrated",
        description="Show the BNO055's calibration levels while you move it; when system, "
        "gyroscope, accelerometer and magnetometer are all at 3, read its offsets and save "
        "them to FILE (for imu.calibration in the robot's configuration).",
    )
    p.add_argument("--port", required=True, help="the BNO055's serial port")
    p.add_argument(
        "--save",
        type=Path,
        required=True,
        metavar="FILE",
        help="where to save the offsets (an existing file is kept unless --force)",
    )
    add_force_option(p)
    p.add_argument(
        "--timeout",
        type=number("--max-time", positive=True, unit="seconds"),
        default=300.0,
        metavar="S",
        help="give up after S seconds (default 300)",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from curlnav.clikit import output_file
    from curlnav.drivers.bno055 import Bno055
    from curlnav.drivers.errors import DriverError

    # checked before the minutes of moving the sensor about, not after
    output_file(args.save, "imu-calibration: --out", force=args.force)
    try:
        with Bno055(args.port) as imu:
            deadline = time.monotonic() + args.timeout
            shown = None
            while True:
                status = imu.calibration_status()
                levels = (status.sys, status.gyr, status.acc, status.mag)
                if levels != shown:
                    print(
                        f"calibration: system {status.sys}, gyroscope {status.gyr}, "
                        f"accelerometer {status.acc}, magnetometer {status.mag} (3 is full)",
                        flush=True,
                    )
                    shown = levels
                if status.fully_calibrated:
                    break
                if time.monotonic() > deadline:
                    raise CliError(
                        f"imu-calibration: not fully calibrated after {args.timeout:g} s "
                        f"(levels {levels}); nothing saved"
                    )
                time.sleep(0.2)
            cal = imu.read_calibration()
    except DriverError as exc:
        raise CliError(f"imu-calibration: {exc}") from None
    try:
        cal.save(args.save)
    except OSError as exc:
        raise CliError(f"imu-calibration: --out {args.save}: {exc.strerror or exc}") from None
    print(f"saved {args.save}: {cal.fields()}")
    return 0
