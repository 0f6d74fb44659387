"""Run logs: every message McapRecorder writes matches the schema its channel carries, the
Foxglove topics use Foxglove's schema names and fields (checked against foxglove-sdk's own
message types), /field is consistent with the guidance, replay repeats the run, and
`curlnav run` records by default."""

from __future__ import annotations

import base64
import json
import math

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from curlnav.cli import main
from curlnav.drivers.bno055 import MotionReading
from curlnav.drivers.urg04lx import Scan
from curlnav.estimation.ekf import Estimate
from curlnav.guidance import GuidanceConfig
from curlnav.perception.lidar import LidarMount
from curlnav.protocol import Telemetry
from curlnav.runtime.cycle import ControlCycle
from curlnav.runtime.log import McapRecorder, read_log
from curlnav.runtime.topics import SCHEMAS, unpack_points

TARGET = (5.0, 0.0)
FOXGLOVE = {
    "/scan": "foxglove.LaserScan",
    "/hits": "foxglove.PointCloud",
    "/hits/soft": "foxglove.PointCloud",
    "/pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/scene": "foxglove.SceneUpdate",
}


def _estimate(t, x, y, theta, usable=True, reason=""):
    return Estimate(t, x, y, theta, 0.2, 0.01, 0.0, np.eye(6), {}, frozenset(), usable, reason)


def record_run(path, cycles=12):
    """A short run past a wall of hits (the field turns the robot; it goes dense) with a soft
    hit, an unusable estimate in the middle (a STOP, no guidance) and telemetry."""
    cfg = GuidanceConfig()
    rec = McapRecorder(path, TARGET, cfg, mount=LidarMount(0.145, 0.01, 0.1, upside_down=True))
    cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
    ranges = np.full(682, 3000, dtype=np.int32)
    ranges[:5] = 7  # error codes stay in the scan as they came
    wall = np.column_stack((np.full(9, 1.5), np.linspace(-0.4, 0.4, 9)))
    results = []
    for k in range(cycles):
        t = 10.0 + 0.1 * k
        scan = Scan(ranges, 44, 1, 0, t - 0.01, t - 0.01, k)
        if k == 5:
            est = _estimate(t, math.nan, math.nan, math.nan, False, "no UWB fix yet")
        else:
            est = _estimate(t, 0.05 * k, 0.01 * k, 0.02 * k)
        hits = wall + np.array([0.0, 0.002 * k]) if est.usable else None
        soft = np.array([[1.0, 0.45 + 0.001 * k]]) if est.usable else None
        cmd = cycle.step(est, hits, soft)
        rec.command(t, cmd)
        rec.cycle(t, scan, est, hits, cmd, cycle.last_result, soft=soft)
        rec.telemetry(t + 0.005, Telemetry(k, 10 * k, 11 * k, 5, 6, 100, -100, k, 0))
        q = None if k == 0 else (1.0, 0.0, 0.0, 0.0)  # before the chip's fusion has a solution: none
        rec.imu(t + 0.002, MotionReading(0.0, 0.0, 0.0, q, (0.0, 0.0, 2.0 * k), (0.1, 0.0, 9.81), t))
        rec.truth(t + 0.003, 0.05 * k + 0.01, 0.01 * k, 0.02 * k, 0.5, 0.2)
        results.append((t, est, hits, soft, cmd, cycle.last_result))
    rec.close()
    return cfg, results


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    cfg, results = record_run(path)
    return path, cfg, results


def _channels_and_messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            yield schema, channel, json.loads(message.data)


def test_every_message_matches_the_schema_its_channel_carries(run_log):
    path, _, _ = run_log
    seen = {}
    validators = {}
    for schema, channel, msg in _channels_and_messages(path):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        if schema.id not in validators:
            doc = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(doc)
            assert doc["title"] == schema.name
            validators[schema.id] = jsonschema.Draft202012Validator(doc)
        validators[schema.id].validate(msg)
        seen.setdefault(channel.topic, [schema.name, 0])[1] += 1
    assert set(seen) == set(SCHEMAS)
    for topic, name in FOXGLOVE.items():
        assert seen[topic][0] == name, topic
    assert seen["/field"][0] == "curlnav.Field"
    assert seen["/scan"][1] == seen["/estimate"][1] == seen["/command"][1] == 12
    assert seen["/field"][1] == seen["/pose"][1] == seen["/hits"][1] == 11  # not the STOP cycle
    assert seen["/tf"][1] == 11 + 12  # world->base_link when posed, base_link->laser always
    assert seen["/imu"] == ["curlnav.Imu", 12] and seen["/truth"] == ["curlnav.Truth", 12]


