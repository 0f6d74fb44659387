"""Scenario files: one TOML file describes a world, a robot, the guidance constants, the
sensors, the plant and what a correct run looks like.

Packaged scenarios live in `curlnav/data/scenarios/*.toml` and are named by their file stem;
any other path to a `.toml` file works too. Every key is checked: an unknown key, a missing
one or a value of the wrong kind is refused with the file, the key and the problem.
See `paper-sparse.toml` for a fully commented example.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn, overload

import numpy as np

from curlnav.errors import SettingError
from curlnav.guidance import GuidanceConfig
from curlnav.sim.plant import IdealPlant, MotorPlant, Plant
from curlnav.sim.sensors import Camera, Lidar
from curlnav.sim.world import Footprint, World, read_world_csv

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

OUTCOMES = ("reached", "collision", "no-way-through", "timeout")
PLANTS = ("ideal", "motor")

#: The motors `--plant motor` uses when a scenario has no [plant.motor] table: an uncalibrated
#: pair like the paper's (section III.I): a 50 ms lag, a dead band at low command, and the two
#: motors (and the two directions) giving different speeds for the same command.
DEFAULT_MOTOR = {
    "gamma": 20.0,
    "dead_band": 0.08,
    "gain_left_forward": 1.0,
    "gain_left_reverse": 0.94,
    "gain_right_forward": 0.9,
    "gain_right_reverse": 0.86,
}


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, key and problem."""


class _Required:
    """The default of a key that must be given."""


_REQUIRED = _Required()


