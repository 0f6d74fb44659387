"""Firmware safety rules in the virtual UNO, against a wheel with inertia: the single-channel
closed loop through a reversal, the quadrature runaway failsafe and encoder polarity, the
time-to-live ceiling and the boot state."""

from __future__ import annotations

import dataclasses

from curlnav.protocol import Drive, EncoderPolarityFlag, SetConfig, StatusFlag, Stop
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
            samples.append((side, pwm[f"{side}_dir"], wheels[f"{side}_drive"], float(wheels[f"{side}_rps"])))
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
    link.send(Drive(q15(0.5), q15(0.5), 60000))  # a minute asked for, then the host dies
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
    link.step(150)  # the TTL ran out: now stop_mode applies
    assert uno.get("wheels")["left_drive"] == "brake"


def test_inverted_quadrature_encoder_runs_away_is_stopped_then_fixed_by_polarity(uno, link):
    _heavy_wheels(uno)
    uno.set("quadrature", 1)
    uno.set("right.invert", 1)  # right A/B swapped against its motor
    _configure(link, control_mode=1, encoder_mode=1, max_speed_tps=4 * 900)
    link.send(Drive(q15(0.3), q15(0.3), 300))
    tripped_ms = None
    for ms in range(0, 1000, 10):
        link.step(10)
        if uno.get("pwm")["right_dir"] != "fwd" and ms > 50:
            tripped_ms = ms
            break
        if ms % 100 == 90:
            link.send(Drive(q15(0.3), q15(0.3), 300))
    assert tripped_ms is not None and tripped_ms < 600, tripped_ms
    link.step(30)
    assert link.telemetry[-1].flags & StatusFlag.RUNAWAY
    link.send(Drive(q15(0.3), q15(0.3), 300))  # refused while the fault holds
    link.step(50)
    assert uno.get("pwm")["left_dir"] != "fwd" and uno.get("pwm")["right_dir"] != "fwd"
    status = link.status()
    assert status.runaway_faults == 1 and status.fault_refused >= 1
    link.send(Stop())
    _configure(link, encoder_polarity=EncoderPolarityFlag.RIGHT_INVERTED)
    for _ in range(10):
        link.send(Drive(q15(0.3), q15(0.3), 300))
        link.step(200)
    t = link.telemetry[-1]
    assert not t.flags & StatusFlag.RUNAWAY
    assert t.right_speed_tps > 0.8 * 0.3 * 4 * 900 and uno.wheels()["right_rps"] > 0


def test_dead_tick_starves_the_watchdog_which_resets_with_motors_off(firmware):
    from curlnav.protocol import ResetCauseFlag
    from curlnav.sim.vuno import FirmwareLink, VirtualUno

    with VirtualUno(firmware, seed=3) as uno:
        uno.step(20)
        link = FirmwareLink(uno)
        link.hello()
        link.send(Drive(q15(0.5), q15(0.5), 300))
        link.step(50)
        assert uno.get("pwm")["left_dir"] == "fwd"
        assert uno.command("fault timer2-stop")["timer2"] == "stopped"
        # the clock is frozen: no TTL can expire; only the watchdog (250 ms) can stop this
        link.step(200)
        assert uno.get("status")["wdt_resets"] == "0"
        assert uno.get("pwm")["left_dir"] == "fwd"
        link.step(150)
        assert uno.get("status")["wdt_resets"] == "1"
        pwm = uno.get("pwm")
        assert pwm["left_dir"] == pwm["right_dir"] == "coast"  # boot state: motors off
        link.step(100)
        reply = link.hello()
        assert reply.reset_cause & ResetCauseFlag.WATCHDOG
        assert link.telemetry[-1].flags & StatusFlag.WAITING_FIRST_COMMAND


def _armature_current(params, wheels, side):
    """Armature current as a fraction of stall current (supply / R) in the plant's model: the
    voltage the bridge applies less the wheel's back-EMF (its speed over the branch's gain)."""
    rps = float(wheels[f"{side}_rps"])
    gain = float(params[f"{side}.gain_fwd" if rps >= 0 else f"{side}.gain_rev"])
    return (float(wheels[f"{side}_volts"]) - rps / gain) / float(params["supply_v"])


def test_open_loop_reversal_ramps_through_a_braked_zero(uno, link):
    """Full forward to full reverse: a braked zero, then the reverse rises at the slew limit, so
    the armature current stays at the brake current of the turning wheel (about 0.9 of stall),
    where a reversal applied at once draws about twice stall; a STOP still cuts at once."""
    assert link.config().ramp_pwm_per_ms == 10
    params = uno.params()
    for _ in range(3):
        link.send(Drive(q15(1.0), q15(1.0), 400))
        link.step(150)
    assert uno.get("pwm")["left_dir"] == "fwd" and uno.wheels()["left_rps"] > 3.0
    link.send(Drive(q15(-1.0), q15(-1.0), 400))
    link.step(1)
    peak, dirs = 0.0, []
    for ms in range(200):
        wheels = uno.get("wheels")
        dirs.append(wheels["left_drive"])
        peak = max(peak, *(abs(_armature_current(params, wheels, s)) for s in ("left", "right")))
        link.step(1)
    while dirs and dirs[0] == "fwd":  # the frame is still on the wire
        dirs.pop(0)
    assert dirs[0] == "brake", dirs[:5]
    assert "fwd" not in dirs
    assert peak < 1.0, f"peak armature current {peak:.2f} x stall"
    assert dirs[-1] == "rev" and float(uno.get("wheels")["left_volts"]) < -11.9
    link.send(Stop())
    link.step(1)
    assert uno.get("wheels")["left_drive"] in ("brake", "coast")
