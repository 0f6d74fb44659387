"""`curlnav log export LOG --ros2 DIR` on a lockstep twin run (the runtime, its drivers and the
firmware in the virtual UNO): the bag, read back by rosbags' own reader with the message
definitions the bag carries, has every topic with its standard type, as many messages as the
log, at the log's times to the nanosecond, and every message decodes to what the log holds:
the IMU readings as sensor_msgs/Imu and the twin's true pose as nav_msgs/Odometry too."""

from __future__ import annotations

import math
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ruamel.yaml import YAML

from curlnav.cli import main
from curlnav.runtime.log import read_log
from curlnav.runtime.topics import unpack_points

EXPECTED_TYPES = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/hits": "sensor_msgs/msg/PointCloud2",
    "/hits/soft": "sensor_msgs/msg/PointCloud2",
    "/estimate": "nav_msgs/msg/Odometry",
    "/pose": "geometry_msgs/msg/PoseStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/wheel_ratios": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/guidance/field": "std_msgs/msg/Float64MultiArray",
    "/guidance/markers": "visualization_msgs/msg/MarkerArray",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/imu": "sensor_msgs/msg/Imu",
    "/ground_truth/odom": "nav_msgs/msg/Odometry",
}


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _log_stamp(msg: dict[str, Any]) -> int:
    return int(msg["timestamp"]["sec"]) * 1_000_000_000 + int(msg["timestamp"]["nsec"])


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def read_bag(bag: Path) -> tuple[dict[str, str | None], dict[str, list[tuple[int, Any]]], tuple[int, int]]:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import ConnectionExtRosbag2

    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([bag]) as reader:  # the bag's own definitions, no type store of ours
        types = {t: i.msgtype for t, i in reader.topics.items()}
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        for conn, t, raw in reader.messages():
            assert isinstance(conn.ext, ConnectionExtRosbag2)
            assert conn.ext.serialization_format == "cdr"
            out[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
        span = (reader.start_time, reader.end_time)
    for topic, n in counts.items():
        assert len(out[topic]) == n, topic
    return types, out, span


def check_round_trip(log: Path, bag: Path) -> dict[str, int]:
    meta, topics = read_log(log)
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    types, msgs, (start, end) = read_bag(bag)
    assert types == EXPECTED_TYPES

    def times(topic: str) -> list[int]:
        return [_ns(t) for t, _ in topics[topic]]

    def bag_times(topic: str) -> list[int]:
        return [t for t, _ in msgs[topic]]

    all_log = sorted(_ns(t) for items in topics.values() for t, _ in items)
    assert start == all_log[0] and end - 1 <= all_log[-1] <= end  # the bag's time range is the log's

    # scans: the ranges as logged (in float32), the angles from the log's start and end
    assert bag_times("/scan") == times("/scan")
    for (_, m), (_, s) in zip(msgs["/scan"], topics["/scan"]):
        assert _stamp(m) == _log_stamp(s) and m.header.frame_id == "laser"
        np.testing.assert_array_equal(m.ranges, np.asarray(s["ranges"], dtype=np.float32))
        assert m.angle_min == pytest.approx(s["start_angle"], abs=1e-6)
        assert m.angle_max == pytest.approx(s["end_angle"], abs=1e-5)
        assert m.range_min == pytest.approx(0.02) and m.range_max == pytest.approx(5.6)
    # hits, hard and soft: the log's points (float32 in the bag) and D factors, in the map frame
    for topic in ("/hits", "/hits/soft"):
        assert bag_times(topic) == times(topic)
        for (_, m), (_, h) in zip(msgs[topic], topics[topic]):
            points, d = unpack_points(h)
            rows = np.frombuffer(bytes(m.data), dtype="<f4").reshape(-1, 4)
            assert m.header.frame_id == "map" and m.width == len(points)
            assert [f.name for f in m.fields] == ["x", "y", "z", "d"]
            np.testing.assert_allclose(rows[:, :2], points, atol=1e-5)
            np.testing.assert_array_equal(rows[:, 3], d.astype(np.float32))
    # the estimate as nav_msgs/Odometry, map -> base_link, wherever the cycle had a pose
    posed = [(t, e) for t, e in topics["/estimate"] if e["x"] is not None]
    assert bag_times("/estimate") == [_ns(t) for t, _ in posed]
    for (_, m), (_, e) in zip(msgs["/estimate"], posed):
        assert (m.header.frame_id, m.child_frame_id) == ("map", "base_link")
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == (e["x"], e["y"])
        assert _yaw(m.pose.pose.orientation) == pytest.approx(math.remainder(e["theta"], math.tau), abs=1e-9)
        assert m.twist.twist.linear.x == e["v"] and m.twist.twist.angular.z == e["omega"]
    assert bag_times("/pose") == times("/pose")
    # transforms: map -> base_link on /tf, one per log message; the mount once on /tf_static
    moving = [(t, f) for t, f in topics["/tf"] if f["parent_frame_id"] == "world"]
    mount = [f for _, f in topics["/tf"] if f["parent_frame_id"] == "base_link"]
    assert bag_times("/tf") == [_ns(t) for t, _ in moving]
    for (_, m), (_, f) in zip(msgs["/tf"], moving):
        (tf,) = m.transforms
        assert (tf.header.frame_id, tf.child_frame_id) == ("map", "base_link")
        assert tf.transform.translation.x == f["translation"]["x"]
        assert tf.transform.rotation.z == f["rotation"]["z"]
    ((t_static, static),) = msgs["/tf_static"]
    assert t_static == all_log[0]  # latched, from the start
    tf, imu_tf = static.transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "laser")
    assert all(tf.transform.translation.x == f["translation"]["x"] for f in mount)
    assert (imu_tf.header.frame_id, imu_tf.child_frame_id) == ("base_link", "imu")
    assert imu_tf.transform.rotation.w == 1.0 and imu_tf.transform.translation.x == 0.0
    # commands: the ratios exactly, the motion from the robot's track and top speed
    robot = meta["runtime"]["robot"]
    for topic in ("/cmd_vel", "/wheel_ratios", "/diagnostics"):
        assert bag_times(topic) == times("/command"), topic
    for (_, ratio), (_, vel), (_, diag), (_, c) in zip(
        msgs["/wheel_ratios"], msgs["/cmd_vel"], msgs["/diagnostics"], topics["/command"]
    ):
        assert list(ratio.data) == [c["left"], c["right"]]
        assert ratio.layout.dim[0].label == "left,right"
        v = 0.5 * (c["left"] + c["right"]) * robot["max_speed_mps"]
        w = (c["right"] - c["left"]) * robot["max_speed_mps"] / robot["track_m"]
        assert vel.twist.linear.x == pytest.approx(v) and vel.twist.angular.z == pytest.approx(w)
        (status,) = diag.status
        values = {kv.key: kv.value for kv in status.values}
        assert values["reason"] == c["reason"] and values["stop"] == str(c["stop"]).lower()
        assert float(values["left"]) == c["left"] and int(values["ttl_ms"]) == c["ttl_ms"]
    # the field, labelled; the scene as markers; the telemetry as wheel joint states
    assert bag_times("/guidance/field") == times("/field")
    for (_, m), (_, f) in zip(msgs["/guidance/field"], topics["/field"]):
        labels = m.layout.dim[0].label.split(",")
        got = dict(zip(labels, m.data))
        assert (got["Gx"], got["Gy"], got["theta_target"]) == (f["G"]["x"], f["G"]["y"], f["theta_target"])
        assert got["dense"] == (f["mode"] == "dense")
    assert bag_times("/guidance/markers") == times("/scene")
    arrows = sum(mk.type == 0 and mk.action == 0 for _, m in msgs["/guidance/markers"] for mk in m.markers)
    assert arrows == sum(len(e["arrows"]) for _, s in topics["/scene"] for e in s["entities"])
    assert bag_times("/joint_states") == times("/telemetry")
    turn = 2 * math.pi / robot["ticks_per_rev"]
    for (_, m), (_, tl) in zip(msgs["/joint_states"], topics["/telemetry"]):
        assert m.position[0] == pytest.approx(tl["left_ticks"] * turn)
    # the IMU readings: REP 103 (x, y, z, w; rad/s; m/s^2 with gravity) in the imu frame; the
    # BNO055 gives no covariances (all zeros: unknown), element 0 -1 where a reading had no value
    assert bag_times("/imu") == times("/imu")
    for (_, m), (_, r) in zip(msgs["/imu"], topics["/imu"]):
        assert _stamp(m) == _log_stamp(r) and m.header.frame_id == "imu"
        q = r["orientation"]
        assert q is not None  # the fake fuses from the first reading
        assert (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) == (q["x"], q["y"], q["z"], q["w"])
        assert m.angular_velocity.z == r["angular_velocity"]["z"]
        assert m.linear_acceleration.z == r["linear_acceleration"]["z"] == pytest.approx(9.81)
        # the quaternion and the compass heading the estimator was given are one orientation
        assert _yaw(m.orientation) == pytest.approx(math.remainder(-math.radians(r["heading_deg"]), math.tau), abs=2e-3)
        for cov in (m.orientation_covariance, m.angular_velocity_covariance, m.linear_acceleration_covariance):
            assert list(cov) == [0.0] * 9
    turning = [r["angular_velocity"]["z"] for _, r in topics["/imu"]]
    assert max(map(abs, turning)) > 0.05  # the robot turned, and the gyroscope saw it
    # the twin's true pose as nav_msgs/Odometry, map -> base_link, each step
    assert bag_times("/ground_truth/odom") == times("/truth")
    for (_, m), (_, g) in zip(msgs["/ground_truth/odom"], topics["/truth"]):
        assert _stamp(m) == _log_stamp(g)
        assert (m.header.frame_id, m.child_frame_id) == ("map", "base_link")
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == (
            g["pose"]["position"]["x"],
            g["pose"]["position"]["y"],
        )
        assert m.pose.pose.orientation.z == g["pose"]["orientation"]["z"]
        assert m.twist.twist.linear.x == g["v"] and m.twist.twist.angular.z == g["omega"]
    # the truth and the estimate agree to the estimator's accuracy (the truth is the twin's)
    truth_t = np.array([t for t, _ in topics["/truth"]])
    for t, e in posed:
        g = topics["/truth"][min(int(np.searchsorted(truth_t, t)), len(truth_t) - 1)][1]
        assert math.hypot(g["pose"]["position"]["x"] - e["x"], g["pose"]["position"]["y"] - e["y"]) < 0.3
    return {t: len(v) for t, v in msgs.items()}


