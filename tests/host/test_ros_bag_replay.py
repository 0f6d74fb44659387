"""`curlnav bag-replay` on the real URG-04LX log written as ROS bags by tools/urglog_to_bags.py
(ROS 1, ROS 2 with MCAP and with SQLite storage): its hits are `curlnav lidar-replay`'s to the
millimetre, scan by scan; the beam geometry and timing come from the messages; a bad bag is one
line naming what is missing, exit status 2."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curlnav.cli import main
from curlnav.perception.replay import DEFAULT_LOG, Replay, replay_log
from curlnav.ros import msgs as M
from curlnav.ros.bagreplay import BagReplay, replay_bag

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "urglog_to_bags.py"
MM = 1e-3


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    if not DEFAULT_LOG.exists():
        pytest.skip(f"real URG log not found at {DEFAULT_LOG}")
    out = tmp_path_factory.mktemp("ros")
    for storage in ("mcap", "sqlite3"):
        subprocess.run(
            [sys.executable, str(TOOL), "--log", str(DEFAULT_LOG), "--out", str(out), "--storage", storage],
            check=True,
            capture_output=True,
            text=True,
        )
    return {
        "ros1": out / "urg04lx-mines.bag",
        "mcap": out / "urg04lx-mines-ros2",
        "sqlite": out / "urg04lx-mines-ros2-sqlite",
    }


@pytest.fixture(scope="module")
def lidar() -> Replay:
    if not DEFAULT_LOG.exists():
        pytest.skip(f"real URG log not found at {DEFAULT_LOG}")
    return replay_log(DEFAULT_LOG)


def _agree(rep: BagReplay, lidar: Replay, n: int) -> float:
    """The largest distance between a bag-replay hit and lidar-replay's, over the first n scans
    (each scan must have the same hits, in the same order)."""
    worst = 0.0
    assert len(rep.cycles) >= n
    for i, (cycle, ref) in enumerate(zip(rep.cycles[:n], lidar.hits[:n])):
        assert cycle.hits is not None, f"scan {i} had no pose"
        assert len(cycle.hits) == len(ref), f"scan {i}: {len(cycle.hits)} hits, lidar-replay {len(ref)}"
        assert cycle.hits.error_codes == ref.error_codes and cycle.hits.self_hits == ref.self_hits
        if len(ref):
            worst = max(worst, float(np.max(np.hypot(*(cycle.hits.points - ref.points).T))))
    return worst


def test_ros1_bag_hits_are_lidar_replays(bags: dict[str, Path], lidar: Replay) -> None:
    rep = replay_bag(bags["ros1"], "/scan", "/odom", (5.0, 0.0))
    assert rep.kind == "ROS 1" and len(rep.cycles) == len(lidar.hits) == 756
    worst = _agree(rep, lidar, 756)
    assert worst < MM, f"hits {worst * 1000:.4f} mm apart"
    assert sum(len(c.hits) for c in rep.cycles if c.hits) == lidar.totals["hits"]
    # the mount came from the bag's /tf_static, not a default
    assert rep.mount_source == "tf base_link -> laser" and rep.mount.x == pytest.approx(0.145)
    s = rep.summary
    assert s["cycles"] == 756 and s["drives"] + s["stops"] == 756
    assert s["stops"] == sum(s["stop_reasons"].values())
    assert s["odometry_path_m"] == pytest.approx(lidar.totals["path_length_m"], rel=1e-9)


def test_ros2_mcap_bag_hits_are_lidar_replays(bags: dict[str, Path], lidar: Replay) -> None:
    rep = replay_bag(bags["mcap"], "/scan", "/odom", (5.0, 0.0), limit=300)
    assert rep.kind == "ROS 2" and len(rep.cycles) == 300
    assert _agree(rep, lidar, 300) < MM


def test_cli_on_the_sqlite_bag_writes_commands_picture_summary(
    bags: dict[str, Path], lidar: Replay, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    status = main(
        [
            "bag-replay",
            str(bags["sqlite"]),
            "--scan",
            "/scan",
            "--odom",
            "/odom",
            "--target",
            "5,0",
            "--limit",
            "200",
            "--out",
            str(out),
        ]
    )
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert "ROS 2 bag" in printed and "200 cycles" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cycles"] == 200 and summary["hits"] == sum(len(h) for h in lidar.hits[:200])
    rows = (out / "commands.csv").read_text().splitlines()
    assert len(rows) == 201 and rows[0].startswith("t_s,left,right,stop,reason")
    assert (out / "bag-replay.png").stat().st_size > 20_000


# ---- bad bags -----------------------------------------------------------------------------------


def _fails(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    status = main(["bag-replay", *args, "--target", "1,0"])
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1, err
    return err


def test_a_missing_topic_is_named(bags: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    err = _fails(capsys, str(bags["ros1"]), "--scan", "/base_scan", "--odom", "/odom", "--out", str(tmp_path))
    assert "no topic /base_scan" in err and "sensor_msgs/msg/LaserScan" in err and "/scan (" in err
    err = _fails(
        capsys, str(bags["mcap"]), "--scan", "/scan", "--odom", "/odom", "--imu", "/imu", "--out", str(tmp_path)
    )
    assert "no topic /imu" in err and "sensor_msgs/msg/Imu" in err


def test_a_topic_of_the_wrong_type_is_named(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    err = _fails(capsys, str(bags["mcap"]), "--scan", "/odom", "--odom", "/odom", "--out", str(tmp_path))
    assert "topic /odom is nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan" in err


@pytest.mark.parametrize("which", ["ros1", "mcap", "sqlite"])
def test_a_truncated_bag_is_refused_in_one_line(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path, which: str
) -> None:
    src = bags[which]
    if src.is_dir():
        cut = tmp_path / src.name
        shutil.copytree(src, cut)
        storage = next(p for p in cut.iterdir() if p.suffix in (".mcap", ".db3"))
        data = storage.read_bytes()
        storage.write_bytes(data[: len(data) // 3])
    else:
        cut = tmp_path / src.name
        cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    err = _fails(capsys, str(cut), "--scan", "/scan", "--odom", "/odom", "--out", str(tmp_path))
    assert str(cut) in err and "cut short or damaged" in err


def test_paths_that_are_not_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    err = _fails(capsys, str(tmp_path / "empty"), "--scan", "/scan", "--odom", "/odom")
    assert "without metadata.yaml is not a ROS 2 bag" in err
    (tmp_path / "x.mcap").write_bytes(b"nothing")
    err = _fails(capsys, str(tmp_path / "x.mcap"), "--scan", "/scan", "--odom", "/odom")
    assert "not a ROS 1 .bag file" in err and "metadata.yaml" in err
    err = _fails(capsys, str(tmp_path / "gone.bag"), "--scan", "/scan", "--odom", "/odom")
    assert "no such bag" in err


# ---- geometry from the messages -----------------------------------------------------------------


def _synthetic_bag(
    path: Path,
    *,
    time_increment: float,
    tf: bool = True,
    angle_min: float = 0.0,
    ranges: list[float] | None = None,
    imu_yaw_rate: float | None = None,
    imu_orientation: bool = True,
) -> Path:
    """A ROS 2 bag: a robot driving along x at 1 m/s (odometry every 10 ms for 1 s, heading 0)
    and one scan at t = 0.5 s whose beams all look the same way (angle increments of 1e-6 rad),
    2 m unless `ranges` says otherwise; with `imu_yaw_rate`, an IMU on /imu turning from 0.3 rad
    at that rate (its own heading, not the odometry's)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = M.typestore(2)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        odom = w.add_connection("/odom", M.ODOMETRY, typestore=ts)
        scan = w.add_connection("/scan", M.LASER_SCAN, typestore=ts)
        if tf:
            static = w.add_connection("/tf_static", M.TF_MESSAGE, typestore=ts)
            w.write(
                static,
                1,
                M.serialize(
                    ts,
                    2,
                    M.tf_message(ts, [M.transform(ts, 1, "base_link", "lidar", 0.1, 0.0, M.yaw_quaternion(ts, 0.0))]),
                ),
            )
        base = 10**9
        for k in range(101):
            t = base + k * 10_000_000
            w.write(odom, t, M.serialize(ts, 2, M.odometry(ts, t, "odom", "base_link", k * 0.01, 0.0, 0.0, 1.0, 0.0)))
        if imu_yaw_rate is not None:
            imu = w.add_connection("/imu", M.IMU, typestore=ts)
            for k in range(101):
                t = base + k * 10_000_000
                m = M.imu(ts, t, "imu", 0.3 + imu_yaw_rate * k * 0.01, imu_yaw_rate)
                if not imu_orientation:
                    m.orientation_covariance[0] = -1.0
                w.write(imu, t, M.serialize(ts, 2, m))
        t = base + 500_000_000
        msg = M.laser_scan(
            ts,
            t,
            "lidar",
            angle_min=angle_min,
            angle_increment=1e-6,
            ranges=np.array(ranges or [2.0] * 5),
            range_min=0.1,
            range_max=4.0,
            time_increment=time_increment,
        )
        w.write(scan, t, M.serialize(ts, 2, msg))
    return path


def _points(rep: BagReplay) -> np.ndarray:
    hits = rep.cycles[0].hits
    assert hits is not None
    return hits.points


def test_each_beam_is_placed_from_the_pose_of_its_own_time(tmp_path: Path) -> None:
    bag = _synthetic_bag(tmp_path / "b", time_increment=0.05)
    rep = replay_bag(bag, "/scan", "/odom", (10.0, 0.0))
    x = _points(rep)[:, 0]
    # the robot is at 0.5 + 0.05 i m when beam i is measured; mount 0.1 m, range 2 m
    assert x == pytest.approx(0.5 + 0.05 * np.arange(5) + 0.1 + 2.0, abs=1e-6)
    flat = replay_bag(bag, "/scan", "/odom", (10.0, 0.0), deskew=False)
    assert _points(flat)[:, 0] == pytest.approx(np.full(5, 2.6), abs=1e-6)


def test_angles_and_range_limits_come_from_the_message(tmp_path: Path) -> None:
    # range_min 0.1 and range_max 4 m, the message's: not the URG-04LX's 0.02 and 5.6 m
    bag = _synthetic_bag(
        tmp_path / "b", time_increment=0.0, angle_min=math.pi / 2, ranges=[2.0, 0.05, 2.0, 4.5, 2.0, math.inf]
    )
    rep = replay_bag(bag, "/scan", "/odom", (10.0, 0.0))
    hits = rep.cycles[0].hits
    assert hits is not None and (hits.error_codes, hits.out_of_range) == (1, 2)
    # beams at 90 degrees: 2 m to the left of the sensor, 0.1 m ahead of the robot at x = 0.5
    assert _points(rep)[:, 1] == pytest.approx(np.full(3, 2.0), abs=1e-5)
    assert _points(rep)[:, 0] == pytest.approx(np.full(3, 0.6), abs=1e-5)


def test_the_heading_comes_from_the_imu_when_asked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _synthetic_bag(tmp_path / "b", time_increment=0.0, imu_yaw_rate=0.5)
    rep = replay_bag(bag, "/scan", "/odom", (10.0, 0.0), imu_topic="/imu")
    # the IMU turned 0.25 rad by the scan, from the odometry's heading at its first reading
    yaw = 0.25
    assert rep.cycles[0].pose == pytest.approx((0.5, 0.0, yaw))
    assert _points(rep)[0] == pytest.approx((0.5 + 2.1 * math.cos(yaw), 2.1 * math.sin(yaw)), abs=1e-5)
    bad = _synthetic_bag(tmp_path / "c", time_increment=0.0, imu_yaw_rate=0.5, imu_orientation=False)
    err = _fails(capsys, str(bad), "--scan", "/scan", "--odom", "/odom", "--imu", "/imu", "--out", str(tmp_path))
    assert "/imu has no orientation" in err


def test_a_bag_without_the_mount_transform_asks_for_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _synthetic_bag(tmp_path / "b", time_increment=0.0, tf=False)
    err = _fails(capsys, str(bag), "--scan", "/scan", "--odom", "/odom", "--out", str(tmp_path))
    assert "no transform base_link -> lidar" in err and "--mount" in err
    status = main(
        [
            "bag-replay",
            str(bag),
            "--scan",
            "/scan",
            "--odom",
            "/odom",
            "--target",
            "1,0",
            "--mount",
            "0.3,0,0",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert status == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["mount"]["x"] == 0.3 and summary["mount"]["from"] == "given"


def test_a_named_out_folder_with_results_is_kept_unless_force(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "earlier"
    out.mkdir()
    (out / "summary.json").write_text('{"cycles": 1}\n')
    args = [str(bags["ros1"]), "--scan", "/scan", "--odom", "/odom", "--limit", "3", "--out", str(out)]
    err = _fails(capsys, *args)
    assert "already holds summary.json" in err and "--force" in err
    assert (out / "summary.json").read_text() == '{"cycles": 1}\n' and not (out / "commands.csv").exists()
    assert main(["bag-replay", *args, "--target", "1,0", "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["cycles"] == 3


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--target", "1", "--target must be X,Y"),
        ("--mount", "0.1,0", "--mount must be X,Y,YAW_DEG"),
        ("--limit", "0", "--limit"),
    ],
)
def test_bad_option_values_are_one_line(
    option: str, value: str, words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["bag-replay", "x.bag", "--scan", "/scan", "--odom", "/odom", "--target", "1,0", option, value])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1 and words in err
