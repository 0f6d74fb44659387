"""curlnav.planners: the planners the navigation benchmark compares, behind one interface.

- `paper`: the paper's curl guidance and steering, unchanged;
- `curlnav`: the same guidance with loop and stall escape, the shorter-way dense rotation and a
  safety layer (speed by clearance, stop and turn before contact);
- `apf`: a classic artificial potential field (attractive + repulsive gradient) baseline;
- `dwa`: the dynamic window approach (ROS base_local_planner / Nav2 DWB), the other baseline.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from curlnav.errors import SettingError
from curlnav.planners.apf import PotentialFieldPlanner
from curlnav.planners.base import Command, Observation, OdomScan, Planner, PlannerClass, RobotSpec
from curlnav.planners.curlnav import CurlnavPlanner
from curlnav.planners.dwa import DwaPlanner
from curlnav.planners.paper import PaperPlanner

PLANNERS: dict[str, PlannerClass] = {
    "paper": PaperPlanner,
    "curlnav": CurlnavPlanner,
    "apf": PotentialFieldPlanner,
    "dwa": DwaPlanner,
}


def make_planner(
    name: str, robot: RobotSpec | None = None, overrides: Mapping[str, float | str] | None = None
) -> Planner:
    """A fresh planner by name (see PLANNERS) for `robot` (BARN's Jackal by default), its
    default settings changed by `overrides` ({setting: value}; unknown names are refused)."""
    try:
        cls = PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}: choose from {', '.join(PLANNERS)}") from None
    settings = cls.Settings()
    if overrides:
        fields = {f.name: f for f in dataclasses.fields(settings)}
        changes = {}
        for key, value in overrides.items():

            def bad(problem: str, message: str | None = None, key=key) -> SettingError:
                return SettingError(f"planner {name!r}", key, problem, message or f"setting {key!r} {problem}")

            if key not in fields:
                raise bad(
                    f"is not a setting of the {name} planner: its settings are {', '.join(fields)}",
                    f"planner {name!r} has no setting {key!r}: its settings are {', '.join(fields)}",
                )
            kind = type(getattr(settings, key))
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise bad(f"must be a number, got {value!r}") from None
            if not math.isfinite(number):
                raise bad(f"must be finite, got {value!r}")
            # every setting is a gain, a distance, a time or a speed: none is negative, and a
            # planner that may not move or turn (a zero speed or rate) would never arrive
            positive = key.endswith(("_speed", "_rate", "cell", "max_failures", "_budget"))
            if number < 0 or (positive and number == 0):
                raise bad(f"must be {'positive' if positive else 'at least 0'}, got {value!r}")
            if kind is int and number != int(number):
                raise bad(f"must be a whole number, got {value!r}")
            changes[key] = kind(number)
        settings = dataclasses.replace(settings, **changes)
    return cls(robot or RobotSpec(), settings)


__all__ = ["PLANNERS", "Command", "Observation", "OdomScan", "Planner", "RobotSpec", "make_planner"]