@pytest.fixture(scope="module")
def twin_run(tmp_path_factory: pytest.TempPathFactory, firmware: Path) -> Path:
    out = tmp_path_factory.mktemp("twin")
    # a short run: 4 s of paper-sparse, the camera's soft hits included
    status = main(["twin", "paper-sparse", "--max-time", "4", "--out", str(out)])
    assert status in (0, 1)  # 1: the run was cut before it could reach the target, as asked
    return out / "run.mcap"


def test_a_twin_run_exported_round_trips_through_rosbags(
    twin_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag"
    assert main(["log", "export", str(twin_run), "--ros2", str(bag)]) == 0
    printed = capsys.readouterr().out
    counts = check_round_trip(twin_run, bag)
    assert counts["/scan"] >= 30 and counts["/hits/soft"] > 0 and counts["/joint_states"] > 100
    assert counts["/imu"] > 350 and counts["/ground_truth/odom"] > 350  # 100 Hz for 4 s
    assert printed.startswith(f"rosbag2 (MCAP, CDR) {bag}: ")
    assert re.search(rf"^  /scan +{counts['/scan']}  sensor_msgs/msg/LaserScan$", printed, re.M)


def test_export_refuses_to_overwrite_and_bad_logs(
    twin_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    assert main(["log", "export", str(twin_run), "--ros2", str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert "exists" in err and "--force" in err and len(err.splitlines()) == 1
    assert main(["log", "export", str(twin_run), "--ros2", str(bag), "--force"]) == 0
    capsys.readouterr()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert main(["log", "export", str(junk), "--ros2", str(tmp_path / "b2")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(junk) in err and len(err.splitlines()) == 1


def test_the_exported_bag_drives_bag_replay_with_its_imu_and_ground_truth(
    twin_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Both directions meet: the bag written from the twin's log is a bag `bag-replay` reads,
    with the true pose as the odometry and the exported IMU's orientation as the heading."""
    import json

    bag = tmp_path / "bag"
    assert main(["log", "export", str(twin_run), "--ros2", str(bag)]) == 0
    out = tmp_path / "replay"
    argv = ["bag-replay", str(bag), "--scan", "/scan", "--odom", "/ground_truth/odom", "--imu", "/imu"]
    assert main([*argv, "--target", "40,17.5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "from tf base_link -> laser" in printed
    summary = json.loads((out / "summary.json").read_text())
    _, topics = read_log(twin_run)
    assert summary["cycles"] == summary["posed_cycles"] == len(topics["/scan"])  # each scan had its true pose
