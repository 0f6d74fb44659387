"""Plants: what the wheels actually do with the steering's left/right multipliers.

A plant is the part of the loop between the command (ratios of full speed in [-1, 1]) and the
wheel speeds in m/s. The runner calls `reset()` once and then `apply(left, right, dt)` every
step; a plant may keep state (motor speed, a firmware emulator). Implementations:

- `IdealPlant`: the paper's steady-state assumption, V = ratio x cruise speed.
- `MotorPlant`: the paper's first-order motor response (decay constant gamma), a gain per motor
  and per direction, and a dead band at low command, i.e. the imperfections the firmware's
  calibration has to correct.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

from curlnav.errors import SettingError


@runtime_checkable
class Plant(Protocol):
    """Turns wheel multipliers into achieved wheel speeds."""

    #: The name recorded in result.json ("ideal", "motor", ...).
    @property
    def name(self) -> str: ...

    def reset(self) -> None:
        """Back to rest, as at the start of a run."""

    def apply(self, left: float, right: float, dt: float) -> tuple[float, float]:
        """Command (left, right) in [-1, 1] for `dt` seconds; return the wheel speeds (m/s)
        achieved over that interval (the mean speed, so distance = speed x dt)."""


def _check_command(left: float, right: float, dt: float) -> None:
    for side, u in (("left", left), ("right", right)):
        if not (math.isfinite(u) and -1.0 <= u <= 1.0):
            raise ValueError(f"{side} wheel multiplier must be a finite number in [-1, 1], got {u}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt}")


@dataclass
class IdealPlant:
    """Wheels reach ratio x cruise speed instantly and exactly."""

    cruise_speed: float
    name: str = "ideal"

    def reset(self) -> None:
        pass

    def apply(self, left: float, right: float, dt: float) -> tuple[float, float]:
        _check_command(left, right, dt)
        return left * self.cruise_speed, right * self.cruise_speed


@dataclass
class MotorPlant:
    """DC motors with first-order response: each wheel speed relaxes towards its steady speed
    as v(t) = v_st + (v_0 - v_st) e^(-gamma t), integrated exactly over each step.

    The steady speed of a wheel for command u is
        v_st = sign(u) * gain * cruise * max(0, |u| - dead_band) / (1 - dead_band),
    with `gain` chosen per motor and per direction (1.0 for a perfect motor)."""

    cruise_speed: float
    gamma: float = 20.0
    dead_band: float = 0.0
    gain_left_forward: float = 1.0
    gain_left_reverse: float = 1.0
    gain_right_forward: float = 1.0
    gain_right_reverse: float = 1.0
    name: ClassVar[str] = "motor"  # not a parameter: every other field is a number

    def __post_init__(self) -> None:
        def bad(key: str, problem: str) -> SettingError:
            return SettingError("motor", key, problem, f"motor {key} {problem}")

        if not (self.gamma > 0 and math.isfinite(self.gamma)):
            raise bad("gamma", f"must be a positive number (1/s), got {self.gamma}")
        if not (0.0 <= self.dead_band < 1.0):
            raise bad("dead_band", f"must be in [0, 1), got {self.dead_band}")
        for key in ("gain_left_forward", "gain_left_reverse", "gain_right_forward", "gain_right_reverse"):
            g = getattr(self, key)
            if not (math.isfinite(g) and g >= 0):
                raise bad(key, f"must be a number >= 0, got {g}")
        self.reset()

    def reset(self) -> None:
        self.v_left = 0.0
        self.v_right = 0.0

    def steady_speed(self, u: float, gain_forward: float, gain_reverse: float) -> float:
        effective = max(0.0, abs(u) - self.dead_band) / (1.0 - self.dead_band)
        gain = gain_forward if u >= 0 else gain_reverse
        return math.copysign(gain * self.cruise_speed * effective, u)

    def apply(self, left: float, right: float, dt: float) -> tuple[float, float]:
        _check_command(left, right, dt)
        decay = math.exp(-self.gamma * dt)
        # Mean of the exponential approach over the step: what the wheel covers, divided by dt.
        mean_weight = (1.0 - decay) / (self.gamma * dt)
        out = []
        for attr, u, gf, gr in (
            ("v_left", left, self.gain_left_forward, self.gain_left_reverse),
            ("v_right", right, self.gain_right_forward, self.gain_right_reverse),
        ):
            v0 = getattr(self, attr)
            v_st = self.steady_speed(u, gf, gr)
            out.append(v_st + (v0 - v_st) * mean_weight)
            setattr(self, attr, v_st + (v0 - v_st) * decay)
        return out[0], out[1]
