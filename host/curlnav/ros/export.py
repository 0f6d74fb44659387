"""A curlnav run log (MCAP, JSON topics) as a rosbag2: MCAP storage, CDR, standard messages.

Every message of the log becomes the standard message(s) below, stamped (header and bag
time alike) with the log's own time, the host's monotonic clock, to the nanosecond:

    log topic    bag topic        type                            frame
    /scan        /scan            sensor_msgs/LaserScan           laser
    /hits        /hits            sensor_msgs/PointCloud2         map (x, y, z, d float32)
    /hits/soft   /hits/soft       sensor_msgs/PointCloud2         map
    /estimate    /estimate        nav_msgs/Odometry               map -> base_link (posed cycles)
    /pose        /pose            geometry_msgs/PoseStamped       map
    /tf          /tf              tf2_msgs/TFMessage              map -> base_link
                 /tf_static       tf2_msgs/TFMessage              base_link -> laser (once)
    /command     /cmd_vel         geometry_msgs/TwistStamped      base_link (v, omega)
                 /wheel_ratios    std_msgs/Float64MultiArray      [left, right] of full speed
                 /diagnostics     diagnostic_msgs/DiagnosticArray the command whole: ratios,
                                                                  TTL, stop and its reason, mode
    /field       /guidance/field  std_msgs/Float64MultiArray      [Gx, Gy, theta_target, Tx, Ty,
                                                                  Hx, Hy, Sx, Sy, dense,
                                                                  mode_switched] (labelled)
    /scene       /guidance/markers visualization_msgs/MarkerArray map: the field arrow (or its
                                                                  deletion), the target, the
                                                                  path's newest segment
    /telemetry   /joint_states    sensor_msgs/JointState          wheel angles (rad), speeds (rad/s)
    /imu         /imu             sensor_msgs/Imu                 imu (base_link -> imu on /tf_static)
    /truth       /ground_truth/odom nav_msgs/Odometry             map -> base_link (the twin's true
                                                                  pose, speed and turn rate)

The log's "world" frame is REP 105's "map" (the estimate is fused with the UWB fixes, so it
does not drift); the scan's stamp is when the host had the whole scan, as logged, and its
`time_increment` is 0 (the log keeps no beam timing). /cmd_vel and /joint_states need the
robot (track, top speed, encoder ticks per turn) from the log's runtime configuration; without
it they are left out and the export says so. /tf_static is one message at the log's first time
with every fixed transform: base_link -> laser (the LIDAR's mount) and, when the log has IMU
readings, base_link -> imu (identity: the runtime takes the chip as mounted level, axes along
the robot's; its heading offset to the map is the estimator's to find).
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from curlnav.perception.lidar import SCAN_PERIOD_S, LidarFilter
from curlnav.ros import msgs as M

MAP, BASE, LASER, IMU = "map", "base_link", "laser", "imu"
WORLD = "world"  # the log's name for the map frame
FIELD_LABELS = ["Gx", "Gy", "theta_target", "Tx", "Ty", "Hx", "Hy", "Sx", "Sy", "dense", "mode_switched"]
ROS = 2


@dataclass
class ExportReport:
    """What went where: {bag topic: (type, count)}, and what was left out and why."""

    bag: Path
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    log_messages: int = 0


def _ns(t: float) -> int:
    """The log's time in ns, as `curlnav.runtime.log` wrote it (read back as ns / 1e9)."""
    return max(0, int(round(t * 1e9)))


def _frame(name: str) -> str:
    return MAP if name == WORLD else name


def _robot(meta: dict[str, Any]) -> dict[str, Any] | None:
    runtime = meta.get("runtime")
    robot = runtime.get("robot") if isinstance(runtime, dict) else None
    return dict(robot) if isinstance(robot, dict) else None


def read_log_raw(path: Path) -> tuple[dict[str, Any], list[tuple[str, int, dict[str, Any]]]]:
    """(the run's metadata, [(topic, log time ns, message)] in log order) of a curlnav MCAP log,
    through `curlnav.runtime.log.read_log` (a log cut short is read up to its last chunk)."""
    from curlnav.runtime.log import read_log

    meta, topics = read_log(path)
    if "target" not in meta:
        raise ValueError("no curlnav.run metadata (not a curlnav run log?)")
    out = [(topic, _ns(t), msg) for topic, items in topics.items() for t, msg in items]
    out.sort(key=lambda m: m[1])  # stable: the log's order among messages of one time
    return meta, out


