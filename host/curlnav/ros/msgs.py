"""Standard ROS messages built with `rosbags`' type stores, for ROS 1 (Noetic) and ROS 2 (Humble).

The same call builds the message of either ROS: the classes come from the store, and a ROS 1
header gets its `seq`. Frames and units as REP 103 (x forward, y left, z up; metres, radians,
seconds) and REP 105 (map, odom, base_link, and the sensor's frame below base_link).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

ROS1_STORE = Stores.ROS1_NOETIC
ROS2_STORE = Stores.ROS2_HUMBLE  # the ROS 2 of Ubuntu 22.04, the Jetson's JetPack 6

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"

FLOAT32 = 7  # sensor_msgs/PointField datatypes
FLOAT64 = 8


def typestore(ros: int) -> Typestore:
    """The type store of ROS 1 (Noetic) or ROS 2 (Humble)."""
    if ros not in (1, 2):
        raise ValueError(f"ROS version must be 1 or 2, got {ros!r}")
    ts = get_typestore(ROS1_STORE if ros == 1 else ROS2_STORE)
    if TF_MESSAGE not in ts.types:  # rosbags' Noetic store leaves tf2_msgs out: its definition
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    return ts


def _cls(ts: Typestore, name: str) -> Any:
    return ts.types[name]


def stamp(ts: Typestore, t_ns: int) -> Any:
    """builtin_interfaces/Time of a time in nanoseconds (never negative)."""
    t_ns = max(0, int(t_ns))
    return _cls(ts, "builtin_interfaces/msg/Time")(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_ns(time: Any) -> int:
    """Nanoseconds of a builtin_interfaces/Time (or a ROS 1 time, which rosbags reads alike)."""
    return int(time.sec) * 1_000_000_000 + int(time.nanosec)


def header(ts: Typestore, t_ns: int, frame_id: str) -> Any:
    cls = _cls(ts, "std_msgs/msg/Header")
    if "seq" in cls.__dataclass_fields__:  # ROS 1
        return cls(seq=0, stamp=stamp(ts, t_ns), frame_id=frame_id)
    return cls(stamp=stamp(ts, t_ns), frame_id=frame_id)


def quaternion(ts: Typestore, x: float = 0.0, y: float = 0.0, z: float = 0.0, w: float = 1.0) -> Any:
    return _cls(ts, "geometry_msgs/msg/Quaternion")(x=float(x), y=float(y), z=float(z), w=float(w))


def yaw_quaternion(ts: Typestore, yaw: float) -> Any:
    return quaternion(ts, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def rotation_matrix(q: Any) -> np.ndarray:
    """The 3 x 3 rotation of a unit quaternion (normalised first)."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0:
        raise ValueError("a zero quaternion is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_yaw(q: Any) -> float:
    """The heading (rotation about z) of a quaternion, REP 103: counter-clockwise from x."""
    m = rotation_matrix(q)
    return math.atan2(m[1, 0], m[0, 0])


def vector3(ts: Typestore, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return _cls(ts, "geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def point(ts: Typestore, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return _cls(ts, "geometry_msgs/msg/Point")(x=float(x), y=float(y), z=float(z))


def pose(ts: Typestore, x: float, y: float, yaw: float) -> Any:
    return _cls(ts, "geometry_msgs/msg/Pose")(position=point(ts, x, y), orientation=yaw_quaternion(ts, yaw))


def laser_scan(
    ts: Typestore,
    t_ns: int,
    frame_id: str,
    *,
    angle_min: float,
    angle_increment: float,
    ranges: np.ndarray,
    range_min: float,
    range_max: float,
    time_increment: float = 0.0,
    scan_time: float = 0.0,
) -> Any:
    """A LaserScan of `ranges` (metres; a value below range_min or above range_max is no
    distance, as the message's own definition says), beam i at angle_min + i angle_increment."""
    r = np.asarray(ranges, dtype=np.float32)
    return _cls(ts, LASER_SCAN)(
        header=header(ts, t_ns, frame_id),
        angle_min=float(angle_min),
        angle_max=float(angle_min + angle_increment * max(0, len(r) - 1)),
        angle_increment=float(angle_increment),
        time_increment=float(time_increment),
        scan_time=float(scan_time),
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=r,
        intensities=np.empty(0, dtype=np.float32),
    )


def odometry(
    ts: Typestore,
    t_ns: int,
    frame_id: str,
    child_frame_id: str,
    x: float,
    y: float,
    yaw: float,
    v: float = 0.0,
    omega: float = 0.0,
) -> Any:
    """nav_msgs/Odometry: the pose in `frame_id`, the twist in the child (robot) frame."""
    pwc = _cls(ts, "geometry_msgs/msg/PoseWithCovariance")(pose=pose(ts, x, y, yaw), covariance=np.zeros(36))
    twist = _cls(ts, "geometry_msgs/msg/Twist")(linear=vector3(ts, v), angular=vector3(ts, 0, 0, omega))
    twc = _cls(ts, "geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36))
    return _cls(ts, ODOMETRY)(header=header(ts, t_ns, frame_id), child_frame_id=child_frame_id, pose=pwc, twist=twc)


def imu(
    ts: Typestore,
    t_ns: int,
    frame_id: str,
    yaw: float | None = None,
    yaw_rate: float = 0.0,
    *,
    orientation: tuple[float, float, float, float] | None = None,
    angular_velocity: tuple[float, float, float] | None = None,
    linear_acceleration: tuple[float, float, float] | None = None,
) -> Any:
    """sensor_msgs/Imu. The orientation is `orientation` (x, y, z, w) or the heading `yaw`;
    the rates are `angular_velocity` or `yaw_rate` about z. What is not given gets element 0 of
    its covariance -1, as the message's definition asks; the covariance of what is given stays
    all zeros, the definition's "unknown" (the BNO055 reports none)."""

    def covariance(given: bool) -> np.ndarray:
        c = np.zeros(9)
        if not given:
            c[0] = -1.0
        return c

    if orientation is not None:
        q = quaternion(ts, *orientation)
    elif yaw is not None:
        q = yaw_quaternion(ts, yaw)
    else:
        q = quaternion(ts, 0.0, 0.0, 0.0, 0.0)
    rates = angular_velocity if angular_velocity is not None else (0.0, 0.0, yaw_rate)
    return _cls(ts, IMU)(
        header=header(ts, t_ns, frame_id),
        orientation=q,
        orientation_covariance=covariance(orientation is not None or yaw is not None),
        angular_velocity=vector3(ts, *rates),
        angular_velocity_covariance=covariance(True),
        linear_acceleration=vector3(ts, *(linear_acceleration or (0.0, 0.0, 0.0))),
        linear_acceleration_covariance=covariance(linear_acceleration is not None),
    )


def transform(ts: Typestore, t_ns: int, parent: str, child: str, x: float, y: float, rotation: Any) -> Any:
    tf = _cls(ts, "geometry_msgs/msg/Transform")(translation=vector3(ts, x, y), rotation=rotation)
    return _cls(ts, "geometry_msgs/msg/TransformStamped")(
        header=header(ts, t_ns, parent), child_frame_id=child, transform=tf
    )


def tf_message(ts: Typestore, transforms: list[Any]) -> Any:
    return _cls(ts, TF_MESSAGE)(transforms=list(transforms))


def point_cloud(ts: Typestore, t_ns: int, frame_id: str, points: np.ndarray, d: np.ndarray | None = None) -> Any:
    """An unordered PointCloud2 of planar points: x, y, z (0) and d (the guidance's D factor),
    all float32, little-endian."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    rows = np.zeros((len(p), 4), dtype="<f4")
    rows[:, 0], rows[:, 1] = p[:, 0], p[:, 1]
    if d is not None and len(d) == len(p):
        rows[:, 3] = d
    field = _cls(ts, "sensor_msgs/msg/PointField")
    fields = [field(name=n, offset=4 * i, datatype=FLOAT32, count=1) for i, n in enumerate(("x", "y", "z", "d"))]
    return _cls(ts, POINT_CLOUD2)(
        header=header(ts, t_ns, frame_id),
        height=1,
        width=len(p),
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * len(p),
        data=np.frombuffer(rows.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def cloud_points(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """((N, 2) x, y and (N,) d) of a PointCloud2 written by `point_cloud`."""
    names = {f.name: f for f in msg.fields}
    layout = [(names[k].offset, names[k].datatype) if k in names else None for k in "xyzd"]
    if msg.point_step != 16 or layout != [(0, FLOAT32), (4, FLOAT32), (8, FLOAT32), (12, FLOAT32)]:
        raise ValueError(f"point cloud layout {layout} (step {msg.point_step}) is not x, y, z, d float32")
    rows = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, 4)
    return rows[:, :2].astype(float), rows[:, 3].astype(float)


def pose_stamped(ts: Typestore, t_ns: int, frame_id: str, x: float, y: float, yaw: float) -> Any:
    return _cls(ts, POSE_STAMPED)(header=header(ts, t_ns, frame_id), pose=pose(ts, x, y, yaw))


def twist_stamped(ts: Typestore, t_ns: int, frame_id: str, v: float, omega: float) -> Any:
    twist = _cls(ts, "geometry_msgs/msg/Twist")(linear=vector3(ts, v), angular=vector3(ts, 0, 0, omega))
    return _cls(ts, TWIST_STAMPED)(header=header(ts, t_ns, frame_id), twist=twist)


def float64_array(ts: Typestore, labels: list[str], values: list[float]) -> Any:
    """A Float64MultiArray with one dimension whose label names the values, comma-separated."""
    dim = _cls(ts, "std_msgs/msg/MultiArrayDimension")(label=",".join(labels), size=len(values), stride=len(values))
    layout = _cls(ts, "std_msgs/msg/MultiArrayLayout")(dim=[dim], data_offset=0)
    return _cls(ts, FLOAT64_ARRAY)(layout=layout, data=np.asarray(values, dtype=np.float64))


def joint_state(ts: Typestore, t_ns: int, names: list[str], position: list[float], velocity: list[float]) -> Any:
    return _cls(ts, JOINT_STATE)(
        header=header(ts, t_ns, ""),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.empty(0, dtype=np.float64),
    )


def diagnostics(ts: Typestore, t_ns: int, name: str, level: int, message: str, values: dict[str, str]) -> Any:
    kv = _cls(ts, "diagnostic_msgs/msg/KeyValue")
    status_cls = _cls(ts, "diagnostic_msgs/msg/DiagnosticStatus")
    status = status_cls(
        level=int(level),
        name=name,
        message=message,
        hardware_id="curlnav",
        values=[kv(key=k, value=v) for k, v in values.items()],
    )
    return _cls(ts, DIAGNOSTICS)(header=header(ts, t_ns, ""), status=[status])


def color(ts: Typestore, r: float, g: float, b: float, a: float = 1.0) -> Any:
    return _cls(ts, "std_msgs/msg/ColorRGBA")(r=float(r), g=float(g), b=float(b), a=float(a))


def marker(
    ts: Typestore,
    t_ns: int,
    frame_id: str,
    ns: str,
    mid: int,
    kind: int,
    action: int,
    *,
    pose_xyyaw: tuple[float, float, float] = (0.0, 0.0, 0.0),
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    points: list[tuple[float, float]] | None = None,
) -> Any:
    """A visualization_msgs/Marker (lifetime 0: until replaced or deleted)."""
    cls = _cls(ts, "visualization_msgs/msg/Marker")
    duration = _cls(ts, "builtin_interfaces/msg/Duration")(sec=0, nanosec=0)
    extra: dict[str, Any] = {}
    if "texture" in cls.__dataclass_fields__:  # ROS 2: a texture and a mesh file, here empty
        extra = dict(
            texture_resource="",
            uv_coordinates=[],
            texture=_cls(ts, "sensor_msgs/msg/CompressedImage")(
                header=header(ts, 0, ""), format="", data=np.empty(0, dtype=np.uint8)
            ),
            mesh_file=_cls(ts, "visualization_msgs/msg/MeshFile")(filename="", data=np.empty(0, dtype=np.uint8)),
        )
    return cls(
        **extra,
        header=header(ts, t_ns, frame_id),
        ns=ns,
        id=int(mid),
        type=int(kind),
        action=int(action),
        pose=pose(ts, *pose_xyyaw),
        scale=vector3(ts, *scale),
        color=color(ts, *rgba),
        lifetime=duration,
        frame_locked=False,
        points=[point(ts, x, y) for x, y in (points or [])],
        colors=[],
        text="",
        mesh_resource="",
        mesh_use_embedded_materials=False,
    )


def marker_array(ts: Typestore, markers: list[Any]) -> Any:
    return _cls(ts, MARKER_ARRAY)(markers=list(markers))


def serialize(ts: Typestore, ros: int, msg: Any) -> bytes:
    """The message's bytes as the bag stores them: ROS 1 serialisation or ROS 2 CDR."""
    name = msg.__msgtype__
    data = ts.serialize_ros1(msg, name) if ros == 1 else ts.serialize_cdr(msg, name)
    return bytes(data)