def test_the_schemas_are_strict_enough_to_catch_a_wrong_field(run_log):
    path, _, _ = run_log
    validator = jsonschema.Draft202012Validator(SCHEMAS["/scan"])
    msg = next(m for _, c, m in _channels_and_messages(path) if c.topic == "/scan")
    validator.validate(msg)
    wrong = dict(msg, range=msg.pop("ranges"))  # a typo Foxglove would silently ignore
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(wrong)
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(dict(msg, ranges=[1.0], timestamp={"sec": -1, "nsec": 0}))


# foxglove-sdk's message types, for each nested field name of the well-known schemas
def _sdk_types():
    import foxglove.messages as fm

    return fm, {
        "timestamp": fm.Timestamp,
        "lifetime": fm.Duration,
        "pose": fm.Pose,
        "position": fm.Vector3,
        "orientation": fm.Quaternion,
        "translation": fm.Vector3,
        "rotation": fm.Quaternion,
        "size": fm.Vector3,
        "color": fm.Color,
        "fields": fm.PackedElementField,
        "entities": fm.SceneEntity,
        "deletions": fm.SceneEntityDeletion,
        "arrows": fm.ArrowPrimitive,
        "spheres": fm.SpherePrimitive,
        "metadata": fm.KeyValuePair,
    }


def _to_sdk(cls, msg, fm, types):
    kwargs = {}
    for key, value in msg.items():
        if key == "data":
            value = base64.b64decode(value)
        elif key == "type" and cls is fm.PackedElementField:
            value = {7: fm.PackedElementFieldNumericType.Float32, 8: fm.PackedElementFieldNumericType.Float64}[value]
        elif key == "type" and cls is fm.SceneEntityDeletion:
            value = [fm.SceneEntityDeletionType.MatchingId, fm.SceneEntityDeletionType.All][value]
        elif isinstance(value, dict):
            value = _to_sdk(types[key], value, fm, types)
        elif isinstance(value, list) and key in types:
            value = [_to_sdk(types[key], v, fm, types) for v in value]
        kwargs[key] = value
    return cls(**kwargs)  # TypeError on a field name the SDK does not know


def test_foxglove_topics_build_foxglove_sdk_messages(run_log):
    path, _, _ = run_log
    fm, types = _sdk_types()
    built = set()
    for schema, channel, msg in _channels_and_messages(path):
        if channel.topic in FOXGLOVE:
            cls = getattr(fm, schema.name.split(".", 1)[1])
            assert _to_sdk(cls, msg, fm, types).encode()
            built.add(channel.topic)
    assert built == set(FOXGLOVE)


def test_field_topic_is_the_guidance_step(run_log):
    path, cfg, results = run_log
    meta, topics = read_log(path)
    steps = {round(t, 6): r for t, _, _, _, _, r in results if r is not None}
    fields = topics["/field"]
    assert len(fields) == len(steps) == 11
    modes = set()
    for t, f in fields:
        r = steps[round(t, 6)]
        gx, gy = f["G"]["x"], f["G"]["y"]
        assert (gx, gy) == (float(r.field[0]), float(r.field[1]))
        assert math.isclose(f["theta_target"], math.atan2(gy, gx), abs_tol=1e-12)
        assert math.isclose(f["norm"], math.hypot(gx, gy))
        # T has the constant norm T0 towards the target; the split adds up to the step's G
        assert math.isclose(math.hypot(f["T"]["x"], f["T"]["y"]), cfg.t0)
        for axis in "xy":
            total = f["T"][axis] + f["H"][axis] + f["S"][axis]
            assert math.isclose(total, f["G"][axis], rel_tol=1e-9, abs_tol=1e-12)
        assert abs(f["S"]["x"]) + abs(f["S"]["y"]) > 0  # the soft hit pushes too
        assert f["hard_hits"] == 9 and f["soft_hits"] == 1
        assert sum(f["d_hard"].values()) == 9
        assert f["d_hard"]["plus"] == int(np.sum(r.d_hard > 0))
        modes.add(f["mode"])
    assert "dense" in modes  # the wall is in the way: the run is worth its picture


