"""The run's topics, as Foxglove shows them: one JSON message per topic and event, with its schema.

The run log (`log.McapRecorder`) and the live view (`live.LiveView`) publish the same messages,
built here once. Where Foxglove has a well-known schema, the topic uses it (JSON-encoded, with
the schema name Foxglove recognises, fields as docs.foxglove.dev lists them), so the 3-D panel
draws it with no set-up:

    /scan        foxglove.LaserScan       the raw scan in the "laser" frame (ranges in metres)
    /hits        foxglove.PointCloud      the world-frame hard hits (x, y float64; d: the D factor)
    /hits/soft   foxglove.PointCloud      the world-frame soft hits, when the cycle had any
    /pose        foxglove.PoseInFrame     the estimate the cycle steered on, in "world"
    /tf          foxglove.FrameTransform  world -> base_link (the estimate), base_link -> laser
    /scene       foxglove.SceneUpdate     an arrow along the field G at the robot; the target
The rest are curlnav's own, with a JSON schema each (Foxglove's raw-message and plot panels):
    /field       curlnav.Field            G, theta_target, mode, the split T + H + S, D counts
    /estimate    curlnav.Estimate         the estimate as the cycle saw it, and its scan's time
                                          (replay runs on them)
    /command     curlnav.Command          DRIVE ratios and TTL, or STOP and its reason
    /telemetry   curlnav.Telemetry        the firmware's TELEMETRY fields
    /imu         curlnav.Imu              each BNO055 reading, REP 103 axes and units (rad/s,
                                          m/s^2, x y z w), in the "imu" frame; heading_deg as
                                          the chip gave it (what the estimator was given)
    /truth       curlnav.Truth            the digital twin's true pose and motion, each step

Times are the host's monotonic clock: a message's log time and its `timestamp` {sec, nsec}.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from curlnav.guidance import GuidanceConfig, field_at
from curlnav.perception.lidar import LidarMount

WORLD, BASE, LASER, IMU = "world", "base_link", "laser", "imu"

# ---- schemas: JSON Schema (draft 2020-12); a message that does not match is a bug ---------------


def _object(properties: dict, title: str | None = None, optional=()) -> dict:
    schema = {
        "type": "object",
        "properties": properties,
        "required": [k for k in properties if k not in optional],
        "additionalProperties": False,
    }
    if title:
        schema = {"title": title, **schema}
    return schema


_NUMBER = {"type": "number"}
_INT = {"type": "integer"}
_UINT = {"type": "integer", "minimum": 0}
_STRING = {"type": "string"}
_BOOL = {"type": "boolean"}
_NULLABLE = {"type": ["number", "null"]}  # JSON has no NaN: an unknown value is null
_TIME = _object({"sec": _UINT, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_DURATION = _object({"sec": _INT, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_VECTOR3 = _object({"x": _NUMBER, "y": _NUMBER, "z": _NUMBER}, "foxglove.Vector3")
_QUATERNION = _object({"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER}, "foxglove.Quaternion")
_POSE = _object({"position": _VECTOR3, "orientation": _QUATERNION}, "foxglove.Pose")
_COLOR = _object({"r": _NUMBER, "g": _NUMBER, "b": _NUMBER, "a": _NUMBER}, "foxglove.Color")
_NUMERIC_TYPE = {"type": "integer", "minimum": 0, "maximum": 8}  # foxglove.NumericType, FLOAT64 = 8
_FIELD = _object({"name": _STRING, "offset": _UINT, "type": _NUMERIC_TYPE}, "foxglove.PackedElementField")
_ARROW = _object(
    {
        "pose": _POSE,
        "shaft_length": _NUMBER,
        "shaft_diameter": _NUMBER,
        "head_length": _NUMBER,
        "head_diameter": _NUMBER,
        "color": _COLOR,
    },
    "foxglove.ArrowPrimitive",
)
_SPHERE = _object({"pose": _POSE, "size": _VECTOR3, "color": _COLOR}, "foxglove.SpherePrimitive")
_KEY_VALUE = _object({"key": _STRING, "value": _STRING}, "foxglove.KeyValuePair")
_PRIMITIVES = ("cubes", "cylinders", "lines", "triangles", "texts", "models")  # none drawn here
_ENTITY = _object(
    {
        "timestamp": _TIME,
        "frame_id": _STRING,
        "id": _STRING,
        "lifetime": _DURATION,
        "frame_locked": _BOOL,
        "metadata": {"type": "array", "items": _KEY_VALUE},
        "arrows": {"type": "array", "items": _ARROW},
        "spheres": {"type": "array", "items": _SPHERE},
        **{k: {"type": "array", "maxItems": 0} for k in _PRIMITIVES},
    },
    "foxglove.SceneEntity",
)
_DELETION = _object({"timestamp": _TIME, "type": {"enum": [0, 1]}, "id": _STRING}, "foxglove.SceneEntityDeletion")
_XY = _object({"x": _NUMBER, "y": _NUMBER})
_D_COUNTS = _object({"plus": _UINT, "minus": _UINT, "zero": _UINT})

SCHEMAS: dict[str, dict] = {
    "/scan": _object(
        {
            "timestamp": _TIME,
            "frame_id": _STRING,
            "pose": _POSE,
            "start_angle": _NUMBER,
            "end_angle": _NUMBER,
            "ranges": {"type": "array", "items": _NUMBER},
            "intensities": {"type": "array", "items": _NUMBER},
        },
        "foxglove.LaserScan",
    ),
    "/hits": _object(
        {
            "timestamp": _TIME,
            "frame_id": _STRING,
            "pose": _POSE,
            "point_stride": _UINT,
            "fields": {"type": "array", "items": _FIELD},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
        "foxglove.PointCloud",
    ),
    "/pose": _object({"timestamp": _TIME, "frame_id": _STRING, "pose": _POSE}, "foxglove.PoseInFrame"),
    "/tf": _object(
        {
            "timestamp": _TIME,
            "parent_frame_id": _STRING,
            "child_frame_id": _STRING,
            "translation": _VECTOR3,
            "rotation": _QUATERNION,
        },
        "foxglove.FrameTransform",
    ),
    "/scene": _object(
        {"deletions": {"type": "array", "items": _DELETION}, "entities": {"type": "array", "items": _ENTITY}},
        "foxglove.SceneUpdate",
    ),
    "/field": _object(
        {
            "timestamp": _TIME,
            "frame_id": _STRING,
            "position": _XY,
            "G": _XY,
            "norm": _NUMBER,
            "theta_target": _NUMBER,
            "heading": _NUMBER,
            "mode": {"enum": ["sparse", "dense"]},
            "mode_switched": _BOOL,
            "T": _XY,
            "H": _XY,
            "S": _XY,
            "hard_hits": _UINT,
            "soft_hits": _UINT,
            "d_hard": _D_COUNTS,
            "d_soft": _D_COUNTS,
        },
        "curlnav.Field",
    ),
    "/estimate": _object(
        {
            "t": _NUMBER,
            "scan_time": _NUMBER,
            "x": _NULLABLE,
            "y": _NULLABLE,
            "theta": _NULLABLE,
            "v": _NULLABLE,
            "omega": _NULLABLE,
            "usable": _BOOL,
            "reason": _STRING,
            "stale": {"type": "array", "items": _STRING},
            # the robot's pose in the odometry frame at t (x, y, theta), where the planner
            # compares scans; logs from before it have none
            "odom": {"type": ["array", "null"], "items": _NUMBER, "minItems": 3, "maxItems": 3},
        },
        "curlnav.Estimate",
        optional=("odom",),
    ),
    "/command": _object(
        {"left": _NUMBER, "right": _NUMBER, "ttl_ms": _UINT, "stop": _BOOL, "reason": _STRING, "mode": _STRING},
        "curlnav.Command",
    ),
    "/telemetry": _object(
        {
            k: _INT
            for k in (
                "time_ms",
                "left_ticks",
                "right_ticks",
                "left_speed_tps",
                "right_speed_tps",
                "left_pwm",
                "right_pwm",
                "command_seq",
                "flags",
            )
        },
        "curlnav.Telemetry",
    ),
}
SCHEMAS["/imu"] = _object(
    {
        "timestamp": _TIME,
        "frame_id": _STRING,
        # null: the chip had no fusion solution (its quaternion registers not a unit quaternion)
        "orientation": {"anyOf": [_QUATERNION, {"type": "null"}]},
        "angular_velocity": _VECTOR3,
        "linear_acceleration": _VECTOR3,
        "heading_deg": _NUMBER,
    },
    "curlnav.Imu",
)
SCHEMAS["/truth"] = _object(
    {"timestamp": _TIME, "frame_id": _STRING, "pose": _POSE, "v": _NUMBER, "omega": _NUMBER}, "curlnav.Truth"
)
SCHEMAS["/hits/soft"] = SCHEMAS["/hits"]
TELEMETRY_FIELDS = tuple(SCHEMAS["/telemetry"]["properties"])

# The hits' packed layout: x, y as float64 (replay gets the exact values back), the D factor as
# float32 (Foxglove can colour the points by it).
HIT_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("d", "<f4")])
_HIT_FIELDS = [
    {"name": "x", "offset": 0, "type": 8},
    {"name": "y", "offset": 8, "type": 8},
    {"name": "d", "offset": 16, "type": 7},
]

# ---- what the messages look like ---------------------------------------------------------------


def stamp(t: float) -> dict:
    """{sec, nsec} of a time in seconds (the host's monotonic clock, never negative)."""
    ns = max(0, int(round(t * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec3(x: float, y: float, z: float = 0.0) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


def yaw_quaternion(yaw: float) -> dict:
    """The rotation by `yaw` about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def _pose(x: float, y: float, yaw: float) -> dict:
    return {"position": _vec3(x, y), "orientation": yaw_quaternion(yaw)}


_IDENTITY = _pose(0.0, 0.0, 0.0)


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def pack_points(points, d=None) -> tuple[int, list, str]:
    """(point_stride, fields, base64 data) of (N, 2) points and their D factors (zeros if None)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    rows = np.zeros(len(p), dtype=HIT_DTYPE)
    rows["x"], rows["y"] = p[:, 0], p[:, 1]
    if d is not None and len(d) == len(p):
        rows["d"] = d
    return HIT_DTYPE.itemsize, _HIT_FIELDS, base64.b64encode(rows.tobytes()).decode("ascii")


def unpack_points(msg: dict) -> tuple[np.ndarray, np.ndarray]:
    """((N, 2) points, (N,) D factors) of a /hits message."""
    names = {f["name"]: f for f in msg["fields"]}
    if msg["point_stride"] != HIT_DTYPE.itemsize or [names.get(k, {}).get("offset") for k in ("x", "y", "d")] != [
        0,
        8,
        16,
    ]:
        raise ValueError(f"hits: unexpected point layout {msg['fields']} (stride {msg['point_stride']})")
    rows = np.frombuffer(base64.b64decode(msg["data"]), dtype=HIT_DTYPE)
    return np.column_stack((rows["x"], rows["y"])), rows["d"].astype(float)


def _xy(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1])}


def _d_counts(d) -> dict:
    d = np.asarray(d)
    return {"plus": int(np.sum(d > 0)), "minus": int(np.sum(d < 0)), "zero": int(np.sum(d == 0))}


class RunTopics:
    """Turns the runtime's events into (topic, time s, message) triples, the same for every sink.

    target: the run's target (drawn in /scene); guidance_config: the constants the cycle runs
    with (for the T/H/S split of /field); mount: the LIDAR's pose on the robot (/tf).
    """

    def __init__(self, target, guidance_config: GuidanceConfig | None = None, mount: LidarMount | None = None):
        self.target = (float(target[0]), float(target[1]))
        self.config = guidance_config or GuidanceConfig()
        self.mount = mount or LidarMount()
        m = self.mount
        if m.upside_down:  # yaw after a half turn about x: the scan's angles run clockwise
            c, s = math.cos(m.yaw / 2.0), math.sin(m.yaw / 2.0)
            self._laser_rotation = {"x": c, "y": s, "z": 0.0, "w": 0.0}
        else:
            self._laser_rotation = yaw_quaternion(m.yaw)

    def telemetry(self, t: float, msg) -> list[tuple[str, float, dict]]:
        return [("/telemetry", t, {k: int(getattr(msg, k)) for k in TELEMETRY_FIELDS})]

    @staticmethod
    def imu(t: float, reading) -> list[tuple[str, float, dict]]:
        """A BNO055 `MotionReading` in REP 103's terms: the chip's axes are right-handed already;
        the quaternion goes from the chip's (w, x, y, z) to x, y, z, w, rates from degrees to
        radians per second; acceleration stays m/s^2, gravity included."""
        q = reading.quaternion
        orientation = None if q is None else {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}
        gx, gy, gz = (math.radians(v) for v in reading.gyro_dps)
        return [
            (
                "/imu",
                t,
                {
                    "timestamp": stamp(t),
                    "frame_id": IMU,
                    "orientation": orientation,
                    "angular_velocity": _vec3(gx, gy, gz),
                    "linear_acceleration": _vec3(*reading.accel_mps2),
                    "heading_deg": float(reading.heading_deg),
                },
            )
        ]

    @staticmethod
    def truth(t: float, x: float, y: float, theta: float, v: float, omega: float) -> list[tuple[str, float, dict]]:
        """The simulated robot's true pose (world frame) and its speed and turn rate."""
        return [
            (
                "/truth",
                t,
                {
                    "timestamp": stamp(t),
                    "frame_id": WORLD,
                    "pose": _pose(x, y, theta),
                    "v": float(v),
                    "omega": float(omega),
                },
            )
        ]

    def command(self, t: float, cmd) -> list[tuple[str, float, dict]]:
        return [
            (
                "/command",
                t,
                {
                    "left": float(cmd.left),
                    "right": float(cmd.right),
                    "ttl_ms": int(cmd.ttl_ms),
                    "stop": bool(cmd.stop),
                    "reason": cmd.reason,
                    "mode": cmd.mode,
                },
            )
        ]

    def cycle(self, t: float, scan, est, hits, cmd, result=None, soft=None, field_hits=None, odom=None):
        """The messages of one cycle: its scan, estimate, hits, field and scene. `field_hits`:
        the hard hits the planner's field was made from, when they are not the LIDAR's (the
        curlnav planner adds where movers are going); the field's split is drawn with them.
        `odom`: the robot's pose in the odometry frame at the estimate's time."""
        ts = stamp(t)
        out = [("/scan", scan.host_time, self.scan(scan))]
        out.append(
            (
                "/estimate",
                t,
                {
                    "t": float(est.t),
                    "scan_time": float(scan.host_time),
                    "x": _finite(est.x),
                    "y": _finite(est.y),
                    "theta": _finite(est.theta),
                    "v": _finite(est.v),
                    "omega": _finite(est.omega),
                    "usable": bool(est.usable),
                    "reason": est.reason,
                    "stale": sorted(est.stale),
                    "odom": None if odom is None else [float(v) for v in odom],
                },
            )
        )
        posed = all(math.isfinite(v) for v in (est.x, est.y, est.theta))
        if posed:
            out.append(("/pose", t, {"timestamp": ts, "frame_id": WORLD, "pose": _pose(est.x, est.y, est.theta)}))
            out.append(
                (
                    "/tf",
                    t,
                    {
                        "timestamp": ts,
                        "parent_frame_id": WORLD,
                        "child_frame_id": BASE,
                        "translation": _vec3(est.x, est.y),
                        "rotation": yaw_quaternion(est.theta),
                    },
                )
            )
        out.append(
            (
                "/tf",
                t,
                {
                    "timestamp": ts,
                    "parent_frame_id": BASE,
                    "child_frame_id": LASER,
                    "translation": _vec3(self.mount.x, self.mount.y),
                    "rotation": self._laser_rotation,
                },
            )
        )
        if hits is not None:
            d = None if result is None else result.d_hard
            out.append(("/hits", t, self._cloud(ts, hits, d)))
        if soft is not None:
            d = None if result is None else result.d_soft
            out.append(("/hits/soft", t, self._cloud(ts, soft, d)))
        if result is not None and posed:
            used = hits if field_hits is None else field_hits
            out.append(("/field", t, self.field(ts, est, used, soft, result)))
        out.append(("/scene", t, self.scene(ts, est, result if posed else None)))
        return out

    # -- one message each ------------------------------------------------------------------------

    @staticmethod
    def scan(scan) -> dict:
        angles = scan.angles
        # Raw values in metres: an error code (below 20 mm) stays readable as code / 1000.
        return {
            "timestamp": stamp(scan.host_time),
            "frame_id": LASER,
            "pose": _IDENTITY,
            "start_angle": float(angles[0]) if len(angles) else 0.0,
            "end_angle": float(angles[-1]) if len(angles) else 0.0,
            "ranges": (np.asarray(scan.ranges_mm, dtype=float) / 1000.0).tolist(),
            "intensities": [],
        }

    @staticmethod
    def _cloud(ts: dict, points, d) -> dict:
        stride, fields, data = pack_points(points, d)
        return {
            "timestamp": ts,
            "frame_id": WORLD,
            "pose": _IDENTITY,
            "point_stride": stride,
            "fields": fields,
            "data": data,
        }

    def field(self, ts: dict, est, hits, soft, result) -> dict:
        """G = T + H + S at the robot: G and its heading from the step, the split recomputed
        from the step's own D factors (T alone is the field with no hits; S is G - T - H when
        the soft hits themselves were not passed on)."""
        here = np.array([[est.x, est.y]])
        none = np.empty((0, 2))
        hard = none if hits is None else np.asarray(hits, dtype=float).reshape(-1, 2)
        soft_pts = none if soft is None else np.asarray(soft, dtype=float).reshape(-1, 2)
        d_hard = np.asarray(result.d_hard, dtype=float)
        d_soft = np.asarray(result.d_soft, dtype=float)
        if len(d_hard) != len(hard):
            hard, d_hard = none, np.empty(0)  # not the hits the step saw: no split to show
        gx, gy = (float(v) for v in result.field)
        # T = T0 (r_T - r_0) / |r_T - r_0|, zero on the target itself
        u = np.array(self.target) - here[0]
        distance = math.hypot(u[0], u[1])
        T = self.config.t0 * u / distance if distance > 0.0 else np.zeros(2)
        H = field_at(here, self.target, hard, None, d_hard, None, self.config)[0] - T
        if len(d_soft) and len(d_soft) == len(soft_pts):
            S = field_at(here, self.target, none, soft_pts, np.empty(0), d_soft, self.config)[0] - T
        elif len(d_soft):  # the step had soft hits this sink was not given: S is what is left
            S = np.array([gx, gy]) - T - H
        else:
            S = np.zeros(2)
        return {
            "timestamp": ts,
            "frame_id": WORLD,
            "position": _xy((est.x, est.y)),
            "G": {"x": gx, "y": gy},
            "norm": math.hypot(gx, gy),
            "theta_target": float(result.theta_target),
            "heading": float(est.theta),
            "mode": result.mode,
            "mode_switched": bool(result.mode_switched),
            "T": _xy(T),
            "H": _xy(H),
            "S": _xy(S),
            "hard_hits": len(result.d_hard),
            "soft_hits": len(result.d_soft),
            "d_hard": _d_counts(result.d_hard),
            "d_soft": _d_counts(result.d_soft),
        }

    def _entity(self, ts: dict, eid: str, arrows=(), spheres=()) -> dict:
        return {
            "timestamp": ts,
            "frame_id": WORLD,
            "id": eid,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "metadata": [],
            "arrows": list(arrows),
            "spheres": list(spheres),
            **{k: [] for k in _PRIMITIVES},
        }

    def scene(self, ts: dict, est, result) -> dict:
        """The target as a green ball; an arrow from the robot along G, its length |G| / T0 x
        0.5 m (the attraction alone draws 0.5 m), or the arrow deleted when the guidance did
        not run."""
        tx, ty = self.target
        target = self._entity(
            ts,
            "target",
            spheres=[
                {
                    "pose": _pose(tx, ty, 0.0),
                    "size": _vec3(0.2, 0.2, 0.2),
                    "color": {"r": 0.1, "g": 0.8, "b": 0.2, "a": 0.9},
                }
            ],
        )
        if result is None:
            return {"deletions": [{"timestamp": ts, "type": 0, "id": "field"}], "entities": [target]}
        norm = math.hypot(float(result.field[0]), float(result.field[1]))
        length = min(2.0, 0.5 * norm / self.config.t0) if self.config.t0 > 0 else 0.5
        arrow = {
            "pose": _pose(est.x, est.y, float(result.theta_target)),
            "shaft_length": max(0.02, length),
            "shaft_diameter": 0.03,
            "head_length": 0.08,
            "head_diameter": 0.07,
            "color": (
                {"r": 0.9, "g": 0.3, "b": 0.1, "a": 1.0}
                if result.mode == "dense"
                else {"r": 0.1, "g": 0.5, "b": 0.95, "a": 1.0}
            ),
        }
        return {"deletions": [], "entities": [self._entity(ts, "field", arrows=[arrow]), target]}
