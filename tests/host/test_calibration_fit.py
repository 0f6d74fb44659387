"""The calibration maths against hand-worked values: the cubic fit and R^2, the dead-band edge,
the firmware's Q16.16 arithmetic and the 1% rounding check, and the calibration file."""

from __future__ import annotations

import math

import pytest

from curlnav.calibration import (
    CalibrationError,
    common_top_speed,
    deadband_edge,
    encode_branch,
    firmware_pwm,
    fit_branch,
    fixed_point,
)
from curlnav.calibration.files import load_file
from curlnav.calibration.fit import BranchFit, to_q16
from curlnav.calibration.sweep import Sweep, fit_sweeps
from curlnav.sim.vuno import plant_calibration


def cubic(u, c):
    return c[0] + c[1] * u + c[2] * u * u + c[3] * u**3


def test_fit_recovers_an_exact_cubic():
    c = (100.0, 800.0, 50.0, -20.0)
    w_c = 2000.0
    us = [0.05 * k for k in range(1, 21)]
    fit = fit_branch(0, [cubic(u, c) for u in us], [u * w_c for u in us], w_c, 100.0)
    assert fit.coeffs == pytest.approx(c, abs=1e-7)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert fit.max_residual < 1e-7


def test_r2_and_residuals_by_hand():
    # On five equally spaced points, (1, -4, 6, -4, 1) is orthogonal to every cubic: the fit of
    # 100 + 10 u + that pattern is 100 + 10 u, the residuals are the pattern (sum of squares
    # 70) and the total sum of squares is 1000 + 70, so R^2 = 1000 / 1070.
    bump = (1.0, -4.0, 6.0, -4.0, 1.0)
    us = [0.0, 1.0, 2.0, 3.0, 4.0]
    pwm = [100.0 + 10.0 * u + b for u, b in zip(us, bump)]
    fit = fit_branch(2, pwm, us, 1.0, 0.0)
    assert fit.coeffs == pytest.approx((100.0, 10.0, 0.0, 0.0), abs=1e-9)
    assert fit.residuals == pytest.approx(bump, abs=1e-9)
    assert fit.r2 == pytest.approx(1000.0 / 1070.0, abs=1e-12)
    assert fit.max_residual == pytest.approx(6.0)
    assert fit.rms_residual == pytest.approx(math.sqrt(70.0 / 5.0))


def test_fit_uses_only_samples_at_or_above_the_dead_band():
    # below the edge the wheel stands still whatever the PWM: those samples are not the curve
    pwm = [40, 80, 120, 200, 400, 600, 800, 1000]
    speed = [0, 0, 10, 90, 290, 490, 690, 890]  # w = PWM - 110 above the edge
    fit = fit_branch(1, pwm, speed, 890.0, 120.0)
    assert fit.pwm == (120, 200, 400, 600, 800, 1000)
    assert fit.coeffs == pytest.approx((110.0, 890.0, 0.0, 0.0), abs=1e-6)
    assert fit.deadband_pwm == 120
    assert fit.top_speed == 890.0


def test_fit_needs_five_samples_and_a_positive_top_speed():
    with pytest.raises(CalibrationError, match="left forward: 4 samples"):
        fit_branch(0, [200, 400, 600, 800], [1, 2, 3, 4], 4.0, 100.0)
    with pytest.raises(CalibrationError, match="positive"):
        fit_branch(0, [200, 400, 600, 800, 1000], [1, 2, 3, 4, 5], 0.0, 100.0)


def test_deadband_edge():
    assert deadband_edge([40, 80, 120, 160], [0, 0, 5, 30], moving=1.0) == 120
    # unsorted input, reverse speeds count by magnitude
    assert deadband_edge([160, 40, 120, 80], [-30, 0, -5, 0], moving=1.0) == 120
    # a wheel that turns at 80 but stalls at 120 is not past its dead band until 160
    assert deadband_edge([40, 80, 120, 160, 200], [0, 3, 0, 20, 40], moving=1.0) == 160
    with pytest.raises(CalibrationError, match="did not turn at any PWM up to 200"):
        deadband_edge([100, 200], [0.5, 0.2], moving=1.0)


def test_common_top_speed_is_the_slowest_branch():
    assert common_top_speed([2140.0, 1956.7, 1870.0, 2046.7]) == 1870.0
    with pytest.raises(CalibrationError):
        common_top_speed([2000.0, 0.0, 1.0, 1.0])


def test_firmware_pwm_by_hand():
    q = (100 << 16, 800 << 16, 0, 0)
    # u = 16384: 800 * 2^16 * 16384 >> 15 = 400 * 2^16; + 100 * 2^16 = 500 * 2^16 -> 500
    assert firmware_pwm(q, 16384) == 500
    # u = 32767: 52428800 * 32767 >> 15 = 52427200; + 6553600 = 58980800 = 899.98 * 2^16 -> 900
    assert firmware_pwm(q, 32767) == 900
    assert firmware_pwm(q, 0) == 100
    assert firmware_pwm((-(5 << 16), 0, 0, 0), 1000) == 0  # below 0 -> 0
    assert firmware_pwm((0, 2000 << 16, 0, 0), 32767) == 1000  # above 1000 -> 1000
    # the shift floors: -1 * 1 >> 15 is -1, not 0
    assert firmware_pwm((1 << 16, -1, 0, 0), 1) == 1


def test_q16_rounding():
    assert to_q16(1.5) == 98304
    assert to_q16(-0.25) == -16384
    assert to_q16(100.0) == 6553600
    with pytest.raises(CalibrationError, match="c1 = 40000 does not fit"):
        to_q16(40000.0, "c1")