class _Table:
    """One TOML table being read: hands out checked values and refuses leftovers."""

    def __init__(self, data: Any, path: Path, where: str):
        self.path, self.where = path, where
        if not isinstance(data, dict):
            self.fail(None, f"must be a table, got {type(data).__name__}")
        self.data = dict(data)
        self.used: set[str] = set()

    def fail(self, key: str | None, problem: str) -> NoReturn:
        name = f"{self.where}.{key}" if key and self.where else (key or self.where or "top level")
        raise ScenarioError(f"{self.path}: {name}: {problem}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=_REQUIRED):
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                self.fail(key, "missing (required)")
            return default
        return self.data[key]

    @overload
    def number(
        self, key: str, default: None, *, lo: float | None = None, hi: float | None = None, positive: bool = False
    ) -> float | None: ...
    @overload
    def number(
        self,
        key: str,
        default: float | _Required = _REQUIRED,
        *,
        lo: float | None = None,
        hi: float | None = None,
        positive: bool = False,
    ) -> float: ...

    def number(
        self, key: str, default=_REQUIRED, *, lo: float | None = None, hi: float | None = None, positive: bool = False
    ) -> float | None:
        value = self.raw(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(key, f"must be finite, got {value}")
        if positive and value <= 0:
            self.fail(key, f"must be positive, got {value:g}")
        if lo is not None and value < lo:
            self.fail(key, f"must be >= {lo:g}, got {value:g}")
        if hi is not None and value > hi:
            self.fail(key, f"must be <= {hi:g}, got {value:g}")
        return value

    def integer(self, key: str, default=_REQUIRED, *, lo: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            self.fail(key, f"must be >= {lo}, got {value}")
        return value

    @overload
    def string(self, key: str, default: None, choices: tuple[str, ...] | None = None) -> str | None: ...
    @overload
    def string(self, key: str, default: str | _Required = _REQUIRED, choices: tuple[str, ...] | None = None) -> str: ...

    def string(self, key: str, default=_REQUIRED, choices: tuple[str, ...] | None = None) -> str | None:
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {value!r}")
        if choices and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def boolean(self, key: str, default=_REQUIRED) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {value!r}")
        return value

    @overload
    def numbers(self, key: str, default: None, *, length: int | None = None) -> list[float] | None: ...
    @overload
    def numbers(
        self, key: str, default: list[float] | _Required = _REQUIRED, *, length: int | None = None
    ) -> list[float]: ...

    def numbers(self, key: str, default=_REQUIRED, *, length: int | None = None) -> list[float] | None:
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            self.fail(key, f"must be a list of numbers, got {value!r}")
        if length is not None and len(value) != length:
            self.fail(key, f"must have {length} numbers, got {len(value)}")
        if not all(math.isfinite(v) for v in value):
            self.fail(key, "contains a NaN or infinite value")
        return [float(v) for v in value]

    def rows(self, key: str, cols: int, default=_REQUIRED) -> np.ndarray:
        """A list of rows of `cols` numbers, e.g. circles [[x, y, r], ...]."""
        value = self.raw(key, default)
        if value is None:
            return np.empty((0, cols))
        if not isinstance(value, list):
            self.fail(key, f"must be a list of [{cols} numbers] rows, got {value!r}")
        for i, row in enumerate(value):
            if not (
                isinstance(row, list)
                and len(row) == cols
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
            ):
                self.fail(key, f"row {i + 1} must be {cols} numbers, got {row!r}")
            if not all(math.isfinite(v) for v in row):
                self.fail(key, f"row {i + 1} contains a NaN or infinite value")
        return np.array(value, dtype=float).reshape(-1, cols)

    def polygons(self, key: str) -> list[np.ndarray]:
        value = self.raw(key, [])
        if not isinstance(value, list):
            self.fail(key, "must be a list of polygons, each a list of [x, y] vertices")
        out = []
        for i, poly in enumerate(value):
            sub = _Table({"vertices": poly}, self.path, f"{self.where}.{key}[{i + 1}]")
            verts = sub.rows("vertices", 2)
            if len(verts) < 3:
                sub.fail("vertices", f"a polygon needs at least 3 vertices, got {len(verts)}")
            out.append(verts)
        return out

    def table(self, key: str, required: bool = False) -> _Table:
        value = self.raw(key, _REQUIRED if required else {})
        where = f"{self.where}.{key}" if self.where else key
        return _Table(value, self.path, where)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            self.fail(extra[0], "unknown key" + (f" (also: {', '.join(extra[1:])})" if len(extra) > 1 else ""))


@dataclass
class Expectation:
    """What a correct run of the scenario looks like; checked after every run."""

    outcomes: tuple[str, ...]
    #: Regions the robot's reference point must never enter (e.g. beyond a too-narrow gap).
    never_enter: list[np.ndarray] = field(default_factory=list)
    #: Circles (x, y, r) the path must pass through (e.g. the long way round).
    visits: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))


@dataclass
class Scenario:
    name: str
    title: str
    description: str
    path: Path
    world: World
    footprint: Footprint
    track: float
    wheelbase: float
    start: tuple[float, float]
    heading: float
    cruise_speed: float
    target: tuple[float, float]
    dt: float
    max_time: float
    goal_tolerance: float
    stall_time: float
    stall_progress: float
    sensing: str
    guidance: dict[str, Any]
    lidar: Lidar | None
    camera: Camera | None
    plant_kind: str
    motor: dict[str, float]
    expect: Expectation
    # [twin]: how `curlnav twin` mounts the robot's LIDAR (lidar_mount_x_m, lidar_mount_y_m,
    # lidar_mount_yaw_deg); the simulator's LIDAR sits at the robot's centre
    twin: dict[str, float] = dataclasses.field(default_factory=dict)

    def make_plant(self, kind: str | None = None) -> Plant:
        kind = kind or self.plant_kind
        if kind == "ideal":
            return IdealPlant(self.cruise_speed)
        if kind == "motor":
            return MotorPlant(self.cruise_speed, **self.motor)
        raise ScenarioError(f"unknown plant {kind!r}; choose one of {', '.join(PLANTS)}")


def scenario_dir() -> Path:
    return Path(str(resources.files("curlnav") / "data" / "scenarios"))


def list_scenarios() -> list[Path]:
    """The packaged scenario files, by name."""
    return sorted(scenario_dir().glob("*.toml"))


def find_scenario(name_or_path: str) -> Path:
    """A packaged scenario's file by name, or the given path to a TOML file."""
    packaged = scenario_dir() / f"{name_or_path}.toml"
    if packaged.is_file():
        return packaged
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"{path}: no such scenario file")
        return path
    names = ", ".join(p.stem for p in list_scenarios())
    raise ScenarioError(f"unknown scenario {name_or_path!r}; packaged scenarios: {names}")


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = find_scenario(str(name_or_path))
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from exc
    return _parse(data, path)