def test_hits_scan_pose_and_transforms_are_what_the_cycle_had(run_log):
    path, _, results = run_log
    _, topics = read_log(path)
    by_t = {round(t, 6): (est, hits, soft, r) for t, est, hits, soft, _, r in results}
    for t, msg in topics["/hits"]:
        est, hits, soft, r = by_t[round(t, 6)]
        points, d = unpack_points(msg)
        assert np.array_equal(points, hits)  # float64: exactly the cycle's hits
        assert np.array_equal(d, r.d_hard)
    for t, msg in topics["/hits/soft"]:
        assert np.array_equal(unpack_points(msg)[0], by_t[round(t, 6)][2])
    scan = topics["/scan"][0][1]
    assert scan["frame_id"] == "laser" and len(scan["ranges"]) == 682
    assert scan["ranges"][:6] == [0.007] * 5 + [3.0]
    assert scan["end_angle"] > scan["start_angle"]
    t, pose = topics["/pose"][3]
    est = by_t[round(t, 6)][0]
    q = pose["pose"]["orientation"]
    assert pose["frame_id"] == "world"
    assert math.isclose(2 * math.atan2(q["z"], q["w"]), est.theta)
    assert pose["timestamp"] == {"sec": int(t), "nsec": round((t - int(t)) * 1e9)}
    frames = {(m["parent_frame_id"], m["child_frame_id"]) for _, m in topics["/tf"]}
    assert frames == {("world", "base_link"), ("base_link", "laser")}
    laser = next(m for _, m in topics["/tf"] if m["child_frame_id"] == "laser")
    assert laser["translation"] == {"x": 0.145, "y": 0.01, "z": 0.0}
    # upside down: a half turn about x, then the yaw; a beam at +a lands at yaw - a
    r = laser["rotation"]
    assert math.isclose(r["x"], math.cos(0.05)) and math.isclose(r["y"], math.sin(0.05))
    stop = [m for _, m in topics["/scene"] if m["deletions"]]
    assert len(stop) == 1 and stop[0]["deletions"][0]["id"] == "field"
    est5 = [m for _, m in topics["/estimate"] if not m["usable"]]
    assert est5 == [
        {
            "t": 10.5,
            "scan_time": 10.49,
            "x": None,
            "y": None,
            "theta": None,
            "v": 0.2,
            "omega": 0.01,
            "usable": False,
            "reason": "no UWB fix yet",
            "stale": [],
            "odom": None,
        }
    ]


def test_replay_repeats_the_commands(run_log, tmp_path, capsys):
    path, _, _ = run_log
    meta, _ = read_log(path)
    assert meta["target"] == list(TARGET) and meta["guidance"]["t0"] == GuidanceConfig().t0
    assert main(["replay", str(path), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "replayed 11 guided cycles: 11 agree" in out
    assert (tmp_path / "replay.png").stat().st_size > 10_000


def test_replay_refuses_a_file_that_is_not_a_log(tmp_path, capsys):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["replay", str(bad)]) == 2
    assert "not a readable MCAP log" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "absent.mcap")]) == 2


