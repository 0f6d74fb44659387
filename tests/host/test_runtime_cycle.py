"""The control cycle: it steers only on a usable estimate, and says so on the wire."""

from __future__ import annotations

import math

import pytest

from curlnav.estimation.estimator import Estimator
from curlnav.estimation.odometry import WheelGeometry
from curlnav.protocol import Drive, Stop, decode_frame
from curlnav.runtime import ControlCycle
from curlnav.steering import wheel_multipliers

GEOM = WheelGeometry(wheel_radius_m=0.05, track_m=0.2, ticks_per_rev=1000)
TICKS_PER_M = 1000 / (2 * math.pi * 0.05)


def aligned_estimator(speed=0.3, seconds=10.0):
    """An Estimator that has had its straight start-up run along +x, fed every 0.1 s."""
    est = Estimator(GEOM)
    t = 0.0
    for k in range(int(seconds * 10) + 1):
        t = k * 0.1
        d = speed * t
        est.on_imu_heading_deg(t, 0.0)  # compass heading 0 = world +x here (offset found at start)
        est.on_encoders(t, round(d * TICKS_PER_M), round(d * TICKS_PER_M))
        est.on_uwb(t, d, 0.0)
    return est, t


def test_no_command_before_the_estimate_is_aligned():
    cycle = ControlCycle((10.0, 0.0))
    cmd = cycle.step(Estimator(GEOM).estimate(0.0), [])
    assert cmd.stop and "aligning" in cmd.reason
    _, msg = decode_frame(cmd.frame(7))
    assert isinstance(msg, Stop)


def test_a_usable_estimate_drives_along_the_field():
    est, t = aligned_estimator()
    cycle = ControlCycle((10.0, 0.0), cruise=0.5, ttl_ms=250)
    cmd = cycle.step(est.estimate(t), [])  # no obstacles: straight at the target, which is ahead
    assert not cmd.stop and cmd.mode == "sparse"
    assert (cmd.left, cmd.right) == pytest.approx((0.5, 0.5), abs=0.02)
    header, msg = decode_frame(cmd.frame(42))
    assert header.seq == 42 and isinstance(msg, Drive) and msg.ttl_ms == 250
    assert msg.left == round(cmd.left * 32767) and msg.right == round(cmd.right * 32767)


def test_target_to_the_left_turns_left():
    est, t = aligned_estimator()
    e = est.estimate(t)
    cycle = ControlCycle((e.x, e.y + 5.0))  # 90 degrees to the left of the heading
    cmd = cycle.step(e, [])
    assert (cmd.left, cmd.right) == pytest.approx(wheel_multipliers(math.pi / 2 - e.theta), abs=1e-9)
    assert cmd.right > cmd.left


def test_stale_position_stops_the_robot_and_names_the_sensor():
    est, t = aligned_estimator()
    cycle = ControlCycle((10.0, 0.0))
    assert not cycle.step(est.estimate(t), []).stop
    for k in range(1, 31):  # 3 s more: the IMU keeps talking, the UWB tag has gone silent
        est.on_imu_heading_deg(t + 0.1 * k, 0.0)
    cmd = cycle.step(est.estimate(t + 3.0), [])
    assert cmd.stop and "no UWB position" in cmd.reason
    assert isinstance(decode_frame(cmd.frame(1))[1], Stop)


def test_target_reached_stops():
    est, t = aligned_estimator()
    e = est.estimate(t)
    cmd = ControlCycle((e.x + 0.1, e.y), goal_tolerance_m=0.3).step(e, [])
    assert cmd.stop and cmd.reason == "target reached"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"cruise": 0.0}, "cruise"),
        ({"cruise": 1.5}, "cruise"),
        ({"ttl_ms": 0}, "ttl_ms"),
        ({"goal_tolerance_m": -1.0}, "goal_tolerance_m"),
    ],
)
def test_bad_settings_are_refused_before_anything_moves(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ControlCycle((1.0, 0.0), **kwargs)
    with pytest.raises(ValueError, match="target"):
        ControlCycle((math.nan, 0.0))