def _parse(data: dict, path: Path) -> Scenario:
    top = _Table(data, path, "")
    title = top.string("title")
    description = top.string("description", "")

    robot = top.table("robot", required=True)
    track = robot.number("track_m", positive=True)
    wheelbase = robot.number("wheelbase_m", positive=True)
    # The paper's robot: L across (between the wheels of an axle), W along (between axles).
    fp = robot.numbers("footprint_m", None, length=2)
    if fp is not None and min(fp) <= 0:
        robot.fail("footprint_m", f"both sides must be positive, got {fp}")
    footprint = Footprint(*(fp or (wheelbase, track)))
    sx, sy = robot.numbers("start", length=2)
    start = (sx, sy)
    heading = math.radians(robot.number("heading_deg", 0.0))
    cruise = robot.number("cruise_speed_mps", positive=True)
    robot.done()

    run = top.table("run", required=True)
    tx, ty = run.numbers("target", length=2)
    target = (tx, ty)
    dt = run.number("dt_s", 0.1, positive=True)
    max_time = run.number("max_time_s", 120.0, positive=True)
    if max_time < dt:
        run.fail("max_time_s", f"must be at least one step (dt_s = {dt:g}), got {max_time:g}")
    goal_tol = run.number("goal_tolerance_m", 0.5, positive=True)
    stall_time = run.number("stall_time_s", 30.0, positive=True)
    stall_progress = run.number("stall_progress_m", 0.5, positive=True)
    sensing = run.string("sensing", "direct", choices=("direct", "sensors"))
    run.done()
    if math.dist(start, target) <= goal_tol:
        top.fail("run.target", f"is within goal_tolerance_m of the start {start}")

    world = _parse_world(top.table("world", required=True), path)
    if sensing == "direct" and not world.is_point_world:
        top.fail(
            "run.sensing",
            "'direct' feeds point obstacles straight to the guidance; this "
            "world has circles, segments, polygons or soft regions: use 'sensors'",
        )
    if sensing == "sensors" and len(world.points) and world.point_radius == 0:
        top.fail(
            "world.point_radius_m",
            "is 0, so the LIDAR cannot see the point obstacles; give them a radius or use run.sensing = 'direct'",
        )
    if world.collides(footprint, np.array([(*start, heading)]))[0]:
        top.fail("robot.start", f"the robot at {start} already touches an obstacle")

    guidance = top.table("guidance", required=True)
    guidance_kw = dict(guidance.data)
    guidance.used.update(guidance_kw)  # checked against GuidanceConfig once all is read

    lidar = camera = None
    lt, ct = top.table("lidar"), top.table("camera")
    if sensing == "sensors":
        lidar = _build(
            Lidar,
            lt,
            {
                "fov_deg": "fov_deg",
                "steps": "steps",
                "min_range_m": "min_range_m",
                "max_range_m": "max_range_m",
                "rate_hz": "rate_hz",
                "range_noise_m": "range_noise_m",
                "dropout": "dropout",
                "seed": "seed",
            },
            ints=("steps", "seed"),
        )
        camera = _build(
            Camera, ct, {"fov_deg": "fov_deg", "range_m": "range_m", "grid_m": "grid_m", "rate_hz": "rate_hz"}
        )
    else:
        for t in (lt, ct):
            if t.data:
                t.fail(None, "sensors are only used with run.sensing = 'sensors'")

    plant = top.table("plant")
    plant_kind = plant.string("kind", "ideal", choices=PLANTS)
    motor_t = plant.table("motor")
    motor = dict(DEFAULT_MOTOR)
    for key in (
        "gamma",
        "dead_band",
        "gain_left_forward",
        "gain_left_reverse",
        "gain_right_forward",
        "gain_right_reverse",
    ):
        if motor_t.has(key):
            motor[key] = motor_t.number(key)
    motor_t.done()
    plant.done()
    try:
        MotorPlant(cruise, **motor)
    except SettingError as exc:  # its fields are the table's keys
        motor_t.fail(exc.field, exc.problem)
    except ValueError as exc:
        motor_t.fail(None, str(exc))

    exp = top.table("expect", required=True)
    outcomes = exp.raw("outcome")
    if isinstance(outcomes, str):
        outcomes = [outcomes]
    if not (isinstance(outcomes, list) and outcomes and all(o in OUTCOMES for o in outcomes)):
        exp.fail("outcome", f"must be one or a list of {', '.join(OUTCOMES)}; got {outcomes!r}")
    expect = Expectation(tuple(outcomes), exp.polygons("never_enter"), exp.rows("visits", 3, None))
    if np.any(expect.visits[:, 2] <= 0):
        exp.fail("visits", "radii must be positive")
    exp.done()
    tw = top.table("twin")
    twin = {key: tw.number(key) for key in ("lidar_mount_x_m", "lidar_mount_y_m") if tw.has(key)}
    if tw.has("lidar_mount_yaw_deg"):
        twin["lidar_mount_yaw_deg"] = tw.number("lidar_mount_yaw_deg", lo=-180.0, hi=180.0)
    tw.done()
    top.done()

    scenario = Scenario(
        name=path.stem,
        title=title,
        description=description.strip(),
        path=path,
        world=world,
        footprint=footprint,
        track=track,
        wheelbase=wheelbase,
        start=start,
        heading=heading,
        cruise_speed=cruise,
        target=target,
        dt=dt,
        max_time=max_time,
        goal_tolerance=goal_tol,
        stall_time=stall_time,
        stall_progress=stall_progress,
        sensing=sensing,
        guidance=guidance_kw,
        lidar=lidar,
        camera=camera,
        plant_kind=plant_kind,
        motor=motor,
        expect=expect,
        twin=twin,
    )
    make_guidance_config(scenario, GuidanceConfig)  # refuse bad constants now, not mid-run
    return scenario


