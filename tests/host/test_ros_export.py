"""`curlnav log export` of a log with no robot configuration (as `McapRecorder` writes one for a
bare control cycle) and an upside-down LIDAR: the commands still go in as ratios and
diagnostics, the mount's transform reads back as the same mount, and what is left out is said.
The IMU readings become sensor_msgs/Imu in REP 103's order and units. The twin run's full round
trip is tests/hil/test_ros_twin_export.py."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from curlnav.cli import main
from curlnav.drivers.bno055 import MotionReading
from curlnav.drivers.urg04lx import Scan
from curlnav.estimation.ekf import Estimate
from curlnav.guidance import GuidanceConfig
from curlnav.perception.lidar import LidarMount
from curlnav.protocol import Telemetry
from curlnav.ros.bagreplay import _mount_from_tf
from curlnav.runtime.cycle import ControlCycle
from curlnav.runtime.log import McapRecorder

TARGET = (4.0, 0.0)
MOUNT = LidarMount(0.12, 0.02, 0.1, upside_down=True)


def _log(path: Path, cycles: int = 6) -> Path:
    cfg = GuidanceConfig()
    rec = McapRecorder(path, TARGET, cfg, mount=MOUNT)
    cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
    ranges = np.full(682, 2500, dtype=np.int32)
    wall = np.column_stack((np.full(5, 1.5), np.linspace(-0.3, 0.3, 5)))
    for k in range(cycles):
        t = 1000.0 + 0.1 * k  # the host's monotonic clock: uptime, not zero
        est = Estimate(t, 0.1 * k, 0.0, 0.0, 0.3, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
        cmd = cycle.step(est, wall, None)
        rec.command(t, cmd)
        rec.cycle(t, Scan(ranges, 44, 1, 0, t - 0.01, t - 0.01, k), est, wall, cmd, cycle.last_result)
        rec.telemetry(t + 0.005, Telemetry(k, 10 * k, 11 * k, 5, 6, 100, -100, k, 0))
        # the chip's quaternion is (w, x, y, z); none before its fusion has a solution
        q = None if k == 0 else (math.cos(0.35), 0.0, 0.0, math.sin(0.35))
        rec.imu(t + 0.002, MotionReading(319.9, 0.0, 0.0, q, (1.5, -3.0, 45.0), (0.25, -0.5, 9.81), t))
    rec.close()
    return path


def test_a_log_without_the_robot_exports_what_it_can_and_says_what_not(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = _log(tmp_path / "run.mcap")
    bag = tmp_path / "bag"
    assert main(["log", "export", str(log), "--ros2", str(bag)]) == 0
    printed = capsys.readouterr().out
    assert "note: /cmd_vel and /joint_states left out" in printed
    with AnyReader([bag]) as reader:
        topics = {t: (i.msgtype, i.msgcount) for t, i in reader.topics.items()}
        assert "/cmd_vel" not in topics and "/joint_states" not in topics
        assert topics["/wheel_ratios"] == ("std_msgs/msg/Float64MultiArray", 6)
        assert topics["/scan"] == ("sensor_msgs/msg/LaserScan", 6)
        assert reader.start_time == 1000 * 10**9 - 10**7  # the first scan's time, to the ns
        (conn,) = [c for c in reader.connections if c.topic == "/tf_static"]
        ((_, _, raw),) = list(reader.messages(connections=[conn]))
        tf, _imu = reader.deserialize(raw, conn.msgtype).transforms  # type: ignore[attr-defined]
    mount = _mount_from_tf({tf.child_frame_id: (tf.header.frame_id, tf.transform)}, "base_link", "laser")
    assert mount.upside_down and mount.x == pytest.approx(MOUNT.x)
    assert mount.y == pytest.approx(MOUNT.y) and mount.yaw == pytest.approx(MOUNT.yaw)
    assert math.isfinite(mount.yaw)


def test_export_refuses_what_is_not_a_run_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "export", str(tmp_path / "none.mcap"), "--ros2", str(tmp_path / "b")]) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    assert main(["log", "export", str(junk), "--ros2", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(junk) in err and len(err.splitlines()) == 1


def test_imu_readings_become_sensor_msgs_imu_in_rep103_terms(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = _log(tmp_path / "run.mcap")
    bag = tmp_path / "bag"
    assert main(["log", "export", str(log), "--ros2", str(bag)]) == 0
    assert re.search(r"^  /imu +6  sensor_msgs/msg/Imu$", capsys.readouterr().out, re.M)
    with AnyReader([bag]) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/imu"]
        got = [(t, reader.deserialize(raw, conn.msgtype)) for _, t, raw in reader.messages(connections=[conn])]
        (static_conn,) = [c for c in reader.connections if c.topic == "/tf_static"]
        ((_, _, raw),) = list(reader.messages(connections=[static_conn]))
        frames = [
            (tf.header.frame_id, tf.child_frame_id) for tf in reader.deserialize(raw, static_conn.msgtype).transforms
        ]
    assert frames == [("base_link", "laser"), ("base_link", "imu")]
    assert [t for t, _ in got] == [round((1000.0 + 0.1 * k + 0.002) * 1e9) for k in range(6)]
    first, later = got[0][1], got[1][1]
    assert first.orientation_covariance[0] == -1.0  # no fusion solution yet: no orientation
    assert later.header.frame_id == "imu" and list(later.orientation_covariance) == [0.0] * 9
    o = later.orientation
    assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, math.sin(0.35), math.cos(0.35))  # x, y, z, w
    w = later.angular_velocity  # degrees per second -> radians per second
    assert (w.x, w.y, w.z) == pytest.approx((math.radians(1.5), math.radians(-3.0), math.radians(45.0)))
    a = later.linear_acceleration
    assert (a.x, a.y, a.z) == (0.25, -0.5, 9.81) and list(later.linear_acceleration_covariance) == [0.0] * 9