def test_run_that_never_starts_leaves_no_log_and_the_log_keeps_the_configuration(tmp_path, monkeypatch, capsys):
    from curlnav.runtime.cli import default_log_path
    from curlnav.runtime.live import make_sinks
    from curlnav.runtime.loop import Runtime

    assert default_log_path().parent.name == "logs"
    assert default_log_path().name.startswith("run-") and default_log_path().suffix == ".mcap"
    config = tmp_path / "robot.toml"
    config.write_text(
        "[robot]\nwheel_radius_m = 0.03\ntrack_m = 0.15\nticks_per_rev = 360\nlength_m = 0.31\n"
        + "".join(f'[{s}]\nport = "{tmp_path}/no-{s}"\n' for s in ("lidar", "imu", "uwb", "firmware"))
        + "[guidance]\n"
    )
    monkeypatch.chdir(tmp_path)
    # the pre-run checks refuse missing ports before a log is opened; skipped, the ports are
    # found missing at start, as when a device goes between the checks and the run
    skips = [
        a for s in ("lidar", "imu", "uwb", "firmware") for c in ("port", "device") for a in ("--skip-check", f"{s}.{c}")
    ]
    run = ["run", "--config", str(config), "--target", "2,0", "--duration", "0.3"] + skips
    # no firmware port: a failure at run time (exit 1, not the usage error's 2); the MCAP
    # opened for it holds nothing and is removed, the runtime's text log and the run's result
    # say what happened
    assert main(run) == 1
    out, err = capsys.readouterr()
    assert "the firmware on" in err and "no-firmware: cannot open" in err
    assert not list(tmp_path.glob("logs/*.mcap"))
    texts = list((tmp_path / "logs").glob("run-*.log"))
    assert len(texts) == 1
    text = texts[0].read_text()
    assert "no-firmware: cannot open" in text and "end: error" in text
    result = json.loads(texts[0].with_suffix(".result.json").read_text())
    assert result["outcome"] == "error" and "no-firmware: cannot open" in result["error"]
    # the log a run writes (make_sinks, as run calls it) holds its whole configuration
    from curlnav.runtime.config import config_from_dict, load_config

    loaded = load_config(config)
    rt = Runtime(loaded, (2.0, 0.0))
    sinks = make_sinks(
        tmp_path / "kept.mcap", (2.0, 0.0), rt.cycle.guidance_config, None, mount=rt.mount, config=loaded
    )
    sinks.close()
    meta, topics = read_log(tmp_path / "kept.mcap")
    # the constants the planner ran with: the curlnav planner's (its T0, and the paper's L
    # across the axle = the robot's width, W along it = the configured length)
    assert meta["target"] == [2.0, 0.0] and meta["guidance"]["wheelbase"] == 0.31
    assert meta["guidance"]["t0"] == 0.3
    assert config_from_dict(meta["runtime"]) == loaded  # the whole configuration
    assert main(run + ["--log", "chosen/here.mcap", "--log-level", "warning"]) == 1
    assert "end: error" not in (tmp_path / "chosen" / "here.log").read_text()  # info: not kept
    assert not (tmp_path / "chosen" / "here.mcap").exists()
    capsys.readouterr()
    assert main(run + ["--no-log"]) == 1
    assert "recording" not in capsys.readouterr().out
    for bad in (
        ["--no-log", "--log", "x.mcap"],
        ["--foxglove", "localhost:port"],
        ["--foxglove", "70000"],
        ["--log-level", "loud"],
    ):
        with pytest.raises(SystemExit):
            main(run + bad)


def test_field_split_when_the_soft_hits_were_not_passed_on():
    from curlnav.runtime.topics import RunTopics, stamp

    cfg = GuidanceConfig()
    cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
    est = _estimate(1.0, 0.2, 0.1, 0.05)
    hard, soft = np.array([[1.2, 0.2], [1.3, 0.25]]), np.array([[0.9, 0.05]])
    cycle.step(est, hard, soft)
    topics = RunTopics(TARGET, cfg)
    given = topics.field(stamp(1.0), est, hard, soft, cycle.last_result)
    inferred = topics.field(stamp(1.0), est, hard, None, cycle.last_result)
    assert abs(given["S"]["x"]) + abs(given["S"]["y"]) > 1e-3
    for axis in "xy":
        assert math.isclose(inferred["S"][axis], given["S"][axis], rel_tol=1e-9, abs_tol=1e-12)
        assert inferred["H"][axis] == given["H"][axis]


