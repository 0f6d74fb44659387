"""Motor calibration: sweep each motor branch with RAW_PWM, fit the cubic PWM(u), load it.

`fit` holds the maths (no I/O); `sweep` talks to a board (or the virtual UNO) over any link
with `send(msg)` and `step(ms)`; `files` writes the TOML file and the plots; `cli` is
`curlnav calibrate`.
"""

from __future__ import annotations

from curlnav.calibration.fit import (
    BRANCH_NAMES,
    BranchFit,
    CalibrationError,
    FixedPoint,
    common_top_speed,
    deadband_edge,
    encode_branch,
    firmware_pwm,
    fit_branch,
    fixed_point,
    set_calibration,
)

__all__ = [
    "BRANCH_NAMES",
    "BranchFit",
    "CalibrationError",
    "FixedPoint",
    "common_top_speed",
    "deadband_edge",
    "encode_branch",
    "firmware_pwm",
    "fit_branch",
    "fixed_point",
    "set_calibration",
]
