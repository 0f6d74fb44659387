"""Motor calibration maths: dead-band edge, the cubic PWM(u) per branch, and its fixed point.

A branch is one motor in one direction (index = motor * 2 + direction, as on the wire). The
sweep gives pairs (PWM_i, w_i): PWM permille in, steady wheel speed out. With w_c the slowest
branch's top speed, every branch is fitted by least squares as

    PWM(u) = c0 + c1 u + c2 u^2 + c3 u^3,    u = w / w_c,

so a command u asks every wheel for the same speed u w_c. The firmware evaluates it in Q16.16
with u in Q15 (firmware/README.md, "Calibration"); `firmware_pwm` does the same arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from curlnav.protocol import SetCalibration

BRANCH_NAMES = ("left forward", "left reverse", "right forward", "right reverse")
Q16 = 1 << 16
Q15_ONE = 32767
I32_MIN, I32_MAX = -(1 << 31), (1 << 31) - 1


class CalibrationError(ValueError):
    """Measurements or a fit that cannot give a calibration; the message says why."""


@dataclass(frozen=True)
class BranchFit:
    """The least-squares cubic of one branch and how well it fits."""

    branch: int
    coeffs: tuple[float, float, float, float]  # c0..c3, PWM permille
    deadband_pwm: int
    r2: float
    residuals: tuple[float, ...]  # measured PWM - fitted PWM, per sample
    u: tuple[float, ...]  # the samples the fit used
    pwm: tuple[float, ...]
    top_speed: float  # speed at the sweep's highest PWM

    @property
    def name(self) -> str:
        return BRANCH_NAMES[self.branch]

    @property
    def max_residual(self) -> float:
        return max((abs(r) for r in self.residuals), default=0.0)

    @property
    def rms_residual(self) -> float:
        return math.sqrt(sum(r * r for r in self.residuals) / len(self.residuals))

    def pwm_at(self, u: float | np.ndarray) -> float | np.ndarray:
        c0, c1, c2, c3 = self.coeffs
        return c0 + u * (c1 + u * (c2 + u * c3))


@dataclass
class FixedPoint:
    """A branch's coefficients in Q16.16 and the worst speed error rounding them costs."""

    branch: int
    q: tuple[int, int, int, int]
    deadband_pwm: int
    max_error_pwm: float  # worst |firmware PWM - exact PWM| over u in [0, 1]
    max_error_speed: float  # the same as a fraction of full speed (du)
    limit: float = 0.01
    ok: bool = field(init=False)

    def __post_init__(self) -> None:
        self.ok = self.max_error_speed <= self.limit

    def message(self) -> SetCalibration:
        return set_calibration(self.branch, self.q, self.deadband_pwm)


def deadband_edge(pwm: Sequence[float], speed: Sequence[float], moving: float) -> float:
    """The lowest PWM whose |speed| is above `moving`, among PWMs above every still one.

    A wheel that turns at one PWM and stands at a higher one (a stall) makes the edge the PWM
    after the last still sample, so the dead band covers every PWM seen not to turn the wheel."""
    if len(pwm) != len(speed) or not len(pwm):
        raise CalibrationError(f"dead band: need equal, non-empty PWM and speed lists, got {len(pwm)} and {len(speed)}")
    order = sorted(range(len(pwm)), key=lambda i: pwm[i])
    edge = None
    for i in order:
        if abs(speed[i]) > moving:
            if edge is None:
                edge = pwm[i]
        else:
            edge = None
    if edge is None:
        raise CalibrationError(
            f"the wheel did not turn at any PWM up to {max(pwm):g} permille (no speed above {moving:g})"
        )
    return edge