class _Bag:
    """A rosbag2 writer with one connection per topic, counting what it writes."""

    def __init__(self, path: Path):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.ts = M.typestore(ROS)
        self.writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conns: dict[str, Any] = {}
        self.counts: dict[str, tuple[str, int]] = {}

    def write(self, topic: str, t_ns: int, msg: Any, latched: bool = False) -> None:
        name = msg.__msgtype__
        if topic not in self.conns:
            qos = [_latched_qos()] if latched else []
            self.conns[topic] = self.writer.add_connection(topic, name, typestore=self.ts, offered_qos_profiles=qos)
        self.writer.write(self.conns[topic], t_ns, M.serialize(self.ts, ROS, msg))
        self.counts[topic] = (name, self.counts.get(topic, (name, 0))[1] + 1)

    def close(self) -> None:
        self.writer.close()


def _latched_qos() -> Any:
    """Transient-local durability: a late subscriber still gets /tf_static (as tf2 publishes it)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        False,
    )


def export_ros2(log: str | Path, out: str | Path, *, overwrite: bool = False) -> ExportReport:
    """Write the run log `log` as a rosbag2 folder `out` (MCAP storage, CDR). ValueError for a
    log that is not a curlnav run log, or an `out` that exists (unless `overwrite`)."""
    log, out = Path(log), Path(out)
    if out.exists():
        if not overwrite:
            raise ValueError(f"{out} exists (give --force to replace it)")
        shutil.rmtree(out)
    meta, messages = read_log_raw(log)
    bag = _Bag(out)
    bag.writer.set_custom_data("curlnav.run", metadata_json(meta))
    report = ExportReport(out, log_messages=len(messages))
    if meta.get("truncated"):
        report.notes.append("the log was cut short (never closed): read up to its last whole chunk")
    try:
        _Converter(bag, meta, report).run(messages)
    finally:
        bag.close()
    report.topics = dict(sorted(bag.counts.items()))
    return report


class _Converter:
    def __init__(self, bag: _Bag, meta: dict[str, Any], report: ExportReport):
        self.bag, self.ts, self.meta, self.report = bag, bag.ts, meta, report
        self.target = tuple(float(v) for v in meta["target"])
        robot = _robot(meta)
        self.track = self.speed = self.ticks = None
        if robot is not None:
            self.track = float(robot["track_m"])
            self.speed = float(robot["max_speed_mps"])
            self.ticks = float(robot["ticks_per_rev"])
        else:
            report.notes.append(
                "/cmd_vel and /joint_states left out: the log holds no robot "
                "configuration (track, top speed, ticks per turn)"
            )
        filt = LidarFilter()  # the limits the runtime's perception applies to the raw ranges
        self.range_min, self.range_max = filt.min_range_m, filt.max_range_m
        self.last_xy: tuple[float, float] | None = None
        self.segment = 0

    def run(self, messages: list[tuple[str, int, dict[str, Any]]]) -> None:
        handlers = {
            "/scan": self.scan,
            "/hits": self.hits,
            "/hits/soft": self.hits,
            "/estimate": self.estimate,
            "/pose": self.pose,
            "/tf": self.tf,
            "/command": self.command,
            "/field": self.field,
            "/scene": self.scene,
            "/telemetry": self.telemetry,
            "/imu": self.imu,
            "/truth": self.truth,
        }
        self.static(messages)
        unknown: dict[str, int] = {}
        for topic, t, msg in messages:
            handler = handlers.get(topic)
            if handler is None:
                unknown[topic] = unknown.get(topic, 0) + 1
                continue
            handler(topic, t, msg)
        for topic, n in sorted(unknown.items()):
            self.report.notes.append(f"{topic}: {n} messages of a topic this export does not know")

    @staticmethod
    def _stamp(msg: dict[str, Any]) -> int:
        return int(msg["timestamp"]["sec"]) * 1_000_000_000 + int(msg["timestamp"]["nsec"])

    def scan(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        ranges = np.asarray(msg["ranges"], dtype=float)
        n = len(ranges)
        inc = (msg["end_angle"] - msg["start_angle"]) / (n - 1) if n > 1 else 0.0
        self.bag.write(
            "/scan",
            t,
            M.laser_scan(
                self.ts,
                self._stamp(msg),
                msg["frame_id"],
                angle_min=msg["start_angle"],
                angle_increment=inc,
                ranges=ranges,
                range_min=self.range_min,
                range_max=self.range_max,
                time_increment=0.0,
                scan_time=SCAN_PERIOD_S,
            ),
        )

    def hits(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        from curlnav.runtime.topics import unpack_points

        points, d = unpack_points(msg)
        self.bag.write(topic, t, M.point_cloud(self.ts, self._stamp(msg), _frame(msg["frame_id"]), points, d))

    def estimate(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        if any(msg[k] is None for k in ("x", "y", "theta")):
            return  # no pose yet (aligning, or lost): nothing to place in the map
        self.bag.write(
            "/estimate",
            t,
            M.odometry(self.ts, t, MAP, BASE, msg["x"], msg["y"], msg["theta"], msg["v"] or 0.0, msg["omega"] or 0.0),
        )

    def pose(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        p = msg["pose"]
        yaw = M.quaternion_yaw(M.quaternion(self.ts, **p["orientation"]))
        self.bag.write(
            "/pose",
            t,
            M.pose_stamped(
                self.ts, self._stamp(msg), _frame(msg["frame_id"]), p["position"]["x"], p["position"]["y"], yaw
            ),
        )

    def _transform(self, msg: dict[str, Any]) -> Any:
        tr, q = msg["translation"], msg["rotation"]
        return M.transform(
            self.ts,
            self._stamp(msg),
            _frame(msg["parent_frame_id"]),
            msg["child_frame_id"],
            tr["x"],
            tr["y"],
            M.quaternion(self.ts, **q),
        )

    def static(self, messages: list[tuple[str, int, dict[str, Any]]]) -> None:
        """The fixed transforms, once on /tf_static at the log's first time (tf2's static
        broadcaster latches one message holding them all): the LIDAR's mount as logged, and
        base_link -> imu when the log has IMU readings."""
        if not messages:
            return
        first = messages[0][1]
        transforms = []
        mount = next((m for topic, _, m in messages if topic == "/tf" and _is_mount(m)), None)
        if mount is not None:
            transforms.append(self._transform(mount))
        if any(topic == "/imu" for topic, _, _ in messages):
            transforms.append(M.transform(self.ts, first, BASE, IMU, 0.0, 0.0, M.quaternion(self.ts)))
        if transforms:
            self.bag.write("/tf_static", first, M.tf_message(self.ts, transforms), latched=True)

    def tf(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        if _is_mount(msg):
            return  # the mount does not move: on /tf_static
        self.bag.write("/tf", t, M.tf_message(self.ts, [self._transform(msg)]))

    def command(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        left, right = float(msg["left"]), float(msg["right"])
        if self.track is not None and self.speed is not None:
            v = 0.5 * (left + right) * self.speed
            omega = (right - left) * self.speed / self.track
            self.bag.write("/cmd_vel", t, M.twist_stamped(self.ts, t, BASE, v, omega))
        self.bag.write("/wheel_ratios", t, M.float64_array(self.ts, ["left", "right"], [left, right]))
        level = 1 if msg["stop"] else 0  # DiagnosticStatus WARN while stopped, OK while driving
        values = {
            "left": repr(left),
            "right": repr(right),
            "ttl_ms": str(int(msg["ttl_ms"])),
            "stop": str(bool(msg["stop"])).lower(),
            "reason": msg["reason"],
            "mode": msg["mode"],
        }
        text = f"STOP: {msg['reason']}" if msg["stop"] else f"DRIVE ({msg['mode'] or 'no mode'})"
        self.bag.write("/diagnostics", t, M.diagnostics(self.ts, t, "curlnav: command", level, text, values))

    def field(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        values = [
            msg["G"]["x"],
            msg["G"]["y"],
            msg["theta_target"],
            msg["T"]["x"],
            msg["T"]["y"],
            msg["H"]["x"],
            msg["H"]["y"],
            msg["S"]["x"],
            msg["S"]["y"],
            1.0 if msg["mode"] == "dense" else 0.0,
            1.0 if msg["mode_switched"] else 0.0,
        ]
        self.bag.write("/guidance/field", t, M.float64_array(self.ts, FIELD_LABELS, values))

    def scene(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        """The log's scene (the field arrow or its deletion, the target) as markers, plus the
        path's newest segment (one LINE_STRIP per segment: the path grows, the message not)."""
        ts = self.ts
        kinds: Any = ts.types["visualization_msgs/msg/Marker"]  # its constants: ARROW, ADD, ...
        markers = []
        for deletion in msg["deletions"]:
            markers.append(M.marker(ts, self._stamp(deletion), MAP, deletion["id"], 0, 0, kinds.DELETE))
        for entity in msg["entities"]:
            stamp = self._stamp(entity)
            for arrow in entity["arrows"]:
                p = arrow["pose"]
                yaw = M.quaternion_yaw(M.quaternion(ts, **p["orientation"]))
                c = arrow["color"]
                length = arrow["shaft_length"] + arrow["head_length"]
                markers.append(
                    M.marker(
                        ts,
                        stamp,
                        _frame(entity["frame_id"]),
                        entity["id"],
                        0,
                        kinds.ARROW,
                        kinds.ADD,
                        pose_xyyaw=(p["position"]["x"], p["position"]["y"], yaw),
                        scale=(length, arrow["shaft_diameter"], arrow["shaft_diameter"]),
                        rgba=(c["r"], c["g"], c["b"], c["a"]),
                    )
                )
                xy = (p["position"]["x"], p["position"]["y"])
                if self.last_xy is not None and xy != self.last_xy:
                    self.segment += 1
                    markers.append(
                        M.marker(
                            ts,
                            stamp,
                            MAP,
                            "path",
                            self.segment,
                            kinds.LINE_STRIP,
                            kinds.ADD,
                            scale=(0.02, 0.0, 0.0),
                            rgba=(0.85, 0.1, 0.1, 1.0),
                            points=[self.last_xy, xy],
                        )
                    )
                self.last_xy = xy
            for sphere in entity["spheres"]:
                p, s, c = sphere["pose"], sphere["size"], sphere["color"]
                markers.append(
                    M.marker(
                        ts,
                        stamp,
                        _frame(entity["frame_id"]),
                        entity["id"],
                        0,
                        kinds.SPHERE,
                        kinds.ADD,
                        pose_xyyaw=(p["position"]["x"], p["position"]["y"], 0.0),
                        scale=(s["x"], s["y"], s["z"]),
                        rgba=(c["r"], c["g"], c["b"], c["a"]),
                    )
                )
        self.bag.write("/guidance/markers", t, M.marker_array(ts, markers))

    def telemetry(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        if self.ticks is None:
            return
        turn = 2.0 * math.pi / self.ticks
        self.bag.write(
            "/joint_states",
            t,
            M.joint_state(
                self.ts,
                t,
                ["left_wheel_joint", "right_wheel_joint"],
                [msg["left_ticks"] * turn, msg["right_ticks"] * turn],
                [msg["left_speed_tps"] * turn, msg["right_speed_tps"] * turn],
            ),
        )

    def imu(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        q, w, a = msg["orientation"], msg["angular_velocity"], msg["linear_acceleration"]
        self.bag.write(
            "/imu",
            t,
            M.imu(
                self.ts,
                self._stamp(msg),
                msg["frame_id"],
                orientation=None if q is None else (q["x"], q["y"], q["z"], q["w"]),
                angular_velocity=(w["x"], w["y"], w["z"]),
                linear_acceleration=(a["x"], a["y"], a["z"]),
            ),
        )

    def truth(self, topic: str, t: int, msg: dict[str, Any]) -> None:
        p = msg["pose"]
        odom = M.odometry(
            self.ts,
            self._stamp(msg),
            _frame(msg["frame_id"]),
            BASE,
            p["position"]["x"],
            p["position"]["y"],
            0.0,
            msg["v"],
            msg["omega"],
        )
        odom.pose.pose.orientation = M.quaternion(self.ts, **p["orientation"])  # as logged, bit for bit
        self.bag.write("/ground_truth/odom", t, odom)


def _is_mount(msg: dict[str, Any]) -> bool:
    return msg["parent_frame_id"] == BASE and msg["child_frame_id"] == LASER


def describe(report: ExportReport) -> str:
    lines = [
        f"rosbag2 (MCAP, CDR) {report.bag}: {sum(n for _, n in report.topics.values())} "
        f"messages from the log's {report.log_messages}"
    ]
    width = max((len(t) for t in report.topics), default=0)
    for topic, (kind, n) in report.topics.items():
        lines.append(f"  {topic:<{width}}  {n:6d}  {kind}")
    lines.extend(f"  note: {n}" for n in report.notes)
    return "\n".join(lines)


def metadata_json(meta: dict[str, Any]) -> str:
    """The run's metadata (target, guidance, runtime configuration), kept in the bag's custom
    data (metadata.yaml's custom_data, key "curlnav.run")."""
    return json.dumps(meta, sort_keys=True)
