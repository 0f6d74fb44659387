"""Guidance configuration: the paper's constants, the robot's size and the mode-switch tuning.

Every field is checked when the object is made, so a bad value is refused before anything moves.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from curlnav.errors import SettingError

# The paper's robot (L between the wheels of one axle, W between the axles) and sigma^2 = 6 m^2:
# (max(L, W)/2 + clearance)^2 / ln 2 = 6  gives  clearance = sqrt(6 ln 2) - 0.1.
_PAPER_SIGMA2 = 6.0
_PAPER_HALF_SIZE = 0.1
DEFAULT_CLEARANCE = math.sqrt(_PAPER_SIGMA2 * math.log(2.0)) - _PAPER_HALF_SIZE


@dataclass(frozen=True)
class GuidanceConfig:
    """Constants of G = T + H + S and of the sparse/dense mode switch (see docs/algorithm.md)."""

    t0: float = 0.01  # target field strength T0
    h0: float = 1.0  # hard obstacle (LIDAR) field strength H0
    s0: float = 1.0  # soft obstacle (camera) field strength S0
    # The paper's L and W: the robot's size as the field sees it (max(L, W) is its footprint).
    track: float = 0.2  # L: distance between the wheels sharing an axle (across the robot), m
    wheelbase: float = 0.1  # W: distance between the axles (along the robot), m
    clearance: float = DEFAULT_CLEARANCE  # free distance wanted between footprint and obstacle, m
    sigma2: float | None = None  # Gaussian width, m^2; None: (max(L, W)/2 + clearance)^2 / ln 2
    # Mode switch: sparse while the two obstacles that straddle the robot-to-target line are at
    # least `pass_width` apart; back from dense only once they are `hysteresis` times that.
    pass_width: float | None = None  # m; None: max(L, W) + 2 clearance
    hysteresis: float = 2.0  # the paper's factor two
    # Below this speed the robot counts as standing still and its heading replaces its velocity
    # in the "behind" test.
    standstill_speed: float = 1e-3  # m/s

    _sigma2: float = field(init=False, repr=False, compare=False)
    _pass_width: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("t0", "h0", "s0"):
            _require(name, getattr(self, name), minimum=0.0, strict=False)
        for name in ("track", "wheelbase", "standstill_speed"):
            _require(name, getattr(self, name), minimum=0.0, strict=True)
        _require("clearance", self.clearance, minimum=0.0, strict=False)
        _require("hysteresis", self.hysteresis, minimum=1.0, strict=False)
        half_size = max(self.track, self.wheelbase) / 2.0
        if self.sigma2 is None:
            sigma2 = (half_size + self.clearance) ** 2 / math.log(2.0)
        else:
            sigma2 = _require("sigma2", self.sigma2, minimum=0.0, strict=True)
        if self.pass_width is None:
            pass_width = 2.0 * (half_size + self.clearance)
        else:
            pass_width = _require("pass_width", self.pass_width, minimum=0.0, strict=True)
        object.__setattr__(self, "_sigma2", float(sigma2))
        object.__setattr__(self, "_pass_width", float(pass_width))

    @property
    def sigma2_effective(self) -> float:
        """sigma^2 in use, m^2 (the given one, or the one computed from size and clearance)."""
        return self._sigma2

    @property
    def pass_width_effective(self) -> float:
        """Narrowest gap, m, that still counts as passable (entering dense mode below it)."""
        return self._pass_width

    @property
    def exit_width(self) -> float:
        """Gap, m, above which dense mode returns to sparse (hysteresis times the pass width)."""
        return self.hysteresis * self._pass_width


def _require(name: str, value: object, *, minimum: float, strict: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SettingError("GuidanceConfig", name, f"must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise SettingError("GuidanceConfig", name, f"must be finite, got {value!r}")
    if number < minimum or (strict and number == minimum):
        bound = "greater than" if strict else "at least"
        raise SettingError("GuidanceConfig", name, f"must be {bound} {minimum:g}, got {value!r}")
    return number
