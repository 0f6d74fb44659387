"""`curlnav bag-replay`: perception and a planner run open-loop over a ROS bag's scans.

Each LaserScan is one cycle, at its header's stamp. The robot's pose is the odometry's
(nav_msgs/Odometry, interpolated to the scan's time; the heading from a sensor_msgs/Imu's
orientation instead when an IMU topic is given, offset to agree with the odometry's at the
IMU's first reading). The beam geometry is the message's own: beam i at angle_min + i
angle_increment, measured at stamp + i time_increment (each beam placed from the pose of its
own moment when time_increment > 0), and a range below range_min or above range_max (or not
finite) is no distance. The sensor's mount is the transform from the odometry's child frame to
the scan's frame in /tf_static (or /tf), unless one is given.

The hits go through `curlnav.perception.lidar.scan_to_hits`, the control cycle is the one the
runtime builds (`curlnav.runtime.cycle.control_cycle`, from a robot configuration), and the
commands it would have sent, with their reasons, are written out with a picture and a summary.
Nothing moves: the robot's path is the bag's, whatever the planner says.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from curlnav.perception.lidar import Hits, LidarFilter, LidarMount, scan_to_hits
from curlnav.ros.bags import BagError, open_bag, read_messages
from curlnav.ros.msgs import IMU, LASER_SCAN, ODOMETRY, TF_MESSAGE, quaternion_yaw, rotation_matrix, stamp_ns

# The robot bag-replay plans for unless given a configuration: the Mines robot of the URG-04LX
# log in ../shared/data (wheels and track from its README), the body box the perception drops
# self hits in (0.45 x 0.40 m), at a walking 0.5 m/s. The ports are never opened.
DEFAULT_ROBOT = {
    "wheel_radius_m": 0.077,
    "track_m": 0.330,
    "ticks_per_rev": 2000.0,
    "length_m": 0.45,
    "width_m": 0.40,
    "max_speed_mps": 0.5,
}
_NOT_OPENED = "(not opened: bag-replay)"


def default_config() -> Any:
    from curlnav.runtime.config import config_from_dict

    return config_from_dict(
        {
            "robot": dict(DEFAULT_ROBOT),
            "lidar": {"port": _NOT_OPENED},
            "imu": {"port": _NOT_OPENED},
            "uwb": {"port": _NOT_OPENED},
            "firmware": {"port": _NOT_OPENED},
            "guidance": {},
        },
        "bag-replay's default robot",
    )


@dataclass
class Scan:
    t: float  # header stamp, s
    frame_id: str
    angles: np.ndarray  # (N,) rad, sensor frame
    ranges: np.ndarray  # (N,) float32 m as the message had them
    range_min: float
    range_max: float
    time_increment: float


@dataclass
class Track:
    """A time series of planar poses (odometry), interpolated with the heading unwrapped."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped
    v: np.ndarray
    omega: np.ndarray

    def at(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 3) poses at times t (clamped to the track's ends)."""
        return np.column_stack(
            [np.interp(t, self.t, self.x), np.interp(t, self.t, self.y), np.interp(t, self.t, self.yaw)]
        )

    def gap(self, t: float) -> float:
        """Seconds from t to the nearest odometry sample (inf outside the track)."""
        if t < self.t[0] or t > self.t[-1]:
            return math.inf
        i = int(np.searchsorted(self.t, t))
        near = [abs(self.t[j] - t) for j in (i - 1, i) if 0 <= j < len(self.t)]
        return float(min(near))


@dataclass
class Cycle:
    t: float
    pose: tuple[float, float, float] | None
    hits: Hits | None
    left: float
    right: float
    stop: bool
    reason: str
    mode: str  # the planner's ("sparse", "dense", "escape", ...), "" when it did not run
    guidance_mode: str  # the field's own sparse/dense mode, "" when the guidance did not run
    theta_target: float | None  # the field's heading, when the guidance ran
    chosen: float | None  # the heading the planner chose (its safety layer's), when it says


@dataclass
class BagReplay:
    bag: Path
    kind: str
    cycles: list[Cycle]
    track: Track
    mount: LidarMount
    mount_source: str
    target: tuple[float, float]
    planner: str
    odom_frame: str
    robot_frame: str
    summary: dict[str, Any] = field(default_factory=dict)


def _ros_kind(path: Path) -> str:
    return "ROS 1" if path.suffix == ".bag" else "ROS 2"


def _mount_from_tf(transforms: dict[str, tuple[str, Any]], robot: str, sensor: str) -> LidarMount:
    """The sensor frame's planar pose in the robot frame, composed along the tf tree."""
    m = np.eye(4)
    frame, hops = sensor, 0
    while frame != robot:
        if frame not in transforms or hops > 16:
            raise KeyError(frame)
        parent, tf = transforms[frame]
        step = np.eye(4)
        step[:3, :3] = rotation_matrix(tf.rotation)
        step[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
        m = step @ m
        frame, hops = parent, hops + 1
    r = m[:3, :3]
    if abs(abs(r[2, 2]) - 1.0) > 1e-3:
        raise ValueError(
            f"the {sensor} frame is tilted in {robot} (z axis {r[:, 2].round(3)}): "
            "a planar scan needs a level or upside-down sensor"
        )
    return LidarMount(float(m[0, 3]), float(m[1, 3]), math.atan2(r[1, 0], r[0, 0]), upside_down=bool(r[2, 2] < 0))


def _beams(scan: Scan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ranges in mm for scan_to_hits, error mask, out-of-range mask), classified by the
    message's own limits in its own float32 precision."""
    r = scan.ranges
    lo, hi = np.float32(scan.range_min), np.float32(scan.range_max)
    finite = np.isfinite(r)
    error = finite & (r < lo)
    out = ~finite | (r > hi)
    mm = r.astype(float) * 1000.0
    mm[error] = -1.0  # below the filter's 0: counted as an error code
    mm[out] = np.nan  # not finite: counted as out of range
    return mm, error, out


def replay_bag(
    path: str | Path,
    scan_topic: str,
    odom_topic: str,
    target: tuple[float, float],
    *,
    imu_topic: str | None = None,
    config: Any = None,
    mount: LidarMount | None = None,
    fallback_mount: LidarMount | None = None,
    deskew: bool = True,
    limit: int | None = None,
) -> BagReplay:
    """Run the cycle over the bag; BagError for a bag that cannot be used. `config`: the
    robot's `RuntimeConfig` (default `default_config()`); `mount`: the LIDAR's mount, instead
    of the bag's transforms; `fallback_mount`: used where the bag has no such transform;
    `limit`: replay only the first that many scans."""
    from curlnav.estimation.ekf import Estimate
    from curlnav.runtime.cycle import control_cycle

    path = Path(path)
    config = config or default_config()
    wanted = [(scan_topic, LASER_SCAN, "the scans"), (odom_topic, ODOMETRY, "the odometry")]
    if imu_topic:
        wanted.append((imu_topic, IMU, "the IMU"))
    scans: list[Scan] = []
    odom: list[tuple[float, float, float, float, float, float]] = []
    imu: list[tuple[float, float]] = []
    transforms: dict[str, tuple[str, Any]] = {}
    frames: set[tuple[str, str]] = set()
    with open_bag(path, wanted) as reader:
        tf_topics = [
            t
            for t, info in reader.topics.items()
            if t in ("/tf_static", "/tf", "tf_static", "tf") and info.msgtype == TF_MESSAGE
        ]
        tf_topics.sort(key=lambda t: "static" not in t)  # static transforms take precedence
        for topic, _, msg in read_messages(reader, path, [w[0] for w in wanted] + tf_topics):
            if topic == scan_topic:
                n = len(msg.ranges)
                inc = float(msg.angle_increment)
                if n and not (math.isfinite(inc) and inc != 0.0):
                    raise BagError(f"{path}: {scan_topic}: angle_increment {inc} is not a step")
                scans.append(
                    Scan(
                        stamp_ns(msg.header.stamp) / 1e9,
                        msg.header.frame_id,
                        float(msg.angle_min) + inc * np.arange(n),
                        np.asarray(msg.ranges, dtype=np.float32),
                        float(msg.range_min),
                        float(msg.range_max),
                        float(msg.time_increment),
                    )
                )
            elif topic == odom_topic:
                p, tw = msg.pose.pose, msg.twist.twist
                frames.add((msg.header.frame_id, msg.child_frame_id))
                odom.append(
                    (
                        stamp_ns(msg.header.stamp) / 1e9,
                        float(p.position.x),
                        float(p.position.y),
                        quaternion_yaw(p.orientation),
                        float(tw.linear.x),
                        float(tw.angular.z),
                    )
                )
            elif topic == imu_topic:
                if float(msg.orientation_covariance[0]) == -1.0:
                    raise BagError(
                        f"{path}: {imu_topic} has no orientation "
                        "(orientation_covariance[0] = -1): its heading cannot be used"
                    )
                imu.append((stamp_ns(msg.header.stamp) / 1e9, quaternion_yaw(msg.orientation)))
            else:
                for tf in msg.transforms:
                    child = tf.child_frame_id.lstrip("/")
                    if child not in transforms:  # first seen (static first) wins
                        transforms[child] = (tf.header.frame_id.lstrip("/"), tf.transform)
    if limit is not None:
        scans = scans[:limit]
    odom.sort()
    o = np.array(odom, dtype=float)
    yaw = np.unwrap(o[:, 3])
    if imu:
        it = np.array(imu, dtype=float)
        it = it[np.argsort(it[:, 0])]
        iyaw = np.unwrap(it[:, 1])
        inside = (it[:, 0] >= o[0, 0]) & (it[:, 0] <= o[-1, 0])
        if not inside.any():
            raise BagError(f"{path}: {imu_topic}'s times do not overlap {odom_topic}'s")
        k = int(np.flatnonzero(inside)[0])
        offset = float(np.interp(it[k, 0], o[:, 0], yaw)) - iyaw[k]
        yaw = np.interp(o[:, 0], it[:, 0], iyaw + offset)
    track = Track(o[:, 0], o[:, 1], o[:, 2], yaw, o[:, 4], o[:, 5])
    odom_frame, robot_frame = sorted(frames)[0]
    robot_frame = robot_frame.lstrip("/") or "base_link"
    sensor = scans[0].frame_id.lstrip("/")
    if mount is not None:
        source = "given"
    else:
        try:
            mount = _mount_from_tf(transforms, robot_frame, sensor)
            source = f"tf {robot_frame} -> {sensor}"
        except KeyError:
            if fallback_mount is not None:
                mount, source = fallback_mount, "the configuration"
            else:
                raise BagError(
                    f"{path}: no transform {robot_frame} -> {sensor} in /tf_static or "
                    "/tf (the LIDAR's mount): give --mount X,Y,YAW_DEG"
                ) from None
        except ValueError as exc:
            raise BagError(f"{path}: {exc}") from None

    cycle = control_cycle(config, target)
    stale = config.guidance.stale_after_s
    wide = LidarFilter(min_range_m=0.0, max_range_m=math.inf)  # the message's limits, applied above
    cycles: list[Cycle] = []
    for scan in scans:
        gap = track.gap(scan.t)
        if gap > stale:
            why = "no odometry at the scan's time" if math.isinf(gap) else f"odometry {gap * 1000:.0f} ms from the scan"
            est = Estimate(
                scan.t,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                0.0,
                np.zeros((5, 5)),
                {"odometry": gap},
                frozenset({"odometry"}),
                False,
                why,
            )
            cmd = cycle.step(est, None)
            cycles.append(
                Cycle(scan.t, None, None, cmd.left, cmd.right, cmd.stop, cmd.reason, cmd.mode, "", None, None)
            )
            continue
        x, y, theta = (float(v) for v in track.at(np.array([scan.t]))[0])
        v = float(np.interp(scan.t, track.t, track.v))
        omega = float(np.interp(scan.t, track.t, track.omega))
        mm, error, out = _beams(scan)
        if deskew and scan.time_increment > 0.0:
            poses: Any = track.at(scan.t + scan.time_increment * np.arange(len(mm)))
        else:
            poses = (x, y, theta)
        hits = scan_to_hits(mm, scan.angles, poses, mount, wide)
        # what the runtime hands a planner: bearings from the heading, NaN for no distance
        sign = -1.0 if mount.upside_down else 1.0
        bearings = mount.yaw + sign * scan.angles
        ranges = scan.ranges.astype(float)
        ranges[error | out] = np.nan
        order = np.argsort(bearings)
        est = Estimate(scan.t, x, y, theta, v, omega, 0.0, np.zeros((5, 5)), {"odometry": gap}, frozenset(), True, "")
        cmd = cycle.step(est, hits.points, None, (bearings[order], ranges[order]))
        res = cycle.last_result
        phi = getattr(cycle.planner, "last_phi", None) if cycle.planner is not None else None
        cycles.append(
            Cycle(
                scan.t,
                (x, y, theta),
                hits,
                cmd.left,
                cmd.right,
                cmd.stop,
                cmd.reason,
                cmd.mode,
                "" if res is None else str(res.mode),
                None if res is None else float(res.theta_target),
                None if (phi is None or res is None or cmd.stop) else theta + float(phi),
            )
        )
    rep = BagReplay(
        path, _ros_kind(path), cycles, track, mount, source, target, config.guidance.planner, odom_frame, robot_frame
    )
    rep.summary = summarise(rep)
    return rep


def summarise(rep: BagReplay) -> dict[str, Any]:
    cs = rep.cycles
    stops = Counter(c.reason for c in cs if c.stop)
    modes = [c.guidance_mode for c in cs if c.guidance_mode in ("sparse", "dense")]
    switches = sum(a != b for a, b in zip(modes, modes[1:]))
    planner_modes = Counter(c.mode for c in cs if c.mode)
    poses = [c.pose for c in cs if c.pose is not None]
    path_m = float(np.hypot(np.diff(rep.track.x), np.diff(rep.track.y)).sum())
    hits = sum(len(c.hits) for c in cs if c.hits is not None)
    return {
        "bag": str(rep.bag),
        "kind": rep.kind,
        "planner": rep.planner,
        "target": list(rep.target),
        "frames": {"odometry": rep.odom_frame, "robot": rep.robot_frame},
        "mount": {
            "x": rep.mount.x,
            "y": rep.mount.y,
            "yaw_deg": math.degrees(rep.mount.yaw),
            "upside_down": rep.mount.upside_down,
            "from": rep.mount_source,
        },
        "cycles": len(cs),
        "drives": sum(not c.stop for c in cs),
        "stops": sum(c.stop for c in cs),
        "stop_reasons": dict(stops.most_common()),
        "mode_switches": switches,
        "dense_cycles": modes.count("dense"),
        "planner_modes": dict(planner_modes.most_common()),
        "posed_cycles": len(poses),
        "hits": hits,
        "time_s": [cs[0].t, cs[-1].t] if cs else [],
        "odometry_path_m": path_m,
        "final_distance_m": (math.dist(poses[-1][:2], rep.target) if poses else None),
    }


def write_outputs(rep: BagReplay, out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = {"commands": out / "commands.csv", "summary": out / "summary.json", "picture": out / "bag-replay.png"}
    with open(files["commands"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "t_s",
                "left",
                "right",
                "stop",
                "reason",
                "mode",
                "field_mode",
                "x",
                "y",
                "theta",
                "hits",
                "theta_target",
                "chosen_heading",
            ]
        )
        for c in rep.cycles:
            x, y, th = c.pose if c.pose is not None else ("", "", "")
            w.writerow(
                [
                    f"{c.t:.6f}",
                    f"{c.left:.6f}",
                    f"{c.right:.6f}",
                    int(c.stop),
                    c.reason,
                    c.mode,
                    c.guidance_mode,
                    x,
                    y,
                    th,
                    len(c.hits) if c.hits is not None else 0,
                    "" if c.theta_target is None else f"{c.theta_target:.6f}",
                    "" if c.chosen is None else f"{c.chosen:.6f}",
                ]
            )
    files["summary"].write_text(json.dumps(rep.summary, indent=2) + "\n")
    plot(rep, files["picture"])
    return files


def plot(rep: BagReplay, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 6.5), gridspec_kw={"width_ratios": [3, 2]})
    posed = [c for c in rep.cycles if c.pose is not None]
    pts = [c.hits.points[::2] for c in posed if c.hits is not None and len(c.hits)]
    if pts:
        allp = np.vstack(pts)
        ax.plot(allp[:, 0], allp[:, 1], ",", color="0.45", alpha=0.6)
    ax.plot(rep.track.x, rep.track.y, "-", color="tab:green", lw=1.2, label="odometry path")
    ax.plot(*rep.target, "*", ms=16, color="green", label="target")
    every = max(1, len(posed) // 40)
    for c in posed[::every]:
        assert c.pose is not None
        x, y, _ = c.pose
        if c.theta_target is not None:
            col = "tab:orange" if c.guidance_mode == "dense" else "tab:blue"
            ax.annotate(
                "",
                xy=(x + 0.5 * math.cos(c.theta_target), y + 0.5 * math.sin(c.theta_target)),
                xytext=(x, y),
                arrowprops={"arrowstyle": "->", "color": col, "lw": 1},
            )
        if c.chosen is not None:
            ax.plot(
                [x, x + 0.35 * math.cos(c.chosen)], [y, y + 0.35 * math.sin(c.chosen)], "-", color="tab:purple", lw=1.5
            )
        if c.stop:
            ax.plot(x, y, "x", color="tab:red", ms=6)
    ax.plot([], [], "-", color="tab:blue", label="field G (sparse)")
    ax.plot([], [], "-", color="tab:orange", label="field G (dense)")
    ax.plot([], [], "-", color="tab:purple", label="heading chosen")
    ax.plot([], [], "x", color="tab:red", label="would stop")
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [m] ({rep.odom_frame})")
    ax.set_ylabel(f"y [m] ({rep.odom_frame})")
    ax.set_title(f"{rep.bag.name}: {len(rep.cycles)} scans, hits at the odometry poses")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    t0 = rep.cycles[0].t if rep.cycles else 0.0
    t = np.array([c.t - t0 for c in rep.cycles])
    bx.plot(t, [c.left for c in rep.cycles], "-", label="left")
    bx.plot(t, [c.right for c in rep.cycles], "-", label="right")
    st = [c.t - t0 for c in rep.cycles if c.stop]
    if st:
        bx.plot(st, np.zeros(len(st)), "x", color="tab:red", label="STOP")
    bx.set_xlabel("time in the bag [s]")
    bx.set_ylabel("wheel ratio of full speed")
    bx.set_title("commands it would have sent")
    bx.grid(alpha=0.3)
    bx.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def describe(rep: BagReplay) -> str:
    s = rep.summary
    stops = ", ".join(f"{n} {r}" for r, n in s["stop_reasons"].items()) or "none"
    modes = ", ".join(f"{m} {n}" for m, n in s["planner_modes"].items()) or "none"
    return (
        f"{s['kind']} bag {rep.bag}: {s['cycles']} cycles ({s['posed_cycles']} with a pose), "
        f"{s['drives']} DRIVE, {s['stops']} STOP ({stops}); field: {s['mode_switches']} mode "
        f"switches, {s['dense_cycles']} dense; planner {s['planner']} ({modes}); "
        f"{s['hits']} hits; "
        f"LIDAR mount ({rep.mount.x:.3f}, {rep.mount.y:.3f}) m, "
        f"{math.degrees(rep.mount.yaw):.1f} deg from {rep.mount_source}"
    )
