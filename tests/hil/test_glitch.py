"""The hall glitch filter in the virtual UNO: an edge storm on the hall lines (`fault edge-storm`,
noise such as PWM coupling into an encoder cable) leaves the firmware running (no watchdog
reset, telemetry at its period, time-to-live still obeyed), is counted in STATUS, and real
ticks are still counted. On the firmware before the filter a 100 kHz storm on both lines starved
the 1 kHz tick and ended in watchdog resets (7 in 3 s), and every storm edge was a tick."""

from __future__ import annotations

import dataclasses

import pytest

from curlnav.protocol import RawPwm, SetConfig, Stop
from curlnav.sim.vuno import FirmwareLink, VirtualUno, VunoError

FAILSAFE_STOPPED = 1 << 0
WRAP = 1 << 32


def _configure(link, **changes):
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    link.expect_ack(SetConfig(**{**fields, **changes}))


def _edges(uno):
    w = uno.wheels()
    return w["left_edges_a"], w["right_edges_a"]


def _ticks(link):
    t = link.telemetry[-1]
    return t.left_ticks, t.right_ticks


def _still(link, ms=400):
    """Stop and wait until the wheels stand: telemetry and the plant then agree on the counts
    (on a turning wheel a frame is a few edges old when it arrives)."""
    link.send(Stop())
    link.step(ms)


def _drive(link, ms, pwm=700):
    for _ in range(ms // 100):
        link.send(RawPwm(left=pwm, right=pwm, ttl_ms=300))
        link.step(100)


def test_real_ticks_at_full_speed_all_count(firmware):
    """The default filter (250 us) passes every real edge of a wheel at full PWM with an encoder
    of 480 pulses per revolution (over 2700 edges/s, nearly three times the default
    max_speed_tps), counted exactly from standstill to standstill."""
    with VirtualUno(firmware, ppr=480) as uno:
        link = FirmwareLink(uno)
        link.step(20)
        link.hello()
        assert link.config().min_edge_us == 250
        _still(link, 100)
        e0, t0 = _edges(uno), _ticks(link)
        _drive(link, 1500, pwm=1000)
        w = uno.wheels()
        assert min(w[f"{s}_rps"] for s in ("left", "right")) * 2 * 480 > 2700  # edges/s
        _still(link)
        e1, t1 = _edges(uno), _ticks(link)
        assert [t1[i] - t0[i] for i in (0, 1)] == [e1[i] - e0[i] for i in (0, 1)]
        s = link.status()
        assert (s.left_edge_glitches, s.right_edge_glitches) == (0, 0)
        assert uno.get("status")["wdt_resets"] == "0"


def test_edge_storm_on_both_hall_lines(uno, link):
    """100 kHz of noise on both hall lines for 3 s while the robot drives: the loop runs, the
    watchdog is fed, the storm is counted, a lost host still stops the wheels, and the counts
    stay near the real ones (today's firmware counted 100 000 ticks a second per wheel)."""
    storm_ms = 3000
    _drive(link, 500)
    e0, t0 = _edges(uno), _ticks(link)
    link.telemetry.clear()
    assert uno.command(f"fault edge-storm left 100000 {storm_ms}")["edge_storm"] == "left"
    assert uno.command(f"fault edge-storm right 100000 {storm_ms}")["edge_storm"] == "right"
    _drive(link, 1500)
    # the host goes quiet mid-storm: the time-to-live still runs out
    link.step(400)
    assert link.telemetry[-1].flags & FAILSAFE_STOPPED and link.telemetry[-1].left_pwm == 0
    _drive(link, 1200)  # the storm ends meanwhile
    faults = uno.get("faults")
    assert faults["storm_left"] == "0" and faults["storm_right"] == "0"
    assert int(faults["storm_left_edges"]) >= 299_000 and int(faults["storm_right_edges"]) >= 299_000
    _drive(link, 300)
    e1, t1 = _edges(uno), _ticks(link)

    status = uno.get("status")
    assert status["wdt_resets"] == "0" and status["resets"] == "0"
    tel = link.telemetry
    gaps = {(b.time_ms - a.time_ms) % WRAP for a, b in zip(tel, tel[1:])}
    assert gaps == {20}, f"telemetry every 20 ms through the storm, got gaps {sorted(gaps)}"
    s = link.status()
    assert s.ttl_expiries == 1 and s.resets == 1
    # rejected edges: 8 a millisecond (FW_EDGE_BURST), then the interrupt waits for the tick
    assert s.left_edge_glitches >= 7 * storm_ms and s.right_edge_glitches >= 7 * storm_ms
    assert s.left_edge_glitches <= 9 * storm_ms and s.right_edge_glitches <= 9 * storm_ms
    for i in (0, 1):
        real, counted = e1[i] - e0[i], t1[i] - t0[i]
        assert real > 3000
        assert abs(counted - real) <= 0.2 * real, (i, counted, real)

    # and afterwards every real edge counts again, no glitch seen
    _still(link)
    e2, t2, g2 = _edges(uno), _ticks(link), link.status()
    _drive(link, 1000)
    _still(link)
    e3, t3, g3 = _edges(uno), _ticks(link), link.status()
    assert [t3[i] - t2[i] for i in (0, 1)] == [e3[i] - e2[i] for i in (0, 1)]
    assert (g3.left_edge_glitches, g3.right_edge_glitches) == (g2.left_edge_glitches, g2.right_edge_glitches)


def test_storm_on_one_wheel_leaves_the_other_alone(uno, link):
    _drive(link, 300)
    _still(link)
    e0, t0 = _edges(uno), _ticks(link)
    uno.command("fault edge-storm left 20000 500")
    _drive(link, 700)
    _still(link)
    e1, t1 = _edges(uno), _ticks(link)
    assert t1[1] - t0[1] == e1[1] - e0[1]
    s = link.status()
    assert s.left_edge_glitches > 0 and s.right_edge_glitches == 0
    # the stormed wheel: 10 000 noise edges in 500 ms; at most about one a millisecond passes
    # the filter (the first after the interrupt's wait), a real edge may be lost in the wait
    real, counted = e1[0] - e0[0], t1[0] - t0[0]
    assert -0.15 * real <= counted - real <= 500, (counted, real)


def test_with_the_filter_off_every_storm_edge_is_a_tick(uno, link):
    """min_edge_us 0 turns the filter off: the storm's edges are all counted (what the filter
    is for), and nothing is counted as a glitch."""
    _configure(link, min_edge_us=0)
    _still(link, 100)
    e0, t0 = _edges(uno), _ticks(link)
    uno.command("fault edge-storm left 10000 200")  # an even number of edges: 2000
    link.step(600)
    e1, t1 = _edges(uno), _ticks(link)
    assert e1 == e0  # the wheels stood still
    assert t1[0] - t0[0] == 2000 and t1[1] == t0[1]
    assert link.status().left_edge_glitches == 0


def test_edge_storm_command_is_checked(uno):
    for line, word in (
        ("fault edge-storm middle 1000 10", "'middle'"),
        ("fault edge-storm left 0 10", "'0'"),
        ("fault edge-storm left 200000 10", "'200000'"),
        ("fault edge-storm left fast 10", "'fast'"),
        ("fault edge-storm right 1000 0", "'0'"),
        ("fault edge-storm right 1000", "duration"),
    ):
        with pytest.raises(VunoError, match="fault edge-storm") as refused:
            uno.command(line)
        assert word in str(refused.value), (line, str(refused.value))
    assert uno.command("fault edge-storm right 1000 5")["hz"] == "1000"
    assert uno.command("fault clear")
    assert uno.get("faults")["storm_right"] == "0"