def fit_branch(
    branch: int, pwm: Sequence[float], speed: Sequence[float], w_common: float, deadband_pwm: float
) -> BranchFit:
    """Least-squares cubic PWM(u) through the samples at or above the dead-band edge."""
    if not (math.isfinite(w_common) and w_common > 0):
        raise CalibrationError(f"common top speed must be positive, got {w_common}")
    p = np.asarray(pwm, dtype=float)
    w = np.abs(np.asarray(speed, dtype=float))
    keep = p >= deadband_pwm
    p, w = p[keep], w[keep]
    u = w / w_common
    if len(p) < 5:
        raise CalibrationError(
            f"{BRANCH_NAMES[branch]}: {len(p)} samples above the dead band "
            "(at least 5 are needed for a cubic with a residual)"
        )
    design = np.vander(u, 4, increasing=True)
    coeffs, *_ = np.linalg.lstsq(design, p, rcond=None)
    fitted = design @ coeffs
    residuals = p - fitted
    total = float(np.sum((p - p.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residuals**2)) / total if total > 0 else 0.0
    return BranchFit(
        branch=branch,
        coeffs=(float(coeffs[0]), float(coeffs[1]), float(coeffs[2]), float(coeffs[3])),
        deadband_pwm=int(math.ceil(deadband_pwm - 1e-9)),
        r2=r2,
        residuals=tuple(float(r) for r in residuals),
        u=tuple(float(x) for x in u),
        pwm=tuple(float(x) for x in p),
        top_speed=float(w[np.argmax(p)]),
    )


def common_top_speed(top_speeds: Sequence[float]) -> float:
    """w_c: the slowest branch's top speed, the speed a command of 1 asks of every wheel."""
    if not top_speeds or min(top_speeds) <= 0:
        raise CalibrationError(f"every branch needs a positive top speed, got {list(top_speeds)}")
    return float(min(top_speeds))


# ---- the firmware's fixed point ---------------------------------------------------------------


def to_q16(c: float, name: str = "coefficient") -> int:
    q = round(c * Q16)
    if not I32_MIN <= q <= I32_MAX:
        raise CalibrationError(f"{name} = {c:g} does not fit Q16.16 in an i32")
    return q


def _sat32(x: int) -> int:
    return max(I32_MIN, min(I32_MAX, x))


def firmware_pwm(q: Sequence[int], u_q15: int) -> int:
    """PWM permille as the firmware works it out (Horner in Q16.16, u in Q15), before the dead
    band is applied."""
    acc = q[3]
    for c in (q[2], q[1], q[0]):
        acc = _sat32(((acc * u_q15) >> 15) + c)  # >> floors, as the firmware's shift does
    if acc <= 0:
        return 0
    if acc >= 1000 << 16:
        return 1000
    return (acc + 0x8000) >> 16


def fixed_point(fit: BranchFit, limit: float = 0.01) -> FixedPoint:
    """Round a fit to Q16.16 and measure, over every Q15 u, what the firmware's arithmetic
    loses: |PWM_fw(u) - PWM(u)| in permille, and that as a speed error du = dPWM / PWM'(u)."""
    c = fit.coeffs
    q = (
        to_q16(c[0], f"{fit.name} c0"),
        to_q16(c[1], f"{fit.name} c1"),
        to_q16(c[2], f"{fit.name} c2"),
        to_q16(c[3], f"{fit.name} c3"),
    )
    u_q15 = np.arange(0, Q15_ONE + 1, 16, dtype=np.int64)
    u_q15[-1] = Q15_ONE
    fw = np.array([firmware_pwm(q, int(x)) for x in u_q15], dtype=float)
    u = u_q15 / Q15_ONE
    exact = np.clip(fit.pwm_at(u), 0.0, 1000.0)
    err = np.abs(fw - exact)
    c0, c1, c2, c3 = fit.coeffs
    slope = np.abs(c1 + 2 * c2 * u + 3 * c3 * u * u)
    # the clamp at 0 / 1000 is where the board ends, not a rounding error
    inside = (exact > 0.0) & (exact < 1000.0)
    du = np.where(inside, err / np.maximum(slope, 1e-9), 0.0)
    return FixedPoint(
        branch=fit.branch,
        q=q,
        deadband_pwm=fit.deadband_pwm,
        max_error_pwm=float(err[inside].max(initial=0.0)),
        max_error_speed=float(du.max(initial=0.0)),
        limit=limit,
    )


def set_calibration(branch: int, q: Sequence[int], deadband_pwm: int) -> SetCalibration:
    """One branch in Q16.16 as the SET_CALIBRATION message."""
    if not 0 <= branch <= 3:
        raise CalibrationError(f"branch must be 0..3, got {branch}")
    if not 0 <= deadband_pwm <= 1000:
        raise CalibrationError(f"{BRANCH_NAMES[branch]}: dead band {deadband_pwm} is outside 0..1000 permille")
    return SetCalibration(
        branch=branch, c0=int(q[0]), c1=int(q[1]), c2=int(q[2]), c3=int(q[3]), deadband_pwm=int(deadband_pwm)
    )


def encode_branch(branch: int, coeffs: Sequence[float], deadband_pwm: int) -> SetCalibration:
    """Float coefficients (PWM permille) to the SET_CALIBRATION message, rounded to Q16.16."""
    return set_calibration(
        branch, [to_q16(c, f"{BRANCH_NAMES[branch]} c{i}") for i, c in enumerate(coeffs)], deadband_pwm
    )