def _build(cls, table: _Table, keys: dict[str, str], ints: tuple[str, ...] = ()):
    kwargs = {}
    for key, arg in keys.items():
        if table.has(key):
            kwargs[arg] = table.integer(key) if key in ints else table.number(key)
    table.done()
    try:
        return cls(**kwargs)
    except SettingError as exc:  # named by the key the file sets it with
        key = next((k for k, arg in keys.items() if arg == exc.field), exc.field)
        table.fail(key, exc.problem)
    except ValueError as exc:
        table.fail(None, str(exc))


def _paired(table: _Table, xkey: str, ykey: str, pairing: str | None) -> np.ndarray:
    """Points given as the paper prints them: a list of x and a list of y."""
    xs, ys = table.numbers(xkey, []), table.numbers(ykey, [])
    if len(xs) != len(ys):
        if pairing != "in-order-drop-unpaired":
            table.fail(
                xkey,
                f"has {len(xs)} values but {ykey} has {len(ys)}; set "
                "pairing = 'in-order-drop-unpaired' to pair them in order and drop the "
                "values left over",
            )
    n = min(len(xs), len(ys))
    return np.column_stack([xs[:n], ys[:n]]) if n else np.empty((0, 2))


def _point_rows(t: _Table, key: str) -> np.ndarray:
    """Rows of evenly spaced points [x1, y1, x2, y2, spacing], both ends included: walls
    made of the paper's point obstacles."""
    out = [np.empty((0, 2))]
    for i, (x1, y1, x2, y2, spacing) in enumerate(t.rows(key, 5, None)):
        if spacing <= 0:
            t.fail(key, f"row {i + 1}: spacing (5th number) must be positive, got {spacing:g}")
        n = max(1, round(math.hypot(x2 - x1, y2 - y1) / spacing)) + 1
        f = np.linspace(0.0, 1.0, n)[:, None]
        out.append(np.array([x1, y1]) + f * np.array([x2 - x1, y2 - y1]))
    return np.vstack(out)


def _parse_world(t: _Table, path: Path) -> World:
    pairing = t.string("pairing", None, choices=("in-order-drop-unpaired",))
    points = [t.rows("hard_points", 2, None), _paired(t, "hard_x", "hard_y", pairing), _point_rows(t, "hard_rows")]
    soft = [t.rows("soft_points", 2, None), _paired(t, "soft_x", "soft_y", pairing), _point_rows(t, "soft_rows")]
    circles = [t.rows("circles", 3, None)]
    movers = [t.rows("movers", 6, None)]
    if t.has("barn"):
        barn = t.string("barn")
        barn_path = (path.parent / barn) if not Path(barn).is_absolute() else Path(barn)
        if not barn_path.is_file():
            packaged = Path(str(resources.files("curlnav") / "data" / "worlds" / barn))
            if packaged.is_file():
                barn_path = packaged
            else:
                t.fail("barn", f"no BARN world file {barn!r} next to the scenario or packaged")
        try:
            content = read_world_csv(barn_path)  # fixed cylinders and movers
        except ValueError as exc:
            t.fail("barn", str(exc))
        circles.append(content.circles)
        movers.append(content.movers)
    try:
        world = World(
            points=np.vstack(points),
            point_radius=t.number("point_radius_m", 0.0, lo=0.0),
            circles=np.vstack(circles),
            segments=t.rows("segments", 4, None),
            polygons=t.polygons("polygons"),
            soft_points=np.vstack(soft),
            soft_circles=t.rows("soft_circles", 3, None),
            soft_polygons=t.polygons("soft_polygons"),
            movers=np.vstack(movers),
        )
    except ValueError as exc:
        t.fail(None, str(exc))
    t.done()
    return world


def make_guidance_config(scenario: Scenario, config_cls):
    """The scenario's [guidance] table as a `config_cls` (GuidanceConfig), checking each key."""
    known = {f.name for f in dataclasses.fields(config_cls) if f.init}
    # The robot's size comes from [robot], once, so the footprint and the guidance agree.
    known -= {"track", "wheelbase"}
    for key, value in scenario.guidance.items():
        if key in ("track", "wheelbase", "robot_length", "robot_width"):
            raise ScenarioError(
                f"{scenario.path}: guidance.{key}: set by robot.track_m and robot.wheelbase_m, not here"
            )
        if key not in known:
            raise ScenarioError(
                f"{scenario.path}: guidance.{key}: unknown key; the guidance takes {', '.join(sorted(known))}"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ScenarioError(f"{scenario.path}: guidance.{key}: must be a number or a string, got {value!r}")
    try:
        return config_cls(track=scenario.track, wheelbase=scenario.wheelbase, **scenario.guidance)
    except SettingError as exc:  # the key as the file has it: guidance.t0, robot.track_m
        key = {"track": "robot.track_m", "wheelbase": "robot.wheelbase_m"}.get(exc.field, f"guidance.{exc.field}")
        raise ScenarioError(f"{scenario.path}: {key}: {exc.problem}") from exc
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{scenario.path}: guidance: {exc}") from exc
