"""Differential-drive kinematics of the paper's section II.H, integrated with Euler steps.

    V = (V_L + V_R) / 2,   omega = (V_R - V_L) / L
    x' = V cos(theta),     y' = V sin(theta),     theta' = omega

L is the track: the distance between the two wheels sharing an axle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from curlnav.geometry import wrap_angle


@dataclass
class DiffDriveState:
    x: float
    y: float
    heading: float
    v: float = 0.0  # forward speed, m/s
    omega: float = 0.0  # yaw rate, rad/s

    @property
    def velocity(self) -> tuple[float, float]:
        """World-frame velocity vector (v_x, v_y)."""
        return self.v * math.cos(self.heading), self.v * math.sin(self.heading)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.x, self.y, self.heading


def euler_step(state: DiffDriveState, v_left: float, v_right: float, track: float, dt: float) -> DiffDriveState:
    """The state after `dt` seconds with the given wheel speeds (one explicit Euler step)."""
    v = 0.5 * (v_left + v_right)
    omega = (v_right - v_left) / track
    return DiffDriveState(
        x=state.x + v * math.cos(state.heading) * dt,
        y=state.y + v * math.sin(state.heading) * dt,
        heading=wrap_angle(state.heading + omega * dt),
        v=v,
        omega=omega,
    )