def _line(c0, c1, branch=0):
    return BranchFit(
        branch=branch,
        coeffs=(c0, c1, 0.0, 0.0),
        deadband_pwm=math.ceil(c0),
        r2=1.0,
        residuals=(0.0,),
        u=(1.0,),
        pwm=(c0 + c1,),
        top_speed=1.0,
    )


def test_fixed_point_error_within_one_percent():
    # PWM = 100 + 800 u: the output is a whole permille, at most 0.5 from the exact value, plus
    # what the shift by 15 (u / 32768 where u is / 32767) loses: at most 800 / 32768 = 0.0244.
    # A PWM error of 0.5244 is 0.5244 / 800 = 0.066% of full speed.
    fx = fixed_point(_line(100.0, 800.0))
    assert fx.q == (6553600, 52428800, 0, 0)
    assert 0.49 <= fx.max_error_pwm <= 0.5 + 800 / 32768
    assert fx.max_error_speed <= (0.5 + 800 / 32768) / 800
    assert fx.ok
    assert fx.message().c1 == 52428800


def test_fixed_point_refuses_a_too_coarse_branch():
    # PWM = 500 + 20 u: the whole speed range is 20 permille, so rounding to whole permille
    # (0.5) is 0.5 / 20 = 2.5% of full speed, above the 1% limit
    fx = fixed_point(_line(500.0, 20.0))
    assert not fx.ok
    assert fx.max_error_speed == pytest.approx(0.025, abs=1e-3)


def test_encode_branch_is_what_the_virtual_uno_loads():
    params = {
        "supply_v": "12",
        "left.gain_fwd": "0.3",
        "left.gain_rev": "0.28",
        "left.deadband_fwd": "1.2",
        "left.deadband_rev": "1.4",
        "right.gain_fwd": "0.27",
        "right.gain_rev": "0.29",
        "right.deadband_fwd": "1.5",
        "right.deadband_rev": "1.3",
    }
    w_c, msgs = plant_calibration(params)
    # w_c = 0.98 * min(gain (12 - V_db)) = 0.98 * 0.27 * 10.5; left forward c0 = 1000 * 1.2 / 12
    assert w_c == pytest.approx(0.98 * 0.27 * 10.5)
    assert msgs[0].c0 == 100 * 65536 and msgs[0].deadband_pwm == 100
    assert msgs[0].c1 == round(1000 * w_c / (0.3 * 12) * 65536)
    assert msgs[2] == encode_branch(2, (125.0, 1000 * w_c / (0.27 * 12), 0.0, 0.0), 125)


def _sweep(direction, lines):
    sw = Sweep(direction)
    for motor, (edge, gain) in enumerate(lines):
        pwm = [edge] + list(range(200, 1001, 100))
        sw.samples[motor] = [(float(p), gain * (p - edge + 1)) for p in pwm]
        sw.edges[motor] = float(edge)
    return sw


def test_fit_sweeps_normalises_to_the_slowest_and_refuses_a_bad_branch():
    good = fit_sweeps([_sweep(0, [(100, 2.0), (120, 1.9)]), _sweep(1, [(110, 2.1), (105, 2.0)])])
    assert good.ok and good.refusals == []
    assert good.w_common == pytest.approx(1.9 * 881)  # right forward at 1000
    assert [f.branch for f in good.fits] == [0, 1, 2, 3]
    assert all(f.r2 > 0.999999 for f in good.fits)
    bad = _sweep(1, [(110, 2.1), (105, 2.0)])
    # the right wheel's reverse speeds jump about: a wheel that slips or a noisy encoder
    bad.samples[1] = [(p, w * (1.0 if k % 2 else 0.3)) for k, (p, w) in enumerate(bad.samples[1])]
    refused = fit_sweeps([_sweep(0, [(100, 2.0), (120, 1.9)]), bad])
    assert not refused.ok
    assert refused.refusals[0].startswith("right reverse: R^2 = ")
    # the curve through such samples is not even monotonic: its fixed point is refused too
    assert all(r.startswith("right reverse: ") for r in refused.refusals)
    assert "below the threshold 0.99" in refused.refusals[0]


def test_calibration_file_is_checked(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("format = 1\n[[branch]]\nindex = 0\nq16 = [1, 2, 3]\ndeadband_pwm = 5\n")
    with pytest.raises(CalibrationError, match="index 0, 1, 2 and 3"):
        load_file(path)
    rows = "".join(f"[[branch]]\nindex = {i}\nq16 = [1, 2, 3, 4]\ndeadband_pwm = 5\n" for i in range(4))
    path.write_text("format = 1\n" + rows.replace("deadband_pwm = 5", "deadband_pwm = 1001", 1))
    with pytest.raises(CalibrationError, match="branch 0 .*deadband_pwm must be an integer"):
        load_file(path)
    path.write_text("format = 1\n" + rows)
    assert [m.branch for m in load_file(path)] == [0, 1, 2, 3]
    path.write_text("format = 1\n[[branch]\n")
    with pytest.raises(CalibrationError, match="not TOML"):
        load_file(path)
    with pytest.raises(CalibrationError, match="missing.toml"):
        load_file(tmp_path / "missing.toml")


def test_progress_bar_counts_to_its_total():
    import io

    from curlnav.calibration.sweep import Progress

    out = io.StringIO()
    bar = Progress(4, stream=out, width=8)
    for k in range(5):  # one too many: stays at 4/4
        bar.advance(f"step {k}")
    lines = out.getvalue().splitlines()
    assert lines[0] == "calibrate [##......]   1/4 step 0"
    assert lines[-1] == "calibrate [########]   4/4 step 4"
    quiet = io.StringIO()
    Progress(4, stream=quiet, enabled=False).advance("x")
    assert quiet.getvalue() == ""
