"""Firmware safety rules in the virtual UNO, against a wheel with inertia: the single-channel
closed loop through a reversal, and the time-to-live ceiling."""

from __future__ import annotations

import dataclasses

from curlnav.protocol import Drive, SetConfig, StatusFlag
from curlnav.sim.vuno import q15

MAX_TPS = 1800


def _configure(link, **changes):
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    link.expect_ack(SetConfig(**{**fields, **changes}))


def _heavy_wheels(uno):
    """200 ms time constant (a tracked robot) and a load: the wheel cannot stop at once."""
    for side in ("left", "right"):
        uno.set(f"{side}.gamma", 5)
        uno.set(f"{side}.load", 0.5)


def _hold(uno, link, ratio, ms, step_ms=5):
    """DRIVE(ratio) re-sent every 100 ms; samples (pwm sign, wheel drive, rps) per wheel."""
    samples = []
    for t in range(0, ms, step_ms):
        if t % 100 == 0:
            link.send(Drive(q15(ratio), q15(ratio), 300))
        link.step(step_ms)
        pwm = uno.get("pwm")
        wheels = uno.get("wheels")
        for side in ("left", "right"):
            samples.append((side, pwm[f"{side}_dir"], wheels[f"{side}_drive"],
                            float(wheels[f"{side}_rps"])))
    return samples


def test_single_channel_reversal_brakes_first_and_never_drives_against_the_wheel(uno, link):
    _heavy_wheels(uno)
    _configure(link, control_mode=1, encoder_mode=0, max_speed_tps=MAX_TPS, stop_mode=1)
    _hold(uno, link, 0.6, 2000)
    assert uno.wheels()["left_rps"] > 1.0
    after = _hold(uno, link, -0.6, 2500)
    for side in ("left", "right"):
        dirs = [d for s, d, _, _ in after if s == side]
        rps = [w for s, _, _, w in after if s == side]
        # braking, never reverse, while the wheel still turns forward
        assert dirs[0] == "brake"
        assert all(d == "brake" for d, w in zip(dirs, rps) if w > 0.05), (dirs[:30], rps[:30])
        # then exactly one change: from braking to reverse, no forward PWM ever again
        assert "fwd" not in dirs
        changes = sum(1 for a, b in zip(dirs, dirs[1:]) if a != b)
        assert changes == 1, dirs
        # and the wheel ends up at the target, turning the right way
        counts_per_rev = 2 * int(uno.params()["ppr"])
        assert rps[-1] * counts_per_rev < -0.9 * 0.6 * MAX_TPS
    assert link.telemetry[-1].flags & StatusFlag.CLOSED_LOOP


def test_one_long_ttl_frame_stops_at_the_ceiling(uno, link):
    _heavy_wheels(uno)
    link.send(Drive(q15(0.5), q15(0.5), 60000))   # a minute asked for, then the host dies
    link.step(490)
    assert uno.get("pwm")["left_dir"] == "fwd"
    link.step(20)
    assert uno.get("pwm")["left_dir"] != "fwd"
    status = link.status()
    assert status.ttl_clamped == 1 and status.ttl_expiries == 1


def test_boot_coasts_until_the_first_command(uno, link):
    """stop_mode is brake by default, yet from boot the bridge lets the wheels run free."""
    assert link.config().stop_mode == 1
    pwm = uno.get("pwm")
    assert (pwm["left_in1"], pwm["left_in2"], pwm["right_in1"], pwm["right_in2"]) == ("0",) * 4
    assert uno.get("wheels")["left_drive"] == "coast" == uno.get("wheels")["right_drive"]
    link.send(Drive(q15(0.3), q15(0.3), 100))
    link.step(150)                                  # the TTL ran out: now stop_mode applies
    assert uno.get("wheels")["left_drive"] == "brake"
