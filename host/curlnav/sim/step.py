"""The world step: one control period of a simulated robot, the same for every simulation.

    plant (multipliers -> wheel speeds) -> kinematics (one Euler step per sub-step)
      -> the footprint swept along the move against the hard geometry -> contact -> goal

`WorldStep` is what the simulator (`curlnav sim`), the navigation benchmark and the digital
twin move their robot with. A period is cut into `substeps` sub-steps; each is swept (no corner
of the footprint jumps more than half its smaller side between two checked poses), so a thin
obstacle cannot be passed through. The period ends early at the first contact (the robot stops
at the first pose of the sweep that touches) or when the robot is within the goal radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle
from curlnav.sim.kinematics import DiffDriveState, euler_step
from curlnav.sim.plant import Plant
from curlnav.sim.world import Footprint, World


@dataclass
class Move:
    """What one period did to the robot."""

    state: DiffDriveState  # where the robot is now (at the contact, when it touched)
    wheels: tuple[float, float]  # wheel speeds of the last sub-step, m/s
    elapsed: float  # s of the period used: all of it unless it ended at a contact or the goal
    travelled: float  # path length of the reference point, m (up to the contact)
    contact: np.ndarray | None = None  # (3,) the first pose at which the footprint touches
    contact_speed: float | None = None  # signed forward speed at the contact, m/s (< 0: backing)
    reached: bool = False  # within the goal radius at the end of a sub-step

    @property
    def collided(self) -> bool:
        return self.contact is not None


def swept_poses(p0: np.ndarray, p1: np.ndarray, footprint: Footprint) -> np.ndarray:
    """Poses along one move, close enough that the footprint cannot jump over a thin obstacle:
    no corner travels more than half the footprint's smaller side between two of them."""
    half_diag = 0.5 * math.hypot(footprint.length, footprint.width)
    dtheta = wrap_angle(float(p1[2] - p0[2]))
    travel = math.hypot(p1[0] - p0[0], p1[1] - p0[1]) + half_diag * abs(dtheta)
    n = max(1, math.ceil(travel / (0.5 * min(footprint.length, footprint.width))))
    f = np.linspace(0.0, 1.0, n + 1)[1:, None]
    xy = p0[:2] + f * (p1[:2] - p0[:2])
    return np.column_stack([xy, p0[2] + f[:, 0] * dtheta])


class WorldStep:
    """Moves a robot of `footprint` and `track` through `world` towards `goal`.

    plant: turns the multipliers of `__call__` into wheel speeds (None for a robot whose wheel
    speeds come from elsewhere, such as the virtual UNO's emulated motors: it calls `move`).
    """

    def __init__(
        self,
        world: World,
        footprint: Footprint,
        track: float,
        goal,
        goal_radius: float,
        plant: Plant | None = None,
        substeps: int = 1,
    ):
        if substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {substeps}")
        self.world, self.footprint, self.track = world, footprint, float(track)
        self.goal = (float(goal[0]), float(goal[1]))
        self.goal_radius = float(goal_radius)
        self.plant, self.substeps = plant, int(substeps)

    def __call__(self, state: DiffDriveState, left: float, right: float, dt: float) -> Move:
        """One control period of `dt` seconds with the wheel multipliers (left, right)."""
        if self.plant is None:
            raise ValueError("this world step has no plant: give wheel speeds to move()")
        sub_dt = dt / self.substeps
        travelled = 0.0
        for j in range(self.substeps):
            v_left, v_right = self.plant.apply(left, right, sub_dt)
            move = self.move(state, v_left, v_right, sub_dt)
            travelled += move.travelled
            if move.collided or move.reached or j == self.substeps - 1:
                move.elapsed += j * sub_dt
                move.travelled = travelled
                return move
            state = move.state
        raise AssertionError("unreachable")

    def move(self, state: DiffDriveState, v_left: float, v_right: float, dt: float) -> Move:
        """One sub-step of `dt` seconds at the wheel speeds (m/s): kinematics, sweep, goal."""
        new = euler_step(state, v_left, v_right, self.track, dt)
        p0, p1 = np.array(state.pose), np.array(new.pose)
        sweep = swept_poses(p0, p1, self.footprint)
        touching = self.world.collides(self.footprint, sweep)
        if touching.any():
            contact = sweep[int(np.argmax(touching))]
            at = DiffDriveState(float(contact[0]), float(contact[1]), float(contact[2]), new.v, new.omega)
            return Move(
                at,
                (v_left, v_right),
                dt,
                math.hypot(*(contact[:2] - p0[:2])),
                contact=contact,
                contact_speed=0.5 * (v_left + v_right),
            )
        reached = math.dist(new.pose[:2], self.goal) <= self.goal_radius
        return Move(new, (v_left, v_right), dt, math.hypot(*(p1[:2] - p0[:2])), reached=reached)
