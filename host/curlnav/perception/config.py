"""Perception settings from a TOML file: the LIDAR mount and filters, the camera's soft classes.

Every value is checked before anything moves; an error names the file, the key and the problem.
The packaged default is `curlnav/data/perception.toml`.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

from curlnav.perception.camera import SoftClass
from curlnav.perception.lidar import LidarFilter, LidarMount

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "data" / "perception.toml"


class ConfigError(ValueError):
    pass


def _number(table: dict, key: str, where: str, default=None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}.{key}: expected a number, got {value!r}")
    return float(value)


def _pair(table: dict, key: str, where: str, default=None) -> tuple[float, float]:
    value = table.get(key, default)
    if not (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise ConfigError(f"{where}.{key}: expected two numbers [lo, hi], got {value!r}")
    return float(value[0]), float(value[1])


def _int_pair(table: dict, key: str, where: str, default=None) -> tuple[int, int]:
    lo, hi = _pair(table, key, where, default)
    return int(lo), int(hi)


def load_perception_config(path: str | Path = DEFAULT_CONFIG) -> tuple[LidarMount, LidarFilter, tuple[SoftClass, ...]]:
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    try:
        lidar = doc.get("lidar", {})
        known = {"x", "y", "yaw_deg", "upside_down", "min_range_m", "max_range_m", "body", "decimate", "min_spacing_m"}
        unknown = set(lidar) - known
        if unknown:
            raise ConfigError(f"lidar: unknown keys {sorted(unknown)}; known: {sorted(known)}")
        upside = lidar.get("upside_down", False)
        if not isinstance(upside, bool):
            raise ConfigError(f"lidar.upside_down: expected true or false, got {upside!r}")
        mount = LidarMount(
            _number(lidar, "x", "lidar", 0.145),
            _number(lidar, "y", "lidar", 0.0),
            math.radians(_number(lidar, "yaw_deg", "lidar", 0.0)),
            upside,
        )
        body = lidar.get("body", list(LidarFilter().body))
        if not (isinstance(body, list) and len(body) == 4):
            raise ConfigError(f"lidar.body: expected [x_min, x_max, y_min, y_max], got {body!r}")
        decimate = lidar.get("decimate", 1)
        if isinstance(decimate, bool) or not isinstance(decimate, int):
            raise ConfigError(f"lidar.decimate: expected a whole number, got {decimate!r}")
        x_min, x_max, y_min, y_max = (_number({"v": v}, "v", "lidar.body") for v in body)
        filt = LidarFilter(
            _number(lidar, "min_range_m", "lidar", 0.02),
            _number(lidar, "max_range_m", "lidar", 5.6),
            (x_min, x_max, y_min, y_max),
            decimate,
            _number(lidar, "min_spacing_m", "lidar", 0.0),
        )
        classes = []
        for i, c in enumerate(doc.get("camera", {}).get("class", [])):
            where = f"camera.class[{i}]"
            name = c.get("name")
            if not isinstance(name, str) or not name:
                raise ConfigError(f"{where}.name: expected a name, got {name!r}")
            where = f"camera.class {name!r}"
            ints = {k: _int_pair(c, k, where, [0, 255]) for k in ("saturation", "value")}
            classes.append(
                SoftClass(
                    name,
                    _int_pair(c, "hue", where),
                    ints["saturation"],
                    ints["value"],
                    _pair(c, "texture", where, [0.0, 255.0]),
                    int(_number(c, "min_area_px", where, 60)),
                    int(_number(c, "open_px", where, 5)),
                )
            )
        if not classes:
            raise ConfigError("camera: no [[camera.class]] tables: the camera would see nothing")
        names = [c.name for c in classes]
        if len(set(names)) != len(names):
            raise ConfigError(f"camera: class names repeat: {names}")
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return mount, filt, tuple(classes)