def test_replay_says_when_the_log_lacks_the_soft_hits_a_cycle_had(tmp_path, capsys):
    cfg = GuidanceConfig()
    rec = McapRecorder(tmp_path / "run.mcap", TARGET, cfg)
    cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
    scan = Scan(np.full(682, 3000, dtype=np.int32), 44, 1, 0, 1.0, 1.0, 0)
    for k in range(3):
        t = 1.0 + 0.1 * k
        est = _estimate(t, 0.1 * k, 0.0, 0.0)
        hits, soft = np.array([[1.0, 0.3]]), np.array([[0.6, 0.02]])
        cmd = cycle.step(est, hits, soft)
        rec.command(t, cmd)
        rec.cycle(t, scan, est, hits, cmd, cycle.last_result)  # the soft hits not passed on
    rec.close()
    assert main(["replay", str(tmp_path / "run.mcap")]) == 0
    out = capsys.readouterr().out
    assert "3 of those cycles were guided with soft hits that the log does not hold" in out


def test_replay_rebuilds_the_runs_own_planner_from_its_configuration(tmp_path, capsys):
    from curlnav.runtime.config import config_from_dict
    from curlnav.runtime.cycle import control_cycle

    ports = {"port": str(tmp_path / "none")}
    config = config_from_dict(
        {
            "robot": {"wheel_radius_m": 0.03, "track_m": 0.15, "ticks_per_rev": 360},
            "lidar": {**ports, "mount_yaw_deg": 5.0},
            "imu": ports,
            "uwb": ports,
            "firmware": ports,
            "guidance": {"planner": "curlnav", "cruise": 0.6},
        }
    )
    cycle = control_cycle(config, TARGET)
    mount = LidarMount(config.lidar.mount_x_m, config.lidar.mount_y_m, math.radians(5.0))
    rec = McapRecorder(tmp_path / "run.mcap", TARGET, cycle.guidance.config, mount=mount, runtime_config=config)
    from curlnav.estimation.history import PoseHistory
    from curlnav.perception.lidar import mount_poses, scan_time, scan_to_hits, sweep_poses

    history = PoseHistory()
    for k in range(25):  # the way the runtime calls its cycle (loop.Runtime.step)
        t = 5.0 + 0.1 * k
        ranges = np.full(682, 4000, dtype=np.int32)
        ranges[300:380] = 900 - 10 * k  # something ahead, closing in
        ranges[:3] = 5
        scan = Scan(ranges, 44, 1, 0, t - 0.02, t - 0.02, k)
        est = _estimate(t, 0.03 * k, 0.0, 0.3 * k)  # turning at 3 rad/s: each beam's pose matters
        history.add(est.t, est.x, est.y, est.theta)

        def pose_at(when, est=est):
            try:
                return history.at(when)
            except ValueError:
                return est.x, est.y, est.theta

        robot = sweep_poses(scan, pose_at, scan_time(scan))
        seen = scan_to_hits(scan.ranges_mm, scan.angles, robot, mount)
        beams = scan.ranges_mm / 1000.0
        beams[scan.ranges_mm < 20] = np.nan
        cmd = cycle.step(est, seen.points, None, (scan.angles + mount.yaw, beams), mount_poses(robot, mount))
        rec.command(t, cmd)
        rec.cycle(t, scan, est, seen.points, cmd, cycle.last_result)
    rec.close()
    assert main(["replay", str(tmp_path / "run.mcap"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "replayed 25 guided cycles: 25 agree" in out
    assert "control cycle: the run's own (curlnav planner)" in out
    # the scan a planner is given, rebuilt from /scan as the runtime built it
    from curlnav.runtime.replay import _beams

    _, topics = read_log(tmp_path / "run.mcap")
    angles, ranges = _beams(topics["/scan"][-1][1], math.radians(5.0))
    assert np.allclose(angles, scan.angles + mount.yaw, rtol=0, atol=1e-12)
    assert np.array_equal(ranges, beams, equal_nan=True)


def test_a_log_cut_short_is_read_up_to_its_last_whole_chunk(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    record_run(path, cycles=60)
    whole = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) // 2])  # the power went mid-run: no summary, no end
    meta, topics = read_log(cut)
    assert meta["truncated"] is True and meta["target"] == list(TARGET)
    kept = len(topics["/estimate"])
    assert 10 < kept < 60
    assert [t for t, _ in topics["/estimate"]] == sorted(t for t, _ in topics["/estimate"])
    assert main(["replay", str(cut), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert " agree " in out and "the log was cut short" in out
    assert "truncated" not in read_log(path)[0]
